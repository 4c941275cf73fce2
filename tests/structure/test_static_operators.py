"""The static residual and tangent of :mod:`vfapipe.structure.static` (what the Newton loop of `vfa static` calls)
against the general paths they stand in for: the elastic q1-rows of :meth:`StructuralSystem.rhs` at q1 = 0 (same
operations, so equal bit for bit) and :func:`~vfapipe.structure.jacobians.static_stiffness` (the same sums in
another order: equal to round-off, 1e-14 of the largest entry), for a dead tip load (45-degree bend), gravity
with a point load (cantilever), gravity alone (HALE wing) and a follower load; and the 45-degree bend solved
through them equals the solve through the general paths to 1e-12 of the tip displacement."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import shipped
from vfapipe import jit
from vfapipe.structure.cases import system_from_config
from vfapipe.structure.jacobians import static_stiffness
from vfapipe.structure.model import build_structural_model
from vfapipe.structure.solvers import newton, solve_static
from vfapipe.structure.static import StaticOperators, curvature_rotation, curvature_rotation_numpy

CASES = {
    "bend45 dead tip load": ("bend45", ()),
    "cantilever, gravity and a tip load": ("cantilever", ("flight.gravity=9.81", "loads.0.force_N=[0,0,-100]")),
    "hale_wing, gravity": ("hale_wing", ("flight.gravity=9.81",)),
    "bend45 follower tip load": ("bend45", ("loads.0.kind=follower",)),
}


@pytest.fixture(scope="module", params=list(CASES))
def system(request):
    name, overrides = CASES[request.param]
    cfg = shipped(name, "modes.n_modes=40", *overrides)
    return system_from_config(cfg, build_structural_model(cfg))


@pytest.mark.parametrize("scale", [1e-9, 0.05, 1.0])
def test_residual_and_tangent_equal_the_general_paths(system, scale):
    rng = np.random.default_rng(7)
    q2 = scale * rng.normal(size=system.layout.n_elastic)
    ops = StaticOperators.of(system)
    r = system.basis.n_rigid
    for load_factor in (0.0, 0.7):
        rhs = system.rhs(system.initial_state(q2=q2), load_factor=load_factor)[system.layout.q1][r:]
        residual, frames = ops.residual(q2, load_factor)
        np.testing.assert_array_equal(residual, rhs)
        reference = static_stiffness(system, q2, load_factor)[r:]
        for tangent in (ops.tangent(q2, load_factor), ops.tangent(q2, load_factor, frames)):
            assert np.max(np.abs(tangent - reference)) <= 1e-14 * np.max(np.abs(reference))


@pytest.mark.skipif(not jit.ENABLED, reason="numba disabled (VFAPIPE_JIT=0) or missing")
def test_compiled_curvature_rotation_equals_numpy():
    rng = np.random.default_rng(3)
    cfg = shipped("bend45", "modes.n_modes=40")
    system = system_from_config(cfg, build_structural_model(cfg))
    ops = StaticOperators.of(system)
    topology = system.topology
    for scale in (0.0, 1e-8, 1e-3, 0.05, 1.0):  # below and above both series switches of the coefficients
        kappa = scale * rng.normal(size=(topology.n_elements, 3))
        frames = ops.frames(scale * rng.normal(size=system.layout.n_elastic))
        args = (frames, kappa, topology.elem_child, topology.elem_length, ops.curvature_modes, 0.7)
        compiled, reference = curvature_rotation(*args), curvature_rotation_numpy(*args)
        assert np.max(np.abs(compiled - reference)) <= 1e-14 * np.max(np.abs(reference))


def test_bend_solution_equals_the_general_paths():
    """configs/bend45.yaml as shipped (all 90 modes, 10 load steps): the same Newton iterations on the general
    residual and tangent give the same tip displacement to 1e-12."""
    cfg = shipped("bend45")
    model = build_structural_model(cfg)
    system = system_from_config(cfg, model)
    settings = cfg.static
    fast = solve_static(system, settings.load_steps, settings.tolerance, settings.max_iterations)

    def general(load_factor):
        residual = lambda q2: system.rhs(system.initial_state(q2=q2), load_factor=load_factor)[system.layout.q1]  # noqa: E731
        return residual, lambda q2, _r: static_stiffness(system, q2, load_factor)

    scale = max(1.0, float(np.max(np.abs(general(1.0)[0](np.zeros(system.layout.n_elastic))))))
    q2, iterations = np.zeros(system.layout.n_elastic), 0
    for step in range(1, settings.load_steps + 1):
        residual, tangent = general(step / settings.load_steps)
        result = newton(residual, q2, settings.tolerance, settings.max_iterations, scale, tangent)
        assert result.converged
        q2, iterations = result.x, iterations + result.iterations
    tip = {name: system.shape(x, np.eye(3), system.root_position).positions[-1] - model.mesh.node_xyz[-1]
           for name, x in (("fast", fast.q2), ("general", q2))}
    assert fast.iterations == iterations
    assert np.linalg.norm(tip["fast"] - tip["general"]) <= 1e-12 * np.linalg.norm(tip["general"])
