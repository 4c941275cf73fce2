"""Tests of the artefact cache: hashing, atomic HDF5 round trips, freshness, corruption and kill safety."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pickle
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import vfapipe
from vfapipe.io.artefacts import (
    ArtefactInvalid,
    Dataset,
    Provenance,
    check_fresh,
    read_artefact,
    read_provenance,
    remove_stale_temporaries,
    run_stage,
    save_json_sidecar,
    write_artefact,
)
from vfapipe.io.hashing import code_version, file_digest, git_commit, source_digest, stable_hash

# --------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------


def _provenance(stage: str = "trim", config: object = None, upstream: dict | None = None) -> Provenance:
    return Provenance(
        stage=stage,
        config_hash=stable_hash(config if config is not None else {"speed": 25.0}),
        upstream=dict(upstream or {}),
        code_version="test-code",
        package_version="0.0.test",
        git_commit=None,
        created="2024-01-01T00:00:00+00:00",
    )


def _temporaries(directory: Path) -> list[Path]:
    return sorted(directory.glob(".*.tmp-*"))


@dataclasses.dataclass(frozen=True)
class _Section:
    speed: float
    altitude: float


class _CountingCompute:
    """A stage compute function that records how often it ran."""

    def __init__(self, values: np.ndarray) -> None:
        self.values = values
        self.calls = 0

    def __call__(self) -> tuple[dict, dict]:
        self.calls += 1
        return {"trim/state": Dataset(self.values, "rad", "trim state (n,)")}, {"iterations": 7}


# --------------------------------------------------------------------------------------
# hashing.py
# --------------------------------------------------------------------------------------


def test_stable_hash_is_sha256_of_canonical_json() -> None:
    # Reference: canonical JSON written by hand (sorted keys, no spaces, float repr).
    expected = hashlib.sha256(b'{"a":[1,2],"b":0.1,"c":{"x":true,"y":null}}').hexdigest()
    assert stable_hash({"c": {"y": None, "x": True}, "b": 0.1, "a": (1, 2)}) == expected
    assert stable_hash({"b": 0.1, "a": [1, 2], "c": {"x": True, "y": None}}) == expected


def test_stable_hash_converts_numpy_and_dataclasses() -> None:
    plain = {"speed": 25.0, "gains": [[1.0, 2.0], [3.0, 4.0]], "n": 3}
    converted = {"speed": np.float64(25.0), "gains": np.array([[1.0, 2.0], [3.0, 4.0]]), "n": np.int32(3)}
    assert stable_hash(converted) == stable_hash(plain)
    assert stable_hash(_Section(25.0, 1000.0)) == stable_hash({"altitude": 1000.0, "speed": 25.0})


def test_stable_hash_distinguishes_values() -> None:
    assert stable_hash({"x": 1}) != stable_hash({"x": 1.0})
    assert stable_hash({"x": 1}) != stable_hash({"x": True})
    assert stable_hash({"x": 0.1 + 0.2}) != stable_hash({"x": 0.3})  # repr keeps all 17 digits
    assert stable_hash({"x": 0.3}) == hashlib.sha256(b'{"x":0.3}').hexdigest()
    with pytest.raises(TypeError):
        stable_hash({"x": object()})


def test_file_digest_matches_hashlib(tmp_path: Path) -> None:
    payload = np.random.default_rng(0).bytes(3 * (1 << 20) + 17)  # spans several 1 MiB read chunks
    path = tmp_path / "blob.bin"
    path.write_bytes(payload)
    assert file_digest(path) == hashlib.sha256(payload).hexdigest()


def test_source_digest_tracks_python_sources_only(tmp_path: Path) -> None:
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "b.py").write_text("y = 2\n")
    reference = source_digest(package)
    (package / "notes.txt").write_text("ignored")
    (package / "sub" / "__pycache__").mkdir()
    (package / "sub" / "__pycache__" / "b.py").write_text("ignored")
    assert source_digest(package) == reference
    (package / "sub" / "b.py").write_text("y = 3\n")
    assert source_digest(package) != reference
    (package / "sub" / "b.py").write_text("y = 2\n")
    assert source_digest(package) == reference
    (package / "sub" / "b.py").rename(package / "sub" / "c.py")
    assert source_digest(package) != reference


def test_code_version_combines_version_and_installed_sources() -> None:
    version = code_version()
    assert re.fullmatch(re.escape(vfapipe.__version__) + r"\+[0-9a-f]{16}", version)
    assert version.split("+")[1] == source_digest(Path(vfapipe.__file__).parent)[:16]
    assert code_version() is version  # cached per process


def test_git_commit_reads_head_and_never_fails(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    uncached = git_commit.__wrapped__
    assert uncached(tmp_path) is None  # not a checkout
    if shutil.which("git") is None:
        pytest.skip("git executable not available")
    repo = tmp_path / "repo"
    repo.mkdir()
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.org"]
    subprocess.run([*git, "init", "-q"], check=True)
    assert uncached(repo) is None  # repository without commits
    subprocess.run([*git, "commit", "-q", "--allow-empty", "-m", "init"], check=True)
    head = subprocess.run([*git, "rev-parse", "HEAD"], check=True, capture_output=True, text=True)
    assert uncached(repo) == head.stdout.strip()
    monkeypatch.setenv("PATH", str(tmp_path / "no-such-bin"))
    assert uncached(repo) is None  # git missing


# --------------------------------------------------------------------------------------
# Round trip
# --------------------------------------------------------------------------------------


def test_round_trip_datasets_units_attrs_groups(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    datasets = {
        "structure/modes/velocity_modes": Dataset(
            rng.standard_normal((4, 6, 3)), "1", "phi1 (node, dof, mode)"
        ),
        "structure/frequencies": Dataset(np.array([1.5, 7.25, 19.0]), "rad/s", "natural frequencies (mode,)"),
        "gamma1": rng.standard_normal((3, 3, 3)).astype(np.float32),
        "node_ids": np.arange(5, dtype=np.int32),
        "eigenvalues": np.array([-0.1 + 2.0j, -0.1 - 2.0j]),
        "mask": np.array([True, False, True]),
        "mass": np.float64(12.5),
        "empty": np.zeros((0, 3)),
        "big_endian": np.arange(4, dtype=">f8"),
    }
    attrs = {
        "n_modes": 3,
        "speed": 25.0,
        "converged": True,
        "solver": "newton",
        "weights": [1.0, 0.5],
        "ids": [3, 4],
        "labels": ["x", "y"],
        "mixed": [1, 2.5],
        "nested": {"tolerance": 1e-9, "history": [[1, 2], [3]]},
        "nothing": None,
    }
    provenance = _provenance(stage="build-model", upstream={"config.yaml": "ab" * 32})
    path = tmp_path / "out" / "nested" / "modes.h5"
    written_digest = write_artefact(path, datasets, provenance, attrs)

    artefact = read_artefact(path)
    assert set(artefact.datasets) == set(datasets)
    for name, value in datasets.items():
        expected = np.asarray(value.value if isinstance(value, Dataset) else value)
        assert artefact[name].shape == expected.shape
        assert artefact[name].dtype == expected.dtype.newbyteorder("=")
        np.testing.assert_array_equal(artefact[name], expected)
    assert artefact.units["structure/frequencies"] == "rad/s"
    assert artefact.docs["structure/modes/velocity_modes"] == "phi1 (node, dof, mode)"
    assert artefact.units["gamma1"] == ""
    assert artefact.attrs == attrs
    assert type(artefact.attrs["n_modes"]) is int and type(artefact.attrs["converged"]) is bool
    assert artefact.provenance == provenance
    assert artefact.digest == written_digest
    assert artefact.path == path
    assert read_provenance(path) == provenance
    assert _temporaries(path.parent) == []

    with h5py.File(path, "r") as handle:  # layout as seen by any HDF5 reader
        assert isinstance(handle["structure"]["modes"], h5py.Group)
        assert handle["structure/frequencies"].attrs["unit"] == "rad/s"
        assert bool(handle.attrs["vfapipe_complete"]) is True
        assert handle.attrs["content_digest"] == written_digest
        assert handle.attrs["provenance_stage"] == "build-model"
        assert list(handle.attrs["weights"]) == [1.0, 0.5]


def test_content_digest_depends_on_content_not_on_provenance(tmp_path: Path) -> None:
    data = {"x": Dataset(np.arange(6.0).reshape(2, 3), "m")}
    digest = write_artefact(tmp_path / "a.h5", data, _provenance(config={"v": 1}), {"k": 1})
    assert (
        write_artefact(tmp_path / "b.h5", data, _provenance(stage="other", config={"v": 2}), {"k": 1})
        == digest
    )
    variants = [
        ({"x": Dataset(np.arange(6.0).reshape(2, 3), "mm")}, {"k": 1}),  # unit
        ({"x": Dataset(np.arange(6.0).reshape(3, 2), "m")}, {"k": 1}),  # shape
        ({"x": Dataset(np.arange(6).reshape(2, 3), "m")}, {"k": 1}),  # dtype
        ({"y": Dataset(np.arange(6.0).reshape(2, 3), "m")}, {"k": 1}),  # name
        (data, {"k": 2}),  # attrs
    ]
    for index, (datasets, attrs) in enumerate(variants):
        assert write_artefact(tmp_path / f"v{index}.h5", datasets, _provenance(), attrs) != digest


def test_write_rejects_reserved_names_and_unsupported_dtypes(tmp_path: Path) -> None:
    path = tmp_path / "bad.h5"
    with pytest.raises(ValueError, match="reserved"):
        write_artefact(path, {"x": np.zeros(2)}, _provenance(), {"vfapipe_complete": True})
    with pytest.raises(ValueError, match="reserved"):
        write_artefact(path, {"x": np.zeros(2)}, _provenance(), {"content_digest": "0"})
    with pytest.raises(TypeError, match="dtype"):
        write_artefact(path, {"x": np.array(["a", "b"])}, _provenance())
    with pytest.raises(ValueError, match="invalid dataset name"):
        write_artefact(path, {"a//b": np.zeros(2)}, _provenance())
    assert list(tmp_path.iterdir()) == []


def test_failed_write_removes_temporary_and_keeps_previous_version(tmp_path: Path) -> None:
    path = tmp_path / "rom.h5"
    write_artefact(path, {"a": np.ones(3)}, _provenance(config={"v": "old"}))
    with pytest.raises(Exception):  # noqa: B017 -- h5py cannot put "a/b" below the dataset "a"
        write_artefact(path, {"a": np.zeros(3), "a/b": np.zeros(2)}, _provenance(config={"v": "new"}))
    assert list(tmp_path.iterdir()) == [path]
    artefact = read_artefact(path)
    np.testing.assert_array_equal(artefact["a"], np.ones(3))
    assert artefact.provenance.config_hash == stable_hash({"v": "old"})


# --------------------------------------------------------------------------------------
# Provenance and freshness
# --------------------------------------------------------------------------------------


def test_provenance_make_records_hashes(tmp_path: Path) -> None:
    modes_path = tmp_path / "modes.h5"
    modes_digest = write_artefact(modes_path, {"phi": np.eye(3)}, _provenance(stage="build-model"))
    section = {"n_modes": 3, "damping": 0.02}
    provenance = Provenance.make("assemble", section, {"modes.h5": modes_path})
    assert provenance.stage == "assemble"
    assert provenance.config_hash == stable_hash(section)
    assert provenance.upstream == {"modes.h5": modes_digest}
    assert provenance.upstream["modes.h5"] == read_artefact(modes_path).digest
    assert provenance.code_version == code_version()
    assert provenance.package_version == vfapipe.__version__
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", provenance.created)
    assert provenance.key() == (
        "assemble",
        stable_hash(section),
        (("modes.h5", modes_digest),),
        code_version(),
    )
    later = dataclasses.replace(provenance, created="2099-01-01T00:00:00+00:00", git_commit="f" * 40)
    assert later.key() == provenance.key()  # recorded-only fields do not decide freshness
    with pytest.raises(ArtefactInvalid, match="missing"):
        Provenance.make("assemble", section, {"modes.h5": tmp_path / "absent.h5"})


def test_freshness_reasons(tmp_path: Path) -> None:
    modes_path = tmp_path / "modes.h5"
    intrinsic_path = tmp_path / "intrinsic.h5"
    section = {"n_modes": 3}
    write_artefact(modes_path, {"phi": np.eye(3)}, _provenance(stage="build-model"))
    provenance = Provenance.make("assemble", section, {"modes.h5": modes_path})

    assert check_fresh(intrinsic_path, provenance) == (False, "missing")
    write_artefact(intrinsic_path, {"gamma1": np.zeros((3, 3, 3))}, provenance)
    assert check_fresh(intrinsic_path, provenance) == (True, "up to date")
    # A new run with nothing changed (new timestamp) is still fresh.
    assert check_fresh(
        intrinsic_path, Provenance.make("assemble", dict(section), {"modes.h5": modes_path})
    ) == (
        True,
        "up to date",
    )
    # Config section changed.
    changed_config = Provenance.make("assemble", {"n_modes": 4}, {"modes.h5": modes_path})
    assert check_fresh(intrinsic_path, changed_config) == (False, "config changed")
    # Code version changed.
    changed_code = dataclasses.replace(provenance, code_version="0.1.0+0000000000000000")
    assert check_fresh(intrinsic_path, changed_code) == (False, "code version changed")
    # Upstream rewritten with identical content (new provenance timestamp): still fresh.
    write_artefact(modes_path, {"phi": np.eye(3)}, _provenance(stage="build-model", config={"rerun": 1}))
    assert check_fresh(intrinsic_path, Provenance.make("assemble", section, {"modes.h5": modes_path}))[0]
    # Upstream content changed.
    write_artefact(modes_path, {"phi": 2.0 * np.eye(3)}, _provenance(stage="build-model"))
    changed_upstream = Provenance.make("assemble", section, {"modes.h5": modes_path})
    assert check_fresh(intrinsic_path, changed_upstream) == (False, "upstream modes.h5 changed")
    both = dataclasses.replace(changed_upstream, config_hash=stable_hash({"n_modes": 4}))
    assert check_fresh(intrinsic_path, both) == (False, "config changed, upstream modes.h5 changed")


# --------------------------------------------------------------------------------------
# Corruption
# --------------------------------------------------------------------------------------


def _write_trim(path: Path, provenance: Provenance) -> np.ndarray:
    values = np.random.default_rng(2).standard_normal(131072)  # 1 MiB of float64
    write_artefact(
        path, {"trim/state": Dataset(values, "rad", "trim state (n,)")}, provenance, {"iterations": 7}
    )
    return values


def test_truncated_artefact_is_invalid_and_recomputed(tmp_path: Path) -> None:
    path = tmp_path / "trim.h5"
    provenance = _provenance()
    values = _write_trim(path, provenance)
    size = path.stat().st_size
    with open(path, "r+b") as handle:
        handle.truncate(size // 2)
    with pytest.raises(ArtefactInvalid) as caught:
        read_artefact(path)
    assert str(path) in str(caught.value)
    fresh, reason = check_fresh(path, provenance)
    assert not fresh and reason.startswith("corrupt: ")

    messages: list[str] = []
    compute = _CountingCompute(values)
    artefact, recomputed = run_stage("trim", path, provenance, compute, log=messages.append)
    assert recomputed and compute.calls == 1
    assert messages == [f"trim: recomputing ({reason})"]
    np.testing.assert_array_equal(artefact["trim/state"], values)
    assert path.stat().st_size == size
    assert check_fresh(path, provenance) == (True, "up to date")


def test_flipped_data_byte_is_detected_and_recomputed(tmp_path: Path) -> None:
    path = tmp_path / "trim.h5"
    provenance = _provenance()
    values = _write_trim(path, provenance)
    with h5py.File(path, "r") as handle:
        dataset = handle["trim/state"]
        offset = dataset.id.get_offset()
        assert offset is not None  # contiguous storage
        flip_at = offset + dataset.id.get_storage_size() // 2
    with open(path, "r+b") as handle:
        handle.seek(flip_at)
        original = handle.read(1)[0]
        handle.seek(flip_at)
        handle.write(bytes([original ^ 0x01]))
    with pytest.raises(ArtefactInvalid, match="content digest mismatch"):
        read_artefact(path)
    # The provenance attributes are intact, so only full verification can catch this.
    assert read_provenance(path) == provenance
    assert check_fresh(path, provenance)[1].startswith("corrupt: content digest mismatch")

    compute = _CountingCompute(values)
    artefact, recomputed = run_stage("trim", path, provenance, compute, log=lambda message: None)
    assert recomputed and compute.calls == 1
    np.testing.assert_array_equal(artefact["trim/state"], values)
    read_artefact(path)


def test_non_hdf5_and_incomplete_files_are_invalid(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.h5"
    garbage.write_text("not an HDF5 file")
    with pytest.raises(ArtefactInvalid, match="not a readable HDF5 file"):
        read_artefact(garbage)
    incomplete = tmp_path / "incomplete.h5"
    with h5py.File(incomplete, "w") as handle:
        handle["x"] = np.zeros(3)
    with pytest.raises(ArtefactInvalid, match="incomplete"):
        read_artefact(incomplete)
    with pytest.raises(ArtefactInvalid, match="missing"):
        read_artefact(tmp_path / "absent.h5")
    error = ArtefactInvalid(incomplete, "incomplete")
    assert str(error) == f"invalid artefact {incomplete}: incomplete"
    restored = pickle.loads(pickle.dumps(error))  # crosses joblib worker boundaries
    assert (restored.path, restored.reason) == (incomplete, "incomplete")


# --------------------------------------------------------------------------------------
# run_stage
# --------------------------------------------------------------------------------------


def test_run_stage_reuses_fresh_and_recomputes_stale(tmp_path: Path) -> None:
    path = tmp_path / "trim.h5"
    values = np.linspace(0.0, 1.0, 5)
    compute = _CountingCompute(values)
    messages: list[str] = []

    first, recomputed = run_stage("trim", path, _provenance(), compute, log=messages.append)
    assert recomputed and compute.calls == 1 and messages == ["trim: recomputing (missing)"]
    assert first.attrs == {"iterations": 7} and first.units == {"trim/state": "rad"}

    second, recomputed = run_stage("trim", path, _provenance(), compute, log=messages.append)
    assert not recomputed and compute.calls == 1
    assert messages[-1] == f"trim: up to date, reusing {path}"
    assert second.digest == first.digest
    np.testing.assert_array_equal(second["trim/state"], values)

    _, recomputed = run_stage("trim", path, _provenance(), compute, force=True, log=messages.append)
    assert recomputed and compute.calls == 2 and messages[-1] == "trim: recomputing (forced)"

    new_config = _provenance(config={"speed": 30.0})
    third, recomputed = run_stage("trim", path, new_config, compute, log=messages.append)
    assert recomputed and compute.calls == 3 and messages[-1] == "trim: recomputing (config changed)"
    assert third.provenance == new_config


# --------------------------------------------------------------------------------------
# Temporaries, sidecars and the kill test
# --------------------------------------------------------------------------------------


def test_remove_stale_temporaries_keeps_live_writers(tmp_path: Path) -> None:
    finished = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    dead_pid = int(finished.stdout)
    stale = tmp_path / f".rom.h5.tmp-{dead_pid}-0a1b2c"
    live = tmp_path / f".rom.h5.tmp-{os.getpid()}-3d4e5f"
    unrelated = [
        tmp_path / "rom.h5",
        tmp_path / f".hidden-{dead_pid}",
        tmp_path / f"rom.h5.tmp-{dead_pid}-00",
    ]
    for path in [stale, live, *unrelated]:
        path.write_bytes(b"partial")
    assert remove_stale_temporaries(tmp_path) == [stale]
    assert sorted(tmp_path.iterdir()) == sorted([live, *unrelated])
    assert remove_stale_temporaries(tmp_path / "absent") == []


def test_save_json_sidecar_is_atomic_and_converts_numpy(tmp_path: Path) -> None:
    path = tmp_path / "summary" / "trim.json"
    save_json_sidecar(path, {"speed": np.float64(25.0), "state": np.arange(3), "ok": np.bool_(True)})
    assert json.loads(path.read_text()) == {"speed": 25.0, "state": [0, 1, 2], "ok": True}
    save_json_sidecar(path, {"speed": 30.0})
    assert json.loads(path.read_text()) == {"speed": 30.0}
    assert list(path.parent.iterdir()) == [path]


_KILL_CHILD = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    import numpy as np
    from vfapipe.io.artefacts import Provenance, write_artefact
    provenance = Provenance(stage="reduce", config_hash="new", upstream={}, code_version="test")
    write_artefact(Path(sys.argv[1]), {"big": np.ones(25_000_000)}, provenance)  # 200 MB
    """
)
_KILL_DATA_BYTES = 25_000_000 * 8


@pytest.mark.parametrize("previous_version", [False, True], ids=["no-previous", "previous-valid"])
def test_sigkill_during_write_leaves_no_partial_artefact(tmp_path: Path, previous_version: bool) -> None:
    path = tmp_path / "rom.h5"
    old_provenance = Provenance(stage="reduce", config_hash="old", upstream={}, code_version="test")
    if previous_version:
        write_artefact(path, {"big": np.full(4, 3.0)}, old_provenance)
    child = subprocess.Popen([sys.executable, "-c", _KILL_CHILD, str(path)])
    temporary = None
    try:
        deadline = time.monotonic() + 20.0
        while temporary is None and time.monotonic() < deadline and child.poll() is None:
            for candidate in tmp_path.glob(f".rom.h5.tmp-{child.pid}-*"):
                try:
                    size = candidate.stat().st_size
                except FileNotFoundError:  # already renamed onto the final path
                    continue
                # Data are written before the completion flag, so a short file is certainly incomplete.
                if size < _KILL_DATA_BYTES:
                    temporary = candidate
            if temporary is None:
                time.sleep(0.001)
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    assert temporary is not None, "the writer finished or failed before its temporary file was seen"
    assert child.returncode == -signal.SIGKILL

    if previous_version:
        artefact = read_artefact(path)
        assert artefact.provenance == old_provenance
        np.testing.assert_array_equal(artefact["big"], np.full(4, 3.0))
    else:
        assert not path.exists()
        assert check_fresh(path, old_provenance) == (False, "missing")
    assert temporary.exists()
    with pytest.raises(ArtefactInvalid):
        read_artefact(temporary)
    assert remove_stale_temporaries(tmp_path) == [temporary]
    assert _temporaries(tmp_path) == []
    assert path.exists() == previous_version
