"""What one run (`vfa paper`, `vfa batch`) keeps in memory or on disk between its stages, and that it never stands
in for a changed input: artefacts verified once per file identity inside :func:`reusing_verified_artefacts`, stage
code versions stored by the digest of all sources, YAML parsed once per text."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from vfapipe.config.loader import parse_yaml
from vfapipe.io import hashing
from vfapipe.io.artefacts import (
    ArtefactInvalid,
    Dataset,
    Provenance,
    read_artefact,
    read_provenance,
    reusing_verified_artefacts,
    write_artefact,
)
from vfapipe.io.hashing import stable_hash


def _provenance(tag: str = "a") -> Provenance:
    return Provenance(stage="trim", config_hash=stable_hash({"tag": tag}), upstream={}, code_version="test-code",
                      package_version="0.0.test", git_commit=None, created="2024-01-01T00:00:00+00:00")


def _write(path: Path, values: np.ndarray, tag: str = "a") -> None:
    write_artefact(path, {"state": Dataset(values, "rad", "(n,)")}, _provenance(tag), {"info": {"n": 1}})


def test_a_run_verifies_a_file_once_and_hands_out_copies(tmp_path, monkeypatch):
    import vfapipe.io.artefacts as artefacts

    path = tmp_path / "trim.h5"
    values = np.arange(6.0)
    _write(path, values)
    reads = []
    original = artefacts._read_and_verify
    monkeypatch.setattr(artefacts, "_read_and_verify", lambda p: reads.append(p) or original(p))
    with reusing_verified_artefacts():
        first = read_artefact(path)
        first["state"][:] = -1.0  # a caller's edit of its copy
        first.attrs["info"]["n"] = 99
        second = read_artefact(path)
        assert read_provenance(path) == _provenance()
        with reusing_verified_artefacts():  # nested: the same memory
            read_artefact(path)
    assert len(reads) == 1
    np.testing.assert_array_equal(second["state"], values)
    assert second.attrs["info"] == {"n": 1} and second.path == path
    read_artefact(path)  # outside a run: read and verified again
    assert len(reads) == 2


def test_a_run_reads_a_rewritten_or_replaced_file_again(tmp_path):
    path = tmp_path / "trim.h5"
    with reusing_verified_artefacts():
        _write(path, np.zeros(4))
        read_artefact(path)
        _write(path, np.ones(4), tag="b")  # a stage recomputed it
        np.testing.assert_array_equal(read_artefact(path)["state"], np.ones(4))
        assert read_provenance(path) == _provenance("b")
        other = tmp_path / "other.h5"
        _write(other, np.full(4, 2.0))
        os.replace(other, path)  # replaced behind the run's back
        np.testing.assert_array_equal(read_artefact(path)["state"], np.full(4, 2.0))
        path.unlink()
        with pytest.raises(ArtefactInvalid, match="missing"):
            read_artefact(path)


def test_stage_code_versions_are_stored_by_the_digest_of_all_sources(tmp_path, monkeypatch):
    store = tmp_path / "__pycache__" / hashing.CODE_VERSIONS_FILE
    monkeypatch.setattr(hashing, "_code_versions_path", lambda: store)
    root = "vfapipe.pipeline:stage_modes"
    hashing.clear_code_caches()
    try:
        computed = hashing.code_version(root)
        stored = json.loads(store.read_text())
        assert list(stored.values()) == [{root: computed}]
        hashing.clear_code_caches()
        parsed = []
        monkeypatch.setattr(hashing, "dependency_closure", lambda *roots: parsed.append(roots) or ())
        assert hashing.code_version(root) == computed and parsed == []  # a new process: read, not parsed
        monkeypatch.undo()
        monkeypatch.setattr(hashing, "_code_versions_path", lambda: store)
        original = hashing.source_bytes
        mesh = hashing.module_files()["vfapipe.structure.mesh"]
        monkeypatch.setattr(hashing, "source_bytes", lambda p: original(p) + (b"\n# edited\n" if p == mesh else b""))
        hashing.clear_code_caches()
        edited = hashing.code_version(root)
        assert edited != computed  # an edit of a module the stage imports: a new version, not the stored one
        assert len(json.loads(store.read_text())) == 2
    finally:
        monkeypatch.undo()
        hashing.clear_code_caches()


def test_yaml_text_is_parsed_once_and_each_caller_gets_its_own_copy():
    text = "a: {b: [1, 2]}\n"
    first = parse_yaml(text)
    first["a"]["b"].append(3)
    assert parse_yaml(text) == {"a": {"b": [1, 2]}}
