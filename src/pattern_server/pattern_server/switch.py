"""One formation switch, from the request's fields to assigned goals (no rclpy).

The node converts the SwitchFormation request and its pose bookkeeping to plain values and
calls :func:`resolve_positions` and :func:`plan_switch`; every refusal is a :class:`Refused`
whose message is meant for the person who asked.

Static patterns (:data:`STATIC`) fill a shape with goals (:func:`pattern_server.shapes.
static_goals`) and assign them (:func:`pattern_server.assignment.assign`). Dynamic patterns
(:data:`DYNAMIC`) move the current formation (the last goals, else the current positions):
each drone's goal is its own place in that formation and its reference starts there.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from formation_core import separation
from formation_core.model import Limits, Room, Vehicle, SMOOTH_DT
from pattern_server import assignment, dynamic, shapes

KIND_STATIC = 0
KIND_DYNAMIC = 1

#: name -> (kind, one-line description), in the order ListPatterns shows them.
PATTERNS = {
    'circle': (KIND_STATIC, 'goals spread uniformly in a disc (64-gon) of radius 3.5 m x scale'),
    'rectangle': (KIND_STATIC, 'goals spread uniformly in a 3:2 rectangle, long side along x'),
    'octagon': (KIND_STATIC, 'goals spread uniformly in a regular octagon (convex)'),
    'pentagram': (KIND_STATIC, 'goals spread uniformly in a regular pentagram (concave)'),
    'heart': (KIND_STATIC, 'goals spread uniformly in a heart, tip towards -y'),
    'polygon': (KIND_STATIC, 'goals spread uniformly in the request polygon (m, pattern plane)'),
    'rotation': (KIND_DYNAMIC, 'the current formation turned about its centre by angle '
                               '(default 240 deg), rest to rest'),
    'figure_eight': (KIND_DYNAMIC, 'the current formation flown once around a horizontal '
                                   'figure-eight along y (yaw turns it)'),
    'spiral': (KIND_DYNAMIC, 'the current formation turned one full turn while climbing and '
                             'widening by scale'),
}
STATIC = tuple(name for name, (kind, _) in PATTERNS.items() if kind == KIND_STATIC)
DYNAMIC = tuple(name for name, (kind, _) in PATTERNS.items() if kind == KIND_DYNAMIC)


class Refused(ValueError):
    """A switch request that cannot be served; the message says why, for a person."""


@dataclass(frozen=True)
class Settings:
    """What the node's parameters fix for every switch.

    Attributes
    ----------
    vehicle, limits, room
        Team vehicle, translational limits and room (formation_core.model).
    default_scale : float
        Scale of static shapes when the request says 0.
    default_height : float
        Height of a formation centred at the room centre (request centre (0, 0, 0)), m.
    rotation_angle : float
        Angle of a rotation when the request says 0, rad.
    angular_limits : tuple of 3 floats
        Paper angular limits w, alpha, jerk (rad/s, rad/s^2, rad/s^3) before the per-radius
        lowering of :func:`pattern_server.dynamic.rotation_limits`.
    figure_eight_size : tuple of 2 floats
        Largest (half_length, half_width) of the figure-eight at scale 0, m; scale s > 0 asks
        exactly s times this size.
    spiral_angle : float
        Turn of a spiral when the request's angle is 0, rad.
    spiral_climb : float
        Largest height change of a spiral, m (up when the room allows, else down).
    reference_dt : float
        Sample step of dynamic references, s.
    """

    vehicle: Vehicle = Vehicle()
    limits: Limits = Limits()
    room: Room = Room()
    default_scale: float = 1.0
    default_height: float = 3.0
    rotation_angle: float = math.radians(240.0)
    angular_limits: tuple = (0.4, 1.0, 1.0)
    figure_eight_size: tuple = (4.0, 1.5)
    spiral_angle: float = 2.0 * math.pi
    spiral_climb: float = 1.0
    reference_dt: float = SMOOTH_DT


@dataclass(frozen=True)
class Request:
    """The fields of a SwitchFormation request (see the .srv for units).

    Attributes
    ----------
    pattern : str
        Pattern name (one of ``PATTERNS``).
    polygon : numpy.ndarray, shape (k, 3)
        Vertices (x, y) in the pattern plane, m, for ``pattern == 'polygon'``; z ignored.
    scale : float
        Pattern size multiplier; 0 = the pattern's default.
    center : tuple of 3 floats
        Formation centre, m, world ENU; (0, 0, 0) = the room centre.
    yaw : float
        Rotation of the pattern about the vertical axis, rad.
    tilt : float
        Tilt of the pattern plane about its x axis, rad.
    assignment : str
        ``'hungarian'`` or ``'labelled'``; empty = hungarian.
    arrival_time : float
        Requested transition time, s; 0 = as fast as possible.
    angle : float
        Rotation patterns: angle to turn, rad (0 = default).
    duration : float
        Dynamic patterns: length of the motion, s (0 = default).
    """

    pattern: str
    polygon: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    scale: float = 0.0
    center: tuple = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    tilt: float = 0.0
    assignment: str = ''
    arrival_time: float = 0.0
    angle: float = 0.0
    duration: float = 0.0


@dataclass(frozen=True)
class Plan:
    """An accepted switch, ready to publish.

    Attributes
    ----------
    pattern : str
    kind : int
        KIND_STATIC or KIND_DYNAMIC.
    assignment : str
        'hungarian' or 'labelled' (dynamic patterns are always labelled).
    starts, goals : numpy.ndarray, shape (n, 3)
        Current positions and assigned goals, drone i in row i, m.
    reference : pattern_server.dynamic.Reference or None
        Dynamic patterns: the motion after the goals, first sample == goals.
    min_separation : float
        Smallest horizontal distance among vertically overlapping pairs over the goals (and
        the reference), m; inf when no pair overlaps vertically.
    summary : str
        One line for PlanStatus and logs.
    """

    pattern: str
    kind: int
    assignment: str
    starts: np.ndarray
    goals: np.ndarray
    reference: object
    min_separation: float
    summary: str

    @property
    def final(self):
        """Where the team ends up hovering: the goals, or the end of the reference."""
        return self.goals if self.reference is None else self.reference.final


def _check_finite(request):
    numbers = {'scale': request.scale, 'yaw': request.yaw, 'tilt': request.tilt,
               'arrival_time': request.arrival_time, 'angle': request.angle,
               'duration': request.duration}
    for axis, value in zip('xyz', request.center):
        numbers[f'center.{axis}'] = value
    for name, value in numbers.items():
        if not math.isfinite(value):
            raise Refused(f'field {name} is {value}: every number in the request must be '
                          'finite')
    polygon = np.asarray(request.polygon, dtype=float)
    bad = ~np.all(np.isfinite(polygon), axis=-1) if polygon.size else np.zeros(0, bool)
    if np.any(bad):
        raise Refused(f'polygon vertex {int(np.flatnonzero(bad)[0])} is not finite: every '
                      'number in the request must be finite')
    for name in ('scale', 'arrival_time', 'duration'):
        if numbers[name] < 0:
            raise Refused(f'field {name} must not be negative, got {numbers[name]:g}')


def validate(request):
    """Refuse a request whose fields are malformed (before looking at the team).

    Parameters
    ----------
    request : Request
        The request's fields.

    Returns
    -------
    str
        The assignment method to use.
    """
    if request.pattern not in PATTERNS:
        raise Refused(f'unknown pattern {request.pattern!r}; known patterns: '
                      f'{", ".join(PATTERNS)}')
    _check_finite(request)
    polygon = np.asarray(request.polygon, dtype=float)
    if request.pattern == 'polygon':
        if len(polygon) < 3:
            raise Refused(f'pattern polygon needs at least 3 vertices in polygon, got '
                          f'{len(polygon)}')
        try:
            shapes.check_polygon(polygon[:, :2])
        except ValueError as error:
            raise Refused(str(error)) from None
    elif len(polygon):
        raise Refused(f'polygon vertices were given but the pattern is {request.pattern!r}; '
                      "use pattern 'polygon' to fly them")
    method = request.assignment or 'hungarian'
    if method not in assignment.METHODS:
        raise Refused(f'unknown assignment {request.assignment!r}; use hungarian or labelled')
    return method


def robust_position(samples):
    """Where a drone is from its recent noisy poses: the per-axis median, m.

    Parameters
    ----------
    samples : sequence of (x, y, z)
        Recent finite poses (a UWB-like sensor: about 0.1 m noise and rare outliers).
    """
    samples = np.asarray(samples, dtype=float).reshape(-1, 3)
    if len(samples) == 0:
        raise ValueError('robust_position needs at least one pose')
    return tuple(float(v) for v in np.median(samples, axis=0))


def resolve_positions(names, poses, fallback, now, pose_timeout, hold_tolerance=0.0):
    """Current position of every drone: its fresh pose, else its last goal.

    A drone whose pose is within ``hold_tolerance`` of its last goal is taken to be holding
    that goal (its controller is), and the goal is used: the previous plan verified it, while
    the measured pose carries sensor noise that could put two holding drones apparently
    closer than the separation rule allows.

    Parameters
    ----------
    names : sequence of str
        The team, in order.
    poses : dict
        name -> (receipt time s, (x, y, z) m) of the latest finite pose (or a robust estimate
        of the latest poses, see :func:`robust_position`).
    fallback : dict
        name -> (x, y, z) of the last goals (where the drone was sent), m.
    now : float
        Current time, s (same clock as the receipt times).
    pose_timeout : float
        Largest pose age, s.
    hold_tolerance : float
        m; 0 always uses the pose.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
    """
    rows, stale, unknown = [], [], []
    for name in names:
        if name in poses:
            stamp, position = poses[name]
            age = now - stamp
            if age > pose_timeout:
                stale.append(f'{name} (last pose {age:.1f} s ago)')
            if name in fallback and math.dist(position, fallback[name]) <= hold_tolerance:
                position = fallback[name]
            rows.append(position)
        elif name in fallback:
            rows.append(fallback[name])
        else:
            unknown.append(name)
            rows.append((math.nan,) * 3)
    if stale:
        raise Refused(f'{", ".join(stale)} dropped out: no pose within pose_timeout '
                      f'{pose_timeout:g} s; land or recover it before switching')
    if unknown:
        raise Refused(f'no known position for {", ".join(unknown)}: no pose has arrived on '
                      f'/<drone>/uwb/pose and no goal was sent before')
    return np.asarray(rows, dtype=float).reshape(-1, 3)


def check_vehicles(names, states, now, state_timeout):
    """Refuse a switch that a drone's autopilot cannot fly.

    Only drones with a reported vehicle state are judged (a team flown without the MAVLink
    bridge reports none): the last report must be fresh, say the link is up and say the
    vehicle accepts setpoints (armed, in GUIDED/OFFBOARD, in the air).

    Parameters
    ----------
    names : sequence of str
        The team, in order.
    states : dict
        name -> (receipt time s, connected, accepting_setpoints, detail) of the latest vehicle
        state; ``detail`` is a short text for the operator (mode, armed, landed state).
    now : float
        Current time, s (same clock as the receipt times).
    state_timeout : float
        Largest age of a vehicle state, s.

    Raises
    ------
    Refused
        Naming every drone that cannot fly the switch and why.
    """
    problems = []
    for name in names:
        if name not in states:
            continue
        received, connected, accepting, detail = states[name]
        age = now - received
        if age > state_timeout:
            problems.append(f'{name} (no vehicle state for {age:.1f} s: is mavlink_bridge '
                            'running?)')
        elif not connected:
            problems.append(f'{name} (MAVLink link lost)')
        elif not accepting:
            problems.append(f'{name} (not accepting setpoints: {detail})')
    if problems:
        raise Refused(f'{", ".join(problems)} cannot fly a switch; recover or land it first')


def check_health(names, health, now, health_timeout):
    """Refuse a switch while the supervisor says a drone is unhealthy, or says nothing.

    Parameters
    ----------
    names : sequence of str
        The team, in order.
    health : tuple or None
        ``(receipt time s, {name: (healthy, problem)})`` of the supervisor's last TeamHealth,
        or None when none arrived.
    now : float
        Current time, s (same clock as the receipt time).
    health_timeout : float
        Largest age of the health report, s.

    Raises
    ------
    Refused
        Naming every unhealthy drone and why, or saying the supervisor is silent.
    """
    if health is None:
        raise Refused('no health report from the supervisor (is it running? start it with '
                      'scripts/supervisor CONFIG): switches wait until every drone is known '
                      'to be healthy')
    received, drones = health
    age = now - received
    if age > health_timeout:
        raise Refused(f"the supervisor's last health report is {age:.1f} s old (is it still "
                      'running?): switches wait until every drone is known to be healthy')
    problems = []
    for name in names:
        healthy, problem = drones.get(name, (False, 'not supervised (not in its team)'))
        if not healthy:
            problems.append(f'{name} ({problem})')
    if problems:
        raise Refused(f'unhealthy: {"; ".join(problems)}; recover it before switching')


def _center(request, settings):
    if any(request.center):
        return np.asarray(request.center, dtype=float)
    room_center = settings.room.center
    return np.array([room_center[0], room_center[1], settings.default_height])


def _static(request, method, starts, settings):
    names_n = len(starts)
    scale = request.scale or settings.default_scale
    shape = request.pattern
    if shape == 'polygon':
        shape = np.asarray(request.polygon, dtype=float)[:, :2]
    vehicle = settings.vehicle
    try:
        goals = shapes.static_goals(shape, names_n, scale=scale,
                                    center=_center(request, settings), yaw=request.yaw,
                                    tilt=request.tilt, radius=vehicle.radius,
                                    half_height=vehicle.half_height, room=settings.room)
    except ValueError as error:
        raise Refused(str(error)) from None
    order = assignment.assign(starts, goals, method)
    goals = goals[order]
    closest = separation.min_horizontal_separation(goals, vehicle.half_height)
    summary = (f'{request.pattern}: {names_n} goals at scale {scale:g}, {method} assignment, '
               f'closest pair {closest:.2f} m apart horizontally')
    return Plan(request.pattern, KIND_STATIC, method, starts, goals, None, closest, summary)


def _conflict(positions, names, vehicle):
    """First (sample, i, j) that breaks the cylinder rule in (N, n, 3) positions, or None."""
    positions = np.asarray(positions, dtype=float)
    if positions.ndim == 2:
        positions = positions[None]
    for k, sample in enumerate(positions):
        if not separation.is_safe(sample, vehicle.radius, vehicle.half_height):
            bad, i, j = separation.conflict_mask(sample, vehicle.radius, vehicle.half_height)
            first = int(np.flatnonzero(bad)[0])
            return k, names[i[first]], names[j[first]]
    return None


def _outside(positions, names, room, radius):
    """First (sample, name) outside the room in (N, n, 3) positions, or None."""
    fits = room.fits(positions, radius)
    if np.all(fits):
        return None
    k, i = np.argwhere(~fits)[0]
    return int(k), names[int(i)]


def _room_scale(base, offsets, room, radius):
    """Largest factor f <= 1 with ``base + f * offsets`` inside the room (both (N, n, 3))."""
    def fits(factor):
        return bool(np.all(room.fits(base + factor * offsets, radius)))

    if fits(1.0):
        return 1.0
    low, high = 0.0, 1.0
    for _ in range(40):
        middle = 0.5 * (low + high)
        if fits(middle):
            low = middle
        else:
            high = middle
    return low


def _figure_eight(request, formation, settings):
    radius = settings.vehicle.radius
    cap_length, cap_width = settings.figure_eight_size
    yaw = request.yaw
    s = np.linspace(0.0, 1.0, 721)[:, None, None]
    cos, sin = math.cos(yaw), math.sin(yaw)
    long_axis = np.array([-sin, cos, 0.0])
    wide_axis = np.array([cos, sin, 0.0])
    along = np.sin(2 * np.pi * s) * long_axis
    across = np.sin(4 * np.pi * s) * wide_axis
    base = np.broadcast_to(formation, (len(s),) + formation.shape)
    if request.scale > 0:
        length, width = cap_length * request.scale, cap_width * request.scale
        factor = _room_scale(base, length * along + width * across, settings.room, radius)
        if factor < 1.0:
            raise Refused(f'the figure-eight at scale {request.scale:g} ({2 * length:.2f} x '
                          f'{2 * width:.2f} m) takes the formation out of the room; the '
                          f'largest scale that fits is {request.scale * factor:.3g}')
    else:
        length = cap_length * _room_scale(base, cap_length * along, settings.room, radius)
        width = cap_width * _room_scale(base, cap_width * across, settings.room, radius)
        factor = _room_scale(base, length * along + width * across, settings.room, radius)
        length, width = factor * length, factor * width
        if length < 0.5 or width < 0.2:
            raise Refused(f'no room for a figure-eight: the room leaves the formation '
                          f'{length:.2f} m along and {width:.2f} m across the eight (0.5 m and '
                          '0.2 m needed); make the formation smaller or move it')
    duration = request.duration or None
    try:
        reference = dynamic.figure_eight_reference(
            formation, length, width, yaw, settings.limits, settings.reference_dt, duration)
    except ValueError as error:
        raise Refused(f'figure-eight: {error}') from None
    return reference, f'figure-eight {2 * length:.2f} x {2 * width:.2f} m'


def _spiral(request, formation, settings):
    radius = settings.vehicle.radius
    angle = request.angle or settings.spiral_angle
    expansion = request.scale or 1.0
    room = settings.room
    z_low, z_high = formation[:, 2].min(), formation[:, 2].max()
    up, down = room.z_max - z_high, z_low - room.z_min
    climb = min(settings.spiral_climb, up) if up >= down else -min(settings.spiral_climb, down)
    duration = request.duration or None
    try:
        reference = dynamic.spiral_reference(formation, angle, climb, expansion,
                                             limits=settings.limits,
                                             dt=settings.reference_dt, duration=duration)
    except ValueError as error:
        raise Refused(f'spiral: {error}') from None
    outside = _outside(reference.positions, list(range(len(formation))), room, radius)
    if outside is not None:
        # find the widest expansion that stays inside, for the message
        low, high = 0.0, expansion
        for _ in range(30):
            middle = 0.5 * (low + high)
            trial = dynamic.spiral_reference(formation, angle, climb, max(middle, 1e-3),
                                             limits=settings.limits, dt=0.25)
            if _outside(trial.positions, list(range(len(formation))), room, radius) is None:
                low = middle
            else:
                high = middle
        hint = (f'; the largest scale (expansion) that fits is {low:.3g}' if low > 1e-3
                else '; no expansion keeps it inside: move the formation away from the walls')
        raise Refused(f'the spiral (scale {expansion:g}) takes the formation out of the room'
                      + hint)
    return reference, (f'spiral {math.degrees(angle):.0f} deg, climb {climb:+.2f} m, '
                       f'expansion {expansion:g}')


def _rotation(request, formation, settings):
    angle = request.angle or settings.rotation_angle
    w_max, a_max, j_max = settings.angular_limits
    axis = formation[:, :2].mean(axis=0)
    spread = float(np.max(np.hypot(*(formation[:, :2] - axis).T)))
    w, a, j = dynamic.rotation_limits(spread, settings.limits, w_max, a_max, j_max)
    try:
        reference = dynamic.rotation_reference(
            formation, angle, axis, settings.limits, w_max, a_max, j_max,
            settings.reference_dt, request.duration or None)
    except ValueError as error:
        raise Refused(f'rotation: {error}') from None
    return reference, (f'rotation {math.degrees(angle):.0f} deg about ({axis[0]:.2f}, '
                       f'{axis[1]:.2f}), angular limits {w:.2f} rad/s, {a:.2f} rad/s^2, '
                       f'{j:.2f} rad/s^3')


def _dynamic(request, names, starts, formation, settings):
    vehicle, room = settings.vehicle, settings.room
    formation = starts if formation is None else np.asarray(formation, dtype=float)
    conflict = _conflict(formation, names, vehicle)
    if conflict is not None:
        raise Refused(f'the current formation is not safe to move: {conflict[1]} and '
                      f'{conflict[2]} break the separation rule; switch to a static pattern '
                      'first')
    outside = _outside(formation[None], names, room, vehicle.radius)
    if outside is not None:
        raise Refused(f'the current formation is not inside the room: {outside[1]} is closer '
                      f'than {vehicle.radius:g} m to a wall; switch to a static pattern first')
    builder = {'rotation': _rotation, 'figure_eight': _figure_eight, 'spiral': _spiral}
    reference, what = builder[request.pattern](request, formation, settings)
    outside = _outside(reference.positions, names, room, vehicle.radius)
    if outside is not None:
        k, name = outside
        raise Refused(f'the {request.pattern} takes {name} out of the room after '
                      f'{k * reference.dt:.1f} s (x, y must stay {vehicle.radius:g} m from the '
                      'walls); make the formation smaller or move it')
    conflict = _conflict(reference.positions, names, vehicle)
    if conflict is not None:
        k, a, b = conflict
        raise Refused(f'the {request.pattern} brings {a} and {b} too close after '
                      f'{k * reference.dt:.1f} s')
    try:
        found = dynamic.check_limits(reference, settings.limits)
    except ValueError as error:
        raise Refused(f'the {request.pattern}: {error}') from None
    closest = separation.min_horizontal_separation(reference.positions, vehicle.half_height)
    summary = (f'{what}: {len(names)} drones, {reference.duration:.1f} s, peaks '
               f'{found["max_speed_h"]:.2f} m/s, {found["max_accel_h"]:.2f} m/s^2 horizontal, '
               f'closest pair {closest:.2f} m')
    goals = reference.positions[0].copy()
    return Plan(request.pattern, KIND_DYNAMIC, 'labelled', starts, goals, reference, closest,
                summary)


def plan_switch(request, names, starts, formation=None, settings=Settings()):
    """Goals (and, for dynamic patterns, references) of one switch.

    Parameters
    ----------
    request : Request
        The asked switch.
    names : sequence of str
        The team, in order.
    starts : array_like, shape (n, 3)
        Current positions (:func:`resolve_positions`), m.
    formation : array_like, shape (n, 3), optional
        Where the last accepted switch left the team (its goals, or the end of its reference);
        dynamic patterns move it, or ``starts`` when there is none.
    settings : Settings

    Returns
    -------
    Plan

    Raises
    ------
    Refused
        With a message for the operator.
    """
    method = validate(request)
    starts = np.asarray(starts, dtype=float).reshape(-1, 3)
    if len(starts) != len(names):
        raise Refused(f'{len(starts)} positions for {len(names)} drones')
    if PATTERNS[request.pattern][0] == KIND_STATIC:
        return _static(request, method, starts, settings)
    return _dynamic(request, list(names), starts, formation, settings)
