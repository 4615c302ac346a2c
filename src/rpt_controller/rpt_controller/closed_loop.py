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
