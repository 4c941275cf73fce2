"""Quadratic model around trim and its balanced nonlinear ROMs (seed eqs. (12)–(18); THEORY §7–§8).

From the exact model relative to trim, q' = f(q, u) (:class:`~vfapipe.trim.perturbation.PerturbationModel`):
  S_A = df/dq, S_B = df/du (central differences at trim), S_C = Table 3 outputs (linear);
  Q(x, y) = 1/2 d^2 f/dq^2 [x, y] at u = 0, never formed: the reduced tensor of eq. (18) is polarised
  directly along the columns of R^dagger (4 Ns (Ns+1)/2 evaluations of f).
Dropping the q–u cross terms is exactly the seed's "control acts only linearly" (default); with
``control_coupling`` the bilinear term N(q, u) = d^2 f/dq du [q, u] is kept and projected as well
(N_r of :func:`~vfapipe.rom.quadratic.reduced_input_coupling_tensor`). Gravity and all other terms are kept to
second order (cubic and higher terms — e.g. V_inf lambda q1, the trigonometry of the
Euler angles, the strain-integration exponentials — are truncated).
Balanced truncation keeps every mode with Re >= -eps exactly (the unstable phugoid and the heading
zero) and ranks the stable part by Hankel singular values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfapipe.rom.balanced import (
    BalancedROM,
    balanced_truncation,
    balancing_factors,
    bode,
    split_unstable,
    stable_gramians,
)
from vfapipe.rom.frequency_limited import frequency_limited_factors
from vfapipe.rom.quadratic import QuadraticROM, reduced_input_coupling_tensor, reduced_quadratic_tensor
from vfapipe.trim.perturbation import PerturbationModel


@dataclass(frozen=True)
class LinearModel:
    """Full-order linear model at trim: S_A (Nq, Nq), S_B (Nq, 6), S_C (10, Nq)."""

    S_A: np.ndarray
    S_B: np.ndarray
    S_C: np.ndarray
    input_names: list[str]
    output_names: list[str]

    @property
    def n_states(self) -> int:
        return self.S_A.shape[0]


def linear_model(perturbation: PerturbationModel) -> LinearModel:
    """eq. (13) without Q and eq. (14) at trim."""
    S_A, S_B = perturbation.linearise()
    return LinearModel(S_A, S_B, perturbation.outputs_matrix(), list(perturbation.input_names),
                       list(perturbation.output_names))


GUST_COMPONENT = {"vertical": 2, "lateral": 0}
"""Inertial component of a gust direction (:func:`~vfapipe.aero.gusts.gust_direction`: up +z, starboard +x)."""


def uniform_gust_shapes(perturbation: PerturbationModel, directions: tuple[str, ...] = ("vertical",)) -> np.ndarray:
    """(Nq, 2 n_dir) gust input shapes: the columns of S_E (:meth:`~vfapipe.trim.perturbation.PerturbationModel.gust_input_matrix`,
    Küssner route) summed over the strips, i.e. ∂f/∂(uniform gust) of every direction, the inertial part g then
    the Küssner-lagged part ĝ: [g_d1, g_d2, ..., ĝ_d1, ĝ_d2, ...]."""
    S_E = perturbation.gust_input_matrix(kussner=True)
    n_strips = S_E.shape[1] // 6
    return np.column_stack([S_E[:, 3 * n_strips * part + GUST_COMPONENT[d]: 3 * n_strips * (part + 1): 3].sum(axis=1)
                            for part in (0, 1) for d in directions])


def gust_balancing_inputs(linear: LinearModel, shapes: np.ndarray, weight: float, eps: float) -> np.ndarray:
    """[S_B, w G] (Nq, 6 + n_g): the control inputs and the gust shapes G (Nq, n_g) scaled so that the trace of
    the gust block's controllability gramian (stable part) is ``weight`` times the control inputs'. Balancing on
    these inputs keeps the gust response in the ROM (docs/theory_gusts.md); B_r stays R S_B."""
    split = split_unstable(linear.S_A, eps)
    C_s = linear.S_C @ split.S_s

    def gramian_trace(B: np.ndarray) -> float:
        return float(np.trace(stable_gramians(split.A_s, split.Pi_s @ B, C_s)[0]))

    scale = np.sqrt(weight * gramian_trace(linear.S_B) / gramian_trace(shapes))
    return np.hstack([linear.S_B, scale * shapes])


@dataclass(frozen=True)
class Reduction:
    linear: LinearModel
    roms: dict[int, QuadraticROM]
    balanced: dict[int, BalancedROM]
    hankel_singular_values: np.ndarray
    n_unstable: int
    full_poles: np.ndarray


def reduce(
    perturbation: PerturbationModel,
    specs: list[tuple[int, float | None]] | list[tuple[int, float | None, str]]
    | list[tuple[int, float | None, str, float | None, tuple[str, ...]]],
    eps: float = 1e-3,
    step: float = 1e-3,
    control_coupling: bool = False,
) -> Reduction:
    """Balanced nonlinear ROMs (THEORY §8; eq. (18) by polarisation).

    ``specs``: (size, frequency limit [rad/s] or None[, selection]) per ROM; a limit balances the band-limited
    controllability gramian against the true observability one (:mod:`vfapipe.rom.frequency_limited`);
    selection "hankel" (default) keeps the balanced states of largest Hankel singular value, "nonlinear" the
    ones selected for the quadratic forcing (:mod:`vfapipe.rom.nonlinear_basis`); gust weight (default None, the
    seed's balancing on the control inputs) and gust directions (default vertical): also balance on those uniform gust
    shapes (:func:`uniform_gust_shapes`, :func:`gust_balancing_inputs`).
    ``control_coupling``: also project the bilinear state-input term (N_r).
    """
    linear = linear_model(perturbation)
    scales = perturbation.state_scales()
    factors_by_band = {}

    def f(q: np.ndarray) -> np.ndarray:
        return perturbation.rhs(q)

    roms, balanced = {}, {}
    for spec in specs:
        size, band = spec[0], spec[1]
        selection = spec[2] if len(spec) > 2 else "hankel"
        gust_weight = spec[3] if len(spec) > 3 else None
        directions = tuple(spec[4]) if len(spec) > 4 else ("vertical",)
        key = band if gust_weight is None else (band, gust_weight, directions)
        if key not in factors_by_band:
            inputs = linear.S_B
            if gust_weight is not None:
                inputs = gust_balancing_inputs(linear, uniform_gust_shapes(perturbation, directions), gust_weight, eps)
            gramians = None
            if band is not None:
                gramians = frequency_limited_factors(linear.S_A, inputs, linear.S_C, band, eps)
            factors_by_band[key] = balancing_factors(linear.S_A, inputs, linear.S_C, eps, gramian_factors=gramians)
        if selection == "nonlinear":
            from vfapipe.rom.nonlinear_basis import nonlinear_selection

            rom = nonlinear_selection(perturbation, linear.S_A, linear.S_B, linear.S_C, size, eps,
                                      factors=factors_by_band[key], h=step, scale=scales)
        else:
            rom = balanced_truncation(linear.S_A, linear.S_B, linear.S_C, size, eps, factors=factors_by_band[key])
        q_r = reduced_quadratic_tensor(f, rom.R, rom.R_pinv, h=step, scale=scales)
        n_r = None
        if control_coupling:
            n_r = reduced_input_coupling_tensor(
                perturbation.rhs, rom.R, rom.R_pinv, perturbation.n_inputs, h=step, scale=scales
            )
        roms[size] = QuadraticROM.from_balanced(rom, q_r, n_r)
        balanced[size] = rom
    classical = factors_by_band.get(None) or balancing_factors(linear.S_A, linear.S_B, linear.S_C, eps)
    return Reduction(
        linear=linear,
        roms=roms,
        balanced=balanced,
        hankel_singular_values=classical.hankel_singular_values,
        n_unstable=classical.n_unstable,
        full_poles=np.linalg.eigvals(linear.S_A),
    )


BODE_PAIRS = (("delta_s", "v3"), ("delta_a", "omega3"))
"""Seed Fig. 4: v3/delta_s (longitudinal) and omega3/delta_a (lateral)."""


def bode_pairs(input_names: list[str], output_names: list[str]) -> list[tuple[str, str]]:
    """(channel, output) pairs whose ROM Bode errors are reported: the seed's :data:`BODE_PAIRS` when the case has
    them (seed Fig. 4), else every channel x output pair."""
    seed = [(c, o) for c, o in BODE_PAIRS if c in input_names and o in output_names]
    return seed if len(seed) == len(BODE_PAIRS) else [(c, o) for c in input_names for o in output_names]


def bode_errors(linear: LinearModel, rom: QuadraticROM, omegas: np.ndarray) -> dict[str, dict[str, float]]:
    """Max |magnitude error| [dB] and |phase error| [deg] of the ROM vs the full linear model over ``omegas``
    (pairs :func:`bode_pairs`)."""
    out = {}
    for channel, output in bode_pairs(linear.input_names, linear.output_names):
        i, o = linear.input_names.index(channel), linear.output_names.index(output)
        mag_full, phase_full = bode(linear.S_A, linear.S_B, linear.S_C, omegas, i, o)
        mag_rom, phase_rom = bode(rom.A_r, rom.B_r, rom.C_r, omegas, i, o)
        dphase = (phase_rom - phase_full + 180.0) % 360.0 - 180.0
        out[f"{output}/{channel}"] = {
            "max_magnitude_error_db": float(np.max(np.abs(mag_rom - mag_full))),
            "max_phase_error_deg": float(np.max(np.abs(dphase))),
        }
    return out
