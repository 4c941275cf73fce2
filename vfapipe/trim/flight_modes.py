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

Identification criteria (:func:`identify_flight_modes`); each picks at most one eigenpair and depends only on
that eigenpair's own eigenvalue and content, never on how many modes there are:

* a pair is *oscillatory* if |Im λ| > ``oscillatory_tol`` (1 + |λ|); one member of each pair (Im λ > 0) is used;
* ``heading``: among the neutral roots |λ| ≤ ``zero_tol``, the one with the largest heading (ψ3) fraction
  (it must exceed ½): the exact zero of ψ3, on which no state depends;
* flight-mode *candidates*: non-neutral roots (|λ| > ``zero_tol``) whose rigid content (six rigid q1 plus the
  three ψ) is at least ``min_rigid_fraction``; a candidate is *longitudinal* if (forward, vertical, pitch rate,
  pitch) outweigh (lateral, roll rate, yaw rate, roll, heading), else *lateral*;
* ``phugoid``: oscillatory longitudinal candidate with (forward + pitch) > (vertical + pitch rate); the one of
  lowest frequency |Im λ|;
* ``short_period``: longitudinal candidate (oscillatory or real) with (vertical + pitch rate) > (forward +
  pitch) and, if a phugoid was found, |λ| above the phugoid's; the one with the largest (vertical + pitch rate);
* ``dutch_roll``: oscillatory lateral candidate with the largest (lateral + roll rate + yaw rate) fraction;
* ``spiral``: real lateral candidate whose attitude content (roll + heading) exceeds its rate content (lateral +
  roll rate + yaw rate); the one with the smallest |λ|;
* ``roll``: real lateral candidate, other than the spiral, whose roll rate is its largest rigid component; the
  one with the largest roll-rate fraction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfapipe.aero.unsteady import jones_coefficients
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
    _, beta = jones_coefficients()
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
    min_rigid_fraction: float = 0.5,
) -> dict[str, FlightMode]:
    """Name phugoid, short period, Dutch roll, spiral, roll and heading among the eigenpairs (criteria in the
    module docstring). ``eigenvalues`` (n,), ``eigenvectors`` (N_q, n) (columns, as from ``np.linalg.eig``).
    Modes that are not found are absent from the returned dict."""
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
    speed_pitch = content.total(("forward", "pitch"))
    heave_pitch_rate = content.total(("vertical", "pitch_rate"))
    phugoid = _pick(longitudinal & oscillatory & (speed_pitch > heave_pitch_rate), np.abs(lam.imag), largest=False)
    if phugoid is not None:
        found["phugoid"] = phugoid
    faster = magnitude > (magnitude[phugoid] if phugoid is not None else 0.0)
    short_period = _pick(longitudinal & (heave_pitch_rate > speed_pitch) & faster, heave_pitch_rate)
    if short_period is not None:
        found["short_period"] = short_period

    lateral_rates = content.total(("lateral", "roll_rate", "yaw_rate"))
    dutch_roll = _pick(lateral & oscillatory, lateral_rates)
    if dutch_roll is not None:
        found["dutch_roll"] = dutch_roll
    real_lateral = lateral & ~oscillatory
    spiral = _pick(real_lateral & (content.total(("roll", "heading")) > lateral_rates), magnitude, largest=False)
    if spiral is not None:
        found["spiral"] = spiral
    roll_dominated = (content["roll_rate"] >= content["lateral"]) & (content["roll_rate"] >= content["yaw_rate"])
    not_spiral = np.arange(lam.size) != (spiral if spiral is not None else -1)
    roll = _pick(real_lateral & roll_dominated & not_spiral, content["roll_rate"])
    if roll is not None:
        found["roll"] = roll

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
