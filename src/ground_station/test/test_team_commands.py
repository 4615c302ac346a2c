"""The team commands an operator types: formation takeoff / hold / land / emergency / status.

The ``formation`` command runs as a real process; the supervisor runs in the test's executor
(spun while the command waits) with its operator socket, and the test plays the rest of the
team over real DDS: each drone's controller status, UWB pose, bridge telemetry and vehicle
state, and the bridge's per-drone services.
"""

import subprocess

from formation_core import topics
from formation_core.conversions import seconds_stamp
from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.conversions import curve_to_msg
from formation_msgs.msg import TeamHold, TrackingStatus, TrajectorySet, VehicleState
from formation_msgs.srv import TeamCommand, Takeoff
from formation_testing.harness import latched_qos
from geometry_msgs.msg import PoseStamped
from ground_station.supervisor_node import Supervisor
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from std_srvs.srv import SetBool, Trigger

NAMES = ['drone_0', 'drone_1', 'drone_2']
HOVER = {'drone_0': (1.25, 6.0, 2.0), 'drone_1': (3.5, 6.0, 2.0), 'drone_2': (5.75, 6.0, 2.0)}
SENSOR = qos_profile_sensor_data


def _formation(ros, *args, timeout=60.0):
    """Run ``formation ARGS`` while spinning the test's nodes; return (code, out, err)."""
    process = subprocess.Popen(['formation', *args], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    ros.wait_for(lambda: process.poll() is not None, timeout, f'formation {" ".join(args)}')
    out, err = process.communicate()
    return process.returncode, out, err


class FakeTeam:
    """Every stream and bridge service the supervisor watches, played on the helper node."""

    def __init__(self, ros, airborne=True):
        self.ros = ros
        node = ros.helper
        self.positions = {n: np.array(p) for n, p in HOVER.items()}
        self.landed = {n: (VehicleState.LANDED_STATE_IN_AIR if airborne else
                           VehicleState.LANDED_STATE_ON_GROUND) for n in NAMES}
        self.silent = set()          # drones whose controller is silent
        self.pose_every = {}         # drone -> its pose only every that many ticks (starved)
        self.holds = {n: 0 for n in NAMES}
        self.calls = []
        self.refuse_land = set()
        self.publishers = {n: (node.create_publisher(TrackingStatus, topics.tracking(n), SENSOR),
                               node.create_publisher(PoseStamped, topics.uwb_pose(n), SENSOR),
                               node.create_publisher(Odometry, topics.mavlink_odom(n), SENSOR),
                               node.create_publisher(VehicleState, topics.mavlink_state(n), 10))
                           for n in NAMES}
        node.create_subscription(TeamHold, topics.TEAM_HOLD, self.on_hold, latched_qos())
        for name in NAMES:
            node.create_service(Trigger, topics.land_service(name),
                                lambda req, res, n=name: self.land(n, res))
            node.create_service(Trigger, topics.mode_service(name),
                                lambda req, res, n=name: self.ok('mode', n, res))
            node.create_service(SetBool, topics.arm_service(name),
                                lambda req, res, n=name: self.ok('arm', n, res))
            node.create_service(Takeoff, topics.takeoff_service(name),
                                lambda req, res, n=name: self.takeoff(n, res))
        self.timer = node.create_timer(0.02, self.tick)
        self.ticks = 0

    def on_hold(self, msg):
        for name in NAMES:
            self.holds[name] = max(self.holds[name], msg.hold_id)

    def ok(self, what, name, response):
        self.calls.append((what, name))
        response.success, response.message = True, f'{what} {name}: ACCEPTED'
        return response

    def land(self, name, response):
        self.calls.append(('land', name))
        if name in self.refuse_land:
            response.success, response.message = False, f'land {name}: not connected'
            return response
        self.landed[name] = VehicleState.LANDED_STATE_LANDING
        response.success, response.message = True, f'land {name}: ACCEPTED'
        return response

    def takeoff(self, name, response):
        self.calls.append(('takeoff', name))
        self.landed[name] = VehicleState.LANDED_STATE_IN_AIR
        response.success, response.message = True, f'takeoff {name}: ACCEPTED'
        return response

    def tick(self):
        self.ticks += 1
        stamp = self.ros.helper.get_clock().now().to_msg()
        for name, (tracking, pose, odom, state) in self.publishers.items():
            in_air = self.landed[name] == VehicleState.LANDED_STATE_IN_AIR
            if name not in self.silent:
                tracking.publish(TrackingStatus(drone=name, state=TrackingStatus.STATE_HOLD,
                                                position_error_norm=0.04, s_dot=1.0,
                                                acting=in_air, hold_id=self.holds[name]))
            msg = PoseStamped()
            msg.header.stamp, msg.header.frame_id = stamp, topics.WORLD_FRAME
            x, y, z = self.positions[name]
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
            if self.ticks % self.pose_every.get(name, 1) == 0:
                pose.publish(msg)
            if self.ticks % 5 == 0:
                odom.publish(Odometry())
                state.publish(VehicleState(
                    drone=name, connected=True, armed=True, mode='GUIDED', setpoint_mode=True,
                    landed_state=self.landed[name], accepting_setpoints=in_air, ready=True,
                    battery_voltage=16.1 - 0.1 * NAMES.index(name),
                    battery_remaining=87 - NAMES.index(name)))


@pytest.fixture
def team(ros):
    supervisor = ros.add(Supervisor(context=ros.context, parameter_overrides=[
        Parameter('drones', value=NAMES), Parameter('radius', value=0.9),
        Parameter('grace', value=0.5)]))
    fake = FakeTeam(ros)
    ros.wait_for(lambda: supervisor.watchdog.team_healthy(), 20.0, 'a healthy team')
    return supervisor, fake


def test_hold_land_and_emergency_through_the_supervisor(ros, team):
    supervisor, fake = team
    code, out, err = _formation(ros, 'hold', '--reason', 'a bird')
    assert code == 0, err
    assert out.startswith('team hold 1: every controller stops the plans up to switch 0')
    assert supervisor.hold_message.reason == 'operator hold: a bird'
    fake.positions['drone_2'] = np.array([3.9, 6.2, 4.5])    # above drone_1: stacked
    ros.spin_for(0.6)
    code, out, err = _formation(ros, 'land')
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert err.startswith('formation land: error: land failed (drone_2 did not comply): ')
    assert 'drone_2: not landed, it is above drone_1' in err
    assert ('land', 'drone_0') in fake.calls and ('land', 'drone_2') not in fake.calls
    ros.spin_for(0.3)
    code, out, err = _formation(ros, 'emergency')
    assert code == 0, err
    assert 'emergency land: team hold' in out and 'warning: stacked pairs' in out
    assert ('land', 'drone_2') in fake.calls


def test_a_drone_whose_land_command_fails_is_named(ros, team):
    _, fake = team
    fake.refuse_land.add('drone_1')
    code, _, err = _formation(ros, 'land')
    assert code == 1 and '(drone_1 did not comply)' in err and 'not connected' in err


def test_hold_names_a_drone_whose_controller_does_not_confirm(ros, team):
    _, fake = team
    fake.silent.add('drone_0')
    code, _, err = _formation(ros, 'hold')
    assert code == 1 and '(drone_0 did not comply)' in err
    assert 'its controller did not confirm' in err


def test_takeoff_refused_while_unhealthy_then_takes_the_team_off(ros, ):
    supervisor = ros.add(Supervisor(context=ros.context, parameter_overrides=[
        Parameter('drones', value=NAMES), Parameter('grace', value=0.5)]))
    fake = FakeTeam(ros, airborne=False)
    fake.silent.add('drone_1')
    ros.spin_for(1.0)
    code, _, err = _formation(ros, 'takeoff', '--height', '2')
    assert code == 1 and 'takeoff refused: drone_1: ' in err and 'controller' in err
    assert not any(what == 'takeoff' for what, _ in fake.calls)
    fake.silent.clear()
    ros.wait_for(lambda: supervisor.watchdog.team_healthy(), 10.0, 'a healthy team')
    code, out, err = _formation(ros, 'takeoff', '--height', '2', '--stagger', '0.2')
    assert code == 0, err
    assert '3 of 3 drones hovering and accepting setpoints' in out
    assert [c for c in fake.calls if c[0] == 'takeoff'] == [('takeoff', n) for n in NAMES]
    code, _, err = _formation(ros, 'takeoff', '--height', 'nan')
    assert code == 1 and '--height must be a finite height' in err


def test_a_hovering_team_whose_poses_stay_starved_is_landed(ros):
    # min_pose_rate 10 Hz (the fake plays 50 Hz), drone_1's poses at 5 Hz: held at once (a
    # hold does nothing for a hover), landed land_after (1 s) later, every drone
    supervisor = ros.add(Supervisor(context=ros.context, parameter_overrides=[
        Parameter('drones', value=NAMES), Parameter('grace', value=0.5),
        Parameter('min_pose_rate', value=10.0), Parameter('land_after', value=1.0)]))
    fake = FakeTeam(ros)
    ros.wait_for(lambda: supervisor.watchdog.team_healthy(), 20.0, 'a healthy team')
    ros.spin_for(1.5)
    assert not any(what == 'land' for what, _ in fake.calls)
    fake.pose_every['drone_1'] = 10
    starved = supervisor.now()
    ros.wait_for(lambda: sorted(n for what, n in fake.calls if what == 'land') == NAMES, 20.0,
                 'every drone landed')
    landed = supervisor.now() - starved
    reason = supervisor.hold_message.reason
    assert reason.startswith('land: rates short for 1 s or more while flying'), reason
    assert 'drone_1: poses at ' in reason and 'below min_pose_rate 10 Hz' in reason, reason
    assert 1.0 < landed < 10.0, landed
    fake.pose_every.clear()
    ros.wait_for(lambda: supervisor.rate_land_task.done(), 20.0, 'the landing done')
    assert supervisor.rate_land_task.result() is None


def test_short_rates_during_a_team_takeoff_land_the_team_only_after_it(ros):
    # drone_0's poses starve once it has taken off (stagger 2 s): the takeoff of the others
    # goes on (a takeoff starves a large team's streams for seconds) and succeeds; then the
    # team is landed
    supervisor = ros.add(Supervisor(context=ros.context, parameter_overrides=[
        Parameter('drones', value=NAMES), Parameter('grace', value=0.5),
        Parameter('min_pose_rate', value=10.0), Parameter('land_after', value=1.0)]))
    fake = FakeTeam(ros, airborne=False)
    takeoff = fake.takeoff

    def starving_takeoff(name, response):
        if name == 'drone_0':
            fake.pose_every['drone_0'] = 10
        return takeoff(name, response)

    fake.takeoff = starving_takeoff
    ros.wait_for(lambda: supervisor.watchdog.team_healthy(), 20.0, 'a healthy team')
    ros.spin_for(3.5)                             # a full rate window of healthy poses
    code, out, err = _formation(ros, 'takeoff', '--height', '2', '--stagger', '2')
    assert code == 0, out + err
    assert not any(what == 'land' for what, _ in fake.calls)
    ros.wait_for(lambda: sorted(n for what, n in fake.calls if what == 'land') == NAMES, 20.0,
                 'every drone landed')
    assert 'drone_0: poses at ' in supervisor.hold_message.reason
    fake.pose_every.clear()
    ros.wait_for(lambda: supervisor.rate_land_task.done(), 20.0, 'the landing done')


def test_the_team_services_are_the_ros_contract(ros, team):
    supervisor, _ = team
    response = ros.call(TeamCommand, topics.HOLD, TeamCommand.Request(reason='test'),
                        timeout=20.0)
    assert response.success and not response.failed
    assert supervisor.hold_message.hold_id == 1


def test_status_through_the_supervisor_shows_health_position_battery_and_pattern(ros, team):
    supervisor, fake = team
    curve = BSplineCurve(clamped_uniform_knots(1, 5.0), np.tile(HOVER['drone_0'], (4, 1)))
    current = TrajectorySet(switch_id=3, pattern='octagon', duration=5.0, trajectories=[
        curve_to_msg(n, curve) for n in NAMES])
    current.header.stamp = seconds_stamp(supervisor.now() - 10.0)
    current.check.safe, current.check.min_horizontal_separation = True, 1.9
    ros.publisher(TrajectorySet, topics.TRAJECTORIES, latched_qos()).publish(current)
    ros.wait_for(lambda: supervisor.watchdog.current_plan() is not None, 10.0, 'the plan')
    fake.silent.add('drone_2')
    ros.spin_for(0.5)
    code, out, err = _formation(ros, 'status')
    assert code == 0, err
    rows = {line.split()[0]: line.split() for line in out.splitlines()
            if line.startswith('drone_')}
    assert rows['drone_0'][1:5] == ['ok', '1.25', '6.00', '2.00']
    assert rows['drone_0'][5:7] == ['16.1V', '87%'] and rows['drone_0'][7:9] == ['up', 'yes']
    assert rows['drone_1'][-2:] == ['0.040', '1.00']
    assert rows['drone_2'][1] == 'FAULT'
    assert 'drone_2: controller silent for' in out
    assert 'pattern: octagon (switch 3, done; planned minimum separation 1.90 m)' in out
    assert 'last team hold: 1' in out and 'drone_2: controller silent' in out


def test_status_never_misses_the_latched_plan(ros, team):
    """Both ways (the supervisor's socket, and ROS with --ros) every time."""
    supervisor, _ = team
    current = TrajectorySet(switch_id=12, pattern='heart', duration=5.0)
    current.header.stamp = seconds_stamp(supervisor.now() - 1.0)
    current.check.safe, current.check.min_horizontal_separation = True, 1.8
    ros.publisher(TrajectorySet, topics.TRAJECTORIES, latched_qos()).publish(current)
    ros.spin_for(0.5)
    for args in [['status']] * 3 + [['status', '--ros']] * 5:
        code, out, err = _formation(ros, *args)
        assert code == 0, err
        assert 'pattern: heart (switch 12' in out, (args, out)


def test_without_a_supervisor_the_team_commands_say_so_or_land_through_the_bridge(ros, tmp_path):
    import yaml
    code, _, err = _formation(ros, 'hold', '--discovery', '1')
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert 'no supervisor in ROS domain' in err and 'scripts/supervisor CONFIG' in err
    fake = FakeTeam(ros)
    config = tmp_path / 'team.yaml'
    config.write_text(yaml.safe_dump({'drones': [
        {'name': n, 'mavlink_url': f'udpout:127.0.0.1:{14700 + i}'}
        for i, n in enumerate(NAMES)]}))
    code, out, err = _formation(ros, 'land', '--config', str(config), '--discovery', '5')
    assert code == 0, err
    assert out.startswith('no supervisor: land through mavlink_bridge for 3 of 3 drones')
    assert sorted(n for what, n in fake.calls if what == 'land') == NAMES
    # a drone whose bridge is not there is named, and the others still land
    config.write_text(yaml.safe_dump({'drones': [
        {'name': n, 'mavlink_url': f'udpout:127.0.0.1:{14700 + i}'}
        for i, n in enumerate(NAMES + ['drone_9'])]}))
    code, out, err = _formation(ros, 'land', '--config', str(config), '--discovery', '5')
    assert code == 1, (out, err)
    assert 'for 3 of 4 drones' in out + err, (out, err)
    assert 'drone_9: no service /drone_9/land within 5 s' in out + err, (out, err)
    assert sorted(n for what, n in fake.calls if what == 'land') == sorted(NAMES * 2)
