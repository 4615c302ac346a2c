import json
import re
import subprocess

from formation_core.bspline import BSplineCurve
from formation_core.model import Limits, Room, Vehicle
from formation_core.planfile import NominalPath, Plan, read_plan, write_plan
from ground_station import cli
from ground_station.positions import PositionFileError, read_positions
import numpy as np
import pytest
from scipy.interpolate import BSpline
from spline_smoother.smoother import smooth_plan


def _lanes(n=3, duration=10.0, dt=0.25):
    times = np.arange(0, duration + 1e-9, dt)
    starts = np.column_stack([np.full(n, 1.5), 2.0 + 2.5 * np.arange(n), np.full(n, 2.0)])
    goals = starts + [4.0, 0.0, 1.0]
    return times, starts + (times / duration)[:, None, None] * (goals - starts)


@pytest.fixture(scope='module')
def good_plan(tmp_path_factory):
    times, positions = _lanes()
    names = ['a', 'b', 'c']
    result = smooth_plan(times, positions, Limits(), 1.0, 1.0, room=Room(), names=names)
    plan = Plan(names, result.curves, Vehicle(1.0, 1.0), Limits(), result.duration,
                [NominalPath(name, 0.25, positions[:, i]) for i, name in enumerate(names)],
                result.check.as_dict(), Room())
    path = tmp_path_factory.mktemp('plans') / 'good.json'
    write_plan(path, plan)
    return path


def test_check_accepts_a_safe_plan(good_plan, capsys):
    assert cli.main(['check', str(good_plan)]) == 0
    out = capsys.readouterr().out
    assert 'good.json: 3 drones' in out
    assert out.strip().splitlines()[-1] == 'SAFE'
    assert 'min horizontal separation (m)  2.500' in out


def test_check_refuses_an_unsafe_plan(good_plan, tmp_path, capsys):
    plan = read_plan(good_plan)
    moved = plan.trajectories[1].control_points.copy()
    moved[4:-4, 1] -= 1.5                 # drone b swerves toward a in mid-flight
    plan.trajectories[1] = BSplineCurve(plan.trajectories[1].knots, moved)
    path = tmp_path / 'bad.json'
    write_plan(path, plan)
    assert cli.main(['check', str(path)]) == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith('UNSAFE: a and b are') and 'at t = ' in last


def test_check_json(good_plan, capsys):
    assert cli.main(['check', '--json', str(good_plan)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['safe'] is True and report['worst_pair'] in (['a', 'b'], ['b', 'c'])


def test_check_errors_are_one_line(tmp_path):
    broken = tmp_path / 'broken.json'
    broken.write_text('{"format": "formation-plan/1", ')
    for args in (['check', str(broken)], ['check', str(tmp_path / 'missing.json')],
                 ['check', '--dt', '-1', str(broken)]):
        result = subprocess.run(['formation', *args], capture_output=True, text=True,
                                timeout=120)
        assert result.returncode != 0
        assert len(result.stderr.strip().splitlines()) == 1, result.stderr
        assert 'Traceback' not in result.stderr and 'error:' in result.stderr


def test_read_positions(tmp_path):
    path = tmp_path / 'ok.csv'
    path.write_text('# team\nname,x,y,z\nd1, 1, 2, 3\n\nd2,4,5,6\n')
    names, points = read_positions(path)
    assert names == ['d1', 'd2']
    np.testing.assert_array_equal(points, [[1, 2, 3], [4, 5, 6]])
    path.write_text('1,2,3\n4,5,6\n')
    assert read_positions(path)[0] is None


@pytest.mark.parametrize(('text', 'message'), [
    ('1,2\n', 'line 1: expected x,y,z or name,x,y,z, got 2 fields'),
    ('1,2,3\n4,five,6\n', "line 2: 'five' is not a number"),
    ('1,2,nan\n', 'line 1: coordinates must be finite'),
    ('a,1,2,3\n4,5,6\n', 'line 2: every line needs a name or none does'),
    ('a,1,2,3\na,4,5,6\n', "drone 'a' appears twice"),
    ('# nothing\n', 'no positions'),
])
def test_bad_position_files(tmp_path, text, message):
    path = tmp_path / 'p.csv'
    path.write_text(text)
    with pytest.raises(PositionFileError, match=message):
        read_positions(path)


def _csv(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(('files', 'extra', 'message'), [
    (('1,2,3\n4,5,6\n', '1,2,3\n'), [], '2 starts in .* but 1 goals'),
    (('1,2,3\n', '1,2,nan\n'), [], 'coordinates must be finite'),
    (('a,1,2,3\n', 'b,1,2,3\n'), [], 'name different drones: a, b'),
    (('2,8,3\n', '2,8,3\n'), ['--drones', '3'], '--drones is for patterns'),
    (('0.1,8,3\n', '2,8,3\n'), [], r'the start of drone_0 \[0.1, 8.0, 3.0\] is outside'),
])
def test_plan_input_errors_from_files(tmp_path, capsys, files, extra, message):
    starts = _csv(tmp_path, 's.csv', files[0])
    goals = _csv(tmp_path, 'g.csv', files[1])
    out = tmp_path / 'plan.json'
    code = cli.main(['plan', '--starts', starts, '--goals', goals, '--out', str(out), *extra])
    err = capsys.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert re.search(message, err), err
    assert not out.exists()


@pytest.mark.parametrize(('args', 'message'), [
    (['--from', 'circle', '--drones', '6'], 'give --starts S.csv --goals G.csv, or'),
    (['--from', 'blob', '--to', 'circle', '--drones', '6'], "pattern 'blob'"),
    (['--from', 'circle:size=2', '--to', 'circle', '--drones', '6'], 'key one of'),
    (['--from', 'circle:scale=big', '--to', 'circle', '--drones', '6'], "'big' is not a"),
    (['--from', 'circle', '--to', 'pentagram', '--drones', '40'], 'cannot host 40 drones'),
    (['--starts', 'x.csv'], '--starts and --goals go together'),
])
def test_plan_input_errors_from_patterns(tmp_path, capsys, args, message):
    out = tmp_path / 'plan.json'
    code = cli.main(['plan', *args, '--out', str(out)])
    err = capsys.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_paper_six_drones_circle_to_tilted_pentagram(tmp_path):
    """Section 7's case through the installed command: plan, then check the file."""
    out = tmp_path / 'paper.json'
    result = subprocess.run(
        ['formation', 'plan', '--from', 'circle:z=1.5',
         '--to', 'pentagram:scale=1.4,tilt=30,yaw=90,z=3.5', '--drones', '6', '--radius', '1',
         '--out', str(out), '--progress'], capture_output=True, text=True, timeout=170)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'wrote {out}: 6 drones')
    assert 'fit' in result.stderr and '6/6' in result.stderr          # the progress bar
    plan = read_plan(out)
    assert plan.vehicle == Vehicle(1.0, 1.0) and plan.room == Room()
    assert plan.check['safe'] and plan.check['min_horizontal_separation'] >= 2.0
    assert plan.info['from'] == 'circle:z=1.5' and plan.info['assign'] == 'hungarian'
    assert plan.duration >= plan.info['nominal_duration']
    document = json.loads(out.read_text())
    entry = document['trajectories'][3]
    spline = BSpline(np.array(entry['knots']), np.array(entry['control_points']), 3)
    np.testing.assert_allclose(spline(plan.duration), document['nominal'][3]['points'][-1],
                               atol=1e-9)
    goals_z = np.array([n.points[-1][2] for n in plan.nominal])
    assert np.ptp(goals_z) > 1.0                                       # really tilted
    checked = subprocess.run(['formation', 'check', str(out)], capture_output=True, text=True,
                             timeout=120)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    assert checked.stdout.strip().splitlines()[-1] == 'SAFE'


def test_plan_from_named_files_labelled(tmp_path, capsys):
    starts = _csv(tmp_path, 's.csv', 'x,y,z\nbob,2,4,2\nann,5,4,2\n')
    goals = _csv(tmp_path, 'g.csv', 'ann,2,12,2\nbob,5,12,2\n')      # they cross
    out = tmp_path / 'plan.json'
    code = cli.main(['plan', '--starts', starts, '--goals', goals, '--assign', 'labelled',
                     '--out', str(out)])
    assert code == 0, capsys.readouterr().err
    plan = read_plan(out)
    assert plan.drones == ['bob', 'ann']
    np.testing.assert_allclose(plan.trajectories[1](plan.duration), [2, 12, 2], atol=1e-9)
    assert plan.check['safe']
    assert cli.main(['check', str(out)]) == 0


def test_plan_refusals_from_the_planner(tmp_path, capsys):
    starts = _csv(tmp_path, 's.csv', '2,4,2\n3,4,2\n')                 # 1 m apart, 1.5 needed
    goals = _csv(tmp_path, 'g.csv', '2,12,2\n5,12,2\n')
    out = tmp_path / 'plan.json'
    code = cli.main(['plan', '--starts', starts, '--goals', goals, '--out', str(out)])
    err = capsys.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1 and 'planner:' in err, err
    assert not out.exists()


def test_plan_keeps_a_swap_along_the_wall_inside_the_room(tmp_path, capsys):
    """Head-on swap 5 cm from the wall (radius 0.75): the planner must get the room, or it
    sidesteps through the wall and the smoother refuses the nominal paths."""
    starts = _csv(tmp_path, 's.csv', '0.8,4,2\n0.8,12,2\n')
    goals = _csv(tmp_path, 'g.csv', '0.8,12,2\n0.8,4,2\n')
    out = tmp_path / 'plan.json'
    code = cli.main(['plan', '--starts', starts, '--goals', goals, '--assign', 'labelled',
                     '--out', str(out)])
    assert code == 0, capsys.readouterr().err
    plan = read_plan(out)
    assert plan.check['safe'] and plan.check['room_ok'] is True
    assert plan.check['min_horizontal_separation'] >= 1.5
    for curve in plan.trajectories:                    # every instant, not only the samples
        t = np.linspace(curve.start, curve.end, 2001)
        assert np.all(Room().fits(curve(t), 0.75))
    np.testing.assert_allclose(plan.trajectories[0](plan.duration), [0.8, 12, 2], atol=1e-9)
    assert cli.main(['check', str(out)]) == 0


def _document(path):
    return json.loads(path.read_text())


def _write(tmp_path, name, document):
    path = tmp_path / name
    path.write_text(json.dumps(document))
    return str(path)


def test_check_uses_the_default_room_when_the_file_has_none(good_plan, tmp_path, capsys):
    """The DESIGN.md example has no "room": the default room is checked, and said so."""
    document = _document(good_plan)
    del document['room']
    for entry in document['trajectories']:          # 1 m toward the x = 0 wall: a is out
        entry['control_points'] = [[x - 1.0, y, z] for x, y, z in entry['control_points']]
    for entry in document['nominal']:
        entry['points'] = [[x - 1.0, y, z] for x, y, z in entry['points']]
    path = _write(tmp_path, 'noroom.json', document)
    assert cli.main(['check', path]) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[1] == 'room: x 0..7, y 0..16, z 0..6 m (default, the plan file has none)'
    assert lines[-1].startswith('UNSAFE: a leaves the room')
    assert cli.main(['check', '--room=-1,7,0,16,0,6', path]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[1] == 'room: x -1..7, y 0..16, z 0..6 m (--room)' and lines[-1] == 'SAFE'
    assert cli.main(['check', '--json', path]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report['room'] == [0, 7, 0, 16, 0, 6] and report['room_ok'] is False
    assert cli.main(['check', str(good_plan)]) == 0
    assert '(the plan file)' in capsys.readouterr().out.splitlines()[1]


@pytest.mark.parametrize(('edit', 'message'), [
    (lambda nominal: nominal[:2], r'nominal lists 2 drones, trajectories 3 \(no nominal path '
                                  r'for c\)'),
    (lambda nominal: [dict(nominal[0], drone='z'), *nominal[1:]],
     r'\(no trajectory for z; no nominal path for a\)'),
    (lambda nominal: [*nominal, nominal[0]], r'nominal lists 4 drones, trajectories 3 \(a '
                                             r'name appears twice\)'),
])
def test_check_refuses_nominal_paths_that_do_not_match(good_plan, tmp_path, capsys, edit,
                                                       message):
    document = _document(good_plan)
    document['nominal'] = edit(document['nominal'])
    code = cli.main(['check', _write(tmp_path, 'mismatch.json', document)])
    captured = capsys.readouterr()
    assert code == 1 and captured.out == ''
    assert len(captured.err.strip().splitlines()) == 1
    assert re.search(message, captured.err) and 'starts and goals' in captured.err, captured.err


def test_check_requires_hover_ends_unless_told_not_to(good_plan, tmp_path, capsys):
    """Constant-velocity lanes (no hover at the ends) are unsafe to fly from a hover."""
    document = _document(good_plan)
    duration = document['duration']
    knots = [0.0] * 4 + list(np.linspace(0, duration, 11)[1:-1]) + [duration] * 4
    greville = np.convolve(knots[1:-1], np.ones(3) / 3, mode='valid')
    for entry, path in zip(document['trajectories'], document['nominal']):
        start, goal = np.array(path['points'][0]), np.array(path['points'][-1])
        entry.update(degree=3, knots=knots, control_points=(
            start + (greville / duration)[:, None] * (goal - start)).tolist())
    path = _write(tmp_path, 'cruise.json', document)
    assert cli.main(['check', path]) == 1
    assert capsys.readouterr().out.strip().splitlines()[-1] == \
        'UNSAFE: a does not start and end hovering'
    assert cli.main(['check', '--no-require-hover', path]) == 0
    out = capsys.readouterr().out
    assert 'hover at both ends' in out and '(not required)' in out
    assert out.strip().splitlines()[-1] == 'SAFE'


@pytest.mark.parametrize(('starts', 'goals', 'room'), [
    # a column of three (2 h + 0.2 m apart) fanning out to a line at one height
    ('3.5,8,1.2\n3.5,8,3.4\n3.5,8,5.6\n', '3.5,5,2.5\n3.5,8,2.5\n3.5,11,2.5\n',
     '0,7,0,16,0,7'),
    # two drones stacked one above the other swap heights
    ('3.5,8,1.5\n3.5,8,4.0\n', '3.5,8,4.0\n3.5,8,1.5\n', '0,7,0,16,0,6'),
], ids=['column-to-line', 'stacked-swap'])
def test_plan_flies_the_downwash_cases(tmp_path, capsys, starts, goals, room):
    """Issue 12: the stacked cases plan, and no drone climbs into a neighbour's downwash."""
    from orca_planner.checks import stacked_closing
    out = tmp_path / 'plan.json'
    code = cli.main(['plan', '--starts', _csv(tmp_path, 's.csv', starts),
                     '--goals', _csv(tmp_path, 'g.csv', goals), '--assign', 'labelled',
                     '--room', room, '--out', str(out)])
    assert code == 0, capsys.readouterr().err
    plan = read_plan(out)
    assert plan.check['safe']
    points = np.stack([path.points for path in plan.nominal], axis=1)
    assert stacked_closing(points, 0.75, 1.0) == []
    for i, line in enumerate(goals.split()):
        np.testing.assert_allclose(plan.trajectories[i](plan.duration),
                                   [float(v) for v in line.split(',')], atol=1e-9)
    assert cli.main(['check', str(out)]) == 0
