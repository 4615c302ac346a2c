"""formation_core.cdr against rclpy.serialization: the same bytes but for padding, and the
readers read what rclpy writes (any frame id length, so any alignment after it)."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from formation_core import cdr
from formation_msgs.msg import TrackingStatus
from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry

FRAMES = ['', 'w', 'ab', 'abc', 'world', 'abcdef', 'abcdefg', 'abcdefgh', 'x' * 13, 'wörld']


def assert_same_but_padding(ours, msg):
    """``ours`` equals rclpy's serialization of ``msg`` at every byte but padding: where they
    differ, ours is zero and changing rclpy's byte there does not change the message (rclpy
    leaves padding bytes unset)."""
    theirs = serialize_message(msg)
    assert len(ours) == len(theirs)
    assert deserialize_message(ours, type(msg)) == msg
    differ = np.frombuffer(ours, np.uint8) != np.frombuffer(theirs, np.uint8)
    for index in np.flatnonzero(differ):
        assert ours[index] == 0, index
        flipped = bytearray(theirs)
        flipped[index] ^= 0xFF
        assert deserialize_message(bytes(flipped), type(msg)) == msg, f'byte {index} not padding'


def pose(sec, nanosec, frame, position, orientation):
    msg = PoseStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = position
    q.x, q.y, q.z, q.w = orientation
    return msg


@pytest.mark.parametrize('frame', FRAMES)
@pytest.mark.parametrize('sec, nanosec', [(0, 0), (1_766_000_000, 999_999_999), (-5, 3)])
def test_pose_read_from_rclpy_bytes(frame, sec, nanosec):
    msg = pose(sec, nanosec, frame, (1.25, -3.5, 1e-12), (0.1, 0.2, 0.3, 0.9))
    assert cdr.read_pose_stamped(serialize_message(msg)) == (sec, nanosec, frame,
                                                             (1.25, -3.5, 1e-12))
    assert_same_but_padding(cdr.pose_stamped(sec, nanosec, frame, (1.25, -3.5, 1e-12),
                                             (0.1, 0.2, 0.3, 0.9)), msg)


@pytest.mark.parametrize('frame', FRAMES)
def test_accel_stamped_as_rclpy_writes_it(frame):
    rng = np.random.default_rng(len(frame))
    linear = rng.normal(0.0, 2.0, (4, 3))
    writer = cdr.AccelStampedWriter(frame)
    for data, row in zip(writer.messages(1_766_000_123, 456_789, linear), linear):
        msg = AccelStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1_766_000_123, 456_789
        msg.header.frame_id = frame
        msg.accel.linear.x, msg.accel.linear.y, msg.accel.linear.z = (float(v) for v in row)
        assert_same_but_padding(data, msg)
        assert cdr.read_accel_stamped(serialize_message(msg))[3] == tuple(row)


@pytest.mark.parametrize('frame, drone', [('world', 'drone_0'), ('world', 'drone_17'),
                                          ('', 'a'), ('abc', 'abcdefgh'), ('wörld', 'x' * 11)])
@pytest.mark.parametrize('flags', [(True, False, True), (False, True, False)])
def test_tracking_status_as_rclpy_writes_it(frame, drone, flags):
    msg = TrackingStatus(drone=drone, state=TrackingStatus.STATE_TRACKING, switch_id=70000,
                         position_error_norm=0.5, virtual_time=12.25, s_dot=0.875,
                         saturated=flags[0], stale_pose=flags[1], acting=flags[2],
                         hold_id=3, refused_switch_id=4_000_000_000, setpoints=123_457)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 99, 98
    msg.header.frame_id = frame
    msg.position_error.x, msg.position_error.y, msg.position_error.z = 0.3, -0.4, 0.0
    ours = cdr.TrackingStatusWriter(frame, drone).message(
        99, 98, TrackingStatus.STATE_TRACKING, 70000, (0.3, -0.4, 0.0), 0.5, 12.25, 0.875,
        *flags, 3, 4_000_000_000, 123_457)
    assert_same_but_padding(ours, msg)


@pytest.mark.parametrize('frame, child', [('world', 'drone_0/base_link'), ('', ''),
                                          ('abc', 'd17/base_link'), ('wörld', 'x' * 8)])
def test_odometry_as_rclpy_writes_it(frame, child):
    rng = np.random.default_rng(len(frame) + len(child))
    values = rng.normal(size=13)
    covariances = rng.normal(size=72)
    msg = Odometry(child_frame_id=child)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_766_000_000, 5
    msg.header.frame_id = frame
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z, q.x, q.y, q.z, q.w = (float(v) for v in values[:7])
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    v.x, v.y, v.z, w.x, w.y, w.z = (float(v) for v in values[7:])
    msg.pose.covariance = [float(c) for c in covariances[:36]]
    msg.twist.covariance = [float(c) for c in covariances[36:]]
    writer = cdr.OdometryWriter(frame, child)
    assert_same_but_padding(writer.message(1_766_000_000, 5, values[:3], values[3:7],
                                           values[7:10], values[10:], covariances[:36],
                                           covariances[36:]), msg)
    msg.pose.covariance = msg.twist.covariance = [0.0] * 36
    assert_same_but_padding(writer.message(1_766_000_000, 5, values[:3], values[3:7],
                                           values[7:10], values[10:]), msg)
