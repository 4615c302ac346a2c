"""The ``orca_planner`` node: formation goals in, verified collision-free nominal paths out.

Subscribes ``formation_core.topics.GOALS`` (FormationGoals, reliable + transient-local),
plans the transition with :mod:`orca_planner.orca` (for dynamic patterns the references are
appended, resampled at ``dt``), checks the whole plan over continuous time with
:func:`orca_planner.checks.conflicts` (and, with ``check_room``, against the room), and only
then publishes ``NominalPlan`` on ``topics.NOMINAL`` (reliable + transient-local). Every
switch gets a ``PlanStatus`` on ``topics.PLAN_STATUS`` (stage planner): ``ok`` with a one-line
summary, or the reason it was refused. Bad goals never stop the node.

Parameters (validated when set; a rejected value keeps the old one):

=================  =========  =================================================================
name               default    meaning
=================  =========  =================================================================
dt                 0.25       s, planner step and waypoint spacing
tau                2.0        s, velocity-obstacle time horizon (>= dt)
radius             0.75       m, vehicle cylinder radius (``formation_core.model.Vehicle()``)
half_height        1.0        m, cylinder half-height (downwash)
v_h, v_v           1.0, 0.5   m/s, horizontal and vertical speed limits (``Limits()``)
seed               0          perturbation seed (the same goals give the same plan)
time_limit         120.0      s of plan time for the transition; later drones fail the switch
margin             0.01       m, clearance the planner keeps on top of 2 r and 2 h
perturbation       0.01       m/s, largest random vector added to the preferred velocity
bias               0.25       right-hand deadlock bias near neighbours, fraction of the speed
check_room         true       keep drones inside the room (walls in the LP), refuse plans
                              that still leave it
room               Room()     [x0, x1, y0, y1, z0, z1], m
start_radius       0.75       m, physical radius: a start this close to a wall, or a pair
                              this close (2 start_radius horizontally), is accepted and
                              flies apart first (never closer than it started)
=================  =========  =================================================================
"""

import math
import time
import traceback

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from formation_core import ros, topics
from formation_core.conversions import plan_status, point_msgs, points_array
from formation_core.model import Limits, Room, Vehicle
from formation_msgs.msg import FormationGoals, NominalPath, NominalPlan, PlanStatus

from orca_planner import checks, orca, reference


class RejectedGoals(ValueError):
    """Goals the planner refuses; the message is the reason sent in PlanStatus."""


def check_parameter(name, value, current):
    """Why ``value`` is not acceptable for parameter ``name`` (None when it is).

    Only the rules a descriptor's range cannot say (the ranges are checked by rclpy first):
    ``tau >= dt`` and the room's consistency. ``current`` maps the other parameters to their
    values.
    """
    if name == 'tau' and value < current['dt']:
        return f'tau ({value} s) must be at least dt ({current["dt"]} s)'
    if name == 'dt' and value > current['tau']:
        return f'dt ({value} s) must not exceed tau ({current["tau"]} s)'
    if name == 'room':
        try:
            Room.from_bounds(value)
        except (TypeError, ValueError) as error:
            return f'room: {error}'
    return None


class OrcaPlannerNode(Node):
    """Plans every FormationGoals into a NominalPlan (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('orca_planner', **kwargs)
        vehicle, limits = Vehicle(), Limits()
        self.add_on_set_parameters_callback(self.on_set_parameters)
        positive, non_negative = ros.POSITIVE, ros.NON_NEGATIVE
        ros.declare(self, 'dt', 0.25, 'planning step, s (<= tau)', range=positive)
        ros.declare(self, 'tau', orca.DEFAULT_TAU, 'ORCA time horizon, s (>= dt)',
                    range=positive)
        ros.declare(self, 'radius', vehicle.radius, 'planning radius, m', range=positive)
        ros.declare(self, 'half_height', vehicle.half_height, 'vehicle half-height, m',
                    range=positive)
        ros.declare(self, 'v_h', limits.v_h, 'horizontal speed limit, m/s', range=positive)
        ros.declare(self, 'v_v', limits.v_v, 'vertical speed limit, m/s', range=positive)
        ros.declare(self, 'seed', 0, 'random seed', range=(0, ros.INT_MAX))
        ros.declare(self, 'time_limit', 120.0, 'longest plan, s', range=positive)
        ros.declare(self, 'margin', orca.DEFAULT_MARGIN, 'safety margin, m',
                    range=non_negative)
        ros.declare(self, 'perturbation', orca.DEFAULT_PERTURBATION,
                    'deadlock perturbation, m/s', range=non_negative)
        ros.declare(self, 'bias', orca.DEFAULT_BIAS, 'right-hand bias, fraction of the speed',
                    range=non_negative)
        self.declare_parameter('check_room', True)
        self.declare_parameter('room', [float(v) for v in Room().bounds])
        # a start may be this close to a wall (the vehicle's physical radius; the drone then
        # flies away from the wall first); goals and the rest of the plan keep ``radius``
        ros.declare(self, 'start_radius', vehicle.radius,
                    'physical radius for starts near walls and neighbours, m', range=positive)
        latched, status_qos = ros.LATCHED, ros.STATUS
        self.plan_publisher = self.create_publisher(NominalPlan, topics.NOMINAL, latched)
        self.status_publisher = self.create_publisher(PlanStatus, topics.PLAN_STATUS,
                                                      status_qos)
        self.goals_subscription = self.create_subscription(
            FormationGoals, topics.GOALS, self.on_goals, latched)

    # parameters ------------------------------------------------------------------------
    def on_set_parameters(self, parameters):
        current = {}
        for name in ('dt', 'tau'):
            if self.has_parameter(name):
                current[name] = self.get_parameter(name).value
        current.update({p.name: p.value for p in parameters if p.name in ('dt', 'tau')})
        current.setdefault('dt', 0.0)
        current.setdefault('tau', math.inf)
        for parameter in parameters:
            reason = check_parameter(parameter.name, parameter.value, current)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def value(self, name):
        return self.get_parameter(name).value

    # goals -----------------------------------------------------------------------------
    def on_goals(self, msg):
        started = time.perf_counter()
        try:
            plan_msg, summary = self.make_plan(msg)
        except (RejectedGoals, ValueError, orca.PlanningError) as error:
            self.get_logger().error(f'switch {msg.switch_id} ({msg.pattern!r}) refused: {error}')
            self.publish_status(msg.switch_id, False, str(error))
            return
        except Exception as error:  # a bug must cost this switch, not the node
            self.get_logger().error(f'switch {msg.switch_id} ({msg.pattern!r}) failed: '
                                    f'{error!r}\n{traceback.format_exc()}')
            self.publish_status(msg.switch_id, False, f'planner error: {error!r}')
            return
        self.plan_publisher.publish(plan_msg)
        summary += f', planned in {time.perf_counter() - started:.2f} s'
        self.get_logger().info(f'switch {msg.switch_id} ({msg.pattern!r}): {summary}')
        self.publish_status(msg.switch_id, True, summary)

    def publish_status(self, switch_id, ok, message):
        self.status_publisher.publish(plan_status(
            PlanStatus.STAGE_PLANNER, switch_id, ok, message, self.get_clock().now().to_msg()))

    def make_plan(self, msg):
        """The NominalPlan message and a one-line summary; raises with the reason to refuse."""
        names, starts, goals, references = parse_goals(msg)
        radius, half_height, dt = self.value('radius'), self.value('half_height'), self.value('dt')
        result = orca.plan_detailed(
            starts, goals, radius, half_height, self.value('v_h'), self.value('v_v'), dt,
            self.value('tau'), self.value('seed'), time_limit=self.value('time_limit'),
            arrival_time=msg.arrival_time, margin=self.value('margin'),
            perturbation=self.value('perturbation'), bias=self.value('bias'), names=names,
            room=Room.from_bounds(self.value('room')) if self.value('check_room') else None,
            start_radius=min(self.value('start_radius'), radius))
        times, positions = result.times, result.positions
        if references is not None:
            times, positions = reference.append_references(times, positions, references, dt,
                                                           names)
        # a pair that starts inside the planning distance (not the physical one) must keep
        # its start distance until it is clear of it (checks.conflicts)
        found = checks.conflicts(times, positions, radius, half_height,
                                 min(self.value('start_radius'), radius))
        if found:
            i, j, t = found[0].i, found[0].j, found[0].t
            dh, dv = found[0].horizontal, found[0].vertical
            part = 'transition' if t <= result.transition_duration else 'dynamic reference'
            raise RejectedGoals(
                f'unsafe plan: {names[i]} and {names[j]} conflict at t = {t:.2f} s in the '
                f'{part} ({dh:.3f} m apart horizontally, {dv:.3f} m vertically; the vehicles '
                f'need {2 * radius:.3f} m or {2 * half_height:.3f} m)'
                + (f'; {len(found) - 1} more conflicts' if len(found) > 1 else ''))
        if self.value('check_room'):
            check_room(Room.from_bounds(self.value('room')), times, positions, radius, names,
                       min(self.value('start_radius'), radius))
        plan_msg = NominalPlan(switch_id=msg.switch_id, pattern=msg.pattern,
                               transition_duration=result.transition_duration,
                               radius=float(radius), half_height=float(half_height))
        plan_msg.header.stamp = self.get_clock().now().to_msg()
        plan_msg.header.frame_id = topics.WORLD_FRAME
        plan_msg.paths = [NominalPath(drone=name, dt=float(dt), points=point_msgs(positions[:, i]))
                          for i, name in enumerate(names)]
        separation = checks.min_horizontal_separation(times, positions, half_height,
                                                      4.0 * radius)
        summary = (f'{len(names)} drones, transition {result.transition_duration:.2f} s'
                   + (f' + reference {times[-1] - result.transition_duration:.2f} s'
                      if references is not None else '')
                   + f', {len(times)} waypoints each, min horizontal separation '
                   + (f'{separation:.2f} m' if math.isfinite(separation)
                      else f'> {4.0 * radius:.2f} m'))
        return plan_msg, summary


def parse_goals(msg):
    """Names, starts, goals and references (None for static patterns) of a FormationGoals.

    Raises :class:`RejectedGoals` naming what is wrong.
    """
    names = list(msg.drone_names)
    if not names and not msg.starts and not msg.goals:
        raise RejectedGoals('no drones: the goals message is empty')
    if len(set(names)) != len(names):
        twice = sorted({name for name in names if names.count(name) > 1})
        raise RejectedGoals(f'drone names must be unique: {", ".join(twice)} appear twice')
    if not (len(names) == len(msg.starts) == len(msg.goals)):
        raise RejectedGoals(f'{len(names)} drone names, {len(msg.starts)} starts and '
                            f'{len(msg.goals)} goals: the counts must match')
    if not (math.isfinite(msg.arrival_time) and msg.arrival_time >= 0.0):
        raise RejectedGoals(f'arrival_time must be finite and non-negative, got '
                            f'{msg.arrival_time}')
    starts, goals = points_array(msg.starts), points_array(msg.goals)
    if msg.kind == FormationGoals.KIND_STATIC:
        if msg.references:
            raise RejectedGoals(f'a static pattern carries {len(msg.references)} references')
        return names, starts, goals, None
    if msg.kind != FormationGoals.KIND_DYNAMIC:
        raise RejectedGoals(f'unknown pattern kind {msg.kind}')
    if len(msg.references) != len(names):
        raise RejectedGoals(f'a dynamic pattern needs one reference per drone: '
                            f'{len(msg.references)} references for {len(names)} drones')
    references = []
    for name, ref in zip(names, msg.references):
        if ref.drone and ref.drone != name:
            raise RejectedGoals(f'references must follow drone_names: {ref.drone!r} where '
                                f'{name!r} was expected')
        references.append((points_array(ref.positions), points_array(ref.velocities), ref.dt))
    return names, starts, goals, references


def check_room(room, times, positions, radius, names, start_radius=None):
    """Raise :class:`RejectedGoals` when a waypoint after the start leaves ``room``.

    Every waypoint keeps ``radius`` from the side walls, except that a drone starting closer
    (but at least ``start_radius`` away) may stay as close as it started while it flies away.
    """
    keep = np.full(positions.shape[1], float(radius))
    if start_radius is not None:
        start = room.clearance(positions[0])
        keep = np.where(start < radius, np.maximum(np.minimum(start, radius), start_radius),
                        radius) - 1e-9
    inside = room.fits(positions[1:], keep)
    if not np.all(inside):
        k, i = np.argwhere(~inside)[0]
        x, y, z = positions[k + 1, i]
        raise RejectedGoals(
            f'plan leaves the room: {names[i]} at t = {times[k + 1]:.2f} s would be at '
            f'({x:.2f}, {y:.2f}, {z:.2f}), outside {list(room.bounds)} less '
            f'{keep[i]:.2f} m from the walls')


def main(args=None):
    # a bad override: one line, exit 2 (formation_core.ros.run_node)
    return ros.run_node('orca_planner', OrcaPlannerNode, args, prefix='bad parameter: ')


if __name__ == '__main__':
    raise SystemExit(main())
