"""The console's state and its command gates (ground_station.console), without ROS."""

import json

import numpy as np
import pytest

from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.team import default_team
from ground_station.console import COMMANDS, ConsoleState, controls, sample_curves

NOW = 1000.0


def row(name, healthy=True, landed='air', accepting=True, tracking='hold', problem=''):
    return {'drone': name, 'healthy': healthy, 'problem': problem, 'landed': landed,
            'accepting': accepting, 'tracking': tracking, 'position': [1.0, 2.0, 2.0]}


def status(rows, pattern=None):
    return {'now': NOW, 'healthy': all(r['healthy'] for r in rows), 'drones': rows,
            'pattern': pattern, 'hold': None}


def test_no_supervisor_offers_only_the_emergency_land():
    gates = controls(None)
    assert set(gates) == set(COMMANDS)
    assert gates['emergency'] == ''
    for op in ('takeoff', 'switch', 'hold', 'land'):
        assert 'no supervisor' in gates[op]


def test_a_team_on_the_ground_can_take_off_only():
    gates = controls(status([row('drone_0', landed='ground', accepting=False),
                             row('drone_1', landed='ground', accepting=False)]))
    assert gates['takeoff'] == ''
    assert 'not accepting setpoints' in gates['switch'] and 'drone_0, drone_1' in gates['switch']
    assert gates['hold'] == gates['land'] == 'every drone is on the ground'
    assert gates['emergency'] == ''


def test_a_hovering_team_can_switch_hold_land_but_not_take_off():
    gates = controls(status([row('drone_0'), row('drone_1')]))
    assert gates['switch'] == gates['hold'] == gates['land'] == gates['emergency'] == ''
    assert gates['takeoff'] == 'in the air: drone_0, drone_1'


def test_an_unhealthy_drone_blocks_takeoff_and_switch_naming_it():
    rows = [row('drone_0', landed='ground', accepting=False),
            row('drone_1', healthy=False, landed='ground', accepting=False,
                problem='controller silent for 3.0 s')]
    gates = controls(status(rows))
    assert gates['takeoff'] == 'unhealthy: drone_1 (controller silent for 3.0 s)'
    assert gates['switch'] == gates['takeoff']


def test_a_switch_still_flying_blocks_the_next_one_unless_held():
    pattern = {'switch_id': 4, 'pattern': 'heart', 'start': NOW - 2.0, 'duration': 5.0,
               'held': False}
    gates = controls(status([row('drone_0')], pattern))
    assert gates['switch'].startswith('switch 4 (heart) is still flying (3.0 s left)')
    assert controls(status([row('drone_0')], dict(pattern, held=True)))['switch'] == ''
    assert controls(status([row('drone_0')], dict(pattern, start=NOW - 6.0)))['switch'] == ''


def test_pending_commands_are_not_offered_twice():
    hovering = status([row('drone_0')])
    gates = controls(hovering, pending={'switch', 'land'})
    assert gates['switch'] == 'a switch is being planned'
    assert gates['land'] == 'a landing is under way'
    assert gates['hold'] == gates['emergency'] == ''
    on_ground = status([row('drone_0', landed='ground', accepting=False)])
    assert controls(on_ground, pending={'takeoff'})['takeoff'] == 'a takeoff is under way'


def line(start, end, duration=4.0):
    knots = clamped_uniform_knots(4, duration)
    points = np.linspace(start, end, len(knots) - 4)
    return BSplineCurve(knots, points, 3)


def test_paths_are_sampled_on_the_curve_from_start_to_end():
    curve = line([0.0, 0.0, 2.0], [4.0, 2.0, 2.0])
    path = sample_curves({'drone_0': curve}, count=11)['drone_0']
    assert len(path) == 11
    assert path[0] == pytest.approx([0.0, 0.0, 2.0])
    assert path[-1] == pytest.approx([4.0, 2.0, 2.0])
    middle = curve.evaluate(curve.start + 0.5 * curve.duration)
    assert path[5] == pytest.approx(list(middle), abs=1e-3)


def test_snapshot_keeps_a_history_and_is_json():
    team = default_team(2)
    state = ConsoleState(team)
    curves = {'drone_0': line([1, 1, 2], [2, 3, 2]), 'drone_1': line([4, 1, 2], [5, 3, 2])}
    hovering = status([row('drone_0'), row('drone_1')])
    hovering['pattern'] = {'switch_id': 2, 'pattern': 'heart', 'start': NOW - 1.0,
                           'duration': 6.0, 'min_separation': float('inf'), 'held': False}
    state.set_status(hovering)
    state.set_plan(1, 'circle', NOW - 10.0, 5.0, 2.1, True, curves)
    state.set_plan(2, 'heart', NOW - 1.0, 6.0, float('inf'), True, curves)
    state.set_goals(2, 'heart', {'drone_0': (2, 3, 2), 'drone_1': (5, 3, 2)})
    state.begin('hold')
    snapshot = json.loads(json.dumps(state.snapshot(), allow_nan=False))
    assert [h['switch_id'] for h in snapshot['history']] == [1, 2]
    assert snapshot['history'][0]['min_separation'] == 2.1
    assert snapshot['history'][1]['min_separation'] is None   # no pair overlaps: inf
    assert snapshot['history'][1]['flying'] and not snapshot['history'][0]['flying']
    assert snapshot['plan']['switch_id'] == 2 and set(snapshot['plan']['paths']) == \
        {'drone_0', 'drone_1'}
    assert snapshot['goals']['goals']['drone_1'] == [5, 3, 2]
    assert snapshot['pending'] == ['hold']
    assert snapshot['status']['pattern']['min_separation'] is None     # inf is not JSON
    assert snapshot['team']['room'] == [0.0, 7.0, 0.0, 16.0, 0.0, 6.0]
    event = state.end('hold', {}, {'ok': False, 'message': 'refused: because', 'failed': ['x']})
    assert event['message'] == 'refused: because' and not event['ok']
    assert state.snapshot()['events'][-1]['id'] == event['id'] and not state.snapshot()['pending']


def test_the_page_is_installed_and_found_through_the_ament_index():
    from ground_station.console_server import static_directory
    directory = static_directory()
    assert '/install/ground_station/share/ground_station/console' in directory
    with open(f'{directory}/index.html') as page:
        html = page.read()
    for name in ('console.js', 'console.css'):
        assert f'/static/{name}' in html
        with open(f'{directory}/{name}') as asset:
            assert asset.read().strip()
    assert 'http://' not in html and 'https://' not in html     # nothing from outside


def test_bad_fields_are_refused_with_the_commands_own_messages():
    from ground_station.cli import CommandError
    from ground_station.console_server import run_command
    with pytest.raises(ValueError, match="scale must be a number, got 'abc'"):
        run_command('switch', {'pattern': 'circle', 'scale': 'abc'}, 'team.yaml')
    with pytest.raises(ValueError, match='pick a pattern'):
        run_command('switch', {'pattern': ' '}, 'team.yaml')
    # the takeoff command's own check, before anything is sent
    with pytest.raises(CommandError, match='--height must be a finite height > 0 m'):
        run_command('takeoff', {'height': -1}, 'team.yaml')
    with pytest.raises(ValueError, match='unknown command'):
        run_command('launch', {}, 'team.yaml')
