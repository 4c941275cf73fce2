"""Linear 3-D beam finite elements on the branched tree (THEORY §2.1).

Element stiffness: the exact flexibility-based two-node element for a constant, fully
populated 6x6 sectional compliance C.  With loads P = (F; M) applied at the end node n of
an element cantilevered at its start node p, the internal force/moment at s is
x2(s) = B(s) P with B(s) = [[I, 0], [(L - s) e1~, I]] and, by Castigliano, the end
flexibility is  F_e = int_0^L B^T C B ds  (integrand quadratic in s: Simpson's rule is
exact).  For a diagonal C this is the exact shear-deformable (Timoshenko) element; with
couplings (a full C) it stays exact for end-loaded elements.  Rigid-body transfer
R = [[I, -L e1~], [0, I]] gives the 12x12 matrix  K_e = [-R, I]^T F_e^{-1} [-R, I].

Mass: lumped.  Each node receives half of every adjacent element's sectional mass
matrix times its length, plus the lumped masses.  Lumping keeps gravity (eq. 5) an
exact nodal sum through the momentum modes psi1 (THEORY §3.3) and makes the nodal
evaluation of Gamma1 a sum over nodes.  The price is an O(h^2) frequency error, well
below 0.5 % for the first modes with the shipped meshes (see tests).

Rigid segments are exact rigid links: their nodes are slaved to the master node by
u_s = u_m + theta_m x (X_s - X_m), theta_s = theta_m (no penalty stiffness).

DOF layout of the full model: node n owns dofs 6n..6n+5 = (u1, u2, u3, th1, th2, th3) in
body axes.  The reduced (independent) dofs are mapped by ``constraint`` (ndof x nred).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfapipe.structure.mesh import BeamMesh, skew

_E1_SKEW = skew(np.array([1.0, 0.0, 0.0]))


@dataclass(frozen=True)
class FEModel:
    """Assembled linear FE matrices.

    stiffness, mass: (ndof, ndof) full matrices (6 dofs per node, body axes);
    constraint: (ndof, nred) map from independent dofs (clamp and rigid links removed);
    end_stiffness: (Ne, 6, 6) element end stiffness F_e^{-1} in the element frame (zeros for rigid).
    """

    stiffness: np.ndarray
    mass: np.ndarray
    constraint: np.ndarray
    end_stiffness: np.ndarray

    @property
    def reduced_stiffness(self) -> np.ndarray:
        return self.constraint.T @ self.stiffness @ self.constraint

    @property
    def reduced_mass(self) -> np.ndarray:
        return self.constraint.T @ self.mass @ self.constraint


def force_transfer(length: np.ndarray, s: np.ndarray) -> np.ndarray:
    """B(s) (..., 6, 6): end load at s = L -> internal force at s (local frame)."""
    out = np.zeros(np.broadcast(length, s).shape + (6, 6))
    out[..., :3, :3] = np.eye(3)
    out[..., 3:, 3:] = np.eye(3)
    out[..., 3:, :3] = (length - s)[..., None, None] * _E1_SKEW
    return out


def element_end_stiffness(compliance: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Exact end stiffness F_e^{-1} (Ne,6,6) of cantilevered elements, local frame."""
    weights = np.array([1.0, 4.0, 1.0]) / 6.0
    flex = np.zeros_like(compliance)
    for w, frac in zip(weights, (0.0, 0.5, 1.0), strict=True):
        b = force_transfer(length, frac * length)
        flex += w * length[:, None, None] * np.einsum("eji,ejk,ekl->eil", b, compliance, b)
    return np.linalg.inv(flex)


def rigid_transfer(length: np.ndarray) -> np.ndarray:
    """R (Ne,6,6): displacement at the end node produced by a rigid motion of the start node."""
    out = np.zeros(length.shape + (6, 6))
    out[..., :3, :3] = np.eye(3)
    out[..., 3:, 3:] = np.eye(3)
    out[..., :3, 3:] = -length[:, None, None] * _E1_SKEW
    return out


def element_stiffness_local(compliance: np.ndarray, length: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K_e (Ne,12,12), F_e^{-1} (Ne,6,6)) in element frames, dofs (u_p, th_p, u_n, th_n)."""
    k_end = element_end_stiffness(compliance, length)
    gather = np.concatenate([-rigid_transfer(length), np.broadcast_to(np.eye(6), k_end.shape)], axis=2)
    return np.einsum("eji,ejk,ekl->eil", gather, k_end, gather), k_end


def _rotate12(frames: np.ndarray) -> np.ndarray:
    """blockdiag(C, C, C, C) (Ne,12,12)."""
    out = np.zeros((frames.shape[0], 12, 12))
    for b in range(4):
        out[:, 3 * b : 3 * b + 3, 3 * b : 3 * b + 3] = frames
    return out


def nodal_mass_blocks(mesh: BeamMesh) -> np.ndarray:
    """Lumped 6x6 mass matrix of every node (Nn,6,6), body axes."""
    rot = np.zeros((mesh.n_elements, 6, 6))
    rot[:, :3, :3] = mesh.elem_frame
    rot[:, 3:, 3:] = mesh.elem_frame
    half = 0.5 * mesh.length[:, None, None] * np.einsum("eij,ejk,elk->eil", rot, mesh.section_mass, rot)
    blocks = np.zeros((mesh.n_nodes, 6, 6))
    np.add.at(blocks, mesh.parent, half)
    np.add.at(blocks, mesh.child, half)
    for lm in mesh.lumped:
        blocks[lm.node] += lm.mass_matrix
    return blocks


def constraint_matrix(mesh: BeamMesh) -> np.ndarray:
    """Map (6 Nn, nred) from independent to all dofs: clamp at the root, rigid links (THEORY §2.1)."""
    n = mesh.n_nodes
    master = np.arange(n)
    for e in range(mesh.n_elements):  # parents first: the master of a chain is resolved in order
        if mesh.rigid[e]:
            master[mesh.child[e]] = master[mesh.parent[e]]
    independent = [k for k in range(n) if master[k] == k and not (mesh.clamped and k == 0)]
    column_of = {k: i for i, k in enumerate(independent)}
    t = np.zeros((6 * n, 6 * len(independent)))
    for k in range(n):
        m = master[k]
        if m not in column_of:
            continue  # clamped
        c = 6 * column_of[m]
        t[6 * k : 6 * k + 6, c : c + 6] = np.eye(6)
        t[6 * k : 6 * k + 3, c + 3 : c + 6] = -skew(mesh.node_xyz[k] - mesh.node_xyz[m])
    return t


def assemble(mesh: BeamMesh) -> FEModel:
    """Global stiffness and lumped mass (full dofs) and the constraint map."""
    n = mesh.n_nodes
    k_local, k_end = element_stiffness_local(mesh.compliance, mesh.length)
    rot = _rotate12(mesh.elem_frame)
    k_global = np.einsum("eij,ejk,elk->eil", rot, k_local, rot)
    flexible = ~mesh.rigid
    dofs = np.concatenate(
        [6 * mesh.parent[:, None] + np.arange(6), 6 * mesh.child[:, None] + np.arange(6)], axis=1
    )
    stiffness = np.zeros((6 * n, 6 * n))
    idx = dofs[flexible]
    np.add.at(stiffness, (idx[:, :, None], idx[:, None, :]), k_global[flexible])
    blocks = nodal_mass_blocks(mesh)
    mass = np.zeros((6 * n, 6 * n))
    node_dofs = 6 * np.arange(n)[:, None] + np.arange(6)
    mass[node_dofs[:, :, None], node_dofs[:, None, :]] = blocks
    k_end = np.where(flexible[:, None, None], k_end, 0.0)
    return FEModel(stiffness=stiffness, mass=mass, constraint=constraint_matrix(mesh), end_stiffness=k_end)


def element_internal_forces(mesh: BeamMesh, fe: FEModel, displacement: np.ndarray) -> np.ndarray:
    """FE internal force/moment at element midpoints (..., Ne, 6), element frame, from nodal
    displacements (..., 6 Nn) in body axes: x2(L/2) = B(L/2) F_e^{-1} (d_n - R d_p)."""
    d = displacement.reshape(displacement.shape[:-1] + (mesh.n_nodes, 6))
    rot = np.zeros((mesh.n_elements, 6, 6))
    rot[:, :3, :3] = mesh.elem_frame
    rot[:, 3:, 3:] = mesh.elem_frame
    d_p = np.einsum("eji,...ej->...ei", rot, d[..., mesh.parent, :])
    d_n = np.einsum("eji,...ej->...ei", rot, d[..., mesh.child, :])
    rel = d_n - np.einsum("eij,...ej->...ei", rigid_transfer(mesh.length), d_p)
    end_load = np.einsum("eij,...ej->...ei", fe.end_stiffness, rel)
    return np.einsum("eij,...ej->...ei", force_transfer(mesh.length, 0.5 * mesh.length), end_load)
