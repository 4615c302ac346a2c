import math

from formation_core import mavlink as mav
from formation_core.mavlink import mavlink
import pytest


def test_masks_are_the_ones_of_the_notes():
    assert mav.ACCELERATION_ONLY == 0x0C3F == 3135
    assert mav.VELOCITY_ONLY == 0x0DC7 == 3527


@pytest.mark.parametrize('mask, used', [
    (0x0C3F, (False, False, True)), (0x003F, (False, False, True)),
    (0x0DC7, (False, True, False)), (0x0DF8, (True, False, False)),
    (0x0C38, (True, False, True)), (0x0FFF, (False, False, False)),
    (0x0C3E, (False, False, True)),    # any set bit of a group ignores the whole group
])
def test_target_groups_follow_ardupilot(mask, used):
    groups = mav.target_groups(mask)
    assert (groups.position, groups.velocity, groups.acceleration) == used


def test_force_and_yaw_bits():
    assert mav.target_groups(0x0C3F | mav.MASK_FORCE).force
    groups = mav.target_groups(0x003F)
    assert groups.yaw and groups.yaw_rate and not groups.force
    assert not mav.target_groups(0x0C3F).yaw


@pytest.mark.parametrize('autopilot, mode', [(mav.AUTOPILOT_ARDUPILOT, 'GUIDED'),
                                             (mav.AUTOPILOT_ARDUPILOT, 'LAND'),
                                             (mav.AUTOPILOT_PX4, 'OFFBOARD'),
                                             (mav.AUTOPILOT_PX4, 'LOITER'),
                                             (mav.AUTOPILOT_PX4, 'TAKEOFF')])
def test_mode_round_trips(autopilot, mode):
    base_mode, custom_mode = mav.mode_encoding(autopilot, mode)
    assert mav.mode_name(autopilot, mavlink.MAV_TYPE_QUADROTOR, base_mode, custom_mode) == mode
    assert mav.mode_from_set_mode(autopilot, *mav.set_mode_params(autopilot, mode)) == mode


def test_setpoint_modes_per_autopilot():
    assert mav.setpoint_mode(mav.AUTOPILOT_ARDUPILOT) == 'GUIDED'
    assert mav.setpoint_mode(mav.AUTOPILOT_PX4) == 'OFFBOARD'
    assert mav.setpoint_mode(mavlink.MAV_AUTOPILOT_GENERIC) is None
    assert mav.set_mode_params(mav.AUTOPILOT_ARDUPILOT, 'GUIDED') == (1.0, 4.0, 0.0)
    assert mav.set_mode_params(mav.AUTOPILOT_PX4, 'OFFBOARD') == (1.0, 6.0, 0.0)


def test_unknown_modes():
    with pytest.raises(ValueError, match='no mode'):
        mav.mode_encoding(mav.AUTOPILOT_PX4, 'GUIDED')
    assert mav.mode_from_set_mode(mav.AUTOPILOT_ARDUPILOT, 1.0, 999.0) is None
    assert mav.mode_from_set_mode(mav.AUTOPILOT_ARDUPILOT, 0.0, 4.0) is None   # no custom flag
    assert mav.mode_from_set_mode(mav.AUTOPILOT_ARDUPILOT, 1.0, math.nan) is None


def test_autopilot_names():
    assert mav.autopilot_id('ArduPilot') == mav.AUTOPILOT_ARDUPILOT
    assert mav.autopilot_id(' px4 ') == mav.AUTOPILOT_PX4
    with pytest.raises(ValueError, match='ardupilot, px4'):
        mav.autopilot_id('betaflight')


def test_ekf_readiness_rule():
    assert mav.ekf_ready(0x08 | 0x10 | 0x01)
    assert not mav.ekf_ready(0x08)
    assert not mav.ekf_ready(0x08 | 0x10 | 0x80)


def test_names_of_results_and_commands():
    assert mav.result_name(mavlink.MAV_RESULT_FAILED) == 'FAILED'
    assert mav.command_name(mavlink.MAV_CMD_NAV_TAKEOFF) == 'NAV_TAKEOFF'
    assert mav.landed_state_name(mavlink.MAV_LANDED_STATE_IN_AIR) == 'IN_AIR'
    assert mav.result_name(77) == 'RESULT(77)'


@pytest.mark.parametrize('url, kind, where', [
    ('udpout:127.0.0.1:14600', 'udpout', ('127.0.0.1', 14600)),
    ('udpin:0.0.0.0:14550', 'udpin', ('0.0.0.0', 14550)),
    ('udp:127.0.0.1:14550', 'udpin', ('127.0.0.1', 14550)),
    ('tcp:127.0.0.1:5760', 'tcp', ('127.0.0.1', 5760)),
    ('tcpin:127.0.0.1:5760', 'tcpin', ('127.0.0.1', 5760)),
])
def test_network_urls(url, kind, where):
    link = mav.parse_url(url)
    assert link.kind == kind and (link.host, link.port) == where


@pytest.mark.parametrize('url, device, baud', [
    ('serial:/dev/ttyACM0:921600', '/dev/ttyACM0', 921600),
    ('/dev/ttyUSB0:57600', '/dev/ttyUSB0', 57600),
    ('/dev/ttyUSB0,57600', '/dev/ttyUSB0', 57600),
    ('/dev/serial/by-id/usb-Pixhawk', '/dev/serial/by-id/usb-Pixhawk', mav.DEFAULT_BAUD),
])
def test_serial_urls(url, device, baud):
    link = mav.parse_url(url)
    assert (link.kind, link.device, link.baud) == ('serial', device, baud)


@pytest.mark.parametrize('url', ['', 'udpout:127.0.0.1', 'udpout:127.0.0.1:0', 'foo:1:2',
                                 'udpout:127.0.0.1:70000', 'tcp::5760', None])
def test_bad_urls(url):
    with pytest.raises(ValueError, match='URL'):
        mav.parse_url(url)


def test_sim_url_is_the_peer():
    assert mav.sim_url('udpout:127.0.0.1:14600') == 'udpin:127.0.0.1:14600'
    assert mav.sim_url('tcp:127.0.0.1:5760') == 'tcpin:127.0.0.1:5760'
    with pytest.raises(ValueError, match='serial'):
        mav.sim_url('/dev/ttyACM0')


def test_signing_key_files(tmp_path):
    key = bytes(range(32))
    (tmp_path / 'hex').write_text(key.hex() + '\n')
    (tmp_path / 'raw').write_bytes(key)
    (tmp_path / 'short').write_text('abcd')
    assert mav.read_signing_key(tmp_path / 'hex') == key
    assert mav.read_signing_key(tmp_path / 'raw') == key
    with pytest.raises(ValueError, match='64 hexadecimal digits'):
        mav.read_signing_key(tmp_path / 'short')
    with pytest.raises(ValueError, match='cannot read'):
        mav.read_signing_key(tmp_path / 'missing')


def test_read_messages_over_udp(udp_port):
    server = mav.open_connection(f'udpin:127.0.0.1:{udp_port}', 1, 1)
    client = mav.open_connection(f'udpout:127.0.0.1:{udp_port}', 255, 190)
    try:
        client.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        client.write(b'\x00garbage\x01')
        client.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        messages = []
        for _ in range(200):
            messages += mav.read_messages(server)
            if len([m for m in messages if m.get_type() == 'HEARTBEAT']) == 2:
                break
        kinds = [m.get_type() for m in messages]
        assert kinds.count('HEARTBEAT') == 2 and 'BAD_DATA' in kinds
        assert messages[0].get_srcSystem() == 255
        assert mav.read_messages(server) == []          # nothing waiting: returns at once
    finally:
        client.close()
        server.close()


def test_check_urls_names_the_bad_one():
    mav.check_urls(['udpout:127.0.0.1:1', 'tcp:127.0.0.1:5760'])
    mav.check_urls(None)
    with pytest.raises(ValueError, match="'udp:nowhere'"):
        mav.check_urls(['udpout:127.0.0.1:1', 'udp:nowhere'])


@pytest.mark.parametrize('present, enabled, health, state', [
    (0x10000000, 0x10000000, 0x10000000, True),
    (0x10000000, 0x10000000, 0, False),
    (0x10000000, 0, 0, None),                # ArduPilot ARMING_CHECK 0: not reported
    (0, 0, 0x10000000, None),
])
def test_prearm_state_from_sys_status(present, enabled, health, state):
    assert mav.PREARM_CHECK == 0x10000000
    assert mav.prearm_state(present, enabled, health) is state


@pytest.mark.parametrize('param_type, value', [
    (mav.PARAM_INT32, 5), (mav.PARAM_INT32, -3), (mav.PARAM_INT8, 7),
    (mavlink.MAV_PARAM_TYPE_INT16, 255), (mav.PARAM_REAL32, 0.5)])
def test_parameter_values_round_trip_per_autopilot(param_type, value):
    for autopilot in (mav.AUTOPILOT_ARDUPILOT, mav.AUTOPILOT_PX4):
        wire = mav.encode_param(autopilot, value, param_type)
        assert mav.decode_param(autopilot, wire, param_type) == pytest.approx(value)
    assert mav.encode_param(mav.AUTOPILOT_ARDUPILOT, value, param_type) == value
    if param_type != mav.PARAM_REAL32 and value:
        # PX4 copies the integer's bytes: 5 is a denormal float, not 5.0
        assert mav.encode_param(mav.AUTOPILOT_PX4, value, param_type) != value


def test_parameter_ranges_and_names():
    assert mav.param_in_range(127, mav.PARAM_INT8) and not mav.param_in_range(128, mav.PARAM_INT8)
    assert not mav.param_in_range(math.nan, mav.PARAM_REAL32)
    assert mav.param_name(b'GUID_TIMEOUT\0\0\0\0') == 'GUID_TIMEOUT'
    assert mav.param_name('FS_GCS_ENABLE') == 'FS_GCS_ENABLE'


def test_origin_to_mavlink_integers_and_bad_points():
    assert mav.geodetic_to_mavlink(47.397742, 8.545594, 488.0) == (473977420, 85455940, 488000)
    for bad in ((91.0, 0.0, 0.0), (0.0, 181.0, 0.0), (0.0, 0.0, math.inf)):
        with pytest.raises(ValueError):
            mav.geodetic_to_mavlink(*bad)
