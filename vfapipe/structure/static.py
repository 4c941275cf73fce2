"""The static residual and its closed-form tangent, with everything that does not depend on q2 built once.

Static equilibrium of a clamped structure (q1 = 0, THEORY §11 item 7; :func:`vfapipe.structure.solvers.solve_static`):

    R(q2) = ω q2 − Γ2 q2 q2 + λ (η_g(q2) + η_dead(q2) + η_follower)

(the elastic q1-rows of :meth:`StructuralSystem.rhs`, seed eqs. (2), (5), (10)), and its tangent ∂R/∂q2 — the
same terms as :func:`vfapipe.structure.jacobians.static_stiffness` (the reference this is tested against), in
fewer and larger array operations, for the Newton loop's ~30 evaluations:

* −Γ2 q2 q2: per element one 6 x 12 block [C_e | L2(x2_e)] built by one scatter of the element's (x2; ε)
  (fixed positions and signs), applied to the stacked (force; strain) mode shapes at the element in one
  batched product, then projected by φ̄1 (module docstring of :mod:`~vfapipe.structure.jacobians`);
* the frame-dependent loads: the sensitivities ∂η/∂θ_k of gravity and of the dead point loads (at their nodes
  only) summed over every subtree by precomputed incidence rows of the element end nodes, turned by
  T_c J_r(Δs κ_e) Δs_e and projected on the curvature part ψ2κ of the strain modes.

Cost O(N² (Nn + Ne)) per tangent like the reference, with ~25 numpy calls instead of ~120.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vfapipe.jit import ENABLED as JIT_ENABLED
from vfapipe.jit import kernel
from vfapipe.structure.couplings import nonlinear_terms
from vfapipe.structure.dynamics import StructuralSystem
from vfapipe.structure.jacobians import descendant_incidence, point_major, right_jacobian_so3
from vfapipe.structure.rotations import _H2_SERIES_ANGLE, SMALL_ANGLE, put_skew, skew, so3_coefficients

FloatArray = NDArray[np.float64]

# (row, column, component of (f, m, γ, κ), sign) of the 36 entries of [C_e | L2(x2_e)] (6 x 12): C acts on the
# force-mode shape (f_m; m_m), L2 on the strain-mode shape (γ_m; κ_m); C = [[−κ̃, 0], [−γ̃, −κ̃]],
# L2 = [[0, f̃], [f̃, m̃]] (a~ b = a × b)
_SKEW = ((0, 1, 2, -1.0), (0, 2, 1, 1.0), (1, 0, 2, 1.0), (1, 2, 0, -1.0), (2, 0, 1, -1.0), (2, 1, 0, 1.0))
_F, _M, _GAMMA, _KAPPA = 0, 3, 6, 9
_BLOCKS = ((0, 0, _KAPPA, -1.0), (3, 0, _GAMMA, -1.0), (3, 3, _KAPPA, -1.0),  # C (columns 0-5)
           (0, 9, _F, 1.0), (3, 6, _F, 1.0), (3, 9, _M, 1.0))  # L2 (columns 6-11)
_ENTRIES = [(r0 + r, c0 + c, v0 + v, s0 * s) for r0, c0, v0, s0 in _BLOCKS for r, c, v, s in _SKEW]
_POSITIONS = np.array([12 * r + c for r, c, _, _ in _ENTRIES])
_COMPONENTS = np.array([v for _, _, v, _ in _ENTRIES])
_SIGNS = np.array([s for _, _, _, s in _ENTRIES])


@dataclass(frozen=True, eq=False)
class StaticOperators:
    """The q2-independent arrays of the static residual and tangent of one clamped :class:`StructuralSystem`.

    modes_at_elements (Ne, 12, N_el): (force; strain) mode shapes per element; element_values (N_el, Ne*12):
    q2 -> (x2; ε) per element; curvature_modes (Ne, 3, N_el): ψ2κ per element; end_incidence (Ne, Nn): descendant incidence
    rows of the element end nodes; load_incidence (Ne, L) the same at the dead-load nodes; load_modes (L, N, 6)
    the velocity modes at those nodes; load_skews (L, 6, 3): (F̃; M̃) of each dead load; gravity_weights
    (Nn, N, 3): translational ψ1 per node (None without gravity).
    """

    system: StructuralSystem
    modes_at_elements: FloatArray
    element_values: FloatArray
    scaled_signs: FloatArray  # (Ne, 36) Δs_e times the entry signs
    curvature_modes: FloatArray
    end_incidence: FloatArray
    dead: NDArray[np.intp]  # indices of the dead loads in system.loads
    load_incidence: FloatArray
    load_modes: FloatArray
    load_skews: FloatArray
    gravity_weights: FloatArray | None
    frame_loads: bool
    zero_q1: FloatArray

    @classmethod
    def of(cls, system: StructuralSystem) -> StaticOperators:
        basis, topology, loads = system.basis, system.topology, system.loads
        n_elements = basis.element_length.shape[0]
        m = basis.n_elastic
        force = basis.force.reshape(m, n_elements, 6)
        strain = basis.strain.reshape(m, n_elements, 6)
        modes_at_elements = np.ascontiguousarray(np.concatenate([force, strain], axis=2).transpose(1, 2, 0))
        element_values = np.ascontiguousarray(np.concatenate([force, strain], axis=2).reshape(m, -1))
        curvature = np.ascontiguousarray(strain[:, :, 3:].transpose(1, 2, 0))
        incidence = descendant_incidence(topology)
        dead = np.flatnonzero(~loads.follower)
        nodes = loads.node[dead]
        one_hot = np.zeros((topology.n_nodes, dead.size))
        one_hot[nodes, np.arange(dead.size)] = 1.0
        load_modes = np.ascontiguousarray(point_major(basis.velocity)[nodes].transpose(0, 2, 1))  # (L, N, 6)
        load_skews = np.concatenate([skew(loads.force[dead]), skew(loads.moment[dead])], axis=1)  # (L, 6, 3)
        gravity = bool(np.any(system.gravity_vector != 0.0))
        weights = (np.ascontiguousarray(point_major(system.momentum_translational, 3).transpose(0, 2, 1))
                   if gravity else None)
        return cls(
            system=system,
            modes_at_elements=modes_at_elements,
            element_values=element_values,
            scaled_signs=basis.element_length[:, None] * _SIGNS[None, :],
            curvature_modes=curvature,
            end_incidence=np.ascontiguousarray(incidence[topology.elem_child]),
            dead=dead,
            load_incidence=np.ascontiguousarray((incidence @ one_hot)[topology.elem_child]),
            load_modes=load_modes,
            load_skews=load_skews,
            gravity_weights=weights,
            frame_loads=gravity or dead.size > 0,
            zero_q1=np.zeros(basis.n_modes),
        )

    def frames(self, q2: FloatArray) -> FloatArray:
        """Deformed node frames (Nn, 3, 3) of q2 (clamped: T0 = I at the root)."""
        system = self.system
        return system.shape(q2, np.eye(3), system.root_position).frames

    def residual(self, q2: FloatArray, load_factor: float) -> tuple[FloatArray, FloatArray | None]:
        """(R(q2) (N − r,), the node frames of q2 if the loads needed them) — the elastic q1-rows of
        :meth:`StructuralSystem.rhs` at q1 = 0, the same operations in the same order."""
        system = self.system
        basis = system.basis
        r = basis.n_rigid
        dq1 = np.zeros(basis.n_modes)
        dq1[r:] = basis.omega[r:] * q2
        dq1 += nonlinear_terms(basis, self.zero_q1, q2)[0]
        frames = None
        if load_factor != 0.0:
            if self.frame_loads:
                frames = self.frames(q2)
            if self.gravity_weights is not None:
                dq1 += load_factor * system.gravity_forces(frames)
            if system.loads.node.size:
                dq1 += load_factor * system.point_load_forces(
                    frames if frames is not None else np.repeat(np.eye(3)[None], system.topology.n_nodes, 0))
        return dq1[r:], frames

    def tangent(self, q2: FloatArray, load_factor: float, frames: FloatArray | None = None) -> FloatArray:
        """∂R/∂q2 (N − r, N_el) at q2 (``frames`` (Nn, 3, 3) of q2 if known), :func:`static_stiffness` rows r:."""
        system = self.system
        basis = system.basis
        n_elements = self.modes_at_elements.shape[0]
        values = (q2 @ self.element_values).reshape(n_elements, 12)
        blocks = np.zeros((n_elements, 72))
        blocks[:, _POSITIONS] = values[:, _COMPONENTS] * self.scaled_signs
        stacked = (blocks.reshape(n_elements, 6, 12) @ self.modes_at_elements).reshape(6 * n_elements, -1)
        jac = -(basis.velocity_mid @ stacked)
        r = basis.n_rigid
        jac[np.arange(r, basis.n_modes), np.arange(basis.n_elastic)] += basis.omega[r:]
        if load_factor != 0.0 and self.frame_loads:
            frames = self.frames(q2) if frames is None else frames
            jac += self._frame_load_tangent(values[:, _KAPPA:], frames, load_factor)
        return jac[r:]

    def _frame_load_tangent(self, kappa: FloatArray, frames: FloatArray, load_factor: float) -> FloatArray:
        """λ ∂(η_g + η_dead)/∂q2 (N, N_el) for the curvatures κ (Ne, 3) and node frames (Nn, 3, 3):
        Σ_k W_k Q_k with W_k = ∂η/∂θ_k (N, 3) at the load points k (dead-load nodes, every node for gravity)
        and Q_k = Σ_e [k downstream of e's end] P_e, P_e = λ T_c J_r(Δs κ_e) Δs_e ψ2κ_e (3, N_el)."""
        system = self.system
        topology = system.topology
        projected = curvature_rotation(frames, kappa, topology.elem_child, topology.elem_length,
                                       self.curvature_modes, load_factor)  # P (Ne, 3, N_el)
        flat = projected.reshape(topology.n_elements, -1)
        n_modes = system.basis.n_modes
        jac = np.zeros((n_modes, flat.shape[1] // 3))
        if self.dead.size:
            transposed = np.swapaxes(frames[system.loads.node[self.dead]], -1, -2)[:, None]  # (L, 1, 3, 3)
            turned = transposed @ self.load_skews.reshape(self.dead.size, 2, 3, 3)  # (Tᵀ F̃; Tᵀ M̃)
            per_load = self.load_modes @ turned.reshape(self.dead.size, 6, 3)  # W (L, N, 3)
            gathered = (self.load_incidence.T @ flat).reshape(-1, jac.shape[1])  # Q (L*3, N_el)
            jac += per_load.transpose(1, 0, 2).reshape(n_modes, -1) @ gathered
        if self.gravity_weights is not None:
            per_node = self.gravity_weights @ (np.swapaxes(frames, -1, -2) @ skew(system.gravity_vector))
            gathered = (self.end_incidence.T @ flat).reshape(-1, jac.shape[1])
            jac += per_node.transpose(1, 0, 2).reshape(n_modes, -1) @ gathered
        return jac


def curvature_rotation_numpy(frames: FloatArray, kappa: FloatArray, elem_child: NDArray[np.intp],
                             elem_length: FloatArray, curvature_modes: FloatArray, load_factor: float) -> FloatArray:
    """P (Ne, 3, N_el), P_e = λ T_c J_r(Δs κ_e) Δs_e ψ2κ_e, for frames (Nn, 3, 3),
    curvatures κ (Ne, 3), curvature_modes ψ2κ (Ne, 3, N_el): how a rigid rotation at the element's end node
    moves with q2 (:func:`~vfapipe.structure.jacobians.element_end_rotation`). The reference of the compiled
    :func:`curvature_rotation_kernel`."""
    arc = elem_length[:, None]
    end_rotation = frames[elem_child] @ right_jacobian_so3(arc * kappa) * (load_factor * arc[:, :, None])
    return end_rotation @ curvature_modes


def curvature_rotation(frames: FloatArray, kappa: FloatArray, elem_child: NDArray[np.intp], elem_length: FloatArray,
                       curvature_modes: FloatArray, load_factor: float) -> FloatArray:
    """:func:`curvature_rotation_numpy`, by the compiled :func:`curvature_rotation_kernel` when numba is enabled."""
    if JIT_ENABLED:
        return curvature_rotation_kernel(np.ascontiguousarray(frames), np.ascontiguousarray(kappa), elem_child,
                                         elem_length, curvature_modes, float(load_factor), SMALL_ANGLE,
                                         _H2_SERIES_ANGLE)
    return curvature_rotation_numpy(frames, kappa, elem_child, elem_length, curvature_modes, load_factor)


@kernel
def curvature_rotation_kernel(frames, kappa, elem_child, elem_length, curvature_modes, load_factor, small_angle,
                              series_angle):  # pragma: no cover - compiled
    """:func:`curvature_rotation_numpy` in one compiled call: J_r(Θ) = H(−Θ) = I − c1 Θ~ + c2 Θ~²,
    c1 = (1 − cos t)/t², c2 = (t − sin t)/t³ with the series of :mod:`vfapipe.structure.rotations`."""
    n_elements, _, n_modes = curvature_modes.shape
    out = np.empty((n_elements, 3, n_modes))
    S = np.empty((3, 3))
    rot = np.empty((3, 3))
    for e in range(n_elements):
        ds = elem_length[e]
        t0, t1, t2 = ds * kappa[e, 0], ds * kappa[e, 1], ds * kappa[e, 2]
        angle = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        _, c1, c2 = so3_coefficients(angle, small_angle, series_angle)
        put_skew(S, t0, t1, t2)
        scale = load_factor * ds
        c = elem_child[e]
        for i in range(3):
            for j in range(3):
                jr_ij = 0.0
                for k in range(3):  # (T_c J_r)_ij = Σ_k T_ik (δ_kj − c1 S_kj + c2 (S²)_kj)
                    s2 = S[k, 0] * S[0, j] + S[k, 1] * S[1, j] + S[k, 2] * S[2, j]
                    jr_ij += frames[c, i, k] * ((1.0 if k == j else 0.0) - c1 * S[k, j] + c2 * s2)
                rot[i, j] = scale * jr_ij
        for i in range(3):
            for m in range(n_modes):
                out[e, i, m] = (rot[i, 0] * curvature_modes[e, 0, m] + rot[i, 1] * curvature_modes[e, 1, m]
                                + rot[i, 2] * curvature_modes[e, 2, m])
    return out
