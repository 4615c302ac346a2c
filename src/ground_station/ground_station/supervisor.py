"""The supervisor's judgement, without ROS: who is healthy, when the team must hold.

:class:`Watchdog` keeps, per drone, when each stream was last heard and what it said (the node
feeds it from the topics: the controller's tracking status, the UWB poses, the bridge's
vehicle state and telemetry) and the team's plans (goals and trajectory sets by switch id).
:meth:`Watchdog.update` judges every drone at the time passed in and says whether the team
must hold now, and why.

Health, per drone:

- controller: its tracking status within ``controller_timeout`` (the controller publishes it
  at its 50 Hz control rate), and, with ``min_setpoint_rate`` set, at least that many
  setpoints a second (the growth of the status's count of published setpoints over its
  stamps, across the statuses of the last ``rate_window``);
- pose: a UWB pose within ``pose_timeout``, and the controller does not call it stale (and,
  with ``min_pose_rate`` set, at least that many poses a second over the last
  ``rate_window``);
- link: the bridge's vehicle state within ``state_timeout`` saying ``connected``, and the
  bridge's telemetry (``/<drone>/mavlink/odom``, 10 Hz) within ``link_timeout`` once it has
  been heard at all (the vehicle state alone comes only once a second: too slow to notice a
  dead bridge in a few hundred ms).

A drone is healthy when all three are. Nothing heard within ``grace`` of the supervisor's
start is not judged yet (``problem`` says so, and it is not healthy).

When the team holds (each is one :class:`HoldOrder`):

1. a drone goes from healthy to unhealthy while any drone is flying;
2. the team is unhealthy (after the grace) while a switch newer than the last hold is known
   and not over (its trajectories not heard of yet, or not ended): a plan flying when the
   supervisor started, or one accepted just before the fault, is stopped or cancelled; a
   switch whose trajectories ended has nothing left to stop (a supervisor restarted above a
   hovering team, with a stream not heard yet past the grace, orders no hold);
3. a new trajectory set is refused by the plan gate: it must cover every drone, start in the
   future, and start each drone within ``start_tolerance`` of where it is;
4. a controller reports that it refused the current plan (``refused_switch_id``): a plan is
   safe only if every drone flies it.

A hold stops plans; it does nothing for a hovering team whose machine cannot keep its rates
(a team too large for its cores: poses and setpoints starved, the hover itself degrades).
So, with ``min_pose_rate`` or ``min_setpoint_rate`` set, once a drone flying on its
controller's setpoints (accepting them) has had its rates below them for ``land_after``
seconds, :meth:`Watchdog.update` also says the team must land (``land_reason``; the node
lands it through the bridges, the autopilots' own landing, which needs no setpoint), again
every ``land_after`` while that lasts.

A hold covers every switch known so far (``switch_id``): the controllers stop those and fly
only later ones. Times are seconds on one clock, passed in.
"""

from collections import deque
from dataclasses import dataclass, field
import math

import numpy as np

from formation_core import separation

#: VehicleState.LANDED_STATE_* values
LANDED_UNDEFINED = 0
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
LANDED_TAKEOFF = 3
LANDED_LANDING = 4


@dataclass(frozen=True)
class WatchdogConfig:
    """Timeouts of the health rules, s, and the plan gate's start tolerance, m.

    Parameters
    ----------
    controller_timeout : float
        Largest age of a controller's tracking status (50 Hz), s.
    pose_timeout : float
        Largest age of a UWB pose, s (the simulated UWB drops out for 0.2 s now and then).
    link_timeout : float
        Largest age of the bridge's telemetry (10 Hz), s.
    state_timeout : float
        Largest age of the bridge's vehicle state (1 Hz and on change), s.
    grace : float
        Seconds after the start during which a stream never heard is not a fault.
    start_tolerance : float
        Largest distance between a drone and the first point of its new trajectory, m.
    min_pose_rate : float
        Fewest UWB poses per second (counted over the last ``rate_window``) of a healthy
        drone, Hz; 0 (the default) turns the rule off. A machine that cannot keep its rates
        (a team too large for its cores) starves the pose stream first: then the team must
        not take off, switch or go on flying a switch.
    min_setpoint_rate : float
        Fewest acceleration setpoints per second (the growth of TrackingStatus.setpoints over
        the status stamps of the last ``rate_window``) a drone's controller must publish, Hz;
        0 (the default) turns the rule off. A controller that falls behind its rate (50 Hz)
        on a starved machine tracks worse: as for the poses,
        the team then holds, and does not take off or switch.
    rate_window : float
        The rates of ``min_pose_rate`` and ``min_setpoint_rate`` are counted over the last
        this many seconds, s: long enough that the UWB's own dropouts (0.2 s now and then, two
        in one second at times) do not read as a machine short of its rates, short enough to
        hold a starved switch within seconds.
    land_after : float
        An airborne team is landed once some drone's rates (``min_pose_rate``,
        ``min_setpoint_rate``; the setpoints only while its controller is heard) have stayed
        short this long, s; 0 turns the landing off (the rate rules then only hold).
    """

    controller_timeout: float = 0.3
    pose_timeout: float = 0.5
    link_timeout: float = 0.5
    state_timeout: float = 3.0
    grace: float = 2.0
    start_tolerance: float = 0.75
    min_pose_rate: float = 0.0
    min_setpoint_rate: float = 0.0
    rate_window: float = 3.0
    land_after: float = 5.0

    def __post_init__(self):
        for name in ('controller_timeout', 'pose_timeout', 'link_timeout', 'state_timeout',
                     'start_tolerance', 'rate_window'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
        for name in ('grace', 'land_after'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} must be a finite number >= 0 s, got {value!r}')
        for name in ('min_pose_rate', 'min_setpoint_rate'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} must be a finite number >= 0 Hz, got {value!r}')


@dataclass
class VehicleReport:
    """What the bridge last said about one vehicle (VehicleState, converted).

    Attributes
    ----------
    connected : bool
        A heartbeat arrived within the link-loss timeout.
    armed : bool
        The vehicle is armed.
    mode : str
        Its flight mode name.
    landed_state : int
        ``LANDED_STATE_*`` of formation_msgs/VehicleState.
    accepting : bool
        The bridge forwards acceleration setpoints now.
    ready : bool
        The bridge would arm it now.
    not_ready_reason : str
        Why not; empty when ready.
    battery_voltage : float
        Pack voltage, V; NaN when unknown.
    battery_remaining : int
        Charge, percent; -1 when unknown.
    message : str
        The bridge's last notable event.
    """

    connected: bool = False
    armed: bool = False
    mode: str = ''
    landed_state: int = LANDED_UNDEFINED
    accepting: bool = False
    ready: bool = False
    not_ready_reason: str = ''
    battery_voltage: float = math.nan
    battery_remaining: int = -1
    message: str = ''


@dataclass
class TrackingReport:
    """What the controller last said (TrackingStatus, converted).

    Attributes
    ----------
    state : int
        ``STATE_*`` of formation_msgs/TrackingStatus.
    switch_id : int
        Switch of the trajectory being tracked (0: none).
    error : float
        Norm of the position error, m.
    s_dot : float
        Virtual-time rate (1: real time).
    stale_pose : bool
        The controller's pose is stale or invalid.
    acting : bool
        The vehicle acts on the controller's setpoints.
    hold_id : int
        The newest team hold the controller obeys (0: none).
    refused_switch_id : int
        The last trajectory the controller refused to fly (0: none).
    stamp : float
        The status's stamp (the controller's control step), s; NaN: unknown.
    setpoints : int or None
        Setpoints the controller has published for the drone so far (None: unknown).
    """

    state: int = 0
    switch_id: int = 0
    error: float = math.nan
    s_dot: float = math.nan
    stale_pose: bool = False
    acting: bool = False
    hold_id: int = 0
    refused_switch_id: int = 0
    stamp: float = math.nan
    setpoints: int = None


@dataclass
class DroneRecord:
    """Everything heard about one drone, with the receipt times (s; None: never).

    Attributes
    ----------
    name : str
        The drone.
    tracking_time, pose_time, odom_time, state_time : float or None
        Receipt time of its last TrackingStatus, UWB pose, MAVLink odometry and
        VehicleState, s.
    tracking : TrackingReport or None
        Its last tracking status.
    vehicle : VehicleReport or None
        Its last vehicle state.
    position : numpy.ndarray, shape (3,), or None
        Its last UWB position, m, world ENU.
    pose_times : collections.deque of float
        Receipt times of the poses of the last ``rate_window``, s (for ``min_pose_rate``).
    recent : list of (float, numpy.ndarray)
        The poses of the last second (receipt time s, position m), for a robust position.
    setpoints : collections.deque of (float, float, int)
        (receipt time s, stamp s, setpoints published) of the controller's statuses of the
        last ``rate_window`` (for ``min_setpoint_rate``).
    """

    name: str
    tracking_time: float = None
    pose_time: float = None
    odom_time: float = None
    state_time: float = None
    tracking: TrackingReport = None
    vehicle: VehicleReport = None
    position: np.ndarray = None
    #: receipt times of the poses of the last rate window (min_pose_rate)
    pose_times: deque = field(default_factory=deque)
    #: recent poses (receipt time, position), for a robust position
    recent: list = field(default_factory=list)
    #: (receipt s, stamp s, setpoint count) of the statuses of the last rate window
    setpoints: deque = field(default_factory=deque)

    def setpoint_rate(self, now, window=1.0):
        """Setpoints a second over the statuses received in the ``window`` s up to ``now``,
        Hz (None: fewer than two statuses half a second apart).

        Parameters
        ----------
        now : float
            Current time, s.
        window : float, optional
            s.
        """
        samples = [(stamp, count) for received, stamp, count in self.setpoints
                   if now - window < received <= now]
        if len(samples) < 2 or samples[-1][0] - samples[0][0] < 0.5:
            return None
        (first, counted), (last, count) = samples[0], samples[-1]
        return round((count - counted) / (last - first), 6)    # 25 Hz is 25, not 24.99..

    def robust_position(self, window=0.5):
        """Per-axis median of the poses of the last ``window`` s (None: no pose).

        Parameters
        ----------
        window : float, optional
            Length of the window before the newest pose, s.
        """
        if not self.recent:
            return None if self.position is None else np.array(self.position)
        newest = self.recent[-1][0]
        points = [p for t, p in self.recent if t >= newest - window]
        return np.median(np.array(points), axis=0)


@dataclass(frozen=True)
class Health:
    """One drone's health at one instant (the fields of formation_msgs/DroneHealth).

    Attributes
    ----------
    drone : str
        The drone.
    healthy : bool
        Every stream is alive and the link is up.
    controller_ok : bool
        Its TrackingStatus arrives within ``controller_timeout``.
    pose_ok : bool
        Its UWB pose arrives within ``pose_timeout`` and the controller finds it fresh.
    link_ok : bool
        The bridge reports the link up and its telemetry is within ``link_timeout``.
    flying : bool
        The autopilot reports it in the air (or taking off or landing).
    controller_age, pose_age, link_age, state_age : float
        Seconds since the last message of each stream (inf: never heard).
    problem : str
        What is wrong, one line; empty when healthy.
    rates_ok : bool
        Its poses and (while its controller is heard) its setpoints keep ``min_pose_rate``
        and ``min_setpoint_rate`` (true when those rules are off).
    """

    drone: str
    healthy: bool
    controller_ok: bool
    pose_ok: bool
    link_ok: bool
    flying: bool
    controller_age: float
    pose_age: float
    link_age: float
    state_age: float
    problem: str
    rates_ok: bool = True


@dataclass(frozen=True)
class HoldOrder:
    """A team hold to publish (the fields of formation_msgs/TeamHold but the mode).

    Attributes
    ----------
    hold_id : int
        Id of the hold, increasing.
    stamp : float
        When it is ordered, s.
    switch_id : int
        Every switch up to this one is stopped or cancelled.
    reason : str
        Why, one line.
    drones : tuple of str
        The drones that caused it (empty: the team).
    """

    hold_id: int
    stamp: float
    switch_id: int
    reason: str
    drones: tuple = ()


@dataclass
class PlanRecord:
    """A switch the supervisor knows of.

    Attributes
    ----------
    switch_id : int
        The switch.
    pattern : str
        Its pattern name.
    goals_time : float or None
        When its goals were first heard of, s.
    start : float or None
        Start time of its trajectories, s.
    duration : float or None
        Their length, s.
    min_separation : float
        Planned minimum horizontal separation, m.
    first_points : dict or None
        Drone -> first point of its trajectory, m, world ENU.
    refused : str
        Why the plan gate refused its trajectories; empty when it did not.
    """

    switch_id: int
    pattern: str = ''
    goals_time: float = None
    start: float = None
    duration: float = None
    min_separation: float = math.nan
    #: drone -> first point of its trajectory, m
    first_points: dict = None
    refused: str = ''


def _rate(times, now, window):
    """How many of ``times`` (a deque of increasing receipt times, s, none after ``now``) fall
    in the ``window`` s up to ``now``, per second; older ones are dropped from it."""
    while times and times[0] <= now - window:
        times.popleft()
    return len(times) / window


def _age(now, then):
    return math.inf if then is None else max(0.0, now - then)


class Watchdog:
    """Health of the team and the hold decisions (see the module docstring).

    Parameters
    ----------
    names : sequence of str
        The team, in order.
    config : WatchdogConfig
    now : float
        Start time, s (the grace runs from it).
    """

    def __init__(self, names, config=WatchdogConfig(), now=0.0):
        names = list(names)
        if not names or len(set(names)) != len(names):
            raise ValueError(f'the watchdog needs unique drone names, got {names}')
        self.names = names
        self.config = config
        self.started = float(now)
        self.drones = {name: DroneRecord(name) for name in names}
        self.plans = {}
        self.hold_id = 0
        self.last_hold = None
        self.healthy = {name: None for name in names}
        self.health = {}
        #: drone -> since when its rates have been short without a break, s
        self.short_since = {}
        #: why the team must land now (set by ``update`` for one tick), or None
        self.land_reason = None
        #: a team takeoff is under way (set by the node): short rates do not count meanwhile
        self.taking_off = False
        self.last_rate_landing = None

    # inputs --------------------------------------------------------------------------------
    def _record(self, name):
        return self.drones.get(name)

    def on_tracking(self, name, now, report):
        """A TrackingStatus of drone ``name`` arrived (ignored for a drone not in the team).

        Parameters
        ----------
        name : str
            The drone.
        now : float
            Receipt time, s.
        report : TrackingReport
            The status.
        """
        record = self._record(name)
        if record is not None:
            record.tracking_time, record.tracking = now, report
            if report.setpoints is not None and math.isfinite(report.stamp):
                samples = record.setpoints
                if samples and (report.setpoints < samples[-1][2]
                                or report.stamp <= samples[-1][1]):
                    samples.clear()           # a restarted controller counts from 0 again
                samples.append((now, report.stamp, int(report.setpoints)))
                while samples and samples[0][0] <= now - self.config.rate_window:
                    samples.popleft()
            # hold ids go on above the newest one a controller obeys (a restarted supervisor
            # starts from 0: its first hold must not look confirmed already)
            self.hold_id = max(self.hold_id, int(report.hold_id))

    def on_pose(self, name, now, position):
        """A UWB position of drone ``name`` arrived (a non-finite one is ignored).

        Parameters
        ----------
        name : str
            The drone.
        now : float
            Receipt time, s.
        position : array_like, shape (3,)
            Position, m, world ENU.
        """
        record = self._record(name)
        position = np.asarray(position, dtype=float)
        if record is None or not np.all(np.isfinite(position)):
            return
        record.pose_time, record.position = now, position
        record.recent.append((now, position))
        while record.recent and record.recent[0][0] < now - 1.0:
            record.recent.pop(0)
        times = record.pose_times
        times.append(now)
        while times and times[0] <= now - self.config.rate_window:
            times.popleft()

    def on_odom(self, name, now):
        """The bridge's telemetry (MAVLink odometry) of drone ``name`` arrived.

        Parameters
        ----------
        name : str
            The drone.
        now : float
            Receipt time, s.
        """
        record = self._record(name)
        if record is not None:
            record.odom_time = now

    def on_vehicle_state(self, name, now, report):
        """A VehicleState of drone ``name`` arrived.

        Parameters
        ----------
        name : str
            The drone.
        now : float
            Receipt time, s.
        report : VehicleReport
            The state.
        """
        record = self._record(name)
        if record is not None:
            record.state_time, record.vehicle = now, report

    def plan(self, switch_id):
        """The :class:`PlanRecord` of ``switch_id`` (made when first heard of).

        Parameters
        ----------
        switch_id : int
            The switch.
        """
        switch_id = int(switch_id)
        if switch_id not in self.plans:
            self.plans[switch_id] = PlanRecord(switch_id)
        return self.plans[switch_id]

    def on_goals(self, switch_id, now, pattern=''):
        """The goals of a switch arrived (the first time counts).

        Parameters
        ----------
        switch_id : int
            The switch.
        now : float
            Receipt time, s.
        pattern : str, optional
            Its pattern name.
        """
        plan = self.plan(switch_id)
        plan.goals_time = now if plan.goals_time is None else plan.goals_time
        plan.pattern = pattern or plan.pattern

    def on_switch_id(self, switch_id):
        """A switch id seen anywhere (plan status, tracking): holds must cover it.

        Parameters
        ----------
        switch_id : int
            The switch id (0: none, ignored).
        """
        if switch_id:
            self.plan(switch_id)

    def on_trajectories(self, switch_id, now, start, duration, first_points, pattern='',
                        min_separation=math.nan):
        """A trajectory set arrived; returns the :class:`HoldOrder` if the plan gate refuses
        it, else None.

        Parameters
        ----------
        switch_id : int
            The switch the set answers.
        now : float
            Receipt time, s.
        start : float
            Start time of the set, s.
        duration : float
            Its length, s.
        first_points : dict
            Drone -> first point of its trajectory, m, world ENU.
        pattern : str, optional
            Its pattern name.
        min_separation : float, optional
            Planned minimum horizontal separation, m.
        """
        plan = self.plan(switch_id)
        new = plan.first_points is None
        plan.start, plan.duration = float(start), float(duration)
        plan.first_points = {k: np.asarray(v, dtype=float) for k, v in first_points.items()}
        plan.pattern = pattern or plan.pattern
        plan.min_separation = float(min_separation)
        if not new or self.covered(switch_id) or plan.start <= now:
            # a repeat, a plan a hold already covers, or one flying when we came up: the
            # unhealthy-team rule judges those
            return None
        reason = self.gate(plan)
        if reason is None:
            return None
        plan.refused = reason
        return self.order(now, f'switch {switch_id} refused by the plan gate: {reason}')

    # judgement -----------------------------------------------------------------------------
    def covered(self, switch_id):
        """True when a hold already stopped or cancelled ``switch_id``.

        Parameters
        ----------
        switch_id : int
            The switch.
        """
        return self.last_hold is not None and switch_id <= self.last_hold.switch_id

    def over(self, switch_id, now):
        """True when the trajectories of ``switch_id`` are known and ended before ``now``.

        Parameters
        ----------
        switch_id : int
            The switch.
        now : float
            Current time, s.
        """
        plan = self.plans.get(switch_id)
        return plan is not None and plan.start is not None \
            and plan.start + plan.duration < now

    def gate(self, plan):
        """Why the trajectory set of ``plan`` must not be flown, or None.

        Parameters
        ----------
        plan : PlanRecord
            The switch whose trajectories arrived.
        """
        missing = [n for n in self.names if n not in plan.first_points]
        if missing:
            return f'no trajectory for {", ".join(missing)}'
        unhealthy = [n for n in self.names if self.health.get(n) is not None
                     and not self.health[n].healthy]
        if unhealthy:
            return 'unhealthy: ' + '; '.join(f'{n} {self.health[n].problem}' for n in unhealthy)
        far = []
        for name in self.names:
            position = self.drones[name].robust_position()
            if position is None:
                far.append(f'{name} (position unknown)')
                continue
            distance = float(np.linalg.norm(plan.first_points[name] - position))
            if distance > self.config.start_tolerance:
                far.append(f'{name} ({distance:.2f} m from its start)')
        if far:
            return (f'drones not where the plan starts them (start_tolerance '
                    f'{self.config.start_tolerance:g} m): {", ".join(far)}')
        return None

    def newest_switch(self):
        """The highest switch id heard of (0: none)."""
        ids = list(self.plans)
        for record in self.drones.values():
            if record.tracking is not None:
                ids.append(record.tracking.switch_id)
        return max(ids, default=0)

    def flying(self):
        """Names of the drones whose autopilot last said they are in the air."""
        return [n for n in self.names if self._flying(self.drones[n])]

    @staticmethod
    def _flying(record):
        vehicle = record.vehicle
        if vehicle is None:
            return False
        return vehicle.landed_state in (LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING) \
            or vehicle.accepting

    def judge(self, name, now):
        """The :class:`Health` of drone ``name`` at ``now``.

        Parameters
        ----------
        name : str
            The drone.
        now : float
            Current time, s.
        """
        config = self.config
        record = self.drones[name]
        in_grace = now - self.started < config.grace
        controller_age = _age(now, record.tracking_time)
        pose_age = _age(now, record.pose_time)
        odom_age = _age(now, record.odom_time)
        state_age = _age(now, record.state_time)
        problems = []
        window = config.rate_window
        counting = now - self.started >= window
        pose_rate = _rate(record.pose_times, now, window) \
            if config.min_pose_rate > 0 and counting else None
        setpoint_rate = record.setpoint_rate(now, window) \
            if config.min_setpoint_rate > 0 and counting else None
        controller_ok = controller_age <= config.controller_timeout
        setpoints_short = controller_ok and setpoint_rate is not None \
            and setpoint_rate < config.min_setpoint_rate
        poses_short = pose_rate is not None and pose_rate < config.min_pose_rate
        if not controller_ok:
            problems.append(f'controller silent for {controller_age:.1f} s'
                            if record.tracking_time is not None else
                            f'no controller heard (is rpt_controller_{name} running?)')
        elif setpoints_short:
            controller_ok = False
            problems.append(f'setpoints at {setpoint_rate:.0f} Hz, below min_setpoint_rate '
                            f'{config.min_setpoint_rate:g} Hz')
        pose_ok = pose_age <= config.pose_timeout
        if not pose_ok:
            problems.append(f'no pose for {pose_age:.1f} s' if record.pose_time is not None
                            else 'no pose heard')
        elif controller_ok and record.tracking.stale_pose:
            pose_ok = False
            problems.append('the controller calls its pose stale')
        elif poses_short:
            pose_ok = False
            problems.append(f'poses at {pose_rate:.0f} Hz, below min_pose_rate '
                            f'{config.min_pose_rate:g} Hz')
        vehicle = record.vehicle
        link_age = odom_age if record.odom_time is not None else state_age
        if state_age > config.state_timeout:
            link_ok = False
            problems.append(f'link lost: no vehicle state from the bridge for {state_age:.1f} s'
                            if record.state_time is not None else
                            'no vehicle state heard (is mavlink_bridge running?)')
        elif record.odom_time is not None and odom_age > config.link_timeout:
            link_ok = False
            problems.append(f'link lost: no telemetry from the bridge for {odom_age:.1f} s')
        elif not vehicle.connected:
            link_ok = False
            problems.append('link lost: the bridge hears no heartbeat'
                            + (f' ({vehicle.message})' if vehicle.message else ''))
        else:
            link_ok = True
        healthy = controller_ok and pose_ok and link_ok
        problem = '; '.join(problems)
        if not healthy and in_grace:
            problem = f'starting up ({problem})'
        return Health(name, healthy, controller_ok, pose_ok, link_ok, self._flying(record),
                      controller_age, pose_age, link_age, state_age, problem,
                      not (poses_short or setpoints_short))

    def update(self, now):
        """Judge every drone at ``now``; return the :class:`HoldOrder` to publish, or None.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        self.health = {name: self.judge(name, now) for name in self.names}
        in_grace = now - self.started < self.config.grace
        flying = self.flying()
        order = None
        fallen = [n for n in self.names if self.healthy[n] and not self.health[n].healthy]
        unhealthy = [n for n in self.names if not self.health[n].healthy]
        for name in self.names:
            was = self.healthy[name]
            if self.health[name].healthy:
                self.healthy[name] = True
            elif was or not in_grace:
                self.healthy[name] = False
        if fallen and flying:
            order = self.order(now, self._problems(fallen), fallen)
        elif unhealthy and not in_grace and self.newest_switch() > 0 \
                and not self.covered(self.newest_switch()) \
                and not self.over(self.newest_switch(), now):
            order = self.order(now, self._problems(unhealthy), unhealthy)
        if order is None:
            order = self._refusals(now)
        self.land_reason = self._rate_landing(now, flying)
        return order

    def _rate_landing(self, now, flying):
        """Why the airborne team must land now for its rates (see the module docstring).

        A drone's short rates count only while it accepts setpoints (in the air under its
        controller): not on the ground, nor in the autopilot's own takeoff or landing, which
        do not fly on the ground station's setpoints; and not while a team takeoff is under
        way (``taking_off``): it is a burst of work (service calls to every bridge, every
        autopilot climbing) that starves the streams for seconds, while the drones up first
        already hover.
        """
        for name in self.names:
            vehicle = self.drones[name].vehicle
            if self.health[name].rates_ok or vehicle is None or not vehicle.accepting \
                    or self.taking_off:
                self.short_since.pop(name, None)
            else:
                self.short_since.setdefault(name, now)
        land_after = self.config.land_after
        if land_after <= 0 or not flying:
            return None
        short = [n for n in self.names if n in self.short_since
                 and now - self.short_since[n] >= land_after]
        if not short or (self.last_rate_landing is not None
                         and now - self.last_rate_landing < land_after):
            return None
        self.last_rate_landing = now
        return (f'rates short for {land_after:g} s or more while flying (this machine does '
                f"not keep the team's rates): {self._problems(short)}")

    def _refusals(self, now):
        newest = self.newest_switch()
        if self.covered(newest):
            return None
        refusing = [n for n in self.names if self.drones[n].tracking is not None
                    and self.drones[n].tracking.refused_switch_id >= newest > 0
                    and self.health[n].controller_ok]
        if not refusing:
            return None
        return self.order(now, f'switch {newest} refused by the controller of '
                               f'{", ".join(refusing)} (its drone is not on that plan)',
                          refusing)

    def _problems(self, names):
        return '; '.join(f'{n}: {self.health[n].problem}' for n in names)

    def order(self, now, reason, drones=()):
        """Make the next :class:`HoldOrder`, covering every switch heard of so far.

        Parameters
        ----------
        now : float
            Time of the hold, s.
        reason : str
            Why, one line.
        drones : iterable of str, optional
            The drones that caused it.
        """
        self.hold_id += 1
        self.last_hold = HoldOrder(self.hold_id, float(now), self.newest_switch(), reason,
                                   tuple(drones))
        return self.last_hold

    def team_healthy(self):
        """True when every drone was healthy at the last :meth:`update`."""
        return bool(self.health) and all(h.healthy for h in self.health.values())

    def current_plan(self):
        """The newest switch with trajectories, or None."""
        flown = [p for p in self.plans.values() if p.first_points is not None]
        return max(flown, key=lambda p: p.switch_id) if flown else None


def stacked_pairs(positions, names, radius, clearance=0.0):
    """Pairs whose vertical columns overlap: one could land onto the other.

    Parameters
    ----------
    positions : array_like, shape (n, 3)
        m, world ENU.
    names : sequence of str
    radius : float
        Vehicle radius, m: two drones closer than ``2 * radius + clearance`` horizontally
        share a column.
    clearance : float, optional
        Extra horizontal distance that still counts as sharing a column, m.

    Returns
    -------
    list of (lower, upper, horizontal distance m)
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    found = []
    if len(positions) < 2:
        return found
    i, j = separation.pair_indices(len(positions))
    horizontal = np.hypot(*(positions[i, :2] - positions[j, :2]).T)
    for a, b, distance in zip(i, j, horizontal):
        if distance < 2.0 * radius + clearance:
            lower, upper = (a, b) if positions[a, 2] <= positions[b, 2] else (b, a)
            found.append((names[lower], names[upper], float(distance)))
    return found
