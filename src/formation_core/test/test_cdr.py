"""formation_core.cdr without rclpy: layouts by hand, alignment after any frame id length,
both byte orders, and clear errors on bad bytes (test_cdr_rclpy.py compares with rclpy)."""

import struct

import numpy as np
import pytest

from formation_core import cdr

FRAMES = ['', 'w', 'ab', 'abc', 'world', 'abcdef', 'abcdefg', 'abcdefgh', 'x' * 13, 'wörld']


def test_pose_stamped_layout_for_the_world_frame():
    data = cdr.pose_stamped(7, 250, 'world', (1.0, -2.0, 3.5), (0.0, 0.0, 0.0, 1.0))
    # encapsulation, sec, nanosec, len 6, 'world\0' (body offset 18), 6 padding bytes to the
    # doubles at body offset 24 (absolute 28)
    assert data[:4] == b'\x00\x01\x00\x00'
    assert struct.unpack_from('<iII', data, 4) == (7, 250, 6)
    assert data[16:22] == b'world\x00' and data[22:28] == bytes(6)
    assert struct.unpack_from('<7d', data, 28) == (1.0, -2.0, 3.5, 0.0, 0.0, 0.0, 1.0)
    assert len(data) == 28 + 56


@pytest.mark.parametrize('frame', FRAMES)
def test_pose_round_trip_at_every_frame_length(frame):
    data = cdr.pose_stamped(-3, 999_999_999, frame, (0.1, 0.2, 0.3))
    encoded = len(frame.encode('utf-8')) + 1
    # the doubles start 8-aligned after the string, counted from the end of the header
    assert (len(data) - 4 - 56) % 8 == 0 and len(data) - 4 - 56 >= 12 + encoded
    assert cdr.read_pose_stamped(data) == (-3, 999_999_999, frame, (0.1, 0.2, 0.3))


def test_pose_big_endian_is_read():
    frame = b'world\x00'
    body = struct.pack('>iII', 5, 6, len(frame)) + frame + bytes(6) + struct.pack(
        '>7d', 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0)
    assert cdr.read_pose_stamped(cdr.CDR_BE + body) == (5, 6, 'world', (1.0, 2.0, 3.0))


@pytest.mark.parametrize('frame', FRAMES)
def test_accel_writer_round_trip(frame):
    writer = cdr.AccelStampedWriter(frame)
    linear = np.array([[0.5, -1.0, 2.0], [0.0, 0.0, -0.25], [1e-300, -0.0, 7.0]])
    messages = writer.messages(12, 34, linear)
    assert len(messages) == 3
    for row, data in zip(linear, messages):
        assert cdr.read_accel_stamped(data) == (12, 34, frame, tuple(row), (0.0, 0.0, 0.0))
        assert (len(data) - 4 - 48) % 8 == 0
    single = writer.message(12, 34, linear[1], (1.0, 2.0, 3.0))
    assert cdr.read_accel_stamped(single)[3:] == (tuple(linear[1]), (1.0, 2.0, 3.0))


@pytest.mark.parametrize('frame, drone', [('world', 'drone_0'), ('', 'd'), ('abc', 'abcdefgh'),
                                          ('world', 'x' * 11)])
def test_tracking_status_layout(frame, drone):
    data = cdr.TrackingStatusWriter(frame, drone).message(
        1, 2, 3, 4, (0.5, 0.25, -1.0), 1.5, 2.5, 0.75, True, False, True, 9, 10, 11)
    sec, nanosec, got_frame, offset, order = cdr.read_header(data)
    assert (sec, nanosec, got_frame, order) == (1, 2, frame, '<')
    at = cdr._align(offset, 4) + 4
    (length,) = struct.unpack_from('<I', data, at)
    assert data[at + 4:at + 4 + length] == drone.encode() + b'\x00'
    offset = at + length                     # body offset after the drone string
    fields, end = cdr._fields(offset, 'BIdddddd???III')
    assert struct.unpack_from('<' + fields, data, 4 + offset) == (
        3, 4, 0.5, 0.25, -1.0, 1.5, 2.5, 0.75, True, False, True, 9, 10, 11)
    assert len(data) == 4 + end


def test_padding_is_zero():
    data = cdr.AccelStampedWriter('ab').message(1, 2, (1.0, 2.0, 3.0))
    # body: stamp 8, len 4, 'ab\0' 3 -> 15, padded to 16
    assert data[4 + 15] == 0 and struct.unpack_from('<6d', data, 4 + 16)[:3] == (1.0, 2.0, 3.0)


@pytest.mark.parametrize('data, match', [
    (b'', 'not a plain CDR'),
    (b'\x00\x02\x00\x00' + bytes(80), 'not a plain CDR'),          # XCDR2
    (b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 0) + bytes(64), 'frame_id'),
    (b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 200) + bytes(64), 'frame_id'),
    (b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 2) + b'ab' + bytes(60), 'frame_id'),
    (b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 2) + b'\xff\x00' + bytes(60), 'UTF-8'),
])
def test_bad_bytes_are_a_clear_value_error(data, match):
    with pytest.raises(ValueError, match=match):
        cdr.read_pose_stamped(data)


def test_a_pose_cut_short_is_refused():
    data = cdr.pose_stamped(1, 2, 'world', (1.0, 2.0, 3.0))
    for cut in (len(data) - 1, 28 + 24, 28 + 10):
        with pytest.raises(ValueError, match='cut short'):
            cdr.read_pose_stamped(data[:cut])
