"""HDF5 artefacts written by the pipeline stages, with provenance and a content-addressed cache.

Every stage (build-model -> ``modes.h5``, assemble -> ``intrinsic.h5``, trim -> ``trim.h5``,
reduce -> ``rom.h5``, ...) writes one artefact through :func:`write_artefact`:

* the file is written to ``.<name>.tmp-<pid>-<token>`` in the target directory, flushed, fsynced and
  only then renamed onto the final path (``os.replace``), so a reader sees either the previous
  complete artefact or the new complete one, never a partial file;
* the root attributes hold the stage's :class:`Provenance` (config hash, upstream digests, code
  version) and a ``content_digest`` (sha256 over dataset names, dtypes, shapes, units, docs, bytes
  and the user attributes) written last, together with ``vfapipe_complete = True``;
* :func:`read_artefact` recomputes the digest, so truncation or a flipped byte is detected.

:func:`run_stage` reuses an artefact only when it is valid and its provenance key (stage, config
hash, upstream digests, code version) equals the requested one. A stage's code version covers only the modules
its entry function can import (:data:`vfapipe.pipeline.STAGE_CODE`), so e.g. an edit of a controller keeps the
modes, trim and ROM valid.  The upstream digest of a
provenance is the *content* digest of the upstream artefact, so rewriting an upstream with identical
content (e.g. a re-run with a new timestamp) does not invalidate its dependants.
"""

from __future__ import annotations

import contextlib
import copy
import datetime
import hashlib
import json
import os
import re
import secrets
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

import vfapipe
from vfapipe.io.hashing import code_version, git_commit, stable_hash, to_plain_data

FORMAT_VERSION = 1
COMPLETE_FLAG = "vfapipe_complete"
DIGEST_ATTR = "content_digest"
FORMAT_ATTR = "vfapipe_format_version"
JSON_ATTRS_ATTR = "vfapipe_json_attrs"
PROVENANCE_PREFIX = "provenance_"
_RESERVED_PREFIXES = ("vfapipe_", PROVENANCE_PREFIX)
_SUPPORTED_DTYPE_KINDS = "biufcS"
_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1
_TEMPORARY_PATTERN = re.compile(r"^\.(?P<target>.+)\.tmp-(?P<pid>\d+)-(?P<token>[0-9a-f]+)$")

PathLike = str | os.PathLike[str]


class ArtefactInvalid(Exception):
    """An artefact that cannot be used: missing, unreadable, incomplete or corrupt."""

    def __init__(self, path: PathLike, reason: str) -> None:
        super().__init__(path, reason)
        self.path = Path(path)
        self.reason = reason

    def __str__(self) -> str:
        return f"invalid artefact {self.path}: {self.reason}"


@dataclass(frozen=True, eq=False)
class Dataset:
    """An array with its unit and a description of its shape and meaning (HDF5 attrs ``unit``, ``doc``)."""

    value: np.ndarray
    unit: str = ""
    doc: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", np.asarray(self.value))


@dataclass(frozen=True)
class Provenance:
    """What an artefact was computed from.

    ``stage``, ``config_hash``, ``upstream`` (upstream artefact name -> its content digest) and
    ``code_version`` decide freshness (:meth:`key`); ``package_version``, ``git_commit`` and
    ``created`` (ISO 8601, UTC) are recorded only.
    """

    stage: str
    config_hash: str
    upstream: dict[str, str]
    code_version: str
    package_version: str = ""
    git_commit: str | None = None
    created: str = ""

    @classmethod
    def make(
        cls, stage: str, config_section: Any, upstream_paths: Mapping[str, PathLike], code: str | None = None
    ) -> Provenance:
        """Provenance of ``stage`` run with ``config_section`` on the artefacts ``upstream_paths``.

        The upstream digests are the ``content_digest`` attributes stored in those artefacts (cheap: no data is
        read); an upstream that is missing or incomplete raises :class:`ArtefactInvalid`. ``code``: the stage's
        code version (:func:`vfapipe.io.hashing.code_version` of its entry function; default: every source).
        """
        upstream = {name: read_content_digest(path) for name, path in sorted(upstream_paths.items())}
        return cls(
            stage=stage,
            config_hash=stable_hash(config_section),
            upstream=upstream,
            code_version=code if code is not None else code_version(),
            package_version=vfapipe.__version__,
            git_commit=git_commit(),
            created=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        )

    def key(self) -> tuple[str, str, tuple[tuple[str, str], ...], str]:
        """The freshness key (stage, config_hash, sorted upstream items, code_version)."""
        return (self.stage, self.config_hash, tuple(sorted(self.upstream.items())), self.code_version)


@dataclass
class Artefact:
    """A validated artefact: ``datasets`` by "/"-joined name, their ``units`` and ``docs``, user ``attrs``."""

    datasets: dict[str, np.ndarray]
    units: dict[str, str]
    attrs: dict[str, Any]
    provenance: Provenance
    digest: str
    path: Path
    docs: dict[str, str] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.datasets[name]


# --------------------------------------------------------------------------------------
# Encoding helpers
# --------------------------------------------------------------------------------------


def _c_contiguous(array: np.ndarray) -> np.ndarray:
    """``array`` itself if C-contiguous, else a C-ordered copy (keeps 0-d arrays 0-d)."""
    return array if array.flags.c_contiguous else array.copy(order="C")


def _dataset_array(value: Dataset | Any) -> np.ndarray:
    """Contiguous native-byte-order array of a dataset value; rejects dtypes HDF5 cannot round-trip."""
    array = np.asarray(value.value if isinstance(value, Dataset) else value)
    if array.dtype.kind not in _SUPPORTED_DTYPE_KINDS or array.dtype.fields is not None:
        raise TypeError(f"unsupported dataset dtype {array.dtype} (use bool, int, float, complex or bytes)")
    if not array.dtype.isnative:
        array = array.astype(array.dtype.newbyteorder("="))
    return _c_contiguous(array)


def _validate_name(name: str) -> str:
    parts = name.split("/") if isinstance(name, str) else [""]
    if not name or any(part in ("", ".", "..") for part in parts):
        raise ValueError(f"invalid dataset name {name!r} (use 'group/sub/name' without empty parts)")
    return name


def _is_native_attr(plain: Any) -> bool:
    """True if a plain value round-trips exactly as a native HDF5 attribute (else it is stored as JSON)."""
    if isinstance(plain, bool | float | str):
        return True
    if isinstance(plain, int):
        return _INT64_MIN <= plain <= _INT64_MAX
    if isinstance(plain, list) and plain:
        for kind in (bool, str, float):
            if all(isinstance(item, kind) for item in plain):
                return True
        return all(type(item) is int and _INT64_MIN <= item <= _INT64_MAX for item in plain)
    return False


def _encode_attr(plain: Any) -> Any:
    if isinstance(plain, list):
        if isinstance(plain[0], str):
            return np.array(plain, dtype=h5py.string_dtype())
        return np.array(plain)
    return plain


def _decode_attr(raw: Any) -> Any:
    if isinstance(raw, np.ndarray):
        return [_decode_attr(item) for item in raw.tolist()] if raw.dtype.kind in "OS" else raw.tolist()
    if isinstance(raw, np.generic):
        return raw.item()
    if isinstance(raw, bytes):
        return raw.decode("utf-8")
    return raw


def _update_field(digest: Any, data: bytes | memoryview) -> None:
    digest.update(len(data).to_bytes(8, "little"))
    digest.update(data)


def content_digest(
    datasets: Mapping[str, np.ndarray], units: Mapping[str, str], docs: Mapping[str, str], attrs: Mapping
) -> str:
    """sha256 over the datasets in sorted name order (name, dtype, shape, unit, doc, bytes) and the attrs."""
    digest = hashlib.sha256(f"vfapipe-artefact-v{FORMAT_VERSION}".encode())
    for name in sorted(datasets):
        array = _c_contiguous(np.asarray(datasets[name]))
        for text in (
            name,
            array.dtype.str,
            json.dumps(list(array.shape)),
            units.get(name, ""),
            docs.get(name, ""),
        ):
            _update_field(digest, text.encode("utf-8"))
        _update_field(digest, memoryview(array.reshape(-1).view(np.uint8)))
    _update_field(digest, stable_hash(attrs).encode("ascii"))
    return digest.hexdigest()


def _provenance_attrs(provenance: Provenance) -> dict[str, str]:
    return {
        f"{PROVENANCE_PREFIX}stage": provenance.stage,
        f"{PROVENANCE_PREFIX}config_hash": provenance.config_hash,
        f"{PROVENANCE_PREFIX}upstream": json.dumps(dict(sorted(provenance.upstream.items()))),
        f"{PROVENANCE_PREFIX}code_version": provenance.code_version,
        f"{PROVENANCE_PREFIX}package_version": provenance.package_version,
        f"{PROVENANCE_PREFIX}git_commit": provenance.git_commit or "",
        f"{PROVENANCE_PREFIX}created": provenance.created,
    }


def _provenance_from_attrs(root_attrs: Mapping[str, Any]) -> Provenance:
    def text(name: str) -> str:
        return str(_decode_attr(root_attrs[f"{PROVENANCE_PREFIX}{name}"]))

    upstream = json.loads(text("upstream"))
    return Provenance(
        stage=text("stage"),
        config_hash=text("config_hash"),
        upstream={str(name): str(digest) for name, digest in upstream.items()},
        code_version=text("code_version"),
        package_version=text("package_version"),
        git_commit=text("git_commit") or None,
        created=text("created"),
    )


# --------------------------------------------------------------------------------------
# Atomic file replacement
# --------------------------------------------------------------------------------------


def temporary_path(path: Path) -> Path:
    """A fresh ``.<name>.tmp-<pid>-<token>`` path next to ``path``."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(6)}")


def _fsync_file(path: Path) -> None:
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def _fsync_directory(directory: Path) -> None:
    """fsync a directory so a rename inside it is durable (silently skipped where unsupported)."""
    try:
        descriptor = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(descriptor)
    finally:
        os.close(descriptor)


@contextlib.contextmanager
def _atomic_target(path: PathLike) -> Iterator[Path]:
    """Yield a temporary path; on success fsync it and ``os.replace`` it onto ``path``, else delete it."""
    final_path = Path(path)
    final_path.parent.mkdir(parents=True, exist_ok=True)
    staging_path = temporary_path(final_path)
    try:
        yield staging_path
        _fsync_file(staging_path)
        os.replace(staging_path, final_path)
    except BaseException:
        with contextlib.suppress(OSError):
            staging_path.unlink()
        raise
    _fsync_directory(final_path.parent)


# --------------------------------------------------------------------------------------
# Writing and reading
# --------------------------------------------------------------------------------------


def write_artefact(
    path: PathLike,
    datasets: Mapping[str, Dataset | np.ndarray],
    provenance: Provenance,
    attrs: Mapping[str, Any] | None = None,
) -> str:
    """Atomically write an artefact and return its content digest.

    ``datasets`` maps "/"-separated names (groups are created) to arrays or :class:`Dataset`;
    ``attrs`` holds scalars, strings and small homogeneous lists (stored natively) or any other plain
    data (dicts, nested lists, None; stored as JSON).  Names starting with ``vfapipe_`` or
    ``provenance_`` are reserved.
    """
    arrays = {_validate_name(name): _dataset_array(value) for name, value in datasets.items()}
    units = {name: value.unit if isinstance(value, Dataset) else "" for name, value in datasets.items()}
    docs = {name: value.doc if isinstance(value, Dataset) else "" for name, value in datasets.items()}
    plain_attrs = to_plain_data(dict(attrs or {}))
    for name in plain_attrs:
        if name.startswith(_RESERVED_PREFIXES) or name == DIGEST_ATTR:
            raise ValueError(f"attribute name {name!r} is reserved")
    digest = content_digest(arrays, units, docs, plain_attrs)
    json_names = sorted(name for name, value in plain_attrs.items() if not _is_native_attr(value))

    if _VERIFIED:  # what this process read of the previous file at this path is no longer it
        resolved = str(Path(path).resolve())
        for identity in [key for key in _VERIFIED if key[0] == resolved]:
            del _VERIFIED[identity]
    with _atomic_target(path) as staging_path, h5py.File(staging_path, "x") as handle:
        for name in sorted(arrays):
            dataset = handle.create_dataset(name, data=arrays[name])
            dataset.attrs["unit"] = units[name]
            dataset.attrs["doc"] = docs[name]
        for name, value in plain_attrs.items():
            handle.attrs[name] = json.dumps(value) if name in json_names else _encode_attr(value)
        handle.attrs[JSON_ATTRS_ATTR] = json.dumps(json_names)
        handle.attrs[FORMAT_ATTR] = FORMAT_VERSION
        for name, value in _provenance_attrs(provenance).items():
            handle.attrs[name] = value
        handle.attrs[DIGEST_ATTR] = digest
        handle.attrs[COMPLETE_FLAG] = True
        handle.flush()
    return digest


def _open_complete(path: PathLike) -> h5py.File:
    """Open an artefact read-only and check its completion flag, raising :class:`ArtefactInvalid`."""
    artefact_path = Path(path)
    if not artefact_path.is_file():
        raise ArtefactInvalid(artefact_path, "missing")
    try:
        handle = h5py.File(artefact_path, "r")
    except Exception as error:  # any failure to open means the file is unusable
        raise ArtefactInvalid(
            artefact_path, f"not a readable HDF5 file ({type(error).__name__}: {error})"
        ) from error
    try:
        complete = handle.attrs.get(COMPLETE_FLAG, False)
        has_digest = DIGEST_ATTR in handle.attrs
    except Exception as error:  # damaged attribute heap
        handle.close()
        raise ArtefactInvalid(
            artefact_path, f"unreadable attributes ({type(error).__name__}: {error})"
        ) from error
    if not (isinstance(complete, bool | np.bool_) and bool(complete) and has_digest):
        handle.close()
        raise ArtefactInvalid(artefact_path, f"incomplete (no {COMPLETE_FLAG} flag)")
    return handle


def read_content_digest(path: PathLike) -> str:
    """The stored ``content_digest`` of a complete artefact (cheap: data is not read or verified)."""
    with _open_complete(path) as handle:
        return str(_decode_attr(handle.attrs[DIGEST_ATTR]))


def read_provenance(path: PathLike) -> Provenance:
    """The stored provenance of a complete artefact (cheap: data is not read or verified)."""
    identity = _file_identity(Path(path)) if _VERIFIED else None
    if identity is not None and identity in _VERIFIED:  # type: ignore[operator]
        return _VERIFIED[identity].provenance  # type: ignore[index]
    with _open_complete(path) as handle:
        try:
            return _provenance_from_attrs(handle.attrs)
        except Exception as error:
            raise ArtefactInvalid(path, f"bad provenance ({type(error).__name__}: {error})") from error


_VERIFIED: dict[tuple, Artefact] | None = None  # file identity -> artefact, inside reusing_verified_artefacts()


@contextlib.contextmanager
def reusing_verified_artefacts() -> Iterator[None]:
    """Inside the block, :func:`read_artefact` reads and verifies a file once and afterwards hands out copies of
    what it read, while the file is the same (path, inode, size, modification and change times); a file this
    process writes is read again. For one run of several stages (`vfa paper`, `vfa batch`) that read the same
    upstream artefacts many times; nested blocks share the outer one's memory."""
    global _VERIFIED
    if _VERIFIED is not None:
        yield
        return
    _VERIFIED = {}
    try:
        yield
    finally:
        _VERIFIED = None


def _file_identity(path: Path) -> tuple | None:
    try:
        stat = path.stat()
        return (str(path.resolve()), stat.st_ino, stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns)
    except OSError:
        return None


def _artefact_copy(artefact: Artefact, path: Path) -> Artefact:
    return Artefact({name: array.copy() for name, array in artefact.datasets.items()}, dict(artefact.units),
                    copy.deepcopy(artefact.attrs), artefact.provenance, artefact.digest, path, dict(artefact.docs))


def read_artefact(path: PathLike) -> Artefact:
    """Read and verify an artefact (recomputes the content digest); raises :class:`ArtefactInvalid`."""
    artefact_path = Path(path)
    identity = _file_identity(artefact_path) if _VERIFIED is not None else None
    if identity is not None and identity in _VERIFIED:  # type: ignore[operator]
        return _artefact_copy(_VERIFIED[identity], artefact_path)  # type: ignore[index]
    artefact = _read_and_verify(artefact_path)
    if identity is not None and _VERIFIED is not None:
        _VERIFIED[identity] = _artefact_copy(artefact, artefact_path)
    return artefact


def _read_and_verify(artefact_path: Path) -> Artefact:
    with _open_complete(artefact_path) as handle:
        try:
            datasets: dict[str, np.ndarray] = {}
            units: dict[str, str] = {}
            docs: dict[str, str] = {}

            def collect(name: str, item: Any) -> None:
                if isinstance(item, h5py.Dataset):
                    datasets[name] = np.asarray(item[()])
                    units[name] = str(_decode_attr(item.attrs.get("unit", "")))
                    docs[name] = str(_decode_attr(item.attrs.get("doc", "")))

            handle.visititems(collect)
            json_names = set(json.loads(_decode_attr(handle.attrs.get(JSON_ATTRS_ATTR, "[]"))))
            attrs = {
                name: json.loads(raw) if name in json_names else _decode_attr(raw)
                for name, raw in handle.attrs.items()
                if not name.startswith(_RESERVED_PREFIXES) and name != DIGEST_ATTR
            }
            provenance = _provenance_from_attrs(handle.attrs)
            stored_digest = str(_decode_attr(handle.attrs[DIGEST_ATTR]))
        except Exception as error:  # h5py raises OSError/KeyError/RuntimeError on damaged files
            raise ArtefactInvalid(artefact_path, f"unreadable ({type(error).__name__}: {error})") from error
    computed_digest = content_digest(datasets, units, docs, attrs)
    if computed_digest != stored_digest:
        raise ArtefactInvalid(
            artefact_path,
            f"content digest mismatch (stored {stored_digest[:12]}..., recomputed {computed_digest[:12]}...)",
        )
    return Artefact(datasets, units, attrs, provenance, stored_digest, artefact_path, docs)


# --------------------------------------------------------------------------------------
# Freshness and the stage runner
# --------------------------------------------------------------------------------------


def provenance_differences(stored: Provenance, wanted: Provenance) -> list[str]:
    """Human-readable reasons why ``stored`` does not satisfy ``wanted`` (empty if the keys match)."""
    reasons: list[str] = []
    if stored.stage != wanted.stage:
        reasons.append(f"stage changed ({stored.stage} -> {wanted.stage})")
    if stored.config_hash != wanted.config_hash:
        reasons.append("config changed")
    for name in sorted(set(stored.upstream) | set(wanted.upstream)):
        if name not in stored.upstream:
            reasons.append(f"upstream {name} added")
        elif name not in wanted.upstream:
            reasons.append(f"upstream {name} removed")
        elif stored.upstream[name] != wanted.upstream[name]:
            reasons.append(f"upstream {name} changed")
    if stored.code_version != wanted.code_version:
        reasons.append("code version changed")
    return reasons


def _assess(path: PathLike, provenance: Provenance) -> tuple[Artefact | None, str]:
    """The valid, fresh artefact at ``path`` (or None) and the reason; cheap provenance check first."""
    if not Path(path).is_file():
        return None, "missing"
    try:
        reasons = provenance_differences(read_provenance(path), provenance)
        if reasons:
            return None, ", ".join(reasons)
        return read_artefact(path), "up to date"
    except ArtefactInvalid as error:
        return None, f"corrupt: {error.reason}"


def check_fresh(path: PathLike, provenance: Provenance) -> tuple[bool, str]:
    """(True, "up to date") if ``path`` is a valid artefact with ``provenance``'s key, else (False, reason)."""
    artefact, reason = _assess(path, provenance)
    return artefact is not None, reason


def run_stage(
    name: str,
    path: PathLike,
    provenance: Provenance,
    compute: Callable[[], tuple[Mapping[str, Dataset | np.ndarray], Mapping[str, Any]]],
    force: bool = False,
    log: Callable[[str], None] = print,
) -> tuple[Artefact, bool]:
    """Reuse the artefact at ``path`` if fresh, else ``compute()`` -> (datasets, attrs) and write it.

    Returns (artefact, recomputed).  The returned artefact is always re-read and verified.
    """
    artefact_path = Path(path)
    artefact, reason = (None, "forced") if force else _assess(artefact_path, provenance)
    if artefact is not None:
        log(f"{name}: up to date, reusing {artefact_path}")
        record_stage_event(StageEvent(name, artefact_path, False, "up to date"))
        return artefact, False
    log(f"{name}: recomputing ({reason})")
    record_stage_event(StageEvent(name, artefact_path, True, reason))
    datasets, attrs = compute()
    write_artefact(artefact_path, datasets, provenance, attrs)
    return read_artefact(artefact_path), True


@dataclass(frozen=True)
class StageEvent:
    """One entry of the stage log: a cached stage (or sweep) was reused or recomputed, and why."""

    stage: str
    path: Path
    recomputed: bool
    reason: str

    def as_dict(self) -> dict[str, Any]:
        return {"stage": self.stage, "path": str(self.path), "recomputed": self.recomputed, "reason": self.reason}


_STAGE_LOGS: list[list[StageEvent]] = []


def record_stage_event(event: StageEvent) -> None:
    """Append ``event`` to every stage log opened by :func:`recording_stages` in this process."""
    for events in _STAGE_LOGS:
        events.append(event)


@contextlib.contextmanager
def recording_stages() -> Iterator[list[StageEvent]]:
    """The stage log of a block: every :func:`run_stage` decision (and sweep) made in this process inside it."""
    events: list[StageEvent] = []
    _STAGE_LOGS.append(events)
    try:
        yield events
    finally:
        _STAGE_LOGS.remove(events)


# --------------------------------------------------------------------------------------
# Housekeeping and JSON sidecars
# --------------------------------------------------------------------------------------


def _process_alive(pid: int) -> bool:
    """True if process ``pid`` exists and is not a zombie (unknown states count as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    with contextlib.suppress(OSError, IndexError):
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    return True


def remove_stale_temporaries(directory: PathLike) -> list[Path]:
    """Delete ``.*.tmp-<pid>-*`` files in ``directory`` whose writer process is dead; return them.

    Assumes writers run on this host (a temporary of a live writer on another host sharing the
    directory would look stale).
    """
    removed: list[Path] = []
    folder = Path(directory)
    if not folder.is_dir():
        return removed
    for candidate in sorted(folder.iterdir()):
        match = _TEMPORARY_PATTERN.match(candidate.name)
        if match is None or not candidate.is_file() or _process_alive(int(match["pid"])):
            continue
        with contextlib.suppress(FileNotFoundError):
            candidate.unlink()
            removed.append(candidate)
    return removed


def save_json_sidecar(path: PathLike, obj: Any) -> None:
    """Atomically write ``obj`` (plain data, numpy converted) as indented, key-sorted JSON."""
    text = json.dumps(to_plain_data(obj), indent=2, sort_keys=True) + "\n"
    with _atomic_target(path) as staging_path:
        descriptor = os.open(staging_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(descriptor, "w", encoding="utf-8") as handle:
            handle.write(text)
