"""Exponential Runge–Kutta plant integrator: the linearised dynamics exactly, the nonlinear remainder explicitly.

The full-order aeroelastic state y (n,) obeys y' = f(t, y). With J (n, n) the Jacobian of f at an anchor state
(the trim) the system is split as y' = J y + N(t, y), N = f − J y. The stiff part — the lightly damped structural
modes up to ~590 rad/s of the flying wing, which limit an explicit method to millisecond steps — is linear to
within the remainder and is propagated exactly through the φ-functions of hJ,

    φ0(z) = e^z,   φ_{k+1}(z) = (φ_k(z) − 1/k!) / z,

so the high modes keep their own frequency and damping (no numerical damping, no stability limit from them);
only N is sampled, and N varies on the slow flight-dynamic and control time scales. The scheme is the fourth-
order method of Cox & Matthews (J. Comput. Phys. 176, 2002, "ETDRK4") written with D(Y) = N(Y) − N(y_n)
(Hochbruck & Ostermann, Acta Numerica 19, 2010, eq. (2.42)); a second-order solution from the same four stages
(ETD2 with the end-point stage) gives the embedded error estimate. Steps are h = L / 2^k on each output segment
of length L (the 0.2-s ZOH control interval in the closed loop), so only a ladder of a few step sizes occurs and
the φ-matrices are computed once per J (Taylor series of hJ / 2^s and the doubling formulas of Skaflestad &
Wright, Appl. Numer. Math. 59, 2009) and reused for every interval, and by every run that shares the
linearisation (:meth:`Linearisation.shared`): restarting at an input jump costs nothing. When the state moves far
from the anchor the remainder becomes stiff and the step controller halves the step; by the linearisation's
policy J is then re-evaluated at the current state once the steps fall three levels below those after the last
evaluation, and at every segment start while the segments need 2^6 or more steps (:data:`REFRESH_LEVEL`). The
step error is measured per component, or per group of states with one physical scale (:func:`error_scale`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from math import factorial

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Rhs = Callable[[float, FloatArray], FloatArray]
Jacobian = Callable[[FloatArray], FloatArray]


def finite_difference_rhs_jacobian(rhs: Rhs, y: FloatArray, t: float = 0.0, rel_step: float = 1e-7) -> FloatArray:
    """Forward-difference Jacobian ∂f/∂y (n, n) of ``rhs`` at (t, y (n,)): one RHS call per state, steps
    ``rel_step`` · max(1, |y_i|)."""
    y = np.asarray(y, dtype=float)
    f0 = rhs(t, y)
    h = rel_step * np.maximum(1.0, np.abs(y))
    columns = [(rhs(t, y + h[k] * e) - f0) / h[k] for k, e in enumerate(np.eye(y.size))]
    return np.column_stack(columns)


def phi_taylor(B: FloatArray, order: int = 3, terms: int = 14) -> list[FloatArray]:
    """[φ0(B), …, φ_order(B)] (each (n, n)) by the truncated Taylor series φ_k(B) = Σ_j B^j / (j + k)!; accurate
    to round-off for ‖B‖ ≤ 1/4 with the default 14 terms."""
    n = B.shape[0]
    powers = [np.eye(n)]
    for _ in range(1, terms):
        powers.append(powers[-1] @ B)
    return [sum(P / factorial(j + k) for j, P in enumerate(powers)) for k in range(order + 1)]


def taylor_terms(norm: float, tolerance: float = 2.0**-56, most: int = 14) -> int:
    """Terms of :func:`phi_taylor` for ‖B‖₁ = ``norm``: the fewest m with norm^m / m! ≤ ``tolerance`` (the first
    omitted term of φ0, the largest of the four), at most ``most`` (13 at ‖B‖₁ = 1/4, 8 at 1/64)."""
    term, m = 1.0, 0
    while term > tolerance and m < most:
        m += 1
        term *= norm / m
    return max(m, 2)


def phi_double(phis: list[FloatArray]) -> list[FloatArray]:
    """φ_k(2B) from φ_0..φ_3(B) (k = 0..3): φ_k(2B) = 2^-k [φ0(B) φ_k(B) + Σ_{j=1..k} φ_j(B) / (k − j)!]
    (Skaflestad & Wright 2009, eq. (2.6))."""
    p0, p1, p2, p3 = phis
    return [
        p0 @ p0,
        0.5 * (p0 @ p1 + p1),
        0.25 * (p0 @ p2 + p1 + p2),
        0.125 * (p0 @ p3 + 0.5 * p1 + p2 + p3),
    ]


@dataclass(frozen=True)
class StepMatrices:
    """The matrices of one ETDRK4 step of size h for y' = J y + N: ``half`` = (h/2) φ1(hJ/2), ``full`` = h φ1(hJ),
    ``b2`` = h (2φ2 − 4φ3)(hJ) (weight of the two midpoint stages, also the error-estimate matrix),
    ``b4`` = h (−φ2 + 4φ3)(hJ) (weight of the end-point stage); all (n, n)."""

    half: FloatArray
    full: FloatArray
    b2: FloatArray
    b4: FloatArray


def step_ladder(J: FloatArray, h: float, levels: int) -> dict[int, StepMatrices]:
    """StepMatrices for h / 2^k, k = 0..levels−1 (J (n, n)): Taylor series at hJ / 2^s with ‖hJ / 2^s‖₁ ≤ 1/4,
    then s doublings; every level is a by-product of the doublings of the coarsest one."""
    norm = float(np.abs(h * J).sum(axis=0).max())
    s = max(levels + 1, int(np.ceil(np.log2(max(norm, 1e-300) / 0.25))) + 1)
    phis = phi_taylor(h * J / 2.0**s, terms=taylor_terms(norm / 2.0**s))
    by_scale: dict[int, list[FloatArray]] = {}
    for level in range(s, -1, -1):  # phis = φ(hJ / 2^level)
        if level <= levels:
            by_scale[level] = phis
        if level > 0:
            phis = phi_double(phis)
    ladder = {}
    for k in range(levels):
        step = h / 2.0**k
        _, p1, p2, p3 = by_scale[k]
        ladder[k] = StepMatrices(
            half=(step / 2) * by_scale[k + 1][1], full=step * p1, b2=step * (2 * p2 - 4 * p3), b4=step * (-p2 + 4 * p3)
        )
    return ladder


NARROW_BELOW, NARROW_LEVELS = 2, 4
"""Batch of step-matrix levels computed for a level k ≥ ``Linearisation.levels``: k − 2 … k + 1. Such levels occur
after refreshes far from the anchor, where every segment gets a new J: a narrow batch needs fewer doublings
(the doublings run from the Taylor scale to the coarsest level of the batch), 29 instead of 49 products of
367 × 367 matrices on the flying wing at k = 8 (same Taylor scale there, so the same matrices)."""


REFRESH_LEVEL = 6
"""Segment level from which J is re-evaluated at every segment start (far from the anchor). A refresh (closed-form J
plus the φ-matrix ladder of the 367-state plant) costs about as much as 2^6 ETDRK4 steps' RHS calls (4 per step),
and a J taken at the segment start lets the steps grow: measured on the Fig. 11 point v2(0) = 1 m/s, M2(0) = 40 kNm
under the linear MPC (levels 7-8 from the start), 2.25x fewer RHS calls over the first 3 s, outputs changed by
< 4e-5 of their peaks (the integrator's tolerance). Near trim (levels 0-3) nothing changes."""


@dataclass
class Linearisation:
    """The linear part J of the split y' = J y + N(t, y) and its cached step matrices.

    ``jacobian`` y (n,) -> J (n, n); J is evaluated at the first state integrated (the trim, for the plant) and
    re-evaluated only on a refresh. ``ladder`` caches :class:`StepMatrices` by (segment length, level). Reuse one
    Linearisation for all intervals of a run (the closed loop) so the matrices are computed once.
    """

    jacobian: Jacobian
    levels: int = 7
    J: FloatArray | None = None
    anchor: FloatArray | None = None
    refreshes: int = 0
    hint: int = 0
    base_level: int = 0
    ladder: dict[tuple[float, int], StepMatrices] = field(default_factory=dict)
    error_groups: tuple[slice, ...] = ()
    """Blocks of the state measured together by the step-size control (:func:`error_scale`)."""
    refresh_levels: int | None = 3
    """Re-evaluate J once the steps fall this many levels below those after the last evaluation (None: never)."""
    refresh_level: int | None = REFRESH_LEVEL
    """Re-evaluate J at every segment that starts at this level or finer (None: never; :data:`REFRESH_LEVEL`)."""

    def shared(self) -> Linearisation:
        """A fresh Linearisation (own step-level state and refresh count) on the same J, anchor and cached step
        matrices: a run started from it reuses every matrix computed so far, and the matrices it adds at this J
        are kept for the next run (a refresh gives the run its own J and cache)."""
        return replace(self, refreshes=0, hint=0, base_level=0)

    def ensure(self, y: FloatArray) -> None:
        if self.J is None:
            self.refresh(y)

    def refresh(self, y: FloatArray) -> None:
        """Re-evaluate J at y (n,) and drop the cached matrices."""
        self.J = np.asarray(self.jacobian(np.asarray(y, dtype=float)), dtype=float)
        self.anchor = np.array(y, dtype=float)
        self.ladder = {}
        self.refreshes += 1

    def matrices(self, length: float, level: int) -> StepMatrices:
        key = (round(length, 12), level)
        if key not in self.ladder:
            assert self.J is not None
            top, count = max(0, level - self.levels + 1), self.levels  # the batch of levels containing ``level``
            if level >= self.levels:  # far from the anchor (J refreshed there): levels − 2 … + 1 only
                top, count = level - NARROW_BELOW, NARROW_LEVELS
            batch = step_ladder(self.J, length / 2.0**top, count)
            self.ladder.update({(key[0], top + k): m for k, m in batch.items()})
        return self.ladder[key]


def etdrk4_step(rhs: Rhs, J: FloatArray, m: StepMatrices, t: float, h: float, y: FloatArray, fy: FloatArray
                ) -> tuple[FloatArray, FloatArray]:
    """One ETDRK4 step of size h from (t, y (n,)) with fy = f(t, y); returns (y_{n+1}, error estimate), both (n,).

    With D(Y) = f(Y) − fy − J (Y − y):  a = y + ½h φ1(½hJ) fy,  b = a + ½h φ1(½hJ) D(a),
    c = a + ½h φ1(½hJ) (f(a) + 2 D(b) − D(a)),  y_{n+1} = y + h φ1 fy + h(2φ2 − 4φ3)(D(a) + D(b))
    + h(−φ2 + 4φ3) D(c); the embedded ETD2 solution y + h φ1 fy + h φ2 D(c) differs by h(2φ2 − 4φ3)(D(a) + D(b)
    − D(c)).
    """

    def remainder(tau: float, Y: FloatArray) -> tuple[FloatArray, FloatArray]:
        fY = rhs(tau, Y)
        return fY, fY - fy - J @ (Y - y)

    a = y + m.half @ fy
    fa, Da = remainder(t + h / 2, a)
    b = a + m.half @ Da
    _, Db = remainder(t + h / 2, b)
    c = a + m.half @ (fa + 2 * Db - Da)
    _, Dc = remainder(t + h, c)
    y_new = y + m.full @ fy + m.b2 @ (Da + Db) + m.b4 @ Dc
    return y_new, m.b2 @ (Da + Db - Dc)


@dataclass
class ExponentialRun:
    """Raw result of :func:`integrate_exponential`: samples ``t`` (T,), ``y`` (T, n); ``y_end`` (n,) the state
    where the run stopped at ``t_end``; ``steps`` accepted and ``rejected`` steps; ``n_rhs`` RHS calls."""

    t: FloatArray
    y: FloatArray
    t_end: float
    y_end: FloatArray
    success: bool
    message: str
    n_rhs: int
    steps: int
    rejected: int


GROUP_FLOOR = 0.1
"""Within an error group (:attr:`Linearisation.error_groups`) every component's error scale is at least
atol + rtol · GROUP_FLOOR · (RMS of the group)."""


def error_scale(y: FloatArray, y_new: FloatArray, rtol: float, atol: float, groups: tuple[slice, ...] = (),
                anchor: FloatArray | None = None) -> FloatArray:
    """Error scale (n,) of a step from y to y_new (n,): atol + rtol max(|y_i|, |y_new_i|), and within each block of
    ``groups`` at least atol + rtol · :data:`GROUP_FLOOR` · RMS of the block of y_new − ``anchor`` (n,) (the
    linearisation point; None: 0).

    A group is a set of states with one physical scale: the modal coordinates of the plant (q1, q2), whose squares
    sum to twice the structural energy (seed eqs. (1)–(2)), so that a lightly excited high mode is held to a
    fraction of the whole modal motion about the anchor rather than to ``atol`` in its own coordinate (that component-wise
    scale over-resolves the high modes when the aircraft is far from trim:
    docs/studies/plant_integrator.md §7)."""
    magnitude = np.maximum(np.abs(y), np.abs(y_new))
    for block in groups:
        values = y_new[block] if anchor is None else y_new[block] - anchor[block]
        np.maximum(magnitude[block], GROUP_FLOOR * np.sqrt(values @ values / max(values.size, 1)), out=magnitude[block])
    return atol + rtol * magnitude


def _segments(t_end: float, t_eval: FloatArray | None, max_step: float | None) -> list[float]:
    """Segment end points in (0, t_end]: the output times, each gap split into equal pieces ≤ ``max_step``."""
    points = [0.0] + ([] if t_eval is None else sorted(float(t) for t in t_eval if 0.0 < t < t_end)) + [t_end]
    ends = []
    for start, stop in zip(points[:-1], points[1:], strict=True):
        pieces = 1 if max_step is None else max(1, int(np.ceil((stop - start) / max_step - 1e-9)))
        ends.extend(start + (stop - start) * np.arange(1, pieces + 1) / pieces)
    return ends


def integrate_exponential(
    rhs: Rhs,
    y0: FloatArray,
    t_end: float,
    t_eval: FloatArray | None,
    linearisation: Linearisation,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_step: float | None = None,
    divergence_limit: float = 1e8,
    refresh_levels: int | None = None,
    max_level: int = 40,
    refresh_level: int | None = None,
) -> ExponentialRun:
    """Integrate y' = rhs(t, y) from y0 (n,) over [0, t_end] with ETDRK4 (:func:`etdrk4_step`).

    Each segment between output times (``t_eval``; every accepted step if None) is covered by 2^k equal steps;
    k starts from the previous segment's, grows by one on a rejected step (RMS of error / (atol + rtol |y|) > 1)
    and falls by one when the error is below 1/10 and the position allows the doubled step. When k exceeds the
    level reached just after the last Jacobian evaluation by ``refresh_levels``, J is re-evaluated at the
    segment start (once per segment); J is also re-evaluated at the start of every segment that begins at level
    k >= ``refresh_level``, keeping k (:data:`REFRESH_LEVEL`). Both default to the linearisation's
    (:attr:`Linearisation.refresh_levels`, :attr:`Linearisation.refresh_level`; 0 or None: never). The error of
    a step is measured by :func:`error_scale` with the linearisation's ``error_groups``. A non-finite state or max|y| > ``divergence_limit`` ends the run with
    success False and message "diverged"; k > ``max_level`` ends it with "step size too small".
    """
    lin = linearisation
    refresh_levels = lin.refresh_levels if refresh_levels is None else refresh_levels
    refresh_levels = 10**6 if not refresh_levels else refresh_levels
    refresh_level = lin.refresh_level if refresh_level is None else refresh_level
    y = np.array(y0, dtype=float)
    fresh = lin.J is None
    lin.ensure(y)
    counter = [0]

    def f(t: float, x: FloatArray) -> FloatArray:
        counter[0] += 1
        return rhs(t, x)

    samples_t: list[float] = []
    samples_y: list[FloatArray] = []
    if t_eval is not None and np.any(np.isclose(t_eval, 0.0, atol=1e-14)):
        samples_t.append(0.0)
        samples_y.append(y.copy())
    t, level, steps, rejected = 0.0, lin.hint, 0, 0
    success, message = True, "completed"
    for stop in _segments(t_end, t_eval, max_step):
        start, length, refreshed = t, stop - t, fresh
        fresh = False
        position = 0  # steps of the current size done in this segment
        if level > lin.base_level + refresh_levels:
            lin.refresh(y)
            refreshed, level = True, lin.base_level
        elif refresh_level is not None and level >= refresh_level and not refreshed:
            lin.refresh(y)
            refreshed = True
        fy = f(t, y)
        while True:
            h = length / 2.0**level
            assert lin.J is not None
            y_new, err = etdrk4_step(f, lin.J, lin.matrices(length, level), t, h, y, fy)
            scale = error_scale(y, y_new, rtol, atol, lin.error_groups, lin.anchor)
            norm = float(np.sqrt(np.mean((err / scale) ** 2)))
            if not np.isfinite(norm) or norm > 1.0:
                rejected += 1
                level, position = level + 1, 2 * position
                if level > max_level:
                    success, message = False, "step size too small"
                    break
                if level > lin.base_level + refresh_levels and not refreshed and position == 0:
                    lin.refresh(y)
                    refreshed, level = True, lin.base_level
                continue
            steps += 1
            position += 1
            t, y = start + length * position / 2.0**level, y_new
            if t_eval is None:
                samples_t.append(t)
                samples_y.append(y.copy())
            if not np.all(np.isfinite(y)) or np.max(np.abs(y)) > divergence_limit:
                success, message = False, "diverged"
                break
            if position == 2**level:
                break
            if norm < 0.1 and level > 0 and position % 2 == 0:
                level, position = level - 1, position // 2
            fy = f(t, y)
        if refreshed:
            lin.base_level = level
        lin.hint = level
        if not success:
            break
        t = stop
        if t_eval is not None and np.any(np.isclose(t_eval, stop, rtol=0.0, atol=1e-12 * max(1.0, stop))):
            samples_t.append(stop)
            samples_y.append(y.copy())
    n = y.size
    return ExponentialRun(
        np.array(samples_t), np.array(samples_y).reshape(-1, n), t, y, success, message, counter[0], steps, rejected
    )


# ---------------------------------------------------------------------------------------------------------------
# modal (paired-diagonal) linear part: free vibration of the structure


def phi_scalars(z: NDArray[np.complex128], order: int = 3) -> list[NDArray[np.complex128]]:
    """[φ0(z), …, φ_order(z)] elementwise for complex z (K,): Taylor series Σ_j z^j / (j + k)! (24 terms) where
    |z| < 1/2 (no cancellation), the closed forms φ_{k+1} = (φ_k − 1/k!) / z elsewhere."""
    z = np.asarray(z, dtype=complex)
    small = np.abs(z) < 0.5
    out = [np.exp(z)]
    zs = np.where(small, 1.0, z)
    for k in range(order):
        out.append((out[-1] - 1.0 / factorial(k)) / zs)
    if np.any(small):
        w = z[small]
        for k in range(order + 1):
            terms = np.zeros_like(w)
            for j in range(23, -1, -1):  # Horner: Σ_j w^j / (j + k)!
                terms = terms * w + 1.0 / factorial(j + k)
            out[k][small] = terms
    return out


@dataclass(frozen=True)
class PairedOperator:
    """A function of the modal linear part A of seed eq. (2) as a linear operator on states (n,).

    A pairs q1_i and q2_i of each elastic mode: (q1_i, q2_i)' = ω_i (q2_i, −q1_i), i.e. A = ω_i J on the pair with
    J = [[0, 1], [−1, 0]], J² = −I; every other state (rigid q1, quaternion, position, appended quadratures) has
    A = 0. A real analytic f then acts as f(hA) = Re f(ihω) I + Im f(ihω) J on each pair and as f(0) elsewhere:
    ``diag`` (n,) the identity coefficients, ``off`` (K,) the J coefficients of the pairs whose first and second
    states are ``first`` and ``second`` (slices of K states each). Applying it (``@``) costs O(n).
    """

    diag: FloatArray
    off: FloatArray
    first: slice
    second: slice

    def __matmul__(self, x: FloatArray) -> FloatArray:
        out = self.diag * x
        out[self.first] += self.off * x[self.second]
        out[self.second] -= self.off * x[self.first]
        return out

    def dense(self) -> FloatArray:
        """The (n, n) matrix (tests)."""
        return np.column_stack([self @ e for e in np.eye(self.diag.size)])


def paired_function(values: NDArray[np.complex128], unpaired: complex, n: int, first: slice, second: slice,
                    scale: float = 1.0) -> PairedOperator:
    """scale · f(hA) as a :class:`PairedOperator` from f(ihω) (K,) on the pairs and f(0) = ``unpaired``."""
    diag = np.full(n, scale * float(np.real(unpaired)))
    diag[first] = scale * values.real
    diag[second] = scale * values.real
    return PairedOperator(diag, scale * values.imag, first, second)


@dataclass
class ModalLinearisation(Linearisation):
    """The exact, constant linear part of the structural equations (seed eq. (2)): A = ω J on each elastic
    (q1_i, q2_i) pair (:class:`PairedOperator`). Its step matrices are closed-form scalars per mode (no dense
    φ-matrices, no Jacobian), so the stiff high modes cost O(n) per step; the nonlinear couplings and the loads
    form the explicitly sampled remainder. Never refreshed: A does not depend on the state."""

    omega: FloatArray | None = None  # (K,) of the pairs
    size: int = 0
    first: slice = field(default_factory=lambda: slice(0))
    second: slice = field(default_factory=lambda: slice(0))

    def __post_init__(self) -> None:
        assert self.omega is not None
        self.J = PairedOperator(np.zeros(self.size), np.asarray(self.omega, float).copy(), self.first, self.second)

    def refresh(self, y: FloatArray) -> None:  # A is exact and constant
        self.anchor = np.array(y, dtype=float)

    def matrices(self, length: float, level: int) -> StepMatrices:
        key = (round(length, 12), level)
        if key not in self.ladder:
            h = length / 2.0**level
            z = 1j * h * np.asarray(self.omega, float)
            _, p1h, _, _ = phi_scalars(z / 2)
            _, p1, p2, p3 = phi_scalars(z)
            n, a, b = self.size, self.first, self.second
            self.ladder[key] = StepMatrices(
                half=paired_function(p1h, 1.0, n, a, b, h / 2),
                full=paired_function(p1, 1.0, n, a, b, h),
                b2=paired_function(2 * p2 - 4 * p3, 2 / 2 - 4 / 6, n, a, b, h),
                b4=paired_function(-p2 + 4 * p3, -1 / 2 + 4 / 6, n, a, b, h),
            )
        return self.ladder[key]


def modal_linearisation(omega: FloatArray, n_rigid: int, size: int) -> ModalLinearisation:
    """The :class:`ModalLinearisation` of a state [q1 (N) | q2 (N − n_rigid) | anything else] of total ``size``,
    omega (N,) the natural frequencies (rigid first)."""
    n = omega.size
    return ModalLinearisation(
        jacobian=lambda y: np.zeros((0, 0)), omega=np.asarray(omega[n_rigid:], float), size=size,
        first=slice(n_rigid, n), second=slice(n, 2 * n - n_rigid), refresh_levels=None, refresh_level=None,
    )


def integrate_modal_exponential(rhs: Rhs, y0: FloatArray, t_end: float, t_eval: FloatArray | None,
                                omega: FloatArray, n_rigid: int, rtol: float = 1e-8, atol: float = 1e-10,
                                max_step: float | None = None, divergence_limit: float = 1e8) -> ExponentialRun:
    """:func:`integrate_exponential` with the exact modal linear part (:func:`modal_linearisation`) of a
    structural state y0 (n,) (q1, q2 first): ETDRK4 with ETD2 error control, no Jacobian refresh."""
    lin = modal_linearisation(omega, n_rigid, np.size(y0))
    return integrate_exponential(rhs, y0, t_end, t_eval, lin, rtol=rtol, atol=atol, max_step=max_step,
                                 divergence_limit=divergence_limit)
