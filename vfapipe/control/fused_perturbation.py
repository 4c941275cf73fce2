"""The exact perturbation model through the fused full-order right-hand side, and its derivatives along given
directions in closed form, for the model-updating MPC (:mod:`vfapipe.control.rti`; THEORY §7.1–7.2, seed
eqs. (2), (4)–(11)).

:class:`FusedPerturbation` evaluates q̇ = f(q, u) of :class:`~vfapipe.trim.perturbation.PerturbationModel` through
the fused kernel (:class:`~vfapipe.aero.fused.FusedRhs`) without the per-call conversions, and differentiates it
along directions (δq, δu) by forward mode through the same products (gravity through the strain integration
included; exact, no differences). :class:`ProjectedJacobian` gives R J R⁺ and R G along the columns of a basis
without forming J.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from vfapipe.jit import ENABLED as JIT_ENABLED
from vfapipe.jit import kernel
from vfapipe.structure.rotations import (
    euler_matrix_derivative,
    euler_rate_matrix,
    euler_rate_matrix_derivative,
    matrix_from_euler_zyx,
    matrix_to_quat,
)
from vfapipe.trim.perturbation import PerturbationModel

FloatArray = NDArray[np.float64]


def attitude_quat(psi: FloatArray, quat_trim: FloatArray) -> FloatArray:
    """ζ_r(ψ) ⊗ ζ_e (4,) (:func:`~vfapipe.structure.rotations.euler_quat_and_derivative`, :func:`~vfapipe.structure.rotations.quat_product`) in scalar arithmetic (one state's attitude
    quaternion in the lean RHS)."""
    c1, c2, c3 = math.cos(0.5 * psi[0]), math.cos(0.5 * psi[1]), math.cos(0.5 * psi[2])
    s1, s2, s3 = math.sin(0.5 * psi[0]), math.sin(0.5 * psi[1]), math.sin(0.5 * psi[2])
    p0, p1 = c3 * c2 * c1 + s3 * s2 * s1, c3 * c2 * s1 - s3 * s2 * c1
    p2, p3 = c3 * s2 * c1 + s3 * c2 * s1, s3 * c2 * c1 - c3 * s2 * s1
    q0, q1, q2, q3 = quat_trim.tolist()
    return np.array([p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3, p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
                     p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1, p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0])


def euler_rates(psi: FloatArray, omega: FloatArray) -> FloatArray:
    """ψ̇ = B(ψ)⁻¹ Ω (3,) (eq. (11), :func:`~vfapipe.structure.rotations.euler_rate_matrix`) in scalar
    arithmetic: B⁻¹ = [[1, s1 t2, c1 t2], [0, c1, −s1], [0, s1/c2, c1/c2]]."""
    c1, s1, c2, s2 = math.cos(psi[0]), math.sin(psi[0]), math.cos(psi[1]), math.sin(psi[1])
    w0, w1, w2 = omega.tolist()
    lateral = s1 * w1 + c1 * w2
    return np.array([w0 + s2 * lateral / c2, c1 * w1 - s1 * w2, lateral / c2])


def euler_pieces(psi: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(T_r (3, 3), ∂T_r/∂ψ_i (3, 3, 3), B(ψ)⁻¹ (3, 3), ∂B⁻¹/∂ψ_i (3, 3, 3)) in scalar arithmetic (as
    :func:`~vfapipe.structure.rotations.matrix_from_euler_zyx`, :func:`~vfapipe.structure.rotations.euler_matrix_derivative`,
    :func:`~vfapipe.structure.rotations.euler_rate_matrix`, :func:`~vfapipe.structure.rotations.euler_rate_matrix_derivative`)."""
    c1, s1, c2, s2 = math.cos(psi[0]), math.sin(psi[0]), math.cos(psi[1]), math.sin(psi[1])
    c3, s3 = math.cos(psi[2]), math.sin(psi[2])
    R1 = np.array([[1.0, 0.0, 0.0], [0.0, c1, -s1], [0.0, s1, c1]])
    R2 = np.array([[c2, 0.0, s2], [0.0, 1.0, 0.0], [-s2, 0.0, c2]])
    R3 = np.array([[c3, -s3, 0.0], [s3, c3, 0.0], [0.0, 0.0, 1.0]])
    dR1 = np.array([[0.0, 0.0, 0.0], [0.0, -s1, -c1], [0.0, c1, -s1]])
    dR2 = np.array([[-s2, 0.0, c2], [0.0, 0.0, 0.0], [-c2, 0.0, -s2]])
    dR3 = np.array([[-s3, -c3, 0.0], [c3, -s3, 0.0], [0.0, 0.0, 0.0]])
    R32 = R3 @ R2
    T_r = R32 @ R1
    d_T = np.stack([R32 @ dR1, R3 @ dR2 @ R1, dR3 @ R2 @ R1])
    E = np.array([[1.0, s1 * s2 / c2, c1 * s2 / c2], [0.0, c1, -s1], [0.0, s1 / c2, c1 / c2]])
    d_E = euler_rate_matrix_derivative(psi)
    return T_r, d_T, E, d_E


@dataclass(frozen=True)
class TangentDirections:
    """Directions (k of them) of :meth:`FusedPerturbation.tangent` in the fused variables: ``dq1`` (k, N),
    ``dq2`` (k, N_el), ``rows`` (k, P, 30) the point rows, ``strip`` (k, 3, Ns) (v_t, v_n, ω_a), ``lag``
    (k, Ns, K), ``psi`` (k, 3), ``delta`` (k, Ns) strip flap deflections, ``thrust`` (k, Nk)."""

    dq1: FloatArray
    dq2: FloatArray
    rows: FloatArray
    strip: FloatArray
    lag: FloatArray
    psi: FloatArray
    delta: FloatArray
    thrust: FloatArray
    gathered: FloatArray  # (4, k, P, 27): rows[:, _A], rows[:, _B], rows[:, _C], rows[:, _D] of the fused RHS


class TangentTerms(NamedTuple):
    """Pieces of :meth:`FusedPerturbation.tangent` along k directions before the modal projections:
    ``products`` (k, P, 27) the derivatives of the quadratic products of the fused RHS (× _COMBINE: the
    structural terms), ``strip`` (k, 10, Ns) of the strip-load products (× the strip coefficients), ``relative``
    (Nn, 3, 3) the node rotations F_n and ``gravity`` (k, Nn, 3) m with ∂(T_nᵀ g) = F_nᵀ m_n, ``lag`` (k, Ns K)
    ∂λ̇, ``psi`` (k, 3) ∂ψ̇."""

    products: FloatArray
    strip: FloatArray
    relative: FloatArray
    gravity: FloatArray
    lag: FloatArray
    psi: FloatArray


@dataclass(frozen=True, eq=False)
class FusedPerturbation:
    """:meth:`PerturbationModel.rhs <vfapipe.trim.perturbation.PerturbationModel.rhs>` through the fused
    full-order RHS (:class:`~vfapipe.aero.fused.FusedRhs`) without the per-call conversions, and its directional
    derivatives J V + G W in closed form (forward mode through the same products), for repeated calls by the MPC.

    The full state is y = y_e + (Δq1, Δq2, Δλ) with the attitude quaternion ζ_r(ψ) ⊗ ζ_e
    (:func:`attitude_quat`; the RHS depends on ±ζ alike, so its sign is free), ψ̇ = B(ψ)⁻¹ T0e ω0 (eq. (11)).
    The tangent differentiates every product of the fused RHS in closed form (the loads are polynomials of the
    modal projections; the gravity loads T_nᵀ g through the right Jacobian of the element rotations). Only for a fusable system (:attr:`AeroelasticSystem.fusable
    <vfapipe.aero.model.AeroelasticSystem.fusable>`); :meth:`of` returns None otherwise."""

    perturbation: PerturbationModel
    fused: object  # the dense form of the fused RHS (its matrices and products are differentiated)
    plant: object  # the system's own fused RHS (any form), which evaluates :meth:`rhs`
    trim_state: FloatArray  # y_e (size,)
    quat_trim: FloatArray  # ζ_e (4,)
    omega_rows: FloatArray  # (3, N) T0e φ1ω,0: T0e ω0 = omega_rows q1
    element_paths: FloatArray  # (Nn, Ne) 1 where element e lies on the path from the reference node to node n

    @classmethod
    def of(cls, perturbation: PerturbationModel) -> FusedPerturbation | None:
        from vfapipe.aero.fused import FusedRhs

        system = perturbation.system
        if not system.fusable:
            return None
        if system.fused is None:
            object.__setattr__(system, "fused", FusedRhs.from_system(system))
        dense = system.fused
        if getattr(dense, "nodal", False):  # the tangent differentiates the dense form's products
            dense = FusedRhs.from_system(system, nodal=False)  # type: ignore[call-arg]
        omega_rows = perturbation.attitude_trim @ system.structure.basis.velocity[:, 3:6].T
        topology = system.structure.topology
        paths = np.zeros((topology.n_nodes, topology.n_elements))
        for e in np.argsort(topology.node_depth[topology.elem_child], kind="stable"):  # setup only: root-ward order
            paths[topology.elem_child[e]] = paths[topology.elem_parent[e]]
            paths[topology.elem_child[e], e] = 1.0
        return cls(perturbation, dense, system.fused, np.array(perturbation.trim.state, dtype=float),
                   matrix_to_quat(perturbation.attitude_trim), np.ascontiguousarray(omega_rows), paths)

    # ------------------------------------------------------------------ right-hand side
    @functools.cached_property
    def _blocks(self) -> tuple[int, int, int, int]:
        """(N + N_el, start of ζ in y, start of λ in y, 2 Ns): the contiguous blocks of q in y."""
        layout, system = self.perturbation.system.structure.layout, self.perturbation.system
        return layout.n_modes + layout.n_elastic, layout.quat.start, system.lag.start, self.perturbation.n_lag

    def full_state(self, q: FloatArray) -> FloatArray:
        """y (size,) of q (N_q,) (:meth:`PerturbationModel.to_full` up to the sign of the quaternion)."""
        structural, quat, lag, n_lag = self._blocks
        y = self.trim_state.copy()
        y[:structural] += q[:structural]
        y[lag:lag + n_lag] += q[structural:structural + n_lag]
        y[quat:quat + 4] = attitude_quat(q[-3:], self.quat_trim)
        return y

    def _kernel(self, u: FloatArray) -> Callable[[FloatArray], FloatArray]:
        """y -> full-order RHS at the inputs u (6,), prepared once per input (the last one is kept)."""
        last = self.__dict__.get("_bound")
        if last is not None and np.array_equal(last[0], u):
            return last[1]
        flaps, thrust = self.perturbation.inputs_to_full(u)
        kernel = self.plant.bound(flaps, thrust)
        object.__setattr__(self, "_bound", (np.array(u, dtype=float), kernel))
        return kernel

    def rhs(self, q: FloatArray, u: FloatArray | None = None) -> FloatArray:
        """dq/dt (N_q,) = :meth:`PerturbationModel.rhs` (q, u) (to round-off)."""
        q = np.asarray(q, dtype=float)
        u = np.zeros(self.perturbation.n_inputs) if u is None else np.asarray(u, dtype=float)
        y = self.full_state(q)
        rate = self._kernel(u)(y)
        structural, _, lag, n_lag = self._blocks
        out = np.empty(q.size)
        out[:structural] = rate[:structural]
        out[structural:structural + n_lag] = rate[lag:lag + n_lag]
        out[-3:] = euler_rates(q[-3:], self.omega_rows @ y[: self.omega_rows.shape[1]])
        return out

    # ------------------------------------------------------------------ tangent
    def directions(self, V: FloatArray, W: FloatArray) -> TangentDirections:
        """:class:`TangentDirections` of state directions V (k, N_q) and input directions W (k, 6)."""
        F, pert = self.fused, self.perturbation
        V, W = np.atleast_2d(np.asarray(V, dtype=float)), np.atleast_2d(np.asarray(W, dtype=float))
        k, P, ns = V.shape[0], F.n_nodes, F.n_strips
        dq1, dq2 = V[:, pert.q1], V[:, pert.q2]
        x = dq1 @ F.q1_in
        rows = np.concatenate([x[:, : 18 * P].reshape(k, P, 18), (dq2 @ F.q2_in).reshape(k, P, 12)], axis=2)
        delta = np.concatenate([W @ pert.G_delta.T, np.zeros((k, 1))], axis=1)[:, F.flap]
        from vfapipe.aero import fused as fused_module

        gathered = np.stack([rows[:, :, index] for index in (fused_module._A, fused_module._B, fused_module._C,
                                                              fused_module._D)])
        return TangentDirections(dq1, dq2, rows, x[:, 18 * P:].reshape(k, 3, ns),
                                 V[:, pert.lag].reshape(k, ns, F.n_lag), V[:, pert.psi], delta, W @ pert.G_thrust.T,
                                 gathered)

    def _gravity_tangent(self, relative: FloatArray, kappa: FloatArray, psi: FloatArray,
                         d: TangentDirections) -> FloatArray:
        """m (k, Nn, 3) with ∂(T_nᵀ g) = F_nᵀ m_n along the directions ``d``, closed form: with F_n the node
        rotations ``relative`` (Nn, 3, 3) (:meth:`~vfapipe.aero.fused.FusedRhs.node_rotations` of the curvatures
        κ (Ne, 3), T_n = T0 F_n) and a = T0ᵀ g, T_nᵀ g = F_nᵀ a. An element's rotation exp(θ̃_e), θ_e = Δs κ_e,
        moves by exp(θ̃_e) (J_r(θ_e) δθ_e)~ (J_r the right Jacobian of exp), so δF_n = (Ξ_n)~ F_n with
        Ξ_n = Σ_{e on the path to n} F_{c(e)} J_r(θ_e) δθ_e (c(e): the element's child node), and
        δ(T_nᵀ g) = F_nᵀ (a × Ξ_n + δa), δa = δT0ᵀ g, δT0 = (∂T_r/∂ψ · δψ) T0e."""
        F, pert = self.fused, self.perturbation
        k = d.rows.shape[0]
        theta = F.elem_length[:, None] * kappa  # (Ne, 3)
        angle = np.sqrt(np.einsum("ei,ei->e", theta, theta))
        small = angle < 1e-4
        safe = np.where(small, 1.0, angle)
        alpha = np.where(small, 0.5 - angle**2 / 24.0, 2.0 * (np.sin(0.5 * safe) / safe) ** 2)  # (1 − cos t)/t²
        beta = np.where(small, 1.0 / 6.0 - angle**2 / 120.0, (safe - np.sin(safe)) / safe**3)  # (t − sin t)/t³
        skew_theta = np.zeros((theta.shape[0], 3, 3))
        skew_theta[:, [2, 0, 1], [1, 2, 0]] = theta
        skew_theta[:, [1, 2, 0], [2, 0, 1]] = -theta
        right = np.eye(3) - alpha[:, None, None] * skew_theta + beta[:, None, None] * (skew_theta @ skew_theta)
        to_root = (relative[F.elem_child] @ right).transpose(1, 0, 2).reshape(3, -1)  # (3, Ne·3): F_c(e) J_r(θ_e)
        d_theta = d.rows[:, : F.n_elements, 27:30] * F.elem_length[:, None]  # (k, Ne, 3)
        spin = (to_root.reshape(3, -1, 3) * d_theta[:, None]).sum(axis=3)  # (k, 3, Ne)
        accumulated = spin @ self.element_paths.T  # (k, 3, Nn) Ξ
        T0 = matrix_from_euler_zyx(psi) @ pert.attitude_trim
        a = T0.T @ F.gravity
        d_a = d.psi @ np.einsum("iba,b->ia", euler_matrix_derivative(psi) @ pert.attitude_trim, F.gravity)  # (k, 3)
        moved = np.empty((k, F.n_nodes, 3))
        moved[..., 0] = a[1] * accumulated[:, 2] - a[2] * accumulated[:, 1]
        moved[..., 1] = a[2] * accumulated[:, 0] - a[0] * accumulated[:, 2]
        moved[..., 2] = a[0] * accumulated[:, 1] - a[1] * accumulated[:, 0]
        return moved + d_a[:, None, :]

    def tangent_terms(self, q: FloatArray, u: FloatArray, d: TangentDirections,
                      products: FloatArray | None = None) -> TangentTerms:
        """:class:`TangentTerms` along the directions ``d`` at (q, u): the pieces of :meth:`tangent` before the
        modal projections; ``products`` (k, P, 27): a buffer for the quadratic products (else allocated)."""
        from vfapipe.aero import fused as fused_module

        F, pert = self.fused, self.perturbation
        P, ns, n_lag = F.n_nodes, F.n_strips, F.n_lag
        q = np.asarray(q, dtype=float)
        y = self.full_state(q)
        q1 = y[: pert.n_q1]
        x = q1 @ F.q1_in
        rows = np.concatenate([x[: 18 * P].reshape(P, 18), (y[pert.q2] @ F.q2_in).reshape(P, 12)], axis=1)
        gathered = d.gathered
        k = gathered.shape[1]
        # the quadratic terms [L1(x1) p | L2(x2) ε | L1ᵀ(x̄1) ε] are bilinear: δ(a b − c d) = δa b + a δb − ...
        pairs = rows[:, fused_module._A], rows[:, fused_module._B], rows[:, fused_module._C], rows[:, fused_module._D]
        out = np.empty((k, P, 27)) if products is None else products
        scratch = np.empty((k, P, 27))
        np.multiply(gathered[0], pairs[1], out=out)
        out += np.multiply(gathered[1], pairs[0], out=scratch)
        out -= np.multiply(gathered[2], pairs[3], out=scratch)
        out -= np.multiply(gathered[3], pairs[2], out=scratch)
        flaps, _ = pert.inputs_to_full(u)
        delta = np.append(flaps, 0.0)[F.flap]
        reduced = rows[0, 1] * F.inverse_semichord
        d_reduced = d.rows[:, 0, 1][:, None] * F.inverse_semichord
        lam = y[F.lag_start:F.lag_start + n_lag * ns].reshape(ns, n_lag)
        X = np.empty((6, ns))
        X[:3] = x[18 * P:].reshape(3, ns)
        X[3] = reduced * (lam @ F.lag_weight)
        X[4:] = delta * X[:2]
        dX = np.empty((k, 6, ns))
        dX[:, :3] = d.strip
        dX[:, 3] = d_reduced * (lam @ F.lag_weight) + reduced * (d.lag @ F.lag_weight)
        dX[:, 4:] = d.delta[:, None] * X[:2] + delta * d.strip[:, :2]
        pi, pj = fused_module._PAIR_I, fused_module._PAIR_J
        strip = dX[:, pi] * X[pj] + X[pi] * dX[:, pj]
        kappa = rows[: F.n_elements, 27:30]
        relative = F.node_rotations(kappa)
        moved = self._gravity_tangent(relative, kappa, q[-3:], d)
        d_upwash = F.three_quarter_arm * dX[:, 2] - dX[:, 1]
        d_lag = (d_upwash[:, :, None] - (d_reduced[:, :, None] * F.lag_decay) * lam
                 - (reduced[:, None] * F.lag_decay) * d.lag).reshape(k, -1)
        psi = q[-3:]
        d_psi = (d.dq1 @ self.omega_rows.T) @ euler_rate_matrix(psi).T + np.einsum(
            "ki,iab,b->ka", d.psi, euler_rate_matrix_derivative(psi), self.omega_rows @ q1)
        return TangentTerms(out, strip, relative, moved, d_lag, d_psi)

    def kernel_base(self, q: FloatArray, u: FloatArray) -> tuple:
        """The base-state arguments of :func:`tangent_terms_kernel` at (q, u)."""
        q, u = np.asarray(q, dtype=float), np.asarray(u, dtype=float)
        F, pert = self.fused, self.perturbation
        y = self.full_state(q)
        q1 = y[: pert.n_q1]
        structural, _, lag, n_lag = self._blocks
        T_r, d_T, E, d_E = euler_pieces(q[-3:])
        flaps = pert.trim.flaps + pert.G_delta @ u
        return (q1 @ F.q1_in, y[pert.n_q1:structural] @ F.q2_in, y[lag:lag + n_lag].reshape(F.n_strips, F.n_lag),
                np.append(flaps, 0.0)[F.flap], self.omega_rows @ q1, T_r @ pert.attitude_trim,
                d_T @ pert.attitude_trim, E, d_E)

    def kernel_directions(self, d: TangentDirections) -> tuple:
        """The direction arguments of :func:`tangent_terms_kernel` (C-contiguous) of ``d``."""
        from vfapipe.aero import fused as fused_module

        F = self.fused
        k = d.dq1.shape[0]
        return (np.ascontiguousarray(d.gathered.reshape(4, k, -1)), *(np.ascontiguousarray(index, dtype=np.intp) for
                index in (fused_module._A, fused_module._B, fused_module._C, fused_module._D)),
                np.ascontiguousarray(d.strip), np.ascontiguousarray(d.lag), np.ascontiguousarray(d.psi),
                np.ascontiguousarray(d.delta), np.ascontiguousarray(d.rows[:, 0, 1]),
                np.ascontiguousarray(d.rows[:, : F.n_elements, 27:30] * F.elem_length[:, None]),
                np.ascontiguousarray(d.dq1 @ self.omega_rows.T))

    @functools.cached_property
    def kernel_constants(self) -> tuple:
        """The constant arguments of :func:`tangent_terms_kernel` after the directions."""
        from vfapipe.aero import fused as fused_module

        F = self.fused
        topology = self.perturbation.system.structure.topology
        return (fused_module._PAIR_I.astype(np.intp), fused_module._PAIR_J.astype(np.intp), F.inverse_semichord,
                F.lag_weight, F.lag_decay, F.three_quarter_arm, F.elem_length,
                topology.elem_parent.astype(np.intp), topology.elem_child.astype(np.intp),
                np.ascontiguousarray(F.frame_jump), F.gravity)

    def tangent(self, q: FloatArray, u: FloatArray, V: FloatArray, W: FloatArray,
                compiled: bool = True) -> FloatArray:
        """J V_jᵀ + G W_jᵀ for every direction j, as rows (k, N_q), at (q, u) (J = ∂f/∂q, G = ∂f/∂u of
        :meth:`rhs`); V (k, N_q), W (k, 6). The terms by :func:`tangent_terms_kernel` when numba is enabled and
        ``compiled``, else :meth:`tangent_terms`."""
        from vfapipe.aero import fused as fused_module

        F, pert = self.fused, self.perturbation
        d = self.directions(V, W)
        k = d.dq1.shape[0]
        if compiled and JIT_ENABLED:
            terms = tangent_terms_kernel(*self.kernel_base(q, u), *self.kernel_directions(d), *self.kernel_constants)
            bounds = np.cumsum([27 * F.n_nodes, 3 * F.n_nodes, len(fused_module._PAIR_I) * F.n_strips,
                                F.n_strips * F.n_lag])
            products, gravity, strip_products, lag_rate, psi_rate = np.split(terms, bounds, axis=1)
            products = products.reshape(k, F.n_nodes, -1)
        else:
            terms = self.tangent_terms(q, u, d)
            products, strip_products, lag_rate, psi_rate = terms.products, terms.strip, terms.lag, terms.psi
            gravity = np.einsum("nji,knj->kni", terms.relative, terms.gravity).reshape(k, -1)
        quadratic = products @ fused_module._COMBINE  # (k, P, 18)
        strip = np.einsum("kps,bps->bks", F.strip_coefficients,
                          strip_products.reshape(k, -1, F.n_strips)).reshape(k, -1)
        loads = np.concatenate([quadratic[:, :, :12].reshape(k, -1), gravity, strip, d.thrust], axis=1)
        out = np.empty((k, pert.size))
        dq1 = loads @ F.q1_out.T
        dq1[:, F.n_rigid:] += F.omega_elastic * d.dq2
        out[:, pert.q1] = dq1 if F.mass_inverse is None else dq1 @ F.mass_inverse.T
        out[:, pert.q2] = quadratic[:, :, 12:].reshape(k, -1) @ F.q2_out.T - F.omega_elastic * d.dq1[:, F.n_rigid:]
        out[:, pert.lag], out[:, pert.psi] = lag_rate, psi_rate
        return out

    def projected(self, R: FloatArray, R_pinv: FloatArray) -> ProjectedJacobian:
        """:class:`ProjectedJacobian` (R J R⁺, R G) on the basis R (Ns, N_q), R⁺ (N_q, Ns)."""
        return ProjectedJacobian.of(self, np.asarray(R, dtype=float), np.asarray(R_pinv, dtype=float))


@dataclass(frozen=True, eq=False)
class ProjectedJacobian:
    """``(q, u) -> (R J R⁺ (Ns, Ns), R G (Ns, 6))`` of the perturbation model's J = ∂f/∂q, G = ∂f/∂u without
    forming J: the directional derivatives (:meth:`FusedPerturbation.tangent_terms`) along the Ns columns of R⁺
    and the 6 inputs; their fixed modal maps and the output projections R [·] (folded with the fused RHS's
    constant combination matrices) are computed once."""

    model: FusedPerturbation
    directions: TangentDirections  # Ns + 6 directions: the columns of R⁺, then the unit inputs
    quadratic_out: FloatArray  # (Ns, P·27) R [q1_out (quadratic loads); q2_out] _COMBINE
    gravity_out: FloatArray  # (Ns, Nn, 3) R_q1 (M) q1_out (gravity loads)
    strip_out: FloatArray  # (Ns, 10·Ns_strips) R_q1 (M) q1_out (strip loads) × strip coefficients
    constant: FloatArray  # (Ns, Ns + 6) R_q1 (M) (q1_out thrust columns + Ω q2 coupling) − R_q2 Ω q1 + ...
    lag_out: FloatArray  # (Ns, Ns_strips K) R_λ
    psi_out: FloatArray  # (Ns, 3) R_ψ
    compiled: bool = True
    """Whether :meth:`__call__` takes the compiled kernel when numba is enabled (False: :meth:`numpy_call`)."""

    @classmethod
    def of(cls, model: FusedPerturbation, R: FloatArray, R_pinv: FloatArray) -> ProjectedJacobian:
        from vfapipe.aero import fused as fused_module

        F, pert = model.fused, model.perturbation
        n_r, n_u, P, ns = R.shape[0], pert.n_inputs, F.n_nodes, F.n_strips
        V = np.vstack([R_pinv.T, np.zeros((n_u, pert.size))])
        W = np.vstack([np.zeros((n_r, n_u)), np.eye(n_u)])
        d = model.directions(V, W)
        R_q1 = R[:, pert.q1] if F.mass_inverse is None else R[:, pert.q1] @ F.mass_inverse
        loads = R_q1 @ F.q1_out  # (Ns, K_out): [12 P quadratic | 3 Nn gravity | 4 Ns strips | Nk thrust]
        combine = fused_module._COMBINE
        quadratic = (loads[:, : 12 * P].reshape(n_r, P, 12) @ combine[:, :12].T
                     + (R[:, pert.q2] @ F.q2_out).reshape(n_r, P, 6) @ combine[:, 12:].T).reshape(n_r, -1)
        gravity = loads[:, 12 * P: 15 * P].reshape(n_r, P, 3)
        strip = np.einsum("rcs,cps->rps", loads[:, 15 * P: 15 * P + 4 * ns].reshape(n_r, 4, ns),
                          F.strip_coefficients).reshape(n_r, -1)
        coupling = np.zeros((V.shape[0], pert.n_q1))
        coupling[:, F.n_rigid:] = F.omega_elastic * d.dq2
        constant = (loads[:, 15 * P + 4 * ns:] @ d.thrust.T + R_q1 @ coupling.T
                    - R[:, pert.q2] @ (F.omega_elastic * d.dq1[:, F.n_rigid:]).T)
        return cls(model, d, np.ascontiguousarray(quadratic), gravity, strip, constant, R[:, pert.lag],
                   R[:, pert.psi])

    def __call__(self, q: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(R J R⁺ (Ns, Ns), R G (Ns, 6)) at (q (N_q,), u (6,)): the terms by :func:`tangent_terms_kernel` when
        numba is enabled, else :meth:`numpy_call`."""
        if not (self.compiled and JIT_ENABLED):
            return self.numpy_call(q, u)
        model = self.model
        directions = self.__dict__.get("_kernel_directions")
        if directions is None:
            directions = model.kernel_directions(self.directions)
            object.__setattr__(self, "_kernel_directions", directions)
        terms = tangent_terms_kernel(*model.kernel_base(q, u), *directions, *model.kernel_constants)
        M = self.stacked_out @ terms.T
        M += self.constant
        n_r = self.quadratic_out.shape[0]
        return M[:, :n_r], M[:, n_r:]

    @functools.cached_property
    def stacked_out(self) -> FloatArray:
        """[quadratic | gravity | strip | lag | ψ] output maps side by side (Ns, width of the kernel's terms)."""
        return np.ascontiguousarray(np.hstack([self.quadratic_out, self.gravity_out.reshape(self.gravity_out.shape[0], -1),
                                               self.strip_out, self.lag_out, self.psi_out]))

    def numpy_call(self, q: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`__call__` in numpy (the reference of the compiled kernel)."""
        buffer = self.__dict__.get("_products")
        if buffer is None:
            buffer = np.empty(self.directions.gathered.shape[1:])
            object.__setattr__(self, "_products", buffer)
        terms = self.model.tangent_terms(q, u, self.directions, buffer)
        k = buffer.shape[0]
        gravity_out = np.einsum("nij,rnj->rni", terms.relative, self.gravity_out).reshape(self.gravity_out.shape[0], -1)
        M = (self.quadratic_out @ terms.products.reshape(k, -1).T + gravity_out @ terms.gravity.reshape(k, -1).T
             + self.strip_out @ terms.strip.reshape(k, -1).T + self.lag_out @ terms.lag.T + self.psi_out @ terms.psi.T
             + self.constant)
        n_r = self.quadratic_out.shape[0]
        return M[:, :n_r], M[:, n_r:]


@kernel
def tangent_terms_kernel(  # pragma: no cover - compiled
    x, z, lam, delta, omega_base, T0, dT0, E, dE, gathered, A, B, C, D, strip_dir, lag_dir, psi_dir, delta_dir,
    speed_dir, theta_dir, omega_dir, pair_i, pair_j, inverse_semichord, lag_weight, lag_decay, arm, elem_length,
    elem_parent, elem_child, frame_jump, gravity,
):
    """Terms (k, P·27 + Nn·3 + 10·Ns + Ns K + 3) = [products | ∂(T_nᵀ g) | strip products | ∂λ̇ | ∂ψ̇]: the terms
    of :meth:`FusedPerturbation.tangent_terms` along k directions in one compiled call (the gravity tangent with
    the node rotations and the path sums Ξ accumulated parents-first along the elements instead of by pointer
    jumping, and already rotated: F_nᵀ m_n). Base x = q1 q1_in, z = q2 q2_in, λ (Ns, K), strip flaps δ (Ns,),
    T0e ω0, T0, ∂T0/∂ψ (3, 3, 3), B(ψ)⁻¹ and its ψ derivatives (3, 3, 3); the directions
    (:meth:`FusedPerturbation.kernel_directions`) and the constants (:meth:`FusedPerturbation.kernel_constants`)."""
    k = gathered.shape[1]
    n_points = z.size // 12
    n_elements, ns, n_lag = elem_length.size, lam.shape[0], lam.shape[1]
    width = A.size
    rows = np.empty((n_points, 30))
    for p in range(n_points):
        rows[p, :18] = x[18 * p: 18 * p + 18]
        rows[p, 18:] = z[12 * p: 12 * p + 12]
    # quadratic products
    n_pairs = pair_i.size
    n_gravity, n_strip = n_points * width, n_points * width + 3 * n_points
    n_lag_rows = n_strip + n_pairs * ns
    n_psi = n_lag_rows + ns * n_lag
    terms = np.empty((k, n_psi + 3))
    products = terms[:, :n_gravity]
    pairs = np.empty((4, n_points * width))  # the base factors a, b, c, d of every product
    for p in range(n_points):
        for t in range(width):
            j = p * width + t
            pairs[0, j], pairs[1, j], pairs[2, j], pairs[3, j] = rows[p, A[t]], rows[p, B[t]], rows[p, C[t]], rows[p, D[t]]
    for m in range(k):
        for j in range(n_points * width):
            products[m, j] = (gathered[0, m, j] * pairs[1, j] + gathered[1, m, j] * pairs[0, j]
                              - gathered[2, m, j] * pairs[3, j] - gathered[3, m, j] * pairs[2, j])
    # gravity: node rotations F_n and the path sums Ξ_n, parents-first (3 × 3 products written out)
    frames = np.zeros((n_points, 3, 3))
    frames[0, 0, 0] = frames[0, 1, 1] = frames[0, 2, 2] = 1.0
    spin = np.zeros((k, n_points, 3))
    skew_theta, rotation, right = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    jump, to_root = np.empty((3, 3)), np.empty((3, 3))
    for e in range(n_elements):
        t0, t1, t2 = elem_length[e] * rows[e, 27], elem_length[e] * rows[e, 28], elem_length[e] * rows[e, 29]
        angle = max(np.sqrt(t0 * t0 + t1 * t1 + t2 * t2), 1e-150)
        s_over, b_coef = np.sin(angle) / angle, 2.0 * (np.sin(0.5 * angle) / angle) ** 2
        if angle < 1e-4:
            beta = 1.0 / 6.0 - angle * angle / 120.0
        else:
            beta = (angle - np.sin(angle)) / angle**3
        skew_theta[0, 0], skew_theta[0, 1], skew_theta[0, 2] = 0.0, -t2, t1
        skew_theta[1, 0], skew_theta[1, 1], skew_theta[1, 2] = t2, 0.0, -t0
        skew_theta[2, 0], skew_theta[2, 1], skew_theta[2, 2] = -t1, t0, 0.0
        for i in range(3):
            for j in range(3):
                square = skew_theta[i, 0] * skew_theta[0, j] + skew_theta[i, 1] * skew_theta[1, j] + (
                    skew_theta[i, 2] * skew_theta[2, j])
                identity = 1.0 if i == j else 0.0
                rotation[i, j] = identity + s_over * skew_theta[i, j] + b_coef * square
                right[i, j] = identity - b_coef * skew_theta[i, j] + beta * square
        parent, child = elem_parent[e], elem_child[e]
        for i in range(3):
            for j in range(3):
                jump[i, j] = (frame_jump[e, i, 0] * rotation[0, j] + frame_jump[e, i, 1] * rotation[1, j]
                              + frame_jump[e, i, 2] * rotation[2, j])
        for i in range(3):
            for j in range(3):
                frames[child, i, j] = (frames[parent, i, 0] * jump[0, j] + frames[parent, i, 1] * jump[1, j]
                                       + frames[parent, i, 2] * jump[2, j])
        for i in range(3):
            for j in range(3):
                to_root[i, j] = (frames[child, i, 0] * right[0, j] + frames[child, i, 1] * right[1, j]
                                 + frames[child, i, 2] * right[2, j])
        for m in range(k):
            for i in range(3):
                spin[m, child, i] = spin[m, parent, i] + (to_root[i, 0] * theta_dir[m, e, 0]
                                                          + to_root[i, 1] * theta_dir[m, e, 1]
                                                          + to_root[i, 2] * theta_dir[m, e, 2])
    a_vec = T0.T @ gravity
    d_a = np.zeros((k, 3))
    for i in range(3):
        column = dT0[i].T @ gravity
        for m in range(k):
            d_a[m] += psi_dir[m, i] * column
    gravity_rows = terms[:, n_gravity:n_strip]
    moved = np.empty(3)
    for m in range(k):
        for n in range(n_points):
            x0, x1, x2 = spin[m, n, 0], spin[m, n, 1], spin[m, n, 2]
            moved[0] = d_a[m, 0] + a_vec[1] * x2 - a_vec[2] * x1
            moved[1] = d_a[m, 1] + a_vec[2] * x0 - a_vec[0] * x2
            moved[2] = d_a[m, 2] + a_vec[0] * x1 - a_vec[1] * x0
            for i in range(3):
                gravity_rows[m, 3 * n + i] = (frames[n, 0, i] * moved[0] + frames[n, 1, i] * moved[1]
                                              + frames[n, 2, i] * moved[2])
    # strips and lag rates
    reduced = rows[0, 1] * inverse_semichord
    ell = lam @ lag_weight
    X = np.empty((6, ns))
    X[:3] = x[18 * n_points:].reshape(3, ns)
    X[3] = reduced * ell
    X[4] = delta * X[0]
    X[5] = delta * X[1]
    strip_rows = terms[:, n_strip:n_lag_rows]
    lag_rows = terms[:, n_lag_rows:n_psi]
    dX = np.empty((6, ns))
    for m in range(k):
        d_reduced = speed_dir[m] * inverse_semichord
        for s in range(ns):
            for i in range(3):
                dX[i, s] = strip_dir[m, i, s]
            lagged = 0.0
            for q in range(n_lag):
                lagged += lag_dir[m, s, q] * lag_weight[q]
            dX[3, s] = d_reduced[s] * ell[s] + reduced[s] * lagged
            dX[4, s] = delta_dir[m, s] * X[0, s] + delta[s] * dX[0, s]
            dX[5, s] = delta_dir[m, s] * X[1, s] + delta[s] * dX[1, s]
        for p in range(n_pairs):
            first, second = pair_i[p], pair_j[p]
            for s in range(ns):
                strip_rows[m, p * ns + s] = dX[first, s] * X[second, s] + X[first, s] * dX[second, s]
        for s in range(ns):
            upwash = arm[s] * dX[2, s] - dX[1, s]
            for q in range(n_lag):
                lag_rows[m, s * n_lag + q] = (upwash - d_reduced[s] * lag_decay[q] * lam[s, q]
                                              - reduced[s] * lag_decay[q] * lag_dir[m, s, q])
    terms[:, n_psi:] = omega_dir @ E.T
    for i in range(3):
        column = dE[i] @ omega_base
        for m in range(k):
            for j in range(3):
                terms[m, n_psi + j] += psi_dir[m, i] * column[j]
    return terms
