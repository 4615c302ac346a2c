"""Bridge and simulator over real loopback UDP: commands, setpoints, streaming, holds."""

import math
import time

from formation_core import mavlink as mav
from formation_core import topics
from formation_core.mavlink import mavlink
from formation_core.ned import enu_euler_to_ned, euler_from_quaternion
from formation_msgs.msg import VehicleState
from mavlink_bridge.link import VELOCITY_ACCELERATION_YAW
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data


def test_arm_mode_takeoff_land(ros, rig):
    r = rig()
    odom = ros.collect(Odometry, topics.mavlink_odom('d0'), qos_profile_sensor_data)
    r.wait_state(lambda s: s.connected, what='connection')
    state = r.state()
    assert state.autopilot == VehicleState.AUTOPILOT_ARDUPILOT and state.sysid == 1
    assert state.mode == 'STABILIZE' and not state.armed and not state.accepting_setpoints
    assert state.landed_state == VehicleState.LANDED_STATE_ON_GROUND

    response = r.call('mode')
    assert response.success and 'GUIDED' in response.message and 'ACCEPTED' in response.message
    response = r.call('arm', data=True)
    assert response.success and 'heartbeat says armed' in response.message
    assert r.vehicle().autopilot.armed
    response = r.call('takeoff', altitude=0.7)
    assert response.success and 'NAV_TAKEOFF: ACCEPTED' in response.message
    r.wait_state(lambda s: s.accepting_setpoints, what='accepting setpoints')
    state = r.state()
    assert state.setpoint_mode and state.armed and state.mode == 'GUIDED'
    assert state.landed_state == VehicleState.LANDED_STATE_IN_AIR
    assert r.position()[2] == pytest.approx(0.7, abs=0.06)

    # telemetry: LOCAL_POSITION_NED and ATTITUDE in ENU, comparable with the truth
    ros.spin_for(0.3)
    last = odom[-1]
    assert last.header.frame_id == topics.WORLD_FRAME
    p = last.pose.pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], r.position(), atol=0.05)
    q = last.pose.pose.orientation
    roll, pitch, yaw = euler_from_quaternion((q.x, q.y, q.z, q.w))
    assert yaw == pytest.approx(0.0, abs=1e-3) and abs(roll) < 0.05 and abs(pitch) < 0.05

    response = r.call('land')
    assert response.success and 'NAV_LAND: ACCEPTED' in response.message
    r.wait_state(lambda s: s.landed_state == VehicleState.LANDED_STATE_ON_GROUND and not s.armed,
                 timeout=20.0, what='landed and disarmed')
    assert r.position()[2] == pytest.approx(0.0)
    assert not r.state().accepting_setpoints


def test_an_enu_setpoint_moves_the_vehicle_the_right_way(rig, recorder):
    r = rig()
    r.fly()
    log = recorder(r.vehicle())
    start_time, start = time.monotonic(), r.position()
    r.stream((0.6, 0.0, 0.0), 1.0)                   # east
    moved = r.position() - start
    assert moved[0] > 0.12 and abs(moved[1]) < 0.03 and abs(moved[2]) < 0.1
    sent = log.since(start_time, mav.ACCELERATION_YAW)
    assert sent and sent[-1].coordinate_frame == 1       # MAV_FRAME_LOCAL_NED
    assert (sent[-1].afx, sent[-1].afy, sent[-1].afz) == pytest.approx((0.0, 0.6, 0.0))
    start = r.position()
    r.stream((0.0, -0.6, 0.5), 1.0)                  # south and up
    moved = r.position() - start
    assert moved[1] < -0.05 and moved[2] > 0.05
    assert (log.received[-1][1].afx, log.received[-1][1].afz) == pytest.approx((-0.6, -0.5))
    state = r.state()
    assert state.accepting_setpoints and not state.holding


def test_stream_rate_follows_the_controller_with_a_2_hz_floor(rig, recorder):
    r = rig(bridge={'setpoint_timeout': 6.0, 'min_setpoint_rate': 2.0})
    r.fly()
    log = recorder(r.vehicle())
    start = time.monotonic()
    r.stream((0.0, 0.0, 0.0), 2.0, rate=25.0)
    fast = len(log.since(start))
    assert 30 <= fast <= 60                                # ~25 Hz
    start = time.monotonic()
    r.stream((0.0, 0.0, 0.0), 5.0, rate=0.2)              # one setpoint in 5 s
    slow = log.since(start)
    assert {m.type_mask for m in slow} == {mav.ACCELERATION_YAW}       # fresh: no brake
    # the bridge's send times (time_boot_ms, ms): padded to above 2 Hz, no gap over ~0.5 s
    sent = np.array([m.time_boot_ms for m in slow]) * 1e-3
    gaps = np.diff(sent)
    assert len(gaps) >= 8
    assert len(gaps) / (sent[-1] - sent[0]) > 2.0, gaps
    assert gaps.max() <= 0.52, gaps                        # 0.5 s + timer lateness
    assert np.median(gaps) < 0.5, gaps


def test_setpoint_silence_sends_a_hold_instead_of_the_stale_acceleration(rig, recorder):
    r = rig(bridge={'setpoint_timeout': 0.4})
    r.fly()
    log = recorder(r.vehicle())
    r.stream((0.0, 0.8, 0.0), 1.0)
    silence = time.monotonic()
    r.wait_state(lambda s: s.holding, what='the hold')
    assert 'hold' in r.state().message
    r.ros.wait_for(lambda: log.since(silence, mav.VELOCITY_YAW), 3.0, 'the brake')
    brake = log.since(silence, mav.VELOCITY_YAW)[0]
    assert (brake.vx, brake.vy, brake.vz) == (0.0, 0.0, 0.0)
    assert not log.since(silence + 0.45, mav.ACCELERATION_YAW)
    assert time.monotonic() - silence < 2.0
    r.ros.spin_for(2.0)
    # braked and held; ArduPilot alone would have kept accelerating for GUID_TIMEOUT (3 s)
    assert np.linalg.norm(r.velocity()) < 0.1
    assert len(log.since(silence + 1.0, mav.VELOCITY_YAW)) >= 3       # the floor keeps going
    r.stream((0.0, 0.0, 0.0), 0.3)
    r.wait_state(lambda s: not s.holding, what='setpoints resumed')


def test_non_finite_and_wrong_frame_setpoints_are_rejected_and_never_sent(rig, recorder):
    r = rig()
    r.fly()
    log = recorder(r.vehicle())
    start = time.monotonic()
    r.stream((math.nan, 0.0, 0.0), 0.4)
    r.stream((0.0, math.inf, 0.0), 0.2)
    r.stream((1.0, 0.0, 0.0), 0.2, frame='map')
    before = r.link().counts['setpoints_rejected']
    for _ in range(10):
        # bytes that are no AccelStamped, published serialized: the take timer reads setpoints
        # with formation_core.cdr, which refuses them
        r.publishers['d0'].publish(b'\x00\x01\x00\x00' + bytes(8))
        r.ros.spin_for(0.02)
    assert r.link().counts['setpoints_rejected'] - before >= 8
    assert not log.since(start, mav.ACCELERATION_YAW)
    assert all(math.isfinite(v) for m in log.since(start)
               for v in (m.afx, m.afy, m.afz, m.vx, m.vy, m.vz))
    link = r.link()
    assert link.counts['setpoints_rejected'] >= 20
    r.wait_state(lambda s: 'rejected' in s.message or s.holding, what='the rejection')
    assert r.link().stream.holding                         # nothing valid: it holds


def test_setpoints_are_not_forwarded_before_the_vehicle_flies(rig, recorder):
    r = rig()
    r.wait_state(lambda s: s.connected, what='connection')
    log = recorder(r.vehicle())
    r.stream((0.0, 0.0, 2.0), 0.5)
    assert not log.received and r.link().counts['setpoints_dropped'] >= 10
    assert r.position()[2] == 0.0


def test_refusals_name_the_reason(rig):
    r = rig(bridge={'command_timeout': 1.0})
    r.wait_state(lambda s: s.connected, what='connection')
    response = r.call('takeoff', altitude=-1.0)
    assert not response.success and 'altitude must be' in response.message
    response = r.call('takeoff', altitude=1.0)
    assert not response.success and 'not armed' in response.message
    response = r.call('arm', data=False)
    assert response.success                                 # already disarmed
    response = r.call('arm', data=True)                      # ArduPilot arms in GUIDED
    assert not response.success and 'vehicle is in STABILIZE, not GUIDED' in response.message
    assert 'call set_setpoint_mode first' in response.message
    assert not r.vehicle().autopilot.armed


def _fall_back(r, mode):
    """Put the simulated vehicle in ``mode`` behind the bridge's back (a boot or failsafe)."""
    pilot = r.vehicle().autopilot
    pilot.set_mode(mode, r.sim.time, r.position(), r.velocity())
    r.wait_state(lambda s: s.mode == mode, what=mode)


def test_a_mode_lost_at_boot_is_reasserted_once_then_refused(rig):
    r = rig(sim={'boot_time': 3.0}, bridge={'command_timeout': 2.0})
    r.wait_state(lambda s: s.connected, what='connection')
    response = r.call('mode')                 # while it boots: ACKed, then lost
    assert response.success and 'ACCEPTED' in response.message
    r.ros.wait_for(lambda: r.vehicle().autopilot._booted, 10.0, 'ArduPilot Ready')
    r.wait_state(lambda s: s.mode == 'STABILIZE' and s.ready, what='back in STABILIZE')
    response = r.call('arm', data=True)
    assert response.success, response.message
    assert 'GUIDED re-asserted: the vehicle had fallen back to STABILIZE' in response.message
    assert r.vehicle().autopilot.mode == 'GUIDED' and r.vehicle().autopilot.armed
    _fall_back(r, 'STABILIZE')                # once is all it gets
    response = r.call('takeoff', altitude=1.0)
    assert not response.success and 'fell back again' in response.message
    assert r.vehicle().autopilot.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND


def test_a_failsafe_mode_is_never_left_automatically(rig):
    r = rig(bridge={'command_timeout': 2.0})
    r.fly()
    _fall_back(r, 'LAND')                     # e.g. the EKF or GCS failsafe
    r.wait_state(lambda s: s.landed_state == VehicleState.LANDED_STATE_ON_GROUND and
                 not s.armed, timeout=20.0, what='landed')
    assert r.state().mode == 'LAND' and not r.state().accepting_setpoints
    response = r.call('arm', data=True)
    assert not response.success and 'vehicle is in LAND, not GUIDED' in response.message
    assert 'call set_setpoint_mode' in response.message
    assert r.call('mode').success             # the operator's explicit choice
    assert r.call('arm', data=True).success


def test_disarm_in_the_air_is_refused_by_the_vehicle(rig):
    r = rig()
    r.fly()
    response = r.call('arm', data=False)
    assert not response.success and 'FAILED' in response.message
    assert r.state().armed


def test_px4_gets_offboard_with_a_prestream_and_amsl_takeoff(rig, recorder):
    r = rig(sim={'autopilot': 'px4', 'home_amsl': 250.0})
    r.wait_state(lambda s: s.connected and s.autopilot == VehicleState.AUTOPILOT_PX4,
                 what='a PX4 heartbeat')
    log = recorder(r.vehicle())
    r.fly(altitude=0.8)
    assert r.state().mode == 'OFFBOARD'
    # 250.8 m AMSL asked; PX4 ends its takeoff within its acceptance radius, short of it
    assert 0.8 - 0.45 < r.position()[2] < 0.8 - 0.1
    assert log.since(0.0, mav.VELOCITY_YAW)                     # streamed before the switch
    r.ros.spin_for(2.5)                                         # > COM_OF_LOSS_T: stays
    assert r.state().mode == 'OFFBOARD' and r.vehicle().autopilot.mode == 'OFFBOARD'
    start = r.position()
    r.stream((0.0, 0.5, 0.0), 1.0)
    assert r.position()[1] - start[1] > 0.1


def test_px4_asked_for_offboard_on_the_ground_enters_it_after_its_takeoff(rig, recorder):
    # the supervisor's order (ArduPilot's): mode, arm, takeoff
    r = rig(sim={'autopilot': 'px4'})
    r.wait_state(lambda s: s.ready and s.autopilot == VehicleState.AUTOPILOT_PX4,
                 what='a ready PX4')
    response = r.call('mode')
    assert response.success and 'once its takeoff is over' in response.message
    r.ros.spin_for(1.5)
    assert r.vehicle().autopilot.mode == 'LOITER'     # not OFFBOARD on the ground
    assert r.call('arm', data=True).success
    assert r.call('takeoff', altitude=0.8).success
    r.wait_state(lambda s: s.accepting_setpoints, timeout=20.0, what='accepting setpoints')
    assert r.state().mode == 'OFFBOARD'
    r.wait_message('OFFBOARD after takeoff: DO_SET_MODE: ACCEPTED')
    start = r.position()
    r.stream((0.5, 0.0, 0.0), 1.0)
    assert r.position()[0] - start[0] > 0.1


def test_px4_gets_each_acceleration_with_its_integral_as_velocity_target(rig, recorder):
    r = rig(sim={'autopilot': 'px4'})
    r.wait_state(lambda s: s.autopilot == VehicleState.AUTOPILOT_PX4, what='a PX4 heartbeat')
    log = recorder(r.vehicle())
    r.fly(altitude=0.8)
    start = time.monotonic()
    r.stream((0.0, 0.5, 0.0), 1.5)                              # ENU north: NED x
    sent = [(t, m) for t, m in log.received
            if t >= start and m.type_mask == VELOCITY_ACCELERATION_YAW]
    assert len(sent) > 40 and not log.since(start, mav.ACCELERATION_YAW)
    assert all((m.afx, m.afy, m.afz) == (0.5, 0.0, 0.0) for _, m in sent)
    # the velocity target grows at the acceleration sent (its integral), from the vehicle's
    # own velocity (hovering), and the vehicle's velocity loop follows it
    (t0, first), (t1, last) = sent[0], sent[-1]
    assert abs(first.vx) < 0.1 and abs(first.vy) < 0.1 and abs(first.vz) < 0.1
    assert (last.vx - first.vx) / (t1 - t0) == pytest.approx(0.5, abs=0.1)
    assert (last.vy, last.vz) == pytest.approx((first.vy, first.vz), abs=1e-6)
    assert r.velocity()[1] == pytest.approx(last.vx, abs=0.2)
    # the brake restarts the integral: after it, from the vehicle's velocity again
    silence = time.monotonic()
    r.wait_state(lambda s: s.holding, what='the hold')
    r.ros.spin_for(2.0)
    assert np.linalg.norm(r.velocity()) < 0.1
    resumed = time.monotonic()
    r.stream((0.0, 0.0, 0.2), 0.3)
    again = log.since(resumed, VELOCITY_ACCELERATION_YAW)
    assert again and abs(again[0].vx) < 0.1 and abs(again[0].vz) < 0.1
    assert log.since(silence, mav.VELOCITY_YAW)


def test_px4_setpoints_acceleration_sends_acceleration_only(rig, recorder):
    r = rig(sim={'autopilot': 'px4'}, bridge={'px4_setpoints': 'acceleration'})
    r.wait_state(lambda s: s.autopilot == VehicleState.AUTOPILOT_PX4, what='a PX4 heartbeat')
    log = recorder(r.vehicle())
    r.fly(altitude=0.8)
    start = time.monotonic()
    r.stream((0.0, 0.5, 0.0), 0.5)
    assert len(log.since(start, mav.ACCELERATION_YAW)) > 10
    assert not log.since(start, VELOCITY_ACCELERATION_YAW)


def test_the_px4_velocity_target_stays_on_a_leash_of_the_vehicles_velocity():
    from mavlink_bridge.link import LinkConfig, VehicleLink
    link = VehicleLink('d', 'udpout:127.0.0.1:9', 1, LinkConfig(px4_velocity_leash=0.5))
    link.telemetry.velocity = np.array([0.0, 0.2, 0.0])           # ENU: 0.2 m/s north
    link.telemetry.stamp = 10.0
    # starts at the vehicle's velocity (NED)
    assert link._px4_velocity_target(np.array([1.0, 0.0, 0.0]), 10.0) == \
        pytest.approx([0.2, 0.0, 0.0])
    # the previous acceleration acted for 0.1 s
    assert link._px4_velocity_target(np.array([0.0, 0.0, 0.0]), 10.1) == \
        pytest.approx([0.3, 0.0, 0.0])
    # a vehicle that does not follow: the target stays within 0.5 m/s of its velocity
    link._px4_velocity_target(np.array([2.0, 0.0, -2.0]), 10.2)
    target = link._px4_velocity_target(np.array([2.0, 0.0, -2.0]), 10.6)
    assert target == pytest.approx([0.7, 0.0, -0.5])
    # a gap is integrated for at most setpoint_timeout (0.5 s), without telemetry unleashed
    link.telemetry.stamp = None
    assert link._px4_velocity_target(np.zeros(3), 13.0) == pytest.approx([1.7, 0.0, -1.5])


def test_a_vehicle_that_never_answers_blocks_nothing(ros, rig, recorder):
    # d1's link goes to a port where a mute "vehicle" only sends heartbeats
    r = rig(n=2, start_bridge=False)
    mute = r.vehicle('d1')
    mute.autopilot.mode = 'GUIDED'                            # armable as it stands
    mute.autopilot.command = lambda *args: None               # swallows every command
    mute.connection.mav.command_ack_send = lambda *args, **kwargs: None
    r.start_bridge(command_timeout=3.0)
    r.fly('d0')
    r.wait_state(lambda s: s.connected, 'd1', what='the mute vehicle')
    log = recorder(r.vehicle('d0'))
    client_future = ros.helper.create_client(
        __import__('std_srvs.srv', fromlist=['SetBool']).SetBool, topics.arm_service('d1'))
    ros.wait_for(client_future.service_is_ready, 5.0, 'the arm service')
    pending = client_future.call_async(
        __import__('std_srvs.srv', fromlist=['SetBool']).SetBool.Request(data=True))
    start = time.monotonic()
    r.stream((0.3, 0.0, 0.0), 1.5, drone='d0')
    assert not pending.done()                                 # still waiting for its ACK...
    assert len(log.since(start, mav.ACCELERATION_YAW)) >= 30   # ...while d0 is served
    ros.wait_for(pending.done, 10.0, 'the timeout of the mute arm')
    result = pending.result()
    assert not result.success and 'no COMMAND_ACK within 3 s' in result.message
    assert time.monotonic() - start < 4.5


def test_malformed_traffic_to_the_bridge_is_counted_and_survived(rig):
    import socket
    r = rig()
    r.wait_state(lambda s: s.connected, what='connection')
    address = r.link().connection.port.getsockname()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rogue:
        for _ in range(5):
            rogue.sendto(b'\xfd\x09garbage that is not MAVLink', address)
    r.wait_message('malformed')
    assert r.link().counts['bad_data'] >= 5
    response = r.call('mode')
    assert response.success


def test_another_vehicle_on_the_link_is_reported_and_ignored(rig):
    r = rig(start_bridge=False)
    r.start_bridge(sysids=[7])
    r.wait_message('another vehicle (sysid 1)')
    assert not r.state().connected
    response = r.call('arm', data=True)
    assert not response.success and 'no heartbeat from sysid 7' in response.message


def test_duplicate_sysids_on_one_link_are_reported(rig):
    # two simulated vehicles with sysid 1 send to the one port the bridge listens on
    r = rig(n=2, start_bridge=False)
    port = r.ports[0]
    r.sim_node.sim.close()
    from flight_sim.simulator import TeamSimulator
    r.sim_node.sim = TeamSimulator(['d0', 'd1'], [f'udpout:127.0.0.1:{port}'] * 2, [1, 1],
                                   [[1.0, 2.0, 0.0], [3.0, 2.0, 0.0]], time.monotonic())
    r.bridge_parameters.update(drones=['d0'], urls=[f'udpin:127.0.0.1:{port}'])
    r.start_bridge()
    r.wait_message('duplicate sysid 1')
    assert r.link().duplicate


def test_arming_waits_for_the_ekf_within_the_timeout(rig):
    from rclpy.parameter import Parameter
    r = rig(sim={'ready_delay': 4.0}, bridge={'command_timeout': 1.0})
    r.wait_state(lambda s: s.connected, what='connection')
    assert r.call('mode').success
    r.ros.wait_for(lambda: r.link().ready(time.monotonic()) is False and r.link().ekf_flags,
                   5.0, 'the EKF report')
    response = r.call('arm', data=True)
    assert not response.success and 'not ready to fly after waiting 1 s' in response.message
    # the autopilot's own reason (the pre-arm bit is reported: the EKF flags are not judged)
    assert 'PreArm: ' in response.message and not r.vehicle().autopilot.armed
    assert 'EKF flags' not in response.message
    assert r.bridge.set_parameters([Parameter('command_timeout', value=6.0)])[0].successful
    ready_at = r.vehicle().autopilot.start + 4.0              # the simulator's clock
    response = r.call('arm', data=True)
    assert response.success, response.message
    assert r.link().ready(time.monotonic()) and time.monotonic() >= ready_at   # it waited
    assert 'not checked' not in response.message


def _ned_yaw(enu_yaw):
    return enu_euler_to_ned(0.0, 0.0, enu_yaw)[2]


def test_setpoints_and_the_brake_hold_the_heading_the_vehicle_had(rig, recorder):
    r = rig(sim={'yaws': [0.7]}, bridge={'setpoint_timeout': 0.4})
    r.fly()
    log = recorder(r.vehicle())
    start = time.monotonic()
    r.stream((0.0, 0.9, 0.0), 2.0)                   # north, fast: ArduPilot would face north
    assert r.velocity()[1] > 0.8
    sent = log.since(start)
    assert {m.type_mask for m in sent} <= {mav.ACCELERATION_YAW, mav.VELOCITY_YAW}
    assert len(log.since(start, mav.ACCELERATION_YAW)) > 50
    assert all(m.yaw == pytest.approx(_ned_yaw(0.7), abs=1e-6) for m in sent)
    assert r.vehicle().autopilot.yaw == pytest.approx(0.7, abs=1e-6)     # the nose stayed
    silence = time.monotonic()
    r.wait_state(lambda s: s.holding, what='the hold')
    r.ros.wait_for(lambda: log.since(silence, mav.VELOCITY_YAW), 3.0, 'the brake')
    r.ros.spin_for(1.0)
    brakes = log.since(silence, mav.VELOCITY_YAW)
    assert all(m.yaw == pytest.approx(_ned_yaw(0.7), abs=1e-6) for m in brakes)
    assert r.vehicle().autopilot.yaw == pytest.approx(0.7, abs=1e-6)


def test_a_configured_yaw_is_what_the_vehicle_turns_to(rig, recorder):
    r = rig(sim={'yaws': [0.2]}, bridge={'yaws': [1.2]})
    odom = r.ros.collect(Odometry, topics.mavlink_odom('d0'), qos_profile_sensor_data)
    r.fly()
    r.wait_message('heading held at 68.8 deg ENU (configured)', timeout=3.0)
    log = recorder(r.vehicle())
    r.stream((0.0, 0.0, 0.0), 2.0)                    # 1 rad at 60 deg/s: about 1 s
    assert all(m.yaw == pytest.approx(_ned_yaw(1.2)) for m in log.since(0.0))
    assert r.vehicle().autopilot.yaw == pytest.approx(1.2, abs=1e-6)
    q = odom[-1].pose.pose.orientation                   # and ATTITUDE says so
    assert euler_from_quaternion((q.x, q.y, q.z, q.w))[2] == pytest.approx(1.2, abs=0.02)


@pytest.mark.parametrize('lacking', [['SYS_STATUS', 'EKF_STATUS_REPORT'],
                                     ['SYS_STATUS', 'EKF_STATUS_REPORT', 'GPS_RAW_INT']])
def test_readiness_never_reported_is_waited_for_then_named_in_the_reply(rig, lacking):
    # without the pre-arm bit (no SYS_STATUS) the bridge falls back to EKF_STATUS_REPORT and
    # GPS_RAW_INT; one of them never coming is waited for during the grace period
    r = rig(start_bridge=False)
    vehicle = r.vehicle()
    for name in lacking:                  # a vehicle that has no such message at all
        msgid = getattr(mavlink, f'MAVLINK_MSG_ID_{name}')
        del vehicle.defaults[msgid], vehicle.intervals[msgid]
    r.start_bridge(readiness_grace=1.5)
    r.wait_state(lambda s: s.connected, what='connection')
    assert r.call('mode').success
    response = r.call('arm', data=True)
    assert response.success, response.message
    assert time.monotonic() - r.link().connected_since >= 1.5     # it waited for the grace
    missing = ' or '.join(lacking[1:])
    assert (f'readiness not checked: no {missing} from the vehicle within 1.5 s of connecting'
            in response.message)
    if len(lacking) == 1:
        assert r.link().gps_fix == mav.GPS_FIX_REQUIRED


def test_readiness_messages_are_requested_and_gps_without_a_fix_is_not_ready(rig):
    r = rig(start_bridge=False, sim={'ready_delay': 0.0})
    vehicle = r.vehicle()
    vehicle.intervals[mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT] = None    # not streamed
    vehicle.intervals[mavlink.MAVLINK_MSG_ID_GPS_RAW_INT] = None          # unless asked
    vehicle.intervals[mavlink.MAVLINK_MSG_ID_SYS_STATUS] = None
    vehicle.autopilot.gps_fix = lambda now: mavlink.GPS_FIX_TYPE_NO_GPS
    # ARMING_CHECK 0: the pre-arm bit is present but not enabled, so the bridge falls back to
    # its EKF and GPS rule
    vehicle.autopilot.prearm_checks_enabled = lambda: False
    r.start_bridge(command_timeout=1.0)
    r.wait_state(lambda s: s.connected, what='connection')
    assert r.call('mode').success
    r.ros.wait_for(lambda: r.link().gps_fix is not None and r.link().ekf_flags is not None
                   and r.link().sys_status_seen, 5.0,
                   'the requested SYS_STATUS, EKF_STATUS_REPORT and GPS_RAW_INT')
    assert r.link().prearm is None and mav.ekf_ready(r.link().ekf_flags)
    response = r.call('arm', data=True)
    assert not response.success, response.message
    assert 'GPS fix type 0 (need >= 3)' in response.message and not vehicle.autopilot.armed
