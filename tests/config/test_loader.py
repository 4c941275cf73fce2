"""Tests of the typed-config loader, --set overrides and cross-field validation."""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.config.malformed_cases import MALFORMED_CASES, apply_case
from vfapipe.config.errors import ConfigError
from vfapipe.config.loader import (
    apply_overrides,
    config_from_raw,
    config_section_dict,
    describe_bounds,
    from_dict,
    load_config,
    load_raw,
    node_names_of,
    parse_yaml,
    segment_end_name,
    validate_model,
)
from vfapipe.config.schema import (
    BoundaryConfig,
    FlightConfig,
    LumpedMassConfig,
    ModelConfig,
    ModesConfig,
    SectionConfig,
    SegmentConfig,
)

CANTILEVER = Path(__file__).parents[2] / "configs" / "cantilever.yaml"


@pytest.fixture()
def raw() -> dict[str, Any]:
    return load_raw(CANTILEVER)


def _error(func: Any, *args: Any) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        func(*args)
    return info.value


def _wing_raw() -> dict[str, Any]:
    """A free flying wing: rigid centre pod, two flexible wings with flaps, engines and channels."""
    section = {"mass_per_length": 2.0, "EA": 1e8, "GA2": 1e8, "GA3": 1e8, "GJ": 1e5, "EI2": 1e6, "EI3": 1e7}
    wing = {"n_elements": 4, "section": "wing", "length": 12.0, "aero": {"chord": 1.8}}
    return {
        "name": "wing",
        "structure": {
            "boundary": {"kind": "free"},
            "sections": {"wing": section},
            "segments": [
                {
                    "name": "pod",
                    "start": "root",
                    "n_elements": 1,
                    "section": "wing",
                    "direction": [0, 0, -1],
                    "length": 1.0,
                    "rigid": True,
                },
                {
                    **wing,
                    "name": "right",
                    "start": "root",
                    "side": "right",
                    "dihedral_deg": 10.0,
                    "node_names": {2: "right_mid"},
                    "aero": {"chord": 1.8, "flap": {"name": "right_flap"}},
                },
                {
                    **wing,
                    "name": "left",
                    "start": "root",
                    "side": "left",
                    "dihedral_deg": 10.0,
                    "aero": {"chord": 1.8, "flap": {"name": "left_flap"}},
                },
                {
                    "name": "fin",
                    "start": "right_mid",
                    "n_elements": 2,
                    "section": "wing",
                    "end": [6.0, 0.0, 2.0],
                },
            ],
        },
        "masses": {
            "pod": {"node": "pod_end", "mass_kg": 10.0, "inertia_kgm2": [[1, 0.1, 0], [0.1, 2, 0], [0, 0, 3]]}
        },
        "engines": {"left": {"node": "left_end"}, "right": {"node": "right_end", "direction": [0, 1, 0]}},
        "inputs": {
            "elevator": {"unit": "rad", "flaps": {"right_flap": 1.0, "left_flap": 1.0}},
            "thrust": {"unit": "N", "engines": {"left": 0.5, "right": 0.5}},
        },
    }


# --------------------------------------------------------------------------------------
# The shipped example and the overrides used by the structural tests
# --------------------------------------------------------------------------------------


def test_cantilever_loads_with_its_values() -> None:
    cfg = load_config(CANTILEVER)
    seg = cfg.structure.segments[0]
    section = cfg.structure.sections["uniform"]
    assert cfg.name == "cantilever"
    assert (seg.name, seg.start, seg.n_elements, seg.length, seg.end_name) == (
        "beam",
        "root",
        20,
        10.0,
        "tip",
    )
    assert seg.direction == [1.0, 0.0, 0.0] and seg.node_names == {10: "mid"}
    # `EA: 1.0e9` is a string for plain PyYAML; the strict loader reads it as a float
    assert isinstance(section.EA, float) and section.EA == 1.0e9
    assert (section.GJ, section.EI2, section.EI3, section.mass_per_length) == (1.0e4, 1.0e4, 1.0e4, 1.0)
    assert section.inertia_per_length == [0.1, 0.0, 0.0]
    assert cfg.structure.boundary == BoundaryConfig(kind="clamped", node="root")
    assert cfg.loads[0].kind == "dead" and cfg.loads[0].force_N == [0.0, 0.0, 0.0]
    assert cfg.modes.n_modes == 70
    assert cfg.flight.air_density == 1.225  # schema default, not in the file
    assert cfg.masses == {} and cfg.inputs == {}


def test_cantilever_overrides_take_effect() -> None:
    cfg = load_config(
        CANTILEVER, ["loads.0.kind=follower", "loads.0.force_N=[0,0,-1000]", "modes.n_modes=30"]
    )
    assert cfg.loads[0].kind == "follower"
    assert cfg.loads[0].force_N == [0.0, 0.0, -1000.0]
    assert all(isinstance(f, float) for f in cfg.loads[0].force_N)
    assert cfg.modes.n_modes == 30 and isinstance(cfg.modes.n_modes, int)
    # later overrides win
    assert load_config(CANTILEVER, ["modes.n_modes=30", "modes.n_modes=12"]).modes.n_modes == 12


def test_node_names_of_cantilever_and_branched_wing() -> None:
    assert node_names_of(load_config(CANTILEVER)) == ["root", "mid", "tip"]
    wing = config_from_raw(_wing_raw())
    assert node_names_of(wing) == ["root", "pod_end", "right_mid", "right_end", "left_end", "fin_end"]
    assert segment_end_name(wing.structure.segments[0]) == "pod_end"


def test_branched_wing_is_valid() -> None:
    cfg = config_from_raw(_wing_raw())
    assert cfg.structure.segments[3].end == [6.0, 0.0, 2.0] and cfg.structure.segments[3].length is None
    assert cfg.masses["pod"].inertia_kgm2 == [[1.0, 0.1, 0.0], [0.1, 2.0, 0.0], [0.0, 0.0, 3.0]]
    assert cfg.inputs["thrust"].engines == {"left": 0.5, "right": 0.5}
    assert cfg.structure.segments[1].aero is not None and cfg.structure.segments[1].aero.elastic_axis == 0.25


# --------------------------------------------------------------------------------------
# Malformed cases (shared with the CLI tests)
# --------------------------------------------------------------------------------------


def test_malformed_table_is_complete() -> None:
    ids = [case_id for case_id, _, _ in MALFORMED_CASES]
    assert len(ids) >= 20 and len(set(ids)) == len(ids)


@pytest.mark.parametrize(
    ("case_id", "mutation", "expected_path"), MALFORMED_CASES, ids=[c[0] for c in MALFORMED_CASES]
)
def test_malformed_case_raises_with_path(
    raw: dict[str, Any], case_id: str, mutation: Any, expected_path: str
) -> None:
    edited, overrides = apply_case(raw, mutation)
    err = _error(config_from_raw, edited, overrides)
    assert expected_path in err.path, f"{case_id}: {err}"
    text = str(err)
    assert text.startswith(f"config error at {err.path}: ") and "\n" not in text and err.message in text


def test_malformed_case_also_fails_through_load_config(tmp_path: Path) -> None:
    """Override cases fail identically through load_config (the CLI path)."""
    err = _error(load_config, CANTILEVER, ["structure.segments.0.length=-3"])
    assert str(err) == (
        "config error at structure.segments[0].length: expected a number > 0 (m), got -3.0 — fix: use a value > 0"
    )


# --------------------------------------------------------------------------------------
# Files and YAML
# --------------------------------------------------------------------------------------


def test_missing_file_names_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    err = _error(load_config, missing)
    assert err.path == str(missing) and "not found" in err.message


def test_unparsable_yaml_names_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nstructure: [1, 2\n")
    err = _error(load_config, bad)
    assert err.path == str(bad) and "invalid YAML" in err.message and "line 3" in err.message


def test_non_mapping_yaml_and_duplicate_keys(tmp_path: Path) -> None:
    listing = tmp_path / "list.yaml"
    listing.write_text("- 1\n- 2\n")
    assert "mapping" in _error(load_config, listing).message
    duplicate = tmp_path / "dup.yaml"
    duplicate.write_text("name: a\nname: b\n")
    err = _error(load_config, duplicate)
    assert "duplicate key 'name'" in err.message and "line 2" in err.message


def test_strict_yaml_scalars() -> None:
    parsed = parse_yaml(
        "a: 1e9\nb: 1.0e9\nc: -2.5E-3\nd: yes\ne: on\nf: true\ng: False\nh: 12\ni: .5e1\nj: 1_000"
    )
    assert parsed == {
        "a": 1e9,
        "b": 1e9,
        "c": -2.5e-3,
        "d": "yes",
        "e": "on",
        "f": True,
        "g": False,
        "h": 12,
        "i": 5.0,
        "j": 1000,
    }
    assert isinstance(parsed["a"], float) and isinstance(parsed["h"], int)


# --------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------


def test_apply_overrides_parses_values_and_does_not_mutate(raw: dict[str, Any]) -> None:
    original = copy.deepcopy(raw)
    result = apply_overrides(
        raw, ["loads.0.force_N=[0,0,-1000]", "flight.speed=1e4", "loads.0.kind=follower"]
    )
    assert raw == original
    assert result["loads"][0]["force_N"] == [0, 0, -1000]
    assert result["flight"]["speed"] == 1.0e4 and isinstance(result["flight"]["speed"], float)
    assert result["loads"][0]["kind"] == "follower"


def test_apply_overrides_creates_missing_mappings() -> None:
    result = apply_overrides({"name": "x"}, ["masses.pod.node=tip", "masses.pod.mass_kg=2", "a.b.c=null"])
    assert result == {"name": "x", "masses": {"pod": {"node": "tip", "mass_kg": 2}}, "a": {"b": {"c": None}}}
    # a null intermediate value is replaced by a mapping
    assert apply_overrides({"flight": None}, ["flight.speed=3"]) == {"flight": {"speed": 3}}


def test_apply_overrides_reuses_integer_keys(raw: dict[str, Any]) -> None:
    result = apply_overrides(
        raw, ["structure.segments.0.node_names.10=centre", "structure.segments.0.node_names.5=q"]
    )
    assert result["structure"]["segments"][0]["node_names"] == {10: "centre", "5": "q"}
    cfg = config_from_raw(result)
    assert cfg.structure.segments[0].node_names == {10: "centre", 5: "q"}
    assert node_names_of(cfg) == ["root", "q", "centre", "tip"]


@pytest.mark.parametrize(
    ("override", "path", "fragment"),
    [
        ("loads.1.kind=dead", "loads[1]", "index 1 is past the end of loads (1 entries)"),
        ("loads.first.kind=dead", "loads.first.kind=dead", "not a list index"),
        ("name.sub=1", "name.sub=1", "cannot descend into name"),
        ("noequals", "noequals", "expected dotted.path=VALUE"),
        ("=5", "=5", "expected dotted.path=VALUE"),
        ("loads.0.force_N=[0, 0", "loads.0.force_N=[0, 0", "not valid YAML"),
    ],
)
def test_bad_overrides(raw: dict[str, Any], override: str, path: str, fragment: str) -> None:
    err = _error(apply_overrides, raw, [override])
    assert err.path == path and fragment in err.message


# --------------------------------------------------------------------------------------
# Typed conversion
# --------------------------------------------------------------------------------------


def test_float_conversion() -> None:
    flight = from_dict(FlightConfig, {"speed": 3, "air_density": "1e-1", "gravity": 9.81})
    assert flight == FlightConfig(speed=3.0, air_density=0.1, gravity=9.81) and isinstance(
        flight.speed, float
    )
    unit_err = _error(from_dict, FlightConfig, {"speed": "12 m/s"}, "flight")
    assert unit_err.path == "flight.speed"
    assert "give a plain number in m/s, units are fixed by the schema" in unit_err.message
    assert unit_err.hint == "write 12"
    assert (
        "expected a number >= 0 (m/s), got true" in _error(from_dict, FlightConfig, {"speed": True}).message
    )
    assert "got -1.0" in _error(from_dict, FlightConfig, {"speed": -1}).message
    assert "finite" in _error(from_dict, FlightConfig, {"speed": float("nan")}).message
    assert "finite" in _error(from_dict, FlightConfig, {"speed": "-inf"}).message
    assert "finite" in _error(from_dict, FlightConfig, {"speed": 10**400}).message
    assert "got the string 'fast'" in _error(from_dict, FlightConfig, {"speed": "fast"}).message


def test_bounds_exclusive_and_inclusive() -> None:
    assert describe_bounds({"min": 0.0, "exclusive_min": True}) == "> 0"
    assert describe_bounds({"min": 0.0, "max": 1.0}) == "in [0, 1]"
    assert describe_bounds({"min": 0.0, "max": 360.0, "exclusive_min": True}) == "in (0, 360]"
    assert describe_bounds({"min": None, "max": None}) == ""
    base = {"name": "s", "start": "root", "n_elements": 1, "section": "x", "length": 1.0}
    assert from_dict(SegmentConfig, {**base, "dihedral_deg": 90}).dihedral_deg == 90.0  # max inclusive
    assert _error(from_dict, SegmentConfig, {**base, "dihedral_deg": 90.0001}).path == "dihedral_deg"
    assert _error(from_dict, SegmentConfig, {**base, "length": 0.0}).path == "length"  # exclusive min
    assert from_dict(SegmentConfig, {**base, "length": 1e-12}).length == 1e-12


def test_int_conversion() -> None:
    assert from_dict(ModesConfig, {"n_modes": 30.0}).n_modes == 30
    assert from_dict(ModesConfig, {"n_modes": "1e2"}).n_modes == 100
    assert "got 2.5" in _error(from_dict, ModesConfig, {"n_modes": 2.5}).message
    assert "got true" in _error(from_dict, ModesConfig, {"n_modes": True}).message
    assert "expected an integer >= 1, got 0" in _error(from_dict, ModesConfig, {"n_modes": 0}).message


def test_str_bool_and_literal_conversion() -> None:
    base = {"name": "s", "start": "root", "n_elements": 1, "section": "x", "length": 1.0}
    assert from_dict(SegmentConfig, {**base, "rigid": True}).rigid is True
    for not_a_bool in ("true", "yes", 1, 0, None):
        err = _error(from_dict, SegmentConfig, {**base, "rigid": not_a_bool}, "seg")
        assert err.path == "seg.rigid" and "expected true or false" in err.message
    err = _error(from_dict, SegmentConfig, {**base, "name": 12})
    assert "expected a string, got 12" in err.message and "quote" in err.hint
    err = _error(from_dict, BoundaryConfig, {"kind": "pinned"})
    assert "expected one of 'free', 'clamped', got the string 'pinned'" in err.message
    assert _error(from_dict, BoundaryConfig, {"kind": "fre"}).hint == "did you mean 'free'?"
    assert from_dict(BoundaryConfig, {"kind": "free", "node": None}).node is None


def test_unknown_and_missing_keys() -> None:
    base = {"name": "s", "start": "root", "n_elements": 1, "section": "x", "lenght": 1.0}
    err = _error(from_dict, SegmentConfig, base, "structure.segments[2]")
    assert err.path == "structure.segments[2].lenght" and err.hint == "did you mean 'length'?"
    err = _error(from_dict, FlightConfig, {"zzz": 1})
    assert err.hint.startswith("valid options: speed, air_density, gravity")
    err = _error(from_dict, BoundaryConfig, {})
    assert err.path == "kind" and "missing required option 'kind'" in err.message


def test_vectors_and_matrices() -> None:
    ok = from_dict(SectionConfig, {"mass_per_length": 1, "inertia_per_length": [1, 2, 3]})
    assert ok.inertia_per_length == [1.0, 2.0, 3.0]
    assert (
        "expected 3 numbers, got 2"
        in _error(from_dict, SectionConfig, {"mass_per_length": 1, "cg_offset": [0, 1]}).message
    )
    err = _error(from_dict, SectionConfig, {"mass_per_length": 1, "inertia_per_length": [0, -1, 0]}, "s")
    assert err.path == "s.inertia_per_length[1]"
    err = _error(from_dict, SectionConfig, {"mass_per_length": 1, "cg_offset": [0, "x", 0]}, "s")
    assert err.path == "s.cg_offset[1]"
    rows = [[0.0] * 6 for _ in range(5)]
    err = _error(from_dict, SectionConfig, {"mass_per_length": 1, "stiffness_matrix": rows}, "s")
    assert err.path == "s.stiffness_matrix" and "6x6" in err.message
    rows = [[0.0] * 6 for _ in range(6)]
    rows[3] = [0.0] * 5
    err = _error(from_dict, SectionConfig, {"mass_per_length": 1, "stiffness_matrix": rows}, "s")
    assert err.path == "s.stiffness_matrix[3]" and "expected 6 numbers, got 5" in err.message


def test_union_alternatives() -> None:
    vector = from_dict(LumpedMassConfig, {"node": "n", "mass_kg": 1, "inertia_kgm2": [1, 2, 3]})
    assert vector.inertia_kgm2 == [1.0, 2.0, 3.0]
    tensor = from_dict(LumpedMassConfig, {"node": "n", "mass_kg": 1, "inertia_kgm2": np.eye(3).tolist()})
    assert tensor.inertia_kgm2 == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    err = _error(
        from_dict, LumpedMassConfig, {"node": "n", "mass_kg": 1, "inertia_kgm2": [[1, 0], [0, 1]]}, "m"
    )
    assert err.path == "m.inertia_kgm2" and "3x3" in err.message
    assert (
        _error(from_dict, LumpedMassConfig, {"node": "n", "mass_kg": 1, "inertia_kgm2": 2.0}).path
        == "inertia_kgm2"
    )
    base = {"name": "s", "start": "root", "n_elements": 1, "length": 1.0}
    assert from_dict(SegmentConfig, {**base, "section": "wing"}).section == "wing"
    inline = from_dict(SegmentConfig, {**base, "section": {"mass_per_length": 3}}).section
    assert isinstance(inline, SectionConfig) and inline.mass_per_length == 3.0
    err = _error(from_dict, SegmentConfig, {**base, "section": 3})
    assert "a string or a SectionConfig mapping" in err.message


def test_dict_conversion() -> None:
    base = {"name": "s", "start": "root", "n_elements": 4, "section": "x", "length": 1.0}
    assert from_dict(SegmentConfig, {**base, "node_names": {"2": "a", 3: "b"}}).node_names == {2: "a", 3: "b"}
    err = _error(from_dict, SegmentConfig, {**base, "node_names": {"two": "a"}}, "seg")
    assert err.path == "seg.node_names.two" and "integer key" in err.message
    err = _error(from_dict, SegmentConfig, {**base, "node_names": {2: "a", "2": "b"}}, "seg")
    assert "given twice" in err.message
    assert _error(from_dict, SegmentConfig, {**base, "node_names": {True: "a"}}).path == "node_names.True"
    cfg_raw = {
        "name": "x",
        "structure": {"boundary": {"kind": "clamped"}, "segments": []},
        "masses": {1: {"node": "root", "mass_kg": 1}},
    }
    assert "expected a name (string) as key" in _error(config_from_raw, cfg_raw).message


# --------------------------------------------------------------------------------------
# Cross-field validation
# --------------------------------------------------------------------------------------


def _section_with(**matrix: Any) -> dict[str, Any]:
    return {"mass_per_length": 1.0, **matrix}


def test_matrix_sections_accepted() -> None:
    """A compliance matrix equal to inv(diag(EA..EI3)) and a stiffness with 1e-12 relative asymmetry pass."""
    raw = _wing_raw()
    diag = np.array([1e8, 1e8, 1e8, 1e5, 1e6, 1e7])
    raw["structure"]["sections"]["c"] = _section_with(compliance_matrix=np.diag(1.0 / diag).tolist())
    stiffness = np.diag(diag)
    stiffness[3, 4] = stiffness[4, 3] = 1e4  # torsion-bending coupling, still positive definite
    stiffness[0, 1] = 1e-12 * diag.max()  # below the 1e-9 relative symmetry tolerance
    raw["structure"]["sections"]["k"] = _section_with(stiffness_matrix=stiffness.tolist())
    cfg = config_from_raw(raw)
    assert np.allclose(np.array(cfg.structure.sections["c"].compliance_matrix) @ diag, np.ones(6), rtol=1e-14)


@pytest.mark.parametrize(
    ("matrix", "fragment"),
    [
        (np.diag([1.0, 1, 1, 1, 1, 1]) + 2e-9 * np.eye(6, k=1), "not symmetric: [0][1]"),
        (np.diag([1.0, 1, 1, 1, 1, -1e-3]), "not positive definite (smallest eigenvalue -0.001)"),
        (np.diag([1.0, 1, 1, 1, 1, 0.0]), "not positive definite (smallest eigenvalue 0)"),
        (np.zeros((6, 6)), "not positive definite"),
    ],
)
def test_bad_section_matrices(matrix: np.ndarray, fragment: str) -> None:
    raw = _wing_raw()
    raw["structure"]["sections"]["k"] = _section_with(stiffness_matrix=matrix.tolist())
    err = _error(config_from_raw, raw)
    assert err.path == "structure.sections.k.stiffness_matrix" and fragment in err.message


def test_section_alternatives_are_exclusive() -> None:
    raw = _wing_raw()
    eye = np.eye(6).tolist()
    raw["structure"]["sections"]["k"] = _section_with(stiffness_matrix=eye, compliance_matrix=eye)
    assert _error(config_from_raw, raw).path == "structure.sections.k.compliance_matrix"
    raw["structure"]["sections"]["k"] = _section_with(stiffness_matrix=eye, EA=1.0)
    assert _error(config_from_raw, raw).path == "structure.sections.k.EA"
    raw["structure"]["sections"]["k"] = _section_with()
    err = _error(config_from_raw, raw)
    assert err.path == "structure.sections.k.EA" and "missing EA, GA2, GA3, GJ, EI2, EI3" in err.message


def _mutated_wing(edit: Any) -> ConfigError:
    raw = _wing_raw()
    edit(raw)
    return _error(config_from_raw, raw)


def test_segment_geometry_rules() -> None:
    segments = "structure.segments"
    right = f"{segments}[1]"

    def set_right(**values: Any) -> Any:
        return lambda raw: raw["structure"]["segments"][1].update(values)

    assert _mutated_wing(set_right(side=None)).path == f"{right}.side"
    assert _mutated_wing(set_right(direction=[1, 0, 0])).path == f"{right}.dihedral_deg"
    assert _mutated_wing(set_right(length=None)).path == f"{right}.length"
    fin_end = _mutated_wing(lambda raw: raw["structure"]["segments"][3].update(length=2.0))
    assert fin_end.path == f"{segments}[3].length" and "implied by end" in fin_end.message
    no_way = _mutated_wing(set_right(side=None, dihedral_deg=None))
    assert no_way.path == f"{right}.direction" and "not given" in no_way.message
    arc = {"radius": 2.0, "angle_deg": 90.0, "axis": [0.0, 1.0, 0.0]}
    raw = _wing_raw()
    raw["structure"]["segments"][1].update(length=None, arc=arc)
    assert config_from_raw(raw).structure.segments[1].arc is not None
    # the right-wing direction at 10 deg dihedral is (cos 10, 0, sin 10): an axis along it is degenerate
    parallel = {**arc, "axis": [np.cos(np.radians(10.0)), 0.0, np.sin(np.radians(10.0))]}
    err = _mutated_wing(set_right(length=None, arc=parallel))
    assert err.path == f"{right}.arc.axis" and "parallel" in err.message
    assert _mutated_wing(set_right(length=None, arc={**arc, "axis": [0, 0, 0]})).path == f"{right}.arc.axis"
    assert (
        _mutated_wing(lambda raw: raw["structure"]["segments"][3].update(arc=arc)).path
        == f"{segments}[3].end"
    )


def test_node_reference_rules() -> None:
    assert (
        _mutated_wing(lambda r: r["engines"]["left"].update(node="lft_end")).hint
        == "did you mean 'left_end'?"
    )
    assert (
        _mutated_wing(lambda r: r["engines"]["left"].update(direction=[0, 0, 0])).path
        == "engines.left.direction"
    )
    err = _mutated_wing(lambda r: r["structure"]["segments"][2].update(end_name="right_end"))
    assert err.path == "structure.segments[2].end_name" and "structure.segments[1].end_name" in err.message
    assert (
        _mutated_wing(lambda r: r["structure"]["segments"][3].update(start="fin_end")).path
        == "structure.segments[3].start"
    )


def test_channel_and_flap_rules() -> None:
    err = _mutated_wing(lambda r: r["structure"]["segments"][2]["aero"]["flap"].update(name="right_flap"))
    assert err.path == "structure.segments[2].aero.flap.name"
    assert (
        _mutated_wing(lambda r: r["inputs"]["thrust"]["engines"].update(centre=1.0)).path
        == "inputs.thrust.engines.centre"
    )
    assert (
        _mutated_wing(lambda r: r["inputs"]["thrust"].update(flaps={"left_flap": 1.0})).path
        == "inputs.thrust.flaps"
    )
    assert (
        _mutated_wing(lambda r: r["inputs"]["elevator"].update(engines={"left": 1.0})).path
        == "inputs.elevator.engines"
    )
    assert _mutated_wing(lambda r: r["inputs"].update(empty={"unit": "rad"})).path == "inputs.empty"


def test_lumped_inertia_rules() -> None:
    asym = [[1, 0.1, 0], [0.2, 2, 0], [0, 0, 3]]
    assert "not symmetric" in _mutated_wing(lambda r: r["masses"]["pod"].update(inertia_kgm2=asym)).message
    indefinite = [[1, 2, 0], [2, 1, 0], [0, 0, 3]]  # eigenvalues 3, -1, 3
    err = _mutated_wing(lambda r: r["masses"]["pod"].update(inertia_kgm2=indefinite))
    assert err.path == "masses.pod.inertia_kgm2" and "smallest eigenvalue -1" in err.message
    assert (
        _mutated_wing(lambda r: r["masses"]["pod"].update(inertia_kgm2=[1, -1, 1])).path
        == "masses.pod.inertia_kgm2"
    )


def test_free_structure_needs_flexible_segment() -> None:
    raw = _wing_raw()
    for segment in raw["structure"]["segments"]:
        segment["rigid"] = True
    err = _error(config_from_raw, raw)
    assert err.path == "structure.segments" and "flexible" in err.message
    raw["structure"]["boundary"]["kind"] = "clamped"
    clamped = from_dict(ModelConfig, raw)
    validate_model(clamped)  # a rigid clamped tree is fine
    assert all(seg.rigid for seg in clamped.structure.segments)


# --------------------------------------------------------------------------------------
# Plain dicts for the cache layer
# --------------------------------------------------------------------------------------


def test_config_section_dict_is_json_and_tracks_changes() -> None:
    cfg = load_config(CANTILEVER)
    plain = config_section_dict(cfg, "structure", "modes")
    assert list(plain) == ["structure", "modes"] and plain["modes"] == {"n_modes": 70}
    assert plain["structure"]["sections"]["uniform"]["EA"] == 1.0e9
    text = json.dumps(plain, sort_keys=True)
    assert text == json.dumps(
        config_section_dict(load_config(CANTILEVER), "structure", "modes"), sort_keys=True
    )
    changed = config_section_dict(load_config(CANTILEVER, ["modes.n_modes=30"]), "structure", "modes")
    assert json.dumps(changed, sort_keys=True) != text and changed["structure"] == plain["structure"]
    wing = config_section_dict(config_from_raw(_wing_raw()), "masses", "inputs")
    assert wing["masses"]["pod"]["mass_kg"] == 10.0 and wing["inputs"]["thrust"]["unit"] == "N"
    json.dumps(wing)
    assert set(config_section_dict(cfg)) == {f.name for f in dataclasses.fields(ModelConfig)}
    with pytest.raises(ValueError, match="unknown config section"):
        config_section_dict(cfg, "struct")
