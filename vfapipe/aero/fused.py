"""The full-order right-hand side of a free aircraft in still air as a few fused matrix products (THEORY §3, §4, §5;
seed eqs. (2), (4), (5), (9), (10)).

:meth:`AeroelasticSystem.rhs <vfapipe.aero.model.AeroelasticSystem.rhs>` evaluates the same equations term by term
(:func:`~vfapipe.structure.couplings.nonlinear_terms`, :func:`~vfapipe.structure.kinematics.integrate_shape`,
:func:`~vfapipe.aero.strips.aero_state_derivative_and_loads`), each with its own modal projections. Every modal
quantity the RHS needs is linear in q1 or q2, and every generalised force is a modal projection of nodal or
strip loads, so the plant's RHS is

    x = q1 · [φ1 | ψ1 | φ̄1 | φ̄1·t | φ̄1·n | φ̄1·a]        one product (N,) × (N, K_in)
    z = q2 · [φ2 | ψ2]                                 one product
    dq1 = Ω q2 + [−Δs φ̄1 | −φ1 | ψ1,trans | Δs φ̄1·t | Δs φ̄1·n | Δs φ̄1·a | Δs φ̄1·(t×n) | H_p] · loads
    dq2 = −Ω q1 + Δs φ2 · L1ᵀ(x̄1) ε

with the load vector (−L2(x2) ε, −L1(x1) p, T_nᵀ g, the strip load coefficients, the thrusts) built from
elementwise operations on (points, 3) arrays. The strip loads are exact in this form: the circulatory and
non-circulatory forces lie in the (t, n) plane of the strip and the moments along a and t × n
(:func:`~vfapipe.aero.strips.strip_loads`), so their projections on φ̄1 are those of their coefficients on the
projected mode shapes. The node frames enter only through gravity, T_nᵀ g = F_nᵀ (T0ᵀ g), so only the rotations of
the strain integration are composed (pointer jumping as :func:`~vfapipe.structure.kinematics.integrate_shape`,
positions are not needed). The result equals the term-by-term RHS to rounding (tests/aero/test_fused_rhs.py);
clamped wings, gusts and static point loads keep the term-by-term path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from vfapipe.aero.model import AeroelasticSystem

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

FORWARD_COMPONENT = 1  # e2 forward: V∞ = v0[1] (as vfapipe.aero.model)

# cross products a × b of (K, 6) rows by gathers: component i = a_{i+1} b_{i+2} − a_{i+2} b_{i+1}
_NEXT, _NEXT2 = np.array([1, 2, 0]), np.array([2, 0, 1])
_L1_A = np.r_[_NEXT + 3, _NEXT, _NEXT + 3]  # (w × P | v × P | w × H) of x1 = (v; w), p = (P; H)
_L1_B = np.r_[_NEXT2, _NEXT2, _NEXT2 + 3]
_L1_C = np.r_[_NEXT2 + 3, _NEXT2, _NEXT2 + 3]
_L1_D = np.r_[_NEXT, _NEXT, _NEXT + 3]
_L2_A = np.r_[_NEXT, _NEXT, _NEXT + 3]  # (f × κ | f × γ | m × κ) of x2 = (f; m), ε = (γ; κ)
_L2_B = np.r_[_NEXT2 + 3, _NEXT2, _NEXT2 + 3]
_L2_C = np.r_[_NEXT2, _NEXT2, _NEXT2 + 3]
_L2_D = np.r_[_NEXT + 3, _NEXT, _NEXT + 3]
_L1T_A = np.r_[_NEXT + 3, _NEXT, _NEXT + 3]  # (w × γ | v × κ | w × κ) of x̄1 = (v; w), ε = (γ; κ)
_L1T_B = np.r_[_NEXT2, _NEXT2 + 3, _NEXT2 + 3]
_L1T_C = np.r_[_NEXT2 + 3, _NEXT2, _NEXT2 + 3]
_L1T_D = np.r_[_NEXT, _NEXT + 3, _NEXT + 3]
_SUM_SECOND_THIRD = np.zeros((9, 6))  # (c1 | c2 | c3) (K, 9) -> (c1 ; c2 + c3) (K, 6)
_SUM_SECOND_THIRD[[0, 1, 2, 3, 4, 5, 6, 7, 8], [0, 1, 2, 3, 4, 5, 3, 4, 5]] = 1.0
_NEG_FIRST_TWO = np.zeros((9, 6))  # (c1 | c2 | c3) -> (−c1 − c2 ; −c3): L1ᵀ(x̄1) ε
_NEG_FIRST_TWO[[0, 1, 2, 3, 4, 5, 6, 7, 8], [0, 1, 2, 0, 1, 2, 3, 4, 5]] = -1.0
# Rodrigues: R (K, 9) row-major = c I + a skew(θ) + b θθᵀ, skew(θ) = θ @ _SKEW_ROWS
_SKEW_ROWS = np.zeros((3, 9))
_SKEW_ROWS[[2, 1, 2, 0, 1, 0], [1, 2, 3, 5, 6, 7]] = [-1.0, 1.0, 1.0, -1.0, -1.0, 1.0]
_TINY_ANGLE = 1e-150  # sin(t)/t and 2 sin²(t/2)/t² are exact to rounding down to here (no cancellation); 0 -> 1, ½
_ROW, _COL = np.repeat(np.arange(3), 3), np.tile(np.arange(3), 3)


def rotation_rows(theta: FloatArray) -> FloatArray:
    """exp(skew(θ)) (K, 3, 3) of rotation vectors θ (K, 3) by Rodrigues' formula written as
    (1 − b t²) I + a skew(θ) + b θθᵀ with a = sin t / t, b = (1 − cos t)/t² = 2 sin²(t/2)/t², t = |θ| (as
    :func:`~vfapipe.structure.rotations.exp_so3`; both forms are free of cancellation, so no series is needed
    for small t)."""
    angle = np.maximum(np.sqrt(np.einsum("ki,ki->k", theta, theta)), _TINY_ANGLE)
    a = np.sin(angle) / angle
    b = 2.0 * (np.sin(0.5 * angle) / angle) ** 2
    rows = (b[:, None] * theta)[:, _ROW] * theta[:, _COL] + (a[:, None] * theta) @ _SKEW_ROWS
    rows[:, ::4] += (1.0 - b * angle**2)[:, None]
    return rows.reshape(-1, 3, 3)


def quat_matrix(quat: FloatArray) -> FloatArray:
    """T0 (3, 3) of a (not necessarily unit) quaternion (4,), scalar first, normalised first (THEORY §3.1)."""
    z0, z1, z2, z3 = (quat / np.sqrt(quat @ quat)).tolist()
    return np.array([
        [z0 * z0 + z1 * z1 - z2 * z2 - z3 * z3, 2 * (z1 * z2 - z0 * z3), 2 * (z1 * z3 + z0 * z2)],
        [2 * (z1 * z2 + z0 * z3), z0 * z0 - z1 * z1 + z2 * z2 - z3 * z3, 2 * (z2 * z3 - z0 * z1)],
        [2 * (z1 * z3 - z0 * z2), 2 * (z2 * z3 + z0 * z1), z0 * z0 - z1 * z1 - z2 * z2 + z3 * z3],
    ])


@dataclass(frozen=True, eq=False)
class FusedRhs:
    """Precomputed matrices of the fused RHS of a free aircraft in still air (module docstring).

    ``q1_in`` (N, 12 Nn + 6 Ne + 3 Ns) = [φ1 | ψ1 at the nodes | φ̄1 at the elements | φ̄1·t, φ̄1·n, φ̄1·a at the
    strips];
    ``q2_in`` (N_el, 12 Ne) = [φ2 | ψ2]; ``q1_out`` (N, K_out) the projections of the load vector (module
    docstring); ``q2_out`` (N_el, 6 Ne) = Δs φ2. Strip coefficients are (Ns,) arrays; the pointer-jumping
    ancestors of the strain integration ``jumps`` (one (Nn,) index array per step).
    """

    n_nodes: int
    n_elements: int
    n_strips: int
    n_rigid: int
    omega_elastic: FloatArray
    q1_in: FloatArray
    q2_in: FloatArray
    q1_out: FloatArray
    q2_out: FloatArray
    strip_element: IntArray
    elem_child: IntArray
    frame_jump: FloatArray
    elem_length: FloatArray
    jumps: tuple[IntArray, ...]
    gravity: FloatArray
    size: int
    lag_start: int
    n_lag: int
    lag_weight: FloatArray  # (n_lag,) A_k β_k
    lag_decay: FloatArray  # (n_lag,) β_k
    direct_upwash: float  # 1 − Σ A_k
    inverse_semichord: FloatArray
    three_quarter_arm: FloatArray
    half_rho_c_cl_alpha: FloatArray
    half_rho_c_cl0: FloatArray
    half_rho_c_cl_delta: FloatArray
    half_rho_c_cd0: FloatArray
    couple0: FloatArray  # ½ρc² c_m0
    couple_delta: FloatArray  # ½ρc² c_mδ
    ac_arm: FloatArray  # (x_ea − x_ac) c
    noncirculatory: bool
    lift_nc: FloatArray  # πρb²
    couple_nc: FloatArray  # −½πρb³
    midchord_arm: FloatArray  # (x_ea − ½) c
    flap: IntArray
    mass_inverse: FloatArray | None

    @classmethod
    def from_system(cls, system: AeroelasticSystem) -> FusedRhs:
        structure, strips = system.structure, system.strips
        basis, topology = structure.basis, structure.topology
        n_strips = strips.n_strips
        phi = system.phi1_strip  # (N, Ns, 6)
        along = [np.einsum("isk,sk->is", phi[..., :3], strips.tangent),
                 np.einsum("isk,sk->is", phi[..., :3], strips.normal),
                 np.einsum("isk,sk->is", phi[..., 3:], strips.pitch_axis)]
        across = np.einsum("isk,sk->is", phi[..., 3:], np.cross(strips.tangent, strips.normal))
        ds6 = np.repeat(basis.element_length, 6)
        q1_out = np.concatenate(
            [-basis.velocity_mid * ds6, -basis.velocity, structure.momentum_translational,
             *(block * strips.span for block in (*along, across)), system.thrust_forces], axis=1)
        ancestor = np.zeros(topology.n_nodes, dtype=np.intp)
        ancestor[topology.elem_child] = topology.elem_parent
        jumps = []
        for _ in range(int(np.ceil(np.log2(max(int(topology.node_depth.max(initial=0)), 1))))):
            jumps.append(ancestor)
            ancestor = ancestor[ancestor]
        amplitude, beta = strips.lag_amplitude, strips.lag_decay
        half_rho_c = 0.5 * system.rho * strips.chord
        b = strips.semichord
        return cls(
            n_nodes=topology.n_nodes, n_elements=topology.n_elements, n_strips=n_strips, n_rigid=basis.n_rigid,
            omega_elastic=basis.omega[basis.n_rigid:].copy(),
            q1_in=np.ascontiguousarray(np.concatenate([basis.velocity, basis.momentum, basis.velocity_mid,
                                                        *along], axis=1)),
            q2_in=np.ascontiguousarray(np.concatenate([basis.force, basis.strain], axis=1)),
            q1_out=np.ascontiguousarray(q1_out),
            q2_out=np.ascontiguousarray(basis.force * ds6),
            strip_element=strips.element.astype(np.intp), elem_child=topology.elem_child,
            frame_jump=topology.frame_jump, elem_length=topology.elem_length, jumps=tuple(jumps),
            gravity=structure.gravity_vector.copy(), size=system.size, lag_start=system.lag.start,
            n_lag=strips.n_lag, lag_weight=amplitude * beta, lag_decay=beta.copy(),
            direct_upwash=float(1.0 - amplitude.sum()), inverse_semichord=1.0 / b,
            three_quarter_arm=strips.three_quarter_arm, half_rho_c_cl_alpha=half_rho_c * strips.cl_alpha,
            half_rho_c_cl0=half_rho_c * strips.cl0, half_rho_c_cl_delta=half_rho_c * strips.cl_delta,
            half_rho_c_cd0=half_rho_c * strips.cd0, couple0=half_rho_c * strips.chord * strips.cm0,
            couple_delta=half_rho_c * strips.chord * strips.cm_delta,
            ac_arm=(strips.elastic_axis - strips.aero_centre) * strips.chord,
            noncirculatory=bool(system.noncirculatory), lift_nc=np.pi * system.rho * b**2,
            couple_nc=-0.5 * np.pi * system.rho * b**3, midchord_arm=(strips.elastic_axis - 0.5) * strips.chord,
            flap=strips.flap.astype(np.intp), mass_inverse=system.q1_mass_inverse,
        )

    def gravity_local(self, kappa: FloatArray, T0: FloatArray) -> FloatArray:
        """T_nᵀ g (Nn, 3) from the element curvatures κ (Ne, 3) and the reference frame T0 (3, 3): the rotations
        F_n of the strain integration composed root-ward by pointer jumping (eqs. (7)–(8), THEORY §3.2)."""
        relative = np.empty((self.n_nodes, 3, 3))
        relative[0] = np.eye(3)
        relative[self.elem_child] = self.frame_jump @ rotation_rows(self.elem_length[:, None] * kappa)
        for ancestor in self.jumps:
            relative = relative[ancestor] @ relative
        return (T0.T @ self.gravity) @ relative

    def __call__(self, y: FloatArray, flaps: FloatArray, thrust: FloatArray, load_factor: float = 1.0
                 ) -> FloatArray:
        """dy/dt (size,) of the full state y (size,) with flaps (N_flap,) [rad], thrust (Nk,) [N]."""
        n_modes, n_el = self.q1_in.shape[0], self.q2_in.shape[0]
        q1, q2 = y[:n_modes], y[n_modes:n_modes + n_el]
        quat_start = n_modes + n_el
        nn6, ne6, ns = 6 * self.n_nodes, 6 * self.n_elements, self.n_strips
        x = q1 @ self.q1_in
        x1 = x[:nn6].reshape(-1, 6)
        momentum = x[nn6:2 * nn6].reshape(-1, 6)
        x1_mid = x[2 * nn6:2 * nn6 + ne6].reshape(-1, 6)
        v_t, v_n, omega_a = x[2 * nn6 + ne6:].reshape(3, ns)
        z = q2 @ self.q2_in
        x2 = z[:ne6].reshape(-1, 6)
        strain = z[ne6:].reshape(-1, 6)

        # structural quadratic terms (seed eq. (2)): L2(x2) ε on the elements, L1(x1) p at the nodes
        l2 = (x2[:, _L2_A] * strain[:, _L2_B] - x2[:, _L2_C] * strain[:, _L2_D]) @ _SUM_SECOND_THIRD
        l1 = (x1[:, _L1_A] * momentum[:, _L1_B] - x1[:, _L1_C] * momentum[:, _L1_D]) @ _SUM_SECOND_THIRD
        l1t = (x1_mid[:, _L1T_A] * strain[:, _L1T_B] - x1_mid[:, _L1T_C] * strain[:, _L1T_D]) @ _NEG_FIRST_TWO

        # gravity (eq. (5)) in the deformed node frames
        T0 = quat_matrix(y[quat_start:quat_start + 4])
        gravity = load_factor * self.gravity_local(strain[:, 3:], T0)

        # strip aerodynamics (THEORY §4.2–4.4) in the (t, n, a) components of each strip
        speed = float(x1[0, FORWARD_COMPONENT])
        lam = y[self.lag_start:self.lag_start + self.n_lag * ns].reshape(ns, self.n_lag)
        w = self.three_quarter_arm * omega_a - v_n
        reduced = speed * self.inverse_semichord
        w_eff = self.direct_upwash * w + reduced * (lam @ self.lag_weight)
        flaps = np.asarray(flaps, dtype=float).reshape(-1)
        if self.flap.size and self.flap.max() >= flaps.size:
            raise ValueError(f"strip flap index {self.flap.max()} but only {flaps.size} flap deflections")
        delta = np.append(flaps, 0.0)[self.flap]
        lift = self.half_rho_c_cl_alpha * w_eff + (self.half_rho_c_cl0 + self.half_rho_c_cl_delta * delta) * v_t
        drag = self.half_rho_c_cd0 * v_t
        force_t = -lift * v_n - drag * v_t
        force_n = lift * v_t - drag * v_n
        moment_a = (self.couple0 + self.couple_delta * delta) * (v_t * v_t + v_n * v_n)
        moment_c = self.ac_arm * force_n
        if self.noncirculatory:
            rate = v_t * omega_a
            lift_nc = self.lift_nc * rate
            force_n = force_n + lift_nc
            moment_a = moment_a + self.couple_nc * rate
            moment_c = moment_c + self.midchord_arm * lift_nc
        loads = np.concatenate([l2.reshape(-1), l1.reshape(-1), gravity.reshape(-1), force_t, force_n, moment_a,
                                moment_c, thrust])
        dq1 = self.q1_out @ loads
        dq1[self.n_rigid:] += self.omega_elastic * q2
        if self.mass_inverse is not None:
            dq1 = self.mass_inverse @ dq1

        out = np.empty(self.size)
        out[:n_modes] = dq1
        out[n_modes:quat_start] = self.q2_out @ l1t.reshape(-1) - self.omega_elastic * q1[self.n_rigid:]
        z0, z1, z2, z3 = y[quat_start:quat_start + 4].tolist()
        w1, w2, w3 = x1[0, 3:].tolist()
        out[quat_start:quat_start + 4] = (-0.5 * (w1 * z1 + w2 * z2 + w3 * z3),
                                          0.5 * (z0 * w1 + z2 * w3 - z3 * w2),
                                          0.5 * (z0 * w2 + z3 * w1 - z1 * w3),
                                          0.5 * (z0 * w3 + z1 * w2 - z2 * w1))
        out[quat_start + 4:quat_start + 7] = T0 @ x1[0, :3]
        out[self.lag_start:] = (w[:, None] - (reduced[:, None] * self.lag_decay) * lam).reshape(-1)
        return out
