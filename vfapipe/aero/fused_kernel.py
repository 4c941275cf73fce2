"""The fused free-flight right-hand side (:mod:`vfapipe.aero.fused`) as one compiled kernel (:mod:`vfapipe.jit`).

:class:`~vfapipe.aero.fused.FusedRhs` evaluates the plant's RHS as ~60 numpy operations on arrays of a few
thousand entries: at 120 modes most of its time is call overhead. :func:`fused_rhs` does the same arithmetic in
one call — the modal products (the nodal form: one pass over [φ1 | H_p] for x1 and x̂1, one for dq1 and dq2, and
q2 · ψ2; the dense form: four BLAS products), the nodal masses, midpoint rotations and resultants of the nodal form,
the pointwise quadratic terms, the Rodrigues rotations, the root-ward composition of the node frames (one pass over
the elements, parents first: the product the numpy path forms by pointer jumping) and the strip loads in loops — so
that the products, bound by reading their operands, dominate. The numpy path stays the reference
(``VFAPIPE_JIT=0`` selects it; tests/aero/test_fused_kernel.py, tests/aero/test_fused_nodal.py: equal to 1e-13 of
each block's scale).
"""

from __future__ import annotations

import numpy as np

from vfapipe.jit import ENABLED, kernel

__all__ = ["ENABLED", "fused_rhs"]


@kernel
def fused_rhs(y, flaps, thrust, load_factor, strip_flap, q1_in, q2_in, q1_out, q2_out, n_rigid, omega_elastic,
              elem_child, frame_jump, elem_length, element_order, gravity, size, lag_start, n_lag, lag_weight,
              lag_decay, inverse_semichord, three_quarter_arm, strip_coefficients, pair_i, pair_j, mass_inverse,
              has_mass_inverse, forward, strip_element, strip_parent, strip_tangent, strip_normal, direct, nodal,
              mass_blocks, end_rotations, elem_parent, strip_pitch_axis, strip_load_vectors, resultants,
              resultant_node_map, resultant_transfer, parent_element, gust, gust_lagged,
              gust_mode):  # pragma: no cover - compiled
    """dy/dt (size,) of :meth:`FusedRhs.__call__ <vfapipe.aero.fused.FusedRhs.__call__>` (same arguments as its
    attributes; ``flaps`` (N_flap,) the flap deflections, ``strip_flap`` (Ns,) the flap of each strip (−1 none),
    ``element_order`` (Ne,) the elements with
    every parent before its children (the node frames composed root-ward in one pass), ``pair_*`` (10,) the strip
    products, ``nodal`` the nodal form (``mass_blocks``, ``end_rotations``, ``elem_parent``, ``strip_pitch_axis``,
    ``strip_load_vectors``; placeholders in the dense form), ``resultants`` the force modes as resultants of the
    momenta (``resultant_node_map``, ``resultant_transfer``, ``parent_element``; ``q2_in`` = ψ2 alone); ``gust``, ``gust_lagged`` (Ns, 3) inertial,
    ``gust_mode`` 0 still air, 1 motion-lag route, 2 Küssner route, the terms of
    :meth:`FusedRhs.gust_terms <vfapipe.aero.fused.FusedRhs.gust_terms>`)."""
    n_modes = q1_in.shape[0]
    n_el = q2_in.shape[0]
    n_points = elem_child.shape[0] + 1  # the nodes; element rows padded to as many
    n_elements = elem_child.shape[0]
    ns = inverse_semichord.shape[0]
    q1 = y[:n_modes].copy()
    q2 = y[n_modes:n_modes + n_el].copy()
    quat_start = n_modes + n_el
    x2 = np.zeros((n_points, 6))
    eps = np.zeros((n_points, 6))
    if resultants:  # x1 and x̂1 = q̂ · φ1 (q̂ = −Ω q2) in one pass over q1_in; x2 = resultants of M_n x̂1
        q_hat = np.zeros(n_modes)
        for i in range(n_el):
            q_hat[n_rigid + i] = -omega_elastic[i] * q2[i]
        x, x_hat = _two_row_product(q1, q_hat, q1_in)
        z = np.dot(q2, q2_in)
        for p in range(n_points):
            for k in range(6):
                eps[p, k] = z[6 * p + k]
        for e in range(n_elements):  # the child node's share, then each element's resultant to its parent element
            c_ = elem_child[e]
            for i in range(6):
                acc = 0.0
                for j in range(6):
                    acc += resultant_node_map[e, i, j] * x_hat[6 * c_ + j]
                x2[e, i] = acc
        for k_ in range(n_elements):
            e = element_order[n_elements - 1 - k_]  # tips first
            pe = parent_element[e]
            if pe >= 0:
                for i in range(6):
                    acc = 0.0
                    for j in range(6):
                        acc += resultant_transfer[e, i, j] * x2[e, j]
                    x2[pe, i] += acc
    else:
        x = np.dot(q1, q1_in)
        z = np.dot(q2, q2_in)
        for p in range(n_points):
            for k in range(6):
                x2[p, k] = z[12 * p + k]
                eps[p, k] = z[12 * p + 6 + k]
    # per point: x1 = (v; w), h = (P; H), x̄1 at the element, x2 = (f; m), ε = (γ; κ) (element rows padded)
    x1 = np.empty((n_points, 6))
    h = np.empty((n_points, 6))
    xm = np.zeros((n_points, 6))
    for p in range(n_points):
        for k in range(6):
            if nodal:
                x1[p, k] = x[6 * p + k]
            else:
                x1[p, k] = x[18 * p + k]
                h[p, k] = x[18 * p + 6 + k]
                xm[p, k] = x[18 * p + 12 + k]
    if nodal:  # h = M_n x1, x̄1 = ½ (R_p x1_p + R_c x1_c)
        for p in range(n_points):
            for i in range(6):
                acc = 0.0
                for j in range(6):
                    acc += mass_blocks[p, i, j] * x1[p, j]
                h[p, i] = acc
        for e in range(n_elements):
            a_ = elem_parent[e]
            c_ = elem_child[e]
            for half in range(2):
                o = 3 * half
                for i in range(3):
                    xm[e, o + i] = (end_rotations[e, 0, i, 0] * x1[a_, o] + end_rotations[e, 0, i, 1] * x1[a_, o + 1]
                                    + end_rotations[e, 0, i, 2] * x1[a_, o + 2]
                                    + end_rotations[e, 1, i, 0] * x1[c_, o] + end_rotations[e, 1, i, 1] * x1[c_, o + 1]
                                    + end_rotations[e, 1, i, 2] * x1[c_, o + 2])
    # [L1(x1) h | L2(x2) ε | L1ᵀ(x̄1) ε] per point: (w × P; v × P + w × H), (f × κ; f × γ + m × κ),
    # (−w̄ × γ − v̄ × κ; −w̄ × κ)
    quadratic = np.empty((n_points, 18))
    for p in range(n_points):
        for i in range(3):
            i1 = (i + 1) % 3
            i2 = (i + 2) % 3
            v1, v2, w1, w2 = x1[p, i1], x1[p, i2], x1[p, 3 + i1], x1[p, 3 + i2]
            P1, P2, H1, H2 = h[p, i1], h[p, i2], h[p, 3 + i1], h[p, 3 + i2]
            f1, f2, m1, m2 = x2[p, i1], x2[p, i2], x2[p, 3 + i1], x2[p, 3 + i2]
            g1, g2, k1, k2 = eps[p, i1], eps[p, i2], eps[p, 3 + i1], eps[p, 3 + i2]
            vm1, vm2, wm1, wm2 = xm[p, i1], xm[p, i2], xm[p, 3 + i1], xm[p, 3 + i2]
            quadratic[p, i] = w1 * P2 - w2 * P1
            quadratic[p, 3 + i] = (v1 * P2 - v2 * P1) + (w1 * H2 - w2 * H1)
            quadratic[p, 6 + i] = f1 * k2 - f2 * k1
            quadratic[p, 9 + i] = (f1 * g2 - f2 * g1) + (m1 * k2 - m2 * k1)
            quadratic[p, 12 + i] = -(wm1 * g2 - wm2 * g1) - (vm1 * k2 - vm2 * k1)
            quadratic[p, 15 + i] = -(wm1 * k2 - wm2 * k1)
    # reference frame T0 from the (normalised) quaternion
    z0, z1, z2, z3 = y[quat_start], y[quat_start + 1], y[quat_start + 2], y[quat_start + 3]
    norm = np.sqrt(z0 * z0 + z1 * z1 + z2 * z2 + z3 * z3)
    u0, u1, u2, u3 = z0 / norm, z1 / norm, z2 / norm, z3 / norm
    T0 = np.empty((3, 3))
    T0[0, 0] = u0 * u0 + u1 * u1 - u2 * u2 - u3 * u3
    T0[0, 1] = 2 * (u1 * u2 - u0 * u3)
    T0[0, 2] = 2 * (u1 * u3 + u0 * u2)
    T0[1, 0] = 2 * (u1 * u2 + u0 * u3)
    T0[1, 1] = u0 * u0 - u1 * u1 + u2 * u2 - u3 * u3
    T0[1, 2] = 2 * (u2 * u3 - u0 * u1)
    T0[2, 0] = 2 * (u1 * u3 - u0 * u2)
    T0[2, 1] = 2 * (u2 * u3 + u0 * u1)
    T0[2, 2] = u0 * u0 - u1 * u1 - u2 * u2 + u3 * u3
    # node rotations F_n = F_p J_e exp(Δs κ_e), parents first (the product of the pointer jumping in one pass)
    relative = np.empty((n_points, 3, 3))
    for i in range(3):
        for j in range(3):
            relative[0, i, j] = 1.0 if i == j else 0.0
    rot = np.empty((3, 3))
    jump = np.empty((3, 3))
    for e in element_order:
        t0 = elem_length[e] * eps[e, 3]
        t1 = elem_length[e] * eps[e, 4]
        t2 = elem_length[e] * eps[e, 5]
        angle = max(np.sqrt(t0 * t0 + t1 * t1 + t2 * t2), 1e-150)
        a = np.sin(angle) / angle
        s = np.sin(0.5 * angle) / angle
        b = 2.0 * (s * s)
        c = 1.0 - b * (angle * angle)
        rot[0, 0] = c + b * t0 * t0
        rot[0, 1] = b * t0 * t1 - a * t2
        rot[0, 2] = b * t0 * t2 + a * t1
        rot[1, 0] = b * t1 * t0 + a * t2
        rot[1, 1] = c + b * t1 * t1
        rot[1, 2] = b * t1 * t2 - a * t0
        rot[2, 0] = b * t2 * t0 - a * t1
        rot[2, 1] = b * t2 * t1 + a * t0
        rot[2, 2] = c + b * t2 * t2
        for i in range(3):
            for j in range(3):
                jump[i, j] = (frame_jump[e, i, 0] * rot[0, j] + frame_jump[e, i, 1] * rot[1, j]
                              + frame_jump[e, i, 2] * rot[2, j])
        parent = elem_parent[e]
        node = elem_child[e]
        for i in range(3):
            for j in range(3):
                relative[node, i, j] = (relative[parent, i, 0] * jump[0, j] + relative[parent, i, 1] * jump[1, j]
                                        + relative[parent, i, 2] * jump[2, j])
    g0 = np.empty(3)
    for i in range(3):
        g0[i] = T0[0, i] * gravity[0] + T0[1, i] * gravity[1] + T0[2, i] * gravity[2]
    # strip aerodynamics: X = (v_t, v_n, ω_a, ℓ, δ v_t, δ v_n) (6, Ns)
    reduced = np.empty(ns)
    X = np.empty((6, ns))
    base = 18 * n_points
    for s_ in range(ns):
        reduced[s_] = x1[0, forward] * inverse_semichord[s_]
        if nodal:  # the strip at its element's midpoint: (v_t, v_n, ω_a) from x̄1
            e = strip_element[s_]
            X[0, s_] = xm[e, 0] * strip_tangent[s_, 0] + xm[e, 1] * strip_tangent[s_, 1] + xm[e, 2] * strip_tangent[s_, 2]
            X[1, s_] = xm[e, 0] * strip_normal[s_, 0] + xm[e, 1] * strip_normal[s_, 1] + xm[e, 2] * strip_normal[s_, 2]
            X[2, s_] = (xm[e, 3] * strip_pitch_axis[s_, 0] + xm[e, 4] * strip_pitch_axis[s_, 1]
                        + xm[e, 5] * strip_pitch_axis[s_, 2])
        else:
            X[0, s_] = x[base + s_]
            X[1, s_] = x[base + ns + s_]
            X[2, s_] = x[base + 2 * ns + s_]
        acc = 0.0
        for k in range(n_lag):
            acc += y[lag_start + s_ * n_lag + k] * lag_weight[k]
        X[3, s_] = reduced[s_] * acc
    if gust_mode > 0:  # gust: T_sᵀ g = exp(½Δs κ_e)ᵀ J_eᵀ F_pᵀ T0ᵀ g, u = v − g, Küssner shifts of ℓ and w
        shift = _gust_terms(T0, relative, eps, frame_jump, elem_length, strip_element, strip_parent, strip_tangent,
                            strip_normal, direct, gust, gust_lagged, gust_mode)
        for s_ in range(ns):
            X[0, s_] -= shift[0, s_]
            X[1, s_] -= shift[1, s_]
            X[3, s_] += shift[2, s_]
    else:
        shift = np.zeros((4, 1))  # unused in still air
    for s_ in range(ns):
        delta = flaps[strip_flap[s_]] if strip_flap[s_] >= 0 else 0.0
        X[4, s_] = delta * X[0, s_]
        X[5, s_] = delta * X[1, s_]
    n_thrust = thrust.shape[0]
    n_pairs = pair_i.shape[0]
    strip = np.zeros((4, ns))
    for k in range(4):
        for p in range(n_pairs):
            a_ = pair_i[p]
            b_ = pair_j[p]
            for s_ in range(ns):
                strip[k, s_] += strip_coefficients[k, p, s_] * (X[a_, s_] * X[b_, s_])
    if nodal:  # nodal loads −L1(x1) h + M_nᵀ (T_nᵀ g; 0) + ½ R_pᵀ L_e, ½ R_cᵀ L_e of the element loads
        loads = np.empty(6 * n_points + n_thrust)  # L_e = −Δs L2(x2) ε + span (f; m) of its strips
        for n in range(n_points):
            ga = load_factor * (g0[0] * relative[n, 0, 0] + g0[1] * relative[n, 1, 0] + g0[2] * relative[n, 2, 0])
            gb = load_factor * (g0[0] * relative[n, 0, 1] + g0[1] * relative[n, 1, 1] + g0[2] * relative[n, 2, 1])
            gc = load_factor * (g0[0] * relative[n, 0, 2] + g0[1] * relative[n, 1, 2] + g0[2] * relative[n, 2, 2])
            for j in range(6):
                loads[6 * n + j] = (mass_blocks[n, 0, j] * ga + mass_blocks[n, 1, j] * gb + mass_blocks[n, 2, j] * gc
                                    - quadratic[n, j])
        element = np.empty((n_elements, 6))
        for e in range(n_elements):
            for j in range(6):
                element[e, j] = -elem_length[e] * quadratic[e, 6 + j]
        for s_ in range(ns):
            e = strip_element[s_]
            for j in range(6):
                element[e, j] += (strip[0, s_] * strip_load_vectors[s_, 0, j]
                                  + strip[1, s_] * strip_load_vectors[s_, 1, j]
                                  + strip[2, s_] * strip_load_vectors[s_, 2, j]
                                  + strip[3, s_] * strip_load_vectors[s_, 3, j])
        for e in range(n_elements):
            for end in range(2):
                node = elem_parent[e] if end == 0 else elem_child[e]
                for half in range(2):
                    o = 3 * half
                    for j in range(3):
                        loads[6 * node + o + j] += (end_rotations[e, end, 0, j] * element[e, o]
                                                    + end_rotations[e, end, 1, j] * element[e, o + 1]
                                                    + end_rotations[e, end, 2, j] * element[e, o + 2])
        offset = 6 * n_points
    else:
        loads = np.empty(12 * n_points + 3 * n_points + 4 * ns + n_thrust)
        for p in range(n_points):
            for k in range(12):
                loads[12 * p + k] = quadratic[p, k]
        offset = 12 * n_points
        for n in range(n_points):
            for j in range(3):
                loads[offset + 3 * n + j] = load_factor * (g0[0] * relative[n, 0, j] + g0[1] * relative[n, 1, j]
                                                           + g0[2] * relative[n, 2, j])
        offset += 3 * n_points
        for k in range(4):
            for s_ in range(ns):
                loads[offset + k * ns + s_] = strip[k, s_]
        offset += 4 * ns
    for k in range(n_thrust):
        loads[offset + k] = thrust[k]
    if resultants:  # Δs φ2 · w = −Ω φ1 · a, a = Gᵀ (Δs w): the adjoint of the resultants, root first
        adjoint = np.empty((n_elements, 6))
        for e in range(n_elements):
            for k in range(6):
                adjoint[e, k] = elem_length[e] * quadratic[e, 12 + k]
        for e in element_order:
            pe = parent_element[e]
            if pe >= 0:
                for j in range(6):
                    acc = 0.0
                    for i in range(6):
                        acc += resultant_transfer[e, i, j] * adjoint[pe, i]
                    adjoint[e, j] += acc
        nodal_adjoint = np.zeros(loads.shape[0])
        for e in range(n_elements):
            c_ = elem_child[e]
            for j in range(6):
                acc = 0.0
                for i in range(6):
                    acc += resultant_node_map[e, i, j] * adjoint[e, i]
                nodal_adjoint[6 * c_ + j] += acc
        dq1, projected = _two_column_product(q1_out, loads, nodal_adjoint)
    else:
        dq1 = np.dot(q1_out, loads)
        projected = np.zeros(1)
    for i in range(n_el):
        dq1[n_rigid + i] += omega_elastic[i] * q2[i]
    if has_mass_inverse:
        dq1 = np.dot(mass_inverse, dq1)
    out = np.empty(size)
    out[:n_modes] = dq1
    if resultants:
        for i in range(n_el):
            out[n_modes + i] = -omega_elastic[i] * (projected[n_rigid + i] + q1[n_rigid + i])
    else:
        eps_terms = np.empty(6 * n_points)
        for p in range(n_points):
            for k in range(6):
                eps_terms[6 * p + k] = quadratic[p, 12 + k]
        dq2 = np.dot(q2_out, eps_terms)
        for i in range(n_el):
            out[n_modes + i] = dq2[i] - omega_elastic[i] * q1[n_rigid + i]
    w1, w2, w3 = x1[0, 3], x1[0, 4], x1[0, 5]
    out[quat_start] = -0.5 * (w1 * z1 + w2 * z2 + w3 * z3)
    out[quat_start + 1] = 0.5 * (z0 * w1 + z2 * w3 - z3 * w2)
    out[quat_start + 2] = 0.5 * (z0 * w2 + z3 * w1 - z1 * w3)
    out[quat_start + 3] = 0.5 * (z0 * w3 + z1 * w2 - z2 * w1)
    for i in range(3):
        out[quat_start + 4 + i] = T0[i, 0] * x1[0, 0] + T0[i, 1] * x1[0, 1] + T0[i, 2] * x1[0, 2]
    for s_ in range(ns):
        upwash = three_quarter_arm[s_] * X[2, s_] - X[1, s_]
        if gust_mode == 2:
            upwash -= shift[1, s_]
        for k in range(n_lag):
            index = lag_start + s_ * n_lag + k
            out[index] = upwash - reduced[s_] * lag_decay[k] * y[index]
    return out


@kernel
def _gust_terms(T0, relative, eps, frame_jump, elem_length, strip_element, strip_parent, strip_tangent, strip_normal,
                direct, gust, gust_lagged, gust_mode):  # pragma: no cover - compiled
    """G (4, Ns) of :meth:`FusedRhs.gust_terms <vfapipe.aero.fused.FusedRhs.gust_terms>` from the composed node
    rotations ``relative`` (Nn, 3, 3) and the strains ``eps`` (P, 6) (curvatures in columns 3:6)."""
    ns = strip_element.shape[0]
    shift = np.zeros((4, ns))
    g0 = np.empty(3)
    gp = np.empty(3)
    gj = np.empty(3)
    local = np.empty(3)
    for s_ in range(ns):
        e = strip_element[s_]
        p = strip_parent[s_]
        t0 = 0.5 * elem_length[e] * eps[e, 3]
        t1 = 0.5 * elem_length[e] * eps[e, 4]
        t2 = 0.5 * elem_length[e] * eps[e, 5]
        angle = max(np.sqrt(t0 * t0 + t1 * t1 + t2 * t2), 1e-150)
        a = np.sin(angle) / angle
        h = np.sin(0.5 * angle) / angle
        b = 2.0 * (h * h)
        c = 1.0 - b * (angle * angle)
        for which in range(2):
            if which == 1 and gust_mode != 2:
                break
            source = gust if which == 0 else gust_lagged
            for i in range(3):
                g0[i] = T0[0, i] * source[s_, 0] + T0[1, i] * source[s_, 1] + T0[2, i] * source[s_, 2]
            for j in range(3):
                gp[j] = relative[p, 0, j] * g0[0] + relative[p, 1, j] * g0[1] + relative[p, 2, j] * g0[2]
            for j in range(3):
                gj[j] = frame_jump[e, 0, j] * gp[0] + frame_jump[e, 1, j] * gp[1] + frame_jump[e, 2, j] * gp[2]
            dot = t0 * gj[0] + t1 * gj[1] + t2 * gj[2]  # exp(skew θ)ᵀ v = c v − a θ × v + b θ (θ·v)
            local[0] = c * gj[0] - a * (t1 * gj[2] - t2 * gj[1]) + b * t0 * dot
            local[1] = c * gj[1] - a * (t2 * gj[0] - t0 * gj[2]) + b * t1 * dot
            local[2] = c * gj[2] - a * (t0 * gj[1] - t1 * gj[0]) + b * t2 * dot
            along_t = strip_tangent[s_, 0] * local[0] + strip_tangent[s_, 1] * local[1] + strip_tangent[s_, 2] * local[2]
            along_n = strip_normal[s_, 0] * local[0] + strip_normal[s_, 1] * local[1] + strip_normal[s_, 2] * local[2]
            if which == 0:
                shift[0, s_] = along_t
                shift[1, s_] = along_n
            else:
                shift[2, s_] = along_n - direct * shift[1, s_]
    return shift


@kernel
def _two_row_product(a, b, matrix):  # pragma: no cover - compiled
    """(a · matrix, b · matrix) (K,) each of a, b (N,) and matrix (N, K) in one pass over the matrix (rows four at a
    time: the matrix is read once, the products are bound by that read)."""
    n, k = matrix.shape
    out_a = np.zeros(k)
    out_b = np.zeros(k)
    n4 = n - n % 4
    for i in range(0, n4, 4):
        a0, a1, a2, a3 = a[i], a[i + 1], a[i + 2], a[i + 3]
        b0, b1, b2, b3 = b[i], b[i + 1], b[i + 2], b[i + 3]
        r0, r1, r2, r3 = matrix[i], matrix[i + 1], matrix[i + 2], matrix[i + 3]
        for j in range(k):
            v0, v1, v2, v3 = r0[j], r1[j], r2[j], r3[j]
            out_a[j] += a0 * v0 + a1 * v1 + a2 * v2 + a3 * v3
            out_b[j] += b0 * v0 + b1 * v1 + b2 * v2 + b3 * v3
    for i in range(n4, n):
        r0 = matrix[i]
        for j in range(k):
            out_a[j] += a[i] * r0[j]
            out_b[j] += b[i] * r0[j]
    return out_a, out_b


@kernel
def _two_column_product(matrix, a, b):  # pragma: no cover - compiled
    """(matrix · a, matrix · b) (N,) each of matrix (N, K) and a, b (K,) in one pass over the matrix (rows four at a
    time)."""
    n, k = matrix.shape
    out_a = np.empty(n)
    out_b = np.empty(n)
    n4 = n - n % 4
    for i in range(0, n4, 4):
        r0, r1, r2, r3 = matrix[i], matrix[i + 1], matrix[i + 2], matrix[i + 3]
        s0 = s1 = s2 = s3 = t0 = t1 = t2 = t3 = 0.0
        for j in range(k):
            u = a[j]
            v = b[j]
            s0 += r0[j] * u
            s1 += r1[j] * u
            s2 += r2[j] * u
            s3 += r3[j] * u
            t0 += r0[j] * v
            t1 += r1[j] * v
            t2 += r2[j] * v
            t3 += r3[j] * v
        out_a[i], out_a[i + 1], out_a[i + 2], out_a[i + 3] = s0, s1, s2, s3
        out_b[i], out_b[i + 1], out_b[i + 2], out_b[i + 3] = t0, t1, t2, t3
    for i in range(n4, n):
        s0 = 0.0
        t0 = 0.0
        for j in range(k):
            s0 += matrix[i, j] * a[j]
            t0 += matrix[i, j] * b[j]
        out_a[i] = s0
        out_b[i] = t0
    return out_a, out_b
