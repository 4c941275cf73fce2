"""The fused plant right-hand side (vfapipe/aero/fused.py, issue 11 performance) against the term-by-term RHS
(structure couplings, strain integration, strip aerodynamics evaluated separately), and its Rodrigues rotations
against exp_so3."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import shipped
from vfapipe.aero.fused import quat_matrix, rotation_rows
from vfapipe.aero.model import build_aeroelastic_system
from vfapipe.structure.model import build_structural_model
from vfapipe.structure.rotations import exp_so3, quat_normalise, quat_to_matrix

RNG_SEED = 1115


@pytest.fixture(scope="module")
def wing():
    cfg = shipped("flying_wing", "modes.n_modes=40")
    model = build_structural_model(cfg)
    return cfg, model, build_aeroelastic_system(cfg, model)


def _states(system, rng, count):
    """Random states of flight-like size: forward speed ~12 m/s in q1, large deformations, lag states and a
    tilted, not normalised quaternion."""
    lay = system.structure.layout
    velocity_forward = system.structure.basis.velocity[:, 1]
    for _ in range(count):
        y = system.initial_state()
        y[lay.q1] = 12.0 * velocity_forward / (velocity_forward @ velocity_forward) + 2.0 * rng.normal(size=lay.n_modes)
        y[lay.q2] = 20.0 * rng.normal(size=lay.n_elastic)
        y[system.lag] = 0.1 * rng.normal(size=system.lag.stop - system.lag.start)
        y[lay.quat] = 1.3 * quat_normalise(rng.normal(size=4))
        y[lay.r0] = rng.normal(size=3)
        yield y


@pytest.mark.parametrize("variant", ["default", "no_noncirculatory", "apparent_mass"])
def test_fused_rhs_equals_the_term_by_term_rhs(wing, variant) -> None:
    cfg, model, system = wing
    if variant != "default":
        system = build_aeroelastic_system(cfg, model, noncirculatory=variant != "no_noncirculatory",
                                          added_mass=variant == "apparent_mass")
    assert system.fusable
    rng = np.random.default_rng(RNG_SEED)
    n_flaps, n_engines = len(system.flap_names), system.engines.n_engines
    for y in _states(system, rng, 4):
        flaps, thrust = 0.2 * rng.normal(size=n_flaps), 30.0 * rng.normal(size=n_engines)
        for load_factor in (1.0, 0.3):
            fused = system.rhs(y, flaps, thrust, load_factor=load_factor)
            reference = system.rhs_terms(y, flaps, thrust, load_factor=load_factor)
            for block in (system.structure.layout.q1, system.structure.layout.q2, system.structure.layout.quat,
                          system.structure.layout.r0, system.lag):
                scale = np.abs(reference[block]).max()
                assert scale > 0.0
                np.testing.assert_allclose(fused[block], reference[block], rtol=0, atol=1e-12 * scale)
    assert system.fused is not None


GUST_ROUTES = ("motion_lag", "kussner", "lagged_only", "uniform")


def _gusts(system, rng, route):
    """(gust, gust_lagged) of a route: per-strip inertial gusts of a few m/s (every direction), their Küssner part."""
    ns = system.strips.n_strips
    g, lagged = 2.0 * rng.normal(size=(ns, 3)), 1.5 * rng.normal(size=(ns, 3))
    return {"motion_lag": (g, None), "kussner": (g, lagged), "lagged_only": (None, lagged),
            "uniform": (np.array([0.4, -0.3, 1.5]), np.array([0.1, 0.2, 0.9]))}[route]


@pytest.mark.parametrize("route", GUST_ROUTES)
def test_fused_rhs_with_a_gust_equals_the_term_by_term_rhs(wing, route) -> None:
    """The gust terms of the fused path (T_sᵀ g from the pointer-jumped node rotations, ℓ and upwash shifts of the
    Küssner route) against the term-by-term strips (element_midpoint_frames, gust_upwash_split): the same sums in
    another order, so equal to rounding (measured ≤ 5e-16 of each block's scale; asserted 1e-13)."""
    cfg, model, system = wing
    rng = np.random.default_rng(RNG_SEED)
    n_flaps, n_engines = len(system.flap_names), system.engines.n_engines
    for y in _states(system, rng, 3):
        flaps, thrust = 0.2 * rng.normal(size=n_flaps), 30.0 * rng.normal(size=n_engines)
        gust, lagged = _gusts(system, rng, route)
        fused = system.rhs(y, flaps, thrust, gust=gust, gust_lagged=lagged)
        reference = system.rhs_terms(y, flaps, thrust, gust, gust_lagged=lagged)
        numpy_path = system.fused.numpy_rhs(y, flaps, thrust, 1.0, gust, lagged)
        still = system.rhs(y, flaps, thrust)
        for block in (system.structure.layout.q1, system.structure.layout.q2, system.structure.layout.quat,
                      system.structure.layout.r0, system.lag):
            scale = np.abs(reference[block]).max()
            np.testing.assert_allclose(fused[block], reference[block], rtol=0, atol=1e-13 * scale)
            np.testing.assert_allclose(numpy_path[block], reference[block], rtol=0, atol=1e-13 * scale)
        q1 = system.structure.layout.q1  # the gust changes the loads (and, on the motion-lag route, the lag rates)
        assert np.abs(fused[q1] - still[q1]).max() > 1e-3 * np.abs(still[q1]).max()
    with pytest.raises(ValueError, match="flap"):
        system.rhs(y, flaps[:1], thrust, gust=gust)


def test_rotation_rows_equal_exp_so3_from_zero_to_pi() -> None:
    rng = np.random.default_rng(RNG_SEED)
    axes = quat_normalise(rng.normal(size=(9, 3)))
    angles = np.array([0.0, 1e-200, 1e-9, 1e-6, 1e-3, 0.1, 1.0, 2.5, np.pi])
    theta = axes * angles[:, None]
    np.testing.assert_allclose(rotation_rows(theta), exp_so3(theta), rtol=0, atol=2e-15)  # a few ulps


def test_quat_matrix_normalises_like_quat_to_matrix() -> None:
    quat = np.array([0.3, -1.2, 0.4, 2.0])
    np.testing.assert_allclose(quat_matrix(quat), quat_to_matrix(quat_normalise(quat)), rtol=0, atol=1e-15)


def test_fused_rhs_of_the_rigid_aircraft_equals_the_term_by_term_rhs() -> None:
    """Six rigid modes only (no q2, no strains): the fused path with empty elastic blocks."""
    cfg = shipped("flying_wing", "modes.n_modes=6")
    system = build_aeroelastic_system(cfg, build_structural_model(cfg))
    rng = np.random.default_rng(RNG_SEED)
    for y in _states(system, rng, 2):
        flaps, thrust = 0.2 * rng.normal(size=len(system.flap_names)), 30.0 * rng.normal(size=system.engines.n_engines)
        reference = system.rhs_terms(y, flaps, thrust)
        np.testing.assert_allclose(system.rhs(y, flaps, thrust), reference, rtol=0,
                                   atol=1e-12 * np.abs(reference).max())
