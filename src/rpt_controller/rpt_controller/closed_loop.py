"""Closed-loop simulation of one drone under the outer loop, without ROS.

The plant of the issue's tests: per axis a double integrator behind a first-order inner loop
(the attitude and thrust loops of the autopilot, time constant ``inner_lag``),
``a' = (u - a) / tau``, ``p'' = a + d`` with ``d`` an external disturbance acceleration,
integrated exactly on a 1 ms grid with the command held between control steps. UWB-like
fixes of the true position with Gaussian noise arrive at a nominal rate with jitter and
dropped samples; the :class:`~rpt_controller.tracker.Tracker` runs at its own rate with a
phase offset to the fixes, as the node does. Everything random comes from one seed.

This is the algorithm-level check; the full simulated Pixhawk over MAVLink is flight_sim's.
"""

from dataclasses import dataclass
import math

import numpy as np
import scipy.linalg

from rpt_controller.tracker import Tracker, TrackerConfig

#: Integration step of the plant, s.
PLANT_STEP = 0.001


@dataclass(frozen=True)
class Sensor:
    """UWB-like position fixes.

    Parameters
    ----------
    rate : float
        Nominal fix rate, Hz.
    noise : float or tuple of 3 floats
        Standard deviation per axis, m.
    jitter : float
        Each fix time is shifted by a uniform draw in ``[-jitter, jitter]`` s.
    drop : float
        Probability that a fix is lost.
    outages : tuple of (start, end) pairs
        Intervals (s from the simulation start) with no fixes at all.
    nan_times : tuple of (start, end) pairs
        Intervals whose fixes are NaN (a broken solution).
    """

    rate: float = 50.0
    noise: object = 0.1
    jitter: float = 0.004
    drop: float = 0.05
    outages: tuple = ()
    nan_times: tuple = ()


def gust(start, duration, acceleration):
    """A disturbance acceleration ``acceleration`` (m/s^2, shape (3,)) on ``[start,
    start + duration)`` s, zero elsewhere: a callable ``d(t)``.

    Parameters
    ----------
    start : float
        Onset of the gust, s.
    duration : float
        How long it blows, s.
    acceleration : array_like, shape (3,)
        Disturbance acceleration, m/s^2, world ENU.
    """
    acceleration = np.asarray(acceleration, dtype=float)

    def disturbance(t):
        return acceleration if start <= t < start + duration else np.zeros(3)
    return disturbance


def random_wind(seed, sigma=0.2, correlation_time=1.0, duration=60.0, step=0.01):
    """Seeded Ornstein-Uhlenbeck wind acceleration, m/s^2 per axis (z at half strength).

    Parameters
    ----------
    seed : int
        Seeds the random generator.
    sigma : float, optional
        Stationary standard deviation of the horizontal wind acceleration, m/s^2.
    correlation_time : float, optional
        Correlation time of the process, s.
    duration : float, optional
        Length of the generated record, s (the last value holds after it).
    step : float, optional
        Sample period of the record, s.
    """
    rng = np.random.default_rng(seed)
    n = int(math.ceil(duration / step)) + 1
    decay = math.exp(-step / correlation_time)
    drive = sigma * math.sqrt(1.0 - decay * decay)
    values = np.zeros((n, 3))
    for k in range(1, n):
        values[k] = decay * values[k - 1] + drive * rng.standard_normal(3)
    values[:, 2] *= 0.5

    def disturbance(t):
        return values[min(max(int(t / step), 0), n - 1)]
    return disturbance


def plant_matrices(inner_lag, step=PLANT_STEP):
    """Exact per-axis transition over ``step`` of ``[p, v, a]`` with inputs ``[u, d]``.

    Parameters
    ----------
    inner_lag : float
        Inner-loop time constant, s (0: the acceleration follows the command at once).
    step : float, optional
        Integration step, s.
    """
    if inner_lag > 0.0:
        a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / inner_lag]])
        b = np.array([[0.0, 0.0], [0.0, 1.0], [1.0 / inner_lag, 0.0]])
    else:
        # no inner loop: the acceleration state follows the command at once (handled below)
        a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        b = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    block = np.zeros((5, 5))
    block[:3, :3], block[:3, 3:] = a * step, b * step
    exponential = scipy.linalg.expm(block)
    return exponential[:3, :3], exponential[:3, 3:]


def simulate(duration, start_position, trajectory=None, trajectory_start=0.0,
             config=TrackerConfig(), inner_lag=0.1, sensor=Sensor(), disturbance=None,
             seed=0, extra_trajectories=(), accepting=True, start_velocity=(0.0, 0.0, 0.0)):
    """Fly one drone for ``duration`` seconds.

    Parameters
    ----------
    duration : float
        Simulated time, s.
    start_position : array_like, shape (3,)
        True position at t = 0, m, world ENU.
    trajectory : formation_core.bspline.BSplineCurve, optional
        Handed to the tracker at t = 0 with start time ``trajectory_start`` (s).
    config : TrackerConfig
    inner_lag : float
        Inner-loop time constant, s (0: the bare double integrator).
    sensor : Sensor
    disturbance : callable, optional
        ``d(t)`` -> disturbance acceleration (3,), m/s^2.
    seed : int
        Seeds the fix noise, jitter and drops.
    extra_trajectories : sequence of (time, curve, start, switch_id)
        Trajectories handed to the tracker later, at ``time`` s.
    accepting : bool or None
        Vehicle state given to the tracker at t = 0 (default True: the simulated vehicle acts
        on the setpoints; None: none ever, which the tracker takes as not acting).
    start_velocity : array_like, shape (3,)
        True velocity at t = 0, m/s.
    trajectory_start : float
        Start time of ``trajectory``, s.

    Returns
    -------
    dict of numpy.ndarray
        Per control step: ``time``, ``position`` and ``velocity`` (true), ``estimate``,
        ``command``, ``reference`` (what the tracker aimed at), ``plan`` (the trajectory at real
        time, NaN when none), ``error`` (true position minus plan), ``saturated``, ``stale``,
        ``state``, ``s``, ``s_dot``, ``switch_id``. Also ``tracker`` and ``fixes`` (count).
    """
    rng = np.random.default_rng(seed)
    tracker = Tracker(config)
    if accepting is not None:
        tracker.on_vehicle_state(accepting)
    if trajectory is not None:
        tracker.on_trajectory(trajectory, trajectory_start, 1)
    pending = sorted(extra_trajectories, key=lambda item: item[0])
    phi, gamma = plant_matrices(inner_lag)
    state = np.zeros((3, 3))
    state[:, 0] = start_position
    state[:, 1] = start_velocity
    noise = np.broadcast_to(np.asarray(sensor.noise, dtype=float), (3,))
    steps = int(round(PLANT_STEP ** -1 / config.rate))
    fix_period = 1.0 / sensor.rate
    next_fix = 0.0037
    command = np.zeros(3)
    n_control = int(duration * config.rate)
    log = {name: np.zeros((n_control, 3)) for name in
           ('position', 'velocity', 'estimate', 'command', 'reference', 'plan', 'error')}
    for name in ('time', 's', 's_dot'):
        log[name] = np.zeros(n_control)
    for name in ('saturated', 'stale'):
        log[name] = np.zeros(n_control, dtype=bool)
    log['state'] = np.zeros(n_control, dtype=int)
    log['switch_id'] = np.zeros(n_control, dtype=int)
    fixes = 0
    t = 0.0
    for k in range(n_control):
        now = k / config.rate
        # fixes up to now
        while next_fix <= now:
            stamp = next_fix
            next_fix += fix_period + rng.uniform(-sensor.jitter, sensor.jitter)
            lost = rng.random() < sensor.drop
            noisy = state[:, 0] + noise * rng.standard_normal(3)
            if lost or any(a <= stamp < b for a, b in sensor.outages):
                continue
            if any(a <= stamp < b for a, b in sensor.nan_times):
                noisy = np.full(3, np.nan)
            tracker.on_pose(stamp, noisy)
            fixes += 1
        while pending and pending[0][0] <= now:
            _, curve, start, switch_id = pending.pop(0)
            tracker.on_trajectory(curve, start, switch_id)
        step = tracker.step(now)
        command = step.acceleration
        log['time'][k] = now
        log['position'][k] = state[:, 0]
        log['velocity'][k] = state[:, 1]
        log['estimate'][k] = step.position
        log['command'][k] = command
        log['reference'][k] = step.reference
        log['saturated'][k] = step.saturated
        log['stale'][k] = step.stale
        log['state'][k] = step.state
        log['s'][k] = step.virtual_time
        log['s_dot'][k] = step.s_dot
        log['switch_id'][k] = step.switch_id
        plan = _plan_at(tracker, now)
        log['plan'][k] = plan
        log['error'][k] = state[:, 0] - plan
        # the plant until the next control step, the command held
        for _ in range(steps):
            d = disturbance(t) if disturbance is not None else np.zeros(3)
            inputs = np.stack([command, d], axis=1)                 # (3 axes, 2)
            state = state @ phi.T + inputs @ gamma.T
            if inner_lag == 0.0:
                state[:, 2] = command
            t += PLANT_STEP
    log['tracker'] = tracker
    log['fixes'] = fixes
    return log


def _plan_at(tracker, now):
    plan = tracker.active
    if plan is None:
        return np.full(3, np.nan)
    return plan.curve.evaluate(now - plan.start)


# --- a starved hover ---------------------------------------------------------------------------
@dataclass(frozen=True)
class StarvedFeed:
    """How an overloaded ground station feeds a controller (the 50-drone show on 2 cores).

    Poses are sampled at a rate drawn per sample from ``[rate_low, rate_high]`` Hz, each time
    shifted by up to ``jitter`` s; a sample starts a gap of ``gap_low``-``gap_high`` s (no
    poses at all) with probability ``gap_rate``; each pose reaches the controller ``delay_low``
    -``delay_high`` s after its stamp (the stamp is the sample time), and is an outlier
    (displaced ``outlier_magnitude * U(0.5, 1.5)`` m in a random 3-D direction, as
    ``flight_sim.uwb``) with probability ``outlier_rate``. Controller ticks come every
    ``1 / tick_rate`` s plus up to ``tick_late`` s, and stall ``stall_low``-``stall_high`` s with
    probability ``stall_rate`` per tick. Each setpoint is dropped with probability
    ``setpoint_drop``, else applied ``0``-``setpoint_delay`` s after its tick (in order).

    The defaults are the starved show; :data:`WELL_FED` is a healthy machine.

    Attributes
    ----------
    rate_low, rate_high : float
        Range of the pose rate, Hz.
    jitter : float
        Largest shift of a pose's sample time, s.
    noise : float
        Pose noise, m (standard deviation per axis).
    gap_rate : float
        Probability that a sample starts a gap.
    gap_low, gap_high : float
        Range of a gap's length, s.
    delay_low, delay_high : float
        Range of a pose's delay from its stamp to the controller, s.
    outlier_rate : float
        Probability that a pose is an outlier.
    outlier_magnitude : float
        Scale of an outlier's displacement, m.
    tick_rate : float
        Controller rate, Hz.
    tick_late : float
        Largest lateness of a tick, s.
    stall_rate : float
        Probability per tick of a stall.
    stall_low, stall_high : float
        Range of a stall's length, s.
    setpoint_drop : float
        Probability that a setpoint is dropped.
    setpoint_delay : float
        Largest delay of an applied setpoint, s.
    """

    rate_low: float = 13.0
    rate_high: float = 20.0
    jitter: float = 0.01
    noise: float = 0.1
    gap_rate: float = 0.02
    gap_low: float = 0.2
    gap_high: float = 0.6
    delay_low: float = 0.02
    delay_high: float = 0.15
    outlier_rate: float = 0.01
    outlier_magnitude: float = 1.0
    tick_rate: float = 50.0
    tick_late: float = 0.004
    stall_rate: float = 0.01
    stall_low: float = 0.03
    stall_high: float = 0.15
    setpoint_drop: float = 0.1
    setpoint_delay: float = 0.06


#: A well-fed controller: 25-50 Hz poses, no gaps, little delay, on-time ticks and setpoints.
WELL_FED = StarvedFeed(rate_low=25.0, rate_high=50.0, jitter=0.002, gap_rate=0.0,
                       delay_low=0.002, delay_high=0.01, outlier_rate=0.002, tick_late=0.0,
                       stall_rate=0.0, setpoint_drop=0.0, setpoint_delay=0.0)


class LagPlant:
    """Drones as double integrators behind a first-order inner loop, ``a' = (u - a) / tau``,
    integrated exactly per step with the setpoint ``u`` held: an acceleration setpoint the
    vehicle keeps acting on (zero acceleration keeps the velocity, as ArduPilot's GUIDED
    acceleration target does).

    Parameters
    ----------
    positions : array_like, shape (n, 3)
        Start positions, m, world ENU (at rest).
    inner_lag : float
        Inner-loop time constant, s (> 0).
    """

    def __init__(self, positions, inner_lag=0.1):
        self.position = np.array(positions, dtype=float).reshape(-1, 3)
        self.velocity = np.zeros_like(self.position)
        self.acceleration = np.zeros_like(self.position)
        self.command = np.zeros_like(self.position)
        self.inner_lag = float(inner_lag)
        self._matrices = {}

    def setpoint(self, i, acceleration):
        """Drone ``i`` acts on ``acceleration`` from now on.

        Parameters
        ----------
        i : int
            The drone's row.
        acceleration : array_like, shape (3,)
            m/s^2, world ENU.
        """
        self.command[i] = acceleration

    def step(self, h):
        """Advance every drone by ``h``.

        Parameters
        ----------
        h : float
            Step, s.
        """
        key = round(h, 9)
        if key not in self._matrices:
            self._matrices[key] = plant_matrices(self.inner_lag, h)
        phi, gamma = self._matrices[key]
        for axis in range(3):
            state = np.stack([self.position[:, axis], self.velocity[:, axis],
                              self.acceleration[:, axis]], axis=1)          # (n, 3)
            inputs = np.stack([self.command[:, axis], np.zeros(len(state))], axis=1)
            state = state @ phi.T + inputs @ gamma.T
            self.position[:, axis], self.velocity[:, axis] = state[:, 0], state[:, 1]
            self.acceleration[:, axis] = state[:, 2]


def hover_starved(duration, feed=StarvedFeed(), config=TrackerConfig(), seed=0, drones=1,
                  plant=None, step=0.005, settle=2.0, trackers=None):
    """Hover ``drones`` drones (2.5 m apart, 1.5 m up) for ``duration`` s under their
    :class:`~rpt_controller.tracker.Tracker` fed as ``feed`` says.

    The first ``settle`` s are well fed (25 Hz poses, on time) so every tracker latches its
    hold point; then the feed is ``feed``. Everything random comes from ``seed``.

    Parameters
    ----------
    duration : float
        Simulated time after ``settle``, s.
    feed : StarvedFeed
    config : TrackerConfig
        Every drone's settings.
    seed : int
    drones : int
    plant : object, optional
        The vehicles: ``position`` and ``velocity`` (n, 3), ``setpoint(i, a)``, ``step(h)``
        (default :class:`LagPlant` at the homes).
    step : float
        Plant step, s; events (poses, ticks, setpoints) happen on this grid.
    settle : float
        Well-fed time before the starved feed starts, s.
    trackers : sequence of Tracker, optional
        The controllers (default: a new ``Tracker(config)`` per drone); each is told the
        vehicle acts.

    Returns
    -------
    dict
        ``wander`` (n,): worst horizontal distance of the true position from the latched hold
        point after ``settle``, m; ``command`` (n,): worst horizontal setpoint norm after
        ``settle``, m/s^2; ``stale`` (n,): stale steps; ``ticks``; ``poses`` (n,): poses
        delivered; ``outliers`` (n,); ``hold`` (n, 3); ``trackers``; and per tick ``time``,
        ``position`` (tick, n, 3), ``setpoint`` (tick, n, 3), ``stale_flags`` (tick, n).
    """
    rng = np.random.default_rng(seed)
    homes = np.zeros((drones, 3))
    homes[:, 0] = 2.5 * np.arange(drones)
    homes[:, 2] = 1.5
    plant = LagPlant(homes) if plant is None else plant
    if trackers is None:
        trackers = [Tracker(config) for _ in range(drones)]
    for tracker in trackers:
        tracker.on_vehicle_state(True)
    end = settle + duration
    next_sample = rng.uniform(0.0, 0.04, drones)
    queue = []                  # (arrival, stamp, drone, position)
    last_arrival = np.zeros(drones)
    next_tick = 0.0
    setpoints = []              # (apply time, drone, acceleration)
    last_apply = np.zeros(drones)
    log = {'time': [], 'position': [], 'setpoint': [], 'stale_flags': []}
    wander = np.zeros(drones)
    worst = np.zeros(drones)
    stale = np.zeros(drones, dtype=int)
    delivered = np.zeros(drones, dtype=int)
    outliers = np.zeros(drones, dtype=int)
    holds = np.full((drones, 3), np.nan)
    n_steps = int(round(end / step))
    for k in range(n_steps + 1):
        t = k * step
        starved = t >= settle
        current = feed if starved else WELL_FED
        # samples taken now (the true position at the sample time)
        for i in np.nonzero(next_sample <= t + 1e-12)[0]:
            fix = plant.position[i] + current.noise * rng.standard_normal(3)
            if starved and rng.random() < current.outlier_rate:
                direction = rng.standard_normal(3)
                direction /= max(np.linalg.norm(direction), 1e-12)
                fix = fix + direction * current.outlier_magnitude * rng.uniform(0.5, 1.5)
                outliers[i] += 1
            rate = rng.uniform(current.rate_low, current.rate_high) if starved else 25.0
            period = 1.0 / rate + rng.uniform(-current.jitter, current.jitter)
            if starved and rng.random() < current.gap_rate:
                period += rng.uniform(current.gap_low, current.gap_high)
            delay = rng.uniform(current.delay_low, current.delay_high) if starved else 0.005
            # one publisher's poses arrive in the order they were sent
            last_arrival[i] = max(last_arrival[i], t + delay)
            queue.append((last_arrival[i], t, int(i), fix))
            next_sample[i] = t + max(period, step)
        # the controller's tick
        if t >= next_tick - 1e-12:
            queue.sort(key=lambda item: item[0])
            while queue and queue[0][0] <= t + 1e-12:
                _, stamp, i, fix = queue.pop(0)
                trackers[i].on_pose(stamp, fix)
                delivered[i] += 1
            commands = np.zeros((drones, 3))
            flags = np.zeros(drones, dtype=bool)
            for i, tracker in enumerate(trackers):
                result = tracker.step(t)
                commands[i] = result.acceleration
                flags[i] = result.stale
                if starved:
                    if tracker.hold_latched and np.all(np.isnan(holds[i])):
                        holds[i] = tracker.hold_point
                    stale[i] += int(result.stale)
                    worst[i] = max(worst[i], float(np.hypot(*result.acceleration[:2])))
                if (starved and rng.random() < current.setpoint_drop):
                    continue
                delay = rng.uniform(0.0, current.setpoint_delay) if starved else 0.0
                last_apply[i] = max(last_apply[i], t + delay)
                setpoints.append((last_apply[i], i, result.acceleration.copy()))
            log['time'].append(t)
            log['position'].append(plant.position.copy())
            log['setpoint'].append(commands)
            log['stale_flags'].append(flags)
            period = 1.0 / current.tick_rate + (rng.uniform(0.0, current.tick_late)
                                                if starved else 0.0)
            if starved and rng.random() < current.stall_rate:
                period += rng.uniform(current.stall_low, current.stall_high)
            next_tick = t + period
        # setpoints that reach the vehicles now
        if setpoints:
            due = [s for s in setpoints if s[0] <= t + 1e-12]
            if due:
                setpoints = [s for s in setpoints if s[0] > t + 1e-12]
                for _, i, acceleration in due:
                    plant.setpoint(i, acceleration)
        if starved:
            latched = ~np.isnan(holds[:, 0])
            if latched.any():
                distance = np.hypot(*(plant.position[:, :2] - holds[:, :2]).T)
                wander = np.where(latched, np.maximum(wander, distance), wander)
        plant.step(step)
    result = {name: np.array(values) for name, values in log.items()}
    result.update(wander=wander, command=worst, stale=stale, ticks=len(log['time']),
                  poses=delivered, outliers=outliers, hold=holds, trackers=trackers)
    return result
