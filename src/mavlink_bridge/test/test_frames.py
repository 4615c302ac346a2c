"""The datagram reader: skipped ids really skipped, wanted ones decoded as pymavlink does, bad
frames counted as BAD_DATA, signing honoured; and a VehicleLink over real UDP using it."""

import socket
import time

from formation_core import mavlink as mav
from formation_core import mavlink_frames as frames
from formation_core.mavlink import mavlink
from formation_testing.isolation import free_udp_ports
from mavlink_bridge.link import VehicleLink
import pytest

KEY = bytes(range(32))


class _Sink:
    def __init__(self):
        self.frames = []

    def write(self, data):
        self.frames.append(bytes(data))


def _sender(sysid=1, key=None):
    sink = _Sink()
    sender = mavlink.MAVLink(sink, sysid, 1)
    if key is not None:
        sender.signing.secret_key = key
        sender.signing.sign_outgoing = True
        sender.signing.timestamp = int(time.time() * 1e5)
    return sender, sink


def _receiver(key=None):
    parser = mavlink.MAVLink(None, 255, 190)
    parser.robust_parsing = True
    if key is not None:
        parser.signing.secret_key = key
    return parser


def _telemetry(sender):
    sender.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 81,
                          4, mavlink.MAV_STATE_ACTIVE)
    sender.local_position_ned_send(1234, 1.5, -2.25, -3.0, 0.125, 0.0, -0.5)
    sender.vfr_hud_send(1.0, 2.0, 90, 50, 3.0, 0.5)                 # not read by the bridge
    sender.attitude_send(1234, 0.01, -0.02, 1.0, 0.0, 0.1, 0.2)
    sender.statustext_send(mavlink.MAV_SEVERITY_WARNING, b'PreArm: Need Position Estimate')
    sender.extended_sys_state_send(0, mavlink.MAV_LANDED_STATE_ON_GROUND)   # trailing zeros


def _fields(msg):
    return {name: getattr(msg, name) for name in msg.get_fieldnames()}


def _reference(data):
    """What pymavlink's own parser makes of the same bytes."""
    return _receiver().parse_buffer(data) or []


def test_skipped_ids_are_not_decoded_and_wanted_ones_match_pymavlink():
    sender, sink = _sender()
    _telemetry(sender)
    data = b''.join(sink.frames)
    wanted = frames.message_ids(['HEARTBEAT', 'LOCAL_POSITION_NED', 'ATTITUDE', 'STATUSTEXT',
                                 'EXTENDED_SYS_STATE'])
    reader = frames.DatagramReader(wanted)
    parser = _receiver()
    decoded = []
    decode = parser.decode
    parser.decode = lambda frame: decoded.append(frame[7]) or decode(frame)
    out = []
    reader.parse(parser, data, out)
    assert reader.skipped == 1
    # only the message with an array (STATUSTEXT) went through pymavlink's decode
    assert decoded == [mavlink.MAVLINK_MSG_ID_STATUSTEXT]
    assert [m.get_type() for m in out] == ['HEARTBEAT', 'LOCAL_POSITION_NED', 'ATTITUDE',
                                           'STATUSTEXT', 'EXTENDED_SYS_STATE']
    expected = [m for m in _reference(data) if m.get_type() != 'VFR_HUD']
    for got, want in zip(out, expected):
        assert _fields(got) == _fields(want)
        assert (got.get_srcSystem(), got.get_srcComponent(), got.get_seq()) == \
            (want.get_srcSystem(), want.get_srcComponent(), want.get_seq())
        assert got.get_msgbuf() == want.get_msgbuf()


def test_a_skipped_id_is_skipped_even_when_its_bytes_are_bad():
    sender, sink = _sender()
    sender.vfr_hud_send(1.0, 2.0, 90, 50, 3.0, 0.5)
    bad = bytearray(sink.frames[0])
    bad[12] ^= 0xFF                                   # payload corrupted: CRC wrong
    reader = frames.DatagramReader(frames.message_ids(['HEARTBEAT']))
    out = []
    reader.parse(_receiver(), bytes(bad), out)
    assert out == [] and reader.skipped == 1


def test_bad_frames_come_back_as_bad_data_and_the_good_ones_still_arrive():
    sender, sink = _sender()
    _telemetry(sender)
    heartbeat, position = sink.frames[0], bytearray(sink.frames[1])
    position[14] ^= 0x01                              # a flipped bit in the payload
    reader = frames.DatagramReader(frames.message_ids(['HEARTBEAT', 'LOCAL_POSITION_NED']))
    parser = _receiver()
    out = []
    reader.parse(parser, bytes(position) + heartbeat, out)
    assert [m.get_type() for m in out] == ['BAD_DATA', 'HEARTBEAT']
    assert 'CRC' in out[0].reason
    out = []
    reader.parse(parser, heartbeat + heartbeat[:9], out)        # cut short in the header
    assert [m.get_type() for m in out] == ['HEARTBEAT', 'BAD_DATA']
    assert 'cut short' in out[1].reason
    out = []
    reader.parse(parser, heartbeat[:-3], out)                    # cut short in the CRC
    assert [m.get_type() for m in out] == ['BAD_DATA']
    out = []
    reader.parse(parser, heartbeat + b'\x00garbage' * 3, out)   # not a frame after one
    assert out[0].get_type() == 'HEARTBEAT' and out[-1].get_type() == 'BAD_DATA'
    flagged = bytearray(heartbeat)
    flagged[2] = 0x02                                           # an unknown incompat flag
    out = []
    reader.parse(parser, bytes(flagged), out)
    assert [m.get_type() for m in out] == ['BAD_DATA'] and 'incompat' in out[0].reason
    assert parser.total_receive_errors >= 5


def test_signing_is_checked_by_pymavlink_on_a_signing_link():
    wanted = frames.message_ids(['HEARTBEAT', 'LOCAL_POSITION_NED'])
    signed, signed_sink = _sender(key=KEY)
    signed.local_position_ned_send(1, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0)
    plain, plain_sink = _sender()
    plain.local_position_ned_send(1, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0)
    wrong, wrong_sink = _sender(key=bytes(32))
    wrong.local_position_ned_send(1, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0)
    reader = frames.DatagramReader(wanted)
    out = []
    reader.parse(_receiver(KEY), signed_sink.frames[0] + plain_sink.frames[0] +
                 wrong_sink.frames[0], out)
    assert [m.get_type() for m in out] == ['LOCAL_POSITION_NED', 'BAD_DATA', 'BAD_DATA']
    assert out[0]._signed and out[0].x == 1.0
    assert all('signature' in m.reason for m in out[1:])
    # a signed frame on a link without a key is decoded by pymavlink too (signature unchecked,
    # as pymavlink does without a key)
    out = []
    reader.parse(_receiver(), signed_sink.frames[0], out)
    assert [m.get_type() for m in out] == ['LOCAL_POSITION_NED']


def test_message_ids_refuses_an_unknown_name():
    with pytest.raises(ValueError, match='NOT_A_MESSAGE'):
        frames.message_ids(['HEARTBEAT', 'NOT_A_MESSAGE'])


def test_a_vehicle_link_over_udp_skips_what_it_ignores_and_counts_bad_frames():
    port, = free_udp_ports(1)
    link = VehicleLink('d0', f'udpin:127.0.0.1:{port}', 1)
    try:
        link.open(time.monotonic())
        sender, sink = _sender()
        _telemetry(sender)
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        bad = bytearray(sink.frames[1])
        bad[-1] ^= 0xFF
        for frame in sink.frames + [bytes(bad)]:
            raw.sendto(frame, ('127.0.0.1', port))
        raw.close()
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and link.counts['received'] < 6:
            link.poll(time.monotonic())
            time.sleep(0.01)
        assert link.connected and link.autopilot == mav.AUTOPILOT_ARDUPILOT
        assert link.counts['skipped'] == 1                          # VFR_HUD
        assert link.counts['bad_data'] == 1
        assert link.telemetry.position is not None
        assert tuple(link.telemetry.position) == pytest.approx((-2.25, 1.5, 3.0))
        assert link.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
        assert 'Need Position Estimate' in link.prearm_reason
    finally:
        link.close()


class _File(_Sink):
    """A connection with a parser, as pymavlink's mavfile (``mav`` writes to ``write``)."""

    def __init__(self, key=None):
        super().__init__()
        self.mav = mavlink.MAVLink(self, 255, 190)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True


def test_send_plain_writes_the_bytes_pymavlink_writes():
    ours, theirs = _File(), _File()
    targets = [(1000, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, mav.ACCELERATION_YAW, 0.0, 0.0, 0.0,
                0.0, 0.0, 0.0, 0.25, -0.5, 1.0, 1.2, 0.0),
               (0, 3, 1, mavlink.MAV_FRAME_LOCAL_NED, mav.VELOCITY_YAW, 0.0, 0.0, 0.0,
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]        # trailing zeros trimmed
    for _ in range(300):                                         # the sequence wraps
        for values in targets:
            frames.send_plain(ours, mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
                              values)
            theirs.mav.set_position_target_local_ned_send(*values)
    assert ours.frames == theirs.frames
    assert ours.mav.seq == theirs.mav.seq and ours.mav.total_packets_sent == 600
    parsed = _receiver().parse_buffer(b''.join(ours.frames[:2]))
    assert [m.type_mask for m in parsed] == [mav.ACCELERATION_YAW, mav.VELOCITY_YAW]
    assert parsed[0].afx == 0.25 and parsed[0].yaw == pytest.approx(1.2)


def test_send_plain_leaves_a_signing_link_to_pymavlink():
    signing = _File(key=KEY)
    frames.send_plain(signing, mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
                      (0, 1, 1, 1, mav.ACCELERATION_YAW, 0, 0, 0, 0, 0, 0, 0.1, 0.2, 0.3, 0, 0))
    frame = signing.frames[0]
    assert frame[2] & mavlink.MAVLINK_IFLAG_SIGNED
    out = []
    frames.DatagramReader({mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED}).parse(
        _receiver(KEY), frame, out)
    assert out[0]._signed and out[0].afz == pytest.approx(0.3)
