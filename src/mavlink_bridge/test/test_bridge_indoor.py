"""Indoor autopilots through the bridge and flight_sim over loopback UDP: failsafe parameters,
the autopilot's own pre-arm state, external positions and the EKF origin (MAVLINK_NOTES)."""

import threading
import time

from formation_core import mavlink as mav
from formation_core.ned import enu_to_ned
from formation_msgs.msg import VehicleState
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data

ORIGIN = [47.397742, 8.545594, 488.0]          # deg, deg, m AMSL
POSE_TOPIC = '/d0/test/pose'


def _leave(r):
    """Run the bridge's exit (it waits for read-backs) while the simulator keeps spinning."""
    lines = []
    worker = threading.Thread(target=lambda: lines.extend(r.bridge.leave_vehicles()))
    worker.start()
    r.ros.wait_for(lambda: not worker.is_alive(), 10.0, 'leave_vehicles')
    return lines


def test_ardupilot_failsafes_are_set_read_back_reported_and_restored(rig):
    r = rig()
    params = r.vehicle().autopilot.params
    assert params['GUID_TIMEOUT'] == 3.0 and params['FS_GCS_ENABLE'] == 0
    r.wait_state(lambda s: s.failsafes_set, what='failsafes set')
    state = r.state()
    assert 'GUID_TIMEOUT=0.5 (was 3)' in state.failsafes
    assert 'FS_GCS_ENABLE=5 (was 0)' in state.failsafes
    assert 'FS_GCS_TIMEOUT=10 (was 5)' in state.failsafes
    assert 'MAV_GCS_SYSID=255' in state.failsafes
    assert params['GUID_TIMEOUT'] == 0.5 and params['FS_GCS_ENABLE'] == 5
    assert r.vehicle().counts['param_sets'] >= 2
    r.wait_state(lambda s: s.ready, what='ready')
    lines = _leave(r)                              # on the ground: restored
    assert any('failsafe parameters restored' in line and 'GUID_TIMEOUT=3' in line
               for line in lines), lines
    assert params['GUID_TIMEOUT'] == 3.0 and params['FS_GCS_ENABLE'] == 0


def test_failsafes_are_left_set_on_a_vehicle_in_the_air(rig):
    r = rig()
    r.fly()
    lines = _leave(r)
    assert any('in the air or armed: failsafe parameters left as set' in line
               for line in lines), lines
    assert r.vehicle().autopilot.params['GUID_TIMEOUT'] == 0.5


def test_px4_failsafes_are_set_with_its_integer_encoding(rig):
    r = rig(sim={'autopilot': 'px4'})
    r.wait_state(lambda s: s.failsafes_set, what='failsafes set')
    params = r.vehicle().autopilot.params
    assert params['COM_OF_LOSS_T'] == 0.5 and params['COM_OBL_RC_ACT'] == 5       # Hold
    assert params['NAV_DLL_ACT'] == 3 and params['COM_DL_LOSS_T'] == 10
    assert 'COM_OBL_RC_ACT=5 (was 0)' in r.state().failsafes


def test_failsafes_can_be_left_alone_or_changed(rig):
    r = rig(bridge={'guid_timeout': 0.8, 'fs_gcs_enable': -1})
    r.wait_state(lambda s: s.failsafes_set, what='failsafes set')
    params = r.vehicle().autopilot.params
    assert params['GUID_TIMEOUT'] == pytest.approx(0.8) and params['FS_GCS_ENABLE'] == 0
    assert 'FS_GCS_ENABLE' not in r.state().failsafes


def test_readiness_is_the_prearm_bit_with_the_autopilots_reason(rig):
    r = rig(sim={'ready_delay': 3.0})
    r.wait_state(lambda s: s.connected and 'PreArm: Gyros inconsistent' in s.not_ready_reason,
                 what='the PreArm reason')
    state = r.state()
    assert not state.ready and 'EKF flags' not in state.not_ready_reason
    r.wait_state(lambda s: s.ready, timeout=10.0, what='ready')
    assert r.link().prearm is True and r.state().not_ready_reason == ''
    state = r.state()
    assert 13.0 < state.battery_voltage < 17.0 and state.battery_remaining == 100


def test_px4_readiness_from_the_prearm_bit_and_hold_after_landing(rig):
    r = rig(sim={'autopilot': 'px4'})
    r.wait_state(lambda s: s.ready, what='ready')
    assert r.link().ekf_flags is None               # PX4 sends no EKF_STATUS_REPORT
    r.fly()
    assert r.state().mode == 'OFFBOARD'
    assert r.call('land').success
    r.wait_state(lambda s: s.landed_state == VehicleState.LANDED_STATE_ON_GROUND and
                 not s.armed, timeout=20.0, what='landed')
    # the intended mode OFFBOARD comes back on disarm; the bridge puts it in Hold
    r.wait_state(lambda s: s.mode == 'LOITER' and s.ready, timeout=8.0, what='LOITER')
    response = r.call('arm', data=True)
    assert response.success and 'readiness not checked' not in response.message


class PoseFeed:
    """Publishes the simulator's true position on POSE_TOPIC at ``rate`` while it spins."""

    def __init__(self, r, rate=100.0):
        self.r = r
        self.publisher = r.ros.publisher(PoseStamped, POSE_TOPIC, qos_profile_sensor_data)
        self.rate = rate

    def run(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = PoseStamped()
            msg.header.frame_id = 'world'
            msg.header.stamp = self.r.ros.helper.get_clock().now().to_msg()
            p = self.r.position()
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
            msg.pose.orientation.w = 1.0
            self.publisher.publish(msg)
            self.r.ros.spin_for(1.0 / self.rate)


def _indoor_rig(rig, **bridge):
    return rig(sim={'external_nav': [True], 'ekf_start_time': 2.5},
               bridge={'position_sources': ['uwb'], 'position_topics': [POSE_TOPIC],
                       'origin': ORIGIN, 'origin_retry': 0.5, **bridge})


def test_a_gps_less_vehicle_is_ready_only_once_poses_flow_and_the_origin_is_echoed(rig):
    r = _indoor_rig(rig)
    vehicle = r.vehicle()
    r.wait_state(lambda s: s.connected, what='connection')
    r.ros.spin_for(3.5)                                     # past the EKF start
    state = r.state()
    assert state.position_source == 'uwb' and not state.ready
    assert 'PreArm: Need Position Estimate' in state.not_ready_reason
    assert vehicle.counts['external_positions'] == 0
    # the origin was sent while the EKF started (lost), and is repeated until echoed
    assert vehicle.autopilot.counts['origin_lost'] >= 1
    assert vehicle.autopilot.origin is not None
    r.wait_state(lambda s: s.origin_set, what='the origin echoed')
    assert r.link().origin_attempts >= 2
    assert vehicle.autopilot.origin == mav.geodetic_to_mavlink(*ORIGIN)
    assert r.call('mode').success
    response = r.call('arm', data=True)
    assert not response.success and 'Need Position Estimate' in response.message
    feed = PoseFeed(r)
    feed.run(1.0)
    r.wait_state(lambda s: s.ready, what='ready with positions')
    assert r.state().poses_forwarded > 0
    assert r.call('arm', data=True).success


def test_a_gps_less_px4_is_not_ready_until_poses_flow_by_its_health_only_prearm_bit(rig):
    r = rig(sim={'autopilot': 'px4', 'external_nav': [True], 'ekf_start_time': 1.0},
            bridge={'position_sources': ['uwb'], 'position_topics': [POSE_TOPIC],
                    'origin': ORIGIN, 'origin_retry': 0.5})
    r.wait_state(lambda s: s.connected and s.autopilot == VehicleState.AUTOPILOT_PX4,
                 what='a PX4 heartbeat')
    r.ros.spin_for(2.0)
    # PX4 sets the pre-arm bit in health only (never present/enabled): still reported
    assert r.link().prearm is False and not r.state().ready
    response = r.call('arm', data=True)
    assert not response.success and 'not ready to fly' in response.message
    PoseFeed(r).run(1.5)
    r.wait_state(lambda s: s.ready, what='ready with positions')
    assert r.link().prearm is True and r.link().ekf_flags is None
    # ready only once the bit stayed set for px4_ready_settle (3 s): PX4's comes and goes
    assert time.monotonic() - r.link().prearm_since >= 3.0
    assert any('pre-arm checks passing for' in s.not_ready_reason and 'px4_ready_settle 3 s'
               in s.not_ready_reason for s in r.states['d0'])
    response = r.call('arm', data=True)
    assert response.success and 'readiness not checked' not in response.message, \
        response.message


def test_poses_are_forwarded_in_ned_at_most_50_hz(rig):
    r = _indoor_rig(rig)
    vehicle = r.vehicle()
    r.wait_state(lambda s: s.connected, what='connection')
    feed = PoseFeed(r, rate=150.0)
    feed.run(3.5)                                           # the EKF takes them after 2.5 s
    before, start = vehicle.counts['external_positions'], time.monotonic()
    dropped = vehicle.autopilot.counts['ext_nav_dropped']     # before the EKF started
    feed.run(2.0)
    rate = (vehicle.counts['external_positions'] - before) / (time.monotonic() - start)
    assert 30.0 < rate <= 52.0, rate
    assert r.link().counts['poses_skipped'] > 0
    assert vehicle.autopilot.counts['ext_nav_dropped'] == dropped   # none closer than 20 ms
    _, ned, _ = vehicle.last_external_position
    np.testing.assert_allclose(ned, enu_to_ned(r.position()), atol=1e-3)
    state = r.state()
    assert state.poses_forwarded >= 100 and state.last_pose_age < 0.5


def test_a_vehicle_with_its_own_position_gets_no_poses_and_no_origin(rig):
    r = rig(bridge={'origin': ORIGIN})
    r.wait_state(lambda s: s.ready, what='ready')
    r.ros.spin_for(1.0)
    vehicle = r.vehicle()
    assert vehicle.counts['external_positions'] == 0 and vehicle.counts['origins'] == 0
    assert r.state().position_source == 'vehicle' and not r.state().origin_set


def test_odometry_goes_out_in_the_frames_ardupilot_takes_with_a_body_velocity(rig):
    from nav_msgs.msg import Odometry
    r = rig(sim={'external_nav': [True], 'ekf_start_time': 0.5},
            bridge={'position_sources': ['odometry'], 'position_topics': [POSE_TOPIC],
                    'origin': ORIGIN})
    received = []
    vehicle = r.vehicle()
    handler = vehicle._handlers['ODOMETRY']
    vehicle._handlers = dict(vehicle._handlers, ODOMETRY=lambda v, msg, *rest: (
        received.append(msg), handler(v, msg, *rest)))
    publisher = r.ros.publisher(Odometry, POSE_TOPIC, qos_profile_sensor_data)
    r.wait_state(lambda s: s.connected, what='connection')
    r.ros.spin_for(1.0)                          # ATTITUDE: sent with each position

    def publish():
        msg = Odometry()
        msg.header.frame_id = 'world'
        msg.header.stamp = r.ros.helper.get_clock().now().to_msg()
        msg.pose.pose.position.x, msg.pose.pose.position.y = 1.0, 2.0
        msg.pose.pose.orientation.w = 1.0        # body = world: the twist is in ENU
        msg.twist.twist.linear.x = 0.3            # east
        publisher.publish(msg)

    r.ros.wait_for(lambda: publish() or received, 5.0, 'an ODOMETRY at the vehicle')
    msg = received[-1]
    assert msg.frame_id == mav.ODOMETRY_FRAME and msg.child_frame_id == mav.ODOMETRY_CHILD_FRAME
    assert (msg.x, msg.y, msg.z) == pytest.approx((2.0, 1.0, 0.0))          # NED
    # the velocity in the body frame (FRD) of the vehicle's own attitude (heading east)
    assert np.hypot(msg.vx, msg.vy) == pytest.approx(0.3, abs=1e-4) and msg.vz == 0.0
    assert msg.vx == pytest.approx(0.3, abs=0.02)          # heading east: forward
    assert vehicle.autopilot.counts['ext_nav'] >= 1 and vehicle.autopilot.ext_nav_velocity


def _silence(r):
    """The bridge stops dead (no brake, no goodbye): its node is no longer spun."""
    r.ros.executor.remove_node(r.bridge)
    return time.monotonic()


def test_px4_holds_by_itself_when_the_bridge_dies_in_offboard(rig):
    r = rig(sim={'autopilot': 'px4'})
    r.wait_state(lambda s: s.failsafes_set, what='failsafes set')
    r.fly()
    r.stream((0.4, 0.0, 0.0), 1.0)
    pilot = r.vehicle().autopilot
    dead = _silence(r)
    r.ros.wait_for(lambda: pilot.mode != 'OFFBOARD', 3.0, 'the offboard loss')
    assert time.monotonic() - dead < 1.2                 # COM_OF_LOSS_T 0.5 s
    assert pilot.mode == 'LOITER'                        # COM_OBL_RC_ACT 5: Hold, not Return
    r.ros.spin_for(2.0)
    assert np.linalg.norm(r.velocity()) < 0.1
    assert pilot.landed_state == VehicleState.LANDED_STATE_IN_AIR


def test_ardupilot_brakes_then_lands_on_the_gcs_failsafe_and_stays_in_land(rig):
    r = rig(bridge={'fs_gcs_timeout': 2.0})
    r.wait_state(lambda s: s.failsafes_set, what='failsafes set')
    r.fly()
    r.stream((0.4, 0.0, 0.0), 1.0)
    pilot = r.vehicle().autopilot
    _silence(r)
    r.ros.spin_for(0.95)              # the last heartbeat was at most 1 s before the silence
    assert pilot.mode == 'GUIDED' and np.linalg.norm(r.velocity()) < 0.5   # braking
    r.ros.wait_for(lambda: pilot.mode == 'LAND', 3.0, 'the GCS failsafe')
    assert 2.0 <= r.sim.time - pilot.gcs_last < 2.2       # FS_GCS_TIMEOUT after the last one
    r.ros.wait_for(lambda: not pilot.armed, 10.0, 'the landing')
    assert pilot.mode == 'LAND'
