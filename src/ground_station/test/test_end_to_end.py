"""The whole pipeline flies a switch: in one process, and as separate node processes.

Both fly a small simulated team (three drones, to keep the two shared cores of CI for the
rest of the suite) through takeoff and one ``SwitchFormation`` to a circle, and judge the
flight from the simulator's ground truth: every drone reaches its goal, no pair ever breaks
the cylinder rule with the vehicle's own radius, the references stay within the team's
``Limits`` and the setpoints within the controllers' command limits.

Which limits bind what: the team's ``formation_core.model.Limits`` (1 m/s and 1 m/s^2
horizontal, 0.5 m/s and 0.5 m/s^2 vertical) bound the planned trajectories, the references.
The acceleration setpoints are bound by ``rpt_controller.rpt.CommandLimits`` (2 m/s^2
horizontal, 1 m/s^2 vertical): the reference's acceleration plus feedback, which may exceed
the planning limits to reject 0.1 m UWB noise and disturbances, never the command limits.
A Ctrl-C on ``formation show`` stops every node process it started.
"""

import math
import os
from pathlib import Path
import signal
import sys
import time

from flight_sim.flight_sim_node import FlightSim
from formation_core import topics
from formation_core.conversions import curve_from_msg, points_array, stamp_seconds
from formation_core.model import Limits, Room
from formation_core.separation import conflict_mask
from formation_msgs.msg import FormationGoals, TrajectorySet, VehicleState
from formation_msgs.srv import SwitchFormation, Takeoff
from formation_testing.harness import latched_qos
from formation_testing.isolation import free_udp_ports
from geometry_msgs.msg import AccelStamped
from ground_station.flight import DroneFlight, Flight, Series
from ground_station.report import grid_positions
from mavlink_bridge.bridge_node import MavlinkBridge
from nav_msgs.msg import Odometry
import numpy as np
from orca_planner.orca_planner_node import OrcaPlannerNode
from pattern_server.pattern_server_node import PatternServer
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rpt_controller.rpt import CommandLimits
from rpt_controller.rpt_controller_node import RptController
from spline_smoother.checks import curve_extremes
from spline_smoother.smoother_node import SplineSmoother
from std_srvs.srv import SetBool, Trigger
import yaml

NAMES = ['drone_0', 'drone_1', 'drone_2']
# 1.25 m from the side walls: a hovering drone wanders ~0.15 m on noisy UWB, and a switch
# must start at least the planning radius (0.9 m) from a wall
HOMES = [[1.25, 6.0, 0.0], [3.5, 6.0, 0.0], [5.75, 6.0, 0.0]]
RADIUS, MARGIN, HALF_HEIGHT = 0.75, 0.15, 1.0
ALTITUDE = 2.0
#: How close to its goal a drone must end up, m (UWB noise 0.1 m, tracking error).
GOAL_TOLERANCE = 0.35


def _params(**values):
    return [Parameter(name, value=value) for name, value in values.items()]


def _pipeline(ros):
    """Every node of Fig. 1 and the simulated team, on the harness's one executor."""
    ports = free_udp_ports(len(NAMES))
    plan_radius = RADIUS + MARGIN
    nodes = [
        FlightSim(context=ros.context, parameter_overrides=_params(
            drones=NAMES, ports=ports, homes=[v for h in HOMES for v in h])),
        MavlinkBridge(context=ros.context, parameter_overrides=_params(
            drones=NAMES, urls=[f'udpout:127.0.0.1:{p}' for p in ports])),
        # no supervisor here: one executor stalls every node while the planner and the
        # smoother work (the autopilots coast on their last setpoint meanwhile), and the
        # supervisor's plan gate rightly refuses a plan the drones drifted away from; the
        # supervisor is covered by the run-script test below and the fault tests
        PatternServer(context=ros.context, parameter_overrides=_params(
            drones=NAMES, radius=plan_radius, half_height=HALF_HEIGHT, require_health=False)),
        OrcaPlannerNode(context=ros.context, parameter_overrides=_params(
            radius=plan_radius, half_height=HALF_HEIGHT)),
        SplineSmoother(context=ros.context),
    ]
    nodes += [RptController(drone=name, context=ros.context,
                            parameter_overrides=_params(drone=name, pose_timeout=0.5))
              for name in NAMES]
    for node in nodes:
        ros.add(node)


def _take_off(ros, states):
    ros.wait_for(lambda: all(n in states and states[n].connected for n in NAMES), 60.0,
                 'every vehicle connected')
    for name in NAMES:
        for srv_type, service, request in (
                (Trigger, topics.mode_service(name), Trigger.Request()),
                (SetBool, topics.arm_service(name), SetBool.Request(data=True)),
                (Takeoff, topics.takeoff_service(name), Takeoff.Request(altitude=ALTITUDE))):
            response = ros.call(srv_type, service, request, timeout=30.0)
            assert response.success, f'{service}: {response.message}'
    ros.wait_for(lambda: all(states[n].landed_state == VehicleState.LANDED_STATE_IN_AIR
                             and states[n].accepting_setpoints for n in NAMES), 90.0,
                 'every drone in the air and accepting setpoints')


@pytest.mark.timeout(300)
def test_one_switch_with_every_node_in_one_process(ros):
    _pipeline(ros)
    states = {}
    for name in NAMES:
        ros.helper.create_subscription(VehicleState, topics.mavlink_state(name),
                                       lambda m, d=name: states.__setitem__(d, m), 10)
    truth = {name: [] for name in NAMES}
    setpoints = {name: [] for name in NAMES}
    for name in NAMES:
        ros.helper.create_subscription(Odometry, topics.ground_truth(name),
                                       truth[name].append, qos_profile_sensor_data)
        ros.helper.create_subscription(AccelStamped, topics.setpoint_accel(name),
                                       setpoints[name].append, qos_profile_sensor_data)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    trajectories = ros.collect(TrajectorySet, topics.TRAJECTORIES, latched_qos())
    _take_off(ros, states)
    ros.spin_for(2.0)     # hover: the controllers latch their hold points

    response = ros.call(SwitchFormation, topics.SWITCH,
                        SwitchFormation.Request(pattern='circle'), timeout=120.0)
    assert response.accepted, response.message
    ros.wait_for(lambda: trajectories, 10.0, 'the trajectory set')
    flown = trajectories[-1]
    assert flown.switch_id == response.switch_id and flown.check.safe
    start = flown.header.stamp.sec + 1e-9 * flown.header.stamp.nanosec
    clock = ros.helper.get_clock()
    ros.wait_for(lambda: clock.now().nanoseconds * 1e-9 > start + flown.duration + 2.0,
                 flown.duration + 60.0, 'the end of the switch')

    # every drone at its goal
    goal = points_array(goals[-1].goals)
    final = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                       m.pose.pose.position.z] for m in (truth[n][-1] for n in NAMES)])
    np.testing.assert_array_less(np.linalg.norm(final - goal, axis=1), GOAL_TOLERANCE)
    # the cylinder rule on ground truth (the vehicle's own radius), the drones aligned by their
    # stamps on one 50 Hz grid (a dropped best-effort sample must not shift one drone's series)
    grid, positions = grid_positions(_truth_flight(truth), NAMES)
    assert len(grid) > 50 * (flown.duration + 2.0)
    airborne = np.all(positions[:, :, 2] > 0.5, axis=1)
    assert np.sum(airborne) > 50 * flown.duration
    conflict, _, _ = conflict_mask(positions[airborne], RADIUS, HALF_HEIGHT)
    assert not conflict.any(), 'a pair broke the cylinder rule in flight'
    assert np.all(Room().fits(positions[airborne], RADIUS))
    # the references (the flown trajectories) within the team's limits, over continuous time
    team = Limits()
    for trajectory in flown.trajectories:
        peak = curve_extremes(curve_from_msg(trajectory))
        for key, limit in (('speed_h', team.v_h), ('speed_v', team.v_v),
                           ('accel_h', team.a_h), ('accel_v', team.a_v)):
            assert peak[key] <= limit * (1 + 1e-3), (trajectory.drone, key, peak[key])
    # setpoints within the controllers' command limits (above the team's, see the docstring)
    limits = CommandLimits()
    for name in NAMES:
        a = np.array([[m.accel.linear.x, m.accel.linear.y, m.accel.linear.z]
                      for m in setpoints[name]])
        assert len(a) > 100 and np.all(np.isfinite(a))
        assert np.max(np.hypot(a[:, 0], a[:, 1])) <= limits.accel_h + 1e-9
        assert np.max(np.abs(a[:, 2])) <= limits.accel_v + 1e-9


def _truth_flight(truth):
    """The ground truth messages as the report's Flight: times are the header stamps."""
    drones = {}
    for name, messages in truth.items():
        position = Series.build(
            [stamp_seconds(m.header.stamp) for m in messages],
            [(m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z)
             for m in messages], 3)
        drones[name] = DroneFlight(name, 'ground truth', position)
    return Flight('', 0, 0.0, True, [], {}, drones=drones)


def _team_config(path, names=NAMES):
    ports = free_udp_ports(len(names))
    path.write_text(yaml.safe_dump({
        'drones': [{'name': n, 'mavlink_url': f'udpout:127.0.0.1:{p}', 'home': h}
                   for n, p, h in zip(names, ports, HOMES)],
        'vehicle': {'radius': RADIUS, 'half_height': HALF_HEIGHT, 'safety_margin': MARGIN},
        'parameters': {'rpt_controller': {'pose_timeout': 0.5}},
    }))
    return path


@pytest.mark.timeout(420)
def test_the_same_switch_with_node_processes_started_by_the_run_scripts(tmp_path):
    from ground_station.bag import open_bag
    from ground_station.flight import load_flight
    from ground_station.show import Show
    lines = []
    show = Show(_team_config(tmp_path / 'team.yaml'), tmp_path / 'runs', ALTITUDE, ['circle'],
                say=lines.append)
    result = show.run()
    log = '\n'.join(lines)
    assert not result.error, f'{result.error}\n{log}'
    assert [(s.pattern, s.accepted, s.flown) for s in result.steps] == [('circle', True, True)]
    # every process was started through its run script, $FORMATION_ROOT/scripts/<node>, and
    # is gone now
    scripts = Path(os.environ['FORMATION_ROOT']).resolve() / 'scripts'
    assert len(show.named) == 8 + len(NAMES)      # with the markers node
    for label, process in show.named.items():
        command = Path(process.args[0])
        assert command.parent.resolve() == scripts and label.startswith(command.name), \
            (label, process.args)
        assert f'show: started {label} (pid {process.pid}) with {command}' in log
    assert f'{len(show.named)} of them with their scripts/ run script' in log
    assert all(p.poll() is not None for p in show.named.values())
    assert (result.run_dir / 'flight.mcap').exists()
    report = result.report
    assert 'cylinder-rule conflicts: none' in report and 'constraint violations: none' in report
    # from the recorded ground truth: every drone reached its goal
    bag = open_bag(result.bag)
    try:
        flight = load_flight(bag)
        goals_topic = bag.topics[topics.GOALS]
        goals = [bag.typestore.deserialize_cdr(data, goals_topic.msgtype)
                 for _, _, data in bag.messages([topics.GOALS])]
    finally:
        bag.close()
    goal = np.array([[p.x, p.y, p.z] for p in goals[-1].goals])
    names = list(goals[-1].drone_names)
    end = flight.trajectories[-1].start + flight.trajectories[-1].duration
    for name, target in zip(names, goal):
        series = flight.drones[name].position
        at_end = np.array([np.interp(end + 1.0, series.t, series.values[:, k])
                           for k in range(3)])
        assert math.dist(at_end, target) < GOAL_TOLERANCE, name


# Ctrl-C ---------------------------------------------------------------------------------
def _processes():
    """pid -> (parent pid, start time, state) of every process, from /proc (what ps reads)."""
    table = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                with open(f'/proc/{entry}/stat') as stream:
                    fields = stream.read().rsplit(')', 1)[1].split()
            except OSError:
                continue    # gone meanwhile
            table[int(entry)] = (int(fields[1]), fields[19], fields[0])
    return table


def _descendants(pid):
    """The processes below ``pid``, as pid -> start time (a pid may be reused later)."""
    table = _processes()
    found, todo = {}, [pid]
    while todo:
        parent = todo.pop()
        for child, (ppid, start, _) in table.items():
            if ppid == parent and child not in found:
                found[child] = start
                todo.append(child)
    return found


def _cmdline(pid):
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as stream:
            return stream.read().replace(b'\0', b' ').decode(errors='replace')
    except OSError:
        return ''


@pytest.mark.timeout(150)
def test_ctrl_c_stops_every_process_of_the_show(tmp_path):
    from formation_testing.processes import ProcessGroup
    from ground_station.bag import open_bag
    names = NAMES[:2]
    config = _team_config(tmp_path / 'team.yaml', names)
    log = tmp_path / 'show.log'
    group = ProcessGroup()
    show = group.start([sys.executable, '-m', 'ground_station.cli', 'show', '--config',
                        str(config), '--runs-dir', str(tmp_path / 'runs'), '--sequence',
                        'circle'], log=log)
    try:
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline and show.poll() is None \
                and 'vehicles connected' not in log.read_text():
            time.sleep(0.2)
        text = log.read_text()
        assert 'vehicles connected' in text, text
        children = _descendants(show.pid)
        started = [line for line in text.splitlines() if line.startswith('show: started ')
                   and '(pid ' in line]
        assert len(started) == 8 + len(names), text     # with the markers node
        pids = {int(line.split('(pid ')[1].split(')')[0]) for line in started}
        assert pids <= set(children), (pids, children)
        time.sleep(2.0)     # into the takeoff, and the recorder has heard every drone
        # what a terminal's Ctrl-C does: SIGINT to the foreground process group (the nodes
        # run in their own sessions and do not get it)
        os.killpg(show.pid, signal.SIGINT)
        show.wait(timeout=60.0)
    finally:
        group.stop_all()
    text = log.read_text()
    assert show.returncode == 130 and 'formation show: interrupted' in text, text
    assert 'show: every node process stopped' in text
    table = _processes()
    alive = [pid for pid, start in children.items()
             if pid in table and table[pid][1] == start and table[pid][2] != 'Z']
    assert not alive, [_cmdline(pid) for pid in alive]
    leftovers = [pid for pid in table if str(tmp_path) in _cmdline(pid)]
    assert not leftovers, [_cmdline(pid) for pid in leftovers]
    # the recorder was stopped cleanly: a complete bag with the flight so far
    bags = list((tmp_path / 'runs').glob('*/flight'))
    assert len(bags) == 1
    with open_bag(bags[0]) as bag:
        assert bag.complete and not bag.warnings, bag.warnings
        assert all(bag.topics[topics.ground_truth(n)].count > 0 for n in names), \
            {n: i.count for n, i in bag.topics.items()}


class _BrokenSession:
    """A ROS session whose close fails, as after a Ctrl-C that shut its context down."""

    def __init__(self, error):
        self.error = error

    def close(self):
        raise self.error


@pytest.mark.parametrize('error', [RuntimeError('context is not valid'), KeyboardInterrupt()])
def test_the_show_stops_its_processes_when_closing_ros_fails(tmp_path, monkeypatch, error):
    from formation_testing.processes import ProcessGroup
    from ground_station.show import Show
    lines = []
    show = Show(_team_config(tmp_path / 'team.yaml'), tmp_path / 'runs', ALTITUDE, ['circle'],
                say=lines.append)

    def start_processes():     # one real child stands for the team's nodes
        show.processes = ProcessGroup()
        show.named = {'sleeper': show.processes.start(
            [sys.executable, '-c', 'import time; time.sleep(120)'])}

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(show, 'start_processes', start_processes)
    monkeypatch.setattr(show, 'connect',
                        lambda: setattr(show, 'ros', _BrokenSession(error)))
    monkeypatch.setattr(show, 'take_off', interrupted)
    with pytest.raises(KeyboardInterrupt):
        show.run()
    assert show.named['sleeper'].poll() is not None
    assert 'show: every node process stopped' in lines


def test_the_show_says_which_processes_did_not_start_through_their_run_script(
        tmp_path, monkeypatch):
    from types import SimpleNamespace
    from formation_testing.processes import ProcessGroup
    from ground_station.show import Show
    root = tmp_path / 'root'
    (root / 'scripts').mkdir(parents=True)
    real = Path(os.environ['FORMATION_ROOT']) / 'scripts'
    (root / 'scripts' / 'orca_planner').symlink_to(real / 'orca_planner')
    monkeypatch.setenv('FORMATION_ROOT', str(root))
    started = []

    def start(group, args, log=None, **kwargs):   # record, start nothing
        started.append(list(args))
        return SimpleNamespace(pid=1000 + len(started), args=args)

    monkeypatch.setattr(ProcessGroup, 'start', start)
    lines = []
    show = Show(_team_config(tmp_path / 'team.yaml'), tmp_path / 'runs', ALTITUDE, ['circle'],
                say=lines.append)
    show.start_processes()
    by_label = dict(zip(show.named, started))
    assert by_label['orca_planner'][0] == str(root / 'scripts' / 'orca_planner')
    assert f'show: started orca_planner (pid {show.named["orca_planner"].pid}) with ' \
        f'{root / "scripts" / "orca_planner"}' in lines
    fallback = by_label['pattern_server'][0]
    assert fallback.endswith('pattern_server/lib/pattern_server/pattern_server')
    assert any(line.startswith('show: started pattern_server (pid ')
               and f'no executable {root / "scripts" / "pattern_server"}: the launch layer '
               f'directly, {fallback}' in line for line in lines), lines
    assert f'{8 + len(NAMES)} node processes, 1 of them with their scripts/ run script' \
        in lines[-1]
