"""A recorded flight re-run through a controller: ``formation replay --clock`` and sim time.

The bag is an hour old: its poses' stamps and its TrajectorySet's start stamp are in the past
for the system clock, so a controller on system time would call every pose stale and find the
trajectory long over. With ``/clock`` published from the bag time and the controller run with
``use_sim_time``, it tracks the replayed trajectory as it did in flight.
"""

import sys
import time

from formation_msgs.msg import TrackingStatus, TrajectorySet, VehicleState
from geometry_msgs.msg import AccelStamped, PoseStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from rclpy.time_source import CLOCK_TOPIC
from rosgraph_msgs.msg import Clock

from formation_core import topics
from formation_core.conversions import curve_to_msg, seconds_stamp, stamp_seconds
from formation_core.model import Vehicle
from ground_station.bag import formation_typestore, open_bag
from ground_station.recording import BagWriter, QOS_PROFILES
from ground_station.replay import CLOCK_QOS, Replayer
from ground_station.synthetic import line_curve
from rpt_controller.rpt import CommandLimits
from rpt_controller.rpt_controller_node import RptController

DRONE = 'drone_0'
START, GOAL = (1.0, 1.0, 1.0), (2.0, 1.5, 1.4)
#: The trajectory starts LEAD s into the bag, lasts DURATION s, the bag ends TAIL s later.
LEAD, DURATION, TAIL = 1.0, 3.0, 1.0
POSE_RATE = 50.0
SWITCH_ID = 7


def write_flight(path, t0):
    """A bag of one drone flying a TrajectorySet: the set (received at t0 + 0.1 s, starting
    at t0 + LEAD) and 50 Hz UWB poses on the trajectory, all stamped on the bag's clock."""
    curve = line_curve(START, GOAL, DURATION)
    start = t0 + LEAD
    trajectories = TrajectorySet(switch_id=SWITCH_ID, pattern='replayed', duration=DURATION,
                                 trajectories=[curve_to_msg(DRONE, curve)])
    trajectories.header.stamp = seconds_stamp(start)
    trajectories.header.frame_id = topics.WORLD_FRAME
    trajectories.check.safe = True
    trajectories.check.radius, trajectories.check.half_height = \
        Vehicle().radius, Vehicle().half_height
    rows = [(t0 + 0.1, topics.TRAJECTORIES, trajectories)]
    for t in t0 + np.arange(0.0, LEAD + DURATION + TAIL, 1.0 / POSE_RATE):
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = seconds_stamp(t), topics.WORLD_FRAME
        p = curve(float(np.clip(t - start, 0.0, DURATION)))
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in p)
        pose.pose.orientation.w = 1.0
        rows.append((t, topics.uwb_pose(DRONE), pose))
    # the autopilot's state, as a flight records it: the vehicle acts on the setpoints (a
    # controller that never heard one does not take the vehicle to act)
    for t in t0 + np.arange(0.0, LEAD + DURATION + TAIL, 0.5):
        state = VehicleState(drone=DRONE, connected=True, armed=True, mode='GUIDED',
                             setpoint_mode=True, accepting_setpoints=True, ready=True,
                             landed_state=VehicleState.LANDED_STATE_IN_AIR)
        state.header.stamp = seconds_stamp(t)
        rows.append((t, topics.mavlink_state(DRONE), state))
    writer = BagWriter(path, formation_typestore())
    writer.add_topic(topics.mavlink_state(DRONE), 'formation_msgs/msg/VehicleState',
                     QOS_PROFILES['reliable'])
    writer.add_topic(topics.TRAJECTORIES, 'formation_msgs/msg/TrajectorySet',
                     QOS_PROFILES['latched'])
    writer.add_topic(topics.uwb_pose(DRONE), 'geometry_msgs/msg/PoseStamped',
                     QOS_PROFILES['sensor'])
    for t, name, msg in sorted(rows, key=lambda row: row[0]):
        writer.write(name, int(round(t * 1e9)), serialize_message(msg))
    writer.close()
    return curve


@pytest.mark.timeout(150)
def test_a_replayed_flight_drives_a_controller_on_the_bag_clock(ros, processes, tmp_path):
    t0 = round(time.time()) - 3600.0
    bag = tmp_path / 'flight'
    curve = write_flight(bag, t0)
    controller = ros.add(RptController(drone=DRONE, context=ros.context, parameter_overrides=[
        Parameter('drone', value=DRONE), Parameter('use_sim_time', value=True)]))
    assert controller.get_clock().ros_time_is_active
    status = ros.collect(TrackingStatus, topics.tracking(DRONE), qos_profile_sensor_data)
    setpoints = ros.collect(AccelStamped, topics.setpoint_accel(DRONE), qos_profile_sensor_data)
    clock = ros.collect(Clock, CLOCK_TOPIC, CLOCK_QOS)
    ros.spin_for(0.5)

    replay = processes.start([sys.executable, '-m', 'ground_station.cli', 'replay', str(bag),
                              '--live', '--clock', '100', '--delay', '1.5'])
    ros.wait_for(lambda: replay.poll() is not None, 90.0, 'formation replay to end')
    ros.spin_for(0.3)
    out, err = replay.communicate()
    assert replay.returncode == 0, err
    assert '/clock at 100 Hz' in out

    end = t0 + LEAD + DURATION + TAIL
    # /clock: the bag's time, an hour ago, never backwards, up to the end of the bag
    ticks = np.array([stamp_seconds(m.clock) for m in clock])
    assert len(ticks) > 100
    assert np.all(np.diff(ticks) >= 0)
    assert ticks[0] >= t0 and end - 0.1 <= ticks[-1] <= end
    # the controller ran on that clock: everything it sent is stamped in the bag's time
    stamps = np.array([stamp_seconds(m.header.stamp) for m in status])
    setpoint_stamps = np.array([stamp_seconds(m.header.stamp) for m in setpoints])
    assert len(stamps) > 100 and len(setpoint_stamps) > 100
    assert stamps.min() >= t0 and stamps.max() <= end + 0.05
    assert setpoint_stamps.min() >= t0 and setpoint_stamps.max() <= end + 0.05

    # during the trajectory: tracking it, on fresh poses, close to it
    start = t0 + LEAD
    flying = [m for m, t in zip(status, stamps) if start + 0.05 < t < start + DURATION - 0.05]
    assert len(flying) > 0.5 * 50 * DURATION, len(flying)
    good = [m for m in flying if m.state == TrackingStatus.STATE_TRACKING and not m.stale_pose
            and m.switch_id == SWITCH_ID]
    assert len(good) >= 0.9 * len(flying), \
        [(m.state, m.stale_pose, m.switch_id) for m in flying if m not in good][:10]
    times = np.array([stamp_seconds(m.header.stamp) for m in good])
    virtual = np.array([m.virtual_time for m in good])
    np.testing.assert_allclose(virtual, times - start, atol=0.05)   # k_s = 0: real time
    assert virtual.max() > 0.9 * DURATION
    assert np.median([m.position_error_norm for m in good]) < 0.05
    after = [m for m, t in zip(status, stamps) if t > start + DURATION + 0.1]
    assert after and all(m.state == TrackingStatus.STATE_FINISHED for m in after)
    # its setpoints follow the trajectory's acceleration, within the command limits
    acceleration = np.array([[m.accel.linear.x, m.accel.linear.y, m.accel.linear.z]
                             for m in setpoints])
    limits = CommandLimits()
    assert np.all(np.hypot(acceleration[:, 0], acceleration[:, 1]) <= limits.accel_h + 1e-9)
    assert np.all(np.abs(acceleration[:, 2]) <= limits.accel_v + 1e-9)
    inside = (setpoint_stamps > start + 0.5) & (setpoint_stamps < start + DURATION - 0.5)
    reference = curve.evaluate(setpoint_stamps[inside] - start, 2)
    assert np.sum(inside) > 50
    assert np.median(np.linalg.norm(acceleration[inside] - reference, axis=1)) < 0.1


def test_clock_ticks_follow_the_bag_time_at_the_rate(ros, tmp_path):
    t0 = 1000.0
    bag_path = tmp_path / 'flight'
    write_flight(bag_path, t0)
    clock = ros.collect(Clock, CLOCK_TOPIC, CLOCK_QOS)
    with open_bag(bag_path) as bag:
        replayer = Replayer(ros.node('replayer'), bag, rate=2.0, clock=50.0, start=1.0,
                            duration=2.0, topics=[topics.uwb_pose(DRONE)])
        replayer.prepare()
        ros.wait_for(lambda: replayer.clock_publisher.get_subscription_count() > 0, 30,
                     'the test to subscribe to /clock')
        replayer.start()
        ros.wait_for(lambda: not replayer._thread.is_alive(), 30, 'the replay to end')
        ros.spin_for(0.3)
        result = replayer.result
        replayer.close()
    ticks = np.array([stamp_seconds(m.clock) for m in clock])
    # 2 s of bag at rate 2: 1 s of wall time, 50 ticks a second of wall time
    assert 30 <= result.clock_ticks <= 70 and len(ticks) >= 0.8 * result.clock_ticks
    assert np.all(np.diff(ticks) >= 0)
    assert ticks[0] >= t0 + 1.0 and ticks[-1] <= t0 + 3.0 and ticks[-1] > t0 + 2.8
    # each tick advances the bag time by about rate / clock rate = 0.04 s
    assert np.median(np.diff(ticks)) == pytest.approx(0.04, abs=0.01)


def test_clock_option_errors(ros, tmp_path):
    bag_path = tmp_path / 'flight'
    write_flight(bag_path, 1000.0)
    with open_bag(bag_path) as bag:
        with pytest.raises(ValueError, match='clock must be a positive rate'):
            Replayer(ros.node('replayer'), bag, clock=0.0)
