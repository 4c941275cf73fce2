"""Sectional mass matrices must be physically admissible (issue 9, item 4 / case 4).

Independent check: the criterion of vfapipe.config.physical (inertia about the CG positive semi-definite) is
compared with the eigenvalues of the full 6x6 sectional mass matrix assembled by the mesh code.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import CONFIGS
from tests.test_cli import run
from vfapipe.config.physical import section_inertia_violation
from vfapipe.config.schema import SectionConfig
from vfapipe.structure.mesh import section_matrices


def _mass_matrix(m, inertia, offset) -> np.ndarray:
    section = SectionConfig(mass_per_length=m, inertia_per_length=list(inertia), cg_offset=list(offset),
                            EA=1.0, GA2=1.0, GA3=1.0, GJ=1.0, EI2=1.0, EI3=1.0)
    return section_matrices(section, "s")[2]


def test_criterion_agrees_with_the_eigenvalues_of_the_6x6_mass_matrix():
    rng = np.random.default_rng(9)
    agree = 0
    for _ in range(400):
        m = rng.uniform(0.1, 5.0)
        offset = [0.0, *rng.uniform(-0.5, 0.5, 2)]
        inertia = rng.uniform(0.0, 1.0, 3) * m * 0.3
        smallest = np.linalg.eigvalsh(_mass_matrix(m, inertia, offset))[0]
        if abs(smallest) < 1e-6:  # too close to singular to call either way
            continue
        assert (section_inertia_violation(m, list(inertia), offset) is not None) == (smallest < 0.0)
        agree += 1
    assert agree > 300


def test_admissible_limits_are_accepted():
    assert section_inertia_violation(2.0, [0.5, 0.0, 0.5], [0.0, 0.5, 0.0]) is None  # I11 = I33 = m d2^2
    assert section_inertia_violation(1.0, [0.1, 0.0, 0.0], [0.0, 0.0, 0.0]) is None  # massless rotary dofs


@pytest.mark.parametrize("overrides, message", [
    (("structure.sections.uniform.cg_offset=[0, 0.5, 0]",),
     "I11 = 0.1 kg m is below m x (squared CG offset) = 0.25 kg m; I33 = 0 kg m is below m x (squared CG "
     "offset) = 0.25 kg m"),
    (("structure.sections.uniform.inertia_per_length=[1.0, 0, 0]", "structure.sections.uniform.cg_offset=[0, 0.3, 0]"),
     "I33 = 0 kg m is below m x (squared CG offset) = 0.09 kg m"),
])
def test_inadmissible_inertia_is_a_one_line_config_error(tmp_path, overrides, message):
    args = ["build-model", "--config", str(CONFIGS / "cantilever.yaml"), "--out", str(tmp_path)]
    for o in overrides:
        args += ["--set", o]
    code, _, stderr = run(*args)
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1
    assert lines[0].startswith("error: config error at structure.sections.uniform.inertia_per_length: ")
    assert message in lines[0] and "not positive semi-definite" in lines[0]
