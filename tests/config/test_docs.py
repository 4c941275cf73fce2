"""docs/config.md is generated from the schema and must be up to date."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from vfapipe.config.docs import DOCS_PATH, EXAMPLE_CONFIG, render_config_docs, schema_classes
from vfapipe.config.loader import load_config
from vfapipe.config.schema import ModelConfig, SectionConfig, SegmentConfig

REPO = Path(__file__).parents[2]


def _table_rows(text: str, class_name: str) -> dict[str, list[str]]:
    """Option -> cells of the table under '## <class_name>'."""
    section = text.split(f"\n## {class_name}\n", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        match = re.match(r"^\| `(\w+)` \|(.*)\|$", line)
        if match:
            rows[match.group(1)] = [cell.strip() for cell in re.split(r"(?<!\\)\|", match.group(2))]
    return rows


def test_docs_file_is_up_to_date() -> None:
    assert DOCS_PATH == REPO / "docs" / "config.md"
    assert DOCS_PATH.read_text(encoding="utf-8") == render_config_docs(), (
        "docs/config.md is stale: run `python -m vfapipe.config.docs`"
    )


def test_every_schema_field_has_a_row() -> None:
    text = render_config_docs()
    classes = schema_classes()
    assert next(iter(classes)) is ModelConfig and len(classes) >= 15
    for cls in classes:
        rows = _table_rows(text, cls.__name__)
        assert list(rows) == [f.name for f in dataclasses.fields(cls)], cls.__name__
        for fld in dataclasses.fields(cls):
            assert rows[fld.name][-1] == " ".join(fld.metadata["doc"].split()).replace("|", "\\|")


def test_rows_carry_type_default_unit_bounds() -> None:
    text = render_config_docs()
    segment = _table_rows(text, "SegmentConfig")
    assert segment["n_elements"][:4] == ["int", "**required**", "", ">= 1"]
    assert segment["length"][:4] == ["float \\| null", "`null`", "m", "> 0"]
    assert segment["direction"][0] == "list[float] (3) \\| null"
    section = _table_rows(text, "SectionConfig")
    assert section["stiffness_matrix"][0] == "list[list[float]] (6x6) \\| null"
    assert section["inertia_per_length"][1:4] == ["`[0.0, 0.0, 0.0]`", "kg m", ">= 0"]
    arc = _table_rows(text, "ArcConfig")
    assert arc["angle_deg"][2:4] == ["deg", "in (0, 360]"]
    assert _table_rows(text, "AeroSurfaceConfig")["normal"][:2] == ['"up" \\| "side"', '`"up"`']
    assert _table_rows(text, "ModelConfig")["flight"][1] == "see [FlightConfig](#flightconfig)"
    assert "YAML: `structure.segments[i].section`, `structure.sections.<name>`" in text
    assert [c.__name__ for c in schema_classes()][:5] == [
        "ModelConfig",
        "StructureConfig",
        "BoundaryConfig",
        SegmentConfig.__name__,
        SectionConfig.__name__,
    ]


def test_conventions_and_example_are_embedded() -> None:
    text = render_config_docs()
    assert "x = starboard (right wing), y = forward (flight direction)" in text
    assert "flap deflection > 0 is trailing edge down" in text
    example = EXAMPLE_CONFIG.read_text(encoding="utf-8")
    assert f"```yaml\n{example.rstrip()}\n```" in text
    load_config(EXAMPLE_CONFIG)  # the documented example is valid
