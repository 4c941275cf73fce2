"""The compiled fused plant RHS (vfapipe/aero/fused_kernel.py) against its numpy reference
(:meth:`FusedRhs.numpy_rhs <vfapipe.aero.fused.FusedRhs.numpy_rhs>`): equal to 1e-13 of each block's scale on
random flight-like states, with and without the apparent-mass inverse and at two load factors."""

from __future__ import annotations

import numpy as np
import pytest

from tests.aero.test_fused_rhs import RNG_SEED, _states
from tests.helpers import shipped
from vfapipe.aero import fused_kernel
from vfapipe.aero.fused import FusedRhs
from vfapipe.aero.model import build_aeroelastic_system
from vfapipe.structure.model import build_structural_model


@pytest.mark.skipif(not fused_kernel.ENABLED, reason="numba disabled (VFAPIPE_JIT=0) or missing")
@pytest.mark.parametrize("added_mass", [False, True])
def test_compiled_fused_rhs_equals_the_numpy_path(added_mass) -> None:
    cfg = shipped("flying_wing", "modes.n_modes=40")
    model = build_structural_model(cfg)
    system = build_aeroelastic_system(cfg, model, added_mass=added_mass)
    fused = FusedRhs.from_system(system)
    assert (fused.mass_inverse is not None) == added_mass
    rng = np.random.default_rng(RNG_SEED)
    n_flaps, n_engines = len(system.flap_names), system.engines.n_engines
    for y in _states(system, rng, 4):
        flaps, thrust = 0.2 * rng.normal(size=n_flaps), 30.0 * rng.normal(size=n_engines)
        for load_factor in (1.0, 0.3):
            compiled = fused(y, flaps, thrust, load_factor)
            reference = fused.numpy_rhs(y, flaps, thrust, load_factor)
            assert np.array_equal(fused.bound(flaps, thrust, load_factor)(y), compiled)  # the closed loop's path
            for block in (system.structure.layout.q1, system.structure.layout.q2, system.structure.layout.quat,
                          system.structure.layout.r0, system.lag):
                scale = np.abs(reference[block]).max()
                np.testing.assert_allclose(compiled[block], reference[block], rtol=0, atol=1e-13 * scale)
    with pytest.raises(ValueError, match="flap"):
        fused(y, flaps[:0], thrust)
