"""What an operator types: formation switch / patterns / status, the run scripts, bad configs.

The ``formation`` command runs as a real separate process (the ``.venv/bin/formation``
launcher); the nodes it talks to run in the test's executor, spun while it waits.
"""

import os
import subprocess

from formation_core import topics
from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.conversions import curve_to_msg, seconds_stamp
from formation_msgs.msg import TrackingStatus, TrajectorySet, VehicleState
from formation_testing.harness import latched_qos
from geometry_msgs.msg import PoseStamped
from ground_station.launch import node_parameters, prepare, sim_port
import numpy as np
from pattern_server.pattern_server_node import PatternServer
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
import yaml

NAMES = ['drone_0', 'drone_1', 'drone_2']
HOVER = np.array([[1.0, 6.0, 2.0], [3.5, 6.0, 2.0], [6.0, 6.0, 2.0]])
ROOT = os.environ.get('FORMATION_ROOT', '.')


def _formation(ros, *args, timeout=60.0):
    """Run ``formation ARGS`` while spinning the test's nodes; return (code, out, err)."""
    process = subprocess.Popen(['formation', *args], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    ros.wait_for(lambda: process.poll() is not None, timeout, f'formation {" ".join(args)}')
    out, err = process.communicate()
    return process.returncode, out, err


def _server(ros):
    node = ros.add(PatternServer(context=ros.context, parameter_overrides=[
        Parameter('drones', value=NAMES), Parameter('radius', value=0.9),
        Parameter('wait_for_trajectories', value=False),
        Parameter('require_health', value=False)]))
    poses = {name: ros.publisher(PoseStamped, topics.uwb_pose(name), qos_profile_sensor_data)
             for name in NAMES}
    return node, poses


def _send_poses(ros, poses, names=NAMES):
    for name, publisher in poses.items():
        if name not in names:
            continue
        msg = PoseStamped()
        msg.header.frame_id = topics.WORLD_FRAME
        msg.header.stamp = ros.helper.get_clock().now().to_msg()
        p = HOVER[NAMES.index(name)]
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
        publisher.publish(msg)


def _keep_posing(ros, poses, names=NAMES):
    return ros.helper.create_timer(0.05, lambda: _send_poses(ros, poses, names))


def test_switch_accepted_and_patterns_listed(ros):
    _, poses = _server(ros)
    _keep_posing(ros, poses)
    ros.spin_for(1.0)
    code, out, err = _formation(ros, 'switch', 'circle', '--timeout', '30')
    assert code == 0, err
    assert 'switch 1 to circle accepted' in out
    code, out, err = _formation(ros, 'patterns')
    assert code == 0, err
    assert 'heart' in out and 'rotation' in out and 'dynamic' in out


def test_switch_while_another_is_flying_is_refused_with_the_reason(ros):
    _, poses = _server(ros)
    _keep_posing(ros, poses)
    flying = TrajectorySet(switch_id=4, pattern='heart', duration=60.0)
    flying.header.frame_id = topics.WORLD_FRAME
    flying.header.stamp = seconds_stamp(ros.helper.get_clock().now().nanoseconds * 1e-9)
    flying.check.safe = True
    for name, p in zip(NAMES, HOVER):
        flying.trajectories.append(curve_to_msg(
            name, BSplineCurve(clamped_uniform_knots(1, 60.0), np.tile(p, (4, 1)))))
    ros.publisher(TrajectorySet, topics.TRAJECTORIES, latched_qos()).publish(flying)
    ros.spin_for(1.0)
    code, out, err = _formation(ros, 'switch', 'circle', '--timeout', '30')
    assert code == 1
    assert err.startswith('formation switch: error: refused:') and 'heart' in err
    assert len(err.strip().splitlines()) == 1


def test_switch_refused_for_a_drone_that_dropped_out(ros):
    node, poses = _server(ros)
    node.set_parameters([Parameter('pose_timeout', value=0.5)])
    _send_poses(ros, poses)
    ros.spin_for(1.0)
    _keep_posing(ros, poses, NAMES[:2])        # drone_2 goes silent
    ros.spin_for(1.0)
    code, _, err = _formation(ros, 'switch', 'circle', '--timeout', '30')
    assert code == 1
    assert 'drone_2' in err and 'dropped out' in err


def test_switch_without_a_pattern_server_says_so(ros):
    code, _, err = _formation(ros, 'switch', 'circle', '--timeout', '2')
    assert code == 1 and 'is pattern_server running?' in err


@pytest.mark.parametrize(('args', 'message'), [
    (['switch', 'circle', '--center', '1,2'], '--center: expected 3'),
    (['switch', 'polygon', '--polygon', '0,0;1,0'], 'at least 3 vertices'),
    (['switch', 'circle', '--yaw', 'nan'], 'finite'),
])
def test_switch_bad_options_are_one_line(ros, args, message):
    code, _, err = _formation(ros, *args)
    assert code == 1 and message in err and len(err.strip().splitlines()) == 1


def test_status_shows_link_tracking_and_pattern(ros):
    states = {n: ros.publisher(VehicleState, topics.mavlink_state(n), 10) for n in NAMES}
    tracking = {n: ros.publisher(TrackingStatus, topics.tracking(n), qos_profile_sensor_data)
                for n in NAMES}

    def publish():
        for i, name in enumerate(NAMES):
            states[name].publish(VehicleState(drone=name, connected=i != 2, armed=True,
                                              mode='GUIDED',
                                              landed_state=VehicleState.LANDED_STATE_IN_AIR))
            tracking[name].publish(TrackingStatus(drone=name, state=TrackingStatus.STATE_HOLD,
                                                  position_error_norm=0.05 * (i + 1),
                                                  s_dot=1.0, acting=True))

    ros.helper.create_timer(0.1, publish)
    current = TrajectorySet(switch_id=99, pattern='octagon', duration=5.0)
    current.check.min_horizontal_separation = 1.9
    ros.publisher(TrajectorySet, topics.TRAJECTORIES, latched_qos()).publish(current)
    code, out, err = _formation(ros, 'status', '--wait', '15')
    assert code == 0, err
    rows = {line.split()[0]: line.split() for line in out.splitlines()
            if line.split()[0] in NAMES}          # not the problem lines ('drone_2: ...')
    assert set(rows) == set(NAMES)
    # ... link armed mode landed tracking error s_dot: the last seven columns
    assert rows['drone_0'][-7:-3] == ['up', 'yes', 'GUIDED', 'air']
    assert rows['drone_2'][-7] == 'LOST' and 'drone_2: link lost' in out
    assert rows['drone_1'][-2:] == ['0.100', '1.00']
    assert 'pattern: octagon (switch 99, done; planned minimum separation 1.90 m)' in out


def _config(tmp_path, data):
    path = tmp_path / 'team.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


GOOD = {'drones': [{'name': 'drone_0', 'mavlink_url': 'udpout:127.0.0.1:14610',
                    'home': [1.0, 6.0, 0.0]}],
        'vehicle': {'radius': 0.75, 'safety_margin': 0.15},
        'parameters': {'rpt_controller': {'k_s': 50.0}}}


def test_launch_turns_the_team_config_into_node_parameters(tmp_path):
    from formation_core.team import load_team
    team = load_team(_config(tmp_path, GOOD))
    assert node_parameters('orca_planner', team)['radius'] == pytest.approx(0.9)
    # the markers draw the vehicles as they are: their own radius, not the planning one
    assert node_parameters('markers', team)['radius'] == pytest.approx(0.75)
    assert node_parameters('markers', team)['room'] == [0.0, 7.0, 0.0, 16.0, 0.0, 6.0]
    assert node_parameters('flight_sim', team)['ports'] == [14610]
    assert node_parameters('flight_sim', team)['homes'] == [1.0, 6.0, 0.0]
    expected = {'drone': 'drone_0', 'k_s': 50.0}
    assert node_parameters('rpt_controller', team, 'drone_0') == expected
    assert sim_port('udpin:127.0.0.1:14555') == 14555
    command = prepare('rpt_controller', _config(tmp_path, GOOD), drone='drone_0',
                      parameters_dir=str(tmp_path / 'params'))
    assert command[-4:-2] == ['--params-file', str(tmp_path / 'params' /
                                                   'rpt_controller_drone_0.yaml')]
    assert '-p' in command and 'drone:=drone_0' in command
    written = yaml.safe_load((tmp_path / 'params' / 'rpt_controller_drone_0.yaml').read_text())
    assert written == {'/**': {'ros__parameters': {'drone': 'drone_0', 'k_s': 50.0}}}


@pytest.mark.parametrize(('script', 'extra'), [
    ('pattern_server', []), ('orca_planner', []), ('spline_smoother', []),
    ('mavlink_bridge', []), ('flight_sim', []), ('markers', []), ('rpt_controller', ['drone_0']),
    ('recorder', ['bag'])])
def test_every_run_script_starts_its_node(tmp_path, script, extra):
    result = subprocess.run([os.path.join(ROOT, 'scripts', script), _config(tmp_path, GOOD),
                             *extra, '--params-dir', str(tmp_path), '--dry-run'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    executable = result.stdout.split()[0]
    assert executable.endswith(('/' + script, 'ros2')) or 'lib/' in executable
    assert os.access(executable, os.X_OK) or executable == 'ros2'


@pytest.mark.parametrize(('data', 'message'), [
    ({'drones': [{'name': 'drone_0'}]}, "drones[0]: missing field 'mavlink_url'"),
    ({'vehicle': {}}, "missing field 'drones'"),
    ({'drones': [{'name': 'drone_0', 'mavlink_url': 'udpout:127.0.0.1:14611'}]},
     'the simulator needs drones[].home'),
])
def test_a_config_with_a_missing_field_is_named(tmp_path, data, message):
    config = _config(tmp_path, data)
    result = subprocess.run([os.path.join(ROOT, 'scripts', 'flight_sim'), config, '--dry-run'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1
    show = subprocess.run(['formation', 'show', '--config', config, '--runs-dir',
                           str(tmp_path / 'runs')], capture_output=True, text=True, timeout=60)
    assert show.returncode == 1 and len(show.stderr.strip().splitlines()) == 1
    assert not (tmp_path / 'runs').exists()
