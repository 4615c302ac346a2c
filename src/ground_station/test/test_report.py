"""Report analysis on flights built in memory (no DDS): separation, tracking, limits."""

from types import SimpleNamespace

import numpy as np
import pytest

from formation_core.model import Limits
from formation_core.hold import MODE_PLAN, ramp_distance
from ground_station.flight import drones_in, DroneFlight, Flight, HoldRecord, Series, \
    TrajectoryRecord
from ground_station.report import analyze, episodes, reference_at, summary_dict, \
    summary_text, write_figures
from ground_station.synthetic import line_curve

RATE = 50.0


def check(radius=0.75, half_height=1.0):
    return SimpleNamespace(radius=radius, half_height=half_height)


def make_flight(paths, records=(), duration=4.0, velocities=None):
    """A flight whose drones follow ``paths`` (name -> function of t, (n,) -> (n, 3))."""
    t = np.arange(0.0, duration, 1.0 / RATE)
    flight = Flight('memory', 0, duration, True, [], {})
    for name, path in paths.items():
        p = path(t)
        v = velocities[name](t) if velocities else np.gradient(p, t, axis=0)
        flight.drones[name] = DroneFlight(name, 'ground truth', Series(t, p), Series(t, v))
    flight.trajectories = list(records)
    return flight


def still(x, y, z):
    return lambda t: np.tile([x, y, z], (len(t), 1)).astype(float)


def moving(start, goal, duration=4.0):
    curve = line_curve(start, goal, duration)
    return lambda t: curve(t), curve


def test_episodes_are_contiguous_runs_with_their_worst_point():
    t = np.arange(10.0)
    values = np.array([0, 2, 3, 1, 0, 0, 5, 5, 0, np.nan])
    found = episodes(t, values, 1.5, 'horizontal speed', 'drone_0', 'actual')
    assert [(e.start, e.end, e.worst, e.worst_time) for e in found] == \
        [(1.0, 2.0, 3.0, 2.0), (6.0, 7.0, 5.0, 6.0)]
    below = episodes(t, values, 0.5, 'distance', 'a-b', 'separation', below=True)
    assert [(e.start, e.end) for e in below] == [(0.0, 0.0), (4.0, 5.0), (8.0, 8.0)]
    assert episodes(t, np.zeros(10), 1.0, 'x', 'y', 'z') == []


def test_separation_counts_only_vertically_overlapping_airborne_pairs():
    path_a, _ = moving((1.0, 1.0, 1.0), (2.0, 2.0, 1.0))
    path_b, _ = moving((1.0, 5.0, 1.0), (2.0, 3.6, 1.0))
    path_c, _ = moving((1.5, 2.5, 3.5), (2.0, 2.8, 3.5))  # 2.5 m above: never overlaps
    landed = still(2.0, 2.3, 0.0)                          # on the floor, next to a
    flight = make_flight({'a': path_a, 'b': path_b, 'c': path_c, 'd': landed},
                         [TrajectoryRecord(0.0, 0.0, {}, 4.0, 1, 'p', check())])
    analysis = analyze(flight)
    assert analysis.safety_distance == 1.5
    assert analysis.min_separation == pytest.approx(1.6, abs=0.01)
    assert analysis.min_pair == ('a', 'b')
    assert analysis.min_time == pytest.approx(4.0, abs=0.1)
    assert analysis.conflicts == []
    # a taller vehicle makes c overlap a and b vertically: 0.8 m from a at the end
    taller = analyze(flight, half_height=1.3)
    assert taller.min_separation == pytest.approx(0.8, abs=0.01)
    assert set(taller.min_pair) == {'a', 'c'}
    assert {e.who for e in taller.conflicts} == {'a-c', 'b-c'}
    worst = min(taller.conflicts, key=lambda e: e.worst)
    assert worst.who == 'a-c' and worst.worst == pytest.approx(0.8, abs=0.01)
    assert worst.limit == pytest.approx(1.5)
    # counting landed drones puts d 0.3 m from a, but d is on the floor: still not counted
    assert analyze(flight, airborne_height=-1.0).min_separation < analysis.min_separation


def test_vehicle_size_comes_from_options_then_the_recorded_check_then_the_default():
    flight = make_flight({'a': still(1, 1, 1)},
                         [TrajectoryRecord(0.0, 0.0, {}, 1.0, 1, 'p', check(1.0, 1.2))])
    assert analyze(flight).radius == 1.0 and analyze(flight).half_height == 1.2
    assert 'TrajectorySet' in analyze(flight).vehicle_source
    assert analyze(flight, radius=0.5).radius == 0.5
    flight.trajectories = []
    flight.plans = [(0.9, 1.1, 3)]
    assert (analyze(flight).radius, analyze(flight).half_height) == (0.9, 1.1)
    flight.plans = []
    assert (analyze(flight).radius, analyze(flight).half_height) == (0.75, 1.0)


def test_reference_is_the_set_in_force_evaluated_from_its_start_stamp():
    first = line_curve((0, 0, 1), (1, 0, 1), 2.0)
    second = line_curve((1, 0, 1), (1, 1, 1), 2.0)
    flight = make_flight({'a': still(0, 0, 1)}, [
        TrajectoryRecord(0.5, 1.0, {'a': first}, 2.0, 1, 'p', check()),
        TrajectoryRecord(3.5, 4.0, {'a': second}, 2.0, 2, 'q', check()),
    ])
    t = np.array([0.2, 0.8, 2.0, 3.2, 3.7, 5.0, 7.0])
    reference = reference_at(flight, 'a', t)
    assert np.all(np.isnan(reference[0]))                  # before any set
    np.testing.assert_allclose(reference[1], first(-0.2))  # received, not started: holds
    np.testing.assert_allclose(reference[2], first(1.0))
    np.testing.assert_allclose(reference[3], (1, 0, 1))    # first ended: holds its end
    np.testing.assert_allclose(reference[4], second(-0.3))
    np.testing.assert_allclose(reference[5], second(1.0))
    np.testing.assert_allclose(reference[6], (1, 1, 1))
    np.testing.assert_allclose(reference_at(flight, 'a', t, 1)[5], second.evaluate(1.0, 1))
    assert np.all(np.isnan(reference_at(flight, 'nobody', t)))


def test_a_held_switch_is_judged_against_where_the_hold_stopped_it():
    # switch 2 is held at t = 4.5 (0.5 s into it; 1 s ramp along the plan): the reference
    # stops at the plan's point 1.0 s in, not at its end; switch 1 before it is untouched
    first = line_curve((0, 0, 1), (1, 0, 1), 2.0)
    second = line_curve((1, 0, 1), (1, 2, 1), 2.0)
    flight = make_flight({'a': still(0, 0, 1)}, [
        TrajectoryRecord(0.5, 1.0, {'a': first}, 2.0, 1, 'p', check()),
        TrajectoryRecord(3.5, 4.0, {'a': second}, 2.0, 2, 'q', check()),
    ])
    flight.holds = [HoldRecord(0.1, 1, 0, MODE_PLAN, 1.0, 'takeoff'),
                    HoldRecord(4.5, 2, 2, MODE_PLAN, 1.0, 'drone a: poses at 14 Hz')]
    t = np.array([2.0, 4.4, 5.0, 6.0, 9.0])
    reference = reference_at(flight, 'a', t)
    np.testing.assert_allclose(reference[0], first(1.0))
    np.testing.assert_allclose(reference[1], second(0.4))
    np.testing.assert_allclose(reference[2], second(0.5 + ramp_distance(0.5, 1.0)))
    np.testing.assert_allclose(reference[3:], [second(1.0)] * 2)
    np.testing.assert_allclose(reference_at(flight, 'a', t, 1)[3:], 0.0, atol=1e-12)


@pytest.mark.parametrize('shift', [0.0, 0.1])
def test_tracking_error_is_reference_minus_actual_at_the_right_time(shift):
    path, curve = moving((1.0, 1.0, 1.0), (2.5, 1.0, 1.0))
    offset = np.array([0.0, 0.03, -0.04])
    # the drone flies the curve `shift` s late, 5 cm off
    flight = make_flight({'a': lambda t: curve(t - shift) + offset},
                         [TrajectoryRecord(0.0, 0.0, {'a': curve}, 4.0, 1, 'p', check())])
    analysis = analyze(flight)
    assert analysis.worst_error_drone == 'a'
    if shift == 0.0:
        assert analysis.worst_error == pytest.approx(0.05, abs=1e-9)
        np.testing.assert_allclose(analysis.errors['a'], np.tile(-offset, (200, 1)), atol=1e-9)
    else:  # a lag adds an along-track error of about peak speed x lag, across the offset
        peak = np.max(np.linalg.norm(curve.evaluate(np.linspace(0, 4, 401), 1), axis=1))
        assert analysis.worst_error == pytest.approx(np.hypot(peak * shift, 0.05), rel=0.05)


def test_limits_flag_episodes_with_tolerance_for_measured_values_only():
    path, curve = moving((1.0, 1.0, 1.0), (3.0, 1.0, 1.0))  # peak speed ~0.8 m/s
    peak = np.max(np.linalg.norm(curve.evaluate(np.linspace(0, 4, 401), 1), axis=1))
    flight = make_flight({'a': path},
                         [TrajectoryRecord(0.0, 0.0, {'a': curve}, 4.0, 1, 'p', check())])
    assert analyze(flight).violations == []
    tight = Limits(v_h=peak / 1.05)  # 5 % over: inside the 10 % slack for measured values
    found = analyze(flight, limits=tight).violations
    assert [(e.source, e.what) for e in found] == [('reference', 'horizontal speed')]
    assert found[0].worst == pytest.approx(peak, rel=1e-3)
    assert found[0].limit == pytest.approx(tight.v_h)
    strict = analyze(flight, limits=tight, tolerance=0.0)
    assert {(e.source, e.what) for e in strict.violations} == {
        ('reference', 'horizontal speed')}
    # the flown motion over a team limit is an exceedance, reported apart from violations
    assert {(e.source, e.what) for e in strict.exceedances} == {('actual', 'horizontal speed')}


def test_summary_and_figures(tmp_path):
    path_a, curve_a = moving((1.0, 1.0, 1.0), (2.0, 2.0, 1.0))
    path_b, curve_b = moving((1.0, 5.0, 1.0), (2.0, 3.6, 1.0))
    flight = make_flight({'a': path_a, 'b': path_b}, [
        TrajectoryRecord(0.0, 0.0, {'a': curve_a, 'b': curve_b}, 4.0, 7, 'p', check())])
    flight.drones['a'].tracking_error = Series(np.array([0.0, 1.0]), np.array([[0.1], [0.2]]))
    analysis = analyze(flight)
    text = summary_text(flight, analysis)
    assert 'minimum separation: 1.600 m between a and b' in text
    assert 'constraint violations: none' in text
    assert 'controllers reported at most 0.200 m' in text
    data = summary_dict(flight, analysis)
    assert data['min_separation']['pair'] == ['a', 'b']
    assert data['trajectory_sets'] == [7]
    files = write_figures(flight, analysis, tmp_path, drones=['a'])
    assert sorted(f.name for f in files) == ['motion_a.png', 'separation.png',
                                             'tracking_a.png', 'trajectories.png']
    for file in files:
        assert file.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    with pytest.raises(ValueError, match='no drone zz'):
        write_figures(flight, analysis, tmp_path, drones=['zz'])


def test_drones_are_found_from_their_topics():
    assert drones_in(['/drone_0/uwb/pose', '/drone_1/ground_truth/odom', '/formation/goals',
                      '/x/y', '/d_7/mavlink/state']) == {'drone_0', 'drone_1', 'd_7'}


@pytest.mark.parametrize('child, expected', [
    ('', (1.0, 0.0, 0.0)),                    # no child frame: the twist is in world
    ('world', (1.0, 0.0, 0.0)),               # same frame as the header
    ('drone_0/base_link', (0.0, 1.0, 0.0)),   # body frame, yawed 90 degrees: rotated
])
def test_odometry_twist_is_read_in_its_child_frame(child, expected):
    from ground_station.flight import _world_velocity
    vector = SimpleNamespace
    msg = SimpleNamespace(
        child_frame_id=child, header=SimpleNamespace(frame_id='world'),
        twist=SimpleNamespace(twist=SimpleNamespace(linear=vector(x=1.0, y=0.0, z=0.0))),
        pose=SimpleNamespace(pose=SimpleNamespace(orientation=vector(
            x=0.0, y=0.0, z=np.sin(np.pi / 4), w=np.cos(np.pi / 4)))))
    np.testing.assert_allclose(_world_velocity(msg), expected, atol=1e-12)


def test_setpoints_beyond_the_command_limits_are_violations():
    path, curve = moving((1.0, 1.0, 1.0), (3.0, 1.0, 1.0))
    flight = make_flight({'a': path},
                         [TrajectoryRecord(0.0, 0.0, {'a': curve}, 4.0, 1, 'p', check())])
    t = np.arange(0.0, 4.0, 0.02)
    commands = np.zeros((len(t), 3))
    commands[100:110, 0] = 2.5                              # 0.2 s over 2.0 m/s^2
    flight.drones['a'].setpoint = Series(t, commands)
    analysis = analyze(flight, command_limits=(2.0, 1.0))
    assert [(e.source, e.what, e.worst) for e in analysis.violations] == [
        ('setpoint', 'horizontal command', 2.5)]
    assert analyze(flight, command_limits=(3.0, 1.0)).violations == []


def test_tracking_is_judged_during_formation_flight_only():
    """After the last trajectory the autopilot lands: the held reference is not tracked."""
    _, curve = moving((1.0, 1.0, 2.0), (3.0, 1.0, 2.0), duration=2.0)

    def flown(t):   # follows the reference, then lands from t = 3 s
        p = curve(np.minimum(t, 2.0))
        p[:, 2] = np.where(t < 3.0, 2.0, np.maximum(0.0, 2.0 - 0.5 * (t - 3.0)))
        return p

    flight = make_flight({'a': flown},
                         [TrajectoryRecord(0.0, 0.0, {'a': curve}, 2.0, 1, 'p', check())])
    analysis = analyze(flight)
    assert analysis.window == (0.0, 2.0)
    assert analysis.worst_error == pytest.approx(0.0, abs=1e-9)
    assert 'formation flight: t = 0.00 .. 2.00 s' in summary_text(flight, analysis)


def test_plotted_series_are_thinned_with_every_extreme_and_gap_kept():
    from ground_station.report import _thin, PLOT_POINTS
    t = np.arange(10)
    same_t, same = _thin(t, np.arange(10.0))
    np.testing.assert_array_equal(same_t, t)
    rng = np.random.default_rng(5)
    t = np.arange(100_003) * 0.02
    values = rng.normal(size=len(t))
    values[5000:5003] = np.nan
    values[777], values[99_999] = 50.0, -50.0
    shown_t, shown = _thin(t, values)
    assert len(shown) <= PLOT_POINTS + PLOT_POINTS // 2
    assert np.all(np.diff(shown_t) > 0)
    np.testing.assert_array_equal(shown, values[np.searchsorted(t, shown_t)])
    assert np.nanmax(shown) == 50.0 and np.nanmin(shown) == -50.0
    assert np.any(np.isnan(shown[(shown_t >= t[5000]) & (shown_t <= t[5002])]))
    # every run of samples keeps its extremes: the thinned envelope is the full one
    size = -(-len(t) // (PLOT_POINTS // 2))
    for run in (0, 100, (len(t) - 1) // size):  # the last one is short
        part = values[run * size:(run + 1) * size]
        kept = shown[(shown_t >= t[run * size]) & (shown_t <= t[min(len(t), (run + 1) * size)
                                                                - 1])]
        assert np.nanmax(kept) == np.nanmax(part) and np.nanmin(kept) == np.nanmin(part)


def test_separation_in_blocks_equals_instant_by_instant(monkeypatch):
    """The vectorised separation (a block of instants at a time) gives the curve and the
    conflicts of the per-instant minimum over the airborne drones."""
    from formation_core.separation import conflict_mask, min_horizontal_separation, pair_indices
    from ground_station import report
    rng = np.random.default_rng(11)
    centres = rng.uniform(0.0, 6.0, (6, 3))

    def wander(i):
        return lambda t: centres[i] + np.stack([np.sin(t * (1 + 0.3 * i)),
                                                np.cos(t * (0.7 + 0.2 * i)),
                                                0.8 * np.sin(0.5 * t + i)], axis=1)
    flight = make_flight({f'd{i}': wander(i) for i in range(6)}, duration=20.0)
    whole = analyze(flight)
    monkeypatch.setattr(report, 'PAIR_BLOCK', 37)  # many blocks, a ragged last one
    blocks = analyze(flight)
    np.testing.assert_array_equal(blocks.min_separation_curve, whole.min_separation_curve)
    assert [(c.who, c.start, c.end) for c in blocks.conflicts] == \
        [(c.who, c.start, c.end) for c in whole.conflicts]
    grid, positions = report.grid_positions(flight, flight.names)
    airborne = positions[:, :, 2] > whole.airborne_height
    conflict, _, _ = conflict_mask(positions, whole.radius, whole.half_height)
    first, second = pair_indices(6)
    bad = conflict & airborne[:, first] & airborne[:, second]
    expected_pairs = {f'd{a}-d{b}' for a, b, hit in zip(first, second, np.any(bad, axis=0))
                      if hit}
    assert expected_pairs  # the drones wander through each other
    assert {c.who for c in whole.conflicts} == expected_pairs
    for k in range(0, len(grid), 13):
        flying = np.flatnonzero(airborne[k])
        expected = min_horizontal_separation(positions[k, flying], whole.half_height) \
            if len(flying) >= 2 else np.inf
        assert whole.min_separation_curve[k] == pytest.approx(expected, abs=1e-12)


def test_a_large_team_gets_figures_for_its_flagged_and_worst_drones():
    from ground_station.report import Analysis, Episode, figure_drones
    names = [f'd{i}' for i in range(20)]
    flight = SimpleNamespace(names=names)
    analysis = Analysis(0.75, 1.0, 'options', Limits(), 0.1, 0.1)
    analysis.errors = {name: np.full((5, 3), 0.01 * i) for i, name in enumerate(names)}
    analysis.errors['d3'] = np.array([[np.nan] * 3, [0.0, 0.0, 5.0]])   # one bad sample
    analysis.errors['d4'] = np.full((2, 3), np.nan)                     # never referenced
    analysis.conflicts = [Episode('separation', 'd0-d1', 'separation', 1.0, 2.0, 1.2, 1.5,
                                  1.5)]
    analysis.violations = [Episode('horizontal speed', 'd2', 'setpoint', 1.0, 2.0, 2.5, 2.0,
                                   1.5)]
    chosen = figure_drones(flight, analysis, most=6)
    # the flagged three, then the worst errors: d3 (5 m), d19, d18
    assert chosen == ['d0', 'd1', 'd2', 'd3', 'd18', 'd19']
    assert figure_drones(flight, analysis, most=2) == ['d0', 'd1', 'd2']   # flagged: all
    assert figure_drones(flight, analysis, most=20) == names               # small enough
    with pytest.raises(ValueError, match='most must be at least 1, got 0'):
        figure_drones(flight, analysis, most=0)
