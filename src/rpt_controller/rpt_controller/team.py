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
  :meth:`rpt_controller.rpt.AxisRpt.step` on (N, 3) arrays, :func:`rpt_law`);
* the Kalman filter (:mod:`rpt_controller.estimator`): the pose update
  (:meth:`TeamTracker.on_poses`: the mean's propagation under the recorded commands, the
  covariance prediction, the gate and the update of every drone with a new fix in one pass,
  :func:`~rpt_controller.estimator.update_filters`, which ``PoseFilter.update`` also is) and
  the prediction of every fresh drone to the step time
  (:func:`~rpt_controller.estimator.estimate_filters`, which ``PoseFilter.estimate`` is);
* the common step (:meth:`TeamTracker._common_steps`): for every drone whose step takes no
  rare rule (:meth:`TeamTracker._common`: the team's settings, stepped before, a fresh
  estimate, not recovering, no acting-to-not-acting change, no take-over at this tick, no
  team hold's stop), what :meth:`~rpt_controller.tracker.Tracker.begin_step` and
  :meth:`~rpt_controller.tracker.Tracker.finish_step` do, on arrays: the reference or the
  hold point, the resets of a vehicle that does not act, the law (:func:`rpt_law`), the lag,
  the command recorded for the filter (:func:`~rpt_controller.estimator.command_filters`),
  and the steps as columns (:class:`TeamSteps`).

What stays per drone (plain Python on 3-vectors): the rare rules (``begin_step`` /
``finish_step`` of every other drone, with the references, estimates and law still batched),
the filter's rules on a fix (start, old, gap, outlier count) and the gathering of each
filter's recorded commands, and the hover-and-brake of a stale pose.

The numbers are those of N independent Trackers stepped one by one (``test_team.py``
compares them on a scenario and on random sequences through every path; the common step is
the second form of the per-drone rules it keeps equal).
"""

from bisect import bisect_right
from collections.abc import Sequence

import numpy as np

from formation_core.bspline import _basis
from formation_core.flatness import limit_acceleration

from rpt_controller.estimator import command_filters, estimate_filters, update_filters
from rpt_controller.tracker import (STATE_FINISHED, STATE_HOLD, STATE_TRACKING, Step, Tracker,
                                    TrackerConfig)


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
        # what the span lookup reads, per curve
        self._starts = np.array([curve.start for curve in self.curves])
        self._ends = np.array([curve.end for curve in self.curves])
        self._knot_lists = [curve._knot_list for curve in self.curves]
        self._span_ends = [curve._span_end for curve in self.curves]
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
        if len(times) != len(self.curves):
            raise ValueError(f'need one time per curve: {len(self.curves)} curves, '
                             f'{len(times)} times')
        p = self.degree
        inside = np.minimum(np.maximum(np.asarray(times, dtype=float), self._starts),
                            self._ends)
        # the span lookup of BSplineCurve's scalar path
        spans = np.array([min(bisect_right(knots, x) - 1, last) for knots, x, last
                          in zip(self._knot_lists, inside.tolist(), self._span_ends)],
                         dtype=np.intp)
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


def rpt_law(k, integral, offset, blend_time, limits, anti_windup, error, error_rate,
            feedforward, integrate, dt):
    """The arithmetic of :meth:`rpt_controller.rpt.AxisRpt.step` on (N, 3) arrays: the command,
    the hand-over offset's decay, the limits and the exact integral update with anti-windup.

    Parameters
    ----------
    k : numpy.ndarray, shape (N, 3, 3) or (3, 3)
        Per axis ``[K_i, K_p, K_d]`` (``AxisRpt.k``), per drone or shared.
    integral, offset : numpy.ndarray, shape (N, 3)
        Each drone's integral (m s) and hand-over offset (m/s^2) before the step.
    blend_time : float or numpy.ndarray, shape (N,)
        Time constant of the offset's decay, s.
    limits : rpt_controller.rpt.CommandLimits
        Shared by every drone.
    anti_windup : bool or numpy.ndarray of bool, shape (N,)
    error, error_rate, feedforward : numpy.ndarray, shape (N, 3)
        As for ``AxisRpt.step`` (m, m/s, m/s^2).
    integrate : numpy.ndarray of bool, shape (N,)
    dt : numpy.ndarray, shape (N,)
        Length of each drone's step, s.

    Returns
    -------
    command : numpy.ndarray, shape (N, 3)
        Limited acceleration, m/s^2.
    saturated : numpy.ndarray of bool, shape (N,)
    integral, offset : numpy.ndarray, shape (N, 3)
        After the step (new arrays).
    """
    k = np.asarray(k, dtype=float)
    k_i, k_p, k_d = k[..., 0], k[..., 1], k[..., 2]
    h = np.asarray(dt, dtype=float)
    raw = (feedforward + k_i * integral + k_p * error + k_d * error_rate) + offset
    offset = offset * np.exp(-h / blend_time)[:, None]
    limited, saturated = limit_commands(raw, limits)
    hh = h[:, None]
    applied = limited - feedforward
    increment = hh * error + (hh * hh / 2.0) * error_rate - (hh ** 3 / 6.0) * applied
    windup = np.asarray(anti_windup, dtype=bool) & saturated
    if np.any(windup):
        excess = raw - limited
        pushing = (np.abs(excess) > 1e-9) & (excess * k_i * increment > 0)
        increment = np.where(pushing & windup[:, None], 0.0, increment)
    integral = np.where(np.asarray(integrate, dtype=bool)[:, None], integral + increment,
                        integral)
    return limited, saturated, integral, offset


def rpt_steps(rpts, error, error_rate, feedforward, integrate, dt):
    """:meth:`rpt_controller.rpt.AxisRpt.step` of several drones in one vectorised pass
    (:func:`rpt_law` on their states).

    Reads and updates each ``AxisRpt``'s integral and hand-over offset.

    Parameters
    ----------
    rpts : sequence of rpt_controller.rpt.AxisRpt
        One per drone, all with one :class:`~rpt_controller.rpt.CommandLimits`.
    error, error_rate, feedforward, integrate, dt
        As for :func:`rpt_law`.

    Returns
    -------
    command, saturated
        As :func:`rpt_law`'s.
    """
    limits = rpts[0].limits
    if any(rpt.limits != limits for rpt in rpts):
        raise ValueError('the drones stepped together must share their command limits')
    limited, saturated, integral, offset = rpt_law(
        np.stack([rpt.k for rpt in rpts]), np.stack([rpt.integral for rpt in rpts]),
        np.stack([rpt.offset for rpt in rpts]), np.array([rpt.blend_time for rpt in rpts]),
        limits, np.array([rpt.anti_windup for rpt in rpts]), error, error_rate, feedforward,
        integrate, dt)
    for i, rpt in enumerate(rpts):
        rpt.integral, rpt.offset = integral[i], offset[i]
    return limited, saturated


class TeamSteps(Sequence):
    """The steps of every drone at one tick, as columns; ``steps[i]`` is drone ``i``'s
    :class:`~rpt_controller.tracker.Step` (built on demand).

    The node reads the columns (every setpoint from :attr:`acceleration` in one pass, the
    status keys from the lists) and builds a :class:`Step` only for a status it sends.

    Parameters
    ----------
    now : float
        Time of the tick, s.
    count : int
        Number of drones.

    Attributes
    ----------
    time : float
        Time of the tick, s.
    acceleration, position_error, reference, position, velocity : numpy.ndarray, shape (N, 3)
        As in :class:`Step` (m/s^2, m, m, m, m/s).
    state, switch_id, virtual_time, s_dot, saturated, stale, acting : list
        As in :class:`Step`, one per drone (Python numbers and bools).
    """

    def __init__(self, now, count):
        self.time = float(now)
        self.acceleration = np.zeros((count, 3))
        self.position_error = np.zeros((count, 3))
        self.reference = np.zeros((count, 3))
        self.position = np.full((count, 3), np.nan)
        self.velocity = np.full((count, 3), np.nan)
        self.state = [STATE_HOLD] * count
        self.switch_id = [0] * count
        self.virtual_time = [0.0] * count
        self.s_dot = [1.0] * count
        self.saturated = [False] * count
        self.stale = [False] * count
        self.acting = [False] * count

    def __len__(self):
        return len(self.state)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if not -len(self) <= index < len(self):
            raise IndexError(f'drone index {index} out of range for {len(self)} drones')
        return Step(time=self.time, acceleration=self.acceleration[index].copy(),
                    state=self.state[index], switch_id=self.switch_id[index],
                    position_error=self.position_error[index].copy(),
                    virtual_time=self.virtual_time[index], s_dot=self.s_dot[index],
                    saturated=self.saturated[index], stale=self.stale[index],
                    reference=self.reference[index].copy(),
                    position=self.position[index].copy(),
                    velocity=self.velocity[index].copy(), acting=self.acting[index])

    def put(self, index, step):
        """Write drone ``index``'s :class:`Step` into the columns.

        Parameters
        ----------
        index : int
            The drone's row.
        step : rpt_controller.tracker.Step
            Its step.
        """
        self.acceleration[index] = step.acceleration
        self.position_error[index] = step.position_error
        self.reference[index] = step.reference
        self.position[index] = step.position
        self.velocity[index] = step.velocity
        self.state[index] = step.state
        self.switch_id[index] = step.switch_id
        self.virtual_time[index] = step.virtual_time
        self.s_dot[index] = step.s_dot
        self.saturated[index] = bool(step.saturated)
        self.stale[index] = step.stale
        self.acting[index] = step.acting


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
        #: the config whose gains ``_k`` are (:meth:`_gains`)
        self._gains_of = self._k = None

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

    def _gains(self):
        """``AxisRpt.k`` of :attr:`config` (every tracker's ``rpt`` is made from it)."""
        if self._gains_of is not self.config:
            self._gains_of, self._k = self.config, self.config.make_rpt().k
        return self._k

    def _common(self, now):
        """The drones whose step at ``now`` takes the common path, and whether each acts.

        The common path: the team's settings, stepped before, a fresh estimate (not stale,
        not recovering from a stale pose or new gains), no acting-to-not-acting change, no
        plan to take over at ``now``, and either no active plan (hold) or one without a team
        hold's stop. Every other drone's step is :meth:`Tracker.begin_step` /
        :meth:`Tracker.finish_step` (the rare rules: first fix, stale pose, take-over,
        reconfiguration, team hold, the vehicle stopping).
        """
        config = self.config
        vehicle_timeout, pose_timeout = config.vehicle_timeout, config.pose_timeout
        common, acting, rare = [], [], []
        for index, tracker in enumerate(self.trackers):
            # Tracker.acting_at and Tracker.stale_at, inlined (they run for every drone)
            acts = tracker.accepting is True and (
                tracker.state_time is None or now - tracker.state_time <= vehicle_timeout)
            stamp = tracker.filter.stamp
            pending, plan = tracker.pending, tracker.active
            if (tracker.config is config and tracker.last_time is not None
                    and stamp is not None and not tracker.invalid_pose
                    and now - stamp <= pose_timeout
                    and not tracker.was_stale and not tracker.rebase
                    and (acts or not tracker.was_acting)
                    and (pending is None or now < pending.start)
                    and (plan is None or plan.stop is None)):
                common.append(index)
                acting.append(acts)
            else:
                rare.append(index)
        return common, acting, rare

    def step(self, now):
        """One control step of every drone at ``now`` (s).

        The numbers of :meth:`Tracker.step` of each drone (see the module docstring): the
        common path on arrays across drones, the rare rules per drone.

        Parameters
        ----------
        now : float
            Control time, s.

        Returns
        -------
        TeamSteps
            In the order of :attr:`names`; ``steps[i]`` is a
            :class:`~rpt_controller.tracker.Step`.
        """
        trackers = self.trackers
        steps = TeamSteps(now, len(trackers))
        common, acting, rare = self._common(now)
        # the references: every active plan's curve at its virtual time, in one pass
        planned = [(i, tracker.planned_time(now)) for i, tracker in enumerate(trackers)]
        planned = [(i, curve_s) for i, curve_s in planned if curve_s is not None]
        reference, p, v, a = {}, None, None, None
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
                reference = {i: row for row, (i, _) in enumerate(planned)}
        # every fresh filter's estimate at ``now``, in one pass
        fresh = common + [i for i in rare if not trackers[i].stale_at(now)]
        estimates, positions, velocities = {}, None, None
        if fresh:
            positions, velocities = estimate_filters([trackers[i].filter for i in fresh],
                                                     [now] * len(fresh))
            estimates = {i: row for row, i in enumerate(fresh)}
        if common:
            rows = [estimates[i] for i in common]
            self._common_steps(now, common, acting, positions[rows], velocities[rows],
                               p, v, a, reference, steps)
        if rare:
            self._rare_steps(now, rare, reference, (p, v, a), estimates,
                             (positions, velocities), steps)
        return steps

    def _common_steps(self, now, common, acting, position, velocity, p, v, a, reference,
                      steps):
        """The common path (:meth:`_common`) of the drones ``common`` on arrays: the hold
        point or the reference, the law, the lag, the recorded command; into ``steps``."""
        config, trackers = self.config, self.trackers
        chosen = [trackers[i] for i in common]
        count = len(chosen)
        acting = np.array(acting, dtype=bool)
        last = np.array([tracker.last_time for tracker in chosen])
        elapsed = np.maximum(0.0, now - last)
        plans = [tracker.active for tracker in chosen]
        tracking = [row for row, plan in enumerate(plans) if plan is not None]
        holding = [row for row, plan in enumerate(plans) if plan is None]
        p_r, v_r, a_r = np.zeros((count, 3)), np.zeros((count, 3)), np.zeros((count, 3))
        s_dot = np.ones(count)
        finished = np.zeros(count, dtype=bool)
        integral = np.array([tracker.rpt.integral for tracker in chosen], dtype=float)
        offset = np.array([tracker.rpt.offset for tracker in chosen], dtype=float)
        if tracking:
            where = [reference.get(common[row]) for row in tracking]
            if any(row is None for row in where):     # no batch: each curve on its own
                states = [trackers[common[row]]._curve_state(*trackers[common[row]]
                                                             .planned_time(now))
                          for row in tracking]
                p_t, v_t, a_t = (np.array([state[j] for state in states]) for j in range(3))
            else:
                p_t, v_t, a_t = p[where], v[where], a[where]
            done = np.array([plans[row].s >= plans[row].curve.end for row in tracking])
            rate = np.ones(len(tracking))
            if config.k_s > 0.0:
                rate = np.exp(-config.k_s * np.sqrt(
                    np.sum((p_t - position[tracking]) ** 2, axis=1)))
            rate[done] = 1.0
            v_t, a_t = v_t * rate[:, None], a_t * (rate * rate)[:, None]
            v_t[done] = 0.0
            a_t[done] = 0.0
            p_r[tracking], v_r[tracking], a_r[tracking] = p_t, v_t, a_t
            s_dot[tracking], finished[tracking] = rate, done
        latched = []
        if holding:
            # the hold point: latched once the vehicle acts on a settled filter, else it
            # follows the estimate (and the integral and offset start from zero)
            for row in holding:
                tracker = chosen[row]
                if not acting[row]:
                    tracker.hold_latched = False
                if tracker.hold_latched:
                    p_r[row] = tracker.hold_point
                    latched.append(row)
            latched = set(latched)
            following = [row for row in holding if row not in latched]
            if following:
                p_r[following] = position[following]
                integral[following] = 0.0
                offset[following] = 0.0
                for row in following:
                    tracker = chosen[row]
                    tracker.hold_point = position[row].copy()
                    tracker.hold_latched = bool(acting[row]) and tracker.unsettled == 0
        idle = ~acting
        integral[idle] = 0.0
        offset[idle] = 0.0
        error, error_rate = p_r - position, v_r - velocity
        command, saturated, integral, offset = rpt_law(
            self._gains(), integral, offset, config.blend_time, config.limits,
            config.anti_windup, error, error_rate, a_r, acting,
            np.minimum(elapsed, 5.0 * config.dt))
        applied = np.where(acting[:, None], command, 0.0)
        if tracking:
            lag = [plans[row].lag for row in tracking] + (1.0 - s_dot[tracking]) \
                * elapsed[tracking]
            for row, value in zip(tracking, lag.tolist()):
                if not finished[row]:
                    plans[row].lag = value
        for row, tracker in enumerate(chosen):
            tracker.last_time = now
            tracker.was_acting = bool(acting[row])
            rpt = tracker.rpt
            rpt.integral, rpt.offset = integral[row], offset[row]
            tracker.last_command = applied[row]
        if config.command_input:
            command_filters([tracker.filter for tracker in chosen], now, applied)
        # the steps, as columns
        steps.acceleration[common] = command
        steps.position_error[common] = error
        steps.reference[common] = p_r
        steps.position[common] = position
        steps.velocity[common] = velocity
        state = np.where(finished, STATE_FINISHED, STATE_TRACKING).tolist()
        for row in holding:
            state[row] = STATE_HOLD
        s_dot, saturated, acting = s_dot.tolist(), saturated.tolist(), acting.tolist()
        for row, (index, plan) in enumerate(zip(common, plans)):
            steps.state[index] = state[row]
            if plan is not None:
                steps.switch_id[index], steps.virtual_time[index] = plan.switch_id, plan.s
            steps.s_dot[index] = s_dot[row]
            steps.saturated[index] = saturated[row]
            steps.acting[index] = acting[row]

    def _rare_steps(self, now, rare, reference, states, estimates, estimated, steps):
        """:meth:`Tracker.begin_step` / :meth:`Tracker.finish_step` of the drones ``rare``,
        with the batch's references and estimates and the law in one pass; into ``steps``."""
        trackers = self.trackers
        (p, v, a), (positions, velocities) = states, estimated
        for i in rare:
            tracker = trackers[i]
            if i in reference:
                row = reference[i]
                curve, s = tracker.planned_time(now)
                tracker.precomputed = (curve, s, (p[row], v[row], a[row]))
            if i in estimates:
                row = estimates[i]
                tracker.precomputed_estimate = (now, positions[row], velocities[row])
        begun = [trackers[i].begin_step(now) for i in rare]
        law = [row for row, step in enumerate(begun) if not isinstance(step, Step)]
        if law:
            inputs = [begun[row] for row in law]
            command, saturated = rpt_steps(
                [trackers[rare[row]].rpt for row in law],
                np.stack([x.error for x in inputs]), np.stack([x.error_rate for x in inputs]),
                np.stack([x.feedforward for x in inputs]),
                np.array([x.acting for x in inputs]), np.array([x.dt for x in inputs]))
            for j, row in enumerate(law):
                begun[row] = trackers[rare[row]].finish_step(begun[row], command[j],
                                                             bool(saturated[j]))
        for i, step in zip(rare, begun):
            trackers[i].precomputed = trackers[i].precomputed_estimate = None
            steps.put(i, step)
