"""The simulator on the wire: a pymavlink ground station talks to it over loopback UDP."""

import math
import time

from flight_sim.autopilot import AutopilotConfig
from flight_sim.simulator import TeamSimulator
from formation_core import mavlink as mav
from formation_core.mavlink import mavlink
from formation_core.ned import enu_to_ned
from formation_testing.isolation import free_udp_ports
import numpy as np
import pytest

KEY = bytes(range(1, 33))
NAN = math.nan


class Station:
    """A pymavlink ground station next to a simulator it steps itself."""

    def __init__(self, sim, port, key=None, sysid=255):
        self.sim = sim
        self.connection = mav.open_connection(f'udpout:127.0.0.1:{port}', sysid, 190)
        if key is not None:
            self.connection.setup_signing(key, sign_outgoing=True)
        self.messages = []

    def run(self, seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.sim.step(time.monotonic())
            self.messages += mav.read_messages(self.connection)
            if until is not None and until():
                return True
            time.sleep(0.005)
        return until is None

    def of(self, kind):
        return [m for m in self.messages if m.get_type() == kind]

    def command(self, command, *params, target=1, wait=2.0):
        self.messages.clear()
        params = list(params) + [0.0] * (7 - len(params))
        self.connection.mav.command_long_send(target, 1, command, 0, *params)
        self.run(wait, until=lambda: self.of('COMMAND_ACK'))
        acks = [m for m in self.of('COMMAND_ACK') if m.command == command]
        return acks[0].result if acks else None

    def close(self):
        self.connection.close()


@pytest.fixture
def world():
    ports = free_udp_ports(2)
    sim = TeamSimulator(['a', 'b'], [f'udpin:127.0.0.1:{p}' for p in ports], [1, 2],
                        [[1.0, 2.0, 0.0], [3.0, 2.0, 0.0]], time.monotonic(),
                        autopilot=AutopilotConfig(ready_delay=0.0))
    stations = [Station(sim, port) for port in ports]
    try:
        yield sim, stations
    finally:
        for station in stations:
            station.close()
        sim.close()


def _hello(station):
    station.connection.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                          0, 0, 0)
    assert station.run(3.0, until=lambda: station.of('HEARTBEAT'))


def test_each_vehicle_speaks_like_an_autopilot_on_its_own_port(world):
    sim, (a, b) = world
    _hello(a)
    _hello(b)
    a.run(2.2)
    beat = a.of('HEARTBEAT')[-1]
    assert beat.get_srcSystem() == 1 and beat.autopilot == mav.AUTOPILOT_ARDUPILOT
    assert mav.mode_name(beat.autopilot, beat.type, beat.base_mode, beat.custom_mode) \
        == 'STABILIZE'
    assert {m.get_srcSystem() for m in b.messages} == {2}
    kinds = {m.get_type() for m in a.messages}
    assert {'LOCAL_POSITION_NED', 'ATTITUDE', 'EXTENDED_SYS_STATE', 'EKF_STATUS_REPORT',
            'GPS_RAW_INT', 'HOME_POSITION'} <= kinds
    local = a.of('LOCAL_POSITION_NED')[-1]
    # the local NED frame is the world frame: home (1, 2, 0) ENU is (2, 1, 0) NED
    np.testing.assert_allclose([local.x, local.y, local.z], enu_to_ned([1.0, 2.0, 0.0]),
                               atol=1e-6)
    assert 12 <= len(a.of('LOCAL_POSITION_NED')) <= 40          # ~10 Hz over ~2 s
    assert a.of('EXTENDED_SYS_STATE')[-1].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND


def test_commands_are_acknowledged_and_fly_the_vehicle(world):
    sim, (a, _) = world
    _hello(a)
    assert a.command(mavlink.MAV_CMD_DO_SET_MODE, *mav.set_mode_params(3, 'GUIDED')) == 0
    assert a.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == 0
    assert a.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 0.6) == 0
    assert a.run(8.0, until=lambda: sim.vehicles[0].autopilot.landed_state == 2)
    assert sim.position[0, 2] == pytest.approx(0.6, abs=0.06)
    assert sim.position[1, 2] == 0.0                  # the other vehicle stayed put
    assert a.command(mavlink.MAV_CMD_DO_SET_SERVO, 1.0, 1500.0) == \
        mavlink.MAV_RESULT_UNSUPPORTED


def test_set_mode_message_is_acknowledged_like_ardupilot(world):
    sim, (a, _) = world
    _hello(a)
    a.messages.clear()
    a.connection.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5)   # LOITER
    a.run(2.0, until=lambda: a.of('COMMAND_ACK'))
    ack = a.of('COMMAND_ACK')[0]
    assert ack.command == mavlink.MAVLINK_MSG_ID_SET_MODE and ack.result == 0
    assert sim.vehicles[0].autopilot.mode == 'LOITER'


def test_message_intervals_can_be_changed(world):
    sim, (a, _) = world
    _hello(a)
    assert a.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                     mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000) == 0      # 50 Hz
    a.messages.clear()
    a.run(1.0)
    assert len(a.of('LOCAL_POSITION_NED')) >= 25
    assert a.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                     mavlink.MAVLINK_MSG_ID_ATTITUDE, -1) == 0                   # off
    a.messages.clear()
    a.run(0.6)
    assert not a.of('ATTITUDE')
    assert a.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000) == \
        mavlink.MAV_RESULT_UNSUPPORTED


def test_garbage_unknown_and_misaddressed_traffic_is_ignored(world):
    sim, (a, _) = world
    _hello(a)
    vehicle = sim.vehicles[0]
    a.connection.write(b'\x13\x37 not mavlink at all')
    # a MAVLink 2 frame with a message id no dialect has: parsed as UNKNOWN, ignored
    a.connection.write(bytes([0xFD, 0, 0, 0, 0, 200, 1, 0xFF, 0xFF, 0x7F, 0, 0]))
    a.connection.mav.command_long_send(9, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0,
                                       0, 0, 0, 0)                       # for sysid 9
    a.connection.mav.mission_request_list_send(1, 1)                     # not simulated
    a.run(1.0)
    assert vehicle.counts['bad_data'] >= 1 and vehicle.counts['ignored'] >= 3
    assert not vehicle.autopilot.armed
    a.connection.write(bytes([0xFD, 9, 0, 0]))                # a frame cut short
    assert a.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == 0   # still answers


def test_signing_rejects_unsigned_and_wrongly_signed_commands():
    port, = free_udp_ports(1)
    sim = TeamSimulator(['a'], [f'udpin:127.0.0.1:{port}'], [1], [[0.0, 0.0, 0.0]],
                        time.monotonic(), autopilot=AutopilotConfig(ready_delay=0.0),
                        signing_key=KEY)
    plain, wrong, right = (Station(sim, port), Station(sim, port, key=bytes(32), sysid=254),
                           Station(sim, port, key=KEY, sysid=253))
    try:
        for station in (plain, wrong, right):
            station.connection.mav.heartbeat_send(mavlink.MAV_TYPE_GCS,
                                                  mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        vehicle = sim.vehicles[0]
        assert plain.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, wait=1.0) is None
        assert wrong.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, wait=1.0) is None
        assert not vehicle.autopilot.armed
        assert vehicle.counts['bad_signature'] >= 4       # two heartbeats, two commands
        assert right.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == 0
        assert vehicle.autopilot.armed
        right.run(1.2, until=lambda: right.of('HEARTBEAT'))
        assert right.of('HEARTBEAT')[0]._signed      # the vehicle signs what it sends
    finally:
        for station in (plain, wrong, right):
            station.close()
        sim.close()


def test_bad_configurations_fail_with_a_message():
    port, = free_udp_ports(1)
    with pytest.raises(ValueError, match='homes'):
        TeamSimulator(['a'], [f'udpin:127.0.0.1:{port}'], [1], [[0.0, 0.0]], 0.0)
    with pytest.raises(ValueError, match='unique'):
        TeamSimulator(['a', 'a'], [f'udpin:127.0.0.1:{port}'] * 2, [1, 2], np.zeros((2, 3)),
                      0.0)
    sim = TeamSimulator(['a'], [f'udpin:127.0.0.1:{port}'], [1], [[0.0, 0.0, 0.0]], 0.0)
    try:
        with pytest.raises(ValueError, match='cannot open'):
            TeamSimulator(['b'], [f'udpin:127.0.0.1:{port}'], [1], [[0.0, 0.0, 0.0]], 0.0)
    finally:
        sim.close()


def _random_datagrams(rng, sysid, step):
    """0-3 datagrams for one vehicle: setpoints (several masks, sometimes NaN), GCS
    heartbeats, commands, parameter reads, garbage, an unknown id, a frame cut short."""
    frames = []

    class Sink:
        def write(self, data):
            frames.append(bytes(data))

    tx = mavlink.MAVLink(Sink(), 255, 190)
    tx.seq = step % 256
    out = []
    for _ in range(rng.integers(0, 4)):
        kind = rng.integers(0, 9)
        frames.clear()
        if kind <= 3:
            mask = (mav.ACCELERATION_YAW, mav.ACCELERATION_ONLY, mav.VELOCITY_ONLY,
                    0x0C38)[rng.integers(0, 4)]
            values = rng.normal(0.0, 0.5, 11)
            if rng.random() < 0.1:
                values[rng.integers(0, 11)] = NAN
            tx.set_position_target_local_ned_send(
                step, sysid if rng.random() < 0.9 else sysid + 7, 1,
                mavlink.MAV_FRAME_LOCAL_NED if rng.random() < 0.8
                else mavlink.MAV_FRAME_BODY_OFFSET_NED, mask, *values)
        elif kind == 4:
            tx.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        elif kind == 5:
            tx.param_request_read_send(sysid, 1, b'GUID_TIMEOUT', -1)
        elif kind == 6:
            tx.command_long_send(sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                 mavlink.MAVLINK_MSG_ID_ATTITUDE,
                                 float(rng.choice([20000, 100000, 0])), 0, 0, 0, 0, 0)
        elif kind == 7:
            frames.append(bytes([0xFD, 0, 0, 0, 0, 200, 1, 0xFF, 0xFF, 0x7F, 0, 0]))
        else:
            frames.append(b'\x13\x37 garbage' if rng.random() < 0.5 else bytes([0xFD, 9, 0, 0]))
        out.extend(frames)
    return out


def test_the_team_reads_its_links_in_rounds_like_each_vehicle_alone():
    # the same random traffic to two teams: one read in rounds through the datagram reader
    # (the default on UDP), one vehicle after the other through pymavlink's parser (the
    # former way); they must end in the same state and answer with the same bytes
    n = 4
    rng = np.random.default_rng(7)
    teams, stations = [], []
    try:
        for _ in range(2):
            ports = free_udp_ports(n)
            sim = TeamSimulator([f'd{i}' for i in range(n)],
                                [f'udpin:127.0.0.1:{p}' for p in ports], range(1, n + 1),
                                [[2.0 * i, 0.0, 0.0] for i in range(n)], 100.0,
                                autopilot=AutopilotConfig(ready_delay=0.0, disarm_delay=0.0))
            teams.append(sim)
            stations.append([Station(sim, p) for p in ports])
        assert teams[0]._datagram_fds is not None
        teams[1]._datagram_fds = None
        for vehicle in teams[1].vehicles:
            vehicle._reader = None
        received = [[], []]
        now = 100.0

        def step(datagrams):
            nonlocal now
            now += 0.02
            for sim, team_stations, got in zip(teams, stations, received):
                for station, frames in zip(team_stations, datagrams):
                    for frame in frames:
                        station.connection.write(frame)
                time.sleep(0.002)
                sim.step(now)
                for station in team_stations:
                    got.extend(bytes(m.get_msgbuf()) for m in
                               mav.read_messages(station.connection))

        commands = [(mavlink.MAV_CMD_DO_SET_MODE, *mav.set_mode_params(3, 'GUIDED')),
                    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
                    (mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 1.0)]
        for command, *params in commands:
            frames = []
            for i in range(n):
                sink = []
                tx = mavlink.MAVLink(type('S', (), {'write': lambda s, d: sink.append(
                    bytes(d))})(), 255, 190)
                tx.command_long_send(i + 1, 1, command, 0, *params, *[0.0] * (7 - len(params)))
                frames.append(sink)
            step(frames)
        for k in range(250):
            step([_random_datagrams(rng, i + 1, k) for i in range(n)])
        a, b = teams
        for va, vb in zip(a.vehicles, b.vehicles):
            assert va.counts == vb.counts
            assert (va.autopilot.mode, va.autopilot.landed_state, va.autopilot.control) == \
                (vb.autopilot.mode, vb.autopilot.landed_state, vb.autopilot.control)
        assert sum(v.counts['setpoints_accepted'] for v in a.vehicles) > 100
        assert sum(v.counts['bad_data'] for v in a.vehicles) > 10
        for name in ('position', 'velocity', 'acceleration', 'velocity_goal', 'heading',
                     'yaw_goal', 'yaw_mode'):
            np.testing.assert_array_equal(getattr(a.physics.targets, name),
                                          getattr(b.physics.targets, name))
        np.testing.assert_array_equal(a.position, b.position)
        assert received[0] == received[1] and len(received[0]) > 500
    finally:
        for team_stations in stations:
            for station in team_stations:
                station.close()
        for sim in teams:
            sim.close()
