"""A recorded flight as numpy arrays: what the report reads from a bag.

No rclpy. Times are seconds since the bag's first message (receive time), taken from each
message's header stamp (its receive time when the stamp is zero); positions m, velocities
m/s, accelerations m/s^2, world frame (ENU).

Per drone, the *actual* motion comes from the best source the bag has: simulator ground truth
(``topics.ground_truth``), else the autopilot's odometry (``topics.mavlink_odom``), else the
UWB poses (``topics.uwb_pose``, velocity by differentiation). Odometry twists are in the
``child_frame_id`` frame (the nav_msgs convention) and are rotated into the world frame by the
pose orientation, unless ``child_frame_id`` is empty or equals ``header.frame_id``.
"""

from dataclasses import dataclass, field
import re

import numpy as np
from scipy.spatial.transform import Rotation

from formation_core import topics
from formation_core.conversions import curves_from_set, stamp_seconds

#: Actual-motion sources, best first: (topic function, type, label).
ACTUAL_SOURCES = (
    (topics.ground_truth, 'nav_msgs/msg/Odometry', 'ground truth'),
    (topics.mavlink_odom, 'nav_msgs/msg/Odometry', 'MAVLink odometry'),
    (topics.uwb_pose, 'geometry_msgs/msg/PoseStamped', 'UWB pose'),
)
#: Per-drone topic functions a drone is recognised by.
DRONE_TOPICS = (topics.uwb_pose, topics.ground_truth, topics.setpoint_accel, topics.tracking,
                topics.mavlink_state, topics.mavlink_odom)


@dataclass
class Series:
    """Samples ``values[k]`` at times ``t[k]`` (s since the bag start), sorted, unique.

    Attributes
    ----------
    t : numpy.ndarray, shape (k,)
        Sample times, s since the bag start, increasing.
    values : numpy.ndarray, shape (k, width)
        The samples.
    """

    t: np.ndarray
    values: np.ndarray

    @classmethod
    def build(cls, times, values, width):
        """A :class:`Series` of samples in any order: sorted by time, repeated times dropped.

        Parameters
        ----------
        times : array_like, shape (k,)
            Sample times, s since the bag start.
        values : array_like
            The samples, reshaped to (k, width).
        width : int
            Columns per sample.
        """
        times = np.asarray(times, dtype=float)
        values = np.asarray(values, dtype=float).reshape(len(times), width)
        order = np.argsort(times, kind='stable')
        times, values = times[order], values[order]
        keep = np.concatenate([[True], np.diff(times) > 0]) if len(times) else np.zeros(0, bool)
        return cls(times[keep], values[keep])

    def __len__(self):
        return len(self.t)


@dataclass
class TrajectoryRecord:
    """One recorded TrajectorySet: received at ``received`` and starting at ``start`` (both s
    since the bag start), its curves by drone (``formation_core.bspline.BSplineCurve``, time
    in s from ``start``), ``duration``, ``switch_id``, ``pattern`` and its plan check.

    Attributes
    ----------
    received : float
        Receive time, s since the bag start.
    start : float
        Start time of the set (its header stamp), s since the bag start.
    curves : dict
        Drone name -> :class:`formation_core.bspline.BSplineCurve` (m, world ENU; time in s
        from ``start``), for its well-formed trajectories.
    duration : float
        Length of the set, s.
    switch_id : int
        The switch it answers.
    pattern : str
        Its pattern name.
    check : object
        The plan checker's figures (the formation_msgs/PlanCheck message of the set).
    """

    received: float
    start: float
    curves: dict
    duration: float
    switch_id: int
    pattern: str
    check: object


@dataclass
class HoldRecord:
    """One recorded TeamHold: every switch up to ``switch_id`` stopped from ``stamp``.

    Attributes
    ----------
    stamp : float
        The hold's stamp, s since the bag start.
    hold_id : int
    switch_id : int
        The newest switch it covers.
    mode : int
        ``formation_core.hold.MODE_PLAN`` or ``MODE_BRAKE``.
    stop_time : float
        Length of its stop ramp, s.
    reason : str
    """

    stamp: float
    hold_id: int
    switch_id: int
    mode: int
    stop_time: float
    reason: str


@dataclass
class DroneFlight:
    """What the bag holds about one drone.

    Attributes
    ----------
    name : str
        The drone.
    source : str
        Where ``position`` comes from: ``'ground truth'``, ``'MAVLink odometry'`` or ``'UWB
        pose'`` (empty when none).
    position : Series or None
        Position, m, world ENU.
    velocity : Series or None
        Velocity, m/s, world ENU (differentiated from a pose source).
    setpoint : Series or None
        Acceleration setpoint, m/s^2, world ENU.
    tracking_error : Series or None
        Norm of the tracking position error, m.
    """

    name: str
    source: str = ''
    position: Series = None
    velocity: Series = None
    setpoint: Series = None
    tracking_error: Series = None


@dataclass
class Flight:
    """A recorded flight: ``drones`` (name -> :class:`DroneFlight`, in team order),
    ``trajectories`` (:class:`TrajectoryRecord` in receive order), ``plans`` (recorded
    NominalPlan radius, half-height, switch id), ``counts`` per topic, and the bag's
    ``path``, ``start`` (ns), ``duration`` (s), ``complete`` flag and ``warnings``.

    Attributes
    ----------
    path : str
        The bag.
    start : int
        First receive time of the bag, ns.
    duration : float
        Length of the bag, s.
    complete : bool
        The recorder closed the bag.
    warnings : list of str
        What was wrong reading it.
    counts : dict
        Topic -> messages.
    drones : dict
        Drone name -> :class:`DroneFlight`, in team order.
    trajectories : list of TrajectoryRecord
        In receive order.
    plans : list of (float, float, int)
        Recorded NominalPlan radius (m), half-height (m) and switch id.
    holds : list of HoldRecord
        The team holds, in receive order.
    """

    path: str
    start: int
    duration: float
    complete: bool
    warnings: list
    counts: dict
    drones: dict = field(default_factory=dict)
    trajectories: list = field(default_factory=list)
    plans: list = field(default_factory=list)
    holds: list = field(default_factory=list)

    @property
    def names(self):
        """Drone names in team order."""
        return list(self.drones)


def _template(function):
    prefix, suffix = function('\0').split('\0')
    return re.compile('^' + re.escape(prefix) + r'([A-Za-z][A-Za-z0-9_]*)' + re.escape(suffix)
                      + '$')


_TEMPLATES = [_template(f) for f in DRONE_TOPICS]


def drones_in(names):
    """Drone names that have at least one per-drone topic among topic ``names``.

    Parameters
    ----------
    names : iterable of str
        Topic names.
    """
    found = set()
    for name in names:
        for template in _TEMPLATES:
            match = template.match(name)
            if match:
                found.add(match.group(1))
    return found


def _natural(name):
    return [int(p) if p.isdigit() else p for p in re.split(r'(\d+)', name)]


#: What the report reads of each per-drone type: the stamp, then the values it keeps.
_STAMP = ('header.stamp.sec', 'header.stamp.nanosec')
_FIELDS = {
    'nav_msgs/msg/Odometry': _STAMP + tuple(f'pose.pose.position.{a}' for a in 'xyz') + tuple(
        f'pose.pose.orientation.{a}' for a in 'xyzw') + tuple(
        f'twist.twist.linear.{a}' for a in 'xyz') + ('header.frame_id', 'child_frame_id'),
    'geometry_msgs/msg/PoseStamped': _STAMP + tuple(f'pose.position.{a}' for a in 'xyz'),
    'geometry_msgs/msg/AccelStamped': _STAMP + tuple(f'accel.linear.{a}' for a in 'xyz'),
    'formation_msgs/msg/TrackingStatus': _STAMP + ('position_error_norm',),
}


def _message_columns(msg, fields):
    """The :data:`_FIELDS` of one decoded message (the per-message fallback)."""
    row = {}
    for path in fields:
        value = msg
        for part in path.split('.'):
            value = getattr(value, part)
        row[path] = value
    return row


def _columns(bag, msgtype, rows):
    """The :data:`_FIELDS` of ``msgtype`` for ``rows`` of (receive time ns, CDR bytes).

    Read as numpy columns in one go (:func:`ground_station.bag.cdr_columns`); a type or a
    payload that reader does not walk is decoded message by message (rosbags) instead.
    """
    from ground_station.bag import cdr_columns, NotColumnar
    fields = _FIELDS[msgtype]
    try:
        return cdr_columns([data for _, data in rows], msgtype, bag.typestore, fields)
    except NotColumnar:
        decoded = [_message_columns(bag.decode(data, msgtype), fields) for _, data in rows]
        return {f: ([row[f] for row in decoded] if isinstance(decoded[0][f], str) else
                    np.array([row[f] for row in decoded], dtype=float)) if decoded else
                np.zeros(0) for f in fields}


def _times(columns, rows, origin):
    """Header stamps (receive time where a stamp is zero) in s since the bag start."""
    stamps = columns['header.stamp.sec'].astype(float) \
        + 1e-9 * columns['header.stamp.nanosec'].astype(float)
    received = np.array([r for r, _ in rows], dtype=float) * 1e-9
    return np.where(stamps > 0, stamps, received) - origin


def _stack(columns, prefix):
    return np.stack([np.asarray(columns[prefix + a], dtype=float) for a in 'xyz'], axis=1)


def _world_velocities(columns):
    """Odometry twists in the world frame, from :data:`_FIELDS` columns.

    A twist is in ``child_frame_id`` (the nav_msgs convention): it is rotated by the pose
    orientation into the header frame, unless ``child_frame_id`` is empty, equals the header
    frame, or the orientation is the zero quaternion.
    """
    velocity = _stack(columns, 'twist.twist.linear.')
    quaternion = np.stack([np.asarray(columns[f'pose.pose.orientation.{a}'], dtype=float)
                           for a in 'xyzw'], axis=1)
    child = [c.strip('/') for c in columns['child_frame_id']]
    rotate = np.array([bool(c) and c != f.strip('/')
                       for c, f in zip(child, columns['header.frame_id'])], dtype=bool)
    rotate &= np.linalg.norm(quaternion, axis=1) > 0
    if np.any(rotate):
        velocity[rotate] = Rotation.from_quat(quaternion[rotate]).apply(velocity[rotate])
    return velocity


def _world_velocity(msg):
    """The twist of one Odometry message in the world frame (:func:`_world_velocities`)."""
    fields = [f for f in _FIELDS['nav_msgs/msg/Odometry']
              if f.startswith(('twist.', 'pose.pose.orientation.')) or 'frame_id' in f]
    row = _message_columns(msg, fields)
    columns = {f: [v] if isinstance(v, str) else np.array([v], dtype=float)
               for f, v in row.items()}
    return _world_velocities(columns)[0]


def _decoded(rows, bag, msgtype):
    for received, data in rows:
        yield received, bag.decode(data, msgtype)


def load_flight(bag, drones=None):
    """Read what the report needs from an open bag.

    One pass over the bag reads only the topics the report uses: the plans, and per drone its
    best actual-motion source, its setpoints and its tracking status; the per-drone messages
    are read as numpy columns (:func:`ground_station.bag.cdr_columns`), not one by one.

    Parameters
    ----------
    bag : ground_station.bag.Bag
    drones : sequence of str, optional
        Drones to load (default: every drone with a topic in the bag).

    Returns
    -------
    Flight
    """
    origin = bag.start * 1e-9
    flight = Flight(str(bag.path), bag.start, bag.duration, bag.complete, list(bag.warnings),
                    {name: info.count for name, info in bag.topics.items()})
    present = drones_in(bag.topics)
    plan_topics = [t for t in (topics.TRAJECTORIES, topics.NOMINAL, topics.GOALS,
                               topics.TEAM_HOLD) if t in bag.topics]
    candidates = list(drones) if drones is not None else sorted(present)
    needed = {}  # topic -> (drone, role, msgtype, label)

    def has(topic):
        return topic in bag.topics and bag.topics[topic].count

    for name in candidates:
        for function, msgtype, label in ACTUAL_SOURCES:
            if has(function(name)):
                needed[function(name)] = (name, 'actual', msgtype, label)
                break
        if has(topics.setpoint_accel(name)):
            needed[topics.setpoint_accel(name)] = (name, 'setpoint',
                                                   'geometry_msgs/msg/AccelStamped', '')
        if has(topics.tracking(name)):
            needed[topics.tracking(name)] = (name, 'tracking',
                                             'formation_msgs/msg/TrackingStatus', '')
    rows = {name: [] for name in plan_topics + list(needed)}
    for topic, received, data in bag.messages(list(rows)):
        rows[topic].append((received, data))

    order = []
    if topics.TRAJECTORIES in rows:
        for received, msg in _decoded(rows[topics.TRAJECTORIES], bag,
                                      bag.topics[topics.TRAJECTORIES].msgtype):
            curves, problems = curves_from_set(msg)
            flight.warnings += [f'trajectory of {drone} in switch {msg.switch_id} is '
                                f'malformed: {error}' for drone, error in problems.items()]
            order += [t.drone for t in msg.trajectories if t.drone not in order]
            flight.trajectories.append(TrajectoryRecord(
                received * 1e-9 - origin, stamp_seconds(msg.header.stamp) - origin, curves,
                float(msg.duration), int(msg.switch_id), msg.pattern, msg.check))
    if topics.NOMINAL in rows:
        for _, msg in _decoded(rows[topics.NOMINAL], bag, bag.topics[topics.NOMINAL].msgtype):
            flight.plans.append((float(msg.radius), float(msg.half_height), int(msg.switch_id)))
            order += [p.drone for p in msg.paths if p.drone not in order]
    if topics.TEAM_HOLD in rows:
        for _, msg in _decoded(rows[topics.TEAM_HOLD], bag,
                               bag.topics[topics.TEAM_HOLD].msgtype):
            flight.holds.append(HoldRecord(
                stamp_seconds(msg.header.stamp) - origin, int(msg.hold_id), int(msg.switch_id),
                int(msg.mode), float(msg.stop_time), msg.reason))
    if topics.GOALS in rows:
        for _, msg in _decoded(rows[topics.GOALS], bag, bag.topics[topics.GOALS].msgtype):
            order += [name for name in msg.drone_names if name not in order]

    wanted = list(drones) if drones is not None else \
        [n for n in order if n in present] + sorted(present - set(order), key=_natural)
    for name in wanted:
        flight.drones[name] = DroneFlight(name)
    for topic, (name, role, msgtype, label) in needed.items():
        drone, got = flight.drones[name], rows[topic]
        columns = _columns(bag, msgtype, got)
        times = _times(columns, got, origin)
        if role == 'actual':
            odometry = msgtype.endswith('Odometry')
            drone.source = label
            drone.position = Series.build(times, _stack(
                columns, 'pose.pose.position.' if odometry else 'pose.position.'), 3)
            if odometry and len(got):
                drone.velocity = Series.build(times, _world_velocities(columns), 3)
            elif len(drone.position) > 1:
                drone.velocity = Series(drone.position.t, np.gradient(
                    drone.position.values, drone.position.t, axis=0))
        elif role == 'setpoint':
            drone.setpoint = Series.build(times, _stack(columns, 'accel.linear.'), 3)
        else:
            drone.tracking_error = Series.build(times, columns['position_error_norm'], 1)
    return flight
