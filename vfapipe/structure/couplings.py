"""Modal coupling tensors Gamma1, Gamma2 and their nodal-space evaluation (seed eq. (2); THEORY §2.5).

Modal intrinsic equations (no damping), with q1 (N) and q2 (N_el = N - n_rigid):

    dq1_i/dt =  omega_i q2_i - Gamma1_ijk q1_j q1_k - Gamma2_ijk q2_j q2_k + eta_i
    dq2_i/dt = -omega_i q1_i + Gamma2_jik q1_j q2_k                       (i elastic)

    Gamma1_ijk = sum_n  phi1_in . L1(phi1_jn) psi1_kn
    Gamma2_ijk = sum_e ds_e  phibar1_ie . L2(phi2_je) psi2_ke

    L1(v, w) (P; H) = (w x P ; v x P + w x H),   L2(f, m) (g; k) = (f x k ; f x g + m x k).

The dense tensors are for small mode counts (ROMs, tests).  The full-order model uses
:func:`nonlinear_terms`, which forms the same products node by node (element by element)
in physical space: cost ~ N x nodes instead of N^3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfapipe.structure.modes import IntrinsicModes


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for (..., 3) arrays by explicit components (several times faster than np.cross on small rows)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def l1_product(x1: np.ndarray, p: np.ndarray) -> np.ndarray:
    """L1(x1) p for (..., 6) arrays: (w x P ; v x P + w x H)."""
    v, w = x1[..., :3], x1[..., 3:]
    lin, ang = p[..., :3], p[..., 3:]
    return np.concatenate([cross(w, lin), cross(v, lin) + cross(w, ang)], axis=-1)


def l1_transpose_product(x1: np.ndarray, strain: np.ndarray) -> np.ndarray:
    """L1(x1)^T eps for (..., 6) arrays: (-w x gamma - v x kappa ; -w x kappa)."""
    v, w = x1[..., :3], x1[..., 3:]
    gamma, kappa = strain[..., :3], strain[..., 3:]
    return np.concatenate([-cross(w, gamma) - cross(v, kappa), -cross(w, kappa)], axis=-1)


def l2_product(x2: np.ndarray, strain: np.ndarray) -> np.ndarray:
    """L2(x2) eps for (..., 6) arrays: (f x kappa ; f x gamma + m x kappa)."""
    f, m = x2[..., :3], x2[..., 3:]
    gamma, kappa = strain[..., :3], strain[..., 3:]
    return np.concatenate([cross(f, kappa), cross(f, gamma) + cross(m, kappa)], axis=-1)


def _triple(a: np.ndarray, b: np.ndarray, c: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """T_ijk = sum_p w_p a_ip . (b_jp x c_kp) for a, b, c of shape (N, P, 3).

    One BLAS product per j (assembly only, not a hot path): cost N^3 P instead of einsum's
    intermediate N^2 P^2 blow-up.
    """
    if weights is not None:
        a = a * weights[None, :, None]
    a_flat = a.reshape(a.shape[0], -1)
    out = np.empty((a.shape[0], b.shape[0], c.shape[0]))
    for j in range(b.shape[0]):
        out[:, j, :] = a_flat @ np.cross(b[j][None], c).reshape(c.shape[0], -1).T
    return out


def gamma1(modes: IntrinsicModes) -> np.ndarray:
    """Dense Gamma1 (N, N, N) (THEORY §2.5)."""
    phi, psi = modes.velocity_modes, modes.momentum_modes
    phi_v, phi_w, psi_p, psi_h = phi[..., :3], phi[..., 3:], psi[..., :3], psi[..., 3:]
    return _triple(phi_v, phi_w, psi_p) + _triple(phi_w, phi_v, psi_p) + _triple(phi_w, phi_w, psi_h)


def gamma2(modes: IntrinsicModes, element_length: np.ndarray) -> np.ndarray:
    """Dense Gamma2 (N, N, N); entries with j or k rigid are zero (THEORY §2.5)."""
    phi = modes.velocity_mid
    force, strain = modes.force_modes, modes.strain_modes
    phi_v, phi_w = phi[..., :3], phi[..., 3:]
    f, m, gam, kap = force[..., :3], force[..., 3:], strain[..., :3], strain[..., 3:]
    ds = element_length
    return _triple(phi_v, f, kap, ds) + _triple(phi_w, f, gam, ds) + _triple(phi_w, m, kap, ds)


@dataclass(frozen=True)
class ModalBasis:
    """Flattened modal matrices for fast nodal-space evaluation.

    velocity (N, Nn*6), momentum (N, Nn*6), velocity_mid (N, Ne*6) [all modes];
    force, strain (N_el, Ne*6) [elastic modes]; omega (N,); element_length (Ne,).
    """

    velocity: np.ndarray
    momentum: np.ndarray
    velocity_mid: np.ndarray
    force: np.ndarray
    strain: np.ndarray
    omega: np.ndarray
    n_rigid: int
    element_length: np.ndarray

    @classmethod
    def from_modes(cls, modes: IntrinsicModes, element_length: np.ndarray) -> ModalBasis:
        n, r = modes.n_modes, modes.n_rigid
        element_dofs = 6 * modes.force_modes.shape[1]  # explicit: n - r may be 0 (a rigid body)
        return cls(
            velocity=np.ascontiguousarray(modes.velocity_modes.reshape(n, -1)),
            momentum=np.ascontiguousarray(modes.momentum_modes.reshape(n, -1)),
            velocity_mid=np.ascontiguousarray(modes.velocity_mid.reshape(n, -1)),
            force=np.ascontiguousarray(modes.force_modes[r:].reshape(n - r, element_dofs)),
            strain=np.ascontiguousarray(modes.strain_modes[r:].reshape(n - r, element_dofs)),
            omega=modes.omega.copy(),
            n_rigid=r,
            element_length=np.asarray(element_length, float),
        )

    @property
    def n_modes(self) -> int:
        return self.omega.shape[0]

    @property
    def n_elastic(self) -> int:
        return self.n_modes - self.n_rigid

    def nodal_velocities(self, q1: np.ndarray) -> np.ndarray:
        """(v; w) at the nodes (Nn, 6), node frames (eq. (1a))."""
        return (q1 @ self.velocity).reshape(-1, 6)

    def element_velocities(self, q1: np.ndarray) -> np.ndarray:
        """(v; w) at element midpoints (Ne, 6), element frames."""
        return (q1 @ self.velocity_mid).reshape(-1, 6)

    def internal_forces(self, q2: np.ndarray) -> np.ndarray:
        """(f; m) on the elements (Ne, 6), element frames (eq. (1b))."""
        return (q2 @ self.force).reshape(-1, 6)

    def strains(self, q2: np.ndarray) -> np.ndarray:
        """(gamma; kappa) on the elements (Ne, 6), element frames (eq. (6))."""
        return (q2 @ self.strain).reshape(-1, 6)

    def project_nodal(self, nodal_load: np.ndarray) -> np.ndarray:
        """Generalised forces sum_n phi1_in . F_n for nodal loads (Nn, 6) in node frames."""
        return self.velocity @ nodal_load.reshape(-1)


def nonlinear_terms(basis: ModalBasis, q1: np.ndarray, q2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quadratic terms of eq. (2) in nodal space.

    Returns (-Gamma1 q1 q1 - Gamma2 q2 q2  (N,),  Gamma2_jik q1_j q2_k  (N_el,)).
    Cost O(N * (Nn + Ne)).
    """
    x2 = (q2 @ basis.force).reshape(-1, 6)
    strain = (q2 @ basis.strain).reshape(-1, 6)
    ds = basis.element_length[:, None]
    dq1 = -(basis.velocity_mid @ (ds * l2_product(x2, strain)).reshape(-1))
    if not np.any(q1):  # a structure at rest (static solutions): the q1 terms vanish exactly
        return dq1, np.zeros(basis.n_elastic)
    x1 = (q1 @ basis.velocity).reshape(-1, 6)
    momentum = (q1 @ basis.momentum).reshape(-1, 6)
    x1_mid = (q1 @ basis.velocity_mid).reshape(-1, 6)
    dq1 -= basis.velocity @ l1_product(x1, momentum).reshape(-1)
    dq2 = basis.force @ (ds * l1_transpose_product(x1_mid, strain)).reshape(-1)
    return dq1, dq2


def nonlinear_terms_dense(
    gamma1_tensor: np.ndarray, gamma2_tensor: np.ndarray, n_rigid: int, q1: np.ndarray, q2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The same terms from the dense tensors (reference implementation, cost O(N^3))."""
    q2_full = np.concatenate([np.zeros(n_rigid), q2])
    dq1 = -np.einsum("ijk,j,k->i", gamma1_tensor, q1, q1) - np.einsum("ijk,j,k->i", gamma2_tensor, q2_full, q2_full)
    dq2 = np.einsum("jik,j,k->i", gamma2_tensor, q1, q2_full)[n_rigid:]
    return dq1, dq2


def linear_terms(basis: ModalBasis, q1: np.ndarray, q2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear part A q_s of eq. (2): (omega q2 on elastic rows, -omega q1 on elastic rows)."""
    r = basis.n_rigid
    dq1 = np.zeros_like(q1)
    dq1[r:] = basis.omega[r:] * q2
    return dq1, -basis.omega[r:] * q1[r:]
