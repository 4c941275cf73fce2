"""The test suite is self-contained: no test reads a path outside the repository (issue 9, item 7).

A clone with nothing beside it must run the suite; the reference data live in tests/references/.
"""

from __future__ import annotations

import re

import yaml

from tests.helpers import REFERENCES, REPO

# absolute paths into the development workspace, or relative paths that climb out of the repository
_OUTSIDE = re.compile(r"/work/|\.\./shared|\bshared/design\b|\"shared\"|'shared'|REPO\.parent|parents\[[3-9]\]")


def test_no_test_file_reads_outside_the_repository() -> None:
    offenders = []
    for path in sorted((REPO / "tests").rglob("*.py")):
        if path.name == "test_self_contained.py":
            continue
        for lineno, line in enumerate(path.read_text().splitlines(), 1):
            if _OUTSIDE.search(line):
                offenders.append(f"{path.relative_to(REPO)}:{lineno}: {line.strip()}")
    assert offenders == [], "tests reach outside the repository:\n" + "\n".join(offenders)


def test_pattern_catches_an_outside_path() -> None:
    sibling = "sha" + "red"  # spelled in two parts so that this file itself names no outside folder
    assert _OUTSIDE.search(f'REFERENCES = REPO.parent / "{sibling}" / "design"')
    assert _OUTSIDE.search("open('/work/shared/design/references/x.yaml')")
    assert not _OUTSIDE.search('REFERENCES = REPO / "tests" / "references"')


def test_reference_files_are_inside_and_keep_their_provenance() -> None:
    assert REFERENCES.is_relative_to(REPO)
    files = sorted(REFERENCES.glob("*.yaml"))
    assert len(files) >= 5
    for path in files:
        text = path.read_text()
        assert isinstance(yaml.safe_load(text), dict), path.name
        assert "source" in text, path.name  # every data set names where it comes from
        assert "trust:" in text, path.name
