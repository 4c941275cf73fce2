"""The nodal form of the fused plant RHS (vfapipe/aero/fused.py: h = M_n x1, x̄1 = ½ (R_p x1_p + R_c x1_c), strip
and gravity loads folded into the nodal loads, one [φ1 | H_p] operand for q1) against its dense form (the modal
products of ψ1, φ̄1 and the strip projections): equal to 1e-13 of each block's scale, compiled and in numpy, on the
flying wing and on the tests' free wing (branching tree, a rigid keel with a fin strip, massless pod sections, three
engines); the fall-back to the dense form where the identities do not hold to round-off."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.aero.test_fused_rhs import RNG_SEED, _states
from tests.campaigns.free_wing import write_free_wing
from tests.helpers import shipped
from vfapipe.aero.fused import (
    FusedRhs,
    midpoint_rotations,
    nodal_mass_blocks,
    resultant_maps,
    strips_at_midpoints,
)
from vfapipe.aero.model import build_aeroelastic_system
from vfapipe.config.loader import load_config
from vfapipe.structure.fe import nodal_mass_blocks as fe_nodal_mass_blocks
from vfapipe.structure.model import build_structural_model

TOLERANCE = 1e-13  # of each block's scale; the two forms are the same sums in another order (measured ≤ 5e-16)


def _model(case: str, tmp_path_factory):
    if case == "flying_wing":
        cfg = shipped("flying_wing", "modes.n_modes=40")
    else:
        cfg = load_config(write_free_wing(tmp_path_factory.mktemp("free_wing")))
    return cfg, build_structural_model(cfg)


def _blocks(system):
    lay = system.structure.layout
    return lay.q1, lay.q2, lay.quat, lay.r0, system.lag


def _assert_equal_forms(system, nodal: FusedRhs, dense: FusedRhs, count: int = 3) -> None:
    """nodal == dense == term by term (compiled where numba is enabled, and numpy) at random flight-like states, two
    load factors, still air and both gust routes."""
    rng = np.random.default_rng(RNG_SEED)
    ns = system.strips.n_strips
    for y in _states(system, rng, count):
        flaps, thrust = 0.2 * rng.normal(size=len(system.flap_names)), 30.0 * rng.normal(size=system.engines.n_engines)
        gust, lagged = 2.0 * rng.normal(size=(ns, 3)), 1.5 * rng.normal(size=(ns, 3))
        for load_factor, gusts in ((1.0, (None, None)), (0.3, (None, None)), (1.0, (gust, None)),
                                   (0.7, (gust, lagged))):
            reference = dense.numpy_rhs(y, flaps, thrust, load_factor, *gusts)
            terms = system.rhs_terms(y, flaps, thrust, gusts[0], load_factor, gusts[1])
            for value in (nodal(y, flaps, thrust, load_factor, *gusts), nodal.numpy_rhs(y, flaps, thrust, load_factor,
                                                                                        *gusts),
                          dense(y, flaps, thrust, load_factor, *gusts), terms):
                for block in _blocks(system):
                    scale = np.abs(reference[block]).max()
                    assert scale > 0.0
                    np.testing.assert_allclose(value[block], reference[block], rtol=0, atol=TOLERANCE * scale)


@pytest.mark.parametrize("case", ["flying_wing", "free_wing"])
@pytest.mark.parametrize("added_mass", [False, True])
def test_nodal_form_equals_the_dense_form(case, added_mass, tmp_path_factory) -> None:
    """The three forms (nodal with the force modes as resultants, the default; nodal with the φ2 products; dense)
    agree with each other and with the term-by-term RHS."""
    cfg, model = _model(case, tmp_path_factory)
    system = build_aeroelastic_system(cfg, model, added_mass=added_mass)
    nodal, dense = FusedRhs.from_system(system), FusedRhs.from_system(system, nodal=False)
    products = FusedRhs.from_system(system, resultants=False)
    assert nodal.nodal and products.nodal and not dense.nodal
    assert nodal.resultant_matrix is not None and products.resultant_matrix is None and dense.resultant_matrix is None
    basis, n_nodes = system.structure.basis, system.structure.topology.n_nodes
    assert nodal.q1_in.shape == (basis.n_modes, 6 * n_nodes + system.engines.n_engines) and nodal.q1_out is nodal.q1_in
    assert nodal.q2_in.shape == (basis.n_elastic, 6 * n_nodes) and nodal.q2_out.size == 0  # ψ2 alone
    assert products.q2_in.shape == (basis.n_elastic, 12 * n_nodes)
    assert dense.q1_in.shape == (basis.n_modes, 18 * n_nodes + 3 * system.strips.n_strips)
    _assert_equal_forms(system, nodal, dense)
    _assert_equal_forms(system, products, dense, count=1)
    if system.fusable:  # the system's own fused RHS is the nodal form
        system.rhs(system.initial_state(), np.zeros(len(system.flap_names)), np.zeros(system.engines.n_engines))
        assert system.fused.nodal and system.fused.resultant_matrix is not None


@pytest.mark.parametrize("case", ["flying_wing", "free_wing"])
def test_nodal_blocks_are_the_lumped_masses_and_the_element_frame_rotations(case, tmp_path_factory) -> None:
    """The blocks fitted from the basis are the structure's own: M_n = the FE model's lumped 6 × 6 node masses
    (vfapipe.structure.fe.nodal_mass_blocks, rotated into the node frames) to a few ulp, Σ_n m_n = the aircraft's
    mass, R_p = J_eᵀ (the frame jump) and R_c = C_eᵀ C_c = I (the node frame is that of the incoming element)."""
    cfg, model = _model(case, tmp_path_factory)
    system = build_aeroelastic_system(cfg, model)
    fused = FusedRhs.from_system(system)
    frames = np.zeros((model.mesh.n_nodes, 6, 6))
    frames[:, :3, :3] = frames[:, 3:, 3:] = model.mesh.node_frame
    exact = frames.transpose(0, 2, 1) @ fe_nodal_mass_blocks(model.mesh) @ frames
    np.testing.assert_allclose(fused.mass_blocks, exact, rtol=0, atol=1e-14 * np.abs(exact).max())
    np.testing.assert_allclose(fused.mass_blocks[:, 0, 0].sum(), model.mass_properties.mass, rtol=1e-13)
    parent_half, child_half = fused.end_rotations[:, 0], fused.end_rotations[:, 1]
    np.testing.assert_allclose(2.0 * parent_half, system.structure.topology.frame_jump.transpose(0, 2, 1), rtol=0,
                               atol=1e-15)
    np.testing.assert_allclose(2.0 * child_half, np.broadcast_to(np.eye(3), child_half.shape), rtol=0, atol=1e-14)


def test_a_non_nodal_momentum_falls_back_to_the_dense_form(tmp_path_factory) -> None:
    """A consistent-like mass (ψ1 at each node coupled to φ1 of its parent node) breaks h = M_n x1: the dense form is
    taken, and it equals the term-by-term RHS of that structure."""
    cfg, model = _model("free_wing", tmp_path_factory)
    system = build_aeroelastic_system(cfg, model)
    structure, basis = system.structure, system.structure.basis
    n_modes, n_nodes = basis.n_modes, structure.topology.n_nodes
    velocity = basis.velocity.reshape(n_modes, n_nodes, 6)
    parent = np.zeros(n_nodes, dtype=int)
    parent[structure.topology.elem_child] = structure.topology.elem_parent
    coupled = basis.momentum.reshape(n_modes, n_nodes, 6) + 0.05 * np.abs(basis.momentum).max() / np.abs(
        velocity).max() * velocity[:, parent]
    assert nodal_mass_blocks(velocity, coupled) is None
    assert nodal_mass_blocks(velocity, basis.momentum.reshape(n_modes, n_nodes, 6)) is not None
    consistent = dataclasses.replace(
        structure, basis=dataclasses.replace(basis, momentum=np.ascontiguousarray(coupled.reshape(n_modes, -1))),
        momentum_translational=np.ascontiguousarray(coupled[..., :3].reshape(n_modes, -1)))
    system = dataclasses.replace(system, structure=consistent)
    fused = FusedRhs.from_system(system)
    assert not fused.nodal and fused.mass_blocks is None
    _assert_equal_forms(system, fused, FusedRhs.from_system(system, nodal=False), count=2)


def test_strips_off_the_midpoints_and_a_non_midpoint_average_fall_back(tmp_path_factory) -> None:
    cfg, model = _model("free_wing", tmp_path_factory)
    system = build_aeroelastic_system(cfg, model)
    basis, topology = system.structure.basis, system.structure.topology
    assert strips_at_midpoints(system)
    moved = dataclasses.replace(system)
    object.__setattr__(moved, "phi1_strip", 1.01 * system.phi1_strip)  # as if the strips sat elsewhere
    assert not strips_at_midpoints(moved) and not FusedRhs.from_system(moved).nodal
    n_modes = basis.n_modes
    velocity = basis.velocity.reshape(n_modes, topology.n_nodes, 6)
    mid = basis.velocity_mid.reshape(n_modes, topology.n_elements, 6)
    args = (topology.elem_parent, topology.elem_child, topology.frame_jump)
    assert midpoint_rotations(velocity, mid, *args) is not None
    weighted = mid + 0.1 * (velocity[:, topology.elem_child] - velocity[:, topology.elem_parent])  # not the average
    assert midpoint_rotations(velocity, weighted, *args) is None


def test_force_modes_off_equilibrium_keep_the_force_products(tmp_path_factory) -> None:
    """Force modes that are not the resultants of the modal momenta (here the first mode's force on one element
    scaled: no linear map of the outboard momenta reproduces all modes) keep the φ2 products (the nodal form without
    resultants), equal to the term-by-term RHS of that basis."""
    cfg, model = _model("free_wing", tmp_path_factory)
    system = build_aeroelastic_system(cfg, model)
    structure, basis, topology = system.structure, system.structure.basis, system.structure.topology
    r, n_elements = basis.n_rigid, topology.n_elements
    velocity = basis.velocity.reshape(basis.n_modes, topology.n_nodes, 6)[r:]
    force = basis.force.reshape(basis.n_elastic, n_elements, 6)
    args = (basis.omega[r:], topology.elem_parent, topology.elem_child)
    assert resultant_maps(velocity, force, *args) is not None
    off = force.copy()
    off[0, 2] *= 1.05
    assert resultant_maps(velocity, off, *args) is None
    system = dataclasses.replace(system, structure=dataclasses.replace(structure, basis=dataclasses.replace(
        basis, force=np.ascontiguousarray(off.reshape(basis.n_elastic, -1)))))
    fused = FusedRhs.from_system(system)
    assert fused.nodal and fused.resultant_matrix is None
    _assert_equal_forms(system, fused, FusedRhs.from_system(system, nodal=False), count=2)
