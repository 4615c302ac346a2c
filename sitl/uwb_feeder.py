"""A UWB stand-in for SITL: SITL's own truth published as the drone's UWB pose.

Connects to an autopilot SITL on a MAVLink link of its own (not the bridge's), asks for its
truth at ``--rate``: ``SIM_STATE`` (message 108) from ArduPilot, ``HIL_STATE_QUATERNION``
(115) from PX4 (its SIH simulator's ground truth, ``vehicle_global_position_groundtruth``
and ``vehicle_local_position_groundtruth``, not the EKF's estimate), told apart by
``HEARTBEAT.autopilot``. It converts the truth to the team's world frame (ENU, m) around a
fixed reference (the SITL ``--home`` at ``--ref``), and publishes, per sample:

- ``/<drone>/uwb/pose`` (geometry_msgs/PoseStamped, frame ``world``, sensor-data QoS): the
  position plus Gaussian noise of ``--noise`` m per axis, for ``mavlink_bridge`` to forward
  to the autopilot and for the controller to fly by, as a UWB system would;
- ``/<drone>/ground_truth/odom`` (nav_msgs/Odometry, world ENU velocity, no noise): the
  truth, which the recorder keeps and the report judges tracking against.

Every sample is also appended to ``--log`` as CSV (``t,x,y,z,vx,vy,vz,armed,prearm``:
ROS time s, world ENU, the vehicle's HEARTBEAT armed flag and SYS_STATUS pre-arm bit on this
link), so a test can judge the flight with SITL's own truth. Exits on SIGINT/SIGTERM, and by
itself when no truth arrived for ``--silence`` s (SITL gone).

No part of ``make test``: used by ``sitl/test_sitl.py`` (``make sitl-test``).
"""

import argparse
import math
import os
import signal
import sys
import time

#: MAV_SYS_STATUS_PREARM_CHECK
PREARM_BIT = 0x10000000
#: mean Earth radius, m (the small-area local frame of the feeder)
EARTH_RADIUS = 6371000.0
#: the truth message per autopilot (HEARTBEAT.autopilot): PX4 (12) HIL_STATE_QUATERNION
TRUTH_MESSAGES = {12: 115}
#: ArduPilot (and any other): SIM_STATE
DEFAULT_TRUTH = 108


def local_enu(lat, lon, alt, home):
    """East, north, up of ``(lat, lon, alt)`` (deg, deg, m) from ``home`` (same units), m."""
    lat0, lon0, alt0 = home
    north = math.radians(lat - lat0) * EARTH_RADIUS
    east = math.radians(lon - lon0) * EARTH_RADIUS * math.cos(math.radians(lat0))
    return east, north, alt - alt0


def _arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--url', default='tcp:127.0.0.1:5760')
    parser.add_argument('--drone', default='drone_0')
    parser.add_argument('--home', required=True,
                        help='lat,lon,alt of the SITL --home (deg, deg, m AMSL)')
    parser.add_argument('--ref', default='3.5,8.0,0.0',
                        help='world ENU position of the home, m')
    parser.add_argument('--noise', type=float, default=0.1, help='UWB noise, m (1 sigma)')
    parser.add_argument('--rate', type=float, default=50.0, help='truth rate, Hz')
    parser.add_argument('--silence', type=float, default=10.0,
                        help='exit after this long without the truth, s')
    parser.add_argument('--log', default='', help='CSV of every sample')
    parser.add_argument('--source-system', type=int, default=250,
                        help="own MAVLink sysid (not the bridge's 255: it is no GCS)")
    parser.add_argument('--seed', type=int, default=0)
    return parser.parse_args(argv)


def main(argv=None):
    args = _arguments(sys.argv[1:] if argv is None else argv)
    home = [float(v) for v in args.home.split(',')]
    ref = [float(v) for v in args.ref.split(',')]
    if len(home) != 3 or len(ref) != 3:
        print('uwb_feeder: --home and --ref take three numbers', file=sys.stderr)
        return 2
    os.environ.setdefault('MAVLINK20', '1')
    import numpy as np
    from pymavlink import mavutil
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    from rclpy.signals import SignalHandlerOptions

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append('SIGTERM'))
    rng = np.random.default_rng(args.seed)
    link = None
    deadline = time.monotonic() + 60.0
    while link is None:   # SITL's port may not be listening yet
        try:
            link = mavutil.mavlink_connection(args.url, source_system=args.source_system,
                                              source_component=191, dialect='ardupilotmega',
                                              autoreconnect=False)
        except OSError as error:
            if time.monotonic() > deadline:
                print(f'uwb_feeder: cannot connect to {args.url}: {error}', file=sys.stderr)
                return 1
            time.sleep(0.5)
    # pymavlink meets a closed TCP peer with "EOF on TCP socket" and a reconnect, in a tight
    # loop, instead of an error: take the first EOF as the end
    closed = []
    link.handle_eof = lambda: closed.append(True)
    # no rclpy signal handlers: SIGTERM / SIGINT end the loop here, then rclpy is shut down
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('uwb_feeder')
    pose_pub = node.create_publisher(PoseStamped, f'/{args.drone}/uwb/pose',
                                     qos_profile_sensor_data)
    truth_pub = node.create_publisher(Odometry, f'/{args.drone}/ground_truth/odom',
                                      qos_profile_sensor_data)
    log = open(args.log, 'a', buffering=1) if args.log else None
    if log is not None and log.tell() == 0:
        log.write('t,x,y,z,vx,vy,vz,armed,prearm\n')
    target, armed, prearm, truth_id, px4 = None, 0, -1, DEFAULT_TRUTH, False
    last_sample = time.monotonic()
    next_request = 0.0
    samples = 0
    try:
        while not stop:
            now = time.monotonic()
            if now - last_sample > args.silence:
                print(f'uwb_feeder: no truth (message {truth_id}) for {args.silence:.0f} s: '
                      'SITL gone?', file=sys.stderr)
                return 1
            if now >= next_request:
                next_request = now + 2.0
                link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                        mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                if target is not None and (samples == 0 or now - last_sample > 1.0):
                    # until the truth flows (and again after a reboot)
                    for msg_id, rate in ((truth_id, args.rate), (1, 2.0)):
                        link.mav.command_long_send(
                            target, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                            msg_id, 1e6 / rate, 0, 0, 0, 0, 0)
            msg = link.recv_match(blocking=True, timeout=0.1)
            if closed:
                print('uwb_feeder: SITL closed the link', file=sys.stderr)
                return 1
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == 'HEARTBEAT' and msg.get_srcComponent() == 1 and \
                    msg.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
                if target is None:
                    target = msg.get_srcSystem()
                    truth_id = TRUTH_MESSAGES.get(msg.autopilot, DEFAULT_TRUTH)
                    px4 = msg.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
                    next_request = 0.0
                armed = int(bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
            elif kind == 'SYS_STATUS':
                # PX4 sets the bit in health only (never in present)
                prearm = int(bool((px4 or msg.onboard_control_sensors_present & PREARM_BIT)
                                  and msg.onboard_control_sensors_health & PREARM_BIT))
            elif kind in ('SIM_STATE', 'HIL_STATE_QUATERNION'):
                if kind == 'SIM_STATE':
                    lat = msg.lat_int * 1e-7 if getattr(msg, 'lat_int', 0) else msg.lat
                    lon = msg.lon_int * 1e-7 if getattr(msg, 'lon_int', 0) else msg.lon
                    alt = msg.alt
                    velocity = np.array([msg.ve, msg.vn, -msg.vd])
                else:   # degE7, degE7, mm AMSL; cm/s NED
                    lat, lon, alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
                    velocity = np.array([msg.vy, msg.vx, -msg.vz]) * 0.01
                east, north, up = local_enu(lat, lon, alt, home)
                truth = np.array([ref[0] + east, ref[1] + north, ref[2] + up])
                stamp = node.get_clock().now()
                t = stamp.nanoseconds * 1e-9
                odom = Odometry()
                odom.header.stamp = stamp.to_msg()
                odom.header.frame_id = 'world'
                odom.child_frame_id = ''   # the twist is in the world frame
                odom.pose.pose.position.x, odom.pose.pose.position.y, \
                    odom.pose.pose.position.z = (float(v) for v in truth)
                odom.pose.pose.orientation.w = 1.0
                odom.twist.twist.linear.x, odom.twist.twist.linear.y, \
                    odom.twist.twist.linear.z = (float(v) for v in velocity)
                truth_pub.publish(odom)
                noisy = truth + rng.normal(0.0, args.noise, 3)
                pose = PoseStamped()
                pose.header = odom.header
                pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = \
                    (float(v) for v in noisy)
                pose.pose.orientation.w = 1.0
                pose_pub.publish(pose)
                if log is not None:
                    log.write(f'{t:.3f},{truth[0]:.4f},{truth[1]:.4f},{truth[2]:.4f},'
                              f'{velocity[0]:.3f},{velocity[1]:.3f},{velocity[2]:.3f},'
                              f'{armed},{prearm}\n')
                if samples == 0:
                    print(f'uwb_feeder: first {kind}: lat {lat:.7f} lon {lon:.7f} '
                          f'alt {alt:.2f} m -> world {truth.round(3).tolist()}',
                          flush=True)
                samples += 1
                last_sample = time.monotonic()
    except KeyboardInterrupt:
        pass
    finally:
        if log is not None:
            log.close()
        node.destroy_node()
        rclpy.try_shutdown()
        link.close()
    print(f'uwb_feeder: {samples} samples published', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
