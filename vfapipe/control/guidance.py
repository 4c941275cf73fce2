"""Trajectory-following guidance of seed Section IV.C.3 and Fig. 12 (THEORY §9.4).

Frames and signs: inertial x = east/starboard (i1), y = north/forward (i2), z = up (i3). The course χ is the
heading of the horizontal velocity measured from +y towards −x, i.e. counter-clockwise seen from above, so the
horizontal flight direction is (−sin χ, cos χ) and a positive turn rate ω_T = dχ/dt is a positive yaw rate
about +z (a left turn).

At every control step the target P is the intersection, ahead along the reference path, of the path with the
horizontal circle of radius R_g centred at the aircraft (THEORY §9.4, [U12]); the commanded horizontal arc is
tangent to the course and passes through P, giving ω_T = 2 V sin θ_T / d_T, and the climb rate is
v_T = V h_T / d_T. Fallback (not in the seed): if the aircraft is farther than R_g from the path there is no
intersection, and the target is the closest path point pushed R_g ahead along the path.

Paths are parametrised by arc length s (3-D, along the path); for closed paths s is unwrapped over laps, so
the progress parameter stored in :class:`PathProgress` is monotone and targets never go backwards.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [−π, π)."""
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def course_angle(velocity_inertial: ArrayLike) -> float:
    """Course χ = atan2(−v_x, v_y) [rad] of the horizontal projection of the inertial velocity (3,) or (2,).

    χ = 0 flying along +y (north/forward), χ = +π/2 along −x (west): counter-clockwise positive from above.
    """
    velocity = np.asarray(velocity_inertial, dtype=float)
    return float(np.arctan2(-velocity[0], velocity[1]))


def course_direction(course_rad: float) -> FloatArray:
    """Horizontal unit vector (2,) of the course χ: (−sin χ, cos χ)."""
    return np.array([-np.sin(course_rad), np.cos(course_rad)])


def guidance_geometry(
    position_xyz: ArrayLike, course_rad: float, target_xyz: ArrayLike
) -> tuple[float, float, float]:
    """Fig. 12 geometry: (θ_T, d_T, h_T) for aircraft position (3,), course χ and target P (3,).

    θ_T [rad] = signed horizontal angle from the course to the line of sight in [−π, π) (counter-clockwise
    positive), d_T [m] = horizontal distance to P, h_T [m] = altitude of P minus the aircraft altitude.
    """
    offset = np.asarray(target_xyz, dtype=float) - np.asarray(position_xyz, dtype=float)
    line_of_sight = np.arctan2(-offset[0], offset[1])
    return wrap_angle(line_of_sight - course_rad), float(np.hypot(offset[0], offset[1])), float(offset[2])


def guidance_commands(
    position_xyz: ArrayLike,
    course_rad: float,
    target_xyz: ArrayLike,
    V_inf: float,
    omega_limit: float = 0.1,
) -> tuple[float, float]:
    """Commanded horizontal turn rate ω_T [rad/s] and climb rate v_T [m/s] (seed Section IV.C.3).

    ω_T = 2 V sin θ_T / d_T (the horizontal arc tangent to the course through P) clipped to ±omega_limit, and
    v_T = V h_T / d_T. A target at zero horizontal distance gives (0, 0).
    """
    theta_T, d_T, h_T = guidance_geometry(position_xyz, course_rad, target_xyz)
    if d_T == 0.0:
        return 0.0, 0.0
    omega_T = float(np.clip(2.0 * V_inf * np.sin(theta_T) / d_T, -omega_limit, omega_limit))
    return omega_T, V_inf * h_T / d_T


@dataclass
class PathProgress:
    """Monotone progress along a path: arc lengths [m], unwrapped over laps, of the last closest point/target.

    None before the first call. Kept outside the (immutable) path so one path can serve several aircraft.
    """

    closest_arc_length: float | None = None
    target_arc_length: float | None = None


@dataclass(frozen=True)
class PathLocation:
    """Raw geometric location of an aircraft relative to a path (before the monotone clamp).

    closest_arc_length: arc length of the closest path point (horizontal distance); closest_distance: that
    horizontal distance [m]; target_arc_length: arc length of the target P.
    """

    closest_arc_length: float
    closest_distance: float
    target_arc_length: float


class ReferencePath(Protocol):
    """Common protocol of reference paths (horizontal geometry in x–y, altitude z)."""

    @property
    def length(self) -> float: ...

    @property
    def closed(self) -> bool: ...

    def point_at(self, arc_length: float) -> FloatArray: ...

    def locate(
        self, position_xyz: ArrayLike, guidance_radius: float, near_arc_length: float | None = None
    ) -> PathLocation: ...

    def target_point(
        self, position_xyz: ArrayLike, guidance_radius: float, progress: PathProgress | None = None
    ) -> FloatArray: ...


def _unwrap_near(arc_length: FloatArray | float, reference: float | None, period: float) -> FloatArray:
    """Periodic arc length mapped to [reference − period/2, reference + period/2), or [0, period) if None."""
    arc_length = np.asarray(arc_length, dtype=float)
    if reference is None:
        return arc_length % period
    return reference + (arc_length - reference + 0.5 * period) % period - 0.5 * period


def _advance(
    path: ReferencePath, position_xyz: ArrayLike, guidance_radius: float, progress: PathProgress | None
) -> FloatArray:
    """Target point (3,) of ``path``; with ``progress`` the closest and target arc lengths never decrease."""
    near = None if progress is None else progress.closest_arc_length
    location = path.locate(position_xyz, guidance_radius, near)
    target = location.target_arc_length
    if progress is not None:
        closest = location.closest_arc_length
        if progress.closest_arc_length is not None:
            closest = max(closest, progress.closest_arc_length)
        if progress.target_arc_length is not None:
            target = max(target, progress.target_arc_length)
        progress.closest_arc_length = closest
        progress.target_arc_length = target
    return path.point_at(target)


@dataclass(frozen=True)
class CirclePath:
    """Horizontal circle: centre (x, y) [m], radius [m], altitude z [m]; counter-clockwise unless clockwise.

    Arc length 0 is the point centre + (radius, 0); e.g. centre (−R, 0) counter-clockwise starts at the origin
    heading +y, centre (R, 0) clockwise likewise.
    """

    center_xy: tuple[float, float]
    radius: float
    altitude: float = 0.0
    clockwise: bool = False

    def __post_init__(self) -> None:
        if self.radius <= 0.0:
            raise ValueError("radius must be positive")

    @property
    def length(self) -> float:
        return 2.0 * np.pi * self.radius

    @property
    def closed(self) -> bool:
        return True

    @property
    def _direction(self) -> float:
        return -1.0 if self.clockwise else 1.0

    def point_at(self, arc_length: float) -> FloatArray:
        """Path point (3,) at arc length s (any real, periodic)."""
        polar = self._direction * arc_length / self.radius
        return np.array(
            [
                self.center_xy[0] + self.radius * np.cos(polar),
                self.center_xy[1] + self.radius * np.sin(polar),
                self.altitude,
            ]
        )

    def locate(
        self, position_xyz: ArrayLike, guidance_radius: float, near_arc_length: float | None = None
    ) -> PathLocation:
        """Closest point and target P.

        The guidance circle meets the path at the polar angles β ± Δ about the closest point β, with
        cos Δ = (ρ² + R² − R_g²)/(2ρR) (ρ = distance to the centre); P is at β + Δ along the direction of
        travel. Without an intersection P is the closest point pushed R_g ahead along the path.
        """
        position = np.asarray(position_xyz, dtype=float)
        offset = position[:2] - np.asarray(self.center_xy, dtype=float)
        rho = float(np.hypot(offset[0], offset[1]))
        polar = float(np.arctan2(offset[1], offset[0]))
        closest = float(_unwrap_near(self._direction * polar * self.radius, near_arc_length, self.length))
        cos_half_angle = (
            (rho**2 + self.radius**2 - guidance_radius**2) / (2.0 * rho * self.radius)
            if rho > 0.0
            else np.inf
        )
        if abs(cos_half_angle) <= 1.0:
            target = closest + self.radius * float(np.arccos(cos_half_angle))
        else:
            target = closest + guidance_radius
        return PathLocation(closest, abs(rho - self.radius), target)

    def target_point(
        self, position_xyz: ArrayLike, guidance_radius: float, progress: PathProgress | None = None
    ) -> FloatArray:
        """Target P (3,) ahead on the path at horizontal distance R_g (fallback: closest point + R_g ahead).

        With ``progress`` the closest and target arc lengths are clamped to be non-decreasing and updated.
        """
        return _advance(self, position_xyz, guidance_radius, progress)


@dataclass(frozen=True, eq=False)
class PolylinePath:
    """Piecewise-straight path through points_xyz (n, 3) [m]; ``closed`` joins the last point to the first.

    Arc length is measured in 3-D along the segments; every segment must have a non-zero horizontal length.
    """

    points_xyz: FloatArray
    closed: bool = False
    _starts: FloatArray = field(init=False, repr=False)
    _vectors: FloatArray = field(init=False, repr=False)
    _lengths: FloatArray = field(init=False, repr=False)
    _cumulative: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        points = np.array(self.points_xyz, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 2:
            raise ValueError("points_xyz must be an (n >= 2, 3) array")
        vertices = np.vstack([points, points[:1]]) if self.closed else points
        vectors = np.diff(vertices, axis=0)
        if np.any(np.hypot(vectors[:, 0], vectors[:, 1]) <= 0.0):
            raise ValueError("every segment needs a non-zero horizontal length")
        lengths = np.linalg.norm(vectors, axis=1)
        object.__setattr__(self, "points_xyz", points)
        object.__setattr__(self, "_starts", vertices[:-1])
        object.__setattr__(self, "_vectors", vectors)
        object.__setattr__(self, "_lengths", lengths)
        object.__setattr__(self, "_cumulative", np.concatenate([[0.0], np.cumsum(lengths)]))

    @classmethod
    def square(
        cls,
        side: float,
        origin_xy: tuple[float, float] = (0.0, 0.0),
        altitude: float = 0.0,
        clockwise: bool = False,
    ) -> PolylinePath:
        """Closed horizontal square (seed Fig. 14, side 1500 m) from ``origin_xy`` heading +y.

        It turns left (counter-clockwise) at each corner, or right if ``clockwise``.
        """
        lateral = side if clockwise else -side
        corners = np.array([[0.0, 0.0], [0.0, side], [lateral, side], [lateral, 0.0]]) + np.asarray(origin_xy)
        return cls(np.column_stack([corners, np.full(4, altitude)]), closed=True)

    @property
    def length(self) -> float:
        return float(self._cumulative[-1])

    @property
    def vertex_arc_lengths(self) -> FloatArray:
        """Vertex arc lengths (n_segments + 1,); if closed, the last is the first vertex one lap on."""
        return self._cumulative.copy()

    def point_at(self, arc_length: float) -> FloatArray:
        """Path point (3,) at arc length s (periodic if closed, clipped to the ends otherwise)."""
        local = arc_length % self.length if self.closed else float(np.clip(arc_length, 0.0, self.length))
        segment = int(
            np.clip(np.searchsorted(self._cumulative, local, side="right") - 1, 0, self._lengths.size - 1)
        )
        fraction = (local - self._cumulative[segment]) / self._lengths[segment]
        return self._starts[segment] + fraction * self._vectors[segment]

    def locate(
        self, position_xyz: ArrayLike, guidance_radius: float, near_arc_length: float | None = None
    ) -> PathLocation:
        """Closest point and target P.

        Closest point: horizontal projection on all segments (for closed paths unwrapped near the previous
        progress). P: first exit of the path from the guidance disc after the closest point, i.e. the larger
        root t of |a + t d| = R_g on each segment (a = segment start − aircraft, d = segment vector).
        Fallback if the closest distance is >= R_g: closest point + R_g along the path. An open path that
        does not leave the disc again targets its end point.
        """
        position_xy = np.asarray(position_xyz, dtype=float)[:2]
        relative = self._starts[:, :2] - position_xy  # a (n_seg, 2)
        direction = self._vectors[:, :2]  # d (n_seg, 2)
        direction_sq = np.einsum("si,si->s", direction, direction)
        projection = np.einsum("si,si->s", relative, direction)
        fraction_closest = np.clip(-projection / direction_sq, 0.0, 1.0)
        distances = np.linalg.norm(relative + fraction_closest[:, None] * direction, axis=1)
        closest_params = self._cumulative[:-1] + fraction_closest * self._lengths
        if self.closed:
            closest_params = _unwrap_near(closest_params, near_arc_length, self.length)
        nearest = int(np.argmin(distances))
        closest, closest_distance = float(closest_params[nearest]), float(distances[nearest])
        if closest_distance >= guidance_radius:
            target = closest + guidance_radius
        else:
            discriminant = projection**2 - direction_sq * (
                np.einsum("si,si->s", relative, relative) - guidance_radius**2
            )
            fraction_exit = (-projection + np.sqrt(np.maximum(discriminant, 0.0))) / direction_sq
            valid = (discriminant >= 0.0) & (fraction_exit >= 0.0) & (fraction_exit <= 1.0)
            exit_params = (self._cumulative[:-1] + fraction_exit * self._lengths)[valid]
            if self.closed:
                ahead = (exit_params - closest) % self.length
                target = closest + float(ahead.min()) if ahead.size else closest + guidance_radius
            else:
                ahead = exit_params[exit_params > closest]
                target = float(ahead.min()) if ahead.size else self.length
        if not self.closed:
            target = min(target, self.length)
        return PathLocation(closest, closest_distance, target)

    def target_point(
        self, position_xyz: ArrayLike, guidance_radius: float, progress: PathProgress | None = None
    ) -> FloatArray:
        """Target P (3,) ahead on the path at horizontal distance R_g (fallback: closest point + R_g ahead).

        With ``progress`` the closest and target arc lengths are clamped to be non-decreasing and updated.
        """
        return _advance(self, position_xyz, guidance_radius, progress)


@dataclass(frozen=True)
class GuidanceCommand:
    """One guidance evaluation: ω_T [rad/s], v_T [m/s], target P (3,), θ_T [rad], d_T [m], h_T [m]."""

    omega_T: float
    v_T: float
    target_xyz: FloatArray
    theta_T: float
    d_T: float
    h_T: float


@dataclass
class PathFollower:
    """Guidance loop of seed Fig. 12 for one aircraft, with the aircraft's monotone progress along the path.

    Defaults from seed Section IV.C.3: R_g = 200 m, V = 12.2 m/s, |ω_T| <= 0.1 rad/s.
    """

    path: ReferencePath
    guidance_radius: float = 200.0
    V_inf: float = 12.2
    omega_limit: float = 0.1
    progress: PathProgress = field(default_factory=PathProgress)

    def command(self, position_xyz: ArrayLike, velocity_inertial: ArrayLike) -> GuidanceCommand:
        """Commands for the aircraft position (3,) and inertial velocity (3,); course from velocity [U12]."""
        course = course_angle(velocity_inertial)
        target = self.path.target_point(position_xyz, self.guidance_radius, self.progress)
        omega_T, v_T = guidance_commands(position_xyz, course, target, self.V_inf, self.omega_limit)
        theta_T, d_T, h_T = guidance_geometry(position_xyz, course, target)
        return GuidanceCommand(omega_T, v_T, target, theta_T, d_T, h_T)
