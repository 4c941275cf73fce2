"""Content hashes that decide when a pipeline artefact is stale.

* :func:`stable_hash` -- sha256 of the canonical JSON of plain data (config sections).
* :func:`file_digest` -- sha256 of a file's bytes.
* :func:`code_version` -- package version plus a hash of the installed ``vfapipe`` sources: all of them, or only the
  modules a stage's entry function depends on (:func:`dependency_closure`, from the static import graph).
* :func:`git_commit` -- commit of the checkout the package lives in (recorded only, never compared).
"""

from __future__ import annotations

import ast
import dataclasses
import enum
import functools
import hashlib
import json
import os
import re
import subprocess
from collections.abc import Mapping
from pathlib import Path, PurePath
from typing import Any

import numpy as np

import vfapipe

_READ_CHUNK_BYTES = 1 << 20
_COMMIT_PATTERN = re.compile(r"^[0-9a-f]{40}([0-9a-f]{24})?$")


def to_plain_data(obj: Any) -> Any:
    """Convert ``obj`` to JSON-representable plain data, deterministically.

    Dicts keep (stringified) keys, tuples/lists/sets become lists (sets sorted by their canonical
    JSON), numpy arrays become nested lists, numpy scalars Python scalars, complex numbers
    ``{"real": x, "imag": y}``, dataclasses dicts of their fields, enums their value, paths their
    POSIX string.  Anything else raises ``TypeError`` so that nothing hashes by ``id`` or ``repr``.
    """
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    if isinstance(obj, float):
        return float(obj)
    if isinstance(obj, complex):
        return {"real": obj.real, "imag": obj.imag}
    if isinstance(obj, np.ndarray):
        return to_plain_data(obj.tolist())
    if isinstance(obj, np.generic):
        return to_plain_data(obj.item())
    if isinstance(obj, bytes):
        return obj.decode("utf-8")
    if isinstance(obj, enum.Enum):
        return to_plain_data(obj.value)
    if isinstance(obj, PurePath):
        return obj.as_posix()
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {field.name: to_plain_data(getattr(obj, field.name)) for field in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        plain: dict[str, Any] = {}
        for key, value in obj.items():
            name = key if isinstance(key, str) else json.dumps(to_plain_data(key), sort_keys=True)
            if name in plain:
                raise TypeError(f"keys {key!r} and another key both map to {name!r}")
            plain[name] = to_plain_data(value)
        return plain
    if isinstance(obj, list | tuple):
        return [to_plain_data(item) for item in obj]
    if isinstance(obj, set | frozenset):
        return sorted((to_plain_data(item) for item in obj), key=canonical_json)
    raise TypeError(f"cannot hash object of type {type(obj).__name__}: {obj!r}")


def canonical_json(obj: Any) -> str:
    """Canonical JSON of ``obj``: sorted keys, no whitespace, ASCII, floats via ``repr``."""
    return json.dumps(
        to_plain_data(obj), sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True
    )


def stable_hash(obj: Any) -> str:
    """sha256 hex digest of :func:`canonical_json` of ``obj`` (independent of dict order)."""
    return hashlib.sha256(canonical_json(obj).encode("ascii")).hexdigest()


def file_digest(path: str | os.PathLike[str]) -> str:
    """sha256 hex digest of the bytes of the file at ``path`` (read in 1 MiB chunks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(_READ_CHUNK_BYTES):
            digest.update(chunk)
    return digest.hexdigest()


def package_directory() -> Path:
    """Directory of the imported ``vfapipe`` package."""
    return Path(vfapipe.__file__).resolve().parent


def source_digest(directory: Path) -> str:
    """sha256 over the sorted ``*.py`` files under ``directory`` (relative path and bytes of each)."""
    digest = hashlib.sha256()
    sources = sorted(
        (path.relative_to(directory).as_posix(), path)
        for path in directory.rglob("*.py")
        if "__pycache__" not in path.parts and path.is_file()
    )
    _hash_sources(digest, sources)
    return digest.hexdigest()


def source_bytes(path: Path) -> bytes:
    """The bytes of one source file as hashed and parsed here (one place, so that a test can stand in an edit)."""
    return path.read_bytes()


def _hash_sources(digest: Any, sources: list[tuple[str, Path]]) -> None:
    for relative_name, path in sources:
        for part in (relative_name.encode("utf-8"), source_bytes(path)):
            digest.update(len(part).to_bytes(8, "little"))
            digest.update(part)


# --------------------------------------------------------------------------------------------- import graph
@functools.cache
def module_files() -> dict[str, Path]:
    """{"vfapipe.structure.mesh": path, "vfapipe.structure": path of its ``__init__.py``, ...} of the package."""
    directory = package_directory()
    files = {}
    for path in sorted(directory.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        parts = ("vfapipe", *path.relative_to(directory).with_suffix("").parts)
        files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return files


def _with_parents(name: str) -> list[str]:
    """``name`` and the packages importing it runs first ("vfapipe.a.b" -> vfapipe, vfapipe.a, vfapipe.a.b)."""
    parts = name.split(".")
    return [".".join(parts[: k + 1]) for k in range(len(parts))]


def _named_modules(node: ast.AST, module: str) -> set[str]:
    """The vfapipe modules one AST node names: its import statements (relative ones resolved against ``module``)
    and any string constant naming a module or a ``"module:function"`` hook (imported dynamically)."""
    known, names = module_files(), set()
    package = module if module_files()[module].name == "__init__.py" else module.rpartition(".")[0]
    for item in ast.walk(node):
        if isinstance(item, ast.Import):
            names |= {alias.name for alias in item.names}
        elif isinstance(item, ast.ImportFrom):
            base = item.module or ""
            if item.level:
                anchor = package.split(".")[: len(package.split(".")) - item.level + 1]
                base = ".".join([*anchor, *([item.module] if item.module else [])])
            names |= {base, *(f"{base}.{alias.name}" for alias in item.names)}
        elif isinstance(item, ast.Constant) and isinstance(item.value, str) and item.value.startswith("vfapipe"):
            names.add(item.value.partition(":")[0])
    return {parent for name in names if name in known for parent in _with_parents(name)}


@functools.cache
def _module_tree(module: str) -> ast.Module:
    return ast.parse(source_bytes(module_files()[module]), filename=str(module_files()[module]))


@functools.cache
def module_imports(module: str) -> frozenset[str]:
    """Every vfapipe module ``module`` can import: module-level, lazy (inside functions) and type-only imports,
    and dynamic ones named by string constants, with their parent packages (over-inclusion is harmless: it can
    only invalidate a cached artefact too often, never keep a stale one)."""
    return frozenset(_named_modules(_module_tree(module), module) - {module})


def _top_level_definitions(tree: ast.Module) -> dict[str, ast.stmt]:
    """Name -> statement of a module's top-level functions, classes and assigned names."""
    definitions: dict[str, ast.stmt] = {}
    for statement in tree.body:
        if isinstance(statement, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            definitions[statement.name] = statement
        elif isinstance(statement, ast.Assign | ast.AnnAssign):
            targets = statement.targets if isinstance(statement, ast.Assign) else [statement.target]
            for target in targets:
                for item in ast.walk(target):
                    if isinstance(item, ast.Name):
                        definitions[item.id] = statement
    return definitions


@functools.cache
def function_imports(module: str, function: str) -> frozenset[str]:
    """The vfapipe modules one top-level function of ``module`` can import: the module's import-time statements
    (everything outside its functions and classes), the imports inside the function and, transitively, inside
    every top-level function, class or assigned name of the same module it refers to; plus ``module`` itself.

    This lets one driver module (:mod:`vfapipe.pipeline`) hold every stage while each stage depends only on the
    lazy imports of its own functions."""
    tree = _module_tree(module)
    definitions = _top_level_definitions(tree)
    if function not in definitions:
        raise KeyError(f"{module} has no top-level {function!r}")
    names = set(_with_parents(module))
    for statement in tree.body:
        if not isinstance(statement, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef | ast.Assign
                          | ast.AnnAssign):
            names |= _named_modules(statement, module)
    seen, pending = set(), [function]
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        seen.add(name)
        statement = definitions[name]
        names |= _named_modules(statement, module)
        pending += [item.id for item in ast.walk(statement) if isinstance(item, ast.Name) and item.id in definitions]
    return frozenset(names)


@functools.cache
def dependency_closure(*roots: str) -> tuple[str, ...]:
    """Sorted vfapipe modules reachable from ``roots`` ("package.module" or "package.module:function", the latter
    through :func:`function_imports`) over :func:`module_imports`."""
    found: set[str] = set()  # modules whose imports are followed ...
    pending: list[str] = []
    drivers: set[str] = set()  # ... and modules of function roots: hashed, but only that function's imports count
    for root in roots:
        module, _, function = root.partition(":")
        if module not in module_files():
            raise KeyError(f"no vfapipe module {module!r}")
        if function:
            drivers.add(module)
            pending += sorted(function_imports(module, function) - {module})
        else:
            pending += _with_parents(module)
    while pending:
        module = pending.pop()
        if module not in found:
            found.add(module)
            pending += sorted(module_imports(module) - found)
    return tuple(sorted(found | drivers))


@functools.cache
def code_version(*roots: str) -> str:
    """``"<vfapipe.__version__>+<16 hex>"`` (cached): the hash of every ``vfapipe`` source (:func:`source_digest`)
    without ``roots``, else of the sources of :func:`dependency_closure` of ``roots`` only (a stage's code
    version: an edit to a module the stage cannot import keeps its artefacts valid).

    A stage's code version is a function of the package's sources alone (their paths and bytes), so it is also
    kept on disk (:data:`CODE_VERSIONS_FILE`) under the digest of all of them: a new process skips parsing the
    import graph until any source changes."""
    if not roots:
        return f"{vfapipe.__version__}+{_package_digest()[:16]}"
    key = " ".join(roots)
    stored = _stored_code_versions()
    if key in stored:
        return stored[key]
    directory = package_directory()
    files = module_files()
    digest = hashlib.sha256()
    _hash_sources(digest, [(files[name].relative_to(directory).as_posix(), files[name])
                           for name in dependency_closure(*roots)])
    version = f"{vfapipe.__version__}+{digest.hexdigest()[:16]}"
    stored[key] = version
    _save_code_versions(stored)
    return version


CODE_VERSIONS_FILE = "vfapipe_code_versions.json"
"""Stage code versions by the digest of all sources, in the package's ``__pycache__`` (skipped if not writable)."""


@functools.cache
def _package_digest() -> str:
    return source_digest(package_directory())


def _code_versions_path() -> Path:
    return package_directory() / "__pycache__" / CODE_VERSIONS_FILE


@functools.cache
def _stored_code_versions() -> dict[str, str]:
    """{roots: code version} stored for the current sources ({} if none or unreadable)."""
    try:
        stored = json.loads(_code_versions_path().read_text(encoding="utf-8"))
        versions = stored.get(f"{vfapipe.__version__}+{_package_digest()}", {})
        return {str(k): str(v) for k, v in versions.items()} if isinstance(versions, dict) else {}
    except (OSError, ValueError, AttributeError):
        return {}


def _save_code_versions(versions: dict[str, str]) -> None:
    """Write ``versions`` for the current sources atomically (keeping the entries of up to 3 other source
    digests); silently nothing where the directory is not writable."""
    path = _code_versions_path()
    try:
        try:
            stored = json.loads(path.read_text(encoding="utf-8"))
            stored = stored if isinstance(stored, dict) else {}
        except (OSError, ValueError):
            stored = {}
        current = f"{vfapipe.__version__}+{_package_digest()}"
        stored.pop(current, None)
        kept = dict(list(stored.items())[-3:])
        kept[current] = dict(versions)
        path.parent.mkdir(exist_ok=True)
        staging = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        staging.write_text(json.dumps(kept, sort_keys=False), encoding="utf-8")
        os.replace(staging, path)
    except OSError:
        pass


def user_code_version(entry: str) -> str:
    """Hash (16 hex) of the source file of a module outside ``vfapipe`` named by ``"module"`` or
    ``"module:function"`` (a user's controller factory): what runs under it depend on besides ``vfapipe``; its own
    imports are not followed. "" if the module has no source file; ModuleNotFoundError if there is none."""
    import importlib.util

    spec = importlib.util.find_spec(entry.partition(":")[0])
    if spec is None:
        raise ModuleNotFoundError(f"no module named {entry.partition(':')[0]!r}")
    if spec.origin is None or not Path(spec.origin).is_file():
        return ""
    return hashlib.sha256(source_bytes(Path(spec.origin))).hexdigest()[:16]


def clear_code_caches() -> None:
    """Forget the cached import graph and code versions (after the sources changed in this process)."""
    for cached in (module_files, _module_tree, module_imports, function_imports, dependency_closure, code_version,
                   _package_digest, _stored_code_versions):
        cached.cache_clear()


@functools.cache
def git_commit(directory: Path | None = None) -> str | None:
    """Commit hash of the git checkout containing ``directory`` (default: the package), else ``None``.

    Never raises: a missing ``git`` executable, a directory outside any repository, a repository
    without commits or a timeout all give ``None``.
    """
    where = package_directory() if directory is None else Path(directory)
    try:
        completed = subprocess.run(
            ["git", "-C", str(where), "rev-parse", "--verify", "--quiet", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10.0,
            check=False,
            env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"},
        )
    except (OSError, subprocess.SubprocessError, ValueError):
        return None
    commit = completed.stdout.strip()
    if completed.returncode != 0 or not _COMMIT_PATTERN.match(commit):
        return None
    return commit
