"""The ``spline_smoother`` node: nominal plans in, checked trajectories out.

Subscribes ``formation_core.topics.NOMINAL`` (formation_msgs/NominalPlan, reliable +
transient-local). For every plan it runs :func:`spline_smoother.smoother.smooth_plan` and

* when the continuous-time check passes, publishes formation_msgs/TrajectorySet on
  ``topics.TRAJECTORIES`` (reliable + transient-local, depth 1) with ``header.stamp`` = the
  absolute start time (receipt time + ``start_delay``), ``duration``, ``check`` filled and
  ``switch_id``/``pattern`` copied, and a PlanStatus ``ok=true`` with a one-line summary;
* otherwise publishes nothing on TRAJECTORIES, logs the reason (failing pair and time) and
  publishes a PlanStatus ``ok=false`` with it.

PlanStatus goes to ``topics.PLAN_STATUS`` (reliable, volatile, depth 10), stage
``STAGE_SMOOTHER``.
"""

import math
import sys

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rcl_interfaces.msg import SetParametersResult

from formation_core import ros, topics
from formation_core.conversions import curve_to_msg, plan_status, points_array
from formation_core.flatness import ActuatorLimits
from formation_core.model import Limits, Room, Vehicle
from formation_msgs.msg import NominalPlan, PlanCheck, PlanStatus, TrajectorySet

from spline_smoother.smoother import SmootherOptions, SmoothingError, smooth_plan

_OPTIONS = SmootherOptions()
_ACTUATOR = ActuatorLimits()

#: name -> (default, description, range); every parameter of the node, typed by its default,
#: with its closed range (checked by rclpy) or None. Open ends are not ranges: ``max_tilt_deg``
#: < 90 and ``time_scale_step`` > 1 are the callback's, with the room's consistency.
_P, _N = ros.POSITIVE, ros.NON_NEGATIVE
PARAMETERS = {
    'v_h': (Limits().v_h, 'horizontal speed norm limit, m/s', _P),
    'a_h': (Limits().a_h, 'horizontal acceleration norm limit, m/s^2', _P),
    'v_v': (Limits().v_v, 'vertical speed limit, m/s', _P),
    'a_v': (Limits().a_v, 'vertical acceleration limit, m/s^2', _P),
    'radius': (Vehicle().radius,
               'vehicle radius, m, used when the NominalPlan does not carry one', _P),
    'half_height': (Vehicle().half_height,
                    'vehicle half-height, m, used when the NominalPlan does not carry one', _P),
    'start_radius': (Vehicle().radius,
                     'physical radius, m: a pair starting 2 start_radius apart horizontally '
                     '(inside the planning distance) must keep its start distance until clear',
                     _P),
    'check_actuator': (True, 'check thrust and tilt (fixed yaw) and slow maneuvers down', None),
    'max_tilt_deg': (math.degrees(_ACTUATOR.max_tilt), 'largest tilt, degrees, < 90',
                     (ros.POSITIVE_LOW, 90.0)),
    'thrust_min': (_ACTUATOR.thrust_min, 'smallest specific thrust, m/s^2', _N),
    'thrust_max': (_ACTUATOR.thrust_max, 'largest specific thrust, m/s^2', _P),
    'check_room': (True, 'refuse trajectories that leave the room', None),
    'room': (list(Room().bounds), 'room bounds x0, x1, y0, y1, z0, z1, m', None),
    'sample_dt': (_OPTIONS.check_dt, 'initial sampling step of the plan checker, s', _P),
    'jerk_weight': (_OPTIONS.jerk_weight, 'weight of the jerk energy (Eq. 14)', _N),
    'fit_weight': (_OPTIONS.fit_weight, 'weight of the squared fit to the nominal waypoints',
                   _P),
    'knot_interval': (_OPTIONS.knot_interval, 'spacing of the uniform knots, s', _P),
    'polygon_sides': (_OPTIONS.polygon_sides,
                      'sides of the polygon inscribed in the horizontal bound discs, even',
                      (4, ros.FINITE)),
    'refine_rounds': (_OPTIONS.refine_rounds, 'largest number of refinement rounds', _N),
    'local_rounds': (_OPTIONS.local_rounds,
                     'pulls of a pair toward the nominal before its window is slowed', _N),
    'refine_gain': (_OPTIONS.refine_gain, 'fit weight factor per pull', _P),
    'time_scale_step': (_OPTIONS.time_scale_step, 'slow-down factor per step, > 1',
                        (1.0, ros.FINITE)),
    'max_time_scale': (_OPTIONS.max_time_scale, 'largest slow-down of any part of a plan',
                       (1.0, ros.FINITE)),
    'start_delay': (2.0, 'start stamp = receipt time + start_delay, s', _N),
}


#: Parameters that must be even (a range step of 2 from 4).
_STEP = {'polygon_sides': 2}


def _validate(name, value):
    """The reason ``value`` is not acceptable for parameter ``name``, or None.

    Only what the descriptor's range cannot say: the room's consistency and two open ends.
    """
    if name == 'room':
        if len(value) != 6 or not all(math.isfinite(v) for v in value):
            return 'must be 6 finite numbers x0, x1, y0, y1, z0, z1'
        try:
            Room.from_bounds(value)
        except ValueError as error:
            return str(error)
    if name == 'max_tilt_deg' and value >= 90:
        return f'must be in (0, 90) degrees, got {value}'
    if name == 'time_scale_step' and value <= 1:
        return f'must be > 1, got {value}'
    return None


def nominal_from_msg(msg):
    """A NominalPlan as ``(times, positions (l, n, 3), names)``; ValueError if inconsistent."""
    if not msg.paths:
        raise ValueError('the nominal plan has no path')
    names = [path.drone for path in msg.paths]
    if any(not name for name in names) or len(set(names)) != len(names):
        raise ValueError('nominal paths need distinct, non-empty drone names')
    dt = msg.paths[0].dt
    if not math.isfinite(dt) or dt <= 0:
        raise ValueError(f'{names[0]}: dt must be positive, got {dt}')
    length = len(msg.paths[0].points)
    for path in msg.paths:
        if abs(path.dt - dt) > 1e-9:
            raise ValueError(f'{path.drone}: dt {path.dt} differs from {dt} of {names[0]}')
        if len(path.points) != length:
            raise ValueError(f'{path.drone}: {len(path.points)} points, {names[0]} has '
                             f'{length}')
    if length < 2:
        raise ValueError('nominal paths need at least 2 points')
    positions = np.stack([points_array(path.points) for path in msg.paths], axis=1)
    if not np.all(np.isfinite(positions)):
        raise ValueError('the nominal plan contains NaN or infinite coordinates')
    return np.arange(length) * dt, positions, names


def check_to_msg(report):
    """The plan checker's report as formation_msgs/PlanCheck.

    Parameters
    ----------
    report : spline_smoother.checks.PlanReport
        What :func:`spline_smoother.checks.check_plan` returned.

    Returns
    -------
    formation_msgs.msg.PlanCheck
    """
    pair = report.worst_pair or ['', '']
    worst_time = report.worst_time
    return PlanCheck(
        safe=bool(report.safe),
        min_horizontal_separation=float(report.min_horizontal_separation),
        worst_pair_a=pair[0], worst_pair_b=pair[1],
        worst_time=float(worst_time) if math.isfinite(worst_time) else 0.0,
        max_speed_h=float(report.max_speed_h), max_speed_v=float(report.max_speed_v),
        max_accel_h=float(report.max_accel_h), max_accel_v=float(report.max_accel_v),
        radius=float(report.radius), half_height=float(report.half_height),
        message=report.message)


class SplineSmoother(Node):
    """Smooths and checks every NominalPlan; publishes only verified trajectories."""

    def __init__(self, **kwargs):
        super().__init__('spline_smoother', **kwargs)
        for name, (default, description, limits) in PARAMETERS.items():
            ros.declare(self, name, default, description, range=limits,
                        step=_STEP.get(name, 0))
            reason = _validate(name, self.get_parameter(name).value)
            if reason is not None:
                raise ValueError(f'{name} {reason}')
        self.add_on_set_parameters_callback(self.on_set_parameters)
        latched, status_qos = ros.LATCHED, ros.STATUS
        self.trajectory_publisher = self.create_publisher(TrajectorySet, topics.TRAJECTORIES,
                                                          latched)
        self.status_publisher = self.create_publisher(PlanStatus, topics.PLAN_STATUS,
                                                      status_qos)
        self.subscription = self.create_subscription(NominalPlan, topics.NOMINAL,
                                                     self.on_nominal, latched)

    def on_set_parameters(self, parameters):
        for parameter in parameters:
            if parameter.name not in PARAMETERS:
                continue
            reason = _validate(parameter.name, parameter.value)
            if reason is not None:
                return SetParametersResult(successful=False,
                                           reason=f'{parameter.name} {reason}')
        return SetParametersResult(successful=True)

    def _value(self, name):
        return self.get_parameter(name).value

    def settings(self):
        """Limits, actuator, room and smoother options from the current parameters."""
        limits = Limits(*(float(self._value(k)) for k in ('v_h', 'a_h', 'v_v', 'a_v')))
        actuator = None
        if self._value('check_actuator'):
            actuator = ActuatorLimits(math.radians(self._value('max_tilt_deg')),
                                      float(self._value('thrust_min')),
                                      float(self._value('thrust_max')))
        room = Room.from_bounds(self._value('room')) if self._value('check_room') else None
        options = SmootherOptions(
            jerk_weight=float(self._value('jerk_weight')),
            fit_weight=float(self._value('fit_weight')),
            knot_interval=float(self._value('knot_interval')),
            polygon_sides=int(self._value('polygon_sides')),
            refine_rounds=int(self._value('refine_rounds')),
            local_rounds=int(self._value('local_rounds')),
            refine_gain=float(self._value('refine_gain')),
            time_scale_step=float(self._value('time_scale_step')),
            max_time_scale=float(self._value('max_time_scale')),
            check_dt=float(self._value('sample_dt')))
        return limits, actuator, room, options

    def on_nominal(self, msg):
        receipt = self.get_clock().now()
        try:
            times, positions, names = nominal_from_msg(msg)
            radius = msg.radius if msg.radius > 0 else float(self._value('radius'))
            half_height = msg.half_height if msg.half_height > 0 \
                else float(self._value('half_height'))
            limits, actuator, room, options = self.settings()
            result = smooth_plan(times, positions, limits, radius, half_height, actuator,
                                 room, names, options,
                                 start_radius=min(float(self._value('start_radius')), radius))
        except (ValueError, SmoothingError) as error:
            reason = ' '.join(str(error).split())
            self.get_logger().error(f'switch {msg.switch_id}: refused: {reason}')
            self.publish_status(msg.switch_id, False, reason)
            return
        except Exception as error:      # a bug must not take the node down or publish
            reason = f'internal error while smoothing: {type(error).__name__}: {error}'
            self.get_logger().error(f'switch {msg.switch_id}: refused: {reason}')
            self.publish_status(msg.switch_id, False, ' '.join(reason.split()))
            return
        delay = Duration(seconds=float(self._value('start_delay')))
        start = receipt + delay
        done = self.get_clock().now()
        if (start - done).nanoseconds < delay.nanoseconds // 2:
            # smoothing ate most of the delay: keep the controllers' head start
            self.get_logger().warning(
                f'switch {msg.switch_id}: smoothing took '
                f'{(done - receipt).nanoseconds * 1e-9:.2f} s; start moved to publication '
                'time + start_delay')
            start = done + delay
        out = TrajectorySet(switch_id=msg.switch_id, pattern=msg.pattern,
                            duration=result.duration, check=check_to_msg(result.check))
        out.header.stamp = start.to_msg()
        out.header.frame_id = topics.WORLD_FRAME
        out.trajectories = [curve_to_msg(name, curve)
                            for name, curve in zip(names, result.curves)]
        self.trajectory_publisher.publish(out)
        check = result.check
        summary = (f'{len(names)} trajectories, {result.duration:.2f} s, min horizontal '
                   f'separation {check.min_horizontal_separation:.3f} m')
        if check.worst_pair:
            summary += (f' ({check.worst_pair[0]}/{check.worst_pair[1]} at '
                        f'{check.worst_time:.2f} s)')
        if result.time_scale > 1:
            summary += f', maneuvers slowed up to x{result.time_scale:.3g}'
        if result.rounds:
            summary += f', {result.rounds} refinement rounds'
        self.get_logger().info(f'switch {msg.switch_id}: published {summary}')
        self.publish_status(msg.switch_id, True, summary)

    def publish_status(self, switch_id, ok, message):
        self.status_publisher.publish(plan_status(
            PlanStatus.STAGE_SMOOTHER, switch_id, ok, message, self.get_clock().now().to_msg()))


def main(args=None):
    # a bad override: one line, exit 2 (formation_core.ros.run_node)
    return ros.run_node('spline_smoother', SplineSmoother, args, prefix='bad parameter: ')


if __name__ == '__main__':
    sys.exit(main())
