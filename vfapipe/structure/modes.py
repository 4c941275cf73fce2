"""Normal modes and intrinsic modes (seed Section II.A, eq. (1); THEORY §2.2–§2.4).

Free airframes get six constructed rigid-body modes (mass-orthonormal, in this fixed
order, THEORY [U1]):
  1 translation along y (forward), 2 along x (starboard), 3 along z (up),
  4 rotation about x (pitch), 5 about y (roll), 6 about z (yaw),
rotations about axes through the centre of mass parallel to the body axes (Gram–Schmidt
against the translations moves them there).  Elastic modes are mass-orthogonal to them.

Intrinsic modes (all stored mode-first, shapes (N, points, 6)):
  velocity_modes  phi1  at nodes, node frame            phi1_n = C_n^T Phi_n
  momentum_modes  psi1  at nodes, node frame            psi1_n = C_n^T (M Phi)_n
  velocity_mid    phi1  at element midpoints, elem frame
  force_modes     phi2  on elements (midpoint), elem frame  = -(1/omega) C_e^T S_e   (equilibrium)
  strain_modes    psi2  on elements, elem frame          = -(1/omega) eps(Phi)     (compatibility)
with sum_n phi1_i.psi1_j = delta_ij and sum_e ds phi2_i.psi2_j = delta_ij (elastic).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vfapipe.errors import NumericalFailure
from vfapipe.structure.fe import FEModel
from vfapipe.structure.mesh import BeamMesh, skew

N_RIGID_FREE = 6


class ModalAnalysisError(NumericalFailure):
    """The FE model does not have the expected modal structure (e.g. a mechanism)."""


@dataclass(frozen=True)
class NormalModes:
    """Mass-normalised modes Phi (ndof, N) in body axes with frequencies omega (N,) [rad/s]."""

    omega: np.ndarray
    shapes: np.ndarray
    n_rigid: int
    fe_omega_squared: np.ndarray  # raw generalized eigenvalues of the FE model (lowest first)


@dataclass(frozen=True)
class IntrinsicModes:
    """Intrinsic modes (THEORY §2.3); see the module docstring for shapes and frames."""

    omega: np.ndarray
    n_rigid: int
    velocity_modes: np.ndarray
    momentum_modes: np.ndarray
    velocity_mid: np.ndarray
    force_modes: np.ndarray
    strain_modes: np.ndarray
    shapes: np.ndarray

    @property
    def n_modes(self) -> int:
        return self.omega.shape[0]

    @property
    def n_elastic(self) -> int:
        return self.n_modes - self.n_rigid


def rigid_body_vectors(node_xyz: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Unnormalised rigid motions (6 Nn, 6): translations y, x, z, rotations about x, y, z through ``ref``."""
    n = node_xyz.shape[0]
    vecs = np.zeros((n, 6, 6))
    for col, axis in enumerate((1, 0, 2)):
        vecs[:, axis, col] = 1.0
    arm = node_xyz - ref
    for col, axis in enumerate((0, 1, 2), start=3):
        e = np.zeros(3)
        e[axis] = 1.0
        vecs[:, :3, col] = np.cross(e, arm)
        vecs[:, 3 + axis, col] = 1.0
    return vecs.reshape(6 * n, 6)


def mass_orthonormalise(vectors: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Modified Gram–Schmidt in the mass inner product, keeping the column order."""
    out = vectors.copy()
    for j in range(out.shape[1]):
        for i in range(j):
            out[:, j] -= (out[:, i] @ mass @ out[:, j]) * out[:, i]
        out[:, j] /= np.sqrt(out[:, j] @ mass @ out[:, j])
    return out


def normal_modes(mesh: BeamMesh, fe: FEModel, n_modes: int) -> NormalModes:
    """Solve K Phi = M Phi Omega^2 on the independent dofs (THEORY §2.2).

    The pencil is solved as M phi = mu (K + sigma M) phi (shift sigma = 1 s^-2), which is
    well posed even when some dofs carry no mass (mu = 0: infinite frequency, discarded).
    """
    t = fe.constraint
    k_red = t.T @ fe.stiffness @ t
    m_red = t.T @ fe.mass @ t
    sigma = 1.0
    mu, vec = scipy.linalg.eigh(m_red, k_red + sigma * m_red)
    order = np.argsort(-mu)
    mu, vec = mu[order], vec[:, order]
    finite = mu > 1e-12 * mu[0]
    mu, vec = mu[finite], vec[:, finite]
    omega_sq = 1.0 / mu - sigma
    vec = vec / np.sqrt(mu)  # mass-normalise
    n_rigid = 0 if mesh.clamped else N_RIGID_FREE
    n_modes = min(n_modes, vec.shape[1])
    if n_modes < n_rigid or n_modes == 0:
        # n_modes == 6 on a free structure is the rigid-body (6-DOF) model: no q2, undeformed geometry
        raise ModalAnalysisError(f"n_modes must be at least the {n_rigid} rigid-body modes of a free structure")
    if n_rigid:
        # zero test: relative to the first elastic eigenvalue, but never below the round-off floor of the
        # pencil (eps x largest eigenvalue: stiff axial members leave |omega^2| ~ 1e-7 on the rigid modes)
        floor = 1e4 * np.finfo(float).eps * float(np.max(np.abs(omega_sq)))
        threshold = max(1e-8 * abs(omega_sq[n_rigid]), floor)
        n_zero = int(np.sum(np.abs(omega_sq) < threshold))
        if n_zero != n_rigid:
            raise ModalAnalysisError(
                f"the free structure has {n_zero} zero-frequency modes instead of 6: "
                "it is disconnected or has a mechanism"
            )
        mass_full = fe.mass
        cg = centre_of_mass(mesh, fe)
        rigid_full = mass_orthonormalise(rigid_body_vectors(mesh.node_xyz, cg), mass_full)
        rigid_red = np.linalg.lstsq(t, rigid_full, rcond=None)[0]
        elastic = vec[:, n_rigid:n_modes]
        elastic = elastic - rigid_red @ (rigid_red.T @ m_red @ elastic)
        basis = elastic
    else:
        rigid_red = np.zeros((t.shape[1], 0))
        basis = vec[:, :n_modes]
    if basis.shape[1] == 0:  # rigid-only model
        return NormalModes(omega=np.zeros(n_rigid), shapes=t @ rigid_red, n_rigid=n_rigid, fe_omega_squared=omega_sq)
    # Rayleigh–Ritz: exact orthonormality and diagonal stiffness on the projected space.
    k_small = basis.T @ k_red @ basis
    m_small = basis.T @ m_red @ basis
    w2, rot = scipy.linalg.eigh(0.5 * (k_small + k_small.T), 0.5 * (m_small + m_small.T))
    elastic = basis @ rot
    # deterministic signs (eigenvectors are defined up to sign; BLAS threading can flip them):
    # the largest-magnitude component of every elastic mode is positive
    pivot = np.argmax(np.abs(elastic), axis=0)
    elastic = elastic * np.sign(elastic[pivot, np.arange(elastic.shape[1])])
    shapes_red = np.concatenate([rigid_red, elastic], axis=1)
    omega = np.concatenate([np.zeros(n_rigid), np.sqrt(np.maximum(w2, 0.0))])
    return NormalModes(omega=omega, shapes=t @ shapes_red, n_rigid=n_rigid, fe_omega_squared=omega_sq)


def total_mass_properties(mesh: BeamMesh, fe: FEModel) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass [kg], centre of mass (3,) [m], inertia tensor about the CG (3,3) [kg m^2]) from the FE mass."""
    x = rigid_body_vectors(mesh.node_xyz, np.zeros(3))
    rigid_mass = x.T @ fe.mass @ x  # columns: ty, tx, tz, rx, ry, rz
    perm = [1, 0, 2, 3, 4, 5]
    rigid_mass = rigid_mass[np.ix_(perm, perm)]
    mass = rigid_mass[0, 0]
    # translation-rotation block: M[t_a, r_b] = m cg . (e_a x e_b)
    cg = np.array([rigid_mass[1, 5], rigid_mass[2, 3], rigid_mass[0, 4]]) / mass
    inertia_origin = rigid_mass[3:, 3:]
    inertia_cg = inertia_origin + mass * skew(cg) @ skew(cg)
    return float(mass), cg, inertia_cg


def centre_of_mass(mesh: BeamMesh, fe: FEModel) -> np.ndarray:
    return total_mass_properties(mesh, fe)[1]


def intrinsic_modes(mesh: BeamMesh, fe: FEModel, modes: NormalModes) -> IntrinsicModes:
    """Velocity, momentum, force and strain modes (THEORY §2.3)."""
    n_nodes, n_elem = mesh.n_nodes, mesh.n_elements
    n_modes = modes.omega.shape[0]
    shapes = modes.shapes.T.reshape(n_modes, n_nodes, 6)  # (N, Nn, 6) body axes
    momenta = (fe.mass @ modes.shapes).T.reshape(n_modes, n_nodes, 6)

    def to_frame(vec6: np.ndarray, frames: np.ndarray) -> np.ndarray:
        out = np.empty_like(vec6)
        out[..., :3] = np.einsum("pji,mpj->mpi", frames, vec6[..., :3])
        out[..., 3:] = np.einsum("pji,mpj->mpi", frames, vec6[..., 3:])
        return out

    velocity_modes = to_frame(shapes, mesh.node_frame)
    momentum_modes = to_frame(momenta, mesh.node_frame)
    velocity_mid = to_frame(0.5 * (shapes[:, mesh.parent] + shapes[:, mesh.child]), mesh.elem_frame)

    # Compatibility strains eps(Phi) in element frames: (u' + e1 x theta_bar ; theta').
    delta = to_frame(shapes[:, mesh.child] - shapes[:, mesh.parent], mesh.elem_frame) / mesh.length[None, :, None]
    eps = np.empty((n_modes, n_elem, 6))
    e1 = np.array([1.0, 0.0, 0.0])
    eps[..., :3] = delta[..., :3] + np.cross(e1, velocity_mid[..., 3:])
    eps[..., 3:] = delta[..., 3:]
    eps[:, mesh.rigid] = 0.0

    # Equilibrium internal forces: resultant of the modal inertia loads outboard of each element.
    loads = (modes.omega**2)[:, None, None] * momenta  # (N, Nn, 6) body axes
    desc = mesh.descendants()[mesh.child].astype(float)  # (Ne, Nn)
    force = np.einsum("ek,mki->mei", desc, loads[..., :3])
    moment_origin = np.einsum("ek,mki->mei", desc, loads[..., 3:] + np.cross(mesh.node_xyz, loads[..., :3]))
    moment = moment_origin - np.cross(mesh.midpoints, force)
    resultant = to_frame(np.concatenate([force, moment], axis=-1), mesh.elem_frame)

    inv_omega = np.zeros(n_modes)
    inv_omega[modes.n_rigid :] = 1.0 / modes.omega[modes.n_rigid :]
    force_modes = -inv_omega[:, None, None] * resultant
    strain_modes = -inv_omega[:, None, None] * eps
    return IntrinsicModes(
        omega=modes.omega,
        n_rigid=modes.n_rigid,
        velocity_modes=velocity_modes,
        momentum_modes=momentum_modes,
        velocity_mid=velocity_mid,
        force_modes=force_modes,
        strain_modes=strain_modes,
        shapes=shapes,
    )
