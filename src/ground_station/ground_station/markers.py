"""What the operator sees of the team, as plain marker descriptions (no rclpy).

:func:`team_markers` turns the team state (names, positions, health, vehicle size, planned
trajectories, goals, room) into a list of :class:`MarkerSpec`: plain data that a viewer can
draw, with a stable ``(namespace, id)`` key per item. :func:`marker_array` converts that list
to a ``visualization_msgs/MarkerArray`` in frame ``world`` (what RViz2 and Foxglove render),
with DELETE entries for keys that were drawn before and are gone now; ``markers_node`` publishes
it on ``formation_core.topics.MARKERS``.

What is drawn (namespace: one marker per drone, id = the drone's index in ``names``, unless
noted):

=============  =================  ==========================================================
namespace      kind               what
=============  =================  ==========================================================
``drones``     ``cylinder``       the drone's cylinder of the separation rule: radius r,
                                  height 2 h, centred on its position, coloured by health
``names``      ``text``           its name (and its health when not ``ok``) above it
``paths``      ``line_strip``     its planned trajectory (the current TrajectorySet),
                                  sampled every ``path_dt`` s with ``formation_core.bspline``
``goals``      ``sphere``         its current goal
``room``       ``line_list``      the room's 12 edges (id 0)
``conflicts``  ``line_list``      a red segment between every pair closer than the safety
                                  distance (``formation_core.separation``, the cylinder rule
                                  with the vehicles' own radius and half-height) (id 0)
=============  =================  ==========================================================

Health is one of :data:`HEALTH_STATES`; :func:`drone_health` derives it from what the
supervisor publishes. Positions are metres in the world frame (ENU).
"""

from dataclasses import dataclass
import math

import numpy as np

from formation_core import separation
from formation_core.bspline import BSplineCurve
from formation_core.model import Room
from formation_core.topics import WORLD_FRAME

#: The health a drone is drawn with, and its colour (RGBA, 0..1).
HEALTH_COLOURS = {
    'ok': (0.15, 0.75, 0.25, 0.6),        # green: healthy, flying or ready
    'holding': (1.0, 0.65, 0.0, 0.6),     # amber: healthy, its plan stopped by a team hold
    'lost': (0.9, 0.1, 0.1, 0.7),         # red: the supervisor calls it unhealthy
    'unknown': (0.55, 0.55, 0.55, 0.5),   # grey: no (fresh) word from the supervisor
}
HEALTH_STATES = tuple(HEALTH_COLOURS)
#: Colours of the other markers (RGBA).
TEXT_COLOUR = (1.0, 1.0, 1.0, 1.0)
PATH_COLOUR = (0.2, 0.55, 1.0, 0.9)
GOAL_COLOUR = (0.85, 0.3, 0.95, 0.9)
ROOM_COLOUR = (0.7, 0.7, 0.7, 0.8)
CONFLICT_COLOUR = (1.0, 0.0, 0.0, 1.0)
#: Sizes, m: text height, line widths, goal sphere diameter.
TEXT_HEIGHT = 0.3
PATH_WIDTH = 0.04
ROOM_WIDTH = 0.03
CONFLICT_WIDTH = 0.1
GOAL_DIAMETER = 0.25
#: Most points of one path (a longer trajectory is sampled more coarsely).
MAX_PATH_POINTS = 1000

KINDS = ('cylinder', 'text', 'line_strip', 'line_list', 'sphere')
#: Namespaces that change only with a new plan, goals or room (most of the points): a
#: publisher may send them less often than the drones, with a longer lifetime.
STATIC_NAMESPACES = ('paths', 'goals', 'room')


@dataclass(frozen=True)
class MarkerSpec:
    """One thing to draw, in the world frame.

    Attributes
    ----------
    ns : str
        Namespace (see the module docstring).
    id : int
        Id within the namespace; ``(ns, id)`` is stable from one update to the next.
    kind : str
        One of :data:`KINDS`.
    position : tuple of 3 float
        Centre of a cylinder, sphere or text, m (``(0, 0, 0)`` for lines, whose points are
        absolute).
    scale : tuple of 3 float
        Cylinder and sphere: diameters x, y and height z, m; text: ``(0, 0, height)``; lines:
        ``(width, 0, 0)``.
    colour : tuple of 4 float
        RGBA, 0..1.
    points : numpy.ndarray, shape (k, 3), or None
        Lines: the points (a strip: consecutive points joined; a list: pairs of points).
    text : str
        Text markers: what they say.
    drone : str
        The drone it belongs to ('' for the room and the conflicts).
    """

    ns: str
    id: int
    kind: str
    position: tuple = (0.0, 0.0, 0.0)
    scale: tuple = (1.0, 1.0, 1.0)
    colour: tuple = (1.0, 1.0, 1.0, 1.0)
    points: np.ndarray = None
    text: str = ''
    drone: str = ''

    @property
    def key(self):
        """``(ns, id)``."""
        return (self.ns, self.id)


def drone_health(healthy, held=False):
    """The health a drone is drawn with.

    Parameters
    ----------
    healthy : bool or None
        The supervisor's ``DroneHealth.healthy`` for it; None when there is no fresh
        TeamHealth (no supervisor, or it went silent).
    held : bool
        The team's current plan was stopped by a team hold (the ``held`` of ``formation
        status``): the drones hover where the hold left them.

    Returns
    -------
    str
        ``'unknown'``, ``'lost'``, ``'holding'`` or ``'ok'``, in that order of precedence.
    """
    if healthy is None:
        return 'unknown'
    if not healthy:
        return 'lost'
    return 'holding' if held else 'ok'


def plan_held(hold_switch_id, hold_stamp, plan_switch_id, plan_start, plan_duration):
    """True when a team hold stopped (or cancelled) the plan: what ``formation status`` says.

    A hold covers every switch up to its ``switch_id``; one ordered after the plan ended
    stopped nothing. Arguments are None when there is no hold or no plan (then False).
    Times in seconds on one clock.

    Parameters
    ----------
    hold_switch_id : int or None
        The hold's switch id.
    hold_stamp : float or None
        When the hold was ordered, s.
    plan_switch_id : int or None
        The plan's switch id.
    plan_start : float or None
        Start of the plan, s.
    plan_duration : float or None
        Length of the plan, s.
    """
    if hold_switch_id is None or plan_switch_id is None:
        return False
    return plan_switch_id <= hold_switch_id and hold_stamp < plan_start + plan_duration


def path_points(trajectory, dt):
    """A trajectory as the points of its drawn path, sampled at :func:`path_times`.

    Parameters
    ----------
    trajectory : formation_core.bspline.BSplineCurve or (knots, control_points, degree)
        Seconds from the plan's start, m (3-D).
    dt : float
        Sampling step, s.

    Returns
    -------
    numpy.ndarray, shape (k, 3)
        Positions, m; the first is the trajectory's start, the last its end.
    """
    if not isinstance(trajectory, BSplineCurve):
        knots, control_points, degree = trajectory
        trajectory = BSplineCurve(knots, control_points, degree)
    if trajectory.dimension != 3:
        raise ValueError('a trajectory must be 3-D')
    return trajectory.evaluate(path_times(trajectory, dt))


def path_times(curve, dt):
    """Sample times of a drawn path: ``start, start + dt, ...`` and the end, s.

    At most :data:`MAX_PATH_POINTS` (``dt`` grows for a long trajectory).

    Parameters
    ----------
    curve : formation_core.bspline.BSplineCurve
        The trajectory.
    dt : float
        Wanted spacing of the samples, s, positive.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f'path_dt must be a positive number of seconds, got {dt!r}')
    dt = max(float(dt), curve.duration / (MAX_PATH_POINTS - 1))
    times = curve.start + dt * np.arange(int(math.floor(curve.duration / dt + 1e-9)) + 1)
    if curve.end - times[-1] > 1e-9:
        times = np.append(times, curve.end)
    return times


def room_edges(room):
    """The 12 edges of the room box as 24 points (pairs), m.

    Parameters
    ----------
    room : formation_core.model.Room
        The room, m, world ENU.
    """
    x0, x1, y0, y1, z0, z1 = room.bounds
    corners = np.array([[x, y, z] for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)])
    # corner index bits: x = 1, y = 2, z = 4; an edge joins corners one bit apart
    edges = [(a, a | bit) for bit in (1, 2, 4) for a in range(8) if not a & bit]
    return np.array([corners[k] for edge in edges for k in edge])


def _per_drone(value, names, what):
    if np.ndim(value) == 0:
        value = float(value)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f'{what} must be a positive number of metres, got {value!r}')
        return {name: value for name in names}
    values = [float(v) for v in value]
    if len(values) != len(names):
        raise ValueError(f'{what} needs one value per drone ({len(names)}), got {len(values)}')
    if not all(math.isfinite(v) and v > 0 for v in values):
        raise ValueError(f'{what} must be positive numbers of metres, got {values}')
    return dict(zip(names, values))


def _point(value, what):
    if value is None:
        return None
    point = np.asarray(value, dtype=float).reshape(-1)
    if point.shape != (3,):
        raise ValueError(f'{what} must be 3 coordinates, got {value!r}')
    return point if np.all(np.isfinite(point)) else None


def team_markers(names, positions, health=None, radius=0.75, half_height=1.0,
                 trajectories=None, goals=None, room=None, path_dt=0.2):
    """Everything to draw for the team, as :class:`MarkerSpec` (see the module docstring).

    Parameters
    ----------
    names : sequence of str
        The team in order; a drone's ids are its index here (stable while the team is).
    positions : dict
        Drone name -> position, array_like of shape (3,), m, world ENU. A drone without a
        position (missing, None or not finite) gets no cylinder, name or conflict segment.
    health : dict, optional
        Drone name -> one of :data:`HEALTH_STATES` (missing: ``'unknown'``).
    radius, half_height : float or sequence of float
        The vehicles' own cylinder (the team config's ``vehicle``, not the planning radius),
        m: one value for the team, or one per drone in ``names`` order.
    trajectories : dict, optional
        Drone name -> its planned trajectory: a ``formation_core.bspline.BSplineCurve`` or
        ``(knots, control_points, degree)`` (seconds from the plan's start, m), drawn whole,
        sampled every ``path_dt`` s and at its end (:func:`path_points`); or those points
        already sampled, a numpy array of shape (k, 3) (a caller that draws one plan many
        times samples it once).
    goals : dict, optional
        Drone name -> its current goal, array_like of shape (3,), m.
    room : formation_core.model.Room or sequence of 6 float, optional
        The flight volume (``x0, x1, y0, y1, z0, z1``); not drawn when None.
    path_dt : float
        Sampling step of the drawn paths, s.

    Returns
    -------
    list of MarkerSpec
        Keys unique; drones in ``names`` order, then the room and the conflicts.

    Raises
    ------
    ValueError
        Duplicate names, an unknown health, a bad size, a position or goal that is not 3
        coordinates, or a malformed trajectory.
    """
    names = list(names)
    if len(set(names)) != len(names):
        raise ValueError(f'drone names must be unique, got {names}')
    health = dict(health or {})
    for name, state in health.items():
        if state not in HEALTH_COLOURS:
            raise ValueError(f'health of {name} must be one of {", ".join(HEALTH_STATES)}, '
                             f'got {state!r}')
    radii = _per_drone(radius, names, 'radius')
    half_heights = _per_drone(half_height, names, 'half_height')
    trajectories = trajectories or {}
    goals = goals or {}
    specs = []
    placed = []   # (index, name, position) of drones with a position
    for index, name in enumerate(names):
        position = _point(positions.get(name), f'position of {name}')
        if position is not None:
            placed.append((index, name, position))
            state = health.get(name, 'unknown')
            r, h = radii[name], half_heights[name]
            specs.append(MarkerSpec('drones', index, 'cylinder', tuple(position),
                                    (2.0 * r, 2.0 * r, 2.0 * h), HEALTH_COLOURS[state],
                                    drone=name))
            label = name if state == 'ok' else f'{name} ({state})'
            above = (position[0], position[1], position[2] + h + 0.5 * TEXT_HEIGHT)
            specs.append(MarkerSpec('names', index, 'text', tuple(float(v) for v in above),
                                    (0.0, 0.0, TEXT_HEIGHT), TEXT_COLOUR, text=label,
                                    drone=name))
        trajectory = trajectories.get(name)
        if trajectory is not None:
            if isinstance(trajectory, np.ndarray) and trajectory.ndim == 2:
                if trajectory.shape[1] != 3 or len(trajectory) < 2:
                    raise ValueError(f'the path of {name} must be (k >= 2, 3) points, got '
                                     f'shape {trajectory.shape}')
                points = trajectory
            else:
                try:
                    points = path_points(trajectory, path_dt)
                except ValueError as error:
                    raise ValueError(f'the trajectory of {name}: {error}') from None
            specs.append(MarkerSpec('paths', index, 'line_strip', scale=(PATH_WIDTH, 0.0, 0.0),
                                    colour=PATH_COLOUR, points=points, drone=name))
        goal = _point(goals.get(name), f'goal of {name}')
        if goal is not None:
            specs.append(MarkerSpec('goals', index, 'sphere', tuple(goal),
                                    (GOAL_DIAMETER,) * 3, GOAL_COLOUR, drone=name))
    if room is not None:
        room = room if isinstance(room, Room) else Room.from_bounds(room)
        specs.append(MarkerSpec('room', 0, 'line_list', scale=(ROOM_WIDTH, 0.0, 0.0),
                                colour=ROOM_COLOUR, points=room_edges(room)))
    where = {name: position for _, name, position in placed}
    pairs = conflict_pairs(placed, radii, half_heights)
    if pairs:
        points = np.array([where[name] for pair in pairs for name in pair])
        specs.append(MarkerSpec('conflicts', 0, 'line_list', scale=(CONFLICT_WIDTH, 0.0, 0.0),
                                colour=CONFLICT_COLOUR, points=points))
    return specs


def conflict_pairs(placed, radii, half_heights):
    """The pairs closer than the safety distance: ``separation.conflict_mask`` on the positions.

    Parameters
    ----------
    placed : list of (index, name, position)
    radii, half_heights : dict
        Drone name -> its own radius and half-height, m.

    Returns
    -------
    list of (str, str)
        Drone name pairs in team order.
    """
    if len(placed) < 2:
        return []
    points = np.array([position for _, _, position in placed])
    r = np.array([radii[name] for _, name, _ in placed])
    h = np.array([half_heights[name] for _, name, _ in placed])
    # only pairs within the largest reach can conflict (a k-d tree, for large teams)
    pairs = separation.candidate_pairs(points, 2.0 * float(np.max(r)))
    conflict, i, j = separation.conflict_mask(points, r, h, pairs)
    return [(placed[a][1], placed[b][1]) for a, b in zip(i[conflict], j[conflict])]


def keys(specs):
    """The ``(ns, id)`` keys of ``specs``, as a set.

    Parameters
    ----------
    specs : iterable of MarkerSpec
        The marker specs.
    """
    return {spec.key for spec in specs}


# visualization_msgs -------------------------------------------------------------------------
def marker_array(specs, stamp, lifetime=1.0, previous=(), frame_id=WORLD_FRAME,
                 delete_all=False, cache=None):
    """``specs`` as a ``visualization_msgs/MarkerArray`` (message classes only, no rclpy).

    Parameters
    ----------
    specs : list of MarkerSpec
    stamp : builtin_interfaces/Time
        Header stamp of every marker.
    lifetime : float
        Seconds each marker lives unless refreshed (0: forever), so the markers of a
        publisher that died fade.
    previous : iterable of (ns, id)
        Keys drawn by the last array: those missing from ``specs`` get a DELETE.
    frame_id : str
        Frame of every marker (``world``).
    delete_all : bool
        Start with a DELETEALL (clears what an earlier publisher left).
    cache : dict, optional
        Kept by a caller that converts again and again (a node at 10 Hz): the Marker of each
        key is reused and updated in place, and its points are converted again only when they
        changed (building geometry_msgs/Point objects is most of the cost). Markers of keys no
        longer drawn leave it. The array returned then shares those Marker objects: publish
        (serialize) it before the next call.

    Returns
    -------
    visualization_msgs.msg.MarkerArray
    """
    # imported here: the description above needs no ROS package at all
    from builtin_interfaces.msg import Duration
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    if not (math.isfinite(lifetime) and lifetime >= 0):
        raise ValueError(f'lifetime must be zero or more seconds, got {lifetime!r}')
    types = {'cylinder': Marker.CYLINDER, 'text': Marker.TEXT_VIEW_FACING,
             'line_strip': Marker.LINE_STRIP, 'line_list': Marker.LINE_LIST,
             'sphere': Marker.SPHERE}
    sec = int(lifetime)
    life = Duration(sec=sec, nanosec=int(round((lifetime - sec) * 1e9)))
    cache = {} if cache is None else cache
    array = MarkerArray()
    if delete_all:
        marker = Marker(action=Marker.DELETEALL)
        marker.header.stamp, marker.header.frame_id = stamp, frame_id
        array.markers.append(marker)
    current = set()
    for spec in specs:
        key = spec.key
        current.add(key)
        marker, points = cache.get(key, (None, None))
        if marker is None or marker.type != types[spec.kind]:
            marker, points = Marker(ns=spec.ns, id=int(spec.id), type=types[spec.kind],
                                    action=Marker.ADD, frame_locked=False), None
            marker.pose.orientation.w = 1.0
        marker.header.stamp, marker.header.frame_id = stamp, frame_id
        marker.lifetime, marker.text = life, spec.text
        position = marker.pose.position
        position.x, position.y, position.z = (float(v) for v in spec.position)
        marker.scale.x, marker.scale.y, marker.scale.z = (float(v) for v in spec.scale)
        marker.color = ColorRGBA(r=float(spec.colour[0]), g=float(spec.colour[1]),
                                 b=float(spec.colour[2]), a=float(spec.colour[3]))
        if spec.points is None:
            points = None
            marker.points = []
        else:
            new = np.asarray(spec.points, dtype=float)
            if points is None or points.shape != new.shape or not np.array_equal(points, new):
                points = new.copy()
                marker.points = [Point(x=px, y=py, z=pz) for px, py, pz in points.tolist()]
        cache[key] = (marker, points)
        array.markers.append(marker)
    for key in set(cache) - current:
        del cache[key]
    for ns, marker_id in sorted(set(previous) - current):
        marker = Marker(ns=ns, id=int(marker_id), action=Marker.DELETE)
        marker.header.stamp, marker.header.frame_id = stamp, frame_id
        array.markers.append(marker)
    return array
