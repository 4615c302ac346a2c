"""``formation fly`` against "real" vehicles: flight_sim started by the test, not by the fly.

CI has no vehicles, so each test starts flight_sim itself (as an indoor ArduPilot team: no
GPS, it needs the forwarded UWB poses and the EKF origin to become ready) from the same team
config, separately from the ``formation fly`` process, which starts every ground-station node
but no simulator. One flight passes the pre-flight check and flies takeoff, one switch and
landing; one is refused (a drone with a low battery and one that is not connected) with one
line naming both, exit status 1 and nothing armed.
"""

from pathlib import Path
import subprocess
import time

from formation_core import topics
from formation_testing.isolation import free_udp_ports
from formation_testing.processes import ProcessGroup
from formation_core.team import load_team, parse_team
from ground_station.launch import node_parameters, prepare, uwb_remaps
import pytest
import yaml

HOMES = [[2.0, 6.0, 0.0], [4.5, 6.0, 0.0]]
NAMES = ['drone_0', 'drone_1']


def _config(path, ports, count=2):
    path.write_text(yaml.safe_dump({
        'real': True,
        'origin': {'lat': 48.137, 'lon': 11.575, 'alt': 520.0},
        'drones': [{'name': NAMES[i], 'mavlink_url': f'udpout:127.0.0.1:{ports[i]}',
                    'sysid': i + 1, 'home': HOMES[i]} for i in range(count)],
        'vehicle': {'radius': 0.75, 'half_height': 1.0, 'safety_margin': 0.15},
        'room': {'x': [0.0, 7.0], 'y': [0.0, 16.0], 'z': [0.0, 6.0]},
        'parameters': {'rpt_controller': {'pose_timeout': 0.5}},
    }))
    return path


def _stand_in(group, config, tmp_path, count, *ros_args):
    """flight_sim for the config's drones, as GPS-less indoor vehicles."""
    flags = ','.join(['true'] * count)
    command = prepare('flight_sim', str(config), parameters_dir=str(tmp_path / 'sim_params'),
                      ros_args=['-p', f'external_nav:=[{flags}]', *ros_args])
    return group.start(command, log=tmp_path / 'flight_sim.log')


def _fly(config, tmp_path, *options, timeout):
    return subprocess.run(
        ['formation', 'fly', '--config', str(config),
         '--runs-dir', str(tmp_path / 'runs'), *options],
        capture_output=True, text=True, timeout=timeout)


def _states(run_dir):
    """Every VehicleState the fly's recorder wrote: (drone, armed) pairs."""
    from ground_station.bag import open_bag
    bag = open_bag(run_dir / 'flight')
    try:
        wanted = [topics.mavlink_state(name) for name in NAMES if
                  topics.mavlink_state(name) in bag.topics]
        return [(m.drone, m.armed) for m in (
            bag.typestore.deserialize_cdr(data, bag.topics[topic].msgtype)
            for topic, _, data in bag.messages(wanted))]
    finally:
        bag.close()


def test_launch_gives_the_bridge_the_real_teams_origin_sources_and_uwb_topics(tmp_path):
    team = load_team(_config(tmp_path / 'real.yaml', [14700, 14701]))
    bridge = node_parameters('mavlink_bridge', team)
    assert bridge['urls'] == ['udpout:127.0.0.1:14700', 'udpout:127.0.0.1:14701']
    assert bridge['sysids'] == [1, 2]
    assert bridge['origin'] == [48.137, 11.575, 520.0]
    assert bridge['position_sources'] == ['uwb', 'uwb']
    assert bridge['position_topics'] == ['/drone_0/uwb/pose', '/drone_1/uwb/pose']
    # a simulated team (own positions, no origin) leaves the bridge's defaults alone
    sim = parse_team({'drones': [{'name': 'a', 'mavlink_url': 'udpout:127.0.0.1:14700'}]})
    assert set(node_parameters('mavlink_bridge', sim)) == {'drones', 'urls', 'sysids'}
    # the config's parameters.mavlink_bridge still has the last word
    over = parse_team({'origin': [1.0, 2.0, 3.0], 'parameters': {
        'mavlink_bridge': {'origin': [4.0, 5.0, 6.0]}}, 'drones': [
        {'name': 'a', 'mavlink_url': 'udpout:127.0.0.1:14700'}]})
    assert node_parameters('mavlink_bridge', over)['origin'] == [4.0, 5.0, 6.0]


def test_the_example_real_team_config_loads():
    example = Path(__file__).resolve().parents[3] / 'config' / 'real_team.example.yaml'
    team = load_team(example)
    assert team.real and team.origin is not None
    assert {d.position_source for d in team.drones} == {'uwb'}
    assert len(set(node_parameters('mavlink_bridge', team)['urls'])) == len(team.drones)


def test_a_uwb_topic_of_its_own_remaps_the_nodes_that_read_the_pose():
    team = parse_team({'real': True, 'drones': [
        {'name': 'a', 'mavlink_url': 'udpout:127.0.0.1:14700', 'uwb_topic': '/lab/tag_1'},
        {'name': 'b', 'mavlink_url': 'udpout:127.0.0.1:14701'}]})
    assert uwb_remaps('rpt_controller', team, 'a') == ['-r', '/a/uwb/pose:=/lab/tag_1']
    assert uwb_remaps('rpt_controller', team, 'b') == []
    assert uwb_remaps('supervisor', team) == ['-r', '/a/uwb/pose:=/lab/tag_1']
    assert uwb_remaps('recorder', team) == ['-r', '/a/uwb/pose:=/lab/tag_1']
    assert uwb_remaps('mavlink_bridge', team) == []   # it takes position_topics
    assert node_parameters('mavlink_bridge', team)['position_topics'] == [
        '/lab/tag_1', '/b/uwb/pose']


def test_launch_gives_the_bridge_odometry_sources_and_their_topics(ros, tmp_path):
    path = tmp_path / 'odometry.yaml'
    path.write_text(yaml.safe_dump({'real': True, 'origin': [48.137, 11.575, 520.0], 'drones': [
        {'name': 'a', 'mavlink_url': 'udpout:127.0.0.1:14700', 'position_source': 'odometry'},
        {'name': 'b', 'mavlink_url': 'udpout:127.0.0.1:14701', 'position_source': 'odometry',
         'odometry_topic': '/lab/fusion/b'},
        {'name': 'c', 'mavlink_url': 'udpout:127.0.0.1:14702'},
        {'name': 'd', 'mavlink_url': 'udpout:127.0.0.1:14703', 'position_source': 'vehicle'}]}))
    team = load_team(path)
    bridge = node_parameters('mavlink_bridge', team)
    assert bridge['position_sources'] == ['odometry', 'odometry', 'uwb', 'vehicle']
    assert bridge['position_topics'] == ['/a/external_nav/odom', '/lab/fusion/b', '/c/uwb/pose',
                                         '']
    # the UWB pose stays what the controllers fly by: no remap for an odometry topic
    assert uwb_remaps('rpt_controller', team, 'b') == []
    # the bridge node takes these values and subscribes each drone's forwarded topic
    from mavlink_bridge.bridge_node import MavlinkBridge
    from rclpy.parameter import Parameter
    node = ros.add(MavlinkBridge(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in bridge.items()]))
    assert [k.position_source for k in node.links] == ['odometry', 'odometry', 'uwb', 'vehicle']
    subscribed = {}
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and len(subscribed) < 3:
        subscribed = {name: kinds for name, kinds in node.get_topic_names_and_types()
                      if name.startswith(('/a/', '/b/', '/c/', '/d/', '/lab/'))
                      and 'mavlink' not in name and 'setpoint' not in name}
        time.sleep(0.05)
    assert subscribed == {'/a/external_nav/odom': ['nav_msgs/msg/Odometry'],
                          '/lab/fusion/b': ['nav_msgs/msg/Odometry'],
                          '/c/uwb/pose': ['geometry_msgs/msg/PoseStamped']}, subscribed


def test_show_and_fly_each_refuse_the_others_team(tmp_path):
    from ground_station.show import Fly, Show, ShowError
    real = _config(tmp_path / 'real.yaml', [14700, 14701])
    with pytest.raises(ShowError, match='is a real team .real: true.: fly it with formation fly'):
        Show(real, tmp_path / 'runs')
    sim = tmp_path / 'sim.yaml'
    sim.write_text(real.read_text().replace('real: true', 'real: false'))
    with pytest.raises(ShowError, match='is not a real team'):
        Fly(sim, tmp_path / 'runs')
    for kwargs, message in (({'min_battery': 120.0}, 'min-battery'),
                            ({'min_voltage': -1.0}, 'min-voltage'),
                            ({'preflight_timeout': 0.0}, 'preflight-timeout')):
        with pytest.raises(ShowError, match=message):
            Fly(real, tmp_path / 'runs', **kwargs)
    # the CLI says it in one line, exit status 1, before anything starts
    done = subprocess.run(['formation', 'fly', '--config', str(sim)], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 1 and done.stderr.count('\n') == 1, done.stderr
    assert 'formation fly: error:' in done.stderr and 'is not a real team' in done.stderr
    assert not (tmp_path / 'runs').exists()


@pytest.mark.timeout(240)
def test_fly_passes_the_preflight_check_and_flies_takeoff_a_switch_and_landing(tmp_path):
    config = _config(tmp_path / 'real.yaml', free_udp_ports(2))
    group = ProcessGroup()
    try:
        _stand_in(group, config, tmp_path, 2)
        done = _fly(config, tmp_path, '--altitude', '1.0', '--sequence', 'circle',
                    '--preflight-timeout', '60', timeout=220)
    finally:
        group.stop_all(10.0)
    out = done.stdout
    assert done.returncode == 0, f'{done.stderr}\n{out}'
    assert 'fly: pre-flight check passed for 2 drones' in out
    assert 'fly: team airborne at 1.0 m' in out and 'fly: team landed and disarmed' in out
    assert 'fly: 1 of 1 switches flown' in out
    # the ground station started everything but a simulator
    started = [line.split()[2] for line in out.splitlines() if line.startswith('fly: started ')
               and '(pid' in line]
    assert 'flight_sim' not in started and 'mavlink_bridge' in started
    assert sorted(started) == sorted(['recorder', 'mavlink_bridge', 'supervisor', 'markers',
                                      'rpt_controller_drone_0', 'rpt_controller_drone_1',
                                      'spline_smoother', 'orca_planner', 'pattern_server'])
    # the bridge flew GPS-less vehicles: it forwarded the UWB poses and set the origin
    params = next((tmp_path / 'runs').iterdir()) / 'params' / 'mavlink_bridge.yaml'
    bridge = yaml.safe_load(params.read_text())['/**']['ros__parameters']
    assert bridge['position_sources'] == ['uwb', 'uwb']
    assert bridge['position_topics'] == ['/drone_0/uwb/pose', '/drone_1/uwb/pose']
    assert bridge['origin'] == [48.137, 11.575, 520.0]
    assert 'cylinder-rule conflicts: none' in out


@pytest.mark.timeout(120)
def test_fly_refuses_a_low_battery_and_a_missing_drone_in_one_line_and_arms_nothing(tmp_path):
    ports = free_udp_ports(2)
    config = _config(tmp_path / 'real.yaml', ports)
    # the stand-in flies drone_0 only, its battery at 20 %; drone_1 never answers
    group = ProcessGroup()
    try:
        _stand_in(group, _config(tmp_path / 'sim.yaml', ports, count=1), tmp_path, 1,
                  '-p', 'battery_start:=20.0')
        done = _fly(config, tmp_path, '--min-battery', '40', '--preflight-timeout', '8',
                    timeout=100)
    finally:
        group.stop_all(10.0)
    assert done.returncode == 1, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith('formation fly: error: pre-flight check failed: drone_0: '
                               'battery 20 % < 40 % (--min-battery); drone_1: not connected ('), \
        done.stderr
    assert 'fly: team airborne' not in done.stdout
    # while it waited, it said for what
    assert 'fly: pre-flight: waiting for drone_0: ' in done.stdout
    assert 'fly: every node process stopped' in done.stdout
    # nothing was armed: every vehicle state the fly recorded says disarmed
    run_dir = next((tmp_path / 'runs').iterdir())
    states = _states(run_dir)
    assert any(drone == 'drone_0' for drone, _ in states), states
    assert not any(armed for _, armed in states)
