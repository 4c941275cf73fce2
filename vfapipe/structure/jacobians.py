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

from vfapipe.structure.couplings import ModalBasis
from vfapipe.structure.kinematics import TreeTopology
from vfapipe.structure.rotations import exp_so3, h_matrix, skew

if TYPE_CHECKING:
    from vfapipe.structure.dynamics import StructuralSystem

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------------------------------------------
# quadratic terms of eq. (2)


def point_major(modes: FloatArray, width: int = 6) -> FloatArray:
    """(K, width, M) view of a mode matrix (M, K*width): the mode shapes at every point as columns (M may be 0:
    a rigid-only model has no force/strain modes)."""
    return modes.reshape(modes.shape[0], modes.shape[1] // width, width).transpose(1, 2, 0)


def _put_skew(out: FloatArray, row: int, col: int, vector: FloatArray, sign: float = 1.0) -> None:
    """Write sign·skew(vector) (vector (K, 3)) into the 3x3 block (row, col) of out (K, 6, 6), in place."""
    r, c = 3 * row, 3 * col
    out[:, r, c + 1] = -sign * vector[:, 2]
    out[:, r, c + 2] = sign * vector[:, 1]
    out[:, r + 1, c] = sign * vector[:, 2]
    out[:, r + 1, c + 2] = -sign * vector[:, 0]
    out[:, r + 2, c] = -sign * vector[:, 1]
    out[:, r + 2, c + 1] = sign * vector[:, 0]


def _skew_blocks(n_points: int, entries: dict[tuple[int, int], tuple[FloatArray, float]]) -> FloatArray:
    """(K, 6, 6) with skew blocks {(row, col): (vector (K, 3), sign)} and zeros elsewhere."""
    out = np.zeros((n_points, 6, 6))
    for (row, col), (vector, sign) in entries.items():  # at most four 3x3 blocks
        _put_skew(out, row, col, vector, sign)
    return out


def _stacked(blocks: FloatArray, modes: FloatArray) -> FloatArray:
    """(K*6, M): blocks_k (K, 6, 6) applied to the mode shapes (M, K*6) at every point k."""
    return (blocks @ point_major(modes)).reshape(blocks.shape[0] * 6, modes.shape[0])


def gamma2_force_jacobian(basis: ModalBasis, q2: FloatArray) -> FloatArray:
    """∂(−Γ2 q2 q2)/∂q2 (N, N_el) = −Σ_e Δs φ̄1_e [C_e φ2_eᵀ + L2(x2_e) ψ2_eᵀ] (the static stiffness term)."""
    x2 = (q2 @ basis.force).reshape(-1, 6)
    eps = (q2 @ basis.strain).reshape(-1, 6)
    ds = basis.element_length[:, None, None]
    n_elements = x2.shape[0]
    c_blocks = ds * _skew_blocks(
        n_elements, {(0, 0): (eps[:, 3:], -1.0), (1, 0): (eps[:, :3], -1.0), (1, 1): (eps[:, 3:], -1.0)}
    )
    l2_blocks = ds * _skew_blocks(
        n_elements, {(0, 1): (x2[:, :3], 1.0), (1, 0): (x2[:, :3], 1.0), (1, 1): (x2[:, 3:], 1.0)}
    )
    return -basis.velocity_mid @ (_stacked(c_blocks, basis.force) + _stacked(l2_blocks, basis.strain))


def quadratic_terms_jacobian(
    basis: ModalBasis, q1: FloatArray, q2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """∂/∂(q1, q2) of the quadratic terms of eq. (2) (:func:`couplings.nonlinear_terms`), exact.

    The products L1(x1) h, L2(x2) ε, L1ᵀ(x̄1) ε are bilinear: per node/element one 6x6 block per factor (module
    docstring) applied to the mode shapes at that point (one batched product), then projected.
    Returns (∂dq1/∂q1 (N, N), ∂dq1/∂q2 (N, N_el), ∂dq2/∂q1 (N_el, N), ∂dq2/∂q2 (N_el, N_el)).
    Cost O(N² (Nn + Ne)).
    """
    x1 = (q1 @ basis.velocity).reshape(-1, 6)
    h = (q1 @ basis.momentum).reshape(-1, 6)
    x1_mid = (q1 @ basis.velocity_mid).reshape(-1, 6)
    eps = (q2 @ basis.strain).reshape(-1, 6)
    ds = basis.element_length[:, None, None]
    n_nodes, n_elements = x1.shape[0], eps.shape[0]

    a_blocks = _skew_blocks(n_nodes, {(0, 1): (h[:, :3], -1.0), (1, 0): (h[:, :3], -1.0), (1, 1): (h[:, 3:], -1.0)})
    l1_blocks = _skew_blocks(n_nodes, {(0, 0): (x1[:, 3:], 1.0), (1, 0): (x1[:, :3], 1.0), (1, 1): (x1[:, 3:], 1.0)})
    d11 = -basis.velocity @ (_stacked(a_blocks, basis.velocity) + _stacked(l1_blocks, basis.momentum))
    d12 = gamma2_force_jacobian(basis, q2)
    e_blocks = ds * _skew_blocks(
        n_elements, {(0, 0): (eps[:, 3:], 1.0), (0, 1): (eps[:, :3], 1.0), (1, 1): (eps[:, 3:], 1.0)}
    )
    l1t_blocks = ds * _skew_blocks(  # L1(x̄1)ᵀ = [[−w̃, −ṽ], [0, −w̃]]
        n_elements, {(0, 0): (x1_mid[:, 3:], -1.0), (0, 1): (x1_mid[:, :3], -1.0), (1, 1): (x1_mid[:, 3:], -1.0)}
    )
    d21 = basis.force @ _stacked(e_blocks, basis.velocity_mid)
    d22 = basis.force @ _stacked(l1t_blocks, basis.strain)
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


def _subtree_sum(incidence: FloatArray, per_point: FloatArray) -> FloatArray:
    """Σ_k incidence[a, k] per_point[k] (A, R, 3) for per_point (K, R, 3): one matrix product."""
    k, r, _ = per_point.shape
    return (incidence @ per_point.reshape(k, 3 * r)).reshape(-1, r, 3)


def nodal_frame_sensitivity(
    topology: TreeTopology, strain: FloatArray, frames: FloatArray, per_node: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(∂X/∂κ (Ne, R, 3), ∂X/∂φ0 (R, 3)) from the sensitivities per_node (Nn, R, 3) = ∂X/∂θ_k to a rigid
    inertial rotation of the frame of node k (module docstring). ``strain`` (Ne, 6), ``frames`` (Nn, 3, 3)."""
    subtree = _subtree_sum(descendant_incidence(topology), per_node)
    d_kappa = subtree[topology.elem_child] @ element_end_rotation(topology, strain, frames)
    return d_kappa, subtree[0]


def element_frame_sensitivity(
    topology: TreeTopology, strain: FloatArray, frames: FloatArray, per_element: FloatArray, fraction: float
) -> tuple[FloatArray, FloatArray]:
    """Same as :func:`nodal_frame_sensitivity` for points a fraction along every element: per_element
    (Ne, R, 3) = ∂X/∂θ of the point frame on element e. The point on e turns with every element upstream of its
    parent node and with the first ``fraction`` of e itself."""
    incidence = descendant_incidence(topology)[np.ix_(topology.elem_child, topology.elem_parent)]  # (Ne', Ne)
    upstream = _subtree_sum(incidence, per_element)
    _, own = element_point_rotation(topology, strain, frames, fraction)
    d_kappa = upstream @ element_end_rotation(topology, strain, frames) + per_element @ own
    return d_kappa, per_element.sum(axis=0)


def curvature_to_modal(basis: ModalBasis, d_kappa: FloatArray) -> FloatArray:
    """∂X/∂q2 (R, N_el) = Σ_e ∂X/∂κ_e ψ2κ_e for ∂X/∂κ (Ne, R, 3) (κ = ψ2κ q2)."""
    n_elements, r, _ = d_kappa.shape
    d_strain = np.zeros((r, n_elements, 6))
    d_strain[..., 3:] = d_kappa.transpose(1, 0, 2)
    return d_strain.reshape(r, -1) @ basis.strain.T


def rotated_vector_sensitivity(weights: FloatArray, frames: FloatArray, vectors: FloatArray) -> FloatArray:
    """∂/∂θ_k of Σ_k W_k T_kᵀ g_k: W_k T_kᵀ g̃_k, shape (K, R, 3), for weights (K, R, 3), frames (K, 3, 3) and
    inertial vectors g (K, 3)."""
    return weights @ (np.swapaxes(frames, -1, -2) @ skew(vectors))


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
    """∂η/∂θ_k (Nn, N, 3) of gravity (eq. (5)) and the dead point loads (rotated into the node frames) per
    rigid inertial rotation of node frame k (:func:`rotated_vector_sensitivity`); follower loads do not turn."""
    basis = system.basis
    n_nodes = frames.shape[0]
    per_node = np.zeros((n_nodes, basis.n_modes, 3))
    if np.any(system.gravity_vector != 0.0):
        weights = point_major(system.momentum_translational, 3).transpose(0, 2, 1)  # (Nn, N, 3)
        per_node += rotated_vector_sensitivity(weights, frames, np.broadcast_to(system.gravity_vector, (n_nodes, 3)))
    loads = system.loads
    dead = ~loads.follower
    if np.any(dead):
        node = loads.node[dead]
        phi = point_major(basis.velocity)[node].transpose(0, 2, 1)  # (L, N, 6)
        sens = rotated_vector_sensitivity(phi[..., :3], frames[node], loads.force[dead])
        sens += rotated_vector_sensitivity(phi[..., 3:], frames[node], loads.moment[dead])
        per_node += scatter_rows(node, n_nodes, sens)
    return per_node


def scatter_rows(index: np.ndarray, n_rows: int, values: FloatArray) -> FloatArray:
    """Σ of values (L, ...) into rows ``index`` (L,) of an (n_rows, ...) array (repeated indices add up), by one
    product with a one-hot matrix (np.add.at is slow)."""
    one_hot = np.zeros((n_rows, index.shape[0]))
    one_hot[index, np.arange(index.shape[0])] = 1.0
    return (one_hot @ values.reshape(index.shape[0], -1)).reshape((n_rows,) + values.shape[1:])


def has_frame_loads(system: StructuralSystem) -> bool:
    """True if gravity or a dead point load acts (loads that turn with the deformed frames)."""
    return bool(np.any(system.gravity_vector != 0.0) or not system.loads.follower.all())


def frame_load_jacobian(
    system: StructuralSystem, q2: FloatArray, frames: FloatArray, load_factor: float = 1.0
) -> tuple[FloatArray, FloatArray]:
    """(∂η/∂q2 (N, N_el), ∂η/∂φ0 (N, 3)) of load_factor·(gravity + dead point loads) at the deformed node
    frames (Nn, 3, 3) of q2 (strain integration, module docstring)."""
    per_node = load_factor * dead_load_sensitivity(system, frames)
    d_kappa, d_phi0 = nodal_frame_sensitivity(system.topology, system.basis.strains(q2), frames, per_node)
    return curvature_to_modal(system.basis, d_kappa), d_phi0


def static_stiffness(
    system: StructuralSystem, q2: FloatArray, load_factor: float = 1.0, frames: FloatArray | None = None
) -> FloatArray:
    """∂dq1/∂q2 (N, N_el) at q1 = 0: ω, −Γ2 q2 q2 and the frame-dependent loads (tangent of the static
    residual; ``frames`` (Nn, 3, 3) of q2 if already known)."""
    basis = system.basis
    jac = gamma2_force_jacobian(basis, q2)
    jac[np.arange(basis.n_rigid, basis.n_modes), np.arange(basis.n_elastic)] += basis.omega[basis.n_rigid :]  # ω q2
    if load_factor != 0.0 and has_frame_loads(system):
        if frames is None:
            _, _, t0, r0 = system.split(system.initial_state(q2=q2))
            frames = system.shape(q2, t0, r0).frames
        jac += frame_load_jacobian(system, q2, frames, load_factor)[0]
    return jac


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
    if load_factor != 0.0 and has_frame_loads(system):
        d_q2, d_phi0 = frame_load_jacobian(system, q2, system.shape(q2, t0, r0).frames, load_factor)
        jac[lay.q1, lay.q2] += d_q2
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
