"""One drone's outer loop: trajectories, hold point, pose filter, virtual time, RPT, limits.

:class:`Tracker` is everything the ``rpt_controller`` node does, without ROS: the node feeds it
poses (:meth:`Tracker.on_pose`), autopilot states (:meth:`Tracker.on_vehicle_state`) and
trajectories (:meth:`Tracker.on_trajectory`) as they arrive and calls :meth:`Tracker.step` at
the control rate; each step returns the limited acceleration setpoint and the tracking status.

Rules (the lead's contracts, DESIGN.md and the issue):

* No trajectory: hold. While the last vehicle state says the vehicle is not acting on
  setpoints (or is landed), the hold point follows the estimate and the integrator is reset;
  once it acts on them the hold point stays where it was latched. It is latched only once the
  filter has fused ``latch_poses`` fixes since it (re)started: a hold point taken from the
  first fix after a gap carries that fix's noise (0.1 m, or an outlier) for the whole hold.
  With no vehicle state ever received the first settled estimate is held.
* A trajectory waits for its start stamp; until then the tracker keeps doing what it did (hold,
  or the previous trajectory). At the start stamp it takes over without a jump in the
  setpoint: the difference between the last setpoint and the new reference's command fades out
  over ``blend_time`` (bumpless transfer; the integral is left alone). After its end the
  tracker holds the end point (``FINISHED``).
* The reference is the trajectory at virtual time ``s``, ``ds/dt = exp(-k_s |p_e|)`` (Section
  6.2): ``p_r = P(s)``, ``v_r = s' P'(s)``, ``a_r = s'^2 P''(s)`` (the ``s''`` term, a
  derivative of a noisy error norm, is left out). ``k_s = 0`` is real time.
* Pose older than ``pose_timeout`` or not finite: stale. The integrator stops, the command is
  hover-and-brake (the last velocity estimate is braked to zero with time constant
  ``brake_time``, dead-reckoned on the commands), the stale flag is raised. The reference keeps
  running in real time (``s' = 1``), so on recovery the drone rejoins the team's checked plan
  rather than flying it late. When fixes return the filter restarts from them and the loop
  resumes, again without a jump in the setpoint.

Times are seconds on one clock (ROS time in the node), passed in.
"""

from dataclasses import dataclass, field
import math

import numpy as np

from rpt_controller.checks import non_negative, positive
from rpt_controller.estimator import PoseFilter
from rpt_controller.rpt import AxisRpt, CommandLimits, HORIZONTAL, RptGains, VERTICAL

#: Tracking states; the values of formation_msgs/TrackingStatus.STATE_*.
STATE_HOLD = 0
STATE_TRACKING = 1
STATE_FINISHED = 2
STATE_STALE = 3


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of one drone's outer loop.

    Parameters
    ----------
    rate : float
        Control rate, Hz.
    horizontal, vertical : rpt_controller.rpt.RptGains
        Design of the x/y and z channels.
    limits : rpt_controller.rpt.CommandLimits
        Acceleration, tilt and thrust limits on the command.
    k_s : float
        Virtual-vehicle gain, 1/m (0: real time).
    pose_timeout : float
        A pose older than this is stale, s.
    brake_time : float
        Time constant of the hover-and-brake, s.
    blend_time : float
        Time constant, s, over which a hand-over (new trajectory, pose recovery, new gains)
        fades from the last setpoint into the new command.
    position_noise : tuple of 3 floats
        Standard deviation of a UWB fix per axis, m.
    accel_noise : tuple of 3 floats
        Kalman acceleration noise density per axis, m/s^2/sqrt(Hz).
    gate : float
        Chi-square outlier gate of the filter (0: off).
    anti_windup : bool
        Conditional integration under saturation.
    latch_poses : int
        Fixes the filter must have fused since it (re)started before a hold point is latched.
    command_input : bool
        Give the filter the commanded accelerations as a known input.
    """

    rate: float = 50.0
    horizontal: RptGains = HORIZONTAL
    vertical: RptGains = VERTICAL
    limits: CommandLimits = CommandLimits()
    k_s: float = 0.0
    pose_timeout: float = 0.2
    brake_time: float = 0.5
    blend_time: float = 0.5
    latch_poses: int = 25
    position_noise: tuple = (0.1, 0.1, 0.1)
    accel_noise: tuple = (1.0, 1.0, 1.0)
    gate: float = 30.0
    anti_windup: bool = True
    command_input: bool = True

    def __post_init__(self):
        for name in ('rate', 'pose_timeout', 'brake_time', 'blend_time'):
            positive(name, getattr(self, name))
        if isinstance(self.latch_poses, bool) or not isinstance(self.latch_poses, int) \
                or self.latch_poses < 0:
            raise ValueError(f'latch_poses must be an integer >= 0, got {self.latch_poses!r}')
        non_negative('k_s', self.k_s, ' (1/m)')
        # the filter checks its own settings
        self.make_filter()

    @property
    def dt(self):
        """Control step, s."""
        return 1.0 / self.rate

    def make_rpt(self):
        """An :class:`~rpt_controller.rpt.AxisRpt` with these settings."""
        return AxisRpt(self.dt, self.horizontal, self.vertical, self.limits, self.anti_windup,
                       self.blend_time)

    def make_filter(self):
        """A :class:`~rpt_controller.estimator.PoseFilter` with these settings."""
        return PoseFilter(position_noise=self.position_noise, accel_noise=self.accel_noise,
                          gate=self.gate, restart_after=self.pose_timeout)


@dataclass
class Plan:
    """One drone's trajectory and where the tracker is on it.

    Parameters
    ----------
    curve : formation_core.bspline.BSplineCurve
        Position (m, world ENU) against seconds from ``start``.
    start : float
        Absolute start time, s.
    switch_id : int
        Switch the trajectory answers.
    """

    curve: object
    start: float
    switch_id: int = 0
    #: virtual time, s from ``start``
    s: float = 0.0
    #: real time minus virtual time accumulated so far, s: ``s = now - start - lag``
    lag: float = 0.0

    def advance(self, now):
        """Set the virtual time for ``now`` (s) from the accumulated lag (at most the end)."""
        self.s = min(max(0.0, now - self.start - self.lag), self.curve.end)


@dataclass
class Step:
    """What one control step produced."""

    time: float
    #: limited kinematic acceleration setpoint, m/s^2, world ENU (hover = 0)
    acceleration: np.ndarray
    state: int
    switch_id: int
    #: reference minus estimated position, m
    position_error: np.ndarray
    virtual_time: float
    s_dot: float
    saturated: bool
    stale: bool
    #: reference position, m (the hold point when holding)
    reference: np.ndarray = field(default_factory=lambda: np.zeros(3))
    #: estimated position and velocity used, m and m/s (NaN when none)
    position: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    velocity: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))


class Tracker:
    """The outer loop of one drone.

    Parameters
    ----------
    config : TrackerConfig
    """

    def __init__(self, config=TrackerConfig()):
        self.config = config
        self.filter = config.make_filter()
        self.rpt = config.make_rpt()
        self.hold_point = None
        #: the hold point stays put (latched) rather than following the estimate
        self.hold_latched = False
        #: fixes still to fuse since the filter (re)started before a hold point may be latched
        self.unsettled = config.latch_poses
        #: last ``accepting`` from the autopilot (None: never heard)
        self.accepting = None
        self.active = None
        self.pending = None
        self.invalid_pose = False
        self.last_command = np.zeros(3)
        self.last_time = None
        self.was_stale = True
        #: re-seat the integral at the next step (new gains)
        self.rebase = False
        self.brake_velocity = np.zeros(3)
        self.poses = {'started': 0, 'fused': 0, 'restarted': 0, 'old': 0, 'invalid': 0,
                      'outlier': 0}

    def reconfigure(self, config):
        """Switch to new settings in flight, keeping the estimate, the plans and the integral.

        The next step re-seats the integral so the setpoint does not jump with the gains.
        """
        old = self.filter
        self.filter = config.make_filter()
        for name in ('state', 'covariance', 'stamp', 'rejections', 'inputs'):
            setattr(self.filter, name, getattr(old, name))
        integral = self.rpt.integral
        self.rpt = config.make_rpt()
        self.rpt.reset(integral)
        self.config = config
        self.rebase = True

    # inputs --------------------------------------------------------------------------------
    def on_pose(self, stamp, position):
        """A position fix (m, world ENU) taken at ``stamp`` (s). Returns the filter verdict."""
        verdict = self.filter.update(stamp, position)
        self.poses[verdict] += 1
        if verdict == 'invalid':
            self.invalid_pose = True
        elif verdict in ('started', 'fused', 'restarted'):
            self.invalid_pose = False
        if verdict in ('started', 'restarted'):
            self.unsettled = self.config.latch_poses
        elif verdict == 'fused':
            self.unsettled = max(0, self.unsettled - 1)
        return verdict

    def on_vehicle_state(self, accepting_setpoints, landed=False):
        """The autopilot's state: does the vehicle act on setpoints now, is it landed."""
        self.accepting = bool(accepting_setpoints) and not landed

    def on_trajectory(self, curve, start, switch_id=0):
        """A trajectory that takes over at absolute time ``start`` (s).

        The newest one wins: it replaces a trajectory still waiting for its start. A repeat of
        the active or waiting one (same switch id and start) is ignored.

        Returns
        -------
        bool
            True if it was queued.
        """
        if not math.isfinite(start):
            raise ValueError(f'trajectory start must be finite, got {start!r}')
        for plan in (self.active, self.pending):
            if plan is not None and plan.switch_id == switch_id and plan.start == start:
                return False
        self.pending = Plan(curve=curve, start=float(start), switch_id=int(switch_id))
        return True

    # the loop ------------------------------------------------------------------------------
    def stale_at(self, now):
        """True when the pose is missing, invalid, or older than ``pose_timeout`` at ``now``."""
        return (not self.filter.initialized or self.invalid_pose
                or now - self.filter.stamp > self.config.pose_timeout)

    def _reference(self, plan, error_position=None):
        """Reference at the plan's virtual time; ``(p_r, v_r, a_r, s_dot, finished)``."""
        curve = plan.curve
        s = min(max(plan.s, curve.start), curve.end)
        p_r, v_r, a_r = curve.state(s, 2)
        if plan.s >= curve.end:
            return p_r, np.zeros(3), np.zeros(3), 1.0, True
        s_dot = 1.0
        if self.config.k_s > 0.0 and error_position is not None:
            s_dot = math.exp(-self.config.k_s * float(np.linalg.norm(p_r - error_position)))
        v_r = s_dot * v_r
        a_r = s_dot * s_dot * a_r
        return p_r, v_r, a_r, s_dot, False

    def _take_over(self, now, position, velocity):
        plan = self.pending
        self.pending = None
        plan.lag = 0.0
        plan.advance(now)
        self.active = plan
        if position is not None:
            p_r, v_r, a_r, _, _ = self._reference(plan, position)
            self.rpt.bumpless(p_r - position, v_r - velocity, a_r, self.last_command)

    def step(self, now):
        """One control step at time ``now`` (s).

        Returns
        -------
        Step
        """
        config = self.config
        elapsed = config.dt if self.last_time is None else max(0.0, now - self.last_time)
        self.last_time = now
        if self.active is not None:
            self.active.advance(now)
        stale = self.stale_at(now)
        if stale:
            return self._stale_step(now, elapsed)
        position, velocity = self.filter.estimate(now)
        recovering = self.was_stale or self.rebase
        self.was_stale = self.rebase = False
        if self.pending is not None and now >= self.pending.start:
            self._take_over(now, position, velocity)
            recovering = False
        if self.active is None:
            if self.accepting is False:
                self.hold_latched = False
            if not self.hold_latched:
                self.hold_point = position.copy()
                self.rpt.reset()
                self.hold_latched = self.accepting is not False and self.unsettled == 0
            p_r, v_r, a_r, s_dot, finished = self.hold_point, np.zeros(3), np.zeros(3), 1.0, False
            state = STATE_HOLD
        else:
            p_r, v_r, a_r, s_dot, finished = self._reference(self.active, position)
            state = STATE_FINISHED if finished else STATE_TRACKING
        error, error_rate = p_r - position, v_r - velocity
        if recovering:
            self.rpt.bumpless(error, error_rate, a_r, self.last_command)
        acting = self.accepting is not False
        if not acting:
            self.rpt.reset()
        # the exact integral update over the step actually elapsed (bounded: a stalled timer
        # must not turn into a large integral jump)
        command, saturated = self.rpt.step(error, error_rate, a_r, integrate=acting,
                                           dt=min(elapsed, 5.0 * config.dt))
        if self.active is not None and not finished:
            self.active.lag += (1.0 - s_dot) * elapsed
        self._record(now, command if acting else np.zeros(3))
        return Step(time=now, acceleration=command, state=state,
                    switch_id=self.active.switch_id if self.active else 0,
                    position_error=error, virtual_time=self.active.s if self.active else 0.0,
                    s_dot=s_dot, saturated=saturated, stale=False, reference=np.array(p_r),
                    position=position, velocity=velocity)

    def _record(self, now, applied):
        self.last_command = applied
        if self.config.command_input:
            self.filter.command(now, applied)

    def _stale_step(self, now, elapsed):
        config = self.config
        if not self.was_stale:
            # entering: brake the last velocity estimate to zero, dead-reckoned on the command
            self.was_stale = True
            self.brake_velocity = self.filter.estimate(now)[1] if self.filter.initialized \
                else np.zeros(3)
        brake = -self.brake_velocity / config.brake_time
        command, saturated = config.limits.apply(brake)
        self.brake_velocity = self.brake_velocity + command * elapsed
        self._record(now, command if self.accepting is not False else np.zeros(3))
        if self.pending is not None and now >= self.pending.start:
            # the new trajectory takes over on time; the integral is re-seated on recovery
            self._take_over(now, None, None)
        position = self.filter.state[:, 0].copy() if self.filter.initialized \
            else np.full(3, np.nan)
        if self.active is not None:
            plan = self.active
            reference = plan.curve.evaluate(min(max(plan.s, plan.curve.start), plan.curve.end))
        elif self.hold_point is not None:
            reference = self.hold_point
        else:
            reference = position
        error = reference - position
        if not np.all(np.isfinite(error)):
            error = np.zeros(3)
        return Step(time=now, acceleration=command, state=STATE_STALE,
                    switch_id=self.active.switch_id if self.active else 0,
                    position_error=error, virtual_time=self.active.s if self.active else 0.0,
                    s_dot=1.0, saturated=saturated, stale=True, reference=np.array(reference),
                    position=position, velocity=self.brake_velocity.copy())
