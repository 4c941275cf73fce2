"""The compiled MPC step kernels (vfapipe.jit, vfapipe.control.mpc_kernels, vfapipe.rom.discrete_kernels) against
the numpy reference implementations they replace (``compiled=False``), and against the independent sparse-KKT
and augmented-expm references of tests/control/test_mpc.py and tests/rom/test_discrete_fast.py."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla

from tests.control.test_mpc import _fast_unstable_plant, _random_qp_data, _sparse_kkt_solution
from tests.rom.test_discrete import N_INPUTS as ROM_INPUTS
from tests.rom.test_discrete import N_STATES as ROM_STATES
from tests.rom.test_discrete import random_rom
from vfapipe import jit
from vfapipe.control.mpc import CondensedFactor, CondensedSolver, MPCWeights, RelinearisingMPC, RiccatiFactor
from vfapipe.rom.discrete import _CHUNKS, PHI_THETA, DiscreteModelBuilder, exp_and_phi1

pytestmark = pytest.mark.skipif(not jit.ENABLED, reason="numba not installed or VFAPIPE_JIT=0")

H = 15


def _relative(value: np.ndarray, reference: np.ndarray) -> float:
    return float(np.abs(value - reference).max() / np.abs(reference).max())


def _weights(proportional_terminal: bool) -> MPCWeights:
    """The seed's weights (W4 = 300 W1: the kernel's one-Gram branch) or W4 not proportional to W1."""
    weights = MPCWeights.paper()
    if proportional_terminal:
        return weights
    return MPCWeights(weights.W1, weights.W2, weights.W3, weights.W4 + np.diag(np.linspace(0.0, 50.0, 10)))


@pytest.mark.parametrize("proportional_terminal", [True, False])
@pytest.mark.parametrize("sigma", [0.06, 0.6])
def test_compiled_condensed_factor_and_solve_equal_the_numpy_reference(sigma: float,
                                                                      proportional_terminal: bool) -> None:
    """CondensedSolver(compiled=True) against compiled=False on the issue-11 QP data (unstable pair σ ± 0.56i,
    H = 15, outputs scaled by 0.1, references, u_{T-1}, affine term): the same Cholesky factor, optimum and
    predicted states to 1e-10 (relative; the Hessian's condition number is ≤ 1e9 where the fast path is
    accepted, so rounding differences of 1e-16 in the products stay below it), and both equal the sparse-KKT
    reference to 1e-8."""
    A, B, C = _fast_unstable_plant(sigma)
    C = 0.1 * C
    weights = _weights(proportional_terminal)
    s_T, Y_ref, U_ref, u_prev, affine = _random_qp_data(H)
    compiled = CondensedSolver(C, weights, H, compiled=True)
    reference = CondensedSolver(C, weights, H, compiled=False)
    assert compiled.compiled and not reference.compiled
    assert (compiled.terminal_ratio == 300.0) == proportional_terminal
    fast, slow = compiled.factor(A, B), reference.factor(A, B)
    assert fast is not None and slow is not None
    assert _relative(fast.cholesky, slow.cholesky) <= 1e-12
    assert np.all(np.triu(fast.cholesky, 1) == 0.0)
    for name in ("markov_t", "powers", "impulse"):
        assert _relative(getattr(fast, name), getattr(slow, name)) <= 1e-12, name
    kkt = _sparse_kkt_solution(A, B, C, weights, H, s_T, Y_ref, U_ref, u_prev, affine)
    for arguments in ((s_T,), (s_T, Y_ref, U_ref, u_prev, affine), (s_T, Y_ref[0], U_ref[0], u_prev, None)):
        (U_fast, X_fast), (U_slow, X_slow) = fast.solve(*arguments), slow.solve(*arguments)
        assert _relative(U_fast, U_slow) <= 1e-10
        assert _relative(X_fast, X_slow) <= 1e-10
    U_fast, _ = fast.solve(s_T, Y_ref, U_ref, u_prev, affine)
    assert _relative(U_fast, kkt) <= 1e-8
    for gain_fast, gain_slow in zip(fast.first_step_gains(), slow.first_step_gains(), strict=True):
        assert _relative(gain_fast, gain_slow) <= 1e-10


def test_compiled_condensed_factor_declines_where_the_reference_does() -> None:
    """Same soundness decisions as the numpy reference: accepted at σ = 0.06, 0.6 s⁻¹, declined at σ = 1
    (condition bound) and 5 s⁻¹ (growth of A^k), and for a non-finite model."""
    weights = MPCWeights.paper()
    for sigma in (0.06, 0.6, 1.0, 5.0):
        A, B, C = _fast_unstable_plant(sigma)
        C = 0.1 * C
        decisions = [CondensedSolver(C, weights, H, compiled=flag).factor(A, B) is not None for flag in (True, False)]
        assert decisions == [sigma < 1.0] * 2, sigma
    A[0, 0] = np.nan
    assert CondensedSolver(C, weights, H, compiled=True).factor(A, B) is None


@pytest.mark.parametrize("norm", [1e-3, 3.0, 900.0])
def test_exp_and_phi1_kernel_equals_reference_and_expm(norm: float) -> None:
    """The compiled (exp, φ1) equals the numpy exp_and_phi1 to 1e-13 and scipy's expm of [[X, I], [0, 0]] to
    1e-12 (relative), from no scaling to 10 doublings."""
    from vfapipe.rom.discrete_kernels import exp_and_phi1_kernel

    rng = np.random.default_rng(5)
    X = rng.standard_normal((15, 15)) + np.diag(np.linspace(-3.0, 1.0, 15))
    X *= norm / np.linalg.norm(X, 1)
    augmented = np.zeros((30, 30))
    augmented[:15, :15], augmented[:15, 15:] = X, np.eye(15)
    exact = sla.expm(augmented)
    for value, reference, independent in zip(exp_and_phi1_kernel(X, _CHUNKS, PHI_THETA), exp_and_phi1(X),
                                             (exact[:15, :15], exact[:15, 15:]), strict=True):
        assert _relative(value, reference) <= 1e-13
        assert _relative(value, independent) <= 1e-12


@pytest.mark.parametrize("heading_state", [False, True])
def test_compiled_discrete_model_equals_the_numpy_builder(heading_state: bool) -> None:
    """DiscreteModelBuilder(compiled=True) equals compiled=False to 1e-13, with a singular Jacobian and with the
    state-input coupling N_r (about an input u and about trim)."""
    rom = random_rom(2, heading_state=heading_state)
    rng = np.random.default_rng(9)
    s = 0.5 * rng.standard_normal(ROM_STATES)
    coupled = replace(rom, N_r=rng.standard_normal((ROM_STATES, ROM_STATES, ROM_INPUTS)))
    for model, u in ((rom, None), (coupled, None), (coupled, 0.3 * np.ones(ROM_INPUTS))):
        fast, slow = DiscreteModelBuilder(model, 0.2, compiled=True), DiscreteModelBuilder(model, 0.2, compiled=False)
        for value, reference in zip(fast(s, u), slow(s, u), strict=True):
            assert _relative(value, reference) <= 1e-13


def test_fused_relinearising_step_equals_the_numpy_mpc_along_a_trajectory() -> None:
    """RelinearisingMPC with the compiled model and solver (one fused kernel call per step) against the numpy
    reference MPC on a random quadratic ROM along a trajectory that leaves the condensed fast path (the
    Riccati fallback at the large states): the applied inputs, plans and predictions equal to 1e-9."""
    rom = random_rom(4, quadratic=0.3)
    weights = MPCWeights(np.eye(3), 0.1 * np.eye(ROM_INPUTS), np.eye(ROM_INPUTS), 10.0 * np.eye(3))
    fast = RelinearisingMPC(DiscreteModelBuilder(rom, 0.2), rom.C_r, weights, H, update=True)
    slow = RelinearisingMPC(DiscreteModelBuilder(rom, 0.2, compiled=False), rom.C_r, weights, H, update=True,
                            compiled=False)
    assert fast._fused is not None and slow._fused is None
    rng = np.random.default_rng(11)
    kinds = set()
    for k in range(12):
        s = (0.05 if k < 6 else 3.0) * rng.standard_normal(ROM_STATES)
        u_fast, u_slow = fast.step(s, Y_ref=0.01 * np.ones(3)), slow.step(s, Y_ref=0.01 * np.ones(3))
        assert type(fast.qp) is type(slow.qp)
        kinds.add(type(fast.qp))
        assert _relative(u_fast, u_slow) <= 1e-9
        assert _relative(fast.last_plan, slow.last_plan) <= 1e-9
        assert _relative(fast.last_prediction, slow.last_prediction) <= 1e-9
    assert kinds == {CondensedFactor, RiccatiFactor}


def test_non_finite_state_gives_a_failed_qp_not_a_hang() -> None:
    """A non-finite state (a diverged plant) makes the fused step raise LinAlgError (the campaigns' "mpc_failed"),
    as the Riccati recursion does for a non-finite model."""
    rom = random_rom(4, quadratic=0.3)
    weights = MPCWeights(np.eye(3), 0.1 * np.eye(ROM_INPUTS), np.eye(ROM_INPUTS), 10.0 * np.eye(3))
    mpc = RelinearisingMPC(DiscreteModelBuilder(rom, 0.2), rom.C_r, weights, H, update=True)
    for value in (np.inf, np.nan):
        with pytest.raises(np.linalg.LinAlgError):
            mpc.step(np.full(ROM_STATES, value))
