"""The markers node: the team as ``visualization_msgs/MarkerArray`` for RViz2 and Foxglove.

Listens to the team state: per drone ``/<d>/uwb/pose`` (where it is), and team-wide the
supervisor's ``formation_msgs/TeamHealth`` and ``TeamHold``, the current ``TrajectorySet`` and
``FormationGoals`` (all latched). A timer at ``rate`` Hz draws them
(:func:`ground_station.markers.team_markers`) and publishes one MarkerArray on
``topics.MARKERS`` in frame ``world`` (reliable, volatile, depth 10: what RViz2's marker
display asks for by default), every marker with a ``lifetime``, so the markers of a dead
publisher fade; keys drawn before and gone now are DELETEd, and when a new subscriber has
matched the array starts with a DELETEALL (a viewer that showed this node's predecessor starts
clean). What changes only with a new plan, goals or room (the paths, goals and room,
``markers.STATIC_NAMESPACES``: most of the points) goes out at once when it changes and
otherwise once a ``plan_period``, living ``lifetime + plan_period``: converting and serializing
a thousand path points at 10 Hz would cost far more than the rest of the node.

Health (:func:`ground_station.markers.drone_health`): ``unknown`` without a TeamHealth
younger than ``health_timeout``; ``lost`` when the supervisor calls the drone unhealthy;
``holding`` when the last TeamHold stopped the current plan; ``ok`` otherwise.

Parameters (typed defaults; every one checked at start, the live ones also when set):
``drones``, ``radius`` and ``half_height`` (the vehicles' own cylinder, m, not the planning
radius), ``room`` (x0, x1, y0, y1, z0, z1, m), ``rate`` (Hz), ``lifetime`` (s),
``path_dt`` (s), ``plan_period`` (s), ``health_timeout`` (s).
"""

from functools import partial
import math
import sys

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rcl_interfaces.msg import SetParametersResult
from visualization_msgs.msg import MarkerArray

from formation_core import ros, topics
from formation_core.conversions import curves_from_set, points_array, stamp_seconds
from formation_core.model import Room
from formation_core.team import check_drone_names
from formation_msgs.msg import FormationGoals, TeamHealth, TeamHold, TrajectorySet
from geometry_msgs.msg import PoseStamped

from ground_station.markers import drone_health, keys, marker_array, path_points, plan_held, \
    STATIC_NAMESPACES, team_markers

LATCHED = ros.LATCHED
#: The QoS of the marker topic: reliable, volatile (RViz2's marker display default; a new
#: array every 1 / rate s, so no late-joiner history is needed), depth 10: a second of arrays
#: kept for a subscriber that is slow to acknowledge (a recorder just matched, under load),
#: where depth 1 would overwrite them unsent.
MARKERS_QOS = ros.reliable(10)

# parameter name -> (default, description, range or None)
_P = ros.POSITIVE
PARAMETERS = {
    'drones': (['drone_0'], 'the team, in order (read-only)', None),
    'radius': (0.75, "the vehicles' own radius, m (the team config's vehicle.radius)", _P),
    'half_height': (1.0, "the vehicles' own half-height, m", _P),
    'room': ([float(v) for v in Room().bounds], 'flight volume x0, x1, y0, y1, z0, z1, m',
             None),
    'rate': (10.0, 'marker publication rate, Hz (read-only)', (ros.POSITIVE_LOW, 100.0)),
    'lifetime': (1.0, 'seconds a marker lives unless refreshed (> 1 / rate)', _P),
    'path_dt': (0.2, 'sampling step of the drawn trajectories, s', _P),
    'plan_period': (1.0, 'the paths, goals and room are sent again this often, s (and at once '
                         'when they change; they live lifetime + plan_period)', _P),
    'health_timeout': (1.0, 'a TeamHealth older than this makes the health unknown, s', _P),
}
_LIVE = ('radius', 'half_height', 'room', 'lifetime', 'path_dt', 'plan_period',
         'health_timeout')


def _check(name, value, rate):
    """Why ``value`` is not acceptable for parameter ``name``, or None.

    Names, the room and ``lifetime`` against ``rate``: the numbers' ranges are in the
    descriptors.
    """
    if name == 'drones':
        try:
            check_drone_names(value)
        except ValueError as error:
            return f'drones: {error}'
    elif name == 'room':
        try:
            Room.from_bounds(value)
        except (ValueError, TypeError) as error:
            return f'room: {error}'
    elif name == 'lifetime':
        if not (math.isfinite(value) and value * rate > 1.0):
            return (f'lifetime must be longer than one period (1 / rate = {1.0 / rate:g} s), '
                    f'got {value!r}')
    return None


class MarkersNode(Node):
    """The team as markers (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('markers', **kwargs)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        for name, (default, description, limits) in PARAMETERS.items():
            ros.declare(self, name, default, description, range=limits,
                        read_only=name not in _LIVE)
        self.names = list(self.get_parameter('drones').value)
        self.positions = {}
        self.health = None          # (receipt time s, {drone: healthy})
        self.hold = None            # TeamHold
        self.plan = None            # (switch_id, start s, duration s, {drone: BSplineCurve})
        self.goals = {}
        self.version = 0            # counts the plans and goals received (what to redraw)
        self.drawn = set()
        self.subscribers = 0
        self.paths = (None, {})     # ((plan, path_dt), {drone: sampled points}): sampled once
        self.cache = {}             # markers.marker_array's reused Markers (drones, conflicts)
        self.static_cache = {}      # the same for the paths, goals and room
        self.static_drawn = set()
        self.static_signature = None
        self.static_due = -math.inf
        self.publisher = self.create_publisher(MarkerArray, topics.MARKERS, MARKERS_QOS)
        for name in self.names:
            self.create_subscription(PoseStamped, topics.uwb_pose(name),
                                     partial(self.on_pose, name), qos_profile_sensor_data)
        self.create_subscription(TeamHealth, topics.HEALTH, self.on_health, LATCHED)
        self.create_subscription(TeamHold, topics.TEAM_HOLD, self.on_hold, LATCHED)
        self.create_subscription(TrajectorySet, topics.TRAJECTORIES, self.on_trajectories,
                                 LATCHED)
        self.create_subscription(FormationGoals, topics.GOALS, self.on_goals, LATCHED)
        self.timer = self.create_timer(1.0 / self.value('rate'), self.on_timer)
        self.get_logger().info(
            f'markers of {len(self.names)} drones on {topics.MARKERS} (frame '
            f'{topics.WORLD_FRAME}) at {self.value("rate"):g} Hz')

    # parameters ----------------------------------------------------------------------------
    def value(self, name):
        return self.get_parameter(name).value

    def on_set_parameters(self, parameters):
        rate = next((p.value for p in parameters if p.name == 'rate'), None)
        if rate is None:
            rate = self.value('rate') if self.has_parameter('rate') else PARAMETERS['rate'][0]
        for parameter in parameters:
            reason = _check(parameter.name, parameter.value, rate)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    # inputs --------------------------------------------------------------------------------
    def on_pose(self, name, msg):
        p = msg.pose.position
        self.positions[name] = (p.x, p.y, p.z)

    def on_health(self, msg):
        self.health = (self.now(), {d.drone: bool(d.healthy) for d in msg.drones})

    def on_hold(self, msg):
        self.hold = msg

    def on_trajectories(self, msg):
        if not msg.check.safe:
            return
        curves, problems = curves_from_set(msg)
        for drone, error in problems.items():
            self.get_logger().warning(f'switch {msg.switch_id}: trajectory of '
                                      f'{drone} not drawn: {error}')
        self.plan = (msg.switch_id, stamp_seconds(msg.header.stamp), msg.duration, curves)
        self.version += 1

    def on_goals(self, msg):
        goals = points_array(msg.goals)
        self.goals = {name: goals[i] for i, name in enumerate(msg.drone_names)
                      if i < len(goals)}
        self.version += 1

    # output --------------------------------------------------------------------------------
    def team_health(self, now):
        """Drone -> its health state now."""
        fresh = self.health is not None and now - self.health[0] <= self.value('health_timeout')
        held = False
        if self.hold is not None and self.plan is not None:
            switch_id, start, duration, _ = self.plan
            held = plan_held(self.hold.switch_id, stamp_seconds(self.hold.header.stamp),
                             switch_id, start, duration)
        return {name: drone_health(self.health[1].get(name) if fresh else None, held)
                for name in self.names}

    def sampled_paths(self):
        """The current plan's paths, sampled once per plan and ``path_dt``."""
        key = (self.version, self.value('path_dt'))
        if self.paths[0] != key:
            curves = {} if self.plan is None else self.plan[3]
            self.paths = (key, {name: path_points(curve, key[1])
                                for name, curve in curves.items()})
        return self.paths[1]

    def on_timer(self):
        now = self.now()
        try:
            specs = team_markers(
                self.names, self.positions, self.team_health(now), self.value('radius'),
                self.value('half_height'), self.sampled_paths(), self.goals,
                self.value('room'))
        except ValueError as error:   # the inputs are checked on receipt: not expected
            self.get_logger().error(f'markers not drawn: {error}', throttle_duration_sec=5.0)
            return
        stamp = self.get_clock().now().to_msg()
        # a new viewer (or one that saw this node's predecessor) first clears what it drew
        subscribers = self.publisher.get_subscription_count()
        fresh = subscribers > self.subscribers
        self.subscribers = subscribers
        moving = [spec for spec in specs if spec.ns not in STATIC_NAMESPACES]
        array = marker_array(moving, stamp, self.value('lifetime'), self.drawn,
                             delete_all=fresh, cache=self.cache)
        self.drawn = keys(moving)
        # the paths, goals and room: again once a plan_period, and at once when they change
        period = self.value('plan_period')
        signature = (self.version, tuple(self.value('room')), self.value('path_dt'))
        if fresh or signature != self.static_signature or now >= self.static_due:
            still = [spec for spec in specs if spec.ns in STATIC_NAMESPACES]
            array.markers += marker_array(still, stamp, self.value('lifetime') + period,
                                          self.static_drawn, cache=self.static_cache).markers
            self.static_drawn = keys(still)
            self.static_signature, self.static_due = signature, now + period
        self.publisher.publish(array)


def main(args=None):
    return ros.run_node('markers', MarkersNode, args, prefix='error: ')


if __name__ == '__main__':
    sys.exit(main())
