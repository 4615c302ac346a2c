#!/usr/bin/env python3
"""Drive 6, 50 and 100 simulated vehicles through one mavlink_bridge process at 50 Hz.

Three processes per team size:

- the bridge under test (``mavlink_bridge`` executable, one process for the whole team);
- the vehicles: this script with ``--vehicles``, a ``flight_sim.simulator.TeamSimulator``
  without ROS that timestamps every SET_POSITION_TARGET_LOCAL_NED it receives;
- this script: it takes the team off through the bridge's services, then publishes one
  AccelStamped per drone at 50 Hz (a small alternating acceleration whose value encodes a
  sequence number), and afterwards matches what the vehicles received.

Printed per team size: the achieved setpoint rate per vehicle (distinct setpoints that reached
the vehicle per second; the bridge's floor repeats are not counted), the share of published
setpoints delivered, the bridge's CPU share (user + system time over wall time, in % of one
core), and the setpoint-to-vehicle latency (publish -> received by the vehicle: DDS, the
bridge, UDP). The peer run: the same vehicles fed straight from this process with pymavlink
(no ROS, no bridge), the floor of what the link itself costs; ``latency ratio`` is the bridge's
median latency over the direct one.

``--take-rates 0 200`` runs each size with the bridge's ``setpoint_take_rate`` 0 (the executor
calls one callback per setpoint, the former way) and 200 Hz (a timer takes the queued
setpoints), one after the other in the same run; ``load avg`` is the 1-minute load average at
the end of each run.

``--baseline REF`` runs, for each size and take rate, the bridge of git ``REF`` (its package's
modules extracted by ``bench/_baseline.py``, with this tree's ``formation_core``) right before
this tree's, and prints the ratios; ``--repeat K`` measures the whole sequence K times.
``--py-spy FILE`` records the bridge with py-spy during the measured phase (collapsed stacks,
one file per run). ``--pieces`` measures the CPU per message of the hot-path pieces in this
process instead (the node's: setpoint take, Odometry, logging; with ``--link`` the MAVLink
side: telemetry read and handled, setpoint framed and sent, over UDP), this tree against
``--baseline``.

Usage: ``tools/with_env python bench/mavlink_bridge_bench.py [--sizes 6 50 100]
[--duration 10] [--take-rates 0 200] [--no-direct] [--baseline main] [--repeat 1]
[--profile-bridge FILE] [--py-spy FILE] [--pieces [--link]]``.
"""

import argparse
import importlib
import json
import math
import os
import select
import signal
import subprocess
import sys
import tempfile
import time

RATE = 50.0
#: Write a cProfile of the bridge process here (``--profile-bridge``).
PROFILE = None
#: Record the bridge with py-spy during the measured phase into this file (``--py-spy``).
PY_SPY = None
STEP = 1e-5          # acceleration quantum that carries the sequence number, m/s^2


def encode(seq):
    """Sequence number -> a small acceleration (alternating sign, |a| <= 0.05 m/s^2)."""
    sign = 1.0 if seq % 2 else -1.0
    return sign * (1 + (seq // 2) % 5000) * STEP


def decode(value):
    magnitude = int(round(abs(value) / STEP)) - 1
    return 2 * magnitude + (1 if value > 0 else 0)


def cpu_seconds(pid):
    """User + system CPU time of a process so far, s (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


# --- the vehicles process -----------------------------------------------------------------
def run_vehicles(args):
    """Simulate the team until SIGINT; write what the vehicles received to ``args.out``."""
    from flight_sim.autopilot import AutopilotConfig
    from flight_sim.dynamics import DynamicsConfig
    from flight_sim.simulator import default_homes, TeamSimulator

    ports = [int(p) for p in args.ports.split(',')]
    n = len(ports)
    received = []

    from formation_core import mavlink as mav
    # acceleration setpoints, with a heading (the bridge holds the vehicle's yaw) or without
    accelerations = (mav.ACCELERATION_ONLY, mav.ACCELERATION_YAW)

    def on_setpoint(vehicle, msg, now, accepted):
        if msg.type_mask in accelerations:
            received.append((time.time(), vehicle.autopilot.index, msg.afy))

    sim = TeamSimulator([f'd{i}' for i in range(n)], [f'udpin:127.0.0.1:{p}' for p in ports],
                        range(1, n + 1), default_homes(n, columns=10), time.monotonic(),
                        autopilot=AutopilotConfig(ready_delay=0.0, disarm_delay=0.0,
                                                  takeoff_speed=1.0),
                        dynamics=DynamicsConfig(downwash_accel=0.0), on_setpoint=on_setpoint)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    fds = [v.fileno for v in sim.vehicles]
    period = 1.0 / args.physics_rate
    next_step = time.monotonic()
    while not stop:
        now = time.monotonic()
        if now >= next_step:
            sim.step(now)
            next_step = max(next_step + period, now)
            continue
        try:
            ready, _, _ = select.select(fds, [], [], next_step - now)
        except InterruptedError:
            continue
        if ready:
            sim.receive(time.monotonic())
    with open(args.out, 'w') as stream:
        json.dump(received, stream)
    sim.close()


# --- the measuring process ------------------------------------------------------------------
def start_vehicles(ports, out, physics_rate):
    return subprocess.Popen([sys.executable, __file__, '--vehicles', '--ports',
                             ','.join(map(str, ports)), '--out', out,
                             '--physics-rate', str(physics_rate)], start_new_session=True)


def stop(process, timeout=20.0):
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGINT)
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()


def latencies(sent, out, duration):
    """Match sent (time, drone, seq) with received; return (per-vehicle rate, delivered, ms)."""
    with open(out) as stream:
        received = json.load(stream)
    first = {}
    for t, drone, value in received:
        key = (drone, decode(value))
        if key not in first:
            first[key] = t
    delays = [first[(d, s)] - t for t, d, s in sent if (d, s) in first]
    n = len({d for _, d, _ in sent})
    rate = len(delays) / n / duration
    return rate, len(delays) / max(len(sent), 1), sorted(1000.0 * x for x in delays)


def percentile(values, q):
    if not values:
        return math.nan
    return values[min(len(values) - 1, int(q * len(values)))]


def take_off(node, executor, n, timeout):
    """Mode, arm and take off every drone through the bridge; wait until all accept."""
    from formation_core import topics
    from formation_msgs.msg import VehicleState
    from formation_msgs.srv import Takeoff
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_srvs.srv import SetBool, Trigger

    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    states = {}
    for i in range(n):
        node.create_subscription(VehicleState, topics.mavlink_state(f'd{i}'),
                                 lambda msg, i=i: states.__setitem__(i, msg), qos)
    deadline = time.monotonic() + timeout

    def spin_until(predicate, what):
        while not predicate():
            if time.monotonic() > deadline:
                raise SystemExit(f'bench: timed out waiting for {what}')
            executor.spin_once(timeout_sec=0.02)

    spin_until(lambda: len(states) == n and all(s.connected for s in states.values()),
               'every vehicle to connect')
    steps = [(Trigger, topics.mode_service, Trigger.Request()),
             (SetBool, topics.arm_service, SetBool.Request(data=True)),
             (Takeoff, topics.takeoff_service, Takeoff.Request(altitude=1.0))]
    for srv_type, name, request in steps:
        clients = [node.create_client(srv_type, name(f'd{i}')) for i in range(n)]
        spin_until(lambda: all(c.service_is_ready() for c in clients), 'the services')
        futures = [c.call_async(request) for c in clients]
        spin_until(lambda: all(f.done() for f in futures), f'{name("*")} answers')
        failed = [f.result().message for f in futures if not f.result().success]
        if failed:
            raise SystemExit(f'bench: {len(failed)} calls failed, e.g. {failed[0]}')
        for client in clients:
            node.destroy_client(client)
    spin_until(lambda: all(s.accepting_setpoints for s in states.values()),
               'every vehicle to accept setpoints')


def publish_phase(node, executor, n, duration):
    """Publish one setpoint per drone at RATE for ``duration``; return [(t, drone, seq)]."""
    from formation_core import topics
    from geometry_msgs.msg import AccelStamped
    from rclpy.qos import qos_profile_sensor_data

    publishers = [node.create_publisher(AccelStamped, topics.setpoint_accel(f'd{i}'),
                                        qos_profile_sensor_data) for i in range(n)]
    executor.spin_once(timeout_sec=0.5)
    sent = []
    seq = 0
    start = time.monotonic()
    tick = start
    msg = AccelStamped()
    msg.header.frame_id = 'world'
    while tick < start + duration:
        value = encode(seq)
        msg.accel.linear.x = value
        msg.header.stamp = node.get_clock().now().to_msg()
        for i, publisher in enumerate(publishers):
            sent.append((time.time(), i, seq))
            publisher.publish(msg)
        seq += 1
        tick += 1.0 / RATE
        while (wait := tick - time.monotonic()) > 0:
            executor.spin_once(timeout_sec=wait)
    return sent


def direct_phase(ports, duration):
    """The peer: pymavlink straight to the vehicles, no ROS, no bridge."""
    from formation_core import mavlink as mav
    from formation_core.mavlink import mavlink

    links = [mav.open_connection(f'udpout:127.0.0.1:{p}', 254, 190) for p in ports]
    sent = []
    seq = 0
    start = time.monotonic()
    tick = start
    try:
        while tick < start + duration:
            value = encode(seq)
            for i, link in enumerate(links):
                sent.append((time.time(), i, seq))
                link.mav.set_position_target_local_ned_send(
                    0, i + 1, 1, mavlink.MAV_FRAME_LOCAL_NED, mav.ACCELERATION_ONLY,
                    0, 0, 0, 0, 0, 0, 0.0, value, 0.0, 0, 0)
            seq += 1
            tick += 1.0 / RATE
            time.sleep(max(0.0, tick - time.monotonic()))
    finally:
        for link in links:
            link.close()
    return sent


def bridge_command(baseline=None):
    """The command that runs the bridge: the installed executable, or the package's modules
    at the git ref ``baseline`` (extracted by ``bench/_baseline.py`` as
    ``mavlink_bridge_baseline``, run with the current ``formation_core``)."""
    from formation_testing.processes import executable
    if baseline is None:
        return [sys.executable, executable('mavlink_bridge', 'mavlink_bridge')]
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import _baseline
    root = _baseline.extract(baseline, 'src/mavlink_bridge/mavlink_bridge',
                             'mavlink_bridge_baseline', pattern=r'\bmavlink_bridge(?=\.)')
    return [sys.executable, '-c', f'import sys; sys.path.insert(0, {root!r}); '
            'from mavlink_bridge_baseline.bridge_node import main; sys.exit(main())']


def link_costs(n, baseline='main', rounds=50):
    """CPU per message of the link's MAVLink work, this tree's ``VehicleLink`` against
    ``baseline``'s (git ref), in this process (``time.thread_time``), over real UDP:

    - telemetry read: ``n`` links (``udpin``) each get one vehicle's second of telemetry
      as ``flight_sim`` streams it to the bridge (HEARTBEAT, 10 LOCAL_POSITION_NED and
      10 ATTITUDE, 2 each of EXTENDED_SYS_STATE, SYS_STATUS, EKF_STATUS_REPORT,
      GPS_RAW_INT, 1 POSITION_TARGET_LOCAL_NED and BATTERY_STATUS: 31 datagrams) per
      round; ``poll`` reads and handles them (receive, parse, handlers);
    - the same with 31 more datagrams per round of messages the bridge does not read
      (RAW_IMU, VFR_HUD, SERVO_OUTPUT_RAW..., as an ArduPilot ``SRn_*`` stream sends them);
    - setpoint sent: ``offer_setpoint`` on a link that accepts (ENU -> NED, the stream rule,
      SET_POSITION_TARGET_LOCAL_NED framed and sent).

    Returns {piece: (baseline us, this tree us)}.
    """
    import socket
    from formation_core import mavlink as mav
    from formation_core.mavlink import mavlink
    from formation_testing.isolation import free_udp_ports
    from mavlink_bridge.link import VehicleLink

    root = bridge_command(baseline)[2].split("'")[1]      # extracted there
    sys.path.insert(0, root)
    old_link = importlib.import_module('mavlink_bridge_baseline.link').VehicleLink

    class Frames:
        def __init__(self):
            self.frames = []

        def write(self, data):
            self.frames.append(bytes(data))

    def telemetry(sysid, extra):
        sink = Frames()
        tx = mavlink.MAVLink(sink, sysid, 1)
        tx.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                          217, 4, mavlink.MAV_STATE_ACTIVE)
        for k in range(10):
            tx.local_position_ned_send(k, 1.0, 2.0, -1.5, 0.1, -0.2, 0.0)
            tx.attitude_send(k, 0.01, -0.02, 0.5, 0.0, 0.01, 0.02)
        for _ in range(2):
            tx.extended_sys_state_send(0, mavlink.MAV_LANDED_STATE_IN_AIR)
            tx.sys_status_send(0x10000000, 0x10000000, 0x10000000, 500, 12000, -1, 80,
                               0, 0, 0, 0, 0, 0)
            tx.ekf_status_report_send(0x33f, 0.1, 0.1, 0.1, 0.1, 0.0)
            tx.gps_raw_int_send(0, 0, 0, 0, 0, 65535, 65535, 0, 65535, 0)
        tx.position_target_local_ned_send(0, 1, 0x83f, 0, 0, 0, 0, 0, 0, 0.1, 0.2, 0.3,
                                          0, 0)
        tx.battery_status_send(0, 0, 0, 2500, [4000] * 3 + [65535] * 7, -1, -1, -1, 80)
        for k in range(extra):
            (tx.raw_imu_send(k, 1, 2, 3, 4, 5, 6, 7, 8, 9) if k % 3 == 0 else
             tx.vfr_hud_send(1.0, 1.0, 90, 50, 1.5, 0.1) if k % 3 == 1 else
             tx.servo_output_raw_send(k, 0, 1500, 1500, 1500, 1500, 0, 0, 0, 0))
        return sink.frames

    results = {}
    for piece, extra in (('read', 0), ('read ignored', 31)):
        cost = {}
        for label, cls in (('old', old_link), ('new', VehicleLink)):
            ports = free_udp_ports(n)
            links = [cls(f'd{i}', f'udpin:127.0.0.1:{p}', i + 1) for i, p in enumerate(ports)]
            datagrams = [telemetry(i + 1, extra) for i in range(n)]
            sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sender.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 22)
            now = time.monotonic()
            for link in links:
                link.open(now)
                link.connection.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            cpu, count = 0.0, 0
            for _ in range(rounds):
                for port, frames in zip(ports, datagrams):
                    for frame in frames:
                        sender.sendto(frame, ('127.0.0.1', port))
                time.sleep(0.002)
                start = time.thread_time()
                for link in links:
                    link.poll(time.monotonic())
                cpu += time.thread_time() - start
                count += sum(len(f) for f in datagrams)
            received = sum(link.counts['received'] for link in links)
            for link in links:
                link.close()
            sender.close()
            if received < 0.9 * rounds * n * 31:
                raise SystemExit(f'bench: only {received} of {rounds * n * 31} telemetry '
                                 f'messages read ({label})')
            cost[label] = 1e6 * cpu / count
        results[piece] = (cost['old'], cost['new'])
    cost = {}
    for label, cls in (('old', old_link), ('new', VehicleLink)):
        sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sink.bind(('127.0.0.1', 0))
        link = cls('d0', f'udpout:127.0.0.1:{sink.getsockname()[1]}', 1)
        link.open(time.monotonic())
        link.connected, link.armed, link.takeoff_done = True, True, True
        link.autopilot, link.mode = mav.AUTOPILOT_ARDUPILOT, 'GUIDED'
        link.landed_state, link.heading = mavlink.MAV_LANDED_STATE_IN_AIR, 0.3
        cpu, count = 0.0, 0
        for k in range(rounds * n):
            start = time.thread_time()
            link.offer_setpoint((0.001 * (k % 7), 0.02, -0.01), time.monotonic())
            cpu += time.thread_time() - start
            count += 1
            if k % 50 == 0:
                try:
                    while sink.recv(512, socket.MSG_DONTWAIT):
                        pass
                except BlockingIOError:
                    pass
        if link.counts['setpoints_sent'] != count:
            raise SystemExit(f'bench: {label} link sent {link.counts["setpoints_sent"]} of '
                             f'{count} setpoints')
        link.close()
        sink.close()
        cost[label] = 1e6 * cpu / count
    results['send'] = (cost['old'], cost['new'])
    return results


def piece_costs(n, baseline='main', rounds=100):
    """CPU per message of the bridge's hot-path pieces, this tree against ``baseline``
    (git ref), in this process (``time.thread_time``: less sensitive to the machine's load
    than the rates). A bridge node of ``n`` vehicles (no vehicle behind the links, its timers
    cancelled) and a node publishing one AccelStamped per drone per round:

    - setpoint take: this tree's ``_take_setpoints`` (serialized, ``formation_core.cdr``)
      against taking AccelStamped objects from a second set of subscriptions on the same
      topics and ``_on_setpoint`` on each (the object path, the checks unchanged); no vehicle
      accepts, so nothing is sent (the send is unchanged);
    - Odometry: this tree's ``_publish_odom`` (serialized) against the baseline's (a reused
      Odometry object), a subscriber matched;
    - a link event logged (a warning): this tree's ``_log_events`` against the baseline's
      (rclpy's logger), stderr sent to /dev/null meanwhile.

    Returns {piece: (baseline us, this tree us)}.
    """
    import types
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from formation_core import ros, topics
    from geometry_msgs.msg import AccelStamped
    from mavlink_bridge.bridge_node import MavlinkBridge
    from nav_msgs.msg import Odometry

    root = bridge_command(baseline)[2].split("'")[1]      # extracted there
    sys.path.insert(0, root)
    old = importlib.import_module('mavlink_bridge_baseline.bridge_node').MavlinkBridge
    context = rclpy.context.Context()
    rclpy.init(args=['--ros-args', '--log-level', 'warn'], context=context)
    results = {}
    try:
        from formation_testing.isolation import free_udp_ports
        names = [f'p{i}' for i in range(n)]
        bridge = MavlinkBridge(context=context, parameter_overrides=[
            Parameter('drones', value=names),
            Parameter('urls', value=[f'udpout:127.0.0.1:{p}' for p in free_udp_ports(n)])])
        for timer in (bridge.io_timer, bridge.setpoint_timer, bridge.state_timer):
            timer.cancel()
        source = rclpy.create_node('bench_pieces', context=context)
        group = ros.TakenInTimer()
        publishers = [source.create_publisher(AccelStamped, topics.setpoint_accel(d),
                                              ros.SENSOR) for d in names]
        objects = [source.create_subscription(AccelStamped, topics.setpoint_accel(d), len,
                                              ros.SENSOR, callback_group=group)
                   for d in names]
        for d in names:
            source.create_subscription(Odometry, topics.mavlink_odom(d), len, ros.SENSOR,
                                       raw=True, callback_group=group)
        executor = SingleThreadedExecutor(context=context)
        for node in (bridge, source):
            executor.add_node(node)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        for link in bridge.links:
            t = link.telemetry
            t.position, t.velocity = (1.0, 2.0, 3.0), (0.1, -0.2, 0.3)
            t.attitude, t.rates = (0.01, -0.02, 1.0), (0.0, 0.1, 0.2)
        shim = types.SimpleNamespace(
            _odom=[Odometry(child_frame_id=f'{d}/base_link') for d in names],
            get_clock=bridge.get_clock, odom_publishers=bridge.odom_publishers,
            get_logger=bridge.get_logger, links=bridge.links,
            _publish_state=lambda *a: None)
        for msg in shim._odom:
            msg.header.frame_id = topics.WORLD_FRAME
        cost = {key: 0.0 for key in ('take new', 'take old', 'odom new', 'odom old',
                                     'log new', 'log old')}
        counts = dict.fromkeys(cost, 0)
        msg = AccelStamped()
        msg.header.frame_id = topics.WORLD_FRAME
        devnull = os.open(os.devnull, os.O_WRONLY)
        for k in range(rounds):
            msg.header.stamp = source.get_clock().now().to_msg()
            msg.accel.linear.x = 0.001 * k
            for publisher in publishers:
                publisher.publish(msg)
            end = time.monotonic() + 0.01
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.002)
            cpu = time.thread_time()
            bridge._take_setpoints()
            cost['take new'] += time.thread_time() - cpu
            cpu = time.thread_time()
            for link, subscription in zip(bridge.links, objects):
                taken = subscription.handle.take_message(AccelStamped, False)
                while taken is not None:
                    bridge._on_setpoint(link, taken[0])
                    taken = subscription.handle.take_message(AccelStamped, False)
            cost['take old'] += time.thread_time() - cpu
            for key, function, owner in (('odom new', MavlinkBridge._publish_odom, bridge),
                                         ('odom old', old._publish_odom, shim)):
                cpu = time.thread_time()
                for index, link in enumerate(bridge.links):
                    function(owner, index, link)
                cost[key] += time.thread_time() - cpu
            if k % 10 == 0:
                saved = os.dup(2)
                os.dup2(devnull, 2)
                try:
                    for key, function, owner in (('log new', MavlinkBridge._log_events, bridge),
                                                 ('log old', old._log_events, shim)):
                        cpu = time.thread_time()
                        for link in bridge.links:
                            link.events = [('warn', f'bench warning {k}')]
                            function(owner, link)
                        cost[key] += time.thread_time() - cpu
                        counts[key] += n
                finally:
                    os.dup2(saved, 2)
                    os.close(saved)
            for key in ('take new', 'take old', 'odom new', 'odom old'):
                counts[key] += n
        os.close(devnull)
        for node in (bridge, source):
            executor.remove_node(node)
        bridge.destroy_node()
        source.destroy_node()
        executor.shutdown(timeout_sec=1.0)
    finally:
        rclpy.try_shutdown(context=context)
    for piece in ('take', 'odom', 'log'):
        results[piece] = tuple(1e6 * cost[f'{piece} {w}'] / max(counts[f'{piece} {w}'], 1)
                               for w in ('old', 'new'))
    return results


def bench_size(n, duration, workdir, take_rate=200.0, direct=True, baseline=None):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from formation_testing.isolation import free_udp_ports

    ports = free_udp_ports(n)
    out = os.path.join(workdir, f'vehicles-{n}.json')
    params = os.path.join(workdir, f'bridge-{n}.yaml')
    with open(params, 'w') as stream:
        json.dump({'mavlink_bridge': {'ros__parameters': {
            'drones': [f'd{i}' for i in range(n)],
            'urls': [f'udpout:127.0.0.1:{p}' for p in ports],
            'command_timeout': 10.0, 'setpoint_take_rate': take_rate}}}, stream)  # JSON: YAML
    vehicles = start_vehicles(ports, out, physics_rate=50.0)
    profile = ['-m', 'cProfile', '-o', PROFILE] if PROFILE else []
    command = bridge_command(baseline)
    bridge = subprocess.Popen([command[0], *profile, *command[1:], '--ros-args',
                               '--params-file', params, '--log-level', 'warn'],
                              start_new_session=True, stdout=subprocess.DEVNULL)
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(f'bench_{n}', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        take_off(node, executor, n, timeout=120.0 + n)
        spy = None
        if PY_SPY:
            spy = subprocess.Popen(['py-spy', 'record', '-p', str(bridge.pid), '-d',
                                    str(int(duration)), '-r', '100', '-f', 'raw', '-o',
                                    f'{PY_SPY}.{n}.{take_rate:g}'], stdout=subprocess.DEVNULL)
        cpu0, wall0 = cpu_seconds(bridge.pid), time.monotonic()
        vehicles_cpu0, own_cpu0 = cpu_seconds(vehicles.pid), time.process_time()
        sent = publish_phase(node, executor, n, duration)
        wall = time.monotonic() - wall0
        bridge_cpu = (cpu_seconds(bridge.pid) - cpu0) / wall
        vehicles_cpu = (cpu_seconds(vehicles.pid) - vehicles_cpu0) / wall
        publisher_cpu = (time.process_time() - own_cpu0) / wall
        executor.spin_once(timeout_sec=0.5)
        if spy is not None:
            spy.wait(timeout=30.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        stop(bridge)
        stop(vehicles)
    rate, delivered, ms = latencies(sent, out, duration)
    result = {'n': n, 'take_rate': take_rate, 'version': baseline or 'this tree',
              'rate': rate, 'delivered': delivered,
              'bridge_cpu': bridge_cpu, 'vehicles_cpu': vehicles_cpu,
              'publisher_cpu': publisher_cpu, 'p50': percentile(ms, 0.5),
              'p95': percentile(ms, 0.95), 'max': ms[-1] if ms else math.nan,
              'direct_p50': math.nan, 'load': os.getloadavg()[0]}
    if not direct:
        return result

    # the peer: the same vehicles, fed directly (they are fresh: setpoints count on arrival);
    # new ports, since the machine may have handed the old ones out meanwhile
    ports = free_udp_ports(n)
    out_direct = os.path.join(workdir, f'direct-{n}.json')
    vehicles = start_vehicles(ports, out_direct, physics_rate=50.0)
    time.sleep(1.0)
    try:
        sent_direct = direct_phase(ports, min(duration, 5.0))
    finally:
        time.sleep(0.3)
        stop(vehicles)
    _, _, direct_ms = latencies(sent_direct, out_direct, min(duration, 5.0))
    result['direct_p50'] = percentile(direct_ms, 0.5)
    return result


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[6, 50, 100])
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--vehicles', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--ports', help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    parser.add_argument('--physics-rate', type=float, default=50.0, help=argparse.SUPPRESS)
    parser.add_argument('--take-rates', type=float, nargs='+', default=[200.0],
                        help="the bridge's setpoint_take_rate, Hz, one run each per size "
                             '(0: one executor callback per setpoint, the former way)')
    parser.add_argument('--no-direct', action='store_true', help='skip the pymavlink peer')
    parser.add_argument('--baseline', metavar='REF',
                        help='also run the bridge of git REF (e.g. main) right before this '
                             "tree's, for each size and take rate, and print the ratios")
    parser.add_argument('--repeat', type=int, default=1, help='rounds of the whole sequence')
    parser.add_argument('--pieces', action='store_true',
                        help='only the CPU per message of the hot-path pieces, this tree '
                             'against --baseline (default main), in this process')
    parser.add_argument('--link', action='store_true',
                        help='with --pieces: the MAVLink side (telemetry read, setpoint sent) '
                             "of this tree's VehicleLink against --baseline's, over UDP")
    parser.add_argument('--profile-bridge', metavar='FILE',
                        help='write a cProfile of the bridge process to FILE')
    parser.add_argument('--py-spy', metavar='FILE',
                        help='record the bridge with py-spy (pip install py-spy) during the '
                             'measured phase: FILE.<vehicles>.<take rate>, collapsed stacks')
    args = parser.parse_args(argv)
    global PROFILE, PY_SPY
    PROFILE, PY_SPY = args.profile_bridge, args.py_spy
    if args.vehicles:
        return run_vehicles(args)
    if any(n < 1 for n in args.sizes) or not args.duration > 0:
        parser.error('sizes must be >= 1 and duration > 0')
    from formation_testing.isolation import isolate
    isolate()
    if args.pieces:
        baseline = args.baseline or 'main'
        print(f'| vehicles | piece | {baseline} (us per message) | this tree (us) | ratio | '
              'load avg |')
        print('| --- | --- | --- | --- | --- | --- |')
        labels = {'take': 'setpoint taken and checked', 'odom': 'Odometry built and published',
                  'log': 'link event logged (warning)',
                  'read': 'telemetry read and handled (flight_sim streams)',
                  'read ignored': 'the same + as many ignored messages (per message)',
                  'send': 'setpoint converted, framed and sent'}
        for n in args.sizes:
            costs = link_costs(n, baseline) if args.link else piece_costs(n, baseline)
            for piece, (old, new) in costs.items():
                print(f'| {n} | {labels[piece]} | {old:.1f} | {new:.1f} | {old / new:.1f} | '
                      f'{os.getloadavg()[0]:.1f} |', flush=True)
        return 0
    results = []
    with tempfile.TemporaryDirectory(prefix='mavlink-bench-') as workdir:
        for _ in range(args.repeat):
            for n in args.sizes:
                for index, take_rate in enumerate(args.take_rates):
                    for baseline in ([args.baseline] if args.baseline else []) + [None]:
                        print(f'bench: {n} vehicles, setpoint_take_rate {take_rate:g}, '
                              f'{baseline or "this tree"} ...', flush=True)
                        results.append(bench_size(
                            n, args.duration, workdir, take_rate,
                            direct=not args.no_direct and index == 0 and baseline is None,
                            baseline=baseline))
    load = ', '.join(f'{x:.1f}' for x in os.getloadavg())
    print(f'\nsetpoints published at {RATE:g} Hz per vehicle for {args.duration:g} s, one bridge '
          f'process, {os.cpu_count()} cores, load average {load}\n')
    header = ('vehicles', 'bridge', 'take rate Hz', 'load avg', 'rate/vehicle Hz', 'delivered',
              'bridge CPU %core', 'vehicles CPU %core', 'publisher CPU %core',
              'latency p50 ms', 'p95 ms', 'max ms',
              'direct p50 ms', 'latency ratio')
    print(' | '.join(header))
    print(' | '.join('---' for _ in header))
    for r in results:
        print(f"{r['n']} | {r['version']} | {r['take_rate']:g} | {r['load']:.1f} | "
              f"{r['rate']:.1f} | "
              f"{100 * r['delivered']:.1f}% | "
              f"{100 * r['bridge_cpu']:.0f} | {100 * r['vehicles_cpu']:.0f} | "
              f"{100 * r['publisher_cpu']:.0f} | {r['p50']:.1f} | "
              f"{r['p95']:.1f} | {r['max']:.0f} | {r['direct_p50']:.2f} | "
              f"{r['p50'] / r['direct_p50']:.0f}x")
    if args.baseline:
        print(f'\nthis tree against {args.baseline}, each pair measured one after the other:\n')
        print('vehicles | take rate Hz | delivered, this / baseline | bridge CPU per delivered '
              'setpoint, baseline / this | latency p50, baseline / this | p95, baseline / this')
        print('--- | --- | --- | --- | --- | ---')
        for old, new in zip(results[0::2], results[1::2]):
            cost_old = old['bridge_cpu'] / max(old['rate'], 1e-9)
            cost_new = new['bridge_cpu'] / max(new['rate'], 1e-9)
            print(f"{new['n']} | {new['take_rate']:g} | "
                  f"{new['delivered'] / max(old['delivered'], 1e-9):.2f} | "
                  f"{cost_old / cost_new:.2f} | {old['p50'] / new['p50']:.2f} | "
                  f"{old['p95'] / new['p95']:.2f}")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
