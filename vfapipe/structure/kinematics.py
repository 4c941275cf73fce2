"""Reference-node kinematics (eq. (4)) and the deformed shape by strain integration on a beam tree
(eqs. (6)-(8); THEORY §1.2, §3.1, §3.2).

Tree conventions (THEORY §1.2): Nn nodes, Ne = Nn - 1 straight elements, node 0 = reference node. Element e runs
from node ``elem_parent[e]`` to node ``elem_child[e]``, elements are ordered parents-first and every node except
0 has exactly one incoming element. Strains are piecewise constant, ``strain[e] = (gamma; kappa)`` in the local
element frame. ``T`` maps local components to inertial ones (eq. (3)); the node frame is the frame of the
incoming element, so ``T_n`` is the deformed frame at the end of that element.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfapipe.jit import ENABLED as JIT_ENABLED
from vfapipe.jit import kernel
from vfapipe.structure.rotations import (
    _H2_SERIES_ANGLE,
    SMALL_ANGLE,
    exp_so3,
    h_matrix,
    put_skew,
    quat_rate,
    quat_to_matrix,
    skew,
    so3_coefficients,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_FRAME_TOLERANCE = 1.0e-9
E1 = np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True, eq=False)
class TreeTopology:
    """Connectivity of a beam tree for strain integration (THEORY §1.2).

    elem_parent, elem_child (Ne,) node indices; elem_length (Ne,) = Delta s_e;
    frame_jump (Ne, 3, 3) = C_p^T C_e, the rigid-joint rotation from the parent-node frame to the element frame;
    node_depth (Nn,) number of elements between node 0 and each node;
    levels: element-index arrays grouped by the depth of their parent node (level d = elements leaving nodes at
    depth d); integrating level by level needs ``len(levels)`` = tree depth vectorised steps.
    """

    elem_parent: IntArray
    elem_child: IntArray
    elem_length: FloatArray
    frame_jump: FloatArray
    node_depth: IntArray
    levels: tuple[IntArray, ...]

    @property
    def n_nodes(self) -> int:
        return int(self.elem_parent.shape[0] + 1)

    @property
    def n_elements(self) -> int:
        return int(self.elem_parent.shape[0])


class BeamShape(NamedTuple):
    """Frames (..., K, 3, 3) (local -> inertial) and positions (..., K, 3) at K points (nodes or element points)."""

    frames: FloatArray
    positions: FloatArray


def _check_frames(frames: FloatArray, name: str) -> None:
    gram = np.swapaxes(frames, -1, -2) @ frames
    if not np.allclose(gram, np.eye(3), atol=_FRAME_TOLERANCE) or np.any(np.linalg.det(frames) < 0.0):
        raise ValueError(f"{name} must hold proper orthonormal 3x3 frames")


def tree_topology(
    elem_parent: ArrayLike,
    elem_child: ArrayLike,
    elem_length: ArrayLike,
    elem_frame: ArrayLike,
    node_frame: ArrayLike,
) -> TreeTopology:
    """Validate a beam tree and precompute frame jumps and depth levels (THEORY §1.2, §3.2).

    Shapes: elem_parent, elem_child, elem_length (Ne,); elem_frame (Ne, 3, 3); node_frame (Ne + 1, 3, 3) with
    node_frame[elem_child[e]] == elem_frame[e]. Raises ValueError for a malformed tree (node 0 with an incoming
    element, a node with none or several, an element listed before the element that reaches its parent).
    """
    elem_parent = np.asarray(elem_parent, dtype=np.intp)
    elem_child = np.asarray(elem_child, dtype=np.intp)
    elem_length = np.asarray(elem_length, dtype=float)
    elem_frame = np.asarray(elem_frame, dtype=float)
    node_frame = np.asarray(node_frame, dtype=float)
    n_elements = elem_parent.shape[0]
    n_nodes = n_elements + 1
    if elem_parent.ndim != 1 or elem_child.shape != (n_elements,) or elem_length.shape != (n_elements,):
        raise ValueError("elem_parent, elem_child and elem_length must be 1-D arrays of equal length Ne")
    if elem_frame.shape != (n_elements, 3, 3) or node_frame.shape != (n_nodes, 3, 3):
        raise ValueError(f"expected elem_frame ({n_elements},3,3) and node_frame ({n_nodes},3,3)")
    if np.any(elem_length <= 0.0):
        raise ValueError("element lengths must be positive")
    for name, nodes in (("elem_parent", elem_parent), ("elem_child", elem_child)):
        if np.any((nodes < 0) | (nodes >= n_nodes)):
            raise ValueError(f"{name} holds node indices outside 0..{n_nodes - 1}")
    incoming = np.bincount(elem_child, minlength=n_nodes)
    if incoming[0] != 0 or np.any(incoming[1:] != 1):
        raise ValueError("node 0 must have no incoming element and every other node exactly one")
    _check_frames(elem_frame, "elem_frame")
    _check_frames(node_frame, "node_frame")
    if not np.allclose(node_frame[elem_child], elem_frame, atol=_FRAME_TOLERANCE):
        raise ValueError("node_frame[n] must equal the frame of the element ending at node n")

    node_depth = np.full(n_nodes, -1, dtype=np.intp)
    node_depth[0] = 0
    for parent, child in zip(elem_parent, elem_child, strict=True):  # setup only: O(Ne) once
        if node_depth[parent] < 0:
            raise ValueError("elements must be ordered parents-first (parent node not reached yet)")
        node_depth[child] = node_depth[parent] + 1
    parent_depth = node_depth[elem_parent]
    levels = tuple(
        np.flatnonzero(parent_depth == depth) for depth in range(int(parent_depth.max(initial=-1)) + 1)
    )
    frame_jump = np.swapaxes(node_frame[elem_parent], -1, -2) @ elem_frame
    return TreeTopology(
        elem_parent=elem_parent,
        elem_child=elem_child,
        elem_length=elem_length,
        frame_jump=frame_jump,
        node_depth=node_depth,
        levels=levels,
    )


def _check_strain(topology: TreeTopology, strain: ArrayLike) -> FloatArray:
    strain = np.asarray(strain, dtype=float)
    if strain.shape[-2:] != (topology.n_elements, 6):
        raise ValueError(f"strain must have shape (..., {topology.n_elements}, 6); got {strain.shape}")
    return strain


def element_transfer(
    topology: TreeTopology, strain: ArrayLike, fraction: float = 1.0
) -> tuple[FloatArray, FloatArray]:
    """Rigid map across the first ``fraction`` of each element, in the element-start frame T_e^+ (THEORY §3.2).

    With a = fraction * Delta s_e: rotation exp(a skew(kappa_e)) and offset a H(a kappa_e) (e1 + gamma_e), so that
    T(s) = T_e^+ rotation and r(s) = r_p + T_e^+ offset solve T' = T skew(kappa), r' = T (e1 + gamma) (eq. (7)).
    Shapes: strain (..., Ne, 6) -> rotation (..., Ne, 3, 3), offset (..., Ne, 3).
    """
    strain = _check_strain(topology, strain)
    arc = fraction * topology.elem_length[:, None]
    gamma, kappa = strain[..., :3], strain[..., 3:]
    rotation = exp_so3(arc * kappa)
    offset = arc * np.einsum("...ij,...j->...i", h_matrix(arc * kappa), E1 + gamma)
    return rotation, offset


def integrate_shape(topology: TreeTopology, strain: ArrayLike, T0: ArrayLike, r0: ArrayLike) -> BeamShape:
    """Deformed node frames and positions from piecewise-constant strains (eqs. (7)-(8), THEORY §3.2).

    T_e^+ = T_p C_p^T C_e,  T_n = T_e^+ exp(Delta s skew(kappa_e)),  r_n = r_p + Delta s T_e^+ H(Delta s kappa_e)
    (e1 + gamma_e), starting from the reference-node frame T0 and position r0. The element maps are composed
    root-ward by pointer jumping: every node holds its map (R_k, d_k) relative to an ancestor a_k
    (T_k = T_a R_k, r_k = r_a + T_a d_k, initially the incoming element's), and each vectorised step replaces
    a_k by a_{a_k}: R_k <- R_a R_k, d_k <- d_a + R_a d_k. ceil(log2(depth)) steps reach the root.
    Shapes: strain (..., Ne, 6), T0 (..., 3, 3), r0 (..., 3) (broadcast) -> frames (..., Nn, 3, 3),
    positions (..., Nn, 3). One unbatched state is integrated by the compiled :func:`shape_kernel` when numba is
    enabled (element by element, parents first; :func:`integrate_shape_numpy` is the reference).
    """
    strain = _check_strain(topology, strain)
    T0 = np.asarray(T0, dtype=float)
    r0 = np.asarray(r0, dtype=float)
    if JIT_ENABLED and strain.ndim == 2 and T0.ndim == 2 and r0.ndim == 1:
        frames, positions = shape_kernel(np.ascontiguousarray(strain), np.ascontiguousarray(T0), r0.copy(),
                                         topology.elem_parent, topology.elem_child, topology.elem_length,
                                         np.ascontiguousarray(topology.frame_jump), topology.n_nodes,
                                         SMALL_ANGLE, _H2_SERIES_ANGLE)
        return BeamShape(frames, positions)
    return integrate_shape_numpy(topology, strain, T0, r0)


def integrate_shape_numpy(topology: TreeTopology, strain: ArrayLike, T0: ArrayLike, r0: ArrayLike) -> BeamShape:
    """:func:`integrate_shape` by vectorised pointer jumping, batched (the reference of :func:`shape_kernel`)."""
    strain = _check_strain(topology, strain)
    T0 = np.asarray(T0, dtype=float)
    r0 = np.asarray(r0, dtype=float)
    batch = np.broadcast_shapes(strain.shape[:-2], T0.shape[:-2], r0.shape[:-1])
    rotation, offset = element_transfer(topology, np.broadcast_to(strain, batch + strain.shape[-2:]))
    # element/node axis first, batch axes after it
    rotation = np.moveaxis(rotation, -3, 0)
    offset = np.moveaxis(offset, -2, 0)
    jump = topology.frame_jump.reshape((topology.n_elements,) + (1,) * len(batch) + (3, 3))

    relative = np.empty((topology.n_nodes,) + batch + (3, 3))  # R_k
    shift = np.empty((topology.n_nodes,) + batch + (3, 1))  # d_k (column vectors: matmul beats einsum here)
    relative[0], shift[0] = np.eye(3), 0.0
    relative[topology.elem_child] = jump @ rotation
    shift[topology.elem_child] = jump @ offset[..., None]
    ancestor = np.zeros(topology.n_nodes, dtype=np.intp)
    ancestor[topology.elem_child] = topology.elem_parent
    for _ in range(int(np.ceil(np.log2(max(int(topology.node_depth.max(initial=0)), 1))))):
        up_relative = relative[ancestor]
        shift = shift[ancestor] + up_relative @ shift
        relative = up_relative @ relative
        ancestor = ancestor[ancestor]
    T0_nodes = T0[None] if T0.ndim > 2 else T0
    frames = T0_nodes @ relative
    positions = r0 + (T0_nodes @ shift)[..., 0]
    return BeamShape(np.moveaxis(frames, 0, -3), np.moveaxis(positions, 0, -2))


@kernel
def shape_kernel(strain, T0, r0, elem_parent, elem_child, elem_length, frame_jump, n_nodes, small_angle,
                 series_angle):  # pragma: no cover - compiled
    """:func:`integrate_shape` of one state (strain (Ne, 6), T0 (3, 3), r0 (3,)) in one compiled call: the
    elements in their parents-first order, T_c = T_p J_e exp(Δs κ_e), r_c = r_p + Δs T_p J_e H(Δs κ_e)(e1 + γ_e)
    (J_e = C_p^T C_e, coefficient series as :mod:`vfapipe.structure.rotations`). Returns frames (Nn, 3, 3),
    positions (Nn, 3)."""
    frames = np.empty((n_nodes, 3, 3))
    positions = np.empty((n_nodes, 3))
    frames[0] = T0
    positions[0] = r0
    S = np.empty((3, 3))
    S2 = np.empty((3, 3))
    plus = np.empty((3, 3))
    rot = np.empty((3, 3))
    tangent = np.empty(3)
    for e in range(elem_parent.shape[0]):
        ds = elem_length[e]
        t0, t1, t2 = ds * strain[e, 3], ds * strain[e, 4], ds * strain[e, 5]
        angle = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        sin_c, cos_c, cube_c = so3_coefficients(angle, small_angle, series_angle)
        put_skew(S, t0, t1, t2)
        for i in range(3):
            for j in range(3):
                S2[i, j] = S[i, 0] * S[0, j] + S[i, 1] * S[1, j] + S[i, 2] * S[2, j]
        # offset ds H (e1 + γ), H = I + cos_c S + cube_c S²
        g0, g1, g2 = 1.0 + strain[e, 0], strain[e, 1], strain[e, 2]
        for i in range(3):
            tangent[i] = ds * ((g0 if i == 0 else (g1 if i == 1 else g2))
                               + cos_c * (S[i, 0] * g0 + S[i, 1] * g1 + S[i, 2] * g2)
                               + cube_c * (S2[i, 0] * g0 + S2[i, 1] * g1 + S2[i, 2] * g2))
            for j in range(3):
                rot[i, j] = (1.0 if i == j else 0.0) + sin_c * S[i, j] + cos_c * S2[i, j]
        p = elem_parent[e]
        c = elem_child[e]
        for i in range(3):
            for j in range(3):
                plus[i, j] = (frames[p, i, 0] * frame_jump[e, 0, j] + frames[p, i, 1] * frame_jump[e, 1, j]
                              + frames[p, i, 2] * frame_jump[e, 2, j])
        for i in range(3):
            for j in range(3):
                frames[c, i, j] = plus[i, 0] * rot[0, j] + plus[i, 1] * rot[1, j] + plus[i, 2] * rot[2, j]
            positions[c, i] = positions[p, i] + (plus[i, 0] * tangent[0] + plus[i, 1] * tangent[1]
                                                 + plus[i, 2] * tangent[2])
    return frames, positions


def relative_shape(topology: TreeTopology, strain: ArrayLike) -> BeamShape:
    """F_n(q2), g_n(q2) of eq. (8) with the order of THEORY [U2]: T_n = T0 F_n, r_n = r0 + T0 g_n.

    Equal to :func:`integrate_shape` with T0 = I, r0 = 0. Shapes: strain (..., Ne, 6) -> F (..., Nn, 3, 3),
    g (..., Nn, 3).
    """
    return integrate_shape(topology, strain, np.eye(3), np.zeros(3))


def element_point_frames(
    topology: TreeTopology,
    strain: ArrayLike,
    node_frames: ArrayLike,
    node_positions: ArrayLike,
    fraction: float,
) -> BeamShape:
    """Deformed frame and position a fraction of the way along every element (THEORY §3.2).

    T(s) = T_e^+ exp(a skew(kappa_e)), r(s) = r_p + a T_e^+ H(a kappa_e)(e1 + gamma_e), a = fraction Delta s_e,
    from the node shape returned by :func:`integrate_shape`/:func:`relative_shape`. fraction = 1 reproduces the
    child nodes. Shapes: strain (..., Ne, 6), node_frames (..., Nn, 3, 3), node_positions (..., Nn, 3) ->
    frames (..., Ne, 3, 3), positions (..., Ne, 3).
    """
    node_frames = np.asarray(node_frames, dtype=float)
    node_positions = np.asarray(node_positions, dtype=float)
    rotation, offset = element_transfer(topology, strain, fraction)
    start_frame = node_frames[..., topology.elem_parent, :, :] @ topology.frame_jump
    frames = start_frame @ rotation
    positions = node_positions[..., topology.elem_parent, :] + np.einsum(
        "...ij,...j->...i", start_frame, offset
    )
    return BeamShape(frames, positions)


def element_midpoint_frames(
    topology: TreeTopology, strain: ArrayLike, node_frames: ArrayLike, node_positions: ArrayLike
) -> BeamShape:
    """Deformed frames T_e^+ exp(1/2 Delta s skew(kappa_e)) and positions at the element midpoints (THEORY §3.2,
    where strips and strain samples live). Shapes as :func:`element_point_frames`."""
    return element_point_frames(topology, strain, node_frames, node_positions, 0.5)


# --------------------------------------------------------------------------------------------------------------
# reference node (eq. (4), THEORY §3.1)


def reference_node_rates(T0: ArrayLike, v0: ArrayLike, omega0: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Eq. (4): dT0/dt = T0 skew(omega0), dr0/dt = T0 v0 (v0, omega0 in node-0 body components).

    Shapes: T0 (..., 3, 3), v0 (..., 3), omega0 (..., 3) -> (..., 3, 3), (..., 3).
    """
    T0 = np.asarray(T0, dtype=float)
    return T0 @ skew(omega0), np.einsum("...ij,...j->...i", T0, np.asarray(v0, dtype=float))


def reference_node_quat_rates(
    quat0: ArrayLike, v0: ArrayLike, omega0: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Eq. (4) with T0 parametrised by the unit quaternion zeta (THEORY §3.1): (dzeta/dt, dr0/dt = T0(zeta) v0).

    Shapes: quat0 (..., 4), v0 (..., 3), omega0 (..., 3) -> (..., 4), (..., 3).
    """
    T0 = quat_to_matrix(quat0)
    return quat_rate(quat0, omega0), np.einsum("...ij,...j->...i", T0, np.asarray(v0, dtype=float))
