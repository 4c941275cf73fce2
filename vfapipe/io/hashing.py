"""Content hashes that decide when a pipeline artefact is stale.

* :func:`stable_hash` -- sha256 of the canonical JSON of plain data (config sections).
* :func:`file_digest` -- sha256 of a file's bytes.
* :func:`code_version` -- package version plus a hash of the installed ``vfapipe`` sources.
* :func:`git_commit` -- commit of the checkout the package lives in (recorded only, never compared).
"""

from __future__ import annotations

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
    for relative_name, path in sources:
        content = path.read_bytes()
        for part in (relative_name.encode("utf-8"), content):
            digest.update(len(part).to_bytes(8, "little"))
            digest.update(part)
    return digest.hexdigest()


@functools.cache
def code_version() -> str:
    """``"<vfapipe.__version__>+<first 16 hex of source_digest(package_directory())>"`` (cached)."""
    return f"{vfapipe.__version__}+{source_digest(package_directory())[:16]}"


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
