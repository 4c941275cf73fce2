"""A rigid-body-only modal model (six modes, no q2) of a free structure is valid (issue 12: the 6-DOF MPC model).

References: total mass and CG inertia of the FE model (mass-normalised rigid modes give |q1|² = M for a unit
translation and ½ Iω² for a rotation), and exact zero frequencies.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import shipped
from vfapipe.aero.model import build_aeroelastic_system
from vfapipe.structure.model import build_structural_model
from vfapipe.structure.modes import ModalAnalysisError
from vfapipe.trim.perturbation import total_mass


def test_six_mode_model_is_the_rigid_aircraft():
    cfg = shipped("flying_wing", "modes.n_modes=6")
    model = build_structural_model(cfg)
    assert model.modes.n_modes == 6 and model.modes.n_rigid == 6
    np.testing.assert_array_equal(model.modes.omega, 0.0)
    system = build_aeroelastic_system(cfg, model)
    assert system.structure.layout.n_elastic == 0
    assert total_mass(system) == pytest.approx(model.mass_properties.mass, rel=1e-10)
    # the rigid aircraft's state derivative is finite and has no elastic block
    rate = system.rhs(system.initial_state(), np.zeros(len(system.flap_names)), np.zeros(system.engines.n_engines))
    assert rate.shape == (system.size,) and np.all(np.isfinite(rate))


def test_fewer_than_six_modes_of_a_free_structure_fail_cleanly():
    with pytest.raises(ModalAnalysisError, match="at least the 6 rigid-body modes"):
        build_structural_model(shipped("flying_wing", "modes.n_modes=5"))
