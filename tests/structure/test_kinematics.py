"""Tests of vfapipe.structure.kinematics: strain integration on beam trees (eqs. (7)-(8), THEORY §3.2) and
reference-node kinematics (eq. (4), THEORY §3.1).

Independent references: closed-form circles of constant curvature, undeformed coordinates, a slow per-element
loop that integrates T' = T skew(kappa), r' = T (e1 + gamma) with scipy's 4x4 matrix exponential, the
linearised (small-strain) kinematics, and ODE integration of eq. (4).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from vfapipe.structure.kinematics import (
    TreeTopology,
    element_midpoint_frames,
    element_point_frames,
    integrate_shape,
    reference_node_quat_rates,
    reference_node_rates,
    relative_shape,
    tree_topology,
)
from vfapipe.structure.rotations import exp_so3, matrix_to_quat, quat_normalise, quat_to_matrix, skew

RNG_SEED = 7031
E1, E2, E3 = np.eye(3)


# ------------------------------------------------------------------------------------------------------------
# tree builders (THEORY §1.2 frame construction, written independently of the mesh module)


def _element_frame(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """c1 along the element, c2 = i3 x c1 normalised (i2 x c1 for vertical elements), c3 = c1 x c2."""
    c1 = (end - start) / np.linalg.norm(end - start)
    c2 = np.cross(E3, c1)
    if np.linalg.norm(c2) < 1e-12:
        c2 = np.cross(E2, c1)
    c2 /= np.linalg.norm(c2)
    return np.column_stack([c1, c2, np.cross(c1, c2)])


def _tree_arrays(X: np.ndarray, edges: list[tuple[int, int]]) -> dict[str, np.ndarray]:
    parent = np.array([p for p, _ in edges])
    child = np.array([c for _, c in edges])
    length = np.linalg.norm(X[child] - X[parent], axis=1)
    elem_frame = np.array([_element_frame(X[p], X[c]) for p, c in edges])
    node_frame = np.repeat(np.eye(3)[None], len(X), axis=0)
    node_frame[child] = elem_frame
    return {
        "elem_parent": parent,
        "elem_child": child,
        "elem_length": length,
        "elem_frame": elem_frame,
        "node_frame": node_frame,
    }


def _build(X: np.ndarray, edges: list[tuple[int, int]]) -> TreeTopology:
    return tree_topology(**_tree_arrays(X, edges))


def _straight_beam(length: float, n_elements: int, stations: np.ndarray | None = None):
    s = np.linspace(0.0, length, n_elements + 1) if stations is None else stations
    X = s[:, None] * E1
    return X, [(n, n + 1) for n in range(n_elements)]


def _kinked_beam(n_straight: int = 10, n_kinked: int = 5):
    """THEORY §11 item 7b geometry: 10 m along x, then 5 m at 30 deg up in the x-z plane."""
    s1 = np.linspace(0.0, 10.0, n_straight + 1)
    kink = np.array([10.0, 0.0, 0.0])
    direction = np.array([np.cos(np.pi / 6), 0.0, np.sin(np.pi / 6)])
    s2 = np.linspace(0.0, 5.0, n_kinked + 1)[1:]
    X = np.vstack([s1[:, None] * E1, kink + s2[:, None] * direction])
    return X, [(n, n + 1) for n in range(n_straight + n_kinked)]


def _flying_wing_tree(order: str = "bfs"):
    """Small flying-wing-like tree (THEORY §1.2): centre node 0, each wing 4 straight elements to a kink at
    |x| = 4 then 2 elements at 10 deg dihedral (tips up), a fin hanging down at node 0 and at each kink.
    Returns X and the edges in breadth-first ('bfs') or depth-first ('dfs') parents-first order."""
    dihedral = np.deg2rad(10.0)
    points = [np.zeros(3)]
    children: dict[int, list[int]] = {0: []}

    def add(parent: int, position: np.ndarray) -> int:
        points.append(position)
        index = len(points) - 1
        children[parent].append(index)
        children[index] = []
        return index

    for side in (1.0, -1.0):
        node = 0
        for k in range(1, 5):
            node = add(node, np.array([side * k, 0.0, 0.0]))
        kink = node
        add(kink, points[kink] + np.array([0.0, 0.0, -0.9]))
        for k in range(1, 3):
            node = add(node, points[kink] + k * np.array([side * np.cos(dihedral), 0.0, np.sin(dihedral)]))
    add(0, np.array([0.0, 0.0, -0.9]))

    edges: list[tuple[int, int]] = []
    if order == "bfs":
        queue = [0]
        while queue:
            node = queue.pop(0)
            for c in children[node]:
                edges.append((node, c))
                queue.append(c)
    else:
        stack = [0]
        while stack:
            node = stack.pop()
            for c in reversed(children[node]):
                edges.append((node, c))
                stack.append(c)
    return np.array(points), edges


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    return exp_so3(rng.normal(size=3))


def _reference_shape(arrays: dict[str, np.ndarray], strain: np.ndarray, T0: np.ndarray, r0: np.ndarray):
    """Slow reference: plain per-element loop; each element map is the exact solution of T' = T skew(kappa),
    r' = T (e1 + gamma) over Delta s, i.e. expm(Delta s [[skew(kappa), e1 + gamma], [0, 0]]) (4x4)."""
    n_nodes = len(arrays["node_frame"])
    frames = np.zeros((n_nodes, 3, 3))
    positions = np.zeros((n_nodes, 3))
    frames[0], positions[0] = T0, r0
    for e, (p, c) in enumerate(zip(arrays["elem_parent"], arrays["elem_child"], strict=True)):
        start = frames[p] @ arrays["node_frame"][p].T @ arrays["elem_frame"][e]
        twist = np.zeros((4, 4))
        twist[:3, :3] = skew(strain[e, 3:])
        twist[:3, 3] = E1 + strain[e, :3]
        transfer = expm(arrays["elem_length"][e] * twist)
        frames[c] = start @ transfer[:3, :3]
        positions[c] = positions[p] + start @ transfer[:3, 3]
    return frames, positions


def _linearised_shape(arrays: dict[str, np.ndarray], strain: np.ndarray):
    """First-order kinematics (T0 = I, r0 = 0): rotation vectors add, theta_n = theta_p + ds C_e kappa_e;
    u_n = u_p + ds theta_p x c1 + ds C_e gamma_e + ds^2/2 (C_e kappa_e) x c1; F_n = (I + skew(theta_n)) C_n."""
    n_nodes = len(arrays["node_frame"])
    theta = np.zeros((n_nodes, 3))
    displacement = np.zeros((n_nodes, 3))
    undeformed = np.zeros((n_nodes, 3))
    for e, (p, c) in enumerate(zip(arrays["elem_parent"], arrays["elem_child"], strict=True)):
        ds, C = arrays["elem_length"][e], arrays["elem_frame"][e]
        kappa_inertial = C @ strain[e, 3:]
        theta[c] = theta[p] + ds * kappa_inertial
        displacement[c] = (
            displacement[p]
            + ds * np.cross(theta[p], C[:, 0])
            + ds * C @ strain[e, :3]
            + 0.5 * ds**2 * np.cross(kappa_inertial, C[:, 0])
        )
        undeformed[c] = undeformed[p] + ds * C[:, 0]
    frames = (np.eye(3) + skew(theta)) @ arrays["node_frame"]
    return frames, undeformed + displacement


# ------------------------------------------------------------------------------------------------------------
# constant curvature: circles (exact for piecewise-constant strain)


def _circle(s: np.ndarray, kappa2: float):
    """T' = T skew((0, kappa2, 0)) from T = I: T(s) = R_y(kappa2 s), tangent R_y e1 = (cos, 0, -sin), so the
    beam curls towards -z: r(s) = (sin(k s)/k, 0, -(1 - cos(k s))/k)."""
    angle = kappa2 * s
    positions = np.stack([np.sin(angle) / kappa2, np.zeros_like(s), -(1.0 - np.cos(angle)) / kappa2], axis=1)
    frames = exp_so3(angle[:, None] * E2)
    return frames, positions


@pytest.mark.parametrize("uniform", [True, False])
def test_full_circle_closes(uniform: bool) -> None:
    """kappa2 = 2 pi / L on a straight 20-element cantilever: the tip returns to the root with the root frame
    (THEORY §3.2: pure tip moment 2 pi EI / L)."""
    length, n_elements = 10.0, 20
    rng = np.random.default_rng(RNG_SEED)
    stations = (
        None
        if uniform
        else np.concatenate([[0.0], np.sort(rng.uniform(0, length, n_elements - 1)), [length]])
    )
    X, edges = _straight_beam(length, n_elements, stations)
    topology = _build(X, edges)
    strain = np.zeros((n_elements, 6))
    strain[:, 4] = 2 * np.pi / length
    frames, positions = relative_shape(topology, strain)
    np.testing.assert_allclose(positions[-1], 0.0, atol=1e-12)
    np.testing.assert_allclose(frames[-1], np.eye(3), atol=1e-12)
    # every node lies on the analytical circle
    circle_frames, circle_positions = _circle(X[:, 0], 2 * np.pi / length)
    np.testing.assert_allclose(positions, circle_positions, atol=1e-12)
    np.testing.assert_allclose(frames, circle_frames, atol=1e-12)


def test_half_circle_tip_position_and_reference_node_pose() -> None:
    """kappa2 = pi / L: the tip sits at (0, 0, -2L/pi) (curling towards -z, see _circle), frame R_y(pi);
    with a general reference pose, T_n = T0 F_n and r_n = r0 + T0 g_n (eq. (8), THEORY [U2])."""
    length, n_elements = 10.0, 20
    X, edges = _straight_beam(length, n_elements)
    topology = _build(X, edges)
    strain = np.zeros((n_elements, 6))
    strain[:, 4] = np.pi / length
    F, g = relative_shape(topology, strain)
    np.testing.assert_allclose(g[-1], [0.0, 0.0, -2 * length / np.pi], atol=1e-12)
    np.testing.assert_allclose(F[-1], np.diag([-1.0, 1.0, -1.0]), atol=1e-12)

    rng = np.random.default_rng(RNG_SEED + 1)
    T0, r0 = _random_rotation(rng), rng.normal(size=3)
    frames, positions = integrate_shape(topology, strain, T0, r0)
    np.testing.assert_allclose(frames, T0 @ F, atol=1e-14)
    np.testing.assert_allclose(positions, r0 + g @ T0.T, atol=1e-13)
    np.testing.assert_allclose(positions[-1], r0 + T0 @ [0.0, 0.0, -2 * length / np.pi], atol=1e-12)


def test_twist_and_bending_about_other_axes() -> None:
    """kappa3 = pi / L curls the beam towards +y: tip at (0, 2L/pi, 0); pure twist kappa1 keeps the axis straight
    and rotates the section: tip frame R_x(kappa1 L)."""
    length, n_elements = 10.0, 20
    topology = _build(*_straight_beam(length, n_elements))
    strain = np.zeros((n_elements, 6))
    strain[:, 5] = np.pi / length
    _, g = relative_shape(topology, strain)
    np.testing.assert_allclose(g[-1], [0.0, 2 * length / np.pi, 0.0], atol=1e-12)
    strain = np.zeros((n_elements, 6))
    strain[:, 3] = 0.3
    F, g = relative_shape(topology, strain)
    np.testing.assert_allclose(g[-1], [length, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(F[-1], exp_so3(0.3 * length * E1), atol=1e-12)


# ------------------------------------------------------------------------------------------------------------
# force strains


def test_axial_strain_stretches_lengths() -> None:
    gamma1 = 0.037
    # straight and kinked trees, zero curvature: positions scale by (1 + gamma1)
    for X, edges in (_straight_beam(10.0, 20), _kinked_beam()):
        topology = _build(X, edges)
        strain = np.zeros((topology.n_elements, 6))
        strain[:, 0] = gamma1
        F, g = relative_shape(topology, strain)
        np.testing.assert_allclose(g, (1 + gamma1) * (X - X[0]), atol=1e-12)
        element_vectors = g[topology.elem_child] - g[topology.elem_parent]
        np.testing.assert_allclose(
            np.linalg.norm(element_vectors, axis=1), (1 + gamma1) * topology.elem_length, rtol=1e-14
        )
    # with curvature: the stretched circle, radius (1 + gamma1)/kappa (r' = T (1 + gamma1) e1, T unchanged)
    X, edges = _straight_beam(10.0, 20)
    topology = _build(X, edges)
    strain = np.zeros((20, 6))
    strain[:, 0], strain[:, 4] = gamma1, 0.4
    _, g = relative_shape(topology, strain)
    np.testing.assert_allclose(g, (1 + gamma1) * _circle(X[:, 0], 0.4)[1], atol=1e-12)


def test_shear_strain_offsets_the_axis() -> None:
    """r' = T (e1 + gamma): constant shear gamma2, gamma3 on a straight beam gives tip (L, gamma2 L, gamma3 L)."""
    topology = _build(*_straight_beam(10.0, 20))
    strain = np.zeros((20, 6))
    strain[:, 1], strain[:, 2] = 0.01, -0.02
    F, g = relative_shape(topology, strain)
    np.testing.assert_allclose(g[-1], [10.0, 0.1, -0.2], atol=1e-13)
    np.testing.assert_allclose(F, np.broadcast_to(np.eye(3), F.shape), atol=1e-15)


# ------------------------------------------------------------------------------------------------------------
# kinked and branched trees


@pytest.mark.parametrize("tree", ["kinked", "flying_wing"])
def test_zero_strain_reproduces_undeformed_geometry(tree: str) -> None:
    X, edges = _kinked_beam() if tree == "kinked" else _flying_wing_tree()
    arrays = _tree_arrays(X, edges)
    topology = tree_topology(**arrays)
    rng = np.random.default_rng(RNG_SEED + 2)
    T0, r0 = _random_rotation(rng), rng.normal(size=3)
    frames, positions = integrate_shape(topology, np.zeros((topology.n_elements, 6)), T0, r0)
    np.testing.assert_allclose(positions, r0 + (X - X[0]) @ T0.T, atol=1e-12)
    np.testing.assert_allclose(frames, T0 @ arrays["node_frame"], atol=1e-14)
    mid_frames, mid_positions = element_midpoint_frames(
        topology, np.zeros((topology.n_elements, 6)), frames, positions
    )
    np.testing.assert_allclose(mid_frames, T0 @ arrays["elem_frame"], atol=1e-14)
    midpoints = 0.5 * (X[arrays["elem_parent"]] + X[arrays["elem_child"]])
    np.testing.assert_allclose(mid_positions, r0 + (midpoints - X[0]) @ T0.T, atol=1e-12)


def test_kink_frames_follow_the_geometry() -> None:
    """The 30 deg kinked element has c1 = (cos 30, 0, sin 30), c2 = y, c3 = (-sin 30, 0, cos 30)."""
    arrays = _tree_arrays(*_kinked_beam())
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    np.testing.assert_allclose(arrays["elem_frame"][-1], [[c, 0, -s], [0, 1, 0], [s, 0, c]], atol=1e-15)
    topology = tree_topology(**arrays)
    # the only frame jump sits at the kink (element 10 leaves the last straight element's end node)
    np.testing.assert_allclose(topology.frame_jump[10], arrays["elem_frame"][-1], atol=1e-15)
    np.testing.assert_allclose(topology.frame_jump[:10], np.broadcast_to(np.eye(3), (10, 3, 3)), atol=1e-15)


@pytest.mark.parametrize("scale", [0.02, 0.5])
def test_branched_tree_matches_slow_reference(scale: float) -> None:
    """Random strains (|kappa ds| up to ~scale) on the flying-wing tree: vectorised level-wise integration equals
    the per-element expm loop to 1e-12, at nodes and at element midpoints."""
    X, edges = _flying_wing_tree()
    arrays = _tree_arrays(X, edges)
    topology = tree_topology(**arrays)
    rng = np.random.default_rng(RNG_SEED + 3)
    strain = scale * rng.normal(size=(topology.n_elements, 6))
    T0, r0 = _random_rotation(rng), rng.normal(size=3)
    frames, positions = integrate_shape(topology, strain, T0, r0)
    ref_frames, ref_positions = _reference_shape(arrays, strain, T0, r0)
    np.testing.assert_allclose(frames, ref_frames, atol=1e-12)
    np.testing.assert_allclose(positions, ref_positions, atol=1e-12)
    # midpoints: exact pose of the parent node, then the analytic map over half of the element
    mid_frames, mid_positions = element_midpoint_frames(topology, strain, frames, positions)
    for e, p in enumerate(arrays["elem_parent"]):
        start = ref_frames[p] @ arrays["node_frame"][p].T @ arrays["elem_frame"][e]
        twist = np.zeros((4, 4))
        twist[:3, :3], twist[:3, 3] = skew(strain[e, 3:]), E1 + strain[e, :3]
        half = expm(0.5 * arrays["elem_length"][e] * twist)
        np.testing.assert_allclose(mid_frames[e], start @ half[:3, :3], atol=1e-12)
        np.testing.assert_allclose(mid_positions[e], ref_positions[p] + start @ half[:3, 3], atol=1e-12)
    # fraction = 1 reproduces the child nodes
    end_frames, end_positions = element_point_frames(topology, strain, frames, positions, 1.0)
    np.testing.assert_allclose(end_frames, frames[arrays["elem_child"]], atol=1e-14)
    np.testing.assert_allclose(end_positions, positions[arrays["elem_child"]], atol=1e-13)


def test_branched_tree_small_strain_matches_linearised_kinematics() -> None:
    """Difference to the first-order kinematics is O(strain^2): halving the strains quarters it."""
    X, edges = _flying_wing_tree()
    arrays = _tree_arrays(X, edges)
    topology = tree_topology(**arrays)
    rng = np.random.default_rng(RNG_SEED + 4)
    direction = rng.normal(size=(topology.n_elements, 6))
    errors = []
    for scale in (1e-3, 5e-4, 2.5e-4):
        F, g = relative_shape(topology, scale * direction)
        lin_F, lin_g = _linearised_shape(arrays, scale * direction)
        errors.append(max(np.abs(F - lin_F).max(), np.abs(g - lin_g).max()))
        # sanity: the strain effect itself is first order and much larger than the error
        assert np.abs(g - (X - X[0])).max() > 100 * errors[-1]
    errors = np.array(errors)
    np.testing.assert_allclose(errors[:-1] / errors[1:], 4.0, rtol=0.02)
    # coefficient of scale^2 ~ (path length 6 m)^3 x O(1) strain directions
    assert errors[0] / 1e-3**2 < 200.0


def test_result_is_independent_of_element_order() -> None:
    """Shuffling elements within each level, or a depth-first instead of breadth-first order, gives the same
    node shape (nodes keep their indices)."""
    X, edges = _flying_wing_tree("bfs")
    arrays = _tree_arrays(X, edges)
    topology = tree_topology(**arrays)
    rng = np.random.default_rng(RNG_SEED + 5)
    strain_by_edge = {edge: 0.1 * rng.normal(size=6) for edge in edges}
    strain = np.array([strain_by_edge[edge] for edge in edges])
    T0, r0 = _random_rotation(rng), rng.normal(size=3)
    frames, positions = integrate_shape(topology, strain, T0, r0)

    shuffled = np.concatenate([rng.permutation(level) for level in topology.levels])
    orders = {
        "shuffled within levels": [edges[e] for e in shuffled],
        "depth-first": _flying_wing_tree("dfs")[1],
    }
    for name, new_edges in orders.items():
        assert sorted(new_edges) == sorted(edges) and new_edges != edges, name
        new_topology = _build(X, new_edges)
        new_strain = np.array([strain_by_edge[edge] for edge in new_edges])
        new_frames, new_positions = integrate_shape(new_topology, new_strain, T0, r0)
        np.testing.assert_allclose(new_frames, frames, atol=1e-15, err_msg=name)
        np.testing.assert_allclose(new_positions, positions, atol=1e-14, err_msg=name)


def test_levels_group_elements_by_depth() -> None:
    """Flying-wing tree: 15 elements but only 6 levels (centre -> kink 4 elements -> 2 dihedral elements)."""
    X, edges = _flying_wing_tree()
    topology = _build(X, edges)
    assert topology.n_elements == 15 and topology.n_nodes == 16
    assert len(topology.levels) == 6
    np.testing.assert_array_equal(np.sort(np.concatenate(topology.levels)), np.arange(15))
    for depth, level in enumerate(topology.levels):
        np.testing.assert_array_equal(topology.node_depth[topology.elem_parent[level]], depth)
    assert topology.node_depth.max() == 6
    # level 0: two wing roots and the centre fin; level 4: the two kink fins and the two dihedral roots
    assert [len(level) for level in topology.levels] == [3, 2, 2, 2, 4, 2]


def test_batched_strains_match_single_evaluations() -> None:
    X, edges = _flying_wing_tree()
    topology = _build(X, edges)
    rng = np.random.default_rng(RNG_SEED + 6)
    strain = 0.1 * rng.normal(size=(2, 3, topology.n_elements, 6))
    T0 = exp_so3(rng.normal(size=(3, 3)))  # broadcast over the leading batch axis
    r0 = rng.normal(size=3)
    frames, positions = integrate_shape(topology, strain, T0, r0)
    assert frames.shape == (2, 3, 16, 3, 3) and positions.shape == (2, 3, 16, 3)
    for i in range(2):
        for j in range(3):
            single_frames, single_positions = integrate_shape(topology, strain[i, j], T0[j], r0)
            np.testing.assert_allclose(frames[i, j], single_frames, atol=1e-15)
            np.testing.assert_allclose(positions[i, j], single_positions, atol=1e-15)
    mid_frames, _ = element_midpoint_frames(topology, strain, frames, positions)
    assert mid_frames.shape == (2, 3, 15, 3, 3)


def test_malformed_trees_are_rejected() -> None:
    X, edges = _kinked_beam(3, 2)
    arrays = _tree_arrays(X, edges)
    swapped = {k: v[[1, 0, 2, 3, 4]] if k.startswith("elem") else v for k, v in arrays.items()}
    with pytest.raises(ValueError, match="parents-first"):
        tree_topology(**swapped)
    twice = {**arrays, "elem_child": np.array([1, 2, 3, 4, 4])}
    with pytest.raises(ValueError, match="exactly one"):
        tree_topology(**twice)
    wrong_frames = {**arrays, "node_frame": np.repeat(np.eye(3)[None], 6, axis=0)}
    with pytest.raises(ValueError, match="node_frame"):
        tree_topology(**wrong_frames)
    with pytest.raises(ValueError, match="strain"):
        relative_shape(tree_topology(**arrays), np.zeros((4, 6)))


# ------------------------------------------------------------------------------------------------------------
# reference node (eq. (4))


def _pose_reference(T_start: np.ndarray, r_start: np.ndarray, v0: np.ndarray, omega0: np.ndarray, t: float):
    """Constant body rates: [[T, r], [0, 1]](t) = [[T0, r0], [0, 1]] expm(t [[skew(omega), v], [0, 0]])."""
    twist = np.zeros((4, 4))
    twist[:3, :3], twist[:3, 3] = skew(omega0), v0
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = T_start, r_start
    pose = pose @ expm(t * twist)
    return pose[:3, :3], pose[:3, 3]


def test_reference_node_rates_integrate_to_screw_motion() -> None:
    rng = np.random.default_rng(RNG_SEED + 7)
    T_start, r_start = _random_rotation(rng), rng.normal(size=3)
    v0, omega0 = np.array([0.3, 12.2, -0.4]), np.array([0.05, -0.2, 0.4])
    t_end = 10.0

    def matrix_rhs(_t: float, y: np.ndarray) -> np.ndarray:
        T_dot, r_dot = reference_node_rates(y[:9].reshape(3, 3), v0, omega0)
        return np.concatenate([T_dot.ravel(), r_dot])

    def quat_rhs(_t: float, y: np.ndarray) -> np.ndarray:
        quat_dot, r_dot = reference_node_quat_rates(y[:4], v0, omega0)
        return np.concatenate([quat_dot, r_dot])

    T_end, r_end = _pose_reference(T_start, r_start, v0, omega0, t_end)
    options = {"method": "DOP853", "rtol": 1e-13, "atol": 1e-13}
    matrix_solution = solve_ivp(matrix_rhs, (0, t_end), np.concatenate([T_start.ravel(), r_start]), **options)
    np.testing.assert_allclose(matrix_solution.y[:9, -1].reshape(3, 3), T_end, atol=1e-10)
    np.testing.assert_allclose(matrix_solution.y[9:, -1], r_end, atol=1e-9)
    quat_solution = solve_ivp(
        quat_rhs, (0, t_end), np.concatenate([matrix_to_quat(T_start), r_start]), **options
    )
    np.testing.assert_allclose(quat_to_matrix(quat_normalise(quat_solution.y[:4, -1])), T_end, atol=1e-10)
    np.testing.assert_allclose(quat_solution.y[4:, -1], r_end, atol=1e-9)
    # the screw motion really turns and travels (the check is not trivially satisfied)
    assert np.linalg.norm(r_end - r_start) > 50.0 and np.abs(T_end - T_start).max() > 0.5


def test_reference_node_rates_batch() -> None:
    rng = np.random.default_rng(RNG_SEED + 8)
    T0 = exp_so3(rng.normal(size=(5, 3)))
    v0, omega0 = rng.normal(size=(2, 5, 3))
    T_dot, r_dot = reference_node_rates(T0, v0, omega0)
    np.testing.assert_allclose(T_dot, T0 @ skew(omega0), atol=1e-15)
    np.testing.assert_allclose(r_dot, np.einsum("nij,nj->ni", T0, v0), atol=1e-15)
    quat_dot, r_dot_q = reference_node_quat_rates(matrix_to_quat(T0), v0, omega0)
    assert quat_dot.shape == (5, 4)
    np.testing.assert_allclose(r_dot_q, r_dot, atol=1e-14)
