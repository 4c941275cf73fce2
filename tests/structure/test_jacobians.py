"""Closed-form Jacobians of the structural right-hand side and the analytic static Newton (issue 10).

References: central differences of the right-hand side (tests/jacobian_checks.py) for every block, and for the
45-degree bend the published tip position at P = 600:
  Bathe & Bolourchi (1979), Int. J. Numer. Meth. Eng. 14, 961-986: (47.2, 15.9, 53.4);
  Simo & Vu-Quoc (1986), Comput. Meth. Appl. Mech. Eng. 58, 79-116, Table 2: (47.23, 15.79, 53.37)
from the undeformed tip (70.71, 29.29, 0).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import shipped
from tests.jacobian_checks import assert_blocks, central_jacobian
from vfapipe.structure.cases import run_static, system_from_config
from vfapipe.structure.jacobians import descendant_incidence, quat_rotation_jacobian, right_jacobian_so3
from vfapipe.structure.model import build_structural_model
from vfapipe.structure.rotations import exp_so3, quat_normalise, quat_to_matrix, skew
from vfapipe.structure.solvers import solve_static

RNG_SEED = 20261215


def _blocks(system) -> dict[str, slice]:
    lay = system.layout
    return {"q1": lay.q1, "q2": lay.q2, "quat": lay.quat, "r0": lay.r0}


@pytest.fixture(scope="module")
def bend():
    cfg = shipped("bend45", "modes.n_modes=40")
    model = build_structural_model(cfg)
    return system_from_config(cfg, model)


@pytest.fixture(scope="module")
def free_wing():
    cfg = shipped("flying_wing", "modes.n_modes=40")
    model = build_structural_model(cfg)
    return system_from_config(cfg, model)


def _frame_loads(system):
    """y -> the gravity + dead-load part of the right-hand side alone (q1 rows), evaluated independently."""

    def loads(y):
        _, q2, t0, r0 = system.split(y)
        frames = system.shape(q2, t0, r0).frames
        out = np.zeros_like(y)
        out[system.layout.q1] = system.gravity_forces(frames) + system.point_load_forces(frames)
        return out

    return loads


def _random_state(system, rng, quat=None):
    lay = system.layout
    y = system.initial_state(q1=2.0 * rng.normal(size=lay.n_modes), q2=2.0 * rng.normal(size=lay.n_elastic))
    if system.free:
        y[lay.quat] = quat
    return y


def test_right_jacobian_and_quaternion_rotation_are_exact_derivatives() -> None:
    rng = np.random.default_rng(RNG_SEED)
    theta, delta = rng.normal(size=3), rng.normal(size=3)
    h = 1e-6
    # exp((Θ + hδ)~) ≈ exp(Θ~) exp(h (J_r δ)~)
    lhs = (exp_so3(theta + h * delta) - exp_so3(theta - h * delta)) / (2 * h)
    rhs = exp_so3(theta) @ skew(right_jacobian_so3(theta) @ delta)
    assert np.max(np.abs(lhs - rhs)) < 1e-8
    # δT0 T0ᵀ = (∂φ0/∂ζ δζ)~ for T0 = R(ζ/|ζ|), ζ not normalised
    quat, dq = 1.3 * quat_normalise(rng.normal(size=4)), rng.normal(size=4)
    matrix = lambda z: quat_to_matrix(quat_normalise(z))  # noqa: E731
    d_matrix = (matrix(quat + h * dq) - matrix(quat - h * dq)) / (2 * h)
    assert np.max(np.abs(d_matrix @ matrix(quat).T - skew(quat_rotation_jacobian(quat) @ dq))) < 1e-8


def test_descendant_incidence_of_the_flying_wing_tree(free_wing) -> None:
    topology = free_wing.topology
    incidence = descendant_incidence(topology)
    assert np.all(incidence[0] == 1.0)  # everything is downstream of the root
    assert np.all(np.diag(incidence) == 1.0)
    # subtree sizes add up: |sub(p)| = 1 + Σ |sub(children of p)|
    sizes = incidence.sum(axis=1)
    children_sum = np.bincount(topology.elem_parent, weights=sizes[topology.elem_child], minlength=sizes.size)
    assert np.array_equal(sizes, 1.0 + children_sum)


def test_bend_jacobian_matches_central_differences(bend) -> None:
    """Clamped arc with a dead tip load: ω, Γ1/Γ2 and dead-load blocks at a random deformed, moving state."""
    y = _random_state(bend, np.random.default_rng(RNG_SEED))
    analytic = bend.jacobian(y)
    assert_blocks(analytic, central_jacobian(bend.rhs, y), _blocks(bend))
    # the dead-load part alone (load factor 1 minus 0)
    dead = bend.jacobian(y, 1.0) - bend.jacobian(y, 0.0)
    reference = central_jacobian(_frame_loads(bend), y)
    assert np.max(np.abs(reference)) > 1.0  # the load does depend on the deformation
    assert_blocks(dead, reference, _blocks(bend))


def test_free_structure_jacobian_with_gravity_and_a_tilted_attitude(free_wing) -> None:
    """Flying-wing structure (40 modes): quadratic terms, gravity through strains and the quaternion (raw,
    non-unit ζ), reference-node rows."""
    quat = 1.2 * quat_normalise(np.array([0.9, 0.2, -0.3, 0.1]))
    y = _random_state(free_wing, np.random.default_rng(RNG_SEED + 1), quat)
    assert_blocks(free_wing.jacobian(y), central_jacobian(free_wing.rhs, y), _blocks(free_wing))
    gravity = free_wing.jacobian(y, 1.0) - free_wing.jacobian(y, 0.0)
    reference = central_jacobian(_frame_loads(free_wing), y)
    assert np.max(np.abs(reference[free_wing.layout.q1, free_wing.layout.quat])) > 1.0
    assert_blocks(gravity, reference, _blocks(free_wing))


def test_static_newton_analytic_and_finite_difference_paths_agree(bend) -> None:
    solutions = {}
    for method in ("analytic", "finite_difference"):
        solutions[method] = solve_static(bend, load_steps=10, jacobian=method)
        print(f"45-deg bend (40 modes), {method}: {solutions[method].iterations} Newton iterations")
        assert solutions[method].converged
    y = {m: bend.initial_state(q2=s.q2) for m, s in solutions.items()}
    tip = {m: bend.shape(s.q2, np.eye(3), bend.root_position).positions[-1] for m, s in solutions.items()}
    assert np.max(np.abs(tip["analytic"] - tip["finite_difference"])) <= 1e-8 * np.linalg.norm(tip["analytic"])
    assert np.max(np.abs(y["analytic"] - y["finite_difference"])) <= 1e-8 * np.max(np.abs(y["analytic"]))
    assert solutions["analytic"].iterations <= solutions["finite_difference"].iterations


def test_bend45_tip_displacement_matches_the_published_values() -> None:
    """Shipped configs/bend45.yaml (15 elements, all 90 modes, 10 load steps). Published tip positions differ
    by ~0.1 between references (8-element meshes, to 3-4 digits); this formulation converges to within 0.35 of
    them under mesh refinement (8, 15, 30 elements agree to 0.05), so each component is held to 0.5 m, i.e.
    0.8 % of the 63 m tip displacement."""
    cfg = shipped("bend45")
    case = run_static(cfg, build_structural_model(cfg))
    assert case.solution.converged
    assert case.solution.load_steps == pytest.approx(np.linspace(0.1, 1.0, 10).tolist())
    tip = case.positions[-1]
    for published in (np.array([47.2, 15.9, 53.4]), np.array([47.23, 15.79, 53.37])):
        assert np.max(np.abs(tip - published)) < 0.5
    displacement = np.array(case.displacements["tip"])
    assert displacement == pytest.approx([-23.5, -13.4, 53.4], abs=0.5)
