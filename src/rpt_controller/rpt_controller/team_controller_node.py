"""The team_controller node: every drone's RPT outer loop in one process, one timer.

The same topics and messages as N ``rpt_controller`` nodes (see
:mod:`rpt_controller.rpt_controller_node`), so the bridge, recorder, supervisor and report
are unchanged: per drone it subscribes ``topics.uwb_pose(drone)`` (sensor-data QoS) and
``topics.mavlink_state(drone)`` (reliable, volatile, depth 1), and publishes
geometry_msgs/AccelStamped on ``topics.setpoint_accel(drone)`` at ``rate`` Hz and
formation_msgs/TrackingStatus on ``topics.tracking(drone)``; once it subscribes
``topics.TRAJECTORIES`` and ``topics.TEAM_HOLD`` (reliable + transient-local).

* Poses and vehicle states are taken by the timer, not dispatched by the executor
  (``take_in_timer``, default true): their subscriptions are in a callback group the executor
  never waits on (:class:`TakenInTimer`), and each tick first takes every queued message of
  every drone (``Subscription.handle.take_message`` until empty), so the executor waits on one
  timer and a few other entities instead of 2 N + subscriptions, and runs one callback per
  tick instead of one per message. ``take_in_timer false`` (the former way, kept for the
  benchmark) lets the executor call one callback per message, which only stores it. The one
  ``rate`` Hz timer fuses the stored poses into each drone's filter, in arrival order, and
  then steps every drone
  (:class:`rpt_controller.team.TeamTracker`: the per-drone Tracker's rules, their common
  case, the B-spline references and the control law vectorised across drones), and
  publishes from the tick's columns (:class:`rpt_controller.team.TeamSteps`: every setpoint
  in one pass, a Step object only for a status it sends). A pose without a stamp (or
  stamped more than 0.5 s ahead) takes the timer's time rather than its arrival time, at most
  one period later.
* Serialized (``serialized``, default true): the poses are taken as CDR bytes and their
  stamp, frame id and position read with :mod:`formation_core.cdr` (no PoseStamped object),
  and the setpoints and statuses are published as CDR bytes written with it (rclpy's
  ``Publisher.publish(bytes)``): building and reading message objects was most of a tick's
  cost at a hundred drones. The values are those of the message objects
  (``serialized false``, kept for the benchmark; ``test_team_node.py`` compares both with the
  per-drone node).
* Tracking status: each drone's at ``status_rate`` Hz of its own clock (default 10: the
  supervisor's ``controller_timeout`` is 0.3 s; a timer slower than that gives one per tick),
  the drones spread over one status period, and at once whenever its state, switch id, stale
  flag, acting flag, hold id or refused switch id changes.

Parameters: ``drones`` (string array, required), ``status_rate`` (Hz), ``executor``
(``single`` or ``events``: the executable's executor, read at start), ``take_in_timer`` and
``serialized`` (read at start) and every parameter of
``rpt_controller`` but ``drone``, shared by all drones.

Run: ``install/rpt_controller/lib/rpt_controller/team_controller --ros-args -p
"drones:=[drone_0, drone_1]"`` (the node is named ``team_controller``).
"""

import math
import sys
import time

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.msg import SetParametersResult

from formation_core import cdr, ros, topics, validate
from formation_core.conversions import seconds_stamp, stamp_seconds
from formation_msgs.msg import TeamHold, TrackingStatus, TrajectorySet, VehicleState
from geometry_msgs.msg import AccelStamped, PoseStamped

from rpt_controller.rpt_controller_node import (config_from, fix_from, log_events, PARAMETERS,
                                                pose_fix, setpoint_message, tracking_fields,
                                                tracking_message, trajectory_for)
from rpt_controller.team import TeamTracker


#: the team node's own parameters; the rest are rpt_controller's but ``drone``
TEAM_PARAMETERS = {
    'status_rate': (10.0, 'tracking status rate per drone, Hz (and at once on a change)',
                    ros.POSITIVE),
    'executor': ('single', 'executor of the executable: single (SingleThreadedExecutor) or '
                           'events (rclpy.experimental.EventsExecutor); read at start', None),
    'take_in_timer': (True, 'the timer takes the poses and vehicle states (true) or the '
                            'executor calls one callback per message (false); read at start',
                      None),
    'serialized': (True, 'poses taken and setpoints and statuses published as CDR bytes '
                         '(formation_core.cdr) instead of message objects; read at start',
                   None),
}
EXECUTORS = ('single', 'events')
#: Read when the node starts (read-only parameters).
READ_AT_START = ('executor', 'take_in_timer', 'serialized')
SHARED = {name: value for name, value in PARAMETERS.items() if name != 'drone'}


def status_key(steps, index, tracker):
    """What makes drone ``index``'s tracking status due at once when it changes, from the
    tick's :class:`rpt_controller.team.TeamSteps` and its tracker."""
    return (steps.state[index], steps.switch_id[index], steps.stale[index],
            steps.acting[index], tracker.hold_id, tracker.refused_switch_id)


TakenInTimer = ros.TakenInTimer


class TeamController(Node):
    """Every drone's outer loop in one node (see the module docstring).

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, **kwargs):
        super().__init__('team_controller', **kwargs)
        ros.declare(self, 'drones', Parameter.Type.STRING_ARRAY, 'the drones flown',
                    read_only=True)
        for name, (default, description, limits) in {**SHARED, **TEAM_PARAMETERS}.items():
            ros.declare(self, name, default, description, range=limits,
                        read_only=name in READ_AT_START)
        try:
            drones = list(self.get_parameter('drones').value or [])
        except (TypeError, ParameterException):
            drones = []
        if not drones:
            raise ValueError('drones must name at least one drone (-p "drones:=[drone_0]")')
        self.drones = validate.drone_names('drones', drones)     # the team config's rule
        self.values = {name: self.get_parameter(name).value for name in SHARED}
        self.status_rate = self.get_parameter('status_rate').value
        self.executor_kind = self.get_parameter('executor').value
        self.take_in_timer = self.get_parameter('take_in_timer').value
        self.serialized = self.get_parameter('serialized').value
        if self.executor_kind not in EXECUTORS:
            raise ValueError(f'executor must be one of {", ".join(EXECUTORS)}, got '
                             f'{self.executor_kind!r}')
        self.team = TeamTracker(drones, config_from(self.values))   # ValueError names it
        # validate in the on-set callback, apply in the post-set one (ros2/demos)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.add_post_set_parameters_callback(self.on_parameters_set)

        latched, state_qos, sensor = ros.LATCHED, ros.STATE, ros.SENSOR
        # no QoS event handlers: each is a waitable the executor rebuilds on every wake-up
        quiet_pub = dict(event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
        quiet_sub = dict(event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        taken = dict(quiet_sub, callback_group=ros.TakenInTimer()) if self.take_in_timer \
            else quiet_sub
        #: poses stored since the last tick, per drone (PoseStamped, or its CDR bytes)
        self.inbox = [[] for _ in drones]
        #: vehicle states taken by the timer, per drone (take_in_timer)
        self.state_inbox = [[] for _ in drones]
        self.setpoint_publishers = [
            self.create_publisher(AccelStamped, topics.setpoint_accel(d), sensor, **quiet_pub)
            for d in drones]
        self.tracking_publishers = [
            self.create_publisher(TrackingStatus, topics.tracking(d), sensor, **quiet_pub)
            for d in drones]
        self.pose_subscriptions = []
        self.state_subscriptions = []
        for index, drone in enumerate(drones):
            self.pose_subscriptions.append(self.create_subscription(
                PoseStamped, topics.uwb_pose(drone), self.inbox[index].append, sensor,
                raw=self.serialized, **taken))
            self.state_subscriptions.append(self.create_subscription(
                VehicleState, topics.mavlink_state(drone),
                lambda msg, index=index: self.on_vehicle_state(index, msg), state_qos,
                **taken))
        self.create_subscription(TrajectorySet, topics.TRAJECTORIES, self.on_trajectories,
                                 latched)
        self.create_subscription(TeamHold, topics.TEAM_HOLD, self.on_team_hold, latched)
        self.last_status = [None] * len(drones)
        #: wall time of the last warning of each kind (warn_throttled)
        self._warned = {}
        #: when each drone's next periodic tracking status is due (s), None before the first
        self.status_due = [None] * len(drones)
        #: setpoints published per drone (TrackingStatus.setpoints)
        self.setpoints_published = [0] * len(drones)
        #: stamp (s) of the newest fix each drone's last step used; the benchmark reads it
        self.last_fix_stamps = [None] * len(drones)
        #: the serialized setpoints and statuses (``serialized``)
        self.setpoint_writer = cdr.AccelStampedWriter(topics.WORLD_FRAME)
        self.status_writers = [cdr.TrackingStatusWriter(topics.WORLD_FRAME, d) for d in drones]
        self.timer = self.create_timer(1.0 / self.team.config.rate, self.on_timer)
        self.get_logger().info(
            f'tracking {len(drones)} drones at {self.team.config.rate:g} Hz, status at '
            f'{self.status_rate:g} Hz (k_s={self.team.config.k_s:g})')

    # parameters ----------------------------------------------------------------------------
    def _values_with(self, parameters):
        values = dict(self.values)
        values.update({p.name: p.value for p in parameters if p.name in values})
        return values

    def on_set_parameters(self, parameters):
        """Validate a change: the whole configuration it makes (applied by the post-set)."""
        try:
            config_from(self._values_with(parameters))
        except (ValueError, TypeError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def on_parameters_set(self, parameters):
        """Post-set: reconfigure every drone's tracker and re-time the loop."""
        values = self._values_with(parameters)
        config = config_from(values)
        old_rate = self.team.config.rate
        self.team.reconfigure(config)
        self.values = values
        for parameter in parameters:
            if parameter.name == 'status_rate':
                self.status_rate = parameter.value
        if config.rate != old_rate:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / config.rate, self.on_timer)

    # inputs --------------------------------------------------------------------------------
    def on_trajectories(self, msg):
        now = self.now()
        logger = self.get_logger()
        for drone, tracker in zip(self.drones, self.team.trackers):
            curve, start, problem = trajectory_for(msg, drone)
            if problem is not None:
                if problem[0] == 'warning':
                    logger.warning(problem[1])
                else:
                    logger.error(problem[1])
                continue
            if tracker.on_trajectory(curve, start, msg.switch_id):
                logger.info(f'{drone}: trajectory switch_id={msg.switch_id} '
                            f'({curve.duration:.1f} s) starts in {start - now:.2f} s')
            log_events(logger, tracker)

    def on_team_hold(self, msg):
        applied = False
        for tracker in self.team.trackers:
            try:
                applied |= tracker.on_hold(stamp_seconds(msg.header.stamp), msg.switch_id,
                                           msg.mode, msg.stop_time, msg.hold_id)
            except ValueError as error:
                self.get_logger().error(f'TeamHold {msg.hold_id} ignored: {error}')
                return
            log_events(self.get_logger(), tracker)
        if applied:
            self.get_logger().warning(
                f'team hold {msg.hold_id} (switches up to {msg.switch_id}): {msg.reason}')

    def on_vehicle_state(self, index, msg):
        landed = msg.landed_state == VehicleState.LANDED_STATE_ON_GROUND
        self.team.trackers[index].on_vehicle_state(msg.accepting_setpoints, landed=landed,
                                                   stamp=self.now())

    # the loop ------------------------------------------------------------------------------
    def now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def warn_throttled(self, kind, period, text):
        """Log a warning at most once per ``period`` s (wall time) per ``kind``.

        The same throttling as ``logger.warning(..., throttle_duration_sec=period)`` from one
        call site, but a suppressed warning costs a dictionary look-up: rclpy's logger finds
        its caller (``inspect``, ``os.path.realpath``) on every call, throttled or not, about
        0.1-1 ms, and a process that falls behind (stale poses, filter restarts for every
        drone) otherwise spends most of its time there and falls further behind.
        """
        clock = time.monotonic()
        if clock - self._warned.get(kind, -math.inf) >= period:
            self._warned[kind] = clock
            self.get_logger().warning(text)

    def fuse_poses(self, now):
        """Feed every stored pose to its drone's filter, in arrival order (batched)."""
        fixes = []
        for drone, inbox in zip(self.drones, self.inbox):
            mine = []
            if inbox:
                messages = inbox[:]
                del inbox[:len(messages)]
                for msg in messages:
                    if isinstance(msg, bytes):
                        try:
                            sec, nanosec, frame_id, position = cdr.read_pose_stamped(msg)
                        except ValueError as error:
                            self.warn_throttled('pose', 5.0, f'{drone}: bad pose: {error}')
                            continue
                        stamp, position, warning = fix_from(frame_id, sec + 1e-9 * nanosec,
                                                            position, now)
                    else:
                        stamp, position, warning = pose_fix(msg, now)
                    if warning is not None:
                        self.warn_throttled('pose', 5.0, f'{drone}: {warning}')
                    if stamp is not None:
                        mine.append((stamp, position))
            fixes.append(mine)
        for drone, verdicts in zip(self.drones, self.team.on_poses(fixes)):
            for verdict in verdicts:
                if verdict in ('invalid', 'outlier', 'restarted'):
                    self.warn_throttled('fix', 2.0, f'{drone}: pose fix {verdict}')

    def take_messages(self):
        """Take every queued vehicle state (applied now) and pose (into the inbox)."""
        for index, subscription in enumerate(self.state_subscriptions):
            states = self.state_inbox[index]
            states.extend(msg for msg, _ in ros.take_all(subscription))
            if states:
                for msg in states:
                    self.on_vehicle_state(index, msg)
                states.clear()
        for subscription, inbox in zip(self.pose_subscriptions, self.inbox):
            inbox.extend(msg for msg, _ in ros.take_all(subscription))

    def on_timer(self):
        if self.take_in_timer:
            self.take_messages()
        now = self.now()
        self.fuse_poses(now)
        steps = self.team.step(now)
        stamp = seconds_stamp(now)
        period = 1.0 / self.status_rate
        due = self.status_due
        published = self.setpoints_published
        logger = self.get_logger()
        serialized = self.serialized
        if serialized:
            setpoints = self.setpoint_writer.messages(stamp.sec, stamp.nanosec,
                                                      steps.acceleration)
        count = len(self.drones)
        for index, (drone, tracker) in enumerate(zip(self.drones, self.team.trackers)):
            self.last_fix_stamps[index] = tracker.filter.stamp
            self.setpoint_publishers[index].publish(
                setpoints[index] if serialized
                else setpoint_message(stamp, steps.acceleration[index]))
            published[index] += 1
            key = status_key(steps, index, tracker)
            if due[index] is None:
                # spread the drones' statuses over one status period
                due[index] = now + period * index / count
            if key != self.last_status[index] or now >= due[index]:
                self.last_status[index] = key
                # on time (a slow tick does not make a burst of catch-up statuses)
                due[index] = max(due[index] + period, now + 0.5 * period)
                step = steps[index]
                self.tracking_publishers[index].publish(
                    self.status_writers[index].message(
                        stamp.sec, stamp.nanosec,
                        *tracking_fields(step, tracker, published[index]))
                    if serialized else tracking_message(stamp, drone, step, tracker,
                                                        published[index]))
            if tracker.events:
                log_events(logger, tracker)


def main(args=None):
    return ros.run_node('team_controller', TeamController, args, prefix='bad parameter: ',
                        make_executor=_executor)


def _executor(node):
    if node.executor_kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


if __name__ == '__main__':
    sys.exit(main())
