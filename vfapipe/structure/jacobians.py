"""Closed-form Jacobians of the structural right-hand side (seed eqs. (2), (4)–(8), (10); THEORY §2.5, §3).

Everything is assembled in nodal/element space, like :func:`~vfapipe.structure.couplings.nonlinear_terms`:
per node or element a 6x6 (or 3x3) block, then one product with the mode matrices. No loop runs over nodes or
modes; the only loop is over tree depth levels, once per topology, to build the descendant incidence.

Quadratic terms. With x1 = φ1ᵀq1, h = ψ1ᵀq1 (nodes), x̄1 = φ̄1ᵀq1, x2 = φ2ᵀq2, ε = ψ2ᵀq2 (elements):

    ∂(−φ1 L1(x1) h)/∂q1 = −Σ_n φ1_n [A_n φ1_nᵀ + L1(x1_n) ψ1_nᵀ],   A = ∂(L1(x1)h)/∂x1 = [[0, −h̃_P], [−h̃_P, −h̃_H]]
    ∂(−φ̄1 Δs L2(x2) ε)/∂q2 = −Σ_e Δs φ̄1_e [C_e φ2_eᵀ + L2(x2_e) ψ2_eᵀ],   C = ∂(L2(x2)ε)/∂x2 = [[−κ̃, 0], [−γ̃, −κ̃]]
    ∂(φ2 Δs L1ᵀ(x̄1) ε)/∂q1 = Σ_e Δs φ2_e E_e φ̄1_eᵀ,   E = [[κ̃, γ̃], [0, κ̃]],   ∂/∂q2 = Σ_e Δs φ2_e L1(x̄1_e)ᵀ ψ2_eᵀ

(ã = skew(a); L1(x1) = [[w̃, 0], [ṽ, w̃]] and L2(x2) = [[0, f̃], [f̃, m̃]] as operators on their second argument.)

Frame-dependent loads (gravity eq. (5), dead loads, the rotated air velocity of a clamped wing). A change δκ_e
of the curvature of element e (parent p → child c) rotates every point downstream of c rigidly by the inertial
rotation δθ_e = T_c J_r(Δs_e κ_e) Δs_e δκ_e (T_c the deformed frame at the element end, J_r the right Jacobian
of SO(3)); a point a fraction a along e itself turns by T(a) J_r(aΔs κ_e) aΔs δκ_e, and a change of T0 turns
every point by the same δφ0. A quantity X that depends on the frame T_k of a point through T_kᵀ g (g inertial)
has ∂X/∂θ_k = (∂X/∂(T_kᵀ g)) T_kᵀ g̃; summing these per-point sensitivities over every subtree (one product
with the descendant-incidence matrix) gives ∂X/∂κ_e, then ∂X/∂q2 = Σ_e ∂X/∂κ_e ψ2κ_e. Strains γ move points
but do not turn frames, so they do not enter.

Quaternion: T0 = R(ζ/|ζ|); δφ0 = (2/|ζ|) Q(ζ̂) δζ with Q(ζ) = [−ζ_v | ζ0 I + ζ̃_v] (the ζ̂ component of δζ, the
normalisation, drops out).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from vfapipe.structure.couplings import ModalBasis, l1_product, l1_transpose_product, l2_product
from vfapipe.structure.kinematics import TreeTopology
from vfapipe.structure.rotations import exp_so3, h_matrix, skew

if TYPE_CHECKING:
    from vfapipe.structure.dynamics import StructuralSystem

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------------------------------------------
# quadratic terms of eq. (2)


def quadratic_terms_jacobian(
    basis: ModalBasis, q1: FloatArray, q2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """∂/∂(q1, q2) of the quadratic terms of eq. (2) (:func:`couplings.nonlinear_terms`), exact.

    The products L1(x1) h, L2(x2) ε, L1ᵀ(x̄1) ε are bilinear, so each derivative is the product evaluated with
    one factor replaced by the mode shapes, e.g. ∂(L1(x1) h)/∂q1_j = L1(φ1_j) h + L1(x1) ψ1_j, then projected.
    Returns (∂dq1/∂q1 (N, N), ∂dq1/∂q2 (N, N_el), ∂dq2/∂q1 (N_el, N), ∂dq2/∂q2 (N_el, N_el)).
    Cost O(N² (Nn + Ne)).
    """
    n, n_el = basis.n_modes, basis.n_elastic
    velocity = basis.velocity.reshape(n, -1, 6)
    momentum_modes = basis.momentum.reshape(n, -1, 6)
    velocity_mid = basis.velocity_mid.reshape(n, -1, 6)
    force = basis.force.reshape(n_el, -1, 6)
    strain_modes = basis.strain.reshape(n_el, -1, 6)
    x1 = (q1 @ basis.velocity).reshape(-1, 6)
    momentum = (q1 @ basis.momentum).reshape(-1, 6)
    x1_mid = (q1 @ basis.velocity_mid).reshape(-1, 6)
    x2 = (q2 @ basis.force).reshape(-1, 6)
    strain = (q2 @ basis.strain).reshape(-1, 6)
    ds = basis.element_length[:, None]

    def flat(products: FloatArray) -> FloatArray:
        return products.reshape(products.shape[0], -1)

    d11 = -basis.velocity @ flat(l1_product(velocity, momentum) + l1_product(x1, momentum_modes)).T
    d12 = -basis.velocity_mid @ flat(ds * (l2_product(force, strain) + l2_product(x2, strain_modes))).T
    d21 = basis.force @ flat(ds * l1_transpose_product(velocity_mid, strain)).T
    d22 = basis.force @ flat(ds * l1_transpose_product(x1_mid, strain_modes)).T
    return d11, d12, d21, d22


def linear_terms_jacobian(basis: ModalBasis) -> tuple[FloatArray, FloatArray]:
    """(∂dq1/∂q2 (N, N_el), ∂dq2/∂q1 (N_el, N)) of the linear part of eq. (2): ±ω on the elastic rows."""
    r, n = basis.n_rigid, basis.n_modes
    d12 = np.zeros((n, n - r))
    d12[r:] = np.diag(basis.omega[r:])
    d21 = np.zeros((n - r, n))
    d21[:, r:] = -np.diag(basis.omega[r:])
    return d12, d21


# --------------------------------------------------------------------------------------------------------------
# rotations of the deformed frames


def right_jacobian_so3(theta_vec: FloatArray) -> FloatArray:
    """Right Jacobian J_r(Θ) of SO(3): exp((Θ + δ)~) = exp(Θ~) exp((J_r δ)~) + O(δ²); J_r(Θ) = H(−Θ).

    Shape (..., 3) -> (..., 3, 3).
    """
    return h_matrix(-np.asarray(theta_vec, dtype=float))


@lru_cache(maxsize=64)
def descendant_incidence(topology: TreeTopology) -> FloatArray:
    """D (Nn, Nn): D[a, k] = 1 if node k is node a or downstream of it (cached per topology).

    One vectorised step per tree depth level (walk every node up to the root).
    """
    n = topology.n_nodes
    parent = np.zeros(n, dtype=np.intp)
    parent[topology.elem_child] = topology.elem_parent
    incidence = np.zeros((n, n))
    ancestor = np.arange(n)
    nodes = np.arange(n)
    for _ in range(int(topology.node_depth.max(initial=0)) + 1):
        incidence[ancestor, nodes] = 1.0
        ancestor = parent[ancestor]
    return incidence


def element_end_rotation(topology: TreeTopology, strain: FloatArray, frames: FloatArray) -> FloatArray:
    """T_c J_r(Δs κ_e) Δs_e (Ne, 3, 3): inertial rotation of the end frame of element e per unit δκ_e."""
    arc = topology.elem_length[:, None]
    return frames[topology.elem_child] @ right_jacobian_so3(arc * strain[:, 3:]) * arc[:, :, None]


def element_point_rotation(
    topology: TreeTopology, strain: FloatArray, frames: FloatArray, fraction: float
) -> tuple[FloatArray, FloatArray]:
    """(T(a) (Ne, 3, 3), T(a) J_r(aΔs κ_e) aΔs (Ne, 3, 3)) at the point a fraction a along every element."""
    arc = fraction * topology.elem_length[:, None]
    theta = arc * strain[:, 3:]
    point = frames[topology.elem_parent] @ topology.frame_jump @ exp_so3(theta)
    return point, point @ right_jacobian_so3(theta) * arc[:, :, None]


def nodal_frame_sensitivity(
    topology: TreeTopology, strain: FloatArray, frames: FloatArray, per_node: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(∂X/∂κ (R, Ne, 3), ∂X/∂φ0 (R, 3)) from the sensitivities per_node (R, Nn, 3) = ∂X/∂θ_k to a rigid
    inertial rotation of the frame of node k (module docstring). ``strain`` (Ne, 6), ``frames`` (Nn, 3, 3)."""
    subtree = np.einsum("ck,rkj->rcj", descendant_incidence(topology), per_node)
    d_kappa = np.einsum("rej,eji->rei", subtree[:, topology.elem_child], element_end_rotation(topology, strain, frames))
    return d_kappa, subtree[:, 0]


def element_frame_sensitivity(
    topology: TreeTopology, strain: FloatArray, frames: FloatArray, per_element: FloatArray, fraction: float
) -> tuple[FloatArray, FloatArray]:
    """Same as :func:`nodal_frame_sensitivity` for points a fraction along every element: per_element
    (R, Ne, 3) = ∂X/∂θ of the point frame on element e. The point on e turns with every element upstream of its
    parent node and with the first ``fraction`` of e itself."""
    incidence = descendant_incidence(topology)[np.ix_(topology.elem_child, topology.elem_parent)]  # (Ne', Ne)
    upstream = np.einsum("fe,rej->rfj", incidence, per_element)
    _, own = element_point_rotation(topology, strain, frames, fraction)
    d_kappa = np.einsum("rej,eji->rei", upstream, element_end_rotation(topology, strain, frames))
    d_kappa += np.einsum("rej,eji->rei", per_element, own)
    return d_kappa, per_element.sum(axis=1)


def curvature_to_modal(basis: ModalBasis, d_kappa: FloatArray) -> FloatArray:
    """∂X/∂q2 (R, N_el) = Σ_e ∂X/∂κ_e (R, Ne, 3) ψ2κ_e (κ = ψ2κ q2)."""
    d_strain = np.zeros(d_kappa.shape[:2] + (6,))
    d_strain[..., 3:] = d_kappa
    return d_strain.reshape(d_kappa.shape[0], -1) @ basis.strain.T


def rotated_vector_sensitivity(weights: FloatArray, frames: FloatArray, vectors: FloatArray) -> FloatArray:
    """∂/∂θ_k of Σ_k W_k T_kᵀ g_k: W_k T_kᵀ g̃_k, shape (R, K, 3), for weights (R, K, 3), frames (K, 3, 3) and
    inertial vectors g (K, 3)."""
    rotated = np.einsum("kji,kjl->kil", frames, skew(vectors))  # T_kᵀ g̃_k
    return np.einsum("rki,kil->rkl", weights, rotated)


# --------------------------------------------------------------------------------------------------------------
# quaternion


def quat_rotation_jacobian(quat: FloatArray) -> FloatArray:
    """∂φ0/∂ζ (3, 4): inertial rotation δφ0 (δT0 T0ᵀ = δφ0~) of T0 = R(ζ/|ζ|) per change of the raw ζ."""
    quat = np.asarray(quat, dtype=float)
    norm = np.linalg.norm(quat)
    unit = quat / norm
    return 2.0 / norm * np.concatenate([-unit[1:, None], unit[0] * np.eye(3) + skew(unit[1:])], axis=1)


def quat_rate_jacobians(quat: FloatArray, omega: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(∂ζ̇/∂ζ (4, 4), ∂ζ̇/∂ω (4, 3)) of ζ̇ = ½ ζ ⊗ (0, ω) (:func:`rotations.quat_rate`, raw ζ)."""
    quat = np.asarray(quat, dtype=float)
    omega = np.asarray(omega, dtype=float)
    d_quat = np.zeros((4, 4))
    d_quat[0, 1:] = -0.5 * omega
    d_quat[1:, 0] = 0.5 * omega
    d_quat[1:, 1:] = -0.5 * skew(omega)
    d_omega = 0.5 * np.concatenate([-quat[None, 1:], quat[0] * np.eye(3) + skew(quat[1:])], axis=0)
    return d_quat, d_omega


# --------------------------------------------------------------------------------------------------------------
# the structural right-hand side


def dead_load_sensitivity(system: StructuralSystem, frames: FloatArray) -> FloatArray:
    """∂η/∂θ_k (N, Nn, 3) of gravity (eq. (5)) and the dead point loads (rotated into the node frames) per
    rigid inertial rotation of node frame k (:func:`rotated_vector_sensitivity`); follower loads do not turn."""
    basis = system.basis
    n_nodes = frames.shape[0]
    per_node = np.zeros((basis.n_modes, n_nodes, 3))
    if np.any(system.gravity_vector != 0.0):
        weights = system.momentum_translational.reshape(basis.n_modes, n_nodes, 3)
        per_node += rotated_vector_sensitivity(weights, frames, np.broadcast_to(system.gravity_vector, (n_nodes, 3)))
    loads = system.loads
    dead = ~loads.follower
    if np.any(dead):
        node = loads.node[dead]
        phi = basis.velocity.reshape(basis.n_modes, n_nodes, 6)[:, node]  # (N, L, 6)
        sens = rotated_vector_sensitivity(phi[..., :3], frames[node], loads.force[dead])
        sens += rotated_vector_sensitivity(phi[..., 3:], frames[node], loads.moment[dead])
        np.add.at(per_node, (slice(None), node), sens)
    return per_node


def structural_jacobian(system: StructuralSystem, y: FloatArray, load_factor: float = 1.0) -> FloatArray:
    """∂rhs/∂y (n, n) of :meth:`StructuralSystem.rhs` (no external load), exact to round-off.

    Blocks: linear ω terms, Γ1/Γ2 quadratic terms (:func:`quadratic_terms_jacobian`), gravity and dead loads
    through the strain integration and the quaternion (:func:`nodal_frame_sensitivity`), reference-node rows
    ζ̇ = ½ ζ ⊗ (0, ω0), ṙ0 = T0 v0 (eq. (4)).
    """
    y = np.asarray(y, dtype=float)
    lay = system.layout
    basis = system.basis
    q1, q2, t0, r0 = system.split(y)
    jac = np.zeros((lay.size, lay.size))
    d11, d12, d21, d22 = quadratic_terms_jacobian(basis, q1, q2)
    l12, l21 = linear_terms_jacobian(basis)
    jac[lay.q1, lay.q1] = d11
    jac[lay.q1, lay.q2] = d12 + l12
    jac[lay.q2, lay.q1] = d21 + l21
    jac[lay.q2, lay.q2] = d22
    frame_loads = np.any(system.gravity_vector != 0.0) or not system.loads.follower.all()
    if load_factor != 0.0 and frame_loads:
        strain = basis.strains(q2)
        frames = system.shape(q2, t0, r0).frames
        per_node = load_factor * dead_load_sensitivity(system, frames)
        d_kappa, d_phi0 = nodal_frame_sensitivity(system.topology, strain, frames, per_node)
        jac[lay.q1, lay.q2] += curvature_to_modal(basis, d_kappa)
        if system.free:
            jac[lay.q1, lay.quat] += d_phi0 @ quat_rotation_jacobian(y[lay.quat])
    if system.free:
        x0 = basis.nodal_velocities(q1)[0]
        d_quat, d_omega = quat_rate_jacobians(y[lay.quat], x0[3:])
        jac[lay.quat, lay.quat] = d_quat
        jac[lay.quat, lay.q1] = d_omega @ basis.velocity[:, 3:6].T
        jac[lay.r0, lay.q1] = t0 @ basis.velocity[:, 0:3].T
        jac[lay.r0, lay.quat] = -skew(t0 @ x0[:3]) @ quat_rotation_jacobian(y[lay.quat])
    return jac
