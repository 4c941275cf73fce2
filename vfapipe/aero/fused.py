"""The full-order right-hand side of a free aircraft in still air as a few fused matrix products (THEORY §3, §4, §5;
seed eqs. (2), (4), (5), (9), (10)).

:meth:`AeroelasticSystem.rhs <vfapipe.aero.model.AeroelasticSystem.rhs>` evaluates the same equations term by term
(:func:`~vfapipe.structure.couplings.nonlinear_terms`, :func:`~vfapipe.structure.kinematics.integrate_shape`,
:func:`~vfapipe.aero.strips.aero_state_derivative_and_loads`), each with its own modal projections. Every modal
quantity the RHS needs is linear in q1 or q2, and every generalised force is a modal projection of nodal or
strip loads. With a lumped mass the momentum is nodal, h_n = M_n x1_n (ψ1 = M_n φ1 node by node), the element
midpoint velocity is the average of its end nodes' rotated into the element frame, x̄1_e = ½ (R_p x1_p + R_c x1_c),
each strip sits at its element's midpoint, and the force modes are the equilibrium resultants of the modal momenta
outboard of each element (φ2 = −Ω · resultants of ψ1, THEORY §2.3), so that q1 and q2 enter through nodal vectors of
the one operand φ1 (nodal form, P = Nn points, q̂ = −Ω q2):

    (x1, x̂1) = (q1, q̂) · [φ1 | H_p]                    one pass over (N, 6 Nn + Nk)
    h_n = M_n x1_n,  x̄1_e = ½ (R_p x1_p + R_c x1_c),  (v_t, v_n, ω_a)_s = (t·v̄, n·v̄, a·ω̄) of the strip's element
    x2_e = A_e M_c x̂1_c + Σ_{e' leaving c} B_e' x2_e'     tips first (c the child node of e)
    ε = q2 · ψ2                                        one product (N_el,) × (N_el, 6 P)
    (dq1, d̂) = [φ1 | H_p] · ((nodal loads; thrusts), (a; 0))   one pass
    dq1 += Ω q2,   dq2 = −Ω (d̂ + q1),   a = the adjoint of the resultants of Δs L1ᵀ(x̄1) ε (root first)

with the nodal load −L1(x1) h + M_nᵀ (T_nᵀ g; 0) plus the shares ½ R_pᵀ L_e, ½ R_cᵀ L_e of the element loads
L_e = −Δs L2(x2) ε + span (f_t t + f_n n; m_a a + m_⊥ t × n) of its strips (the transpose of the midpoint map),
all built from elementwise operations on (points, 6) arrays (in numpy the resultants are one matrix G, x2 = G x̂1,
:func:`resultant_matrix`). The blocks M_n, R_p, R_c, A, B are derived at setup from the basis (least squares per node
and element, :func:`nodal_mass_blocks`, :func:`midpoint_rotations`, :func:`resultant_maps`) and each identity is used
only where it reproduces ψ1, φ̄1, φ2 of every mode to round-off; otherwise the products it replaces are kept (force
modes off equilibrium: z = q2 · [φ2 | ψ2], dq2 = −Ω q1 + Δs φ2 · L1ᵀ(x̄1) ε; a consistent mass or strips off the
midpoints: the dense form, which multiplies all modal quantities out):

    x = q1 · [φ1 | ψ1 | φ̄1 | φ̄1·t | φ̄1·n | φ̄1·a]        one product (N,) × (N, 18 P + 3 Ns)
    z = q2 · [φ2 | ψ2]                                 one product (N_el,) × (N_el, 12 P)
    dq1 = Ω q2 + [−φ1 | −Δs φ̄1 | ψ1,trans | span φ̄1·t | span φ̄1·n | span φ̄1·a | span φ̄1·(t×n) | H_p] · loads
    dq2 = −Ω q1 + Δs φ2 · L1ᵀ(x̄1) ε

with the load vector (L1(x1) p, L2(x2) ε, T_nᵀ g, the strip load coefficients, the thrusts). The forms give the
same results to round-off (tests/aero/test_fused_nodal.py); the nodal one reads a fifth of the dense operand bytes. The
strip loads are exact in both: the circulatory and non-circulatory forces lie in the (t, n) plane of the strip and
the moments along a and t × n (:func:`~vfapipe.aero.strips.strip_loads`), so their projections on φ̄1 are those of
their coefficients on the projected mode shapes. The node frames enter only through gravity, T_nᵀ g = F_nᵀ (T0ᵀ g),
so only the rotations of the strain integration are composed (pointer jumping as
:func:`~vfapipe.structure.kinematics.integrate_shape`, positions are not needed). The result equals the term-by-term
RHS to rounding (tests/aero/test_fused_rhs.py); clamped wings and static point loads keep the term-by-term path.

A gust (docs/theory_gusts.md) enters through four numbers per strip, :meth:`FusedRhs.gust_terms`: the inertial gust
g is rotated into the deformed strip frame, T_sᵀ g = exp(½Δs κ_e)ᵀ J_eᵀ F_pᵀ T0ᵀ g (the element-midpoint frame from
the parent node's rotation F_p of the same pointer jumping), and its components g_t, g_n are subtracted from v_t, v_n
(u = v − g). On the Küssner route the circulatory upwash w_eff = (1 − Σ A)(w − g_n) + ℓ + ĝ_n is that of the products
with ℓ shifted by ĝ_n − (1 − Σ A) g_n, and the motion lag is driven by w − g_n.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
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
# all three at once on the point rows W = [x1 | p | x̄1 | x2 | ε] (P, 30) (nodes and elements side by side):
# W[:, A] W[:, B] − W[:, C] W[:, D] (P, 27) @ _COMBINE (27, 18) = [L1(x1) p | L2(x2) ε | L1ᵀ(x̄1) ε]
_X1, _P, _X1_MID, _X2, _EPS = 0, 6, 12, 18, 24
_A = np.r_[_L1_A + _X1, _L2_A + _X2, _L1T_A + _X1_MID]
_B = np.r_[_L1_B + _P, _L2_B + _EPS, _L1T_B + _EPS]
_C = np.r_[_L1_C + _X1, _L2_C + _X2, _L1T_C + _X1_MID]
_D = np.r_[_L1_D + _P, _L2_D + _EPS, _L1T_D + _EPS]
_COMBINE = np.zeros((27, 18))
_COMBINE[:9, :6], _COMBINE[9:18, 6:12], _COMBINE[18:, 12:] = _SUM_SECOND_THIRD, _SUM_SECOND_THIRD, _NEG_FIRST_TWO
# strip loads as quadratic forms of X = (v_t, v_n, ω_a, ℓ, δ v_t, δ v_n) (6, Ns), ℓ = (V∞/b) Σ A_k β_k λ_k:
# the ten products X_i X_j below (strips.strip_loads expanded; δ enters through δ v_t, δ v_n)
_VT, _VN, _OM, _ELL, _DVT, _DVN = range(6)
_PAIRS = ((_VT, _VT), (_VT, _VN), (_VN, _VN), (_VT, _OM), (_VN, _OM), (_VT, _ELL), (_VN, _ELL), (_DVT, _VT),
          (_DVT, _VN), (_DVN, _VN))
_PAIR_I, _PAIR_J = (np.array(side) for side in zip(*_PAIRS, strict=True))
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


def strip_load_coefficients(system: AeroelasticSystem) -> FloatArray:
    """C (4, 10, Ns): the strip loads (f·t, f·n, m·a, m·(t × n)) per unit span as Σ_p C_p X_i X_j over the products
    (i, j) of _PAIRS of X = (v_t, v_n, ω_a, ℓ, δ v_t, δ v_n), ℓ = (V∞/b) Σ_k A_k β_k λ_k (Ns,).

    :func:`~vfapipe.aero.strips.strip_loads` expanded: with L = ½ρc c_lα w_eff + ½ρc (c_l0 + c_lδ δ) v_t, w_eff =
    (1 − Σ A_k)(d_3/4 ω_a − v_n) + ℓ, D = ½ρc c_d0 v_t: f·t = −L v_n − D v_t, f·n = L v_t − D v_n + πρb² v_t ω_a,
    m·a = ½ρc² (c_m0 + c_mδ δ)(v_t² + v_n²) − ½πρb³ v_t ω_a, m·(t × n) = (x_ea − x_ac) c (L v_t − D v_n)
    + (x_ea − ½) c πρb² v_t ω_a (the non-circulatory terms only with ``system.noncirculatory``, their lift only
    with ``system.noncirculatory_lift``).
    """
    strips, rho = system.strips, system.rho
    half_rho_c = 0.5 * rho * strips.chord
    lift_w = half_rho_c * strips.cl_alpha  # L = lift_w w_eff + (lift_0 + lift_delta δ) v_t
    direct = 1.0 - strips.lag_amplitude.sum()
    lift_0, lift_delta, drag = half_rho_c * strips.cl0, half_rho_c * strips.cl_delta, half_rho_c * strips.cd0
    couple_0, couple_delta = half_rho_c * strips.chord * strips.cm0, half_rho_c * strips.chord * strips.cm_delta
    nc = 1.0 if system.noncirculatory else 0.0
    lift_nc = (nc if system.noncirculatory_lift else 0.0) * np.pi * rho * strips.semichord**2
    couple_nc = -0.5 * nc * np.pi * rho * strips.semichord**3
    ac_arm = (strips.elastic_axis - strips.aero_centre) * strips.chord
    midchord_arm = (strips.elastic_axis - 0.5) * strips.chord
    arm = strips.three_quarter_arm
    C = np.zeros((4, len(_PAIRS), strips.n_strips))
    index = {pair: p for p, pair in enumerate(_PAIRS)}
    tangential = {(_VT, _VT): -drag, (_VT, _VN): -lift_0, (_VN, _VN): lift_w * direct,
                  (_VN, _OM): -lift_w * direct * arm, (_VN, _ELL): -lift_w, (_DVT, _VN): -lift_delta}
    normal_circ = {(_VT, _VT): lift_0, (_VT, _VN): -lift_w * direct - drag, (_VT, _OM): lift_w * direct * arm,
                   (_VT, _ELL): lift_w, (_DVT, _VT): lift_delta}
    pitch = {(_VT, _VT): couple_0, (_VN, _VN): couple_0, (_VT, _OM): couple_nc, (_DVT, _VT): couple_delta,
             (_DVN, _VN): couple_delta}
    for k, terms in enumerate((tangential, normal_circ, pitch)):  # setup only
        for pair, value in terms.items():
            C[k, index[pair]] += value
    C[3] = ac_arm * C[1]
    C[1, index[(_VT, _OM)]] += lift_nc
    C[3, index[(_VT, _OM)]] += midchord_arm * lift_nc
    return C


NODAL_IDENTITY_TOL = 1e-14
"""Largest residual of a nodal identity over the scale of what it reproduces (max |ψ1 − M_n φ1| / max |ψ1| over all
modes and nodes, likewise φ̄1 and φ2) for which it is used: the flying wing and the tests' free wing give ≤ 3e-16
(the blocks are those of the FE model to a few ulp, tests/aero/test_fused_nodal.py)."""


def least_squares_blocks(a: FloatArray, b: FloatArray) -> FloatArray:
    """X (K, m, n) minimising |a_k X_k − b_k| for stacks a (K, r, m), b (K, r, n): the pseudo-inverse solution
    refined once with the residual in extended precision (the SVD solve alone leaves errors ~100 ulp of X, which the
    nodal blocks would carry into every RHS; refined, X is the exact block to a few ulp)."""
    inverse = np.linalg.pinv(a, rcond=1e-13)
    x = inverse @ b
    residual = b.astype(np.longdouble) - a.astype(np.longdouble) @ x.astype(np.longdouble)
    return x + inverse @ residual.astype(np.float64)


def nodal_mass_blocks(velocity: FloatArray, momentum: FloatArray) -> FloatArray | None:
    """M_n (Nn, 6, 6) with ψ1_n = M_n φ1_n for every mode, from φ1, ψ1 (N, Nn, 6) (node frames) by least squares
    per node, or None where the residual exceeds :data:`NODAL_IDENTITY_TOL` of max |ψ1| (a consistent mass couples
    the nodes). By linearity the identity then holds for any q1 (h = M_n x1 to round-off)."""
    phi, psi = velocity.transpose(1, 0, 2), momentum.transpose(1, 0, 2)  # (Nn, N, 6)
    blocks_t = least_squares_blocks(phi, psi)  # M_nᵀ (Nn, 6, 6)
    scale = np.abs(psi).max(initial=0.0)
    if scale == 0.0 or np.abs(phi @ blocks_t - psi).max() > NODAL_IDENTITY_TOL * scale:
        return None
    return np.ascontiguousarray(blocks_t.transpose(0, 2, 1))


def midpoint_rotations(velocity: FloatArray, velocity_mid: FloatArray, parent: IntArray, child: IntArray,
                       frame_jump: FloatArray) -> FloatArray | None:
    """(½ R_p, ½ R_c) (Ne, 2, 3, 3) with φ̄1_e = ½ (R_p φ1_p + R_c φ1_c) (translational and rotational parts alike)
    for every mode: the midpoint average rotated into the element frame, R_p = C_eᵀ C_p (``frame_jump``ᵀ) and
    R_c = C_eᵀ C_c fitted by least squares to φ̄1 − ½ R_p φ1_p from φ1 (N, Nn, 6), φ̄1 (N, Ne, 6); None where the
    residual exceeds :data:`NODAL_IDENTITY_TOL` of max |φ̄1|."""
    def stacked(vectors: FloatArray) -> FloatArray:  # (N, K, 6) -> (K, 2 N, 3): translations over rotations
        return np.concatenate([vectors[..., :3], vectors[..., 3:]], axis=0).transpose(1, 0, 2)

    parent_half = 0.5 * frame_jump.transpose(0, 2, 1)  # ½ R_p (Ne, 3, 3)
    rest = stacked(velocity_mid) - stacked(velocity[:, parent]) @ parent_half.transpose(0, 2, 1)
    ends = stacked(velocity[:, child])
    child_half_t = least_squares_blocks(ends, rest)  # ½ R_cᵀ (Ne, 3, 3)
    scale = np.abs(velocity_mid).max(initial=0.0)
    if scale == 0.0 or np.abs(ends @ child_half_t - rest).max() > NODAL_IDENTITY_TOL * scale:
        return None
    return np.ascontiguousarray(np.stack([parent_half, child_half_t.transpose(0, 2, 1)], axis=1))


def resultant_maps(velocity: FloatArray, force: FloatArray, omega_elastic: FloatArray, parent: IntArray,
                   child: IntArray) -> tuple[FloatArray, FloatArray, IntArray] | None:
    """(A, B, parent element) with φ̂2_e = A_e φ1_c + Σ_{e' leaving c} B_e' φ̂2_e' for every elastic mode.

    φ̂2 = φ2 / (−ω) (Ne, 6) is the resultant at the midpoint of element e of the modal momenta outboard of it (the
    equilibrium force modes, THEORY §2.3), c the child node of e: A (Ne, 6, 6) carries the child node's velocity to
    the resultant of its momentum at the element (the transfer times M_c), B (Ne, 6, 6) an element's resultant to its
    parent element (zero where there is none), parent element (Ne,) (−1 at the root). From φ1 (N_el, Nn, 6) and φ2
    (N_el, Ne, 6) of the elastic modes, ω (N_el,), by least squares per element; None where the residual exceeds
    :data:`NODAL_IDENTITY_TOL` of max |φ̂2| (or without elastic modes).
    """
    n_elastic, n_elements = force.shape[0], force.shape[1]
    if n_elastic == 0:
        return None
    ending = np.full(velocity.shape[1], -1, dtype=np.intp)
    ending[child] = np.arange(n_elements)
    parent_element = ending[parent]  # (Ne,) the element ending at each element's parent node, −1 at the root
    hat = force / (-omega_elastic[:, None, None])
    order = np.argsort(parent_element, kind="stable")
    counts = np.bincount(parent_element[parent_element >= 0], minlength=n_elements)
    slot = np.zeros(n_elements, dtype=np.intp)  # rank of each element among its parent element's children
    sorted_parents = parent_element[order]
    starts = np.searchsorted(sorted_parents, sorted_parents)
    slot[order] = np.arange(n_elements) - starts
    width = 6 + 6 * int(counts.max(initial=0))
    inputs = np.zeros((n_elements, n_elastic, width))
    inputs[:, :, :6] = velocity[:, child].transpose(1, 0, 2)
    inner = np.flatnonzero(parent_element >= 0)
    for k in range(6):  # setup only: each child element's resultant in its slot of the parent element's inputs
        inputs[parent_element[inner], :, 6 + 6 * slot[inner] + k] = hat[:, inner, k].T
    outputs = hat.transpose(1, 0, 2)
    maps_t = least_squares_blocks(inputs, outputs)  # (Ne, width, 6)
    scale = np.abs(hat).max(initial=0.0)
    if scale == 0.0 or np.abs(inputs @ maps_t - outputs).max() > NODAL_IDENTITY_TOL * scale:
        return None
    node_map = np.ascontiguousarray(maps_t[:, :6].transpose(0, 2, 1))
    transfer = np.zeros((n_elements, 6, 6))
    rows = 6 + 6 * slot[inner]
    for k in range(6):  # setup only
        transfer[inner, :, k] = maps_t[parent_element[inner], rows + k, :]
    return node_map, transfer, parent_element


def resultant_matrix(node_map: FloatArray, transfer: FloatArray, parent_element: IntArray, child: IntArray,
                     order: IntArray, n_nodes: int) -> FloatArray:
    """G (6 Ne, 6 Nn): the element resultants x̂2 = G x̂1 of the nodal vectors x̂1 by the recursion of
    :func:`resultant_maps` (tips first), as one matrix (the numpy path)."""
    n_elements = node_map.shape[0]
    G = np.zeros((n_elements, 6, n_nodes, 6))
    G[np.arange(n_elements), :, child, :] = node_map
    G = G.reshape(n_elements, 6, 6 * n_nodes)
    for e in order[::-1]:  # setup only
        if parent_element[e] >= 0:
            G[parent_element[e]] += transfer[e] @ G[e]
    return G.reshape(6 * n_elements, 6 * n_nodes)


def strips_at_midpoints(system: AeroelasticSystem) -> bool:
    """Whether the strip mode shapes are those of their elements' midpoints, φ1_s = φ̄1_e(s) (the strip
    velocities and loads then follow from x̄1 and the element loads)."""
    basis = system.structure.basis
    mid = basis.velocity_mid.reshape(basis.n_modes, -1, 6)[:, system.strips.element]
    return bool(np.array_equal(system.phi1_strip, mid))


@functools.cache
def _compiled_kernel() -> Callable[..., FloatArray] | None:
    """:func:`~vfapipe.aero.fused_kernel.fused_rhs`, or None when numba is disabled or missing (imported on first
    use: numba loads only when a fused RHS is evaluated)."""
    from vfapipe.aero import fused_kernel

    return fused_kernel.fused_rhs if fused_kernel.ENABLED else None


@dataclass(frozen=True, eq=False)
class FusedRhs:
    """Precomputed matrices of the fused RHS of a free aircraft in still air (module docstring).

    Nodal form (``mass_blocks`` not None, the default where its identities hold, :meth:`from_system`):
    ``q1_in`` (N, 6 Nn + Nk) = [φ1 at the nodes | H_p], and ``q1_out`` is the same array (dq1 = q1_in · loads);
    ``mass_blocks`` (Nn, 6, 6) the nodal mass M_n in the node frames (h = M_n x1); ``end_rotations`` (Ne, 2, 3, 3)
    = (½ R_p, ½ R_c) (x̄1 = ½ (R_p x1_p + R_c x1_c) for (v; ω) alike); ``strip_load_vectors`` (Ns, 4, 6) = span
    (t; 0), (n; 0), (0; a), (0; t × n) of each strip. With the force modes as resultants (``resultant_matrix``
    not None): ``resultant_node_map`` A M (Ne, 6, 6), ``resultant_transfer`` B (Ne, 6, 6), ``parent_element`` (Ne,)
    of :func:`resultant_maps`, ``resultant_matrix`` G (6 Ne, 6 Nn), ``q2_in`` (N_el, 6 P) = ψ2 per element and
    ``q2_out`` empty.
    Dense form (``mass_blocks`` None): ``q1_in`` (N, 18 P + 3 Ns) = [φ1 | ψ1 at the nodes | φ̄1 at the elements,
    per point | φ̄1·t, φ̄1·n, φ̄1·a at the strips], ``q1_out`` (N, 15 P + 4 Ns + Nk) the projections of the load
    vector (module docstring).
    Otherwise: ``q2_in`` (N_el, 12 P) = [φ2 | ψ2] per element; ``q2_out`` (N_el, 6 P) = Δs φ2. The nodal and element
    blocks are interleaved point by point (P = Nn points, element rows padded with one zero row) so that the three
    quadratic terms come from one gather on (P, 30) rows. Strip loads: :attr:`strip_coefficients` of the products
    of _PAIRS; the pointer-jumping ancestors of the strain integration ``jumps`` (one (Nn,) index array per step).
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
    inverse_semichord: FloatArray  # (Ns,) 1/b
    three_quarter_arm: FloatArray  # (Ns,) d_3/4
    strip_coefficients: FloatArray  # (4, 10, Ns): (f_t, f_n, m_a, m_(t×n)) per product of _PAIRS
    flap: IntArray
    mass_inverse: FloatArray | None
    strip_element: IntArray  # (Ns,) element of each strip (gust terms)
    strip_parent: IntArray  # (Ns,) parent node of that element
    strip_tangent: FloatArray  # (Ns, 3) t, local element frame
    strip_normal: FloatArray  # (Ns, 3) n
    direct: float  # 1 − Σ A_k, the unlagged share of the motion upwash
    elem_parent: IntArray  # (Ne,) parent node of each element
    element_order: IntArray  # (Ne,) the elements, each after the element of its parent node
    mass_blocks: FloatArray | None = None  # (Nn, 6, 6) M_n: the nodal form (None: dense)
    end_rotations: FloatArray | None = None  # (Ne, 2, 3, 3) (½ R_p, ½ R_c) of the midpoints (nodal form)
    resultant_node_map: FloatArray | None = None  # (Ne, 6, 6) A of resultant_maps (resultant form)
    resultant_transfer: FloatArray | None = None  # (Ne, 6, 6) B (resultant form)
    parent_element: IntArray | None = None  # (Ne,) (resultant form)
    resultant_matrix: FloatArray | None = None  # (6 Ne, 6 Nn) G (resultant form, numpy path)
    strip_pitch_axis: FloatArray | None = None  # (Ns, 3) a (nodal form)
    strip_load_vectors: FloatArray | None = None  # (Ns, 4, 6) (nodal form)

    @property
    def nodal(self) -> bool:
        """Whether the nodal form is used (class docstring)."""
        return self.mass_blocks is not None

    @classmethod
    def from_system(cls, system: AeroelasticSystem, nodal: bool = True, resultants: bool = True) -> FusedRhs:
        """The fused RHS of ``system``: the nodal form where the momentum modes are nodal (lumped mass,
        :func:`nodal_mass_blocks`), the midpoints averages of their end nodes (:func:`midpoint_rotations`) and the
        strips at their elements' midpoints (:func:`strips_at_midpoints`) and ``nodal``, with the force modes as
        resultants of the momenta where they are (:func:`resultant_maps`) and ``resultants``; else the dense form
        (all of them the same results to round-off)."""
        structure, strips = system.structure, system.strips
        basis, topology = structure.basis, structure.topology
        n_modes, n_nodes, n_elements = basis.n_modes, topology.n_nodes, topology.n_elements
        phi = system.phi1_strip  # (N, Ns, 6)
        along = [np.einsum("isk,sk->is", phi[..., :3], strips.tangent),
                 np.einsum("isk,sk->is", phi[..., :3], strips.normal),
                 np.einsum("isk,sk->is", phi[..., 3:], strips.pitch_axis)]
        across = np.einsum("isk,sk->is", phi[..., 3:], np.cross(strips.tangent, strips.normal))
        ds = basis.element_length[:, None]

        def per_point(*blocks: FloatArray) -> FloatArray:
            """(rows, points ≤ Nn, 6) blocks -> (rows, Nn · 6 · len(blocks)), point-major, zero-padded to Nn."""
            stacked = np.zeros((blocks[0].shape[0], n_nodes, 6 * len(blocks)))
            for k, block in enumerate(blocks):  # setup only
                stacked[:, : block.shape[1], 6 * k: 6 * k + 6] = block
            return stacked.reshape(blocks[0].shape[0], n_nodes * 6 * len(blocks))

        velocity = basis.velocity.reshape(n_modes, n_nodes, 6)
        velocity_mid = basis.velocity_mid.reshape(n_modes, n_elements, 6)
        force = basis.force.reshape(basis.n_elastic, n_elements, 6)
        strain = basis.strain.reshape(basis.n_elastic, n_elements, 6)
        momentum = basis.momentum.reshape(n_modes, n_nodes, 6)
        mass_blocks = end_rotations = None
        if nodal and strips_at_midpoints(system):
            mass_blocks = nodal_mass_blocks(velocity, momentum)
            end_rotations = midpoint_rotations(velocity, velocity_mid, topology.elem_parent, topology.elem_child,
                                               topology.frame_jump)
        nodal_form: dict = {}
        q2_in, q2_out = per_point(force, strain), per_point(force * ds)
        if mass_blocks is not None and end_rotations is not None:
            q1_in = np.ascontiguousarray(np.concatenate([basis.velocity, system.thrust_forces], axis=1))
            q1_out = q1_in
            vectors = np.zeros((strips.n_strips, 4, 6))
            vectors[:, 0, :3], vectors[:, 1, :3] = strips.tangent, strips.normal
            vectors[:, 2, 3:], vectors[:, 3, 3:] = strips.pitch_axis, np.cross(strips.tangent, strips.normal)
            maps = resultant_maps(velocity[basis.n_rigid:], force, basis.omega[basis.n_rigid:], topology.elem_parent,
                                  topology.elem_child) if resultants else None
            if maps is not None:
                order = np.concatenate([np.zeros(0, dtype=np.intp), *topology.levels]).astype(np.intp)
                nodal_form.update(resultant_node_map=maps[0], resultant_transfer=maps[1], parent_element=maps[2],
                                  resultant_matrix=resultant_matrix(*maps, topology.elem_child, order, n_nodes))
                q2_in, q2_out = per_point(strain), np.zeros((basis.n_elastic, 0))
            nodal_form.update(mass_blocks=mass_blocks, end_rotations=end_rotations,
                              strip_pitch_axis=np.ascontiguousarray(strips.pitch_axis),
                              strip_load_vectors=vectors * strips.span[:, None, None])
        else:
            q1_in = np.ascontiguousarray(np.concatenate([per_point(velocity, momentum, velocity_mid), *along],
                                                        axis=1))
            q1_out = np.ascontiguousarray(np.concatenate(
                [per_point(-velocity, -velocity_mid * ds), structure.momentum_translational,
                 *(block * strips.span for block in (*along, across)), system.thrust_forces], axis=1))
        ancestor = np.zeros(n_nodes, dtype=np.intp)
        ancestor[topology.elem_child] = topology.elem_parent
        jumps = []
        for _ in range(int(np.ceil(np.log2(max(int(topology.node_depth.max(initial=0)), 1))))):
            jumps.append(ancestor)
            ancestor = ancestor[ancestor]
        amplitude, beta = strips.lag_amplitude, strips.lag_decay
        return cls(
            n_nodes=n_nodes, n_elements=n_elements, n_strips=strips.n_strips, n_rigid=basis.n_rigid,
            omega_elastic=basis.omega[basis.n_rigid:].copy(), q1_in=q1_in,
            q2_in=q2_in, q1_out=q1_out, q2_out=q2_out,
            elem_child=topology.elem_child, frame_jump=topology.frame_jump, elem_length=topology.elem_length,
            jumps=tuple(jumps), gravity=structure.gravity_vector.copy(), size=system.size,
            lag_start=system.lag.start, n_lag=strips.n_lag, lag_weight=amplitude * beta, lag_decay=beta.copy(),
            inverse_semichord=1.0 / strips.semichord, three_quarter_arm=strips.three_quarter_arm,
            strip_coefficients=strip_load_coefficients(system), flap=strips.flap.astype(np.intp),
            mass_inverse=system.q1_mass_inverse,
            strip_element=strips.element.astype(np.intp), strip_parent=topology.elem_parent[strips.element].astype(np.intp),
            strip_tangent=np.ascontiguousarray(strips.tangent), strip_normal=np.ascontiguousarray(strips.normal),
            direct=float(1.0 - strips.lag_amplitude.sum()), elem_parent=topology.elem_parent.astype(np.intp),
            element_order=np.concatenate([np.zeros(0, dtype=np.intp), *topology.levels]).astype(np.intp),
            **nodal_form,
        )

    def gravity_local(self, kappa: FloatArray, T0: FloatArray) -> FloatArray:
        """T_nᵀ g (Nn, 3) from the element curvatures κ (Ne, 3) and the reference frame T0 (3, 3): the rotations
        F_n of the strain integration composed root-ward by pointer jumping (eqs. (7)–(8), THEORY §3.2)."""
        return (T0.T @ self.gravity) @ self.node_rotations(kappa)

    def node_rotations(self, kappa: FloatArray) -> FloatArray:
        """F_n (Nn, 3, 3), T_n = T0 F_n, from the element curvatures κ (Ne, 3) by pointer jumping."""
        relative = np.empty((self.n_nodes, 3, 3))
        relative[0] = np.eye(3)
        relative[self.elem_child] = self.frame_jump @ rotation_rows(self.elem_length[:, None] * kappa)
        for ancestor in self.jumps:
            relative = relative[ancestor] @ relative
        return relative

    def gust_terms(self, kappa: FloatArray, T0: FloatArray, gust: FloatArray | None,
                   gust_lagged: FloatArray | None) -> FloatArray:
        """G (4, Ns) = (g_t, g_n, ℓ shift, upwash shift) of the inertial gust ``gust`` (Ns, 3) and its
        Küssner-lagged part ``gust_lagged`` (Ns, 3) or None (motion-lag route) (module docstring): g_t, g_n the
        components of T_sᵀ g along t, n; on the Küssner route the ℓ shift ĝ_n − (1 − Σ A) g_n and the motion-lag
        upwash shift −g_n (zero otherwise). κ (Ne, 3), T0 (3, 3)."""
        relative = self.node_rotations(kappa)
        element = self.strip_element
        midpoint = relative[self.strip_parent] @ self.frame_jump[element] @ rotation_rows(
            0.5 * self.elem_length[element, None] * kappa[element])  # T0ᵀ T_s (Ns, 3, 3)

        def along(vectors: FloatArray) -> tuple[FloatArray, FloatArray]:
            local = np.einsum("sji,sj->si", midpoint, vectors @ T0)  # T_sᵀ v (Ns, 3)
            return (np.einsum("sk,sk->s", self.strip_tangent, local),
                    np.einsum("sk,sk->s", self.strip_normal, local))

        G = np.zeros((4, self.n_strips))
        if gust is not None:
            G[0], G[1] = along(gust)
        if gust_lagged is not None:
            G[2] = along(gust_lagged)[1] - self.direct * G[1]
            G[3] = -G[1]
        return G

    def __call__(self, y: FloatArray, flaps: FloatArray, thrust: FloatArray, load_factor: float = 1.0,
                 gust: FloatArray | None = None, gust_lagged: FloatArray | None = None) -> FloatArray:
        """dy/dt (size,) of the full state y (size,) with flaps (N_flap,) [rad], thrust (Nk,) [N], the inertial
        gust (Ns, 3) or (3,) [m/s] and its Küssner-lagged part (None: still air / motion-lag route): the compiled
        kernel (:mod:`vfapipe.aero.fused_kernel`) when numba is enabled (:data:`vfapipe.jit.ENABLED`), else
        :meth:`numpy_rhs`."""
        kernel = _compiled_kernel()
        if kernel is None:
            return self.numpy_rhs(y, flaps, thrust, load_factor, gust, gust_lagged)
        flaps = self._checked_flaps(flaps)
        mode = 0 if gust is None and gust_lagged is None else (1 if gust_lagged is None else 2)
        return kernel(np.ascontiguousarray(y, dtype=float), flaps, np.ascontiguousarray(thrust, dtype=float).reshape(-1),
                      float(load_factor), *self._kernel_arguments, self._strip_vectors(gust),
                      self._strip_vectors(gust_lagged), mode)

    def _checked_flaps(self, flaps: FloatArray) -> FloatArray:
        """flaps (N_flap,) as a float array, with a ValueError when a strip's flap index is out of range."""
        flaps = np.asarray(flaps, dtype=float).reshape(-1)
        if self._largest_flap >= flaps.size:
            raise ValueError(f"strip flap index {self._largest_flap} but only {flaps.size} flap deflections")
        return flaps

    @functools.cached_property
    def _largest_flap(self) -> int:
        return int(self.flap.max()) if self.flap.size else -1

    @functools.cached_property
    def _still_air(self) -> FloatArray:
        still_air = np.zeros((self.n_strips, 3))
        still_air.flags.writeable = False
        return still_air

    def _strip_vectors(self, vectors: FloatArray | None) -> FloatArray:
        """(Ns, 3) C-contiguous float array of per-strip or common (3,) vectors (zeros for None; the input itself when
        it already is one)."""
        if vectors is None:
            return self._still_air
        if (isinstance(vectors, np.ndarray) and vectors.shape == (self.n_strips, 3) and vectors.dtype == np.float64
                and vectors.flags.c_contiguous):
            return vectors
        return np.ascontiguousarray(np.broadcast_to(np.asarray(vectors, dtype=float), (self.n_strips, 3)))

    def bound(self, flaps: FloatArray, thrust: FloatArray, load_factor: float = 1.0
              ) -> Callable[[FloatArray], FloatArray]:
        """y (size,) -> :meth:`__call__` (y, flaps, thrust, load_factor) with the inputs prepared once (the plant
        over one ZOH interval): the compiled kernel called directly, without the per-call conversions."""
        kernel = _compiled_kernel()
        if kernel is None:
            return lambda y: self.numpy_rhs(y, flaps, thrust, load_factor)
        inputs = (self._checked_flaps(flaps).copy(), np.ascontiguousarray(thrust, dtype=float).reshape(-1),
                  float(load_factor), *self._kernel_arguments, self._still_air, self._still_air, 0)
        return lambda y: kernel(np.ascontiguousarray(y, dtype=float), *inputs)

    @functools.cached_property
    def _kernel_arguments(self) -> tuple:
        """The constant arguments of :func:`~vfapipe.aero.fused_kernel.fused_rhs` after the inputs."""
        mass_inverse = np.eye(1) if self.mass_inverse is None else np.ascontiguousarray(self.mass_inverse)
        if self.nodal:
            nodal = (True, self.mass_blocks, self.end_rotations, self.strip_pitch_axis,
                     np.ascontiguousarray(self.strip_load_vectors))
        else:  # placeholders of the same types
            nodal = (False, np.zeros((1, 6, 6)), np.zeros((1, 2, 3, 3)), np.zeros((1, 3)), np.zeros((1, 4, 6)))
        if self.resultant_matrix is not None:
            resultants = (True, self.resultant_node_map, self.resultant_transfer, self.parent_element)
        else:  # placeholders of the same types
            resultants = (False, np.zeros((1, 6, 6)), np.zeros((1, 6, 6)), np.zeros(1, dtype=np.intp))
        return (self.flap, self.q1_in, self.q2_in, self.q1_out, self.q2_out, self.n_rigid, self.omega_elastic,
                self.elem_child.astype(np.intp), np.ascontiguousarray(self.frame_jump), self.elem_length,
                self.element_order, self.gravity, self.size, self.lag_start, self.n_lag, self.lag_weight,
                self.lag_decay, self.inverse_semichord, self.three_quarter_arm,
                np.ascontiguousarray(self.strip_coefficients), _PAIR_I.astype(np.intp), _PAIR_J.astype(np.intp),
                mass_inverse, self.mass_inverse is not None, FORWARD_COMPONENT, self.strip_element, self.strip_parent,
                self.strip_tangent, self.strip_normal, self.direct, *nodal[:3], self.elem_parent, *nodal[3:],
                *resultants)

    def numpy_rhs(self, y: FloatArray, flaps: FloatArray, thrust: FloatArray, load_factor: float = 1.0,
                  gust: FloatArray | None = None, gust_lagged: FloatArray | None = None) -> FloatArray:
        """:meth:`__call__` in numpy (the reference of the compiled kernel, used with ``VFAPIPE_JIT=0``)."""
        n_modes, n_el = self.q1_in.shape[0], self.q2_in.shape[0]
        q1, q2 = y[:n_modes], y[n_modes:n_modes + n_el]
        quat_start = n_modes + n_el
        n_points, ns, nodal = self.n_nodes, self.n_strips, self.mass_blocks is not None
        x = q1 @ self.q1_in
        rows = np.zeros((n_points, 30))  # W = [x1 | p | x̄1 | x2 | ε] per point
        resultants = self.resultant_matrix is not None
        if resultants:  # x2 = G x̂1, x̂1 = q̂ · φ1, q̂ = −Ω q2 (the force modes as resultants of the momenta)
            q_hat = np.zeros(n_modes)
            q_hat[self.n_rigid:] = -self.omega_elastic * q2
            rows[: self.n_elements, _X2:_X2 + 6] = (self.resultant_matrix @ (q_hat @ self.q1_in)[:6 * n_points]
                                                    ).reshape(-1, 6)
            rows[:, _EPS:_EPS + 6] = (q2 @ self.q2_in).reshape(n_points, 6)
        else:
            rows[:, 18:] = (q2 @ self.q2_in).reshape(n_points, 12)
        if nodal:  # h = M_n x1, x̄1 = ½ (R_p x1_p + R_c x1_c)
            x1 = x[:6 * n_points].reshape(n_points, 6)
            rows[:, _X1:_X1 + 6] = x1
            rows[:, _P:_P + 6] = np.einsum("nij,nj->ni", self.mass_blocks, x1)
            rows[:, _X1_MID:_X1_MID + 6] = 0.0
            ends = np.stack([x1[self.elem_parent], x1[self.elem_child]], axis=1).reshape(-1, 2, 2, 3)
            rows[: self.n_elements, _X1_MID:_X1_MID + 6] = np.einsum("epij,epkj->eki", self.end_rotations,
                                                                     ends).reshape(-1, 6)
        else:
            rows[:, :18] = x[:18 * n_points].reshape(n_points, 18)

        # structural quadratic terms (seed eq. (2)): [L1(x1) p | L2(x2) ε | L1ᵀ(x̄1) ε] per point
        quadratic = (rows[:, _A] * rows[:, _B] - rows[:, _C] * rows[:, _D]) @ _COMBINE

        # gravity (eq. (5)) in the deformed node frames
        T0 = quat_matrix(y[quat_start:quat_start + 4])
        gravity = load_factor * self.gravity_local(rows[: self.n_elements, _EPS + 3:_EPS + 6], T0)

        # strip aerodynamics (THEORY §4.2–4.4): quadratic forms of X = (v_t, v_n, ω_a, ℓ, δ v_t, δ v_n)
        flaps = np.asarray(flaps, dtype=float).reshape(-1)
        if self.flap.size and self.flap.max() >= flaps.size:
            raise ValueError(f"strip flap index {self.flap.max()} but only {flaps.size} flap deflections")
        reduced = rows[0, _X1 + FORWARD_COMPONENT] * self.inverse_semichord  # V∞ / b (Ns,)
        lam = y[self.lag_start:self.lag_start + self.n_lag * ns].reshape(ns, self.n_lag)
        X = np.empty((6, ns))
        if nodal:  # the strips at their elements' midpoints: (v_t, v_n, ω_a) from x̄1
            mid = rows[self.strip_element, _X1_MID:_X1_MID + 6]
            X[_VT] = np.einsum("sk,sk->s", mid[:, :3], self.strip_tangent)
            X[_VN] = np.einsum("sk,sk->s", mid[:, :3], self.strip_normal)
            X[_OM] = np.einsum("sk,sk->s", mid[:, 3:], self.strip_pitch_axis)
        else:
            X[:3] = x[18 * n_points:].reshape(3, ns)
        X[_ELL] = reduced * (lam @ self.lag_weight)
        shift = None
        if gust is not None or gust_lagged is not None:  # u = v − g; Küssner: ℓ and the motion upwash shifted
            shift = self.gust_terms(rows[: self.n_elements, _EPS + 3:_EPS + 6], T0, None if gust is None else
                                    self._strip_vectors(gust),
                                    None if gust_lagged is None else self._strip_vectors(gust_lagged))
            X[:2] -= shift[:2]
            X[_ELL] += shift[2]
        X[_DVT:] = np.append(flaps, 0.0)[self.flap] * X[:2]
        strip = np.einsum("kps,ps->ks", self.strip_coefficients, X[_PAIR_I] * X[_PAIR_J])

        if nodal:  # nodal loads: −L1(x1) h + M_nᵀ (T_nᵀ g; 0) + the element loads L_e = −Δs L2(x2) ε + span (f; m)
            # of its strips, shared by the end nodes as ½ R_pᵀ L_e, ½ R_cᵀ L_e (the transpose of x̄1)
            element = -self.elem_length[:, None] * quadratic[: self.n_elements, 6:12]
            np.add.at(element, self.strip_element, np.einsum("ks,skj->sj", strip, self.strip_load_vectors))
            shared = np.einsum("epji,ekj->epki", self.end_rotations, element.reshape(-1, 2, 3)).reshape(-1, 2, 6)
            nodal_loads = np.einsum("nij,ni->nj", self.mass_blocks[:, :3], gravity) - quadratic[:, :6]
            nodal_loads[self.elem_child] += shared[:, 1]
            np.add.at(nodal_loads, self.elem_parent, shared[:, 0])
            loads = np.concatenate([nodal_loads.reshape(-1), thrust])
        else:
            loads = np.concatenate([quadratic[:, :12].reshape(-1), gravity.reshape(-1), strip.reshape(-1), thrust])
        dq1 = self.q1_out @ loads
        dq1[self.n_rigid:] += self.omega_elastic * q2
        if self.mass_inverse is not None:
            dq1 = self.mass_inverse @ dq1

        out = np.empty(self.size)
        out[:n_modes] = dq1
        if resultants:  # Δs φ2 · w = −Ω φ1 · Gᵀ (Δs w)
            adjoint = (self.elem_length[:, None] * quadratic[: self.n_elements, 12:]).reshape(-1) @ self.resultant_matrix
            projected = self.q1_in[self.n_rigid:, :6 * n_points] @ adjoint
            out[n_modes:quat_start] = -self.omega_elastic * projected - self.omega_elastic * q1[self.n_rigid:]
        else:
            out[n_modes:quat_start] = (self.q2_out @ quadratic[:, 12:].reshape(-1)
                                       - self.omega_elastic * q1[self.n_rigid:])
        z0, z1, z2, z3 = y[quat_start:quat_start + 4].tolist()
        w1, w2, w3 = rows[0, _X1 + 3:_X1 + 6].tolist()
        out[quat_start:quat_start + 4] = (-0.5 * (w1 * z1 + w2 * z2 + w3 * z3),
                                          0.5 * (z0 * w1 + z2 * w3 - z3 * w2),
                                          0.5 * (z0 * w2 + z3 * w1 - z1 * w3),
                                          0.5 * (z0 * w3 + z1 * w2 - z2 * w1))
        out[quat_start + 4:quat_start + 7] = T0 @ rows[0, _X1:_X1 + 3]
        upwash = self.three_quarter_arm * X[_OM] - X[_VN]  # w (Ns,), eq. (9b)
        if shift is not None:
            upwash += shift[3]
        out[self.lag_start:] = (upwash[:, None] - (reduced[:, None] * self.lag_decay) * lam).reshape(-1)
        return out
