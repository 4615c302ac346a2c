"""One drone's outer loop: trajectories, hold point, pose filter, virtual time, RPT, limits.

:class:`Tracker` is everything the ``rpt_controller`` node does, without ROS: the node feeds it
poses (:meth:`Tracker.on_pose`), autopilot states (:meth:`Tracker.on_vehicle_state`) and
trajectories (:meth:`Tracker.on_trajectory`) as they arrive and calls :meth:`Tracker.step` at
the control rate; each step returns the limited acceleration setpoint and the tracking status.

Rules (the lead's contracts, DESIGN.md and the issues):

* Acting: the vehicle acts on the setpoints only while the last vehicle state says so
  (``accepting`` and not landed) and is younger than ``vehicle_timeout``. No vehicle state
  ever heard is *unknown*, and unknown is not acting: the integrator is reset and the command
  is not fed to the filter as an input.
* No trajectory: hold. While the vehicle does not act, the hold point follows the estimate;
  it is latched where the drone is once the vehicle acts and the filter has fused
  ``latch_poses`` fixes since it (re)started (a hold point taken from the first fix after a
  gap carries that fix's noise, 0.1 m or an outlier, for the whole hold).
* A trajectory waits for its start stamp; until then the tracker keeps doing what it did (hold,
  or the previous trajectory). At the start stamp it takes over without a jump in the
  setpoint: the difference between the last setpoint and the new reference's command fades out
  over ``blend_time`` (bumpless transfer; the integral is left alone). After its end the
  tracker holds the end point (``FINISHED``).
* Stale plans (never fly toward a plan the drone is not on): a trajectory taken over more
  than ``late_start`` after its start stamp (a controller that came up after the plan
  started, or one that already ended) is *refused*, and its switch id reported as
  ``refused_switch_id``, unless the drone is within ``join_tolerance`` of the plan's reference
  at that time. A trajectory is also refused while the vehicle is known not to act, and a
  running one is dropped (hold where the drone is) when the vehicle stops acting: landing, a
  lost link or a dead bridge end the plan, and the next takeoff does not replay it. A switch
  id is flown once: the same switch again with another start stamp (a restarted planner or
  smoother re-planning the latched goals of a switch already flown) is refused. (Whether
  an on-time plan starts where the team is, is the supervisor's plan gate: a plan holds only
  if every drone flies it, so one drone alone must not refuse it.)
* Team hold (:meth:`Tracker.on_hold`, the supervisor's ``TeamHold``): every trajectory of a
  switch up to the hold's switch id is stopped (running) or cancelled (waiting, or arriving
  later). A running one stops over ``stop_time`` from the hold stamp: ``MODE_PLAN`` ramps the
  virtual-time rate linearly from 1 to 0 (``s = s_h + tau - tau^2 / (2 T)``), so every drone
  of the team decelerates along its own verified trajectory in step with the others;
  ``MODE_BRAKE`` runs the same deceleration profile along the tangent of the reference at the
  hold stamp (brake in place). Then it holds the point it stopped at.
* The reference is the trajectory at virtual time ``s``, ``ds/dt = exp(-k_s |p_e|)`` (Section
  6.2): ``p_r = P(s)``, ``v_r = s' P'(s)``, ``a_r = s'^2 P''(s)`` (the ``s''`` term, a
  derivative of a noisy error norm, is left out). ``k_s = 0`` is real time.
* Pose older than ``pose_timeout`` or not finite: stale. The integrator stops, the command is
  hover-and-brake (the last velocity estimate is braked to zero with time constant
  ``brake_time``, dead-reckoned on the commands), the stale flag is raised. The reference keeps
  running in real time (``s' = 1``), so on recovery the drone rejoins the team's checked plan
  rather than flying it late. When fixes return the loop resumes at once on the fresh
  estimate: no offset carries the brake's command over (it was dead-reckoned on a guessed
  velocity; carried over it pushed a starved hover on for another ``blend_time``). The filter
  restarts from the fix after more than ``max(pose_timeout, restart_after)`` without one.

Times are seconds on one clock (ROS time in the node), passed in.
"""

from dataclasses import dataclass, field
import math

import numpy as np

from formation_core.hold import MODE_BRAKE, MODE_PLAN, ramp_distance, ramp_rate
from formation_core.validate import non_negative, positive
from rpt_controller.estimator import PoseFilter
from rpt_controller.rpt import AxisRpt, CommandLimits, HORIZONTAL, RptGains, VERTICAL

#: Tracking states; the values of formation_msgs/TrackingStatus.STATE_*.
STATE_HOLD = 0
STATE_TRACKING = 1
STATE_FINISHED = 2
STATE_STALE = 3

#: Team-hold stop modes; the values of formation_msgs/TeamHold.MODE_* (formation_core.hold).
HOLD_PLAN = MODE_PLAN
HOLD_BRAKE = MODE_BRAKE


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
    vehicle_timeout : float
        A vehicle state older than this no longer says the vehicle acts, s (the bridge
        publishes one every second and on every change).
    join_tolerance : float
        Largest distance, m, between the drone and a late trajectory's reference for the
        tracker to join it (see the stale-plan rule).
    late_start : float
        A trajectory taken over more than this after its start stamp is late, s.
    full_rate : float
        Fix rate, Hz, below which the filter's acceleration noise density shrinks with the
        cube of the measured rate (:meth:`~rpt_controller.estimator.PoseFilter.noise_scale`;
        0: never).
    restart_after : float
        The filter restarts from the next fix after more than ``max(pose_timeout,
        restart_after)`` s without one (it predicts across shorter gaps), s.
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
    gate: float = 16.0
    anti_windup: bool = True
    command_input: bool = True
    vehicle_timeout: float = 2.5
    join_tolerance: float = 0.75
    late_start: float = 0.5
    full_rate: float = 25.0
    restart_after: float = 1.0

    def __post_init__(self):
        for name in ('rate', 'pose_timeout', 'brake_time', 'blend_time', 'vehicle_timeout',
                     'join_tolerance', 'late_start', 'restart_after'):
            positive(name, getattr(self, name))
        if isinstance(self.latch_poses, bool) or not isinstance(self.latch_poses, int) \
                or self.latch_poses < 0:
            raise ValueError(f'latch_poses must be an integer >= 0, got {self.latch_poses!r}')
        non_negative('k_s', self.k_s, ' (1/m)')
        non_negative('full_rate', self.full_rate, ' (Hz)')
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
                          gate=self.gate, restart_after=max(self.pose_timeout,
                                                            self.restart_after),
                          full_rate=self.full_rate)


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

    Attributes
    ----------
    s : float
        Virtual time, s from ``start``.
    lag : float
        Real time minus virtual time accumulated so far, s: ``s = now - start - lag``.
    stop : tuple or None
        The team hold that stops it: (stamp s, mode, stop_time s, s at the stamp, reference
        position and velocity at the stamp), or None.
    """

    curve: object
    start: float
    switch_id: int = 0
    #: virtual time, s from ``start``
    s: float = 0.0
    #: real time minus virtual time accumulated so far, s: ``s = now - start - lag``
    lag: float = 0.0
    #: the team hold that stops it: (stamp s, mode, stop_time s, s at the stamp, reference
    #: position and velocity at the stamp), or None
    stop: tuple = None

    def advance(self, now):
        """Set the virtual time for ``now`` (s) from the accumulated lag (at most the end).

        Parameters
        ----------
        now : float
            Current time, s.
        """
        if self.stop is not None:
            stamp, _, stop_time, s_hold = self.stop[:4]
            tau = max(0.0, now - stamp)
            self.s = min(s_hold + ramp_distance(tau, stop_time), self.curve.end)
            return
        self.s = min(max(0.0, now - self.start - self.lag), self.curve.end)

    def stopped(self, now):
        """True once a team hold has brought it to rest (its ramp is over).

        Parameters
        ----------
        now : float
            Current time, s.
        """
        return self.stop is not None and now - self.stop[0] >= self.stop[2]


@dataclass
class Step:
    """What one control step produced.

    Attributes
    ----------
    time : float
        Time of the step, s.
    acceleration : numpy.ndarray, shape (3,)
        Limited kinematic acceleration setpoint, m/s^2, world ENU (hover = 0).
    state : int
        ``STATE_HOLD``, ``STATE_TRACKING``, ``STATE_FINISHED`` or ``STATE_STALE``.
    switch_id : int
        Switch of the active trajectory, 0 when none.
    position_error : numpy.ndarray, shape (3,)
        Reference minus estimated position, m.
    virtual_time : float
        Virtual time on the active trajectory, s (0 when none).
    s_dot : float
        Rate of the virtual time, ``ds/dt``, in (0, 1].
    saturated : bool
        The command was clipped by the limits.
    stale : bool
        The pose was missing, invalid or too old: no control law ran.
    reference : numpy.ndarray, shape (3,)
        Reference position, m (the hold point when holding).
    position, velocity : numpy.ndarray, shape (3,)
        Estimated position and velocity used, m and m/s (NaN when none).
    acting : bool
        The vehicle acts on the setpoints (a fresh vehicle state says so).
    """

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
    #: the vehicle acts on the setpoints (a fresh vehicle state says so)
    acting: bool = False


@dataclass
class LawInput:
    """One step's control-law input (:meth:`Tracker.begin_step`): ``rpt.step(error,
    error_rate, feedforward, integrate=acting, dt=dt)``, and what finishing the step needs.

    Attributes
    ----------
    now : float
        Time of the step, s.
    elapsed : float
        Time since the previous step, s.
    dt : float
        Step the integral is updated over, s: ``elapsed`` bounded by five control periods.
    error : numpy.ndarray, shape (3,)
        Reference minus estimated position, m, world ENU.
    error_rate : numpy.ndarray, shape (3,)
        Reference minus estimated velocity, m/s.
    feedforward : numpy.ndarray, shape (3,)
        Reference acceleration, m/s^2.
    acting : bool
        The vehicle acts on the setpoints (the integral runs only then).
    state : int
        ``STATE_HOLD``, ``STATE_TRACKING`` or ``STATE_FINISHED``.
    s_dot : float
        Rate of the virtual time, ``ds/dt``.
    finished : bool
        The active trajectory has reached its end.
    reference : numpy.ndarray, shape (3,)
        Reference position, m.
    position, velocity : numpy.ndarray, shape (3,)
        Estimated position (m) and velocity (m/s) at ``now``.
    """

    now: float
    elapsed: float
    dt: float
    error: np.ndarray
    error_rate: np.ndarray
    feedforward: np.ndarray
    acting: bool
    state: int
    s_dot: float
    finished: bool
    reference: np.ndarray
    position: np.ndarray
    velocity: np.ndarray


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
        #: when that vehicle state arrived (s), or None: it never goes stale
        self.state_time = None
        #: the vehicle acted on the setpoints at the last step
        self.was_acting = False
        self.active = None
        self.pending = None
        self.invalid_pose = False
        self.last_command = np.zeros(3)
        self.last_time = None
        self.was_stale = True
        #: re-seat the integral at the next step (new gains)
        self.rebase = False
        self.brake_velocity = np.zeros(3)
        #: the newest team hold obeyed: its id, stamp (s), and the switch ids it cancelled
        self.hold_id = 0
        self.hold_stamp = -math.inf
        self.cancelled_through = 0
        #: the last trajectory refused (stale plan), its switch id (0: none)
        self.refused_switch_id = 0
        #: the highest switch id taken over so far (a switch is flown once)
        self.flown_through = 0
        #: what happened that the node should log: (level, text), drained by the caller
        self.events = []
        #: (curve, s, (p, v, a)) evaluated for this step by the team controller, or None
        self.precomputed = None
        #: (now, position, velocity): the filter's estimate the team controller made for this
        #: step, or None
        self.precomputed_estimate = None
        self.poses = {'started': 0, 'fused': 0, 'restarted': 0, 'old': 0, 'invalid': 0,
                      'outlier': 0}

    def reconfigure(self, config):
        """Switch to new settings in flight, keeping the estimate, the plans and the integral.

        The next step re-seats the integral so the setpoint does not jump with the gains.

        Parameters
        ----------
        config : TrackerConfig
            The new settings.
        """
        old = self.filter
        self.filter = config.make_filter()
        for name in ('state', 'covariance', 'stamp', 'rejections', 'inputs', 'interval'):
            setattr(self.filter, name, getattr(old, name))
        integral = self.rpt.integral
        self.rpt = config.make_rpt()
        self.rpt.reset(integral)
        self.config = config
        self.rebase = True

    # inputs --------------------------------------------------------------------------------
    def on_pose(self, stamp, position):
        """A position fix (m, world ENU) taken at ``stamp`` (s). Returns the filter verdict.

        Parameters
        ----------
        stamp : float
            Time the fix was taken, s.
        position : array_like, shape (3,)
            Measured position, m, world ENU.
        """
        return self.note_fix(self.filter.update(stamp, position))

    def note_fix(self, verdict):
        """Book the filter's ``verdict`` on a fix (:meth:`on_pose`, or the team controller's
        batched filter update); returns it.

        Parameters
        ----------
        verdict : str
            The filter's verdict: ``'invalid'``, ``'started'``, ``'fused'``,
            ``'restarted'`` or a rejection.
        """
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

    def on_vehicle_state(self, accepting_setpoints, landed=False, stamp=None):
        """The autopilot's state: does the vehicle act on setpoints now, is it landed.

        ``stamp`` (s) is when the state arrived: it stops counting as acting
        ``vehicle_timeout`` later (None: it never goes stale).

        Parameters
        ----------
        accepting_setpoints : bool
            The autopilot acts on external setpoints (setpoint mode, armed).
        landed : bool, optional
            The vehicle is on the ground (then it does not count as acting).
        stamp : float, optional
            Arrival time of the state, s; None: it never goes stale.
        """
        self.accepting = bool(accepting_setpoints) and not landed
        self.state_time = None if stamp is None else float(stamp)

    def acting_at(self, now):
        """True when a fresh vehicle state says the vehicle acts on setpoints at ``now``.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        if self.accepting is not True:
            return False
        return self.state_time is None or now - self.state_time <= self.config.vehicle_timeout

    def known_not_acting(self, now):
        """True when a vehicle state was heard and the vehicle does not act now (False, landed
        or gone stale); unknown (never heard: no bridge in the loop) is not "known".

        Parameters
        ----------
        now : float
            Current time, s.
        """
        return self.accepting is not None and not self.acting_at(now)

    def on_trajectory(self, curve, start, switch_id=0):
        """A trajectory that takes over at absolute time ``start`` (s).

        The newest one wins: it replaces a trajectory still waiting for its start. A repeat of
        the active or waiting one (same switch id and start) is ignored, and so is one that a
        team hold cancelled (switch id up to the hold's).

        Parameters
        ----------
        curve : formation_core.bspline.BSplineCurve
            Position (m, world ENU) against seconds from ``start``.
        start : float
            Absolute start time, s; finite.
        switch_id : int, optional
            Switch the trajectory answers.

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
        if self.hold_stamp > -math.inf and switch_id <= self.cancelled_through:
            self._refuse(switch_id, f'switch {switch_id} was cancelled by team hold '
                                    f'{self.hold_id}', quiet=True)
            return False
        if 0 < switch_id <= self.flown_through:
            # a planner or smoother that restarted re-planned an old switch from its old starts
            self._refuse(switch_id, f'switch {switch_id} was flown already (a repeat with another '
                                    'start stamp is not flown again)')
            return False
        self.pending = Plan(curve=curve, start=float(start), switch_id=int(switch_id))
        return True

    def on_hold(self, stamp, switch_id, mode=HOLD_PLAN, stop_time=1.0, hold_id=0):
        """A team hold at ``stamp`` (s): stop or cancel every trajectory up to ``switch_id``.

        A hold older than the newest one obeyed only raises the cancelled switch id. A running
        trajectory stops over ``stop_time`` s (``mode`` HOLD_PLAN along itself, HOLD_BRAKE
        along its tangent); a waiting one is dropped.

        Parameters
        ----------
        stamp : float
            Time of the hold, s.
        switch_id : int
            Trajectories up to this switch id are stopped or cancelled.
        mode : int, optional
            ``HOLD_PLAN`` (stop along the trajectory) or ``HOLD_BRAKE`` (along its
            tangent).
        stop_time : float, optional
            Length of the stop ramp, s, positive.
        hold_id : int, optional
            Id of the hold; an older one than the newest obeyed is not applied.

        Returns
        -------
        bool
            True if it is the newest hold (it was applied).
        """
        if mode not in (HOLD_PLAN, HOLD_BRAKE):
            raise ValueError(f'hold mode must be HOLD_PLAN or HOLD_BRAKE, got {mode!r}')
        if not (math.isfinite(stop_time) and stop_time > 0.0):
            raise ValueError(f'stop_time must be a finite number > 0 s, got {stop_time!r}')
        if not math.isfinite(stamp):
            raise ValueError(f'hold stamp must be finite, got {stamp!r}')
        self.cancelled_through = max(self.cancelled_through, int(switch_id))
        if stamp < self.hold_stamp or (stamp == self.hold_stamp and hold_id == self.hold_id):
            return False
        self.hold_stamp, self.hold_id = float(stamp), int(hold_id)
        if self.pending is not None and self.pending.switch_id <= self.cancelled_through:
            self.events.append(('info', f'team hold {hold_id}: switch '
                                        f'{self.pending.switch_id} cancelled before its start'))
            self.pending = None
        plan = self.active
        if plan is not None and plan.switch_id <= self.cancelled_through and plan.stop is None:
            s_hold = min(max(0.0, stamp - plan.start - plan.lag), plan.curve.end)
            curve = plan.curve
            s_hold = max(s_hold, curve.start)
            position = curve.evaluate(s_hold)
            velocity = np.zeros(3) if s_hold >= curve.end else curve.evaluate(s_hold, 1)
            plan.stop = (float(stamp), int(mode), float(stop_time), s_hold, position, velocity)
            self.events.append(('info', f'team hold {hold_id}: stopping switch '
                                        f'{plan.switch_id} over {stop_time:g} s ('
                                        f'{"along the plan" if mode == HOLD_PLAN else "brake"})'))
        return True

    # the loop ------------------------------------------------------------------------------
    def stale_at(self, now):
        """True when the pose is missing, invalid, or older than ``pose_timeout`` at ``now``.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        return (not self.filter.initialized or self.invalid_pose
                or now - self.filter.stamp > self.config.pose_timeout)

    def _refuse(self, switch_id, reason, quiet=False):
        if switch_id:
            self.refused_switch_id = max(self.refused_switch_id, int(switch_id))
        if not quiet:
            self.events.append(('warning', f'trajectory switch_id={switch_id} refused: '
                                           f'{reason}; holding where the drone is'))

    def _off_plan(self, plan, wanted, position, where):
        """Why ``plan`` must not be flown from ``position`` (m), or None."""
        distance = float(np.linalg.norm(np.asarray(wanted) - position))
        if distance > self.config.join_tolerance:
            return (f'the drone is {distance:.2f} m from {where} (more than join_tolerance '
                    f'{self.config.join_tolerance:g} m)')
        return None

    def _curve_state(self, curve, s):
        """Position, velocity and acceleration of ``curve`` at ``s``: the one the team
        controller evaluated for this step (:attr:`precomputed`) if it is for this curve and
        time, else ``curve.state(s, 2)``."""
        known = self.precomputed
        if known is not None and known[0] is curve and known[1] == s:
            return known[2]
        return curve.state(s, 2)

    def planned_time(self, now):
        """The curve and the (clamped) virtual time the step at ``now`` will evaluate the
        active plan at, or None (no active plan). Advancing is idempotent for one ``now``.

        Parameters
        ----------
        now : float
            Time of the coming step, s.
        """
        plan = self.active
        if plan is None:
            return None
        plan.advance(now)
        curve = plan.curve
        return curve, min(max(plan.s, curve.start), curve.end)

    def _reference(self, plan, error_position=None, now=None):
        """Reference at the plan's virtual time; ``(p_r, v_r, a_r, s_dot, finished)``."""
        curve = plan.curve
        s = min(max(plan.s, curve.start), curve.end)
        if plan.stop is not None and now is not None:
            stamp, mode, stop_time, _, p_hold, v_hold = plan.stop
            tau = max(0.0, now - stamp)
            rate = ramp_rate(tau, stop_time)
            slowing = rate > 0.0
            if mode == HOLD_BRAKE:
                p_r = p_hold + v_hold * ramp_distance(tau, stop_time)
                a_r = -v_hold / stop_time if slowing else np.zeros(3)
                return p_r, rate * v_hold, a_r, rate, False
            p_r, velocity, a_r = self._curve_state(curve, s)
            if s >= curve.end:
                return p_r, np.zeros(3), np.zeros(3), rate, False
            a_r = rate * rate * a_r
            if slowing:
                a_r = a_r - velocity / stop_time
            return p_r, rate * velocity, a_r, rate, False
        p_r, v_r, a_r = self._curve_state(curve, s)
        if plan.s >= curve.end:
            return p_r, np.zeros(3), np.zeros(3), 1.0, True
        s_dot = 1.0
        if self.config.k_s > 0.0 and error_position is not None:
            s_dot = math.exp(-self.config.k_s * float(np.linalg.norm(p_r - error_position)))
        v_r = s_dot * v_r
        a_r = s_dot * s_dot * a_r
        return p_r, v_r, a_r, s_dot, False

    def _take_over(self, now, position, velocity):
        """Make the waiting plan the active one, unless the stale-plan rule refuses it."""
        plan = self.pending
        self.pending = None
        plan.lag = 0.0
        plan.advance(now)
        if self.known_not_acting(now):
            self._refuse(plan.switch_id, 'the vehicle does not act on setpoints (not accepting, '
                                         'landed or no fresh vehicle state)')
            return False
        if position is not None and now - plan.start > self.config.late_start:
            wanted = plan.curve.evaluate(max(plan.s, plan.curve.start))
            where = (f'its reference {now - plan.start:.2f} s after its start (it started '
                     'before this controller could join it)')
            reason = self._off_plan(plan, wanted, position, where)
            if reason is not None:
                self._refuse(plan.switch_id, reason)
                return False
        self.active = plan
        self.flown_through = max(self.flown_through, plan.switch_id)
        if position is not None:
            p_r, v_r, a_r, _, _ = self._reference(plan, position, now)
            self.rpt.bumpless(p_r - position, v_r - velocity, a_r, self.last_command)
        return True

    def _drop_active(self, why):
        plan, self.active = self.active, None
        self.hold_latched = False
        self.events.append(('info', f'switch {plan.switch_id} ended: {why}; holding where the '
                                    'drone is'))

    def step(self, now):
        """One control step at time ``now`` (s).

        Parameters
        ----------
        now : float
            Control time, s.

        Returns
        -------
        Step
        """
        law = self.begin_step(now)
        if isinstance(law, Step):
            return law
        command, saturated = self.rpt.step(law.error, law.error_rate, law.feedforward,
                                           integrate=law.acting, dt=law.dt)
        return self.finish_step(law, command, saturated)

    def begin_step(self, now):
        """The rules of a step at ``now`` (s), up to the control law.

        Returns a :class:`Step` when the step needs no control law (stale pose), else a
        :class:`LawInput`: what ``self.rpt.step`` is to be called with; then
        :meth:`finish_step` with its result completes the step. :meth:`step` does exactly
        that; the team controller runs the law of every drone in one vectorised pass
        (:mod:`rpt_controller.team`) between the two halves.

        Parameters
        ----------
        now : float
            Control time, s.
        """
        config = self.config
        elapsed = config.dt if self.last_time is None else max(0.0, now - self.last_time)
        self.last_time = now
        acting = self.acting_at(now)
        if self.was_acting and not acting:
            # landing, a lost link, a dead bridge: the plan is over for this drone
            if self.active is not None:
                self._drop_active('the vehicle stopped acting on setpoints')
            if self.pending is not None:
                self._refuse(self.pending.switch_id, 'the vehicle stopped acting on setpoints')
                self.pending = None
        self.was_acting = acting
        if self.active is not None:
            self.active.advance(now)
        stale = self.stale_at(now)
        if stale:
            return self._stale_step(now, elapsed, acting)
        known = self.precomputed_estimate
        if known is not None and known[0] == now:
            position, velocity = known[1], known[2]
        else:
            position, velocity = self.filter.estimate(now)
        # new gains hand over without a jump; a pose back from stale does not: the brake's
        # command was dead-reckoned on a guessed velocity, and carried over as a fading offset
        # it pushed the drone on in that direction for another blend_time (a starved hover
        # wandered 0.5-1.2 m; bench/hover_starved.py)
        recovering, rejoining = self.rebase, self.was_stale and not self.rebase
        self.was_stale = self.rebase = False
        if self.pending is not None and now >= self.pending.start:
            if self._take_over(now, position, velocity):
                recovering = rejoining = False
        if self.active is not None and self.active.stopped(now):
            # the team hold brought it to rest: hold the point it stopped at
            p_r = self._reference(self.active, position, now)[0]
            plan, self.active = self.active, None
            self.hold_point, self.hold_latched = np.array(p_r, dtype=float), acting
            self.events.append(('info', f'switch {plan.switch_id} stopped by team hold '
                                        f'{self.hold_id}'))
        if self.active is None:
            if not acting:
                self.hold_latched = False
            if not self.hold_latched:
                self.hold_point = position.copy()
                self.rpt.reset()
                self.hold_latched = acting and self.unsettled == 0
            p_r, v_r, a_r, s_dot, finished = self.hold_point, np.zeros(3), np.zeros(3), 1.0, False
            state = STATE_HOLD
        else:
            p_r, v_r, a_r, s_dot, finished = self._reference(self.active, position, now)
            state = STATE_FINISHED if finished else STATE_TRACKING
        error, error_rate = p_r - position, v_r - velocity
        if recovering:
            self.rpt.bumpless(error, error_rate, a_r, self.last_command)
        elif rejoining:
            self.rpt.offset = np.zeros(3)
        if not acting:
            self.rpt.reset()
        # the exact integral update over the step actually elapsed (bounded: a stalled timer
        # must not turn into a large integral jump)
        return LawInput(now=now, elapsed=elapsed, dt=min(elapsed, 5.0 * config.dt),
                        error=error, error_rate=error_rate, feedforward=a_r, acting=acting,
                        state=state, s_dot=s_dot, finished=finished, reference=p_r,
                        position=position, velocity=velocity)

    def finish_step(self, law, command, saturated):
        """Complete the step :meth:`begin_step` started, with the law's limited ``command``
        (m/s^2) and ``saturated`` flag. Returns the :class:`Step`.

        Parameters
        ----------
        law : LawInput
            What :meth:`begin_step` returned.
        command : numpy.ndarray, shape (3,)
            The law's limited acceleration command, m/s^2, world ENU.
        saturated : bool
            The command was clipped.
        """
        now, acting = law.now, law.acting
        if self.active is not None and not law.finished and self.active.stop is None:
            self.active.lag += (1.0 - law.s_dot) * law.elapsed
        self._record(now, command if acting else np.zeros(3))
        return Step(time=now, acceleration=command, state=law.state,
                    switch_id=self.active.switch_id if self.active else 0,
                    position_error=law.error,
                    virtual_time=self.active.s if self.active else 0.0,
                    s_dot=law.s_dot, saturated=saturated, stale=False,
                    reference=np.array(law.reference), position=law.position,
                    velocity=law.velocity, acting=acting)

    def _record(self, now, applied):
        self.last_command = applied
        if self.config.command_input:
            self.filter.command(now, applied)

    def _stale_step(self, now, elapsed, acting):
        config = self.config
        if not self.was_stale:
            # entering: brake the last velocity estimate to zero, dead-reckoned on the command
            self.was_stale = True
            self.brake_velocity = self.filter.estimate(now)[1] if self.filter.initialized \
                else np.zeros(3)
        brake = -self.brake_velocity / config.brake_time
        command, saturated = config.limits.apply(brake)
        self.brake_velocity = self.brake_velocity + command * elapsed
        self._record(now, command if acting else np.zeros(3))
        if self.pending is not None and now >= self.pending.start \
                and now - self.pending.start <= config.late_start:
            # the new trajectory takes over on time (a late one waits for a fresh estimate
            # to be checked against); the integral is re-seated on recovery
            self._take_over(now, None, None)
        if self.active is not None and self.active.stopped(now):
            p_r = self._reference(self.active, None, now)[0]
            self.active = None
            self.hold_point, self.hold_latched = np.array(p_r, dtype=float), acting
        position = self.filter.state[:, 0].copy() if self.filter.initialized \
            else np.full(3, np.nan)
        if self.active is not None:
            reference = self._reference(self.active, None, now)[0]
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
                    position=position, velocity=self.brake_velocity.copy(), acting=acting)
