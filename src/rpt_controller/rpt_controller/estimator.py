"""Position and velocity of one drone from UWB-like position fixes: a Kalman filter.

UWB gives position only, with about 0.1 m of noise per axis, at about 50 Hz, at irregular
times and with dropped samples. Each axis is a constant-velocity model driven by white
acceleration noise (spectral density ``q``, m^2/s^3),

    x = [p, v],  x(t + dt) = [[1, dt], [0, 1]] x(t) + w,
    Q(dt) = q [[dt^3/3, dt^2/2], [dt^2/2, dt]],  R = sigma^2,

discretized for the actual gap between two stamps, so irregular arrival and dropped samples
need nothing special: a longer gap is a longer prediction. The three axes are independent and
run vectorized. Fixes with a stamp not newer than the last one are ignored; a fix whose
innovation fails a chi-square gate is rejected (an outlier) unless several in a row fail, then
the filter restarts from the fix (the drone really is elsewhere). After a gap longer than
``restart_after`` seconds the filter restarts from the next fix. Below ``full_rate`` fixes a
second (starved, or after a gap) the acceleration noise density is scaled down with the cube
of the measured rate (:meth:`PoseFilter.noise_scale`).

No rclpy, no clock: stamps are passed in (s, any epoch, monotonic per source).
"""

import math

import numpy as np

from formation_core.validate import non_negative, positive


def process_noise(q, dt):
    """White-acceleration process noise over ``dt`` s for spectral density(ies) ``q``.

    Parameters
    ----------
    q : float or array_like
        Acceleration noise spectral density, m^2/s^3 (one per axis, or broadcast).
    dt : float
        Time step, s.

    Returns
    -------
    numpy.ndarray, shape (..., 2, 2)
    """
    q = np.asarray(q, dtype=float)[..., None, None]
    return q * np.array([[dt ** 3 / 3.0, dt ** 2 / 2.0], [dt ** 2 / 2.0, dt]])


def steady_state_gain(position_noise, accel_noise, dt, iterations=2000):
    """Steady-state Kalman gain ``[k_p, k_v]`` of one axis sampled every ``dt`` s.

    Parameters
    ----------
    position_noise : float
        Standard deviation of a fix, m.
    accel_noise : float
        Square root of the acceleration noise spectral density, m/s^2/sqrt(Hz).
    dt : float
        Sample time, s.
    iterations : int, optional
        Riccati iterations run towards the steady state.

    Returns
    -------
    numpy.ndarray, shape (2,)
    """
    r = positive('position_noise', position_noise) ** 2
    q = positive('accel_noise', accel_noise) ** 2
    dt = positive('dt', dt)
    f = np.array([[1.0, dt], [0.0, 1.0]])
    noise = process_noise(q, dt)
    p = np.diag([r, 1.0])
    gain = np.zeros(2)
    for _ in range(iterations):
        p = f @ p @ f.T + noise
        gain = p[:, 0] / (p[0, 0] + r)
        p = p - np.outer(gain, p[0, :])
    return gain


class PoseFilter:
    """Constant-velocity Kalman filter of a 3-D position, one independent filter per axis.

    Parameters
    ----------
    position_noise : float or array_like, shape (3,)
        Standard deviation of a position fix per axis, m (UWB: about 0.1).
    accel_noise : float or array_like, shape (3,)
        Square root of the acceleration noise spectral density per axis, m/s^2/sqrt(Hz): how
        fast the filter believes the velocity can change. Larger follows manoeuvres with less
        lag and passes more noise into the velocity.
    gate : float
        Chi-square threshold (3 degrees of freedom) on the normalized innovation of a fix;
        0 disables the gate.
    max_rejections : int
        After this many consecutive gated fixes the filter restarts from the latest one.
    restart_after : float
        A gap between fixes longer than this (s) restarts the filter from the next fix.
    initial_speed_sigma : float
        Standard deviation of the velocity at a (re)start, m/s.
    full_rate : float
        Fix rate, Hz, from which on the filter uses ``accel_noise`` as given; below it (fixes
        starved, or a gap) the acceleration noise density is scaled by the cube of the
        measured rate over ``full_rate`` (see :meth:`noise_scale`). 0: always as given.
    rate_window : float
        Time constant of the measured fix rate, s.
    """

    def __init__(self, position_noise=0.1, accel_noise=1.0, gate=30.0, max_rejections=5,
                 restart_after=1.0, initial_speed_sigma=0.3, full_rate=0.0, rate_window=1.0):
        self.position_noise = np.broadcast_to(np.asarray(position_noise, dtype=float),
                                              (3,)).copy()
        self.accel_noise = np.broadcast_to(np.asarray(accel_noise, dtype=float), (3,)).copy()
        for name, values in (('position_noise', self.position_noise),
                             ('accel_noise', self.accel_noise)):
            if not np.all(np.isfinite(values)) or np.any(values <= 0.0):
                raise ValueError(f'{name} must be positive and finite, got {values.tolist()}')
        non_negative('gate', gate, ' (a chi-square threshold)')
        if isinstance(max_rejections, bool) or int(max_rejections) != max_rejections \
                or max_rejections < 1:
            raise ValueError(f'max_rejections must be a positive integer, got {max_rejections!r}')
        self.gate = float(gate)
        self.max_rejections = int(max_rejections)
        self.restart_after = positive('restart_after', restart_after)
        self.initial_speed_sigma = positive('initial_speed_sigma', initial_speed_sigma)
        self.full_rate = non_negative('full_rate', full_rate, ' (Hz)')
        self.rate_window = positive('rate_window', rate_window, ' (s)')
        self.reset()

    def reset(self):
        """Forget everything; the next fix starts the filter."""
        #: state per axis ``[p, v]``, shape (3, 2)
        self.state = np.zeros((3, 2))
        #: covariance per axis, shape (3, 2, 2)
        self.covariance = np.zeros((3, 2, 2))
        #: stamp of the last accepted fix, s (None before the first)
        self.stamp = None
        self.rejections = 0
        #: known acceleration input: (time, acceleration) steps, each held until the next
        self.inputs = []
        #: measured interval of the fused fixes, s (see :attr:`rate`)
        self.interval = 0.0 if self.full_rate == 0.0 else 1.0 / self.full_rate

    @property
    def initialized(self):
        """A fix has been accepted since the last reset."""
        return self.stamp is not None

    def _start(self, stamp, position):
        self.state = np.stack([position, np.zeros(3)], axis=1)
        self.covariance = np.zeros((3, 2, 2))
        self.covariance[:, 0, 0] = self.position_noise ** 2
        self.covariance[:, 1, 1] = self.initial_speed_sigma ** 2
        self.stamp = float(stamp)
        self.rejections = 0
        self.interval = 0.0 if self.full_rate == 0.0 else 1.0 / self.full_rate
        self._prune()

    @property
    def rate(self):
        """The measured fix rate, Hz: the inverse of the fused fixes' interval averaged over
        ``rate_window`` s (a gap counts as one long interval); ``full_rate`` at a (re)start."""
        return math.inf if self.interval <= 0.0 else 1.0 / self.interval

    def noise_scale(self, interval):
        """Factor on the acceleration noise density (``accel_noise ** 2``) for a measured
        fix interval ``interval`` (s): 1 at ``full_rate`` and faster, else
        ``(full_rate * interval) ** -3``.

        Why: until the next fix the law acts on the velocity the filter inferred from noisy
        fixes, and the vehicle integrates that error: it drifts about the velocity error
        times the interval. At 50 Hz that averages out; starved (13-20 Hz, gaps of 0.2-0.6
        s) a hover wandered 0.5-1.2 m (``bench/hover_starved.py``). The filter's velocity
        error goes about with ``q ** (3/8) * interval ** (1/8)``, so ``q`` scaled by
        ``interval ** -3`` keeps velocity error times interval what it is at ``full_rate``;
        after a gap the prediction stays tight, so the fix after it moves the velocity
        little and the gate still rejects an outlier.

        Parameters
        ----------
        interval : float
            Measured fix interval, s.
        """
        if self.full_rate == 0.0 or interval * self.full_rate <= 1.0:
            return 1.0
        return 1.0 / (interval * self.full_rate) ** 3

    def command(self, t, acceleration):
        """Record the acceleration commanded from time ``t`` (s) on (m/s^2, shape (3,)).

        The filter integrates the recorded commands between fixes as a known input, so it
        follows commanded manoeuvres without lag and its process noise only has to cover what
        the command does not explain (disturbances, the inner loop). Without any command the
        model is a plain constant-velocity one.

        Parameters
        ----------
        t : float
            Time from which the command applies, s; not before the last recorded one.
        acceleration : array_like, shape (3,)
            Commanded acceleration, m/s^2, world ENU; finite.
        """
        command_filters([self], t, np.asarray(acceleration, dtype=float)[None])

    def _prune(self):
        # keep the input in effect at the last fix and everything after it
        keep = 0
        for index, (time, _) in enumerate(self.inputs):
            if time <= self.stamp:
                keep = index
        del self.inputs[:keep]

    def update(self, stamp, position):
        """Fuse one position fix.

        Parameters
        ----------
        stamp : float
            Time of the fix, s.
        position : array_like, shape (3,)
            Measured position, m, world ENU.

        Returns
        -------
        str
            ``'started'``, ``'fused'``, ``'restarted'`` (filter re-seeded from this fix),
            ``'old'`` (not newer than the last fix; ignored), ``'invalid'`` (a non-finite
            value; ignored) or ``'outlier'`` (gated; ignored).
        """
        return update_filters([self], [stamp], [position])[0]

    def estimate(self, t):
        """Position and velocity predicted to time ``t`` (s), without changing the filter.

        A ``t`` before the last fix returns the estimate at that fix.

        Parameters
        ----------
        t : float
            Time to predict to, s.

        Returns
        -------
        position : numpy.ndarray, shape (3,)
            m, world ENU.
        velocity : numpy.ndarray, shape (3,)
            m/s.
        """
        positions, velocities = estimate_filters([self], [t])
        return positions[0], velocities[0]


def update_filters(filters, stamps, positions):
    """Fuse one fix into each of several filters: :meth:`PoseFilter.update` of each.

    The rules (invalid, start, old, restart after a gap) run per filter; the prediction of
    the covariance, the chi-square gate and the Kalman update of every filter that fuses run
    in one vectorised pass. :meth:`PoseFilter.update` is this with one filter.

    Parameters
    ----------
    filters : sequence of PoseFilter
    stamps : sequence of float
        Time of each fix, s.
    positions : sequence of array_like, shape (3,)
        Each measured position, m, world ENU.

    Returns
    -------
    list of str
        Each filter's verdict (see :meth:`PoseFilter.update`).
    """
    verdicts = [None] * len(filters)
    fusing, gaps, measured, intervals, scales = [], [], [], [], []
    # the shape and finiteness checks in one pass (a Python loop of np.all costs more than
    # the whole vectorised update at a hundred filters)
    every = [np.asarray(position, dtype=float) for position in positions]
    for position in every:
        if position.shape != (3,):
            raise ValueError(f'position must have shape (3,), got {position.shape}')
    finite = np.isfinite(np.array(every).reshape(-1, 3)).all(axis=1).tolist()
    for index, (pose_filter, stamp, position) in enumerate(zip(filters, stamps, every)):
        if not (math.isfinite(stamp) and finite[index]):
            verdicts[index] = 'invalid'
            continue
        if pose_filter.stamp is None:
            pose_filter._start(stamp, position)
            verdicts[index] = 'started'
            continue
        dt = float(stamp) - pose_filter.stamp
        if dt <= 0.0:
            verdicts[index] = 'old'
            continue
        if dt > pose_filter.restart_after:
            pose_filter._start(stamp, position)
            verdicts[index] = 'restarted'
            continue
        fusing.append(index)
        gaps.append(dt)
        measured.append(position)
        interval = pose_filter.interval
        if pose_filter.full_rate > 0.0:
            interval += (dt - interval) * (1.0 - math.exp(-dt / pose_filter.rate_window))
        intervals.append(interval)
        scales.append(pose_filter.noise_scale(interval))
    if not fusing:
        return verdicts
    chosen = [filters[i] for i in fusing]
    dt = np.array(gaps)[:, None]                                      # (K, 1)
    # the mean under the recorded inputs, per filter; the covariance of all in one pass:
    # F P F^T + Q(dt) with F = [[1, dt], [0, 1]], per axis
    state = propagate_means(chosen, [f.stamp + h for f, h in zip(chosen, gaps)])  # (K, 3, 2)
    covariance = np.array([f.covariance for f in chosen])             # (K, 3, 2, 2)
    q = np.array([f.accel_noise for f in chosen]) ** 2 * np.array(scales)[:, None]  # (K, 3)
    p00, p01, p10, p11 = (covariance[..., 0, 0], covariance[..., 0, 1],
                          covariance[..., 1, 0], covariance[..., 1, 1])
    predicted = np.empty_like(covariance)
    cross = q * dt ** 2 / 2.0
    predicted[..., 0, 0] = p00 + dt * (p10 + p01) + dt * dt * p11 + q * dt ** 3 / 3.0
    predicted[..., 0, 1] = p01 + dt * p11 + cross
    predicted[..., 1, 0] = p10 + dt * p11 + cross
    predicted[..., 1, 1] = p11 + q * dt
    innovation = np.array(measured) - state[..., 0]                   # (K, 3)
    variance = predicted[..., 0, 0] + np.array([f.position_noise for f in chosen]) ** 2
    distance = np.sum(innovation ** 2 / variance, axis=1)
    gain = predicted[..., :, 0] / variance[..., None]                 # (K, 3, 2)
    fused_state = state + gain * innovation[..., None]
    fused_covariance = predicted - gain[..., :, None] * predicted[..., None, 0, :]
    for row, (index, pose_filter) in enumerate(zip(fusing, chosen)):
        if pose_filter.gate > 0.0 and float(distance[row]) > pose_filter.gate:
            pose_filter.rejections += 1
            if pose_filter.rejections >= pose_filter.max_rejections:
                pose_filter._start(stamps[index], measured[row])
                verdicts[index] = 'restarted'
            else:
                verdicts[index] = 'outlier'
            continue
        pose_filter.state = fused_state[row]
        pose_filter.covariance = fused_covariance[row]
        pose_filter.stamp = float(stamps[index])
        pose_filter.rejections = 0
        pose_filter.interval = intervals[row]
        pose_filter._prune()
        verdicts[index] = 'fused'
    return verdicts


def command_filters(filters, t, accelerations):
    """:meth:`PoseFilter.command` of several filters at one time ``t`` (s): record the row
    ``accelerations[i]`` (m/s^2, world ENU) as commanded to ``filters[i]`` from ``t`` on.

    The checks (shape, finiteness) run once on the array; the rules (time order, history
    dropped without a fix to carry forward) per filter. :meth:`PoseFilter.command` is this
    with one filter.

    Parameters
    ----------
    filters : sequence of PoseFilter
    t : float
        Time from which the commands apply, s; not before any filter's last recorded one.
    accelerations : numpy.ndarray, shape (K, 3)
        One commanded acceleration per filter, m/s^2; finite. Each filter keeps a copy of
        its row.
    """
    accelerations = np.array(accelerations, dtype=float)      # a copy: rows are kept
    if accelerations.shape != (len(filters), 3) or not np.all(np.isfinite(accelerations)):
        raise ValueError('a commanded acceleration must be 3 finite numbers')
    t = float(t)
    for pose_filter, acceleration in zip(filters, accelerations):
        inputs = pose_filter.inputs
        if inputs and t < inputs[-1][0]:
            raise ValueError('commands must be recorded in time order')
        if pose_filter.stamp is None or t - pose_filter.stamp > pose_filter.restart_after:
            # no fix to carry forward, or the next one restarts the filter: history is moot
            inputs.clear()
        inputs.append((t, acceleration))


def propagate_means(filters, ends):
    """Each filter's mean carried from its last fix to ``ends[i]`` (s) under its recorded
    inputs, in one vectorised pass over the input steps.

    Parameters
    ----------
    filters : sequence of PoseFilter
        Filters that each have a fix.
    ends : sequence of float
        Time to carry each filter's mean to, s, not before its last fix.

    Returns
    -------
    numpy.ndarray, shape (K, 3, 2)
        ``[p, v]`` per axis of each filter (a new array).
    """
    zero = np.zeros(3)
    segments = []
    for pose_filter, end in zip(filters, ends):
        start = t = pose_filter.stamp
        # the input in effect at each sub-interval: (length s, acceleration)
        current, mine = zero, []
        for time, acceleration in pose_filter.inputs:
            if time <= start:
                current = acceleration
                continue
            if time >= end:
                break
            mine.append((time - t, current))
            t, current = time, acceleration
        mine.append((end - t, current))
        segments.append(mine)
    state = np.array([pose_filter.state for pose_filter in filters], dtype=float)
    for j in range(max(len(mine) for mine in segments)):
        # filters with fewer steps are padded with zero-length ones (exactly no change)
        h = np.array([mine[j][0] if j < len(mine) else 0.0 for mine in segments])[:, None]
        a = np.array([mine[j][1] if j < len(mine) else zero for mine in segments])
        state[..., 0] += h * state[..., 1] + 0.5 * h * h * a
        state[..., 1] += h * a
    return state


def estimate_filters(filters, times):
    """:meth:`PoseFilter.estimate` of several filters, each at its own time, in one pass.

    Parameters
    ----------
    filters : sequence of PoseFilter
        Filters that each have a fix (``ValueError`` otherwise).
    times : sequence of float
        Time to predict each filter to, s; a time before its last fix gives the fix's
        estimate.

    Returns
    -------
    positions, velocities : numpy.ndarray, shape (K, 3)
    """
    if any(pose_filter.stamp is None for pose_filter in filters):
        raise ValueError('the filter has no fix yet')
    state = propagate_means(filters, [max(f.stamp, float(t)) for f, t in zip(filters, times)])
    return state[..., 0], state[..., 1]
