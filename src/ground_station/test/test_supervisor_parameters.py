"""The supervisor's parameters: ranges in the descriptors, cross-checks on set, applied after."""

import math
import time

from formation_core import ros as formation_ros, topics
from formation_core.conversions import seconds_stamp
from formation_msgs.msg import TrackingStatus
from ground_station.supervisor_node import Supervisor
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data


@pytest.fixture
def supervisor(ros):
    return ros.add(Supervisor(context=ros.context, parameter_overrides=[
        Parameter('drones', value=['a', 'b']), Parameter('socket', value=False)]))


def test_ranges_are_in_the_descriptors(supervisor):
    rate, grace, mode = supervisor.describe_parameters(['rate', 'grace', 'hold_mode'])
    assert rate.floating_point_range[0].from_value == formation_ros.POSITIVE_LOW
    assert rate.read_only and rate.description.endswith('; > 0')
    assert grace.floating_point_range[0].from_value == 0.0 and not grace.read_only
    assert not mode.floating_point_range and not mode.read_only


@pytest.mark.parametrize('name, value, words', [
    ('pose_timeout', 0.0, 'out of range'), ('pose_timeout', math.inf, 'out of range'),
    ('grace', -0.1, 'out of range'), ('hold_mode', 'drift', 'hold_mode must be one of'),
    ('rate', 10.0, 'read-only'),
])
def test_a_bad_set_is_refused_with_the_reason_and_changes_nothing(supervisor, name, value,
                                                                  words):
    before = supervisor.get_parameter(name).value
    config = supervisor.watchdog.config
    result = supervisor.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and words in result.reason
    assert supervisor.get_parameter(name).value == before
    assert supervisor.watchdog.config is config


def test_an_accepted_set_reaches_the_watchdog_after_it_is_set(supervisor):
    assert supervisor.set_parameters([Parameter('pose_timeout', value=0.8),
                                      Parameter('min_pose_rate', value=20.0)])[0].successful
    assert supervisor.watchdog.config.pose_timeout == 0.8
    assert supervisor.watchdog.config.min_pose_rate == 20.0


@pytest.mark.parametrize('name, value, words', [
    ('controller_timeout', -1.0, 'controller_timeout must be > 0, got -1.0'),
    ('drones', ['a', 'a'], 'drones:'),
])
def test_a_bad_override_is_refused_at_start(ros, name, value, words):
    with pytest.raises(formation_ros.BAD_PARAMETER_ERRORS) as raised:
        Supervisor(context=ros.context, parameter_overrides=[
            Parameter('socket', value=False), Parameter(name, value=value)])
    assert words in formation_ros.one_line(raised.value)


def test_the_setpoint_rate_comes_from_each_controllers_tracking_status(ros, supervisor):
    # the controller's status counts the setpoints it has published (TrackingStatus.setpoints)
    # and is stamped with its control step: 20 statuses a second, 2 setpoints each = 40 Hz
    publisher = ros.publisher(TrackingStatus, topics.tracking('a'), qos_profile_sensor_data)
    ros.wait_for(lambda: publisher.get_subscription_count() > 0, 20.0, 'the supervisor')
    deadline = time.monotonic() + 1.2
    count = 100
    while time.monotonic() < deadline:
        count += 2
        msg = TrackingStatus(drone='a', setpoints=count)
        msg.header.stamp = seconds_stamp(1000.0 + count / 40.0)
        publisher.publish(msg)
        ros.spin_for(0.05)
    ros.spin_for(0.1)
    record = supervisor.watchdog.drones['a']
    assert record.setpoints and record.setpoints[-1][2] == count
    np.testing.assert_allclose(record.setpoint_rate(supervisor.now()), 40.0)
    assert not supervisor.watchdog.drones['b'].setpoints
    assert supervisor.set_parameters([Parameter('min_setpoint_rate', value=30.0)])[0].successful
    assert supervisor.watchdog.config.min_setpoint_rate == 30.0
