"""The flight_sim node over DDS: UWB poses, ground truth, parameter checks."""

from flight_sim.flight_sim_node import FlightSim
from formation_core import topics
from formation_testing.isolation import free_udp_ports
from formation_testing.processes import executable
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data

HOMES = [1.0, 2.0, 0.0, 4.0, 6.0, 0.0]


def _sim(ros, **overrides):
    ports = free_udp_ports(2)
    parameters = {'drones': ['alpha', 'bravo'], 'ports': ports, 'homes': HOMES,
                  'uwb_dropout_rate': 0.0, 'uwb_outlier_rate': 0.0, **overrides}
    return ros.add(FlightSim(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in parameters.items()]))


def test_uwb_poses_and_ground_truth(ros):
    _sim(ros, uwb_rate=50.0, ground_truth_rate=20.0)
    poses = {d: ros.collect(PoseStamped, topics.uwb_pose(d), qos_profile_sensor_data)
             for d in ('alpha', 'bravo')}
    truth = ros.collect(Odometry, topics.ground_truth('bravo'), qos_profile_sensor_data)
    ros.wait_for(lambda: all(len(p) >= 40 for p in poses.values()) and len(truth) >= 5, 20.0,
                 'UWB poses and ground truth')
    for drone, home in (('alpha', HOMES[:3]), ('bravo', HOMES[3:])):
        samples = poses[drone][-40:]
        assert {p.header.frame_id for p in samples} == {topics.WORLD_FRAME}
        xyz = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                        for p in samples])
        error = xyz - home
        assert 0.04 < error.std() < 0.2                     # about 0.1 m of noise
        np.testing.assert_allclose(error.mean(axis=0), 0.0, atol=0.08)
    last = truth[-1]
    assert last.header.frame_id == topics.WORLD_FRAME and last.child_frame_id == 'bravo/base_link'
    p = last.pose.pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], HOMES[3:], atol=1e-9)
    assert last.pose.pose.orientation.w == pytest.approx(1.0)


def test_ground_truth_is_stamped_with_the_time_of_its_state(ros):
    # physics at 4 Hz, truth at 40 Hz: about ten messages show each state, all with its stamp
    _sim(ros, physics_rate=4.0, ground_truth_rate=40.0)
    truth = ros.collect(Odometry, topics.ground_truth('alpha'), qos_profile_sensor_data)
    ros.wait_for(lambda: len(truth) >= 60, 20.0, 'ground truth')
    stamps = sorted({m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in truth})
    assert len(stamps) < 0.3 * len(truth)
    np.testing.assert_allclose(np.median(np.diff(stamps)), 0.25, atol=0.03)


def test_dropouts_thin_the_uwb_stream(ros):
    _sim(ros, uwb_rate=50.0, uwb_dropout_rate=0.2, uwb_dropout_duration=0.5)
    poses = ros.collect(PoseStamped, topics.uwb_pose('alpha'), qos_profile_sensor_data)
    truth = ros.collect(Odometry, topics.ground_truth('alpha'), qos_profile_sensor_data)
    ros.wait_for(lambda: len(truth) >= 60, 20.0, 'ground truth')
    assert len(poses) < 0.6 * len(truth)


@pytest.mark.parametrize('overrides, match', [
    ({'homes': [1.0, 2.0]}, 'homes'),
    ({'sysids': [1]}, 'sysids'),
])
def test_inconsistent_arrays_are_refused(ros, overrides, match):
    with pytest.raises(ValueError, match=match):
        _sim(ros, **overrides)


@pytest.mark.parametrize('overrides, match', [
    ({'autopilot': 'inav'}, 'autopilot'),
    ({'uwb_rate': -5.0}, 'uwb_rate'),
    ({'uwb_outlier_rate': 2.0}, 'uwb_outlier_rate'),
    ({'drones': ['0bad']}, 'drones'),
    ({'urls': ['udpsomething:1']}, 'urls'),
    ({'max_yaw_rate_deg': 0.0}, 'max_yaw_rate_deg'),
    ({'battery_cells': 15}, 'battery_cells'),
    ({'base_port': 0}, 'base_port'),
    ({'ports': [14600, 70000]}, 'ports'),
    ({'sysids': [0]}, 'sysids'),
])
def test_bad_values_are_refused(ros, overrides, match):
    with pytest.raises(InvalidParameterValueException, match=match):
        _sim(ros, **overrides)


def test_the_ranges_are_in_the_descriptors(ros):
    node = _sim(ros)
    rate, cells = node.describe_parameters(['uwb_rate', 'battery_cells'])
    assert rate.read_only and rate.description == '> 0'
    assert rate.floating_point_range[0].from_value > 0.0
    assert cells.integer_range[0].from_value == 1 and cells.integer_range[0].to_value == 14


def test_parameters_are_read_only_while_running(ros):
    node = _sim(ros)
    result = node.set_parameters([Parameter('uwb_noise', value=0.5)])[0]
    assert not result.successful


def test_the_executable_exits_with_one_line_on_bad_parameters(processes):
    port, = free_udp_ports(1)
    process = processes.start([executable('flight_sim', 'flight_sim'), '--ros-args',
                               '-p', f'ports:=[{port}]', '-p', 'homes:=[1.0, 2.0]'])
    out, err = process.communicate(timeout=60)
    assert process.returncode == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == ['flight_sim: parameter homes has 2 numbers, expected 3 per drone '
                     '(3 for 1 drones)']


def test_ground_truth_twist_is_in_the_body_frame(ros):
    """nav_msgs/Odometry: twist in child_frame_id; rotated by the pose it is the world velocity."""
    from formation_core.ned import euler_from_quaternion, rotation_from_euler
    node = _sim(ros, ground_truth_rate=1.0)
    truth = ros.collect(Odometry, topics.ground_truth('alpha'), qos_profile_sensor_data)
    node.sim.attitude[0] = (0.0, 0.0, np.pi / 2)           # yawed to face north (+y)
    node.sim.velocity[0] = (1.0, 0.0, 0.0)                 # moving east (+x)
    node._publish_truth()
    ros.wait_for(lambda: any(abs(m.twist.twist.linear.y) > 0.5 for m in truth), 10.0,
                 'the moving ground truth')
    msg = next(m for m in truth if abs(m.twist.twist.linear.y) > 0.5)
    body = np.array([msg.twist.twist.linear.x, msg.twist.twist.linear.y,
                     msg.twist.twist.linear.z])
    np.testing.assert_allclose(body, [0.0, -1.0, 0.0], atol=1e-9)
    q = msg.pose.pose.orientation
    world = rotation_from_euler(*euler_from_quaternion([q.x, q.y, q.z, q.w])) @ body
    np.testing.assert_allclose(world, [1.0, 0.0, 0.0], atol=1e-9)
