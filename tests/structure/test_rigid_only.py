"""A rigid-body-only modal model (six modes, no q2) of a free structure is valid (issue 12: the 6-DOF MPC model).

References: total mass and CG inertia of the FE model (mass-normalised rigid modes give |q1|² = M for a unit
translation and ½ Iω² for a rotation), and exact zero frequencies.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import shipped
from tests.jacobian_checks import assert_blocks, central_jacobian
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
    # its closed-form Jacobian (no force/strain modes) equals central differences, at a moving, tilted state
    rng = np.random.default_rng(6)
    lay = system.structure.layout
    forward = system.structure.basis.velocity[:, 1]  # v2 at node 0 per unit q1: fly at ~12 m/s
    q1 = 12.0 * forward / np.sum(forward**2) + 0.5 * rng.normal(size=6)
    y = system.initial_state(q1=q1, quat=[0.95, 0.2, -0.1, 0.05],
                             lam=0.01 * rng.normal(size=system.strips.n_lag * system.strips.n_strips))
    flaps, thrust = 0.02 * np.ones(len(system.flap_names)), 30.0 * np.ones(system.engines.n_engines)
    blocks = {"q1": lay.q1, "quat": lay.quat, "r0": lay.r0, "lag": system.lag}
    assert_blocks(system.jacobian(y, flaps, thrust), central_jacobian(lambda z: system.rhs(z, flaps, thrust), y),
                  blocks)


def test_fewer_than_six_modes_of_a_free_structure_fail_cleanly():
    with pytest.raises(ModalAnalysisError, match="at least the 6 rigid-body modes"):
        build_structural_model(shipped("flying_wing", "modes.n_modes=5"))
