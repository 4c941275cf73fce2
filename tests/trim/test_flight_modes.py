"""Tests of the modal content and flight-mode identification (vfapipe.trim.flight_modes; THEORY §7.3).

References: (i) a synthetic linear model S_A = V Λ V⁻¹ built from chosen eigenvectors (phugoid, short period,
Dutch roll, spiral, roll, heading, decoys and elastic/lag filler), where the answer is known by construction;
(ii) the gravity-free trivial trim of test_perturbation, which has no phugoid (the forward-speed root is an
exact neutral one) and exact zeros for ψ1, ψ2, ψ3; (iii) the prototype eigenvalues of THEORY §7.3 (N = 60,
indicative only): phugoid 0.059 ± 0.559i (unstable) at 227 kg payload, −0.079 ± 0.109i at 0 kg; the seed
(Section IV.A, Fig. 5) states that the 227 kg configuration is unstable through the phugoid.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.helpers import shipped
from tests.trim.test_perturbation import N_MODES, TRIVIAL, perturbation_model
from vfapipe.aero.model import build_aeroelastic_system, input_mixing
from vfapipe.structure.model import build_structural_model
from vfapipe.trim.flight_modes import (
    CONTENT_NAMES,
    RIGID_NAMES,
    content_weights,
    eigen_decomposition,
    flight_mode_analysis,
    identify_flight_modes,
    modal_content,
    rigid_mode_labels,
)
from vfapipe.trim.perturbation import PerturbationModel
from vfapipe.trim.solver import solve_trim

# name: (eigenvalue, weighted rigid/attitude components, elastic amplitude, lag amplitude)
DESIGNED = {
    "phugoid": (0.05 + 0.5j, {"forward": 1.0, "pitch": 0.7j, "vertical": 0.05}, 0.2, 0.05),
    "short_period": (-2.0 + 2.5j, {"vertical": 1.0, "pitch_rate": 0.6j, "pitch": 0.2, "forward": 0.05}, 0.8, 0.3),
    "dutch_roll": (-0.3 + 0.8j, {"lateral": 1.0, "yaw_rate": 0.5j, "roll_rate": 0.3, "heading": 0.2}, 0.1, 0.3),
    "spiral": (-0.03 + 0j, {"heading": 1.0, "roll": 0.4, "yaw_rate": 0.05, "lateral": 0.1}, 0.05, 0.05),
    "roll": (-3.0 + 0j, {"roll_rate": 1.0, "roll": 0.3}, 0.3, 0.3),
    "heading": (0j, {"heading": 1.0}, 0.0, 0.0),
}
DECOYS = [
    (-0.3 + 0.2j, {"pitch": 0.8, "vertical": 0.05}, 0.6, 0.0),  # elastic mode rotating the reference node
    (0.01 + 0.1j, {"forward": 0.3}, 1.0, 0.0),  # slower forward oscillation, but 92 % elastic
    (-0.09 + 0j, {"forward": 1.0}, 0.5, 0.0),  # real speed root
    (-0.1 + 0.3j, {"vertical": 1.0, "pitch_rate": 0.5j}, 0.1, 0.0),  # heave/pitch-rate root slower than the phugoid
    (-4.2 + 3.5j, {"roll_rate": 1.0, "roll": 0.1}, 0.1, 0.1),  # oscillatory roll–bending root (real roll first)
    (-0.02 + 0j, {"lateral": 0.5, "roll_rate": 0.6}, 0.3, 0.3),  # slowest lateral root, roll-rate dominated
]


@pytest.fixture(scope="module")
def trivial():
    cfg = shipped("flying_wing", *TRIVIAL)
    model = build_structural_model(cfg)
    system = build_aeroelastic_system(cfg, model)
    pm = perturbation_model(cfg, system, model)
    return model, pm, pm.linearise()[0]


def coordinates(pm: PerturbationModel) -> dict[str, int]:
    """State index of every named rigid q1 / attitude component."""
    index = {label: pm.q1.start + row for row, label in enumerate(rigid_mode_labels(pm))}
    index.update({name: pm.psi.start + k for k, name in enumerate(("pitch", "roll", "heading"))})
    return index


def weighted_vector(pm, rng, components, elastic, lag, real: bool = False) -> np.ndarray:
    """Eigenvector in content (weighted) coordinates with given components and random elastic/lag parts of
    norms ``elastic`` and ``lag`` (real ones for a real eigenvalue)."""
    z = np.zeros(pm.size, complex)
    for name, value in components.items():
        z[coordinates(pm)[name]] = value
    elastic_coords = np.r_[pm.q1.start + 6 : pm.q2.stop]
    lag_coords = np.r_[pm.lag]
    for coords, amplitude in ((elastic_coords, elastic), (lag_coords, lag)):
        part = rng.normal(size=coords.size) + (0.0 if real else 1j) * rng.normal(size=coords.size)
        z[coords] += amplitude * part / np.linalg.norm(part)
    return z


def synthetic_operator(pm: PerturbationModel, seed: int = 11) -> np.ndarray:
    """Real S_A = V Λ V⁻¹ with the DESIGNED and DECOYS pairs and random elastic/lag filler (N_q eigenpairs)."""
    rng = np.random.default_rng(seed)
    pairs = []
    for eigenvalue, components, elastic, lag in [*DESIGNED.values(), *DECOYS]:
        z = weighted_vector(pm, rng, components, elastic, lag, real=eigenvalue.imag == 0.0)
        pairs += [(eigenvalue, z)] if eigenvalue.imag == 0.0 else [(eigenvalue, z), (np.conj(eigenvalue), np.conj(z))]
    while len(pairs) < pm.size:  # filler: purely elastic/lag modes, distinct eigenvalues
        if pm.size - len(pairs) >= 2 and rng.uniform() < 0.5:
            eigenvalue = -rng.uniform(0.2, 10.0) + 1j * rng.uniform(1.0, 60.0)
            z = weighted_vector(pm, rng, {}, 1.0, rng.uniform(0.0, 1.0))
            pairs += [(eigenvalue, z), (np.conj(eigenvalue), np.conj(z))]
        else:
            pairs.append((-rng.uniform(0.2, 60.0) + 0j, weighted_vector(pm, rng, {}, 1.0, 0.5, real=True)))
    eigenvalues = np.array([p[0] for p in pairs])
    vectors = np.stack([p[1] for p in pairs], axis=1) / content_weights(pm)[:, None]
    A = vectors @ np.diag(eigenvalues) @ np.linalg.inv(vectors)
    assert np.abs(A.imag).max() < 1e-9 * np.abs(A).max()
    return A.real


def expected_fraction(name: str, components: dict, elastic: float, lag: float) -> float:
    total = sum(abs(v) ** 2 for v in components.values()) + elastic**2 + lag**2
    return abs(components.get(name, 0.0)) ** 2 / total


# ------------------------------------------------------------------ content


def test_rigid_labels_follow_the_constructed_rigid_modes(trivial):
    """modes.py builds rigid modes 1–6 as translations y, x, z and rotations about x, y, z (THEORY §2.2)."""
    _, pm, _ = trivial
    assert rigid_mode_labels(pm) == list(RIGID_NAMES)


def test_content_weights_make_kinetic_energy_and_attitude_commensurate(trivial):
    """Weight of ψ = sqrt(M) V∞ = |q1| of the trim translation; q1, q2 weight 1; lag weight from β_k V/b."""
    model, pm, _ = trivial
    weights = content_weights(pm)
    np.testing.assert_allclose(weights[pm.psi], np.sqrt(model.mass_properties.mass) * 12.2, rtol=1e-12)
    np.testing.assert_allclose(weights[pm.psi], np.linalg.norm(pm.trim.state[pm.q1]), rtol=1e-12)
    assert np.all(weights[: pm.q2.stop] == 1.0)
    ratio = weights[pm.lag][1::2] / weights[pm.lag][0::2]
    np.testing.assert_allclose(ratio, 0.3 / 0.0455, rtol=1e-12)  # Jones β2/β1 (THEORY §4.3)


def test_content_fractions_are_scale_and_phase_invariant_and_sum_to_one(trivial):
    _, pm, _ = trivial
    rng = np.random.default_rng(2)
    _, components, elastic, lag = DESIGNED["dutch_roll"]
    z = weighted_vector(pm, rng, components, elastic, lag)
    vector = z / content_weights(pm)
    content = modal_content(np.stack([vector, (3.0 - 4.0j) * vector], axis=1), pm)
    np.testing.assert_allclose(content.fractions.sum(axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(content.fractions[0], content.fractions[1], rtol=1e-12)
    for component in ("lateral", "yaw_rate", "roll_rate", "heading"):
        assert content[component][0] == pytest.approx(expected_fraction(component, components, elastic, lag))
    total = sum(abs(v) ** 2 for v in components.values()) + elastic**2 + lag**2
    assert content["lag"][0] == pytest.approx(lag**2 / total)
    assert content["elastic_q1"][0] + content["strain_q2"][0] == pytest.approx(elastic**2 / total)
    assert set(content.as_dict(0)) == set(CONTENT_NAMES)


# ------------------------------------------------------------------ eigenvectors


def test_eigen_decomposition_repairs_lapack_vectors_in_degenerate_clusters(trivial):
    """The trivial S_A has dozens of exactly equal lag roots and four zeros: raw LAPACK vectors there have
    residuals ≫ round-off; the repaired ones are eigenvectors to 1e-10 and the zero cluster is canonical
    (pure forward speed, pitch, roll and heading)."""
    _, pm, S_A = trivial
    raw_lam, raw_vectors = np.linalg.eig(S_A)

    def residual(lam, vectors):
        return np.linalg.norm(S_A @ vectors - vectors * lam, axis=0) / (
            np.linalg.norm(S_A) * np.linalg.norm(vectors, axis=0)
        )

    assert residual(raw_lam, raw_vectors).max() > 1e-6  # the failure this function exists for
    lam, vectors = eigen_decomposition(S_A, content_weights(pm))
    assert residual(lam, vectors).max() < 1e-10
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(raw_lam), atol=1e-12)
    content = modal_content(vectors, pm)
    neutral = np.flatnonzero(np.abs(lam) < 1e-6)
    dominant = {CONTENT_NAMES[int(np.argmax(content.fractions[k]))] for k in neutral}
    assert dominant == {"forward", "pitch", "roll", "heading"}
    assert np.min(content.fractions[neutral].max(axis=1)) > 1 - 1e-9


# ------------------------------------------------------------------ identification


def test_synthetic_flight_modes_are_identified(trivial):
    _, pm, _ = trivial
    A = synthetic_operator(pm)
    _, _, modes = flight_mode_analysis(A, pm)
    assert set(modes) == set(DESIGNED)
    for name, (eigenvalue, components, elastic, lag) in DESIGNED.items():
        mode = modes[name]
        np.testing.assert_allclose(mode.eigenvalue, [eigenvalue.real, abs(eigenvalue.imag)], atol=1e-8)
        assert mode.natural_frequency == pytest.approx(abs(eigenvalue), abs=1e-8)
        for component in components:
            assert mode.content[component] == pytest.approx(
                expected_fraction(component, components, elastic, lag), abs=1e-8
            ), (name, component)
    assert modes["phugoid"].damping_ratio == pytest.approx(-0.05 / abs(0.05 + 0.5j), rel=1e-7)
    summary = json.loads(json.dumps({name: mode.as_dict() for name, mode in modes.items()}))
    assert summary["roll"]["eigenvalue"] == pytest.approx([-3.0, 0.0], abs=1e-8)


def test_identification_does_not_depend_on_mode_count_or_order(trivial):
    """Same names and eigenvalues from all N_q pairs, from a shuffled order and from a small subset."""
    _, pm, _ = trivial
    lam, vectors = eigen_decomposition(synthetic_operator(pm), content_weights(pm))
    reference = identify_flight_modes(lam, vectors, pm)
    rng = np.random.default_rng(0)
    shuffled = rng.permutation(lam.size)
    named = [m.index for m in reference.values()]
    conjugates = [int(np.argmin(np.abs(lam - np.conj(lam[k])))) for k in named]
    others = rng.choice(np.setdiff1d(np.arange(lam.size), named + conjugates), size=15, replace=False)
    subset = np.concatenate([named, conjugates, others])
    for order in (shuffled, subset):
        modes = identify_flight_modes(lam[order], vectors[:, order], pm)
        assert set(modes) == set(reference)
        for name, mode in modes.items():
            np.testing.assert_allclose(mode.eigenvalue, reference[name].eigenvalue, atol=1e-12)
            assert order[mode.index] in (reference[name].index, conjugates[named.index(reference[name].index)])


def test_trivial_trim_flight_modes(trivial):
    """Gravity-free trivial trim: heading is an exact zero of pure ψ3 content; there is no phugoid (no gravity,
    no drag: the forward-speed root is neutral and real); the identified modes are stable and of their kind."""
    _, pm, S_A = trivial
    _, _, modes = flight_mode_analysis(S_A, pm)
    heading = modes["heading"]
    assert abs(complex(*heading.eigenvalue)) < 1e-8
    assert heading.content["heading"] > 1 - 1e-9
    assert "phugoid" not in modes
    for name in ("short_period", "dutch_roll", "spiral", "roll"):
        assert name in modes and modes[name].eigenvalue[0] < 0.0, name
    assert modes["short_period"].content["vertical"] > modes["short_period"].content["forward"]
    assert modes["dutch_roll"].content["lateral"] > 0.5
    assert modes["roll"].content["roll_rate"] > 0.3


@pytest.mark.parametrize(
    ("payload", "reference", "unstable"),
    [(227.0, 0.059 + 0.559j, True), (0.0, -0.079 + 0.109j, False)],
)
def test_phugoid_of_the_flying_wing(trivial, payload, reference, unstable):
    """Real trims (vfapipe.trim.solver): the phugoid is unstable with the seed's 227 kg payload and stable
    without; both within 0.03 s⁻¹ of the N = 60 prototype of THEORY §7.3 (indicative: different N and
    strip-model details), and the heading root is an exact zero."""
    model = trivial[0]
    cfg = shipped("flying_wing", f"modes.n_modes={N_MODES}", f"masses.payload.mass_kg={payload}")
    structure = build_structural_model(cfg) if payload != 227.0 else model
    system = build_aeroelastic_system(cfg, structure)
    result = solve_trim(cfg, system, structure.mass_properties.mass)
    g_delta, g_thrust, names = input_mixing(cfg, system.flap_names, system.engines.names)
    pm = PerturbationModel(system, result.trim, g_delta, g_thrust, names)
    _, _, modes = flight_mode_analysis(pm.linearise()[0], pm)
    phugoid = modes["phugoid"].eigenvalue
    assert (phugoid[0] > 0.0) == unstable
    assert phugoid[0] == pytest.approx(reference.real, abs=0.03)
    assert phugoid[1] == pytest.approx(reference.imag, abs=0.03)
    assert modes["phugoid"].content["forward"] > 0.5
    assert abs(complex(*modes["heading"].eigenvalue)) < 1e-8
    assert modes["short_period"].eigenvalue[0] < 0.0 and modes["dutch_roll"].eigenvalue[0] < 0.0
