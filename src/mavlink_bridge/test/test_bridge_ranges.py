"""Simple ranges of the bridge's parameters live in their descriptors (rclpy checks them)."""

import math

from mavlink_bridge.bridge_node import MavlinkBridge
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter


def _bridge(ros, **parameters):
    return ros.add(MavlinkBridge(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in parameters.items()]))


@pytest.mark.parametrize('name, value', [
    ('system_id', 256), ('component_id', -1), ('command_retries', 11), ('telemetry_rate', -1.0),
    ('state_rate', math.inf), ('external_nav_noise', math.nan), ('readiness_grace', -0.5),
])
def test_out_of_range_overrides_are_refused_with_the_name(ros, name, value):
    with pytest.raises(InvalidParameterValueException, match=name):
        _bridge(ros, drones=['a'], **{name: value})


def test_ranges_are_described_and_checked_when_set(ros):
    node = _bridge(ros, drones=['a'], system_id=1, telemetry_rate=0.0)
    retries = node.describe_parameter('command_retries').integer_range[0]
    assert (retries.from_value, retries.to_value) == (0, 10)
    grace = node.describe_parameter('readiness_grace').floating_point_range[0]
    assert grace.from_value == 0.0 and math.isfinite(grace.to_value)
    assert node.describe_parameter('system_id').read_only
    for name, value in [('command_retries', 11), ('readiness_grace', math.inf),
                        ('setpoint_max_age', -1.0)]:
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and name in result.reason
    assert node.set_parameters([Parameter('command_retries', value=10),
                                Parameter('setpoint_max_age', value=0.0)])[0].successful
    assert node.links[0].config.command_retries == 10
    assert node.get_parameter('setpoint_max_age').value == 0.0
