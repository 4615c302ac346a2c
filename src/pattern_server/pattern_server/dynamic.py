"""Dynamic, trajectory-based formation patterns (paper Section 3.2).

A dynamic pattern moves the whole formation along a reference with position, velocity and
acceleration for every drone. The motion is timed by a rest-to-rest solution of the triple
integrator two-point boundary value problem (TPBVP): from rest at 0 to rest at the end, with
bounds on the first, second and third derivatives. Its time-optimal solution is the
seven-segment jerk profile (the "double S"); :func:`rest_to_rest` computes it in closed form.

- :func:`rotation_profile`: the paper's angle TPBVP (0.4 rad/s, 1 rad/s^2, 1 rad/s^3).
- :func:`rotation_reference`: the formation turned about its centroid's vertical axis, with
  the angular limits lowered where the translational limits of the outer drones need it
  (:func:`rotation_limits`).
- :func:`figure_eight_reference`, :func:`spiral_reference`: the formation moved rigidly along a
  figure-eight, or turned, raised and widened along a spiral; a path parameter s in [0, 1]
  follows a rest-to-rest profile whose bounds keep every drone within
  :class:`formation_core.model.Limits`.

Every reference starts and ends at rest and its first sample is exactly the input formation.
Times in s, angles in rad, positions in m (world ENU). No rclpy.
"""

import math
from dataclasses import dataclass

import numpy as np

from formation_core.model import Limits, SMOOTH_DT
from formation_core.validate import number, positive


@dataclass(frozen=True)
class RestToRest:
    """A rest-to-rest motion of a triple integrator over ``distance`` (jerk-limited double S).

    Attributes
    ----------
    distance : float
        Signed displacement (m, rad or the unit of the variable).
    v_max, a_max, j_max : float
        Bounds of the first, second and third derivative the profile was made for.
    t_j, t_a, t_v : float
        Jerk-ramp time, acceleration-phase time and cruise time of the time-optimal profile, s.
    time_scale : float
        >= 1: the profile is slowed by this factor (to last a requested duration).
    """

    distance: float
    v_max: float
    a_max: float
    j_max: float
    t_j: float
    t_a: float
    t_v: float
    time_scale: float = 1.0

    @property
    def duration(self):
        """Total time from rest to rest, s."""
        return (2.0 * self.t_a + self.t_v) * self.time_scale

    def _segments(self):
        t_j, t_a, t_v = self.t_j, self.t_a, self.t_v
        lengths = np.array([t_j, t_a - 2 * t_j, t_j, t_v, t_j, t_a - 2 * t_j, t_j])
        lengths = np.maximum(lengths, 0.0)
        jerks = self.j_max * np.array([1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0])
        starts = np.concatenate([[0.0], np.cumsum(lengths)])
        states = np.zeros((8, 3))  # x, v, a at each segment start, for |distance|
        for k in range(7):
            x, v, a = states[k]
            tau, j = lengths[k], jerks[k]
            states[k + 1] = (x + v * tau + a * tau ** 2 / 2 + j * tau ** 3 / 6,
                             v + a * tau + j * tau ** 2 / 2, a + j * tau)
        return starts, jerks, states

    def evaluate(self, t):
        """Position, velocity, acceleration and jerk at times ``t``.

        Parameters
        ----------
        t : array_like
            Times from the start, s. Before 0 the profile is at rest at 0; after
            :attr:`duration` at rest at ``distance``.

        Returns
        -------
        x, v, a, j : numpy.ndarray, shaped like ``t``
        """
        t = np.asarray(t, dtype=float)
        sign = 1.0 if self.distance >= 0 else -1.0
        base = t / self.time_scale
        starts, jerks, states = self._segments()
        total = starts[-1]
        clipped = np.clip(base, 0.0, total)
        k = np.clip(np.searchsorted(starts, clipped, side='right') - 1, 0, 6)
        tau = clipped - starts[k]
        x0, v0, a0 = states[k, 0], states[k, 1], states[k, 2]
        j = jerks[k]
        x = x0 + v0 * tau + a0 * tau ** 2 / 2 + j * tau ** 3 / 6
        v = v0 + a0 * tau + j * tau ** 2 / 2
        a = a0 + j * tau
        done = base >= total
        x = np.where(done, abs(self.distance), x)
        v = np.where(done | (base <= 0.0), 0.0, v)
        a = np.where(done | (base <= 0.0), 0.0, a)
        j = np.where(done | (base < 0.0), 0.0, j)
        scale = self.time_scale
        return sign * x, sign * v / scale, sign * a / scale ** 2, sign * j / scale ** 3


def rest_to_rest(distance, v_max, a_max, j_max, duration=None):
    """Time-optimal rest-to-rest triple-integrator profile (the TPBVP of Section 3.2).

    From x = 0, v = a = 0 to x = ``distance``, v = a = 0 with |v| <= v_max, |a| <= a_max and
    |j| <= j_max: the seven-segment jerk profile (Biagiotti & Melchiorri, "Trajectory
    Planning for Automatic Machines and Robots", Sec. 3.4, with zero boundary velocities).

    Parameters
    ----------
    distance : float
        Signed displacement.
    v_max, a_max, j_max : float
        Positive bounds on velocity, acceleration and jerk (per second, squared, cubed).
    duration : float, optional
        Requested total time, s; the time-optimal profile is slowed uniformly to last it
        (velocity, acceleration and jerk drop by the factor, its square and cube). Shorter than
        the time-optimal duration is an error.

    Returns
    -------
    RestToRest
    """
    distance = number('distance', distance)
    v_max = positive('v_max', v_max)
    a_max = positive('a_max', a_max)
    j_max = positive('j_max', j_max)
    span = abs(distance)
    if v_max * j_max >= a_max ** 2:
        t_j = a_max / j_max
        t_a = t_j + v_max / a_max
    else:
        t_j = math.sqrt(v_max / j_max)
        t_a = 2.0 * t_j
    t_v = span / v_max - t_a
    if t_v < 0.0:  # the velocity bound is not reached
        t_v = 0.0
        if span >= 2.0 * a_max ** 3 / j_max ** 2:
            t_j = a_max / j_max
            t_a = t_j / 2.0 + math.sqrt((t_j / 2.0) ** 2 + span / a_max)
        else:
            t_j = (span / (2.0 * j_max)) ** (1.0 / 3.0)
            t_a = 2.0 * t_j
    profile = RestToRest(distance, v_max, a_max, j_max, t_j, t_a, t_v)
    if duration is not None:
        duration = number('duration', duration)
        fastest = profile.duration
        if duration < fastest - 1e-9:
            raise ValueError(f'the motion needs at least {fastest:.2f} s within the limits, '
                             f'{duration:g} s asked')
        if fastest > 0.0 and duration > fastest:
            profile = RestToRest(distance, v_max, a_max, j_max, t_j, t_a, t_v,
                                 time_scale=duration / fastest)
    return profile


def sample_times(duration, dt=SMOOTH_DT):
    """Sample times ``k * dt`` from 0 to the first multiple of dt at or after ``duration``.

    Parameters
    ----------
    duration : float
        Length of the motion, s.
    dt : float, optional
        Sample period, s, positive.
    """
    dt = positive('dt', dt)
    count = max(0, math.ceil(duration / dt - 1e-9))
    return dt * np.arange(count + 1)


def rotation_profile(angle, w_max=0.4, a_max=1.0, j_max=1.0, dt=0.05):
    """Rest-to-rest angle reference of a formation rotation (the paper's Fig. 3a).

    Parameters
    ----------
    angle : float
        Signed rotation, rad (counter-clockwise seen from above when positive).
    w_max : float
        Angular velocity limit, rad/s.
    a_max : float
        Angular acceleration limit, rad/s^2.
    j_max : float
        Angular jerk limit, rad/s^3.
    dt : float
        Sample step, s. The last sample is the first multiple of dt at or after the end of the
        motion (at rest at ``angle``).

    Returns
    -------
    t : numpy.ndarray, shape (N,)
        Sample times, s, from 0.
    theta, omega, alpha : numpy.ndarray, shape (N,)
        Angle (rad), angular velocity (rad/s), angular acceleration (rad/s^2). They start and
        end at rest, ``theta[-1] == angle``, and never exceed the limits.
    """
    number('angle', angle)
    for value, name in ((w_max, 'w_max'), (a_max, 'a_max'), (j_max, 'j_max'), (dt, 'dt')):
        positive(name, value)
    profile = rest_to_rest(angle, w_max, a_max, j_max)
    t = sample_times(profile.duration, dt)
    theta, omega, alpha, _ = profile.evaluate(t)
    return t, theta, omega, alpha


@dataclass(frozen=True)
class Reference:
    """A sampled reference of the whole team, sample k at ``k * dt`` s.

    Attributes
    ----------
    dt : float
        s between samples.
    positions, velocities, accelerations : numpy.ndarray, shape (N, n, 3)
        m, m/s, m/s^2, world ENU; drone i is column i.
    """

    dt: float
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    @property
    def times(self):
        """Sample times, s."""
        return self.dt * np.arange(len(self.positions))

    @property
    def duration(self):
        """Time of the last sample, s."""
        return self.dt * (len(self.positions) - 1)

    @property
    def final(self):
        """Where the team ends, at rest: (n, 3), m."""
        return self.positions[-1]


def peaks(reference):
    """Largest horizontal/vertical speed and acceleration over a reference.

    Parameters
    ----------
    reference : Reference
        The sampled team reference.

    Returns
    -------
    dict
        ``max_speed_h``, ``max_speed_v`` (m/s), ``max_accel_h``, ``max_accel_v`` (m/s^2).
    """
    v, a = reference.velocities, reference.accelerations
    return {'max_speed_h': float(np.max(np.hypot(v[..., 0], v[..., 1]), initial=0.0)),
            'max_speed_v': float(np.max(np.abs(v[..., 2]), initial=0.0)),
            'max_accel_h': float(np.max(np.hypot(a[..., 0], a[..., 1]), initial=0.0)),
            'max_accel_v': float(np.max(np.abs(a[..., 2]), initial=0.0))}


def check_limits(reference, limits=Limits(), slack=1e-9):
    """Raise ``ValueError`` naming the first translational limit the reference exceeds.

    Parameters
    ----------
    reference : Reference
        The sampled team reference.
    limits : formation_core.model.Limits, optional
        Speed (m/s) and acceleration (m/s^2) limits, horizontal and vertical.
    slack : float, optional
        Relative and absolute tolerance on each limit.
    """
    found = peaks(reference)
    for key, limit, unit in (('max_speed_h', limits.v_h, 'm/s'),
                             ('max_speed_v', limits.v_v, 'm/s'),
                             ('max_accel_h', limits.a_h, 'm/s^2'),
                             ('max_accel_v', limits.a_v, 'm/s^2')):
        if found[key] > limit * (1.0 + slack) + slack:
            raise ValueError(f'reference exceeds a limit: {key} {found[key]:.3f} {unit} > '
                             f'{limit:g} {unit}')
    return found


def _points(points):
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f'points must have shape (n, 3) with n >= 1, got {points.shape}')
    if not np.all(np.isfinite(points)):
        raise ValueError('points contain NaN or infinite coordinates')
    return points


def _axis(points, center):
    if center is None:
        return points[:, :2].mean(axis=0)
    center = np.asarray(center, dtype=float).reshape(-1)
    if center.shape not in ((2,), (3,)) or not np.all(np.isfinite(center)):
        raise ValueError(f'center must be 2 or 3 finite numbers, got {center.tolist()}')
    return center[:2]


def rotation_limits(radius, limits=Limits(), w_max=0.4, a_max=1.0, j_max=1.0):
    """Angular limits that keep a drone ``radius`` from the axis within the translational ones.

    A drone at horizontal distance r from the axis moves at ``omega r`` with an acceleration
    of norm ``r sqrt(alpha^2 + omega^4)`` (tangential and centripetal parts are orthogonal).
    The result is the paper's limits lowered until ``omega r <= v_h`` and
    ``r sqrt(alpha^2 + omega^4) <= a_h``: ``omega <= min(w_max, v_h / r, sqrt(a_h / (sqrt(2)
    r)))``, then ``alpha <= min(a_max, sqrt((a_h / r)^2 - omega^4))``. Rotation about the
    vertical axis never moves a drone vertically; the jerk limit is kept.

    Parameters
    ----------
    radius : float
        Largest horizontal distance of a drone from the rotation axis, m.
    limits : formation_core.model.Limits
        Translational limits.
    w_max, a_max, j_max : float
        Angular limits, rad/s, rad/s^2, rad/s^3.

    Returns
    -------
    w, a, j : float
        Effective angular limits.
    """
    radius = float(radius)
    if not math.isfinite(radius) or radius < 0:
        raise ValueError(f'radius must be finite and >= 0, got {radius}')
    w_max, a_max, j_max = (positive('w_max', w_max), positive('a_max', a_max),
                           positive('j_max', j_max))
    if radius == 0.0:
        return w_max, a_max, j_max
    w = min(w_max, limits.v_h / radius, math.sqrt(limits.a_h / (math.sqrt(2.0) * radius)))
    a = min(a_max, math.sqrt(max((limits.a_h / radius) ** 2 - w ** 4, 0.0)))
    return w, a, j_max


def rotation_reference(points, angle, center=None, limits=Limits(), w_max=0.4, a_max=1.0,
                       j_max=1.0, dt=SMOOTH_DT, duration=None):
    """The formation turned about a vertical axis, rest to rest.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        The formation at the start (the drones' goals), m, world ENU.
    angle : float
        Signed rotation, rad (counter-clockwise seen from above when positive).
    center : array_like, optional
        (x, y) of the vertical axis, m; default the formation's centroid.
    limits : formation_core.model.Limits
        Translational limits every drone must keep.
    w_max, a_max, j_max : float
        The paper's angular limits, lowered by :func:`rotation_limits` for the outer drones.
    dt : float
        Sample step, s.
    duration : float, optional
        Requested length, s (slower than time-optimal); default time-optimal.

    Returns
    -------
    Reference
        First sample equal to ``points``; heights never change.
    """
    points = _points(points)
    axis = _axis(points, center)
    offsets = points[:, :2] - axis
    radius = float(np.max(np.hypot(offsets[:, 0], offsets[:, 1])))
    w, a, j = rotation_limits(radius, limits, w_max, a_max, j_max)
    profile = rest_to_rest(angle, w, a, j, duration)
    t = sample_times(profile.duration, dt)
    theta, omega, alpha, _ = profile.evaluate(t)
    cos, sin = np.cos(theta)[:, None], np.sin(theta)[:, None]
    ox, oy = offsets[None, :, 0], offsets[None, :, 1]
    rx, ry = cos * ox - sin * oy, sin * ox + cos * oy  # R(theta) offset
    omega, alpha = omega[:, None], alpha[:, None]
    samples, count = len(t), len(points)
    positions = np.empty((samples, count, 3))
    positions[..., 0] = axis[0] + rx
    positions[..., 1] = axis[1] + ry
    positions[..., 2] = points[None, :, 2]
    positions[0] = points
    velocities = np.zeros_like(positions)
    velocities[..., 0] = -omega * ry
    velocities[..., 1] = omega * rx
    accelerations = np.zeros_like(positions)
    accelerations[..., 0] = -alpha * ry - omega ** 2 * rx
    accelerations[..., 1] = alpha * rx - omega ** 2 * ry
    return Reference(float(dt), positions, velocities, accelerations)


def _path_reference(path, limits, dt, duration, rise_time):
    """Time a path p(s), s in [0, 1], by a rest-to-rest profile within the limits.

    With p' = dp/ds and p'' = d2p/ds2 bounded by L1 and L2 (per horizontal norm and vertical
    magnitude), v = p' s_dot and a = p'' s_dot^2 + p' s_ddot, so |v| <= v_lim and |a| <= a_lim
    when ``s_dot <= min(v_lim / L1, sqrt(a_lim / (2 L2)))`` and ``s_ddot <= a_lim / (2 L1)``.
    """
    rise_time = positive('rise_time', rise_time)
    grid = np.linspace(0.0, 1.0, 4097)
    _, first, second = path(grid)
    margin = 1.01  # the grid maximum of smooth trigonometric paths is within 0.1 %
    l1h = margin * np.max(np.hypot(first[..., 0], first[..., 1]))
    l1v = margin * np.max(np.abs(first[..., 2]))
    l2h = margin * np.max(np.hypot(second[..., 0], second[..., 1]))
    l2v = margin * np.max(np.abs(second[..., 2]))
    if l1h == 0.0 and l1v == 0.0:
        raise ValueError('the pattern does not move the formation')
    speed, accel = [], []
    for l1, l2, v_lim, a_lim in ((l1h, l2h, limits.v_h, limits.a_h),
                                 (l1v, l2v, limits.v_v, limits.a_v)):
        if l1 > 0.0:
            speed.append(v_lim / l1)
            accel.append(a_lim / (2.0 * l1))
        if l2 > 0.0:
            speed.append(math.sqrt(a_lim / (2.0 * l2)))
    s_speed, s_accel = min(speed), min(accel)
    profile = rest_to_rest(1.0, s_speed, s_accel, s_accel / rise_time, duration)
    t = sample_times(profile.duration, dt)
    s, s_dot, s_ddot, _ = profile.evaluate(t)
    positions, first, second = path(s)
    velocities = first * s_dot[:, None, None]
    accelerations = second * (s_dot ** 2)[:, None, None] + first * s_ddot[:, None, None]
    return Reference(float(dt), positions, velocities, accelerations)


def figure_eight_reference(points, half_length, half_width, yaw=0.0, limits=Limits(),
                           dt=SMOOTH_DT, duration=None, rise_time=1.0):
    """The formation flown rigidly once around a horizontal figure-eight, rest to rest.

    Every drone follows the same lemniscate of Gerono offset by its place in the formation:
    ``p_i(s) = points_i + Rz(yaw) (half_width sin(4 pi s), half_length sin(2 pi s), 0)`` for
    s from 0 to 1, s timed by a rest-to-rest profile. The formation keeps its shape, so the
    pairwise distances never change.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        The formation at the start, m, world ENU.
    half_length : float
        Half the length of the eight along its long axis (the pattern's y, world y at yaw 0), m.
    half_width : float
        Half the width of each loop (across the long axis), m; >= 0.
    yaw : float
        Heading of the long axis, rad, counter-clockwise from world y.
    limits : formation_core.model.Limits
        Translational limits.
    dt : float
        Sample step, s.
    duration : float, optional
        Requested length, s; default as fast as the limits allow.
    rise_time : float
        Time the path acceleration takes to build up (jerk = acceleration / rise_time), s.

    Returns
    -------
    Reference
    """
    points = _points(points)
    half_length = positive('half_length', half_length)
    half_width = number('half_width', half_width)
    if half_width < 0:
        raise ValueError(f'half_width must be >= 0, got {half_width}')
    yaw = number('yaw', yaw)
    cos, sin = math.cos(yaw), math.sin(yaw)

    def world(u, v):
        return np.stack([cos * u - sin * v, sin * u + cos * v, np.zeros_like(u)], axis=-1)

    def path(s):
        s = np.asarray(s, dtype=float)
        a, b = 2.0 * np.pi * s, 4.0 * np.pi * s
        offset = world(half_width * np.sin(b), half_length * np.sin(a))
        first = world(4.0 * np.pi * half_width * np.cos(b), 2.0 * np.pi * half_length * np.cos(a))
        second = world(-16.0 * np.pi ** 2 * half_width * np.sin(b),
                       -4.0 * np.pi ** 2 * half_length * np.sin(a))
        positions = points[None, :, :] + offset[:, None, :]
        shape = positions.shape
        return (positions, np.broadcast_to(first[:, None, :], shape),
                np.broadcast_to(second[:, None, :], shape))

    reference = _path_reference(path, limits, dt, duration, rise_time)
    reference.positions[0] = points
    return reference


def spiral_reference(points, angle=2.0 * np.pi, climb=1.0, expansion=1.0, center=None,
                     limits=Limits(), dt=SMOOTH_DT, duration=None, rise_time=1.0):
    """The formation turned, raised and widened together along a spiral, rest to rest.

    ``p_i(s) = c + m(s) Rz(angle s) (points_i - c) + climb s e_z`` in plan view about the
    vertical axis through ``c``, with ``m(s) = 1 + (expansion - 1) s``, for s from 0 to 1 timed
    by a rest-to-rest profile: each drone flies a helix whose radius grows (or shrinks) by the
    factor ``expansion``. With ``expansion >= 1`` no horizontal distance ever shrinks and no
    vertical distance changes, so a safe formation stays safe throughout.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        The formation at the start, m, world ENU.
    angle : float
        Signed turn, rad (default one full turn).
    climb : float
        Height change, m (negative: down).
    expansion : float
        Final radius over initial radius, > 0.
    center : array_like, optional
        (x, y) of the axis, m; default the formation's centroid.
    limits, dt, duration, rise_time
        As in :func:`figure_eight_reference`.

    Returns
    -------
    Reference
    """
    points = _points(points)
    angle = number('angle', angle)
    climb = number('climb', climb)
    expansion = positive('expansion', expansion)
    axis = _axis(points, center)
    offsets = points[:, :2] - axis
    growth = expansion - 1.0

    def path(s):
        s = np.asarray(s, dtype=float)[:, None]
        theta = angle * s
        cos, sin = np.cos(theta), np.sin(theta)
        ox, oy = offsets[None, :, 0], offsets[None, :, 1]
        rx, ry = cos * ox - sin * oy, sin * ox + cos * oy  # R d
        px, py = -ry, rx                                   # R' d = R (perp d)
        m = 1.0 + growth * s
        positions = np.empty(s.shape[:1] + points.shape)
        positions[..., 0] = axis[0] + m * rx
        positions[..., 1] = axis[1] + m * ry
        positions[..., 2] = points[None, :, 2] + climb * s
        first = np.empty_like(positions)
        first[..., 0] = growth * rx + m * angle * px
        first[..., 1] = growth * ry + m * angle * py
        first[..., 2] = climb
        second = np.zeros_like(positions)
        second[..., 0] = 2.0 * growth * angle * px - m * angle ** 2 * rx
        second[..., 1] = 2.0 * growth * angle * py - m * angle ** 2 * ry
        return positions, first, second

    reference = _path_reference(path, limits, dt, duration, rise_time)
    reference.positions[0] = points
    return reference
