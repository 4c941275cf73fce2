"""Modal content of eigenvectors of S_A and identification of the flight-dynamic modes (THEORY §7.3; seed
Section IV.B, Fig. 5).

Content measure. An eigenvector v of S_A (N_q,) is weighted into energy-like units before taking fractions of
its squared magnitude, so that blocks with different physical units compare:

* Δq1, Δq2 weight 1 — mass-normalised modes: ½|q1|² is kinetic and ½|q2|² strain energy [J];
* ψ weight sqrt(M) V∞ — an attitude change ψ turns the flight velocity by V∞ ψ, i.e. the momentum of the whole
  aircraft (mass M) by sqrt(M) V∞ ψ in the same units as q1 (this makes Δu/V∞ and Δθ of a phugoid comparable);
* Δλ_{s,k} weight sqrt(M/Ns) β_k V∞/b_s — the steady upwash β_k V∞ λ/b that the lag state stores, weighted
  by the mass share of a strip.

The six rigid q1 components are named from their velocity at the reference node (body axes x starboard,
y forward, z up): a rigid mode with zero angular velocity is a translation along its dominant axis (x lateral,
y forward, z vertical), otherwise a rotation about the dominant axis of its angular velocity (x pitch rate,
y roll rate, z yaw rate). This names the constructed rigid modes of THEORY §2.2 in any order.

Eigenvectors. LAPACK's eigenvectors are unreliable inside clusters of (nearly) equal eigenvalues, and S_A has
many: the Jones lag states of strips with equal chord decay at exactly −β_k V∞/b in every combination that
produces no generalised force, and ψ3 (and, without gravity, ψ1, ψ2 and the forward speed) give exact zeros.
:func:`eigen_decomposition` checks every pair and rebuilds the inaccurate or degenerate ones.

Identification criteria (:func:`identify_flight_modes`). Each name picks at most one eigenpair by a test on
that pair's own eigenvalue and content, never on how many modes there are. In a very flexible aircraft the
flight modes carry much elastic and lag content, so the rigid threshold is low and each mode is recognised by
its *dominant rigid q1 component* (the largest of the six):

* a pair is *oscillatory* if |Im λ| > ``oscillatory_tol`` (1 + |λ|); one member of each pair (Im λ > 0) is used;
  roots with |λ| ≤ ``zero_tol`` are *neutral*;
* ``heading``: the neutral root with the largest heading (ψ3) fraction, which must exceed ½ (the exact zero of
  ψ3, on which no state depends);
* *candidates*: non-neutral roots whose rigid content (six rigid q1 plus the three ψ) is at least
  ``min_rigid_fraction``; *longitudinal* if (forward, vertical, pitch rate, pitch) outweigh (lateral, roll
  rate, yaw rate, roll, heading), else *lateral*;
* ``phugoid``: oscillatory longitudinal candidate, dominant component forward, (forward + pitch) > (vertical +
  pitch rate); the one of lowest frequency |Im λ|;
* ``short_period``: longitudinal candidate (oscillatory or real), dominant component vertical or pitch rate,
  (vertical + pitch rate) > forward, |λ| above the phugoid's (if any); the one with the largest (vertical +
  pitch rate);
* ``dutch_roll``: oscillatory lateral candidate, dominant component lateral (sideslip) or yaw rate; the one with
  the largest (lateral + roll rate + yaw rate);
* ``spiral``: the slowest (smallest |λ|) lateral candidate other than the Dutch roll, dominant component not
  the roll rate, real or with |Im λ| < |Re λ| (with lag and bending coupling the spiral can merge with another
  slow root into a heavily damped pair);
* ``roll``: lateral candidate other than the two above, dominant component roll rate; real roots first (the
  classical subsidence), else the oscillatory roll–bending root; then the largest roll-rate fraction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from threadpoolctl import threadpool_limits

from vfapipe.trim.perturbation import PerturbationModel, total_mass

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

RIGID_NAMES: tuple[str, ...] = ("forward", "lateral", "vertical", "pitch_rate", "roll_rate", "yaw_rate")
ATTITUDE_NAMES: tuple[str, ...] = ("pitch", "roll", "heading")
GROUP_NAMES: tuple[str, ...] = ("elastic_q1", "strain_q2", "lag")
CONTENT_NAMES: tuple[str, ...] = RIGID_NAMES + ATTITUDE_NAMES + GROUP_NAMES

LONGITUDINAL: tuple[str, ...] = ("forward", "vertical", "pitch_rate", "pitch")
LATERAL: tuple[str, ...] = ("lateral", "roll_rate", "yaw_rate", "roll", "heading")

_TRANSLATION_BY_AXIS = ("lateral", "forward", "vertical")
_ROTATION_BY_AXIS = ("pitch_rate", "roll_rate", "yaw_rate")
_PURE_TRANSLATION = 1e-8
_INVERSE_ITERATION_SHIFT = 1e-10


def rigid_mode_labels(model: PerturbationModel) -> list[str]:
    """Physical name of each rigid q1 component (n_rigid = 6,), from its node-0 velocity (module docstring)."""
    basis = model.system.structure.basis
    node0 = basis.velocity.reshape(basis.n_modes, -1, 6)[: basis.n_rigid, 0, :]  # (6, 6)
    labels = []
    for velocity in node0:  # six rigid modes
        v, w = velocity[:3], velocity[3:]
        if np.linalg.norm(w) > _PURE_TRANSLATION * np.linalg.norm(velocity):
            labels.append(_ROTATION_BY_AXIS[int(np.argmax(np.abs(w)))])
        else:
            labels.append(_TRANSLATION_BY_AXIS[int(np.argmax(np.abs(v)))])
    if sorted(labels) != sorted(RIGID_NAMES):
        raise ValueError(f"the rigid modes are not one translation/rotation per body axis: {labels}")
    return labels


def content_weights(model: PerturbationModel) -> FloatArray:
    """Weights (N_q,) that turn a perturbation state into energy-like units √J (module docstring)."""
    system = model.system
    mass = total_mass(system)
    speed = abs(model.trim_speed)
    beta = system.strips.lag_decay
    lag = np.sqrt(mass / system.strips.n_strips) * speed * (beta[None, :] / system.strips.semichord[:, None])
    return np.concatenate(
        [np.ones(model.n_q1 + model.n_q2), lag.reshape(-1), np.full(3, np.sqrt(mass) * speed)]
    )


@dataclass(frozen=True)
class ModalContent:
    """Fractions (n_vectors, 12) of the weighted squared magnitude of each eigenvector, columns
    :data:`CONTENT_NAMES` (six rigid q1, three ψ, elastic q1, q2, λ); every row sums to 1."""

    fractions: FloatArray

    def __getitem__(self, name: str) -> FloatArray:
        """Fraction (n_vectors,) of one named component."""
        return self.fractions[:, CONTENT_NAMES.index(name)]

    def total(self, names: tuple[str, ...] | list[str]) -> FloatArray:
        return sum((self[name] for name in names), start=np.zeros(self.fractions.shape[0]))

    @property
    def rigid(self) -> FloatArray:
        """Rigid q1 plus attitude fraction (n_vectors,)."""
        return self.total(RIGID_NAMES + ATTITUDE_NAMES)

    @property
    def longitudinal(self) -> FloatArray:
        return self.total(LONGITUDINAL)

    @property
    def lateral(self) -> FloatArray:
        return self.total(LATERAL)

    def as_dict(self, k: int) -> dict[str, float]:
        """Named fractions of eigenvector k."""
        return {name: float(value) for name, value in zip(CONTENT_NAMES, self.fractions[k], strict=True)}


def modal_content(eigenvectors: ArrayLike, model: PerturbationModel) -> ModalContent:
    """Content of the eigenvectors (N_q, n) (columns, real or complex; invariant to their scaling and phase)."""
    vectors = np.asarray(eigenvectors)
    if vectors.ndim == 1:
        vectors = vectors[:, None]
    power = np.abs(content_weights(model)[:, None] * vectors) ** 2  # (N_q, n)
    n_rigid = model.system.structure.basis.n_rigid
    labels = rigid_mode_labels(model)
    rigid = power[model.q1][:n_rigid]
    columns = {label: rigid[row] for row, label in enumerate(labels)}
    columns.update({name: power[model.psi.start + i] for i, name in enumerate(ATTITUDE_NAMES)})
    columns["elastic_q1"] = power[model.q1][n_rigid:].sum(axis=0)
    columns["strain_q2"] = power[model.q2].sum(axis=0)
    columns["lag"] = power[model.lag].sum(axis=0)
    fractions = np.stack([columns[name] for name in CONTENT_NAMES], axis=1)
    return ModalContent(fractions / fractions.sum(axis=1, keepdims=True))


def _relative_residual(A: FloatArray, lam: ComplexArray, vectors: ComplexArray) -> FloatArray:
    """|A v − λ v| / (|A|_F |v|) per column."""
    return np.linalg.norm(A @ vectors - vectors * lam, axis=0) / (
        np.linalg.norm(A) * np.linalg.norm(vectors, axis=0)
    )


def _null_space(A: FloatArray, mu: complex, dimension: int) -> ComplexArray:
    """The ``dimension`` right singular vectors of A − μI of smallest singular value (n, dimension), localised by
    column-pivoted QR: each vector is 1 on one pivot coordinate and 0 on the others (a canonical basis)."""
    shift = mu if mu.imag != 0.0 else mu.real
    _, _, vh = np.linalg.svd(A - shift * np.eye(A.shape[0]))
    basis = vh[-dimension:].conj().T
    _, _, pivots = scipy.linalg.qr(basis.T, mode="economic", pivoting=True)
    return basis @ np.linalg.inv(basis[pivots[:dimension], :])


def _inverse_iteration(A: FloatArray, mu: complex, start: ComplexArray, steps: int = 2) -> ComplexArray:
    """Eigenvector of the simple eigenvalue μ by inverse iteration from ``start`` (n,)."""
    shift = mu + _INVERSE_ITERATION_SHIFT * (1.0 + abs(mu))
    lu = scipy.linalg.lu_factor(A - shift * np.eye(A.shape[0]))
    vector = start.astype(complex)
    for _ in range(steps):
        vector = scipy.linalg.lu_solve(lu, vector)
        vector /= np.linalg.norm(vector)
    return vector


def eigen_decomposition(
    S_A: ArrayLike, weights: ArrayLike | None = None, cluster_tol: float = 1e-9, residual_tol: float = 1e-10
) -> tuple[ComplexArray, ComplexArray]:
    """Eigenvalues (n,) and unit eigenvectors (n, n) (columns) of S_A, robust to multiple eigenvalues.

    Eigenvalues closer than ``cluster_tol`` (1 + |λ|) form a group. A group of m > 1 gets the canonical
    (QR-localised) basis of the null space of S_A − μI (μ = group mean, m smallest singular vectors), so that
    e.g. the heading zero is exactly e_ψ3; a single pair whose residual |S_A v − λ v|/(|S_A|_F |v|) exceeds
    ``residual_tol`` is refined by inverse iteration (null space if that fails). The work is done in the
    coordinates ``weights`` ⊙ q ((n,), e.g. :func:`content_weights`; default 1), which fixes what
    "localised" means; the vectors returned are in the original coordinates. Runs single-threaded: the many
    small LAPACK calls are 20 times slower with a contended BLAS thread pool.
    """
    with threadpool_limits(1, "blas"):
        return _eigen_decomposition(np.asarray(S_A, dtype=float), weights, cluster_tol, residual_tol)


def _eigen_decomposition(
    A: FloatArray, weights: ArrayLike | None, cluster_tol: float, residual_tol: float
) -> tuple[ComplexArray, ComplexArray]:
    scale = np.ones(A.shape[0]) if weights is None else np.asarray(weights, dtype=float)
    A_w = scale[:, None] * A / scale[None, :]
    lam, vectors = np.linalg.eig(A_w)
    lam, vectors = lam.astype(complex), vectors.astype(complex)
    residual = _relative_residual(A_w, lam, vectors)
    close = np.abs(lam[:, None] - lam[None, :]) <= cluster_tol * (1.0 + np.abs(lam[:, None]))
    n_groups, group = connected_components(csr_matrix(close), directed=False)
    for g in range(n_groups):  # only degenerate or inaccurate groups need work
        members = np.flatnonzero(group == g)
        if members.size == 1:
            k = members[0]
            if residual[k] <= residual_tol:
                continue
            refined = _inverse_iteration(A_w, lam[k], vectors[:, k])
            if _relative_residual(A_w, lam[k : k + 1], refined[:, None])[0] <= residual_tol:
                vectors[:, k] = refined
                continue
        vectors[:, members] = _null_space(A_w, complex(lam[members].mean()), members.size)
    vectors = vectors / scale[:, None]
    return lam, vectors / np.linalg.norm(vectors, axis=0)


@dataclass(frozen=True)
class FlightMode:
    """One identified mode: ``eigenvalue`` = [Re λ, Im λ ≥ 0] [1/s]; ``index`` into the eigenvalues given;
    ``natural_frequency`` |λ| [rad/s]; ``damping_ratio`` −Re λ/|λ|; ``content`` named fractions."""

    name: str
    index: int
    eigenvalue: FloatArray
    natural_frequency: float
    damping_ratio: float
    content: dict[str, float]

    def as_dict(self) -> dict:
        return {
            "eigenvalue": [float(v) for v in self.eigenvalue], "index": self.index,
            "natural_frequency": self.natural_frequency, "damping_ratio": self.damping_ratio,
            "content": self.content,
        }


def _pick(candidates: NDArray[np.bool_], score: FloatArray, largest: bool = True) -> int | None:
    """Index of the best-scoring candidate (None if there is none)."""
    if not np.any(candidates):
        return None
    index = np.flatnonzero(candidates)
    return int(index[np.argmax(score[index])] if largest else index[np.argmin(score[index])])


def identify_flight_modes(
    eigenvalues: ArrayLike,
    eigenvectors: ArrayLike,
    model: PerturbationModel,
    zero_tol: float = 1e-6,
    oscillatory_tol: float = 1e-6,
    min_rigid_fraction: float = 0.25,
) -> dict[str, FlightMode]:
    """Name phugoid, short period, Dutch roll, spiral, roll and heading among the eigenpairs (criteria in the
    module docstring). ``eigenvalues`` (n,), ``eigenvectors`` (N_q, n) (columns, as from ``np.linalg.eig``).
    Modes that are not found are absent from the returned dict. Use eigenvectors from
    :func:`eigen_decomposition` (or :func:`flight_mode_analysis`), not raw LAPACK ones."""
    lam = np.asarray(eigenvalues, dtype=complex)
    content = modal_content(eigenvectors, model)
    magnitude = np.abs(lam)
    oscillatory = np.abs(lam.imag) > oscillatory_tol * (1.0 + magnitude)
    representative = ~oscillatory | (lam.imag > 0.0)
    neutral = representative & (magnitude <= zero_tol)

    found: dict[str, int] = {}
    heading = _pick(neutral & (content["heading"] > 0.5), content["heading"])
    if heading is not None:
        found["heading"] = heading

    candidate = representative & ~neutral & (content.rigid >= min_rigid_fraction)
    longitudinal = candidate & (content.longitudinal >= content.lateral)
    lateral = candidate & ~longitudinal
    dominant = np.array(RIGID_NAMES)[np.argmax(content.fractions[:, : len(RIGID_NAMES)], axis=1)]

    speed_pitch = content.total(("forward", "pitch"))
    heave_pitch_rate = content.total(("vertical", "pitch_rate"))
    phugoid = _pick(
        longitudinal & oscillatory & (dominant == "forward") & (speed_pitch > heave_pitch_rate),
        np.abs(lam.imag),
        largest=False,
    )
    faster = magnitude > (magnitude[phugoid] if phugoid is not None else 0.0)
    short_period = _pick(
        longitudinal & np.isin(dominant, ("vertical", "pitch_rate")) & (heave_pitch_rate > content["forward"])
        & faster,
        heave_pitch_rate,
    )

    lateral_rates = content.total(("lateral", "roll_rate", "yaw_rate"))
    dutch_roll = _pick(lateral & oscillatory & np.isin(dominant, ("lateral", "yaw_rate")), lateral_rates)
    slow_aperiodic = ~oscillatory | (np.abs(lam.imag) < np.abs(lam.real))
    not_dutch_roll = np.arange(lam.size) != (dutch_roll if dutch_roll is not None else -1)
    spiral = _pick(lateral & slow_aperiodic & not_dutch_roll & (dominant != "roll_rate"), magnitude, largest=False)
    taken = np.isin(np.arange(lam.size), [k for k in (dutch_roll, spiral) if k is not None])
    real_first = content["roll_rate"] + np.where(oscillatory, 0.0, 1.0)
    roll = _pick(lateral & (dominant == "roll_rate") & ~taken, real_first)

    named = {"phugoid": phugoid, "short_period": short_period, "dutch_roll": dutch_roll, "spiral": spiral,
             "roll": roll}
    found.update({name: k for name, k in named.items() if k is not None})
    return {
        name: FlightMode(
            name=name,
            index=k,
            eigenvalue=np.array([lam[k].real, abs(lam[k].imag) if oscillatory[k] else 0.0]),
            natural_frequency=float(magnitude[k]),
            damping_ratio=float(-lam[k].real / magnitude[k]) if magnitude[k] > 0.0 else 0.0,
            content=content.as_dict(k),
        )
        for name, k in found.items()
    }


def flight_mode_analysis(
    S_A: ArrayLike, model: PerturbationModel, **criteria: float
) -> tuple[ComplexArray, ComplexArray, dict[str, FlightMode]]:
    """(eigenvalues, eigenvectors, named flight modes) of S_A: :func:`eigen_decomposition` in the content
    weights of ``model``, then :func:`identify_flight_modes` (``criteria``: its tolerances)."""
    lam, vectors = eigen_decomposition(S_A, content_weights(model))
    return lam, vectors, identify_flight_modes(lam, vectors, model, **criteria)
