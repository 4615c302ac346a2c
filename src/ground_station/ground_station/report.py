"""Flight report: what the paper's figures show, computed from a recorded flight.

No rclpy. :func:`analyze` turns a :class:`ground_station.flight.Flight` into figures of merit,
:func:`write_figures` draws the PNGs (matplotlib, Agg canvas), :func:`summary_text` writes the
short summary, :func:`make_report` does all three for a bag path.

- Separation (Figs. 9b, 15b): on a common 50 Hz grid of the actual positions, the minimum
  horizontal distance over the pairs whose vertical extents overlap
  (``formation_core.separation.min_horizontal_separation``) against the safety distance
  ``2 r``, and every episode where a pair breaks the cylinder rule
  (``separation.conflict_mask``). Drones below ``airborne_height`` count as landed.
- Tracking (Fig. 13): the reference is the TrajectorySet in force (the last one received),
  evaluated with ``formation_core.bspline`` at each actual sample's time minus the set's start
  stamp; error = reference - actual.
- Limits (Figs. 11, 14): horizontal speed and acceleration norms and vertical magnitudes.
  Constraint *violations* are what the system promises never to do: a reference (planned
  trajectory) beyond the team's ``formation_core.model.Limits`` (slack ``REFERENCE_SLACK``),
  or a setpoint beyond the controllers' command limits (``rpt_controller.rpt.CommandLimits``,
  slack ``REFERENCE_SLACK``). The flown motion (ground truth; acceleration: differentiated
  velocity, 0.1 s moving average) is measured against the team's limits too, but the
  feedback that rejects sensor noise and disturbances makes it exceed them now and then (the
  paper's Fig. 14 shows such overshoots), so those episodes are reported as *exceedances*,
  with ``tolerance`` (a fraction) of slack, not as violations. A violation or exceedance is
  one contiguous episode above the limit. Tracking and limits are judged during formation
  flight (:func:`formation_window`), separation over the whole flight.
"""

from dataclasses import dataclass, field
import json
import math
from pathlib import Path

import numpy as np

from formation_core.hold import held_reference, MODE_BRAKE, MODE_PLAN
from formation_core.model import Limits, Vehicle
from formation_core.separation import conflict_mask, in_conflict, min_horizontal_separation, \
    pair_distances, pair_indices

#: Relative slack for the reference against its limits (QP solver tolerance).
REFERENCE_SLACK = 1e-3
#: Step of the common time grid of the separation analysis, s.
GRID_STEP = 0.02
#: Moving-average window of the differentiated acceleration, s.
ACCEL_WINDOW = 0.1
#: Pair-instants per block of the separation analysis (bounds its memory, about 50 MB).
PAIR_BLOCK = 1 << 20
#: Most samples a plotted line keeps (:func:`_thin`): 2000 runs, about two per pixel column.
PLOT_POINTS = 4000


@dataclass
class Episode:
    """A contiguous stretch where a check failed: ``what`` (e.g. ``horizontal speed``),
    ``who`` (drone or pair), ``source`` (actual, reference, setpoint, separation),
    ``start``/``end`` (s), and the ``worst`` value against ``limit`` at ``worst_time``.

    Attributes
    ----------
    what : str
        The quantity checked, e.g. ``'horizontal speed'``.
    who : str
        The drone, or the pair ``'a-b'``.
    source : str
        ``'actual'``, ``'reference'``, ``'setpoint'`` or ``'separation'``.
    start, end : float
        First and last failing sample, s since the bag start.
    worst : float
        Worst value of the stretch (m, m/s or m/s^2).
    limit : float
        The limit it is judged against, same unit.
    worst_time : float
        When the worst value occurred, s since the bag start.
    """

    what: str
    who: str
    source: str
    start: float
    end: float
    worst: float
    limit: float
    worst_time: float

    def line(self):
        """The episode as one line of the text summary, with units."""
        relation = '<' if self.source == 'separation' else '>'
        unit = 'm' if self.source == 'separation' else \
            ('m/s' if 'speed' in self.what else 'm/s^2')
        return (f'{self.who}: {self.source} {self.what} {self.worst:.3f} {unit} {relation} '
                f'{self.limit:.3f} {unit} at t = {self.worst_time:.2f} s '
                f'({self.start:.2f}-{self.end:.2f} s)')


@dataclass
class Analysis:
    """Figures of merit of one flight (times in s since the bag start).

    Attributes
    ----------
    radius, half_height : float
        Vehicle cylinder checked, m.
    vehicle_source : str
        Where the cylinder came from: ``'options'``, the recorded plans, or the default
        Vehicle().
    limits : formation_core.model.Limits
        Speed (m/s) and acceleration (m/s^2) limits checked.
    tolerance : float
        Relative slack on the measured speeds and accelerations.
    airborne_height : float
        Height at or below which a drone counts as landed, m.
    grid : numpy.ndarray or None
        Common time grid of the separation check, s.
    min_separation_curve : numpy.ndarray or None
        Minimum horizontal distance of the vertically overlapping airborne pairs on
        ``grid``, m (inf where none overlap).
    min_separation : float
        Its minimum, m.
    min_pair : tuple of 2 str or None
        The pair at the minimum.
    min_time : float
        Time of the minimum, s.
    conflicts : list of Episode
        Stretches where a pair broke the cylinder rule.
    references : dict
        Drone -> reference positions at its position samples, m.
    errors : dict
        Drone -> reference minus actual position at those samples, m.
    worst_error : float
        Largest tracking error inside the formation window, m.
    worst_error_drone : str
        Whose it was.
    worst_error_time : float
        When, s.
    worst_reported_error : float
        Largest tracking error the controllers reported inside the window, m.
    violations : list of Episode
        Reference and setpoint stretches beyond the limits.
    exceedances : list of Episode
        Measured speed and acceleration stretches beyond the limits (with ``tolerance``).
    motion : dict
        Drone -> ``{source: (times, {order: values})}`` for ``actual``, ``reference`` and
        ``setpoint``.
    window : tuple of 2 floats
        The formation window (:func:`formation_window`), s.
    command_limits : tuple of 2 floats
        Largest horizontal and vertical setpoint the controllers may send, m/s^2.
    """

    radius: float
    half_height: float
    vehicle_source: str
    limits: Limits
    tolerance: float
    airborne_height: float
    grid: np.ndarray = None
    min_separation_curve: np.ndarray = None
    min_separation: float = math.inf
    min_pair: tuple = None
    min_time: float = math.nan
    conflicts: list = field(default_factory=list)
    references: dict = field(default_factory=dict)
    errors: dict = field(default_factory=dict)
    worst_error: float = math.nan
    worst_error_drone: str = ''
    worst_error_time: float = math.nan
    worst_reported_error: float = math.nan
    violations: list = field(default_factory=list)
    exceedances: list = field(default_factory=list)
    motion: dict = field(default_factory=dict)
    window: tuple = (-math.inf, math.inf)
    command_limits: tuple = (math.inf, math.inf)

    @property
    def safety_distance(self):
        """Horizontal distance below which two overlapping drones conflict: ``2 radius``, m."""
        return 2.0 * self.radius


def formation_window(flight):
    """``(first start, last end)`` of the recorded TrajectorySets, s since the bag start.

    Formation flight: tracking errors and measured speeds and accelerations are judged inside
    it. Before it the autopilots take off and after it they land, flying their own profiles,
    which the team's limits do not govern. Without any TrajectorySet, the whole flight.

    Parameters
    ----------
    flight : ground_station.flight.Flight
        The recorded flight.
    """
    if not flight.trajectories:
        return (-math.inf, math.inf)
    return (min(r.start for r in flight.trajectories),
            max(r.start + r.duration for r in flight.trajectories))


def _inside(analysis, t):
    return (t >= analysis.window[0]) & (t <= analysis.window[1])


def episodes(times, values, limit, what, who, source, below=False):
    """Contiguous runs where ``values`` exceed ``limit`` (or fall below it with ``below``).

    Parameters
    ----------
    times, values : array_like, shape (n,)
        Samples; NaN values never fail.
    limit : float
    what, who, source : str
        Labels copied into every :class:`Episode`.
    below : bool, optional
        Look for values below ``limit`` instead of above.

    Returns
    -------
    list of Episode
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    with np.errstate(invalid='ignore'):
        bad = values < limit if below else values > limit
    bad &= np.isfinite(values)
    if not np.any(bad):
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(int), [0]])))
    found = []
    for first, stop in zip(edges[0::2], edges[1::2]):
        part = values[first:stop]
        k = first + int(np.argmin(part) if below else np.argmax(part))
        found.append(Episode(what, who, source, float(times[first]), float(times[stop - 1]),
                             float(values[k]), float(limit), float(times[k])))
    return found


def _vehicle(flight, radius, half_height):
    """Radius and half-height: options, else the recorded plan checks, else Vehicle()."""
    recorded = [(float(r.check.radius), float(r.check.half_height), 'TrajectorySet check')
                for r in flight.trajectories if r.check.radius > 0 and r.check.half_height > 0]
    recorded += [(r, h, 'NominalPlan') for r, h, _ in flight.plans if r > 0 and h > 0]
    if radius is not None or half_height is not None:
        default = Vehicle()
        return (radius if radius is not None else default.radius,
                half_height if half_height is not None else default.half_height, 'options')
    if recorded:
        # several switches: the largest vehicle recorded (the conservative reading)
        return (max(r for r, _, _ in recorded), max(h for _, h, _ in recorded),
                f'recorded {recorded[0][2]}')
    default = Vehicle()
    return default.radius, default.half_height, 'default Vehicle()'


def reference_at(flight, drone, t, derivative=0):
    """The reference of ``drone`` (or a derivative) at times ``t``; NaN with no set in force.

    The set in force at ``t`` is the last TrajectorySet received at or before ``t``; it is
    evaluated at ``t - start`` (before its start it holds its first point). A team hold that
    covers it (the first whose ``switch_id`` is the set's or later) stops it from the hold's
    stamp as the controllers do (``formation_core.hold.held_reference``: along the plan or
    braking, to its stop point): a held switch is judged against where it was stopped, not
    against the rest of a plan nobody flew.

    Parameters
    ----------
    flight : ground_station.flight.Flight
        The recorded flight.
    drone : str
        The drone.
    t : array_like, shape (k,)
        Times, s since the bag start.
    derivative : int, optional
        0 position (m), 1 velocity (m/s), 2 acceleration (m/s^2); world ENU.
    """
    t = np.asarray(t, dtype=float)
    out = np.full((len(t), 3), np.nan)
    received = np.array([r.received for r in flight.trajectories])
    if not len(received):
        return out
    which = np.searchsorted(received, t, side='right') - 1
    for k, record in enumerate(flight.trajectories):
        curve = record.curves.get(drone)
        mask = which == k
        if curve is None or not np.any(mask):
            continue
        hold = next((h for h in flight.holds
                     if h.switch_id >= record.switch_id and h.stop_time > 0), None)
        if hold is None:
            out[mask] = curve.evaluate(t[mask] - record.start, derivative)
        else:
            out[mask] = held_reference(curve, record.start, t[mask], hold.stamp,
                                       hold.mode if hold.mode in (MODE_PLAN, MODE_BRAKE)
                                       else MODE_PLAN, hold.stop_time, derivative)
    return out


def _moving_average(values, t, window):
    if len(t) < 3:
        return values
    step = float(np.median(np.diff(t)))
    n = max(1, int(round(window / step))) if step > 0 else 1
    if n <= 1:
        return values
    kernel = np.ones(n) / n
    padded = np.pad(values, ((n // 2, n - 1 - n // 2), (0, 0)), mode='edge')
    return np.stack([np.convolve(padded[:, i], kernel, mode='valid')
                     for i in range(values.shape[1])], axis=1)


def _norm_h(values):
    return np.hypot(values[:, 0], values[:, 1])


def grid_positions(flight, names):
    """Actual positions of ``names`` resampled on one time grid, aligned by their stamps.

    Parameters
    ----------
    flight : ground_station.flight.Flight
        Only ``flight.drones[name].position`` (a :class:`~ground_station.flight.Series`, s)
        is read.
    names : sequence of str
        Drones with at least two position samples.

    Returns
    -------
    grid : ndarray, shape (k,)
        Times every :data:`GRID_STEP` s over the span all drones cover, s.
    positions : ndarray, shape (k, len(names), 3)
        Each drone's position linearly interpolated at ``grid``, m (a dropped sample is
        bridged, never shifts one drone against the others).
    """
    starts = [flight.drones[n].position.t[0] for n in names]
    ends = [flight.drones[n].position.t[-1] for n in names]
    if max(starts) >= min(ends):
        return np.zeros(0), np.zeros((0, len(names), 3))
    grid = np.arange(max(starts), min(ends) + 0.5 * GRID_STEP, GRID_STEP)
    grid = np.minimum(grid, min(ends))
    positions = np.empty((len(grid), len(names), 3))
    for i, name in enumerate(names):
        series = flight.drones[name].position
        for axis in range(3):
            positions[:, i, axis] = np.interp(grid, series.t, series.values[:, axis])
    return grid, positions


def _separation(flight, analysis):
    names = [n for n in flight.names if flight.drones[n].position is not None
             and len(flight.drones[n].position) > 1]
    if len(names) < 2:
        return
    grid, positions = grid_positions(flight, names)
    analysis.grid = grid
    airborne = positions[:, :, 2] > analysis.airborne_height
    # every pair at every instant, a block of instants at a time (bounded memory): the
    # minimum horizontal distance of the airborne pairs that overlap vertically, and which
    # pairs ever break the cylinder rule
    first, second = pair_indices(len(names))
    curve = np.full(len(grid), np.inf)
    broken = np.zeros(len(first), dtype=bool)
    block = max(1, PAIR_BLOCK // len(first))
    for begin in range(0, len(grid), block):
        window = slice(begin, begin + block)
        horizontal, vertical = pair_distances(positions[window], (first, second))
        flying = airborne[window][:, first] & airborne[window][:, second]
        overlapping = flying & (vertical < 2.0 * analysis.half_height)
        curve[window] = np.min(np.where(overlapping, horizontal, np.inf), axis=1)
        broken |= np.any(flying & in_conflict(horizontal, vertical, 2.0 * analysis.radius,
                                              2.0 * analysis.half_height), axis=0)
    analysis.min_separation_curve = curve
    if np.all(np.isinf(curve)):
        return
    k = int(np.argmin(curve))
    analysis.min_separation, analysis.min_time = float(curve[k]), float(grid[k])
    flying = np.flatnonzero(airborne[k])
    best = (math.inf, None)
    for a in range(len(flying)):
        for b in range(a + 1, len(flying)):
            d = min_horizontal_separation(positions[k], analysis.half_height,
                                          pairs=([flying[a]], [flying[b]]))
            best = min(best, (d, (names[flying[a]], names[flying[b]])), key=lambda x: x[0])
    analysis.min_pair = best[1]

    # the episodes of the pairs that broke the rule, one pair at a time
    for a, b in zip(first[broken].tolist(), second[broken].tolist()):
        conflict, _, _ = conflict_mask(positions, analysis.radius, analysis.half_height,
                                       pairs=([a], [b]))
        bad = conflict[:, 0] & airborne[:, a] & airborne[:, b]
        if not np.any(bad):
            continue
        distance = np.hypot(*(positions[:, a, :2] - positions[:, b, :2]).T)
        distance = np.where(bad, distance, np.nan)
        analysis.conflicts += episodes(grid, distance, np.inf, 'horizontal distance',
                                       f'{names[a]}-{names[b]}', 'separation', below=True)
    for episode in analysis.conflicts:
        episode.limit = analysis.safety_distance


def _tracking(flight, analysis):
    worst = (-math.inf, '', math.nan)
    reported = []
    for name, drone in flight.drones.items():
        if drone.position is None:
            continue
        t = drone.position.t
        reference = reference_at(flight, name, t)
        error = reference - drone.position.values
        analysis.references[name] = reference
        analysis.errors[name] = error
        norm = np.where(_inside(analysis, t), np.linalg.norm(error, axis=1), np.nan)
        if np.any(np.isfinite(norm)):
            k = int(np.nanargmax(norm))
            if norm[k] > worst[0]:
                worst = (float(norm[k]), name, float(t[k]))
        if drone.tracking_error is not None and len(drone.tracking_error):
            inside = _inside(analysis, drone.tracking_error.t)
            if np.any(inside):
                reported.append(float(np.nanmax(drone.tracking_error.values[inside])))
    if worst[1]:
        analysis.worst_error, analysis.worst_error_drone, analysis.worst_error_time = worst
    if reported:
        analysis.worst_reported_error = max(reported)


def _limits(flight, analysis):
    limits, slack = analysis.limits, 1.0 + analysis.tolerance
    checks = (('horizontal speed', _norm_h, limits.v_h, 1),
              ('vertical speed', lambda v: np.abs(v[:, 2]), limits.v_v, 1),
              ('horizontal acceleration', _norm_h, limits.a_h, 2),
              ('vertical acceleration', lambda v: np.abs(v[:, 2]), limits.a_v, 2))
    for name, drone in flight.drones.items():
        motion = {}
        if drone.velocity is not None and len(drone.velocity) > 2:
            t = drone.velocity.t
            accel = _moving_average(np.gradient(drone.velocity.values, t, axis=0), t,
                                    ACCEL_WINDOW)
            motion['actual'] = (t, {1: drone.velocity.values, 2: accel})
        if drone.position is not None:
            t = drone.position.t
            motion['reference'] = (t, {1: reference_at(flight, name, t, 1),
                                       2: reference_at(flight, name, t, 2)})
        if drone.setpoint is not None and len(drone.setpoint):
            motion['setpoint'] = (drone.setpoint.t, {2: drone.setpoint.values})
        analysis.motion[name] = motion
        if 'actual' in motion:
            t, values = motion['actual']
            inside = _inside(analysis, t)
            for what, measure, limit, order in checks:
                found = episodes(t, np.where(inside, measure(values[order]), np.nan),
                                 limit * slack, what, name, 'actual')
                analysis.exceedances += _with_limit(found, limit)
        if 'setpoint' in motion:
            t, values = motion['setpoint']
            command_h, command_v = analysis.command_limits
            for what, measure, limit in (('horizontal command', _norm_h, command_h),
                                         ('vertical command', lambda v: np.abs(v[:, 2]),
                                          command_v)):
                found = episodes(t, measure(values[2]), limit * (1.0 + REFERENCE_SLACK), what,
                                 name, 'setpoint')
                analysis.violations += _with_limit(found, limit)
    # the reference over the whole of every set, at 100 Hz
    for record in flight.trajectories:
        for name, curve in record.curves.items():
            t = np.linspace(curve.start, curve.end, max(2, int(curve.duration / 0.01) + 1))
            values = {1: curve.evaluate(t, 1), 2: curve.evaluate(t, 2)}
            for what, measure, limit, order in checks:
                found = episodes(t + record.start, measure(values[order]),
                                 limit * (1.0 + REFERENCE_SLACK), what, name, 'reference')
                analysis.violations += _with_limit(found, limit)


def _with_limit(found, limit):
    for episode in found:
        episode.limit = limit
    return found


def analyze(flight, radius=None, half_height=None, limits=None, tolerance=0.1,
            airborne_height=0.1, command_limits=None):
    """Compute separation, tracking and limit figures of a recorded flight.

    Parameters
    ----------
    flight : ground_station.flight.Flight
    radius, half_height : float, optional
        Vehicle cylinder, m. Default: the largest recorded in the TrajectorySet checks or
        NominalPlans, else ``formation_core.model.Vehicle()``.
    limits : formation_core.model.Limits, optional
        Default ``Limits()``.
    tolerance : float
        Relative slack for measured speeds and accelerations (0.1 = 10 %).
    airborne_height : float
        Drones at or below this height, m, are landed and left out of the separation checks.
    command_limits : tuple of 2 floats, optional
        Largest horizontal and vertical setpoint the controllers may send, m/s^2. Default:
        ``rpt_controller.rpt.CommandLimits()``.

    Returns
    -------
    Analysis
    """
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f'tolerance must be a fraction >= 0, got {tolerance!r}')
    radius, half_height, source = _vehicle(flight, radius, half_height)
    Vehicle(radius, half_height)  # validates
    if command_limits is None:
        from rpt_controller.rpt import CommandLimits
        default = CommandLimits()
        command_limits = (default.accel_h, default.accel_v)
    analysis = Analysis(radius, half_height, source, limits or Limits(), float(tolerance),
                        float(airborne_height), window=formation_window(flight),
                        command_limits=tuple(float(v) for v in command_limits))
    _separation(flight, analysis)
    _tracking(flight, analysis)
    _limits(flight, analysis)
    return analysis


# text --------------------------------------------------------------------------------------
def summary_dict(flight, analysis):
    """The summary as plain data (what ``summary.json`` holds).

    Parameters
    ----------
    flight : ground_station.flight.Flight
        The recorded flight.
    analysis : Analysis
        Its figures (:func:`analyze`).
    """
    def number(value):
        return None if value is None or not math.isfinite(value) else round(float(value), 6)
    return {
        'bag': flight.path,
        'complete': flight.complete,
        'warnings': flight.warnings,
        'duration': number(flight.duration),
        'message_count': int(sum(flight.counts.values())),
        'counts': flight.counts,
        'drones': {name: drone.source for name, drone in flight.drones.items()},
        'vehicle': {'radius': analysis.radius, 'half_height': analysis.half_height,
                    'source': analysis.vehicle_source},
        'limits': {'v_h': analysis.limits.v_h, 'a_h': analysis.limits.a_h,
                   'v_v': analysis.limits.v_v, 'a_v': analysis.limits.a_v},
        'trajectory_sets': [r.switch_id for r in flight.trajectories],
        'min_separation': {'distance': number(analysis.min_separation),
                           'pair': list(analysis.min_pair) if analysis.min_pair else None,
                           'time': number(analysis.min_time),
                           'safety_distance': analysis.safety_distance},
        'conflicts': [vars(e) for e in analysis.conflicts],
        'worst_tracking_error': {'error': number(analysis.worst_error),
                                 'drone': analysis.worst_error_drone or None,
                                 'time': number(analysis.worst_error_time),
                                 'reported_by_controllers': number(
                                     analysis.worst_reported_error)},
        'violations': [vars(e) for e in analysis.violations],
        'exceedances': [vars(e) for e in analysis.exceedances],
    }


def _worst(found):
    return max(found, key=lambda e: e.worst / e.limit if e.source != 'separation'
               else e.limit / max(e.worst, 1e-9))


def _kind_counts(flight):
    """Message counts by kind of topic (per-drone topics summed over the team)."""
    from formation_core import topics
    kinds = [('goals', lambda d: topics.GOALS), ('nominal plans', lambda d: topics.NOMINAL),
             ('trajectory sets', lambda d: topics.TRAJECTORIES),
             ('plan status', lambda d: topics.PLAN_STATUS), ('UWB poses', topics.uwb_pose),
             ('ground truth', topics.ground_truth), ('setpoints', topics.setpoint_accel),
             ('tracking', topics.tracking), ('MAVLink state', topics.mavlink_state),
             ('MAVLink odometry', topics.mavlink_odom)]
    counted, rows = set(), []
    for label, name in kinds:
        names = {name(d) for d in flight.drones} if flight.drones else {name('')}
        total = sum(flight.counts.get(n, 0) for n in names)
        counted |= names
        if total:
            rows.append((label, total))
    other = sum(n for name, n in flight.counts.items() if name not in counted)
    if other:
        rows.append(('other', other))
    return rows


def summary_text(flight, analysis):
    """The short text summary (a few lines) of a flight report.

    Parameters
    ----------
    flight : ground_station.flight.Flight
        The recorded flight.
    analysis : Analysis
        Its figures (:func:`analyze`).
    """
    counts = flight.counts
    lines = [f'flight report: {flight.path}']
    state = 'complete' if flight.complete else 'INCOMPLETE (recorder did not close the bag)'
    lines.append(f'  bag: {state}, {flight.duration:.2f} s, {sum(counts.values())} messages '
                 f'on {sum(1 for n in counts.values() if n)} topics')
    lines += [f'  warning: {w}' for w in flight.warnings]
    lines.append('  messages: ' + ', '.join(f'{label} {n}' for label, n in _kind_counts(flight)))
    sources = sorted({d.source for d in flight.drones.values() if d.source})
    lines.append(f'  drones: {len(flight.drones)} ({", ".join(flight.drones) or "none"}); '
                 f'actual motion from {", ".join(sources) or "nothing"}')
    switches = ', '.join(str(r.switch_id) for r in flight.trajectories) or 'none'
    lines.append(f'  trajectory sets: {len(flight.trajectories)} (switch ids {switches}), '
                 f'nominal plans: {len(flight.plans)}')
    lines.append(f'  vehicle: radius {analysis.radius:.2f} m, half-height '
                 f'{analysis.half_height:.2f} m ({analysis.vehicle_source}); safety distance '
                 f'{analysis.safety_distance:.2f} m')
    if analysis.min_pair:
        verdict = 'ok' if analysis.min_separation >= analysis.safety_distance else 'BELOW'
        lines.append(f'  minimum separation: {analysis.min_separation:.3f} m between '
                     f'{analysis.min_pair[0]} and {analysis.min_pair[1]} at t = '
                     f'{analysis.min_time:.2f} s ({verdict} the safety distance '
                     f'{analysis.safety_distance:.2f} m)')
    else:
        lines.append('  minimum separation: no airborne pair ever overlapped vertically')
    lines.append(f'  cylinder-rule conflicts: {len(analysis.conflicts) or "none"}'
                 + (f'; worst {_worst(analysis.conflicts).line()}' if analysis.conflicts
                    else ''))
    if math.isfinite(analysis.window[0]):
        start, end = analysis.window
        lines.append(f'  formation flight: t = {start:.2f} .. {end:.2f} s (tracking and limits '
                     "judged there; takeoff and landing are the autopilots')")
    if analysis.worst_error_drone:
        reported = '' if math.isnan(analysis.worst_reported_error) else \
            f'; controllers reported at most {analysis.worst_reported_error:.3f} m'
        lines.append(f'  worst tracking error: {analysis.worst_error:.3f} m '
                     f'({analysis.worst_error_drone} at t = {analysis.worst_error_time:.2f} s)'
                     f'{reported}')
    else:
        lines.append('  worst tracking error: no reference recorded')
    if analysis.violations:
        lines.append(f'  constraint violations: {len(analysis.violations)}; worst '
                     f'{_worst(analysis.violations).line()}')
    else:
        lines.append('  constraint violations: none')
    limits = analysis.limits
    lines.append(f'    (references within v_h {limits.v_h:g} m/s, a_h {limits.a_h:g} m/s^2, '
                 f'v_v {limits.v_v:g} m/s, a_v {limits.a_v:g} m/s^2; setpoints within '
                 f'{analysis.command_limits[0]:g} / {analysis.command_limits[1]:g} m/s^2)')
    if analysis.exceedances:
        lines.append(f'  flown motion over the team limits (+{analysis.tolerance:.0%}): '
                     f'{len(analysis.exceedances)} episodes; worst '
                     f'{_worst(analysis.exceedances).line()}')
    else:
        lines.append(f'  flown motion over the team limits (+{analysis.tolerance:.0%}): none')
    return '\n'.join(lines) + '\n'


# figures -----------------------------------------------------------------------------------
def _figure(width, height):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    figure = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(figure)
    return figure


def _save(figure, path):
    figure.savefig(path)
    return path


def _colors(n):
    from matplotlib import colormaps
    cmap = colormaps['tab10' if n <= 10 else 'viridis']
    return [cmap(i % 10 if n <= 10 else i / max(1, n - 1)) for i in range(n)]


def _thin(t, values):
    """A long series cut to at most :data:`PLOT_POINTS` samples for drawing, every extreme kept.

    The samples are split into ``PLOT_POINTS / 2`` runs of consecutive samples (at least one
    per pixel column of the widest figure); each run keeps its smallest and largest value (and
    one NaN, so a gap stays a gap), in time order. A plotted line then looks the same at the
    figure's resolution, and drawing it (and placing the legend) costs a fixed amount however
    long the flight. Only the figures are thinned, never what the summary is computed from.
    """
    t, values = np.asarray(t), np.asarray(values, dtype=float)
    if len(t) <= PLOT_POINTS:
        return t, values
    runs = PLOT_POINTS // 2
    size = -(-len(t) // runs)
    padded = np.full(runs * size, np.nan)
    padded[:len(values)] = values
    blocks = padded.reshape(runs, size)
    missing = np.isnan(blocks)
    offsets = np.arange(runs) * size
    keep = [offsets + np.argmin(np.where(missing, np.inf, blocks), axis=1),
            offsets + np.argmax(np.where(missing, -np.inf, blocks), axis=1)]
    gaps = np.any(missing, axis=1)
    keep.append((offsets + np.argmax(missing, axis=1))[gaps])
    index = np.unique(np.concatenate(keep))
    index = index[index < len(t)]
    return t[index], values[index]


def _plot_trajectories(flight, directory):
    figure = _figure(8, 7)
    ax = figure.add_subplot(projection='3d')
    colors = _colors(len(flight.drones))
    for color, (name, drone) in zip(colors, flight.drones.items()):
        if drone.position is None:
            continue
        p = drone.position.values
        shown = np.concatenate([p[::max(1, len(p) // PLOT_POINTS)], p[-1:]])
        ax.plot(shown[:, 0], shown[:, 1], shown[:, 2], color=color, label=name)
        ax.scatter(*p[0], color=color, marker='o')
        ax.scatter(*p[-1], color=color, marker='*', s=60)
        for record in flight.trajectories:
            curve = record.curves.get(name)
            if curve is not None:
                r = curve.evaluate(np.linspace(curve.start, curve.end, 200))
                ax.plot(r[:, 0], r[:, 1], r[:, 2], color=color, linestyle='--', linewidth=0.8)
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_zlabel('z (m)')
    points = [d.position.values for d in flight.drones.values() if d.position is not None]
    if points:
        points = np.concatenate(points)
        low, high = points.min(axis=0), points.max(axis=0)
        middle, half = 0.5 * (low + high), np.maximum(0.5 * (high - low), 0.5)
        for axis, set_limits in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
            set_limits(middle[axis] - half[axis], middle[axis] + half[axis])
        ax.set_box_aspect(tuple(2 * half))  # metres look the same along every axis
    ax.set_title('Team trajectories: actual (solid), reference (dashed); o start, * end')
    if flight.drones:
        ax.legend(loc='upper left', fontsize='small')
    return _save(figure, directory / 'trajectories.png')


def _plot_separation(analysis, directory):
    figure = _figure(9, 4)
    ax = figure.add_subplot()
    if analysis.grid is not None:
        curve = np.where(np.isinf(analysis.min_separation_curve), np.nan,
                         analysis.min_separation_curve)
        ax.plot(*_thin(analysis.grid, curve), label='minimum horizontal distance')
    ax.axhline(analysis.safety_distance, color='r', linestyle='--',
               label=f'safety distance 2r = {analysis.safety_distance:.2f} m')
    if analysis.min_pair:
        ax.plot([analysis.min_time], [analysis.min_separation], 'kv',
                label=f'{analysis.min_separation:.2f} m ({"-".join(analysis.min_pair)})')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('distance (m)')
    ax.set_ylim(bottom=0)
    ax.set_title('Minimum horizontal distance between vertically overlapping drones')
    ax.legend(loc='best', fontsize='small')
    ax.grid(True, alpha=0.3)
    return _save(figure, directory / 'separation.png')


def _plot_tracking(flight, analysis, name, directory):
    drone = flight.drones[name]
    figure = _figure(11, 9)
    grid = figure.add_gridspec(4, 2)
    t = drone.position.t
    reference, error = analysis.references[name], analysis.errors[name]
    for axis, label in enumerate(('x', 'y', 'z (height)')):
        ax = figure.add_subplot(grid[axis, 0])
        ax.plot(*_thin(t, reference[:, axis]), 'k--', label='reference')
        ax.plot(*_thin(t, drone.position.values[:, axis]), label=f'actual ({drone.source})')
        ax.set_ylabel(f'{label} (m)')
        ax.grid(True, alpha=0.3)
        if axis == 0:
            ax.legend(loc='best', fontsize='small')
            ax.set_title(f'{name}: reference and actual position')
        ax = figure.add_subplot(grid[axis, 1])
        ax.plot(*_thin(t, error[:, axis]), color='tab:red')
        ax.set_ylabel(f'{label} error (m)')
        ax.grid(True, alpha=0.3)
        if axis == 0:
            ax.set_title('tracking error (reference - actual)')
    ax = figure.add_subplot(grid[3, :])
    ax.plot(*_thin(t, np.linalg.norm(error, axis=1)), color='tab:red',
            label='|reference - actual|')
    if drone.tracking_error is not None:
        ax.plot(*_thin(drone.tracking_error.t, drone.tracking_error.values[:, 0]),
                color='tab:gray',
                linewidth=0.8, label='controller-reported |p_e|')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('error norm (m)')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize='small')
    figure.tight_layout()
    return _save(figure, directory / f'tracking_{name}.png')


def _plot_motion(flight, analysis, name, directory):
    motion = analysis.motion.get(name, {})
    limits = analysis.limits
    figure = _figure(11, 7)
    panels = ((0, 1, 'horizontal speed |v_h| (m/s)', _norm_h, limits.v_h, False),
              (1, 1, 'vertical speed v_z (m/s)', lambda v: v[:, 2], limits.v_v, True),
              (2, 2, 'horizontal acceleration |a_h| (m/s^2)', _norm_h, limits.a_h, False),
              (3, 2, 'vertical acceleration a_z (m/s^2)', lambda v: v[:, 2], limits.a_v, True))
    styles = {'reference': dict(color='k', linestyle='--'), 'actual': dict(color='tab:blue'),
              'setpoint': dict(color='tab:orange', linewidth=0.7)}
    for index, order, label, measure, limit, signed in panels:
        ax = figure.add_subplot(2, 2, index + 1)
        for source, (t, values) in motion.items():
            if order in values:
                ax.plot(*_thin(t, measure(values[order])), label=source, **styles[source])
        ax.axhline(limit, color='r', linestyle=':', label=f'limit {limit:g}')
        if signed:
            ax.axhline(-limit, color='r', linestyle=':')
        ax.set_ylabel(label)
        ax.set_xlabel('t (s)')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize='x-small')
    figure.suptitle(f'{name}: velocity and acceleration against the limits')
    figure.tight_layout()
    return _save(figure, directory / f'motion_{name}.png')


#: Teams up to this size get per-drone figures for every drone by default; a larger team for
#: this many drones (:func:`figure_drones`): two figures take about a second per drone.
FIGURE_DRONES = 12


def figure_drones(flight, analysis, most=FIGURE_DRONES):
    """The drones that get their own figures by default, in team order.

    Every drone of a team of at most ``most``. Of a larger team: every drone of a conflict or
    a limit violation (references, setpoints), then the drones of the largest tracking errors,
    up to ``most`` in all (more when more are in a conflict or violation).

    Parameters
    ----------
    flight : ground_station.flight.Flight
        The recorded flight.
    analysis : Analysis
        Its figures (:func:`analyze`).
    most : int
        How many drones get figures (at least), > 0.
    """
    if most < 1:
        raise ValueError(f'most must be at least 1, got {most}')
    names = list(flight.names)
    if len(names) <= most:
        return names
    flagged = {name for episode in analysis.conflicts for name in episode.who.split('-')}
    flagged |= {episode.who for episode in analysis.violations}
    flagged &= set(names)

    def worst(name):
        errors = analysis.errors.get(name)
        if errors is None or not len(errors):
            return -math.inf
        norms = np.linalg.norm(np.asarray(errors, dtype=float), axis=-1)
        return float(np.nanmax(norms)) if np.isfinite(norms).any() else -math.inf

    ranked = sorted((name for name in names if name not in flagged), key=worst, reverse=True)
    chosen = flagged | set(ranked[:max(0, most - len(flagged))])
    return [name for name in names if name in chosen]


def write_figures(flight, analysis, directory, drones=None):
    """Write the PNGs into ``directory`` and return their paths.

    ``trajectories.png`` and ``separation.png`` for the team; ``tracking_<drone>.png`` and
    ``motion_<drone>.png`` for each of ``drones`` (default: :func:`figure_drones`, every
    drone of a team of up to :data:`FIGURE_DRONES`) that has actual positions.

    Parameters
    ----------
    flight : ground_station.flight.Flight
        The recorded flight.
    analysis : Analysis
        Its figures (:func:`analyze`).
    directory : str or os.PathLike
        Where the PNGs go (created if needed).
    drones : sequence of str or 'all', optional
        Drones that get their own figures; ``ValueError`` for one not in the bag.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    files = [_plot_trajectories(flight, directory), _plot_separation(analysis, directory)]
    if drones is None:
        drones = figure_drones(flight, analysis)
    elif isinstance(drones, str) and drones == 'all':
        drones = flight.names
    for name in drones:
        if name not in flight.drones:
            raise ValueError(f'no drone {name} in the bag (drones: {", ".join(flight.names)})')
        if flight.drones[name].position is not None:
            files.append(_plot_tracking(flight, analysis, name, directory))
            files.append(_plot_motion(flight, analysis, name, directory))
    return files


def make_report(bag, directory, drones=None, **options):
    """Read ``bag`` (path or open Bag), analyze it and write the report into ``directory``.

    Writes the PNGs of :func:`write_figures`, ``summary.txt`` and ``summary.json``. ``options``
    go to :func:`analyze`. Returns ``(flight, analysis, files)``.

    Parameters
    ----------
    bag : str, os.PathLike or ground_station.bag.Bag
        The bag, or one already open (then it is not closed here).
    directory : str or os.PathLike
        Where the report goes.
    drones : sequence of str or 'all', optional
        Drones that get their own figures (default: :func:`figure_drones`).
    **options
        Keyword arguments of :func:`analyze` (vehicle, limits, tolerance, airborne height).
    """
    from ground_station.bag import open_bag
    from ground_station.flight import load_flight
    owned = not hasattr(bag, 'messages')
    bag = open_bag(bag) if owned else bag
    try:
        flight = load_flight(bag)
    finally:
        if owned:
            bag.close()
    analysis = analyze(flight, **options)
    directory = Path(directory)
    files = write_figures(flight, analysis, directory, drones)
    text = summary_text(flight, analysis)
    (directory / 'summary.txt').write_text(text, encoding='utf-8')
    (directory / 'summary.json').write_text(json.dumps(summary_dict(flight, analysis),
                                                       indent=2) + '\n', encoding='utf-8')
    files += [directory / 'summary.txt', directory / 'summary.json']
    return flight, analysis, files
