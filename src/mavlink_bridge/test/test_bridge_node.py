"""The bridge node's parameters: defaults, checks, live changes, the executable."""

from formation_testing.isolation import free_udp_ports
from formation_testing.processes import executable
from mavlink_bridge.bridge_node import MavlinkBridge
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter


def _bridge(ros, **parameters):
    return ros.add(MavlinkBridge(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in parameters.items()]))


def test_defaults_follow_the_team_convention(ros):
    node = _bridge(ros, drones=['a', 'b'])
    assert [str(k.url) for k in node.links] == ['udpout:127.0.0.1:14600',
                                                'udpout:127.0.0.1:14601']
    assert [k.sysid for k in node.links] == [1, 2]
    assert node.config.own_sysid == 255 and node.config.own_compid == 190
    assert node.config.min_setpoint_rate >= 2.0 and node.config.signing_key is None
    # failsafes: short GUID_TIMEOUT and a landing GCS failsafe with this bridge as the GCS
    assert dict(node.config.ardupilot_failsafes) == {
        'GUID_TIMEOUT': 0.5, 'FS_GCS_ENABLE': 5.0, 'FS_GCS_TIMEOUT': 10.0,
        'MAV_GCS_SYSID|SYSID_MYGCS': 255.0}
    assert dict(node.config.px4_failsafes) == {
        'COM_OF_LOSS_T': 0.5, 'COM_OBL_RC_ACT': 5.0, 'NAV_DLL_ACT': 3.0, 'COM_DL_LOSS_T': 10.0}
    assert [k.position_source for k in node.links] == ['vehicle', 'vehicle']
    assert node.config.origin is None


@pytest.mark.parametrize('parameters, match', [
    ({'drones': ['a', 'b'], 'urls': ['udpout:127.0.0.1:1']}, 'urls has 1 entries for 2'),
    ({'drones': ['a', 'b'], 'urls': ['udpout:127.0.0.1:1'] * 2, 'sysids': [3, 3]},
     'both use sysid 3'),
    ({'signing_key_file': '/nonexistent/key'}, 'cannot read signing key'),
    ({'drones': ['a', 'b'], 'yaws': [0.5]}, 'yaws has 1 entries for 2'),
])
def test_inconsistent_setups_are_refused(ros, parameters, match):
    with pytest.raises(ValueError, match=match):
        _bridge(ros, **parameters)


def test_a_taken_udpin_port_is_refused(ros):
    port, = free_udp_ports(1)
    _bridge(ros, drones=['a'], urls=[f'udpin:127.0.0.1:{port}'])
    with pytest.raises(ValueError, match='cannot open udpin'):
        _bridge(ros, drones=['b'], urls=[f'udpin:127.0.0.1:{port}'])


@pytest.mark.parametrize('parameters, match', [
    ({'min_setpoint_rate': 1.0}, 'min_setpoint_rate'),
    ({'urls': ['carrier-pigeon:1']}, 'urls'),
    ({'system_id': 0}, 'system_id'),
    ({'setpoint_timeout': -1.0}, 'setpoint_timeout'),
    ({'drones': ['has space']}, 'drones'),
    ({'yaws': [float('inf')]}, 'yaws'),
    ({'readiness_grace': -1.0}, 'readiness_grace'),
    ({'position_sources': ['gps']}, 'position_sources'),
    ({'origin': [95.0, 8.0, 400.0]}, 'latitude'),
    ({'origin': [47.0, 8.0]}, 'origin'),
    ({'external_nav_rate': 60.0}, 'external_nav_rate'),
    ({'io_rate': 0.0}, 'io_rate'),
    ({'restore_timeout': -2.0}, 'restore_timeout'),
    ({'guid_timeout': float('nan')}, 'guid_timeout'),
    ({'external_nav_attitude': 'compass'}, 'external_nav_attitude'),
])
def test_bad_values_are_refused(ros, parameters, match):
    with pytest.raises(InvalidParameterValueException, match=match):
        _bridge(ros, **parameters)


def test_the_reason_of_a_range_is_in_its_description(ros):
    rate, leash = _bridge(ros).describe_parameters(['external_nav_rate', 'px4_velocity_leash'])
    assert '20 ms' in rate.description and rate.floating_point_range[0].to_value == 50.0
    assert leash.read_only and leash.floating_point_range[0].from_value > 0.0


def test_live_changes_are_checked_and_applied(ros):
    node = _bridge(ros, drones=['a'])
    ok = node.set_parameters([Parameter('setpoint_timeout', value=1.25),
                              Parameter('min_setpoint_rate', value=5.0),
                              Parameter('readiness_grace', value=4.0)])
    assert all(r.successful for r in ok)
    assert node.links[0].stream.setpoint_timeout == 1.25
    assert node.links[0].stream.period == pytest.approx(0.2)
    assert node.links[0].stream.tick == pytest.approx(0.02)          # the 50 Hz I/O timer
    assert node.links[0].config.readiness_grace == 4.0
    refused = node.set_parameters([Parameter('min_setpoint_rate', value=1.5)])[0]
    assert not refused.successful and 'Min: 2.0' in refused.reason
    assert not node.set_parameters([Parameter('drones', value=['x'])])[0].successful


def test_the_executable_exits_with_one_line_on_bad_parameters(processes):
    process = processes.start([executable('mavlink_bridge', 'mavlink_bridge'), '--ros-args',
                               '-p', 'drones:=[a, b]', '-p', 'sysids:=[1]'])
    out, err = process.communicate(timeout=60)
    assert process.returncode == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == ['mavlink_bridge: parameter sysids has 1 entries for 2 drones']
