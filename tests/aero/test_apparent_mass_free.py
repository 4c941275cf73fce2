"""Apparent mass on a free aircraft (THEORY §4.4 [U5]): Theodorsen's non-circulatory lift is counted once.

Theodorsen's non-circulatory lift is πρb² dw_mid/dt = πρb²(ḧ + Vα̇ − b a α̈), w_mid the normal velocity relative
to the air at mid-chord in the section frame. On a free aircraft the intrinsic section velocity already contains
the flight speed, so the apparent mass (I + M_a) q̇1 applies all of it and the velocity-level lift πρb² v_t ω_a
(which stands for V α̇) must be left out; on a clamped wing (air velocity separate) both are needed, as the
typical-section and HALE-wing flutter tests check. Counting V α̇ twice adds a mid-chord force in phase with the
pitch rate whose work per cycle grows with the frequency squared: measured on the 120-mode flying wing, 24
unstable roots at 180–440 rad/s, against the phugoid pair alone once it is counted once.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tests.helpers import shipped
from vfapipe.aero.model import build_aeroelastic_system, noncirculatory_lift_is_velocity_level
from vfapipe.structure.model import build_structural_model
from vfapipe.trim.solver import solve_trim

PHUGOID_MAX_FREQUENCY = 1.0  # rad/s: the flying wing's phugoid is at 0.58–0.6 rad/s (REPORT Fig. 5)


def test_velocity_level_lift_is_left_to_the_apparent_mass_only_on_a_free_aircraft() -> None:
    assert noncirculatory_lift_is_velocity_level(free=False, apparent_mass=True)
    assert noncirculatory_lift_is_velocity_level(free=False, apparent_mass=False)
    assert noncirculatory_lift_is_velocity_level(free=True, apparent_mass=False)
    assert not noncirculatory_lift_is_velocity_level(free=True, apparent_mass=True)


@pytest.fixture(scope="module")
def flying_wing_with_apparent_mass():
    cfg = shipped("flying_wing", "aerodynamics.apparent_mass=true")
    model = build_structural_model(cfg)
    system = build_aeroelastic_system(cfg, model)
    return system, solve_trim(cfg, system, model.mass_properties.mass).trim


def _unstable_roots(system, trim) -> np.ndarray:
    eigenvalues = np.linalg.eigvals(system.jacobian(trim.state, trim.flaps, trim.thrust))
    return eigenvalues[eigenvalues.real > 1e-6]


def test_free_flying_wing_with_apparent_mass_has_only_the_phugoid_unstable(flying_wing_with_apparent_mass) -> None:
    system, trim = flying_wing_with_apparent_mass
    assert system.structure.free and system.q1_mass_inverse is not None and not system.noncirculatory_lift
    unstable = _unstable_roots(system, trim)
    assert unstable.size == 2, unstable  # one oscillatory pair
    assert np.abs(unstable.imag).max() < PHUGOID_MAX_FREQUENCY


def test_counting_the_pitch_rate_lift_twice_destabilises_the_high_modes(flying_wing_with_apparent_mass) -> None:
    """The controlled experiment behind the rule: the same model with the velocity-level lift put back."""
    system, trim = flying_wing_with_apparent_mass
    unstable = _unstable_roots(replace(system, noncirculatory_lift=True), trim)
    high = unstable[np.abs(unstable.imag) > 100.0]
    assert high.size >= 10, unstable
