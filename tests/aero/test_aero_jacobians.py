"""Closed-form Jacobians of the aeroelastic right-hand side (strip aerodynamics, lag states, inputs; issue 10),
against central differences of the right-hand side (tests/jacobian_checks.py), block by block."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import shipped
from tests.jacobian_checks import assert_blocks, central_jacobian
from vfapipe.aero.jacobians import aero_jacobian
from vfapipe.aero.model import build_aeroelastic_system
from vfapipe.structure.model import build_structural_model
from vfapipe.structure.rotations import quat_normalise
from vfapipe.trim.solver import solve_trim

RNG_SEED = 1015


def _system(name: str, *overrides: str):
    cfg = shipped(name, *overrides)
    model = build_structural_model(cfg)
    return cfg, model, build_aeroelastic_system(cfg, model)


def _blocks(system) -> dict[str, slice]:
    lay = system.structure.layout
    return {"q1": lay.q1, "q2": lay.q2, "quat": lay.quat, "lag": system.lag}


def _aero_only(system, flaps):
    """y -> (η_a on the q1 rows, λ̇ on the lag rows), zero elsewhere: the strip aerodynamics alone."""

    def aero(y):
        out = np.zeros_like(y)
        loads = system.strip_loads(y, flaps)
        out[system.structure.layout.q1] = system.aero_forces(y, flaps)
        out[system.lag] = loads.lag_rate.reshape(-1)
        return out

    return aero


def _aero_analytic(system, y, flaps):
    blocks = aero_jacobian(system, y, flaps)
    lay = system.structure.layout
    n = lay.n_modes
    out = np.zeros((system.size, system.size))
    for rows, part in ((lay.q1, slice(0, n)), (system.lag, slice(n, None))):
        out[rows, lay.q1], out[rows, lay.q2], out[rows, system.lag] = (
            blocks.q1[part], blocks.q2[part], blocks.lag[part])
    return out


def _perturbed(system, y, rng, quat=None):
    """y plus random modal velocities / deformations / lag states of realistic size (and a tilted quaternion)."""
    lay = system.structure.layout
    z = np.array(y, dtype=float)
    z[lay.q1] += 0.5 * rng.normal(size=lay.n_modes)
    z[lay.q2] += 2.0 * rng.normal(size=lay.n_elastic)
    z[system.lag] += 0.05 * rng.normal(size=system.strips.n_lag * system.strips.n_strips)
    if quat is not None:
        z[lay.quat] = quat
    return z


@pytest.fixture(scope="module")
def wing_at_trim():
    cfg, model, system = _system("flying_wing", "modes.n_modes=40")
    trim = solve_trim(cfg, system, model.mass_properties.mass).trim
    return system, trim


def _check_state_jacobian(system, y, flaps, thrust):
    assert_blocks(system.jacobian(y, flaps, thrust), central_jacobian(lambda z: system.rhs(z, flaps, thrust), y),
                  _blocks(system))
    assert_blocks(_aero_analytic(system, y, flaps), central_jacobian(_aero_only(system, flaps), y), _blocks(system))


def test_flying_wing_jacobian_at_trim(wing_at_trim) -> None:
    system, trim = wing_at_trim
    _check_state_jacobian(system, trim.state, trim.flaps, trim.thrust)


def test_flying_wing_jacobian_at_a_random_deformed_state(wing_at_trim) -> None:
    system, trim = wing_at_trim
    rng = np.random.default_rng(RNG_SEED)
    y = _perturbed(system, trim.state, rng, quat=1.1 * quat_normalise(np.array([0.95, 0.2, -0.1, 0.15])))
    flaps = trim.flaps + 0.05 * rng.normal(size=trim.flaps.size)
    _check_state_jacobian(system, y, flaps, trim.thrust)


def test_input_jacobians_match_central_differences(wing_at_trim) -> None:
    system, trim = wing_at_trim
    rng = np.random.default_rng(RNG_SEED + 1)
    y = _perturbed(system, trim.state, rng)
    d_flaps, d_thrust = system.input_jacobian(y, trim.flaps, trim.thrust)
    ref_flaps = central_jacobian(lambda d: system.rhs(y, d, trim.thrust), trim.flaps)
    ref_thrust = central_jacobian(lambda f: system.rhs(y, trim.flaps, f), trim.thrust)
    blocks = _blocks(system)
    assert_blocks(d_flaps, ref_flaps, blocks, {"flaps": slice(None)})
    assert_blocks(d_thrust, ref_thrust, blocks, {"thrust": slice(None)})
    assert np.max(np.abs(d_flaps[system.lag])) == 0.0  # the lag rates do not see the flaps


def test_apparent_mass_and_circulatory_only_variants() -> None:
    """Apparent mass (I + M_a)⁻¹ on the q1 rows, non-circulatory terms off."""
    cfg, model, system = _system(
        "flying_wing", "modes.n_modes=24", "aerodynamics.apparent_mass=true", "aerodynamics.noncirculatory=false"
    )
    rng = np.random.default_rng(RNG_SEED + 2)
    lay = system.structure.layout
    velocity = 12.0 * system.structure.basis.velocity[:, 1] / np.sum(system.structure.basis.velocity[:, 1] ** 2)
    y = _perturbed(system, system.initial_state(q1=velocity), rng)
    flaps, thrust = 0.02 * np.ones(len(system.flap_names)), 20.0 * np.ones(system.engines.n_engines)
    assert system.freestream_speed(y[lay.q1]) == pytest.approx(12.0, abs=2.0)
    assert_blocks(system.jacobian(y, flaps, thrust), central_jacobian(lambda z: system.rhs(z, flaps, thrust), y),
                  _blocks(system))
    d_flaps, d_thrust = system.input_jacobian(y, flaps, thrust)
    assert_blocks(d_flaps, central_jacobian(lambda d: system.rhs(y, d, thrust), flaps), _blocks(system),
                  {"flaps": slice(None)})
    assert_blocks(d_thrust, central_jacobian(lambda f: system.rhs(y, flaps, f), thrust), _blocks(system),
                  {"thrust": slice(None)})


@pytest.mark.parametrize("lag_model", [(), ("aerodynamics.model=rational", "aerodynamics.lag_states=4")],
                         ids=["jones", "rational-4"])
def test_clamped_hale_wing_jacobian_includes_the_rotated_air_velocity(lag_model) -> None:
    """Clamped wing: the air velocity −V ŷ seen in the deformed strip frames depends on q2 (Jones' 2 lag states
    per strip and a 4-state rational fit of C(k))."""
    _, _, system = _system("hale_wing", *lag_model)
    assert system.strips.n_lag == (4 if lag_model else 2)
    rng = np.random.default_rng(RNG_SEED + 3)
    y = _perturbed(system, system.initial_state(), rng)
    flaps = np.zeros(len(system.flap_names))
    reference = central_jacobian(_aero_only(system, flaps), y)
    lay = system.structure.layout
    assert np.max(np.abs(reference[lay.q1, lay.q2])) > 1.0  # twist changes the incidence
    assert_blocks(_aero_analytic(system, y, flaps), reference, _blocks(system))
    assert_blocks(system.jacobian(y, flaps, np.zeros(0)), central_jacobian(lambda z: system.rhs(z, flaps, []), y),
                  _blocks(system))
