"""N drones' outer loops stepped together: the team controller's algorithm, without ROS.

:class:`TeamTracker` holds one :class:`rpt_controller.tracker.Tracker` per drone, so every
rule of the per-drone loop (acting, hold point, stale plans, team hold, join tolerance, stale
pose) is the per-drone implementation itself, and steps them all at one time with the
arithmetic batched across drones:

* the B-spline reference: every tracking drone's trajectory is evaluated at its virtual time
  in one vectorised pass (:func:`curve_states`: position, velocity and acceleration of N
  different curves, each at its own time, from one span lookup per curve, the
  ``formation_core.bspline`` basis on arrays);
* the RPT control law, the command limits and the exact integral update of every drone that
  runs the law this step (:func:`rpt_steps`: the arithmetic of
  :meth:`rpt_controller.rpt.AxisRpt.step` on (N, 3) arrays).

* the Kalman filter (:mod:`rpt_controller.estimator`): the pose update
  (:meth:`TeamTracker.on_poses`: the mean's propagation under the recorded commands, the
  covariance prediction, the gate and the update of every drone with a new fix in one pass,
  :func:`~rpt_controller.estimator.update_filters`, which ``PoseFilter.update`` also is) and
  the prediction of every fresh drone to the step time
  (:func:`~rpt_controller.estimator.estimate_filters`, which ``PoseFilter.estimate`` is).

What stays per drone (plain Python on 3-vectors): the rules of
:meth:`~rpt_controller.tracker.Tracker.begin_step` and
:meth:`~rpt_controller.tracker.Tracker.finish_step`, the filter's rules on a fix (start, old,
gap, outlier count) and the gathering of each filter's recorded commands, and the
hover-and-brake of a stale pose.

The numbers are those of N independent Trackers stepped one by one (the test
``test_team.py`` compares them).
"""

import bisect

import numpy as np

from formation_core.bspline import _basis
from formation_core.flatness import limit_acceleration

from rpt_controller.estimator import estimate_filters, update_filters
from rpt_controller.tracker import Step, Tracker, TrackerConfig


class CurveBatch:
    """Several B-spline curves of one degree (>= 2) packed for evaluation in one pass.

    Parameters
    ----------
    curves : sequence of formation_core.bspline.BSplineCurve
    """

    def __init__(self, curves):
        self.curves = list(curves)
        if not self.curves:
            raise ValueError('a curve batch needs at least one curve')
        p = self.curves[0].degree
        if p < 2 or any(curve.degree != p for curve in self.curves):
            raise ValueError('the curves must all have one degree >= 2')
        self.degree = p
        # one flat knot vector and one flat control-point array per derivative order: curve
        # i's span index is offset by where its knots start, its points by where they start
        self.knots = np.concatenate([curve.knots for curve in self.curves])
        self.knot_offsets = np.cumsum([0] + [len(c.knots) for c in self.curves[:-1]])
        self.points, self.point_offsets = [], []
        for r in range(3):
            self.points.append(np.concatenate([c._points[r] for c in self.curves]))
            self.point_offsets.append(
                np.cumsum([0] + [len(c._points[r]) for c in self.curves[:-1]]))

    def states(self, times):
        """Position, velocity and acceleration of each curve at its own time.

        Parameters
        ----------
        times : sequence of float, length N
            One time per curve, s from its start (clamped to its domain).

        Returns
        -------
        position, velocity, acceleration : numpy.ndarray, shape (N, d)
        """
        curves, p = self.curves, self.degree
        if len(times) != len(curves):
            raise ValueError(f'need one time per curve: {len(curves)} curves, '
                             f'{len(times)} times')
        spans = np.empty(len(curves), dtype=np.intp)
        inside = np.empty(len(curves))
        for i, (curve, t) in enumerate(zip(curves, times)):
            x = min(max(float(t), curve.start), curve.end)
            inside[i] = x
            # the span lookup of BSplineCurve's scalar path
            spans[i] = min(bisect.bisect_right(curve._knot_list, x) - 1, curve._span_end)
        levels = _basis(self.knots, p, spans + self.knot_offsets, inside, p - 2)
        out = []
        for r in range(3):
            first = spans - p + self.point_offsets[r]
            points, weights = self.points[r], levels[p - r]
            values = weights[0][:, None] * points[first]
            for j in range(1, len(weights)):
                values += weights[j][:, None] * points[first + j]
            out.append(values)
        return out


def curve_states(curves, times):
    """Position, velocity and acceleration of each curve at its own time, in one pass
    (:class:`CurveBatch`); shapes (N, d).

    Parameters
    ----------
    curves : sequence of formation_core.bspline.BSplineCurve
        The curves (m, world ENU, time s).
    times : sequence of float
        The time at which to evaluate each curve, s.
    """
    return CurveBatch(curves).states(times)


def limit_commands(raw, limits):
    """:meth:`rpt_controller.rpt.CommandLimits.apply` on an (N, 3) array of commands.

    Parameters
    ----------
    raw : numpy.ndarray, shape (N, 3)
        Kinematic acceleration commands, m/s^2, world ENU.
    limits : rpt_controller.rpt.CommandLimits
        Horizontal and vertical acceleration limits (m/s^2) and the actuator limits.

    Returns
    -------
    limited : numpy.ndarray, shape (N, 3)
    saturated : numpy.ndarray of bool, shape (N,)
    """
    limited = raw.copy()
    horizontal = np.hypot(limited[:, 0], limited[:, 1])
    over = horizontal > limits.accel_h
    limited[over, :2] *= (limits.accel_h / horizontal[over])[:, None]
    limited[:, 2] = np.clip(limited[:, 2], -limits.accel_v, limits.accel_v)
    if limits.actuator_can_bind:
        limited, _ = limit_acceleration(limited, limits.actuator)
    return limited, np.any(np.abs(limited - raw) > 1e-9, axis=1)


def rpt_steps(rpts, error, error_rate, feedforward, integrate, dt):
    """:meth:`rpt_controller.rpt.AxisRpt.step` of several drones in one vectorised pass.

    Reads and updates each ``AxisRpt``'s integral and hand-over offset.

    Parameters
    ----------
    rpts : sequence of rpt_controller.rpt.AxisRpt
        One per drone, all with one :class:`~rpt_controller.rpt.CommandLimits`.
    error, error_rate, feedforward : numpy.ndarray, shape (N, 3)
        As for ``AxisRpt.step``.
    integrate : numpy.ndarray of bool, shape (N,)
    dt : numpy.ndarray, shape (N,)
        Length of each drone's step, s.

    Returns
    -------
    command : numpy.ndarray, shape (N, 3)
    saturated : numpy.ndarray of bool, shape (N,)
    """
    limits = rpts[0].limits
    if any(rpt.limits != limits for rpt in rpts):
        raise ValueError('the drones stepped together must share their command limits')
    k = np.stack([rpt.k for rpt in rpts])
    integral = np.stack([rpt.integral for rpt in rpts])
    offset = np.stack([rpt.offset for rpt in rpts])
    blend = np.array([rpt.blend_time for rpt in rpts])
    h = np.asarray(dt, dtype=float)
    raw = (feedforward + k[:, :, 0] * integral + k[:, :, 1] * error
           + k[:, :, 2] * error_rate) + offset
    offset = offset * np.exp(-h / blend)[:, None]
    limited, saturated = limit_commands(raw, limits)
    hh = h[:, None]
    applied = limited - feedforward
    increment = hh * error + (hh * hh / 2.0) * error_rate - (hh ** 3 / 6.0) * applied
    windup = np.array([rpt.anti_windup for rpt in rpts]) & saturated
    if np.any(windup):
        excess = raw - limited
        pushing = (np.abs(excess) > 1e-9) & (excess * k[:, :, 0] * increment > 0)
        increment = np.where(pushing & windup[:, None], 0.0, increment)
    integral = np.where(np.asarray(integrate, dtype=bool)[:, None], integral + increment,
                        integral)
    for i, rpt in enumerate(rpts):
        rpt.integral, rpt.offset = integral[i], offset[i]
    return limited, saturated


class TeamTracker:
    """The outer loops of a team of drones, stepped together (see the module docstring).

    Parameters
    ----------
    names : sequence of str
        The drones, in order.
    config : TrackerConfig
        Settings shared by every drone.
    """

    def __init__(self, names, config=TrackerConfig()):
        names = list(names)
        if not names:
            raise ValueError('a team needs at least one drone')
        if len(set(names)) != len(names):
            raise ValueError(f'drone names must be unique, got {names}')
        self.names = names
        self.config = config
        self.trackers = [Tracker(config) for _ in names]
        #: the packed curves of the last step, reused while the active plans stay the same
        self._batch = None

    def reconfigure(self, config):
        """New settings for every drone in flight (:meth:`Tracker.reconfigure`).

        Parameters
        ----------
        config : rpt_controller.tracker.TrackerConfig
            The new settings.
        """
        for tracker in self.trackers:
            tracker.reconfigure(config)
        self.config = config

    def on_poses(self, fixes):
        """Fixes for several drones: ``fixes[i]`` is a list of ``(stamp s, position (3,))``
        of drone ``i``, in arrival order. Returns the verdicts, per drone.

        The same as :meth:`Tracker.on_pose` of each fix in turn, with the filter update
        batched across drones (:func:`rpt_controller.estimator.update_filters`): the k-th fix
        of every drone that has one in one pass.

        Parameters
        ----------
        fixes : sequence of list of (float, array_like)
            Per drone, in team order: its fixes ``(stamp s, position m, world ENU)``.
        """
        verdicts = [[] for _ in fixes]
        depth = max((len(f) for f in fixes), default=0)
        for k in range(depth):
            drones = [i for i, f in enumerate(fixes) if len(f) > k]
            results = update_filters([self.trackers[i].filter for i in drones],
                                     [fixes[i][k][0] for i in drones],
                                     [fixes[i][k][1] for i in drones])
            for i, verdict in zip(drones, results):
                verdicts[i].append(self.trackers[i].note_fix(verdict))
        return verdicts

    def step(self, now):
        """One control step of every drone at ``now`` (s).

        Parameters
        ----------
        now : float
            Control time, s.

        Returns
        -------
        list of rpt_controller.tracker.Step
            In the order of :attr:`names`.
        """
        trackers = self.trackers
        # the references: every active plan's curve at its virtual time, in one pass
        planned = [(i, tracker.planned_time(now)) for i, tracker in enumerate(trackers)]
        planned = [(i, curve_s) for i, curve_s in planned if curve_s is not None]
        for tracker in trackers:
            tracker.precomputed = None
        if planned:
            curves = [curve for _, (curve, _) in planned]
            times = [s for _, (_, s) in planned]
            batch = self._batch
            if batch is None or len(batch.curves) != len(curves) \
                    or any(a is not b for a, b in zip(batch.curves, curves)):
                try:
                    batch = self._batch = CurveBatch(curves)
                except ValueError:          # mixed degrees: each tracker evaluates its own
                    batch = self._batch = None
            if batch is not None:
                p, v, a = batch.states(times)
                for row, (i, (curve, s)) in enumerate(planned):
                    trackers[i].precomputed = (curve, s, (p[row], v[row], a[row]))
        # every filter's estimate at ``now``, in one pass
        fresh = [i for i, tracker in enumerate(trackers) if not tracker.stale_at(now)]
        if fresh:
            positions, velocities = estimate_filters([trackers[i].filter for i in fresh],
                                                     [now] * len(fresh))
            for row, i in enumerate(fresh):
                trackers[i].precomputed_estimate = (now, positions[row], velocities[row])
        # the rules per drone, up to the law
        steps = [tracker.begin_step(now) for tracker in trackers]
        law = [i for i, step in enumerate(steps) if not isinstance(step, Step)]
        if law:
            inputs = [steps[i] for i in law]
            command, saturated = rpt_steps(
                [trackers[i].rpt for i in law],
                np.stack([x.error for x in inputs]), np.stack([x.error_rate for x in inputs]),
                np.stack([x.feedforward for x in inputs]),
                np.array([x.acting for x in inputs]), np.array([x.dt for x in inputs]))
            for row, i in enumerate(law):
                steps[i] = trackers[i].finish_step(steps[i], command[row],
                                                   bool(saturated[row]))
        for tracker in trackers:
            tracker.precomputed = tracker.precomputed_estimate = None
        return steps
