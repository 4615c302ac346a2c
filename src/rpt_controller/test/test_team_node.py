"""The team_controller node: real DDS on an in-process executor, the same numbers as N
rpt_controller nodes, the launch mapping, and the installed executable."""

import importlib.util
import os
import subprocess

import numpy as np
import pytest
import yaml
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message

from formation_core import ros as formation_ros, topics
from formation_core.team import load_team
from formation_core.conversions import seconds_stamp
from formation_msgs.msg import TeamHold, TrackingStatus, TrajectorySet, VehicleState
from formation_testing.processes import executable
from geometry_msgs.msg import AccelStamped, Point, PoseStamped

from rpt_controller.rpt_controller_node import RptController
from rpt_controller.team_controller_node import TeamController

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))


def _per_drone_tests():
    # the per-drone node's test helpers (simulated drone, trajectory sets), one implementation
    # (pytest imports test modules by path: --import-mode=importlib)
    path = os.path.join(os.path.dirname(__file__), 'test_node.py')
    spec = importlib.util.spec_from_file_location('rpt_controller_test_node', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_helpers = _per_drone_tests()
LATCHED, SENSOR, STATE_QOS = _helpers.LATCHED, _helpers.SENSOR, _helpers.STATE_QOS
SimulatedDrone, line_set, now_of = _helpers.SimulatedDrone, _helpers.line_set, _helpers.now_of


def make_team(ros, drones, **overrides):
    parameters = [Parameter('drones', value=list(drones))] + [
        Parameter(name, value=value) for name, value in overrides.items()]
    return ros.add(TeamController(context=ros.context, parameter_overrides=parameters))


def stamp_of(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_flies_every_drone_with_status_at_the_lower_rate(ros):
    names = ['t0', 't1', 't2']
    team = make_team(ros, names)
    assert team.get_name() == 'team_controller'
    homes = [[1.0 + i, 1.0, 2.0] for i in range(3)]
    drones = [SimulatedDrone(ros, name, home) for name, home in zip(names, homes)]
    statuses = {name: ros.collect(TrackingStatus, topics.tracking(name), SENSOR)
                for name in names}
    setpoints = {name: ros.collect(AccelStamped, topics.setpoint_accel(name), SENSOR)
                 for name in names}
    ros.wait_for(lambda: all(s and not s[-1].stale_pose for s in statuses.values()), 20.0,
                 'a fresh pose for every drone')
    start = now_of(team) + 0.8
    plan = line_set(names[0], homes[0], [2.0, 2.0, 2.5], 3.0, start, switch_id=4, others=())
    for name, home in zip(names[1:], homes[1:]):
        other = line_set(name, home, np.add(home, [1.0, 1.0, 0.5]), 3.0, start, others=())
        plan.trajectories.append(other.trajectories[0])
    ros.publisher(TrajectorySet, topics.TRAJECTORIES, LATCHED).publish(plan)
    ros.wait_for(lambda: all(s[-1].state == TrackingStatus.STATE_FINISHED
                             for s in statuses.values()), 30.0, 'every drone finished')
    for name in names:
        counts = (len(setpoints[name]), len(statuses[name]))
        setpoints[name].clear()
        statuses[name].clear()
        assert counts[0] > counts[1], counts
    ros.spin_for(2.0)
    for name, drone, home in zip(names, drones, homes):
        np.testing.assert_allclose(drone.position, np.add(home, [1.0, 1.0, 0.5]), atol=0.15)
        # setpoints at the control rate, status at about status_rate (10 Hz) and no gaps
        # near the supervisor's controller_timeout (0.3 s)
        assert len(setpoints[name]) >= 60, len(setpoints[name])
        assert 10 <= len(statuses[name]) <= 35, len(statuses[name])
        stamps = [s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in statuses[name]]
        assert max(np.diff(stamps)) < 0.25
        assert statuses[name][-1].switch_id == 4 and statuses[name][-1].drone == name
        # the statuses count the setpoints published: those heard between two statuses
        first, last = statuses[name][0], statuses[name][-1]
        heard = sum(1 for m in setpoints[name] if stamp_of(first) < stamp_of(m) <= stamp_of(last))
        assert heard <= last.setpoints - first.setpoints <= 1.05 * heard + 2, \
            (heard, first.setpoints, last.setpoints)


def test_a_state_change_is_reported_at_once(ros):
    team = make_team(ros, ['u0'], status_rate=1.0)
    SimulatedDrone(ros, 'u0', [1.0, 1.0, 2.0], follow=False)
    statuses = ros.collect(TrackingStatus, topics.tracking('u0'), SENSOR)
    ros.wait_for(lambda: statuses and not statuses[-1].stale_pose, 20.0, 'a fresh pose')
    state = ros.publisher(VehicleState, topics.mavlink_state('u0'), STATE_QOS)
    ros.wait_for(lambda: state.get_subscription_count() > 0, 10.0, 'the state subscription')
    ros.spin_for(0.2)
    before = len(statuses)
    state.publish(VehicleState(drone='u0', accepting_setpoints=True,
                               landed_state=VehicleState.LANDED_STATE_IN_AIR))
    ros.wait_for(lambda: statuses[-1].acting, 0.5, 'the acting flag within 0.5 s at 1 Hz')
    assert len(statuses) - before <= 2
    hold = TeamHold(hold_id=7, switch_id=1, mode=TeamHold.MODE_PLAN, stop_time=1.0,
                    reason='test')
    hold.header.stamp = seconds_stamp(now_of(team))
    ros.publisher(TeamHold, topics.TEAM_HOLD, LATCHED).publish(hold)
    ros.wait_for(lambda: statuses[-1].hold_id == 7, 1.0, 'the hold confirmed at once')


def test_parameters_are_validated_and_applied(ros):
    team = make_team(ros, ['v0', 'v1'])
    results = team.set_parameters([Parameter('k_s', value=-1.0)])
    assert not results[0].successful and 'k_s' in results[0].reason
    results = team.set_parameters([Parameter('status_rate', value=0.0)])
    assert not results[0].successful and 'status_rate' in results[0].reason
    results = team.set_parameters([Parameter('drones', value=['v0'])])
    assert not results[0].successful and 'drones' in results[0].reason
    results = team.set_parameters([Parameter('k_s', value=2.0), Parameter('rate', value=25.0)])
    assert all(r.successful for r in results)
    assert all(t.config.k_s == 2.0 for t in team.team.trackers)
    assert team.timer.timer_period_ns == 40_000_000
    with pytest.raises(ValueError, match='drones'):
        TeamController(context=ros.context)
    with pytest.raises(ValueError, match='drone names'):
        make_team(ros, ['ok', '9bad'])
    with pytest.raises(formation_ros.BAD_PARAMETER_ERRORS, match='pose_timeout'):
        make_team(ros, ['w0'], pose_timeout=-1.0)
    with pytest.raises(ValueError, match='executor'):
        make_team(ros, ['w1'], executor='threads')
    results = team.set_parameters([Parameter('executor', value='events')])
    assert not results[0].successful and 'executor' in results[0].reason


def pose(t, position):
    msg = PoseStamped()
    msg.header.stamp = seconds_stamp(t)
    msg.header.frame_id = topics.WORLD_FRAME
    msg.pose.position = Point(x=float(position[0]), y=float(position[1]),
                              z=float(position[2]))
    msg.pose.orientation.w = 1.0
    return msg


@pytest.mark.parametrize('serialized', [True, False])
def test_same_setpoints_as_per_drone_nodes_on_the_same_inputs(ros, serialized):
    """Both executables' callbacks get the same messages at the same (patched) times (the
    team node's poses and setpoints serialized, or message objects)."""
    names = ['c0', 'c1', 'c2', 'c3']
    team = make_team(ros, names, serialized=serialized)
    singles = [ros.add(RptController(drone=name, context=ros.context)) for name in names]
    for node in singles + [team]:
        node.timer.cancel()                   # the test drives the ticks
    clock = {'now': 1000.0}
    captured = {'team': {n: [] for n in names}, 'single': {n: [] for n in names}}
    for node in singles + [team]:
        node.now = lambda: clock['now']
    for name, node in zip(names, singles):
        node.setpoint_publisher.publish = captured['single'][name].append
        node.tracking_publisher.publish = lambda msg: None
    for name, publisher in zip(names, team.setpoint_publishers):
        publisher.publish = captured['team'][name].append
    statuses = {'team': {n: [] for n in names}, 'single': {n: [] for n in names}}
    for name, node in zip(names, singles):
        node.tracking_publisher.publish = statuses['single'][name].append
    for name, publisher in zip(names, team.tracking_publishers):
        publisher.publish = statuses['team'][name].append
    rng = np.random.default_rng(5)
    homes = np.array([[1.0 + 2 * i, 1.0, 1.5] for i in range(4)])
    truth = homes.copy()
    plan = line_set(names[0], homes[0], homes[0] + [1.0, 2.0, 0.5], 3.0, 1000.6, switch_id=2,
                    others=())
    for name, home in zip(names[1:], homes[1:]):
        end = home + [1.0, 2.0, 0.5]
        if name == 'c3':
            home = home + [0.0, 3.0, 0.0]         # 3 m off the plan (its join is refused)
        plan.trajectories.append(line_set(name, home, end, 3.0, 1000.6,
                                          others=()).trajectories[0])
    late = line_set('c3', homes[3] + [0, 1, 0], homes[3], 2.0, 1001.0, switch_id=3, others=())
    for tick in range(250):
        t = 1000.0 + 0.02 * (tick + 1)
        clock['now'] = t - 0.011
        for i, name in enumerate(names):
            if i == 1 and 1001.5 < t < 1002.0:
                continue                           # c1 loses its poses: stale, then recovers
            msg = pose(t - 0.012, truth[i] + rng.normal(0, 0.05, 3))
            if tick == 50 and i == 2:
                msg.header.frame_id = 'odom'       # ignored by both
            singles[i].on_pose(msg)
            team.inbox[i].append(serialize_message(msg) if serialized else msg)
            if tick == 60 and i == 0 and serialized:
                team.inbox[i].append(b'\x00\x01\x00\x00cut short')   # ignored, warned
        truth = truth + [0.0, 0.012, 0.002]
        if tick == 5:
            for i, name in enumerate(names[1:], 1):
                msg = VehicleState(drone=name, accepting_setpoints=True,
                                   landed_state=VehicleState.LANDED_STATE_IN_AIR)
                singles[i].on_vehicle_state(msg)
                team.on_vehicle_state(i, msg)
        if tick == 10:
            for node in singles:
                node.on_trajectories(plan)
            team.on_trajectories(plan)
        if tick == 110:
            for node in singles:
                node.on_trajectories(late)
            team.on_trajectories(late)
        clock['now'] = t
        for node in singles:
            node.on_timer()
        team.on_timer()
    for name in names:
        single = np.array([[m.accel.linear.x, m.accel.linear.y, m.accel.linear.z]
                           for m in captured['single'][name]])
        team_setpoints = [deserialize_message(m, AccelStamped) if serialized else m
                          for m in captured['team'][name]]
        assert all(isinstance(m, bytes) == serialized for m in captured['team'][name])
        assert [m.header for m in team_setpoints] == [m.header for m in
                                                      captured['single'][name]]
        got = np.array([[m.accel.linear.x, m.accel.linear.y, m.accel.linear.z]
                        for m in team_setpoints])
        assert single.shape == got.shape == (250, 3)
        np.testing.assert_allclose(got, single, rtol=1e-9, atol=1e-12)
        assert np.any(np.abs(single) > 0.05)       # the drones were driven, not idle
        # every team status is the per-drone node's status of the same tick (the team sends
        # them at the lower status rate)
        by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m
                    for m in statuses['single'][name]}
        team_statuses = [deserialize_message(m, TrackingStatus) if serialized else m
                         for m in statuses['team'][name]]
        assert 10 <= len(team_statuses) < 250
        for status in team_statuses:
            twin = by_stamp[(status.header.stamp.sec, status.header.stamp.nanosec)]
            np.testing.assert_allclose(
                [status.position_error.x, status.position_error.y, status.position_error.z,
                 status.position_error_norm, status.virtual_time, status.s_dot],
                [twin.position_error.x, twin.position_error.y, twin.position_error.z,
                 twin.position_error_norm, twin.virtual_time, twin.s_dot], rtol=1e-9,
                atol=1e-12)
            assert (status.drone, status.state, status.switch_id, status.saturated,
                    status.stale_pose, status.acting, status.hold_id,
                    status.refused_switch_id, status.header.frame_id) == (
                twin.drone, twin.state, twin.switch_id, twin.saturated, twin.stale_pose,
                twin.acting, twin.hold_id, twin.refused_switch_id, twin.header.frame_id)
    assert team.team.trackers[3].refused_switch_id == 3
    assert singles[3].tracker.refused_switch_id == 3


def test_launch_maps_the_team_config_to_the_team_controller(tmp_path):
    config = os.path.join(REPO, 'config', 'show.yaml')
    out = subprocess.run(
        [os.path.join(REPO, 'scripts', 'team_controller'), config,
         '--params-dir', str(tmp_path), '--dry-run'],
        capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 0, out.stderr
    assert 'team_controller' in out.stdout and '--params-file' in out.stdout
    written = yaml.safe_load((tmp_path / 'team_controller.yaml').read_text())
    parameters = written['/**']['ros__parameters']
    team = load_team(config)
    assert parameters['drones'] == team.names
    assert 'drone' not in parameters
    for name, value in team.parameters.get('rpt_controller', {}).items():
        if name != 'drone':
            assert parameters[name] == value


@pytest.mark.parametrize('executor', ['single', 'events'])
def test_runs_as_a_process(ros, processes, executor):
    process = processes.start([executable('rpt_controller', 'team_controller'), '--ros-args',
                               '-p', 'drones:=[p0, p1]', '-p', f'executor:={executor}'])
    setpoints = [ros.collect(AccelStamped, topics.setpoint_accel(n), SENSOR)
                 for n in ('p0', 'p1')]
    ros.wait_for(lambda: all(len(s) >= 5 for s in setpoints) or process.poll() is not None,
                 60.0, 'setpoints of both drones from the process')
    assert process.poll() is None
    out, err = processes.stop(process)
    assert 'tracking 2 drones' in out + err


def test_process_without_drones_exits_with_one_line(processes):
    process = processes.start([executable('rpt_controller', 'team_controller')])
    out, err = process.communicate(timeout=60.0)
    assert process.returncode == 2
    lines = [line for line in err.splitlines() if line.startswith('team_controller:')]
    assert len(lines) == 1 and 'drones' in lines[0], err
    assert 'Traceback' not in err


def test_status_is_timed_on_the_clock_and_spread(ros):
    names = ['s0', 's1', 's2', 's3']
    team = make_team(ros, names)
    team.timer.cancel()                       # the test drives the ticks
    clock = {'now': 500.0}
    team.now = lambda: clock['now']
    sent = []
    for index, publisher in enumerate(team.tracking_publishers):
        publisher.publish = lambda msg, index=index: sent.append((clock['now'], index))
    for tick in range(100):                   # 2 s at 50 Hz, no pose: stale all along
        clock['now'] = 500.0 + 0.02 * tick
        team.on_timer()
    counts = [sum(1 for _, i in sent if i == index) for index in range(4)]
    assert all(19 <= c <= 21 for c in counts), counts      # 10 Hz each
    # every drone's first status at once, the next ones spread over the period
    assert sorted(i for t, i in sent if t == 500.0) == [0, 1, 2, 3]
    second = [min(t for t, i in sent if i == index and t > 500.0) for index in range(4)]
    assert len(set(second)) >= 3, second
    sent.clear()
    for tick in range(5):                     # a process that fell behind: 2.5 Hz ticks
        clock['now'] = 503.0 + 0.4 * tick
        team.on_timer()
    assert len(sent) == 5 * 4                 # one status per drone per tick
