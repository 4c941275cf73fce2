"""Tests of the guidance law of seed Section IV.C.3 / Fig. 12 (THEORY §9.4).

References: plane geometry (tangent-chord angle, circle–circle intersection, Pythagoras at the square corners)
and a kinematic unicycle flying the commanded turn rate, integrated exactly over each 0.2 s zero-order-hold
step.
"""

from __future__ import annotations

import numpy as np
import pytest

from vfapipe.control.guidance import (
    CirclePath,
    PathFollower,
    PathProgress,
    PolylinePath,
    course_angle,
    course_direction,
    guidance_commands,
    guidance_geometry,
)

V_INF = 12.2  # flight speed [m/s], seed Section IV.C.3
R_G = 200.0  # guidance radius [m], seed Section IV.C.3
DT = 0.2  # guidance/control step [s]


def _unicycle_step(position: np.ndarray, course: float, omega: float, dt: float) -> tuple[np.ndarray, float]:
    """Exact horizontal arc at speed V_INF and constant turn rate ω over dt (chord V dt sinc(ω dt/2) along the
    mid-step course); altitude held."""
    half_turn = 0.5 * omega * dt
    chord = V_INF * dt * np.sinc(half_turn / np.pi)
    direction = course_direction(course + half_turn)
    return position + chord * np.array([direction[0], direction[1], 0.0]), course + omega * dt


def _fly(path, position: np.ndarray, course: float, duration: float):
    """Fly the ideal 'turn at ω_T' law.

    Returns positions (n, 3), ω_T (n,), target arc lengths (n,) and targets (n, 3).
    """
    follower = PathFollower(path, guidance_radius=R_G, V_inf=V_INF, omega_limit=0.1)
    positions, omegas, target_params, targets = [], [], [], []
    for _ in range(int(round(duration / DT))):
        velocity = V_INF * np.append(course_direction(course), 0.0)
        command = follower.command(position, velocity)
        positions.append(position)
        omegas.append(command.omega_T)
        target_params.append(follower.progress.target_arc_length)
        targets.append(command.target_xyz)
        position, course = _unicycle_step(position, course, command.omega_T, DT)
    return np.array(positions), np.array(omegas), np.array(target_params), np.array(targets)


def test_course_angle_convention() -> None:
    """χ = atan2(−v_x, v_y): 0 along +y, +90° along −x (counter-clockwise from above), −90° along +x."""
    assert course_angle([0.0, 12.2, 0.3]) == pytest.approx(0.0, abs=1e-15)
    assert course_angle([-1.0, 0.0, 0.0]) == pytest.approx(np.pi / 2, rel=1e-15)
    assert course_angle([1.0, 0.0, 0.0]) == pytest.approx(-np.pi / 2, rel=1e-15)
    assert abs(course_angle([0.0, -1.0, 0.0])) == pytest.approx(np.pi, rel=1e-15)
    rng = np.random.default_rng(0)
    for chi in rng.uniform(-3.1, 3.1, 20):
        assert course_angle(5.0 * course_direction(chi)) == pytest.approx(chi, abs=1e-14)


def test_guidance_geometry_signs() -> None:
    """Target 100 m left and 100 m ahead of an aircraft flying +y: θ_T = +45°, d_T = 100√2, h_T = +5 m."""
    theta, distance, height = guidance_geometry([0.0, 0.0, 10.0], 0.0, [-100.0, 100.0, 15.0])
    assert theta == pytest.approx(np.pi / 4, rel=1e-14)
    assert distance == pytest.approx(100.0 * np.sqrt(2.0), rel=1e-14)
    assert height == pytest.approx(5.0, rel=1e-14)
    theta_right, _, _ = guidance_geometry([0.0, 0.0, 0.0], 0.0, [100.0, 100.0, 0.0])
    assert theta_right == pytest.approx(-np.pi / 4, rel=1e-14)


def test_commanded_arc_is_tangent_to_course_and_passes_through_target() -> None:
    """The circle of signed radius ρ = V/ω_T centred on the left normal of the course at the aircraft passes
    through P (tangent-chord angle theorem: chord d_T = 2ρ sin θ_T), to 1e-9 relative."""
    rng = np.random.default_rng(1)
    for _ in range(200):
        position = rng.uniform(-500, 500, 3)
        course = rng.uniform(-np.pi, np.pi)
        theta = rng.choice([-1.0, 1.0]) * rng.uniform(0.05, np.pi - 0.05)
        distance = rng.uniform(10.0, 400.0)
        line_of_sight = course_direction(course + theta)
        target = position + np.array([*(distance * line_of_sight), rng.uniform(-20, 20)])
        omega, _ = guidance_commands(position, course, target, V_INF, omega_limit=np.inf)
        signed_radius = V_INF / omega
        left_normal = course_direction(course + np.pi / 2)
        centre = position[:2] + signed_radius * left_normal
        assert np.linalg.norm(target[:2] - centre) == pytest.approx(abs(signed_radius), rel=1e-9)
        assert np.sign(omega) == np.sign(theta)  # target on the left -> counter-clockwise turn


def test_turn_rate_limit_and_minimum_turn_radius() -> None:
    """θ_T = 90° at d_T = R_g gives the tightest arc, radius R_g/2 = 100 m (ω = 2V/R_g = 0.122 rad/s).

    The default limit clips it to 0.1 rad/s, and |ω_T| <= 0.1 for any geometry.
    """
    position = np.zeros(3)
    abeam_left = np.array([-R_G, 0.0, 0.0])
    omega_free, _ = guidance_commands(position, 0.0, abeam_left, V_INF, omega_limit=np.inf)
    assert V_INF / omega_free == pytest.approx(R_G / 2, rel=1e-14)
    assert guidance_commands(position, 0.0, abeam_left, V_INF)[0] == pytest.approx(0.1, rel=1e-15)
    assert guidance_commands(position, 0.0, -abeam_left, V_INF)[0] == pytest.approx(-0.1, rel=1e-15)
    rng = np.random.default_rng(2)
    for _ in range(500):
        target = np.append(R_G * course_direction(rng.uniform(-np.pi, np.pi)), 0.0)
        course = rng.uniform(-np.pi, np.pi)
        omega_clipped, _ = guidance_commands(position, course, target, V_INF)
        omega_unclipped, _ = guidance_commands(position, course, target, V_INF, omega_limit=np.inf)
        assert abs(omega_clipped) <= 0.1
        assert V_INF / abs(omega_unclipped) >= R_G / 2 * (1 - 1e-12)


@pytest.mark.parametrize("height", [-30.0, -1e-3, 0.0, 2.0, 50.0])
def test_climb_rate_follows_altitude_difference(height: float) -> None:
    """v_T = V h_T / d_T: 12.2 · h / 200 m/s for a target 200 m ahead."""
    _, climb_rate = guidance_commands([0.0, 0.0, 100.0], 0.0, [0.0, R_G, 100.0 + height], V_INF)
    assert np.sign(climb_rate) == np.sign(height)
    assert climb_rate == pytest.approx(V_INF * height / R_G, rel=1e-14, abs=1e-15)


@pytest.mark.parametrize("clockwise", [False, True])
def test_circle_target_is_ahead_on_path_at_guidance_radius(clockwise: bool) -> None:
    path = CirclePath(center_xy=(300.0, -200.0), radius=1000.0, altitude=50.0, clockwise=clockwise)
    centre = np.array([300.0, -200.0])
    rng = np.random.default_rng(3)
    for _ in range(20):
        polar = rng.uniform(-np.pi, np.pi)
        radial_error = rng.uniform(-80.0, 80.0)
        position = np.array(
            [*(centre + (1000.0 + radial_error) * np.array([np.cos(polar), np.sin(polar)])), 40.0]
        )
        target = path.target_point(position, R_G)
        assert np.linalg.norm(target[:2] - centre) == pytest.approx(1000.0, rel=1e-12)
        assert np.linalg.norm(target[:2] - position[:2]) == pytest.approx(R_G, rel=1e-12)
        assert target[2] == 50.0
        radial, chord = position[:2] - centre, target[:2] - centre
        along = radial[0] * chord[1] - radial[1] * chord[0]  # > 0: counter-clockwise from the aircraft
        assert np.sign(along) == (-1.0 if clockwise else 1.0)


def test_circle_fallback_when_farther_than_guidance_radius() -> None:
    """Aircraft 500 m outside a 1000 m circle: target = closest point (1000, 0) pushed 200 m along the path,
    i.e. polar angle 0.2 rad."""
    path = CirclePath(center_xy=(0.0, 0.0), radius=1000.0)
    target = path.target_point([1500.0, 0.0, 0.0], R_G)
    np.testing.assert_allclose(
        target, [1000.0 * np.cos(0.2), 1000.0 * np.sin(0.2), 0.0], rtol=1e-14, atol=1e-10
    )


def test_square_target_turns_the_corner() -> None:
    """1500 m square starting at the origin heading +y. 300 m before the first corner the target is 200 m
    ahead on the same side; 100 m before it the target is on the next side √(200² − 100²) = 173.205 m past the
    corner."""
    for clockwise, lateral in ((False, -1.0), (True, 1.0)):
        path = PolylinePath.square(1500.0, clockwise=clockwise)
        np.testing.assert_allclose(path.target_point([0.0, 1200.0, 0.0], R_G), [0.0, 1400.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(
            path.target_point([0.0, 1400.0, 0.0], R_G),
            [lateral * np.sqrt(R_G**2 - 100.0**2), 1500.0, 0.0],
            atol=1e-9,
        )
    path = PolylinePath.square(1500.0)
    assert path.length == pytest.approx(6000.0, rel=1e-15)
    # fallback: 300 m abeam of the first side -> closest point (0, 700) pushed 200 m along -> (0, 900)
    np.testing.assert_allclose(path.target_point([300.0, 700.0, 0.0], R_G), [0.0, 900.0, 0.0], atol=1e-9)


def test_polyline_altitude_interpolation_and_open_end() -> None:
    """Open climbing line from (0,0,0) to (0,1000,100): the target 200 m ahead (horizontally) of (0,0) is at
    y = 200, z = 20; near the end the target is the end point."""
    path = PolylinePath(np.array([[0.0, 0.0, 0.0], [0.0, 1000.0, 100.0]]), closed=False)
    np.testing.assert_allclose(path.target_point([0.0, 0.0, 0.0], R_G), [0.0, 200.0, 20.0], atol=1e-9)
    np.testing.assert_allclose(path.target_point([0.0, 950.0, 0.0], R_G), [0.0, 1000.0, 100.0], atol=1e-12)
    _, climb_rate = guidance_commands([0.0, 0.0, 0.0], 0.0, path.target_point([0.0, 0.0, 0.0], R_G), V_INF)
    assert climb_rate == pytest.approx(V_INF * 20.0 / 200.0, rel=1e-12)


def test_progress_is_monotone_when_the_aircraft_moves_back() -> None:
    path = CirclePath(center_xy=(0.0, 0.0), radius=1000.0)
    progress = PathProgress()
    ahead = path.target_point([1000.0 * np.cos(0.5), 1000.0 * np.sin(0.5), 0.0], R_G, progress)
    back = path.target_point([1000.0 * np.cos(0.3), 1000.0 * np.sin(0.3), 0.0], R_G, progress)
    np.testing.assert_array_equal(ahead, back)
    assert progress.closest_arc_length == pytest.approx(500.0, rel=1e-12)
    # without progress the same query moves the target back by 200 m of arc
    free = path.target_point([1000.0 * np.cos(0.3), 1000.0 * np.sin(0.3), 0.0], R_G)
    assert np.arctan2(free[1], free[0]) < np.arctan2(ahead[1], ahead[0])


def test_pure_pursuit_on_a_circle_flies_the_circle_exactly() -> None:
    """From a point on the path, tangent to it, the commanded arc IS the path circle: ω_T = V/R."""
    path = CirclePath(center_xy=(-1000.0, 0.0), radius=1000.0)
    positions, omegas, target_params, _ = _fly(path, np.zeros(3), 0.0, duration=100.0)
    np.testing.assert_allclose(omegas, V_INF / 1000.0, rtol=1e-9)
    radii = np.linalg.norm(positions[:, :2] - np.array([-1000.0, 0.0]), axis=1)
    np.testing.assert_allclose(radii, 1000.0, atol=1e-6)
    assert np.all(np.diff(target_params) > 0.0)


def test_unicycle_converges_to_a_1000_m_circle_from_a_heading_error() -> None:
    """Start on the 1000 m circle flying radially outward (course 90° off the tangent): the turn rate
    saturates at 0.1 rad/s, and after one lap (515 s) the horizontal distance to the path stays below 5 m (the
    circle is an attracting invariant set of the law, so the error keeps shrinking to round-off)."""
    path = CirclePath(center_xy=(-1000.0, 0.0), radius=1000.0)
    positions, omegas, target_params, _ = _fly(path, np.zeros(3), np.deg2rad(-90.0), duration=800.0)
    radial_error = np.abs(np.linalg.norm(positions[:, :2] - np.array([-1000.0, 0.0]), axis=1) - 1000.0)
    assert radial_error.max() > 50.0  # the initial transient is real
    lap_steps = int(2 * np.pi * 1000.0 / V_INF / DT)
    assert radial_error[lap_steps:].max() < 5.0
    assert radial_error[-1] < 1e-6
    assert np.all(np.abs(omegas) <= 0.1)
    assert np.sum(np.abs(omegas) == 0.1) > 10  # the limit was active
    assert np.all(np.diff(target_params) >= 0.0) and target_params[-1] > path.length


def test_unicycle_flies_the_1500_m_square_through_all_corners() -> None:
    """One lap of the square (6000 m at 12.2 m/s ≈ 492 s): targets advance monotonically through every corner,
    the aircraft cuts each corner moderately and is back on the next side (< 0.5 m) by the time the target
    reaches the following corner."""
    path = PolylinePath.square(1500.0)
    positions, omegas, target_params, _ = _fly(path, np.zeros(3), 0.0, duration=520.0)
    assert np.all(np.abs(omegas) <= 0.1)
    steps = np.diff(target_params)
    assert np.all(steps >= 0.0)
    # Largest target step: just after the target turns a corner, 200 m ahead of an aircraft that advances by
    # V dt, it moves √(R_g² − (R_g − V dt)²) ≈ √(2 R_g V dt) = 31.2 m along the next side.
    assert steps.max() < np.sqrt(2 * R_G * V_INF * DT) + V_INF * DT
    corners = path.vertex_arc_lengths[1:]
    assert target_params[-1] > corners[-1]  # passed all four corners (and the start) within one lap
    path_distance = np.array([path.locate(position, R_G).closest_distance for position in positions])
    for corner in corners:
        index = int(np.argmin(np.abs(target_params - corner)))
        assert abs(target_params[index] - corner) < V_INF * DT
        assert path_distance[index] < 0.5
    assert (
        20.0 < path_distance.max() < 100.0
    )  # corners are cut (turn radius >= V/0.1 = 122 m), but not by much
