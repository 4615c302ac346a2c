#!/usr/bin/env python3
"""CPU of the simulated team (``flight_sim.simulator.TeamSimulator``), this tree against an
earlier one, airborne at the 50-drone show's rates.

For each team size (10 and 50 by default) and each version (``--baseline REF``, default the
commit before the speed-up, loaded beside this tree by ``bench/_baseline.py`` as
``flight_sim_baseline``; ``formation_core`` is this tree's), one ``TeamSimulator`` of N
vehicles on real loopback UDP ports is driven by a ground station in this process: one
plain UDP socket per vehicle that sends what the bridge sends (a GCS HEARTBEAT at 1 Hz, the
bridge's MAV_CMD_SET_MESSAGE_INTERVAL requests: LOCAL_POSITION_NED and ATTITUDE at 10 Hz,
EXTENDED_SYS_STATE, SYS_STATUS, EKF_STATUS_REPORT and GPS_RAW_INT at 2 Hz,
POSITION_TARGET_LOCAL_NED and BATTERY_STATUS at 1 Hz; GUIDED, arm, takeoff to 1.5 m) and,
once every vehicle is in the air, one SET_POSITION_TARGET_LOCAL_NED per vehicle per physics
step (acceleration and yaw, ``ACCELERATION_YAW`` 0x083F, as the bridge sends them)
at ``--rate`` (50 Hz). It reads (and counts) the telemetry. The clock is simulated: each step
is 1 / rate s later than the last, so the run takes less wall time than it simulates, and the
figures are CPU time of the simulator's own calls only (``time.thread_time`` around them; the
ground station's work is not counted):

- ``step``: ``physics.advance`` (controllers, dynamics, every autopilot's logic) per step;
- ``telemetry``: sending what is due (``TeamSimulator.send``; the old one's loop of
  ``send_due`` over the vehicles), per simulated second;
- ``setpoint``: ``receive`` (reading and handling what arrived) per setpoint received;
- ``core``: all three at the rate, CPU seconds per simulated second (1.0 = one core).

With ``--repeat K`` the sequence runs K times, and the least CPU of each figure over the
rounds (the machine's load only adds) is printed at the end with its ratio.

Both versions get the same inputs; the script checks that they end in the same state
(positions and headings) and that the ground station received the same telemetry (the number
of messages of each kind and a digest of every frame's bytes). ``load avg`` is
the 1-minute load average when each size starts. ``--profile FILE`` writes a cProfile of this
tree's run of the largest size.

Usage: ``tools/with_env python bench/flight_sim_cost.py [--sizes 10 50] [--seconds 20]
[--baseline 9013459] [--rate 50] [--repeat 1] [--profile FILE] [--only-new]``. The figures
depend on the machine and its load; ``src/flight_sim/README.md`` records runs.
"""

import argparse
import collections
import hashlib
import importlib
import math
import os
import socket
import sys
import time

import numpy as np

import _baseline

BASELINE = '9013459'


def load(name):
    """The ``simulator``, ``autopilot`` and ``dynamics`` modules of package ``name``."""
    return tuple(importlib.import_module(f'{name}.{m}')
                 for m in ('simulator', 'autopilot', 'dynamics'))


class Station:
    """One plain UDP socket per vehicle, framing with pymavlink (not timed)."""

    def __init__(self, ports):
        from formation_core.mavlink import mavlink
        self.mavlink = mavlink
        self.socks = []
        for port in ports:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.connect(('127.0.0.1', port))
            sock.setblocking(False)
            self.socks.append(sock)
        self.frames = []
        self.encoder = mavlink.MAVLink(self, 255, 190)
        self.received = collections.Counter()
        self.digest = hashlib.sha1()        # of every frame received, in order per vehicle
        self.parser = mavlink.MAVLink(None, 255, 190)

    def write(self, data):
        self.frames.append(bytes(data))

    def send(self, i, make):
        """Frame with ``make(encoder)`` and send to vehicle ``i``."""
        make(self.encoder)
        frames, self.frames = self.frames, []
        for frame in frames:
            self.socks[i].send(frame)

    def drain(self, parse=False):
        for i, sock in enumerate(self.socks):
            while True:
                try:
                    data = sock.recv(4096)
                except (BlockingIOError, ConnectionRefusedError):
                    break
                if parse:
                    for msg in self.parser.parse_buffer(data) or ():
                        self.received[msg.get_type()] += 1
                        self.digest.update(b'%d:' % i + bytes(msg.get_msgbuf()))
                else:
                    self.received['datagrams'] += 1

    def close(self):
        for sock in self.socks:
            sock.close()


def request_telemetry(enc, sysid, mavlink):
    """What the bridge's ``VehicleLink._request_telemetry`` asks for (telemetry 10 Hz, state
    2 Hz)."""
    streams = [(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e5),
               (mavlink.MAVLINK_MSG_ID_ATTITUDE, 1e5),
               (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5e5),
               (mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 1e6),
               (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 5e5),
               (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 5e5),
               (mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, 5e5),
               (mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 1e6)]
    for msgid, interval in streams:
        enc.command_long_send(sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid,
                              interval, 0, 0, 0, 0, 0)
    enc.command_long_send(sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                          mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)


def run(package, n, seconds, rate, profile=None):
    """Fly ``n`` vehicles of ``package`` (module name) and measure; returns a dict."""
    from formation_core import mavlink as mav
    from formation_core.mavlink import mavlink
    from formation_testing.isolation import free_udp_ports
    simulator, autopilot, dynamics = load(package)
    ports = free_udp_ports(n)
    homes = simulator.default_homes(n, spacing=2.5, columns=10)
    clock = 1000.0
    period = 1.0 / rate
    sim = simulator.TeamSimulator(
        [f'drone_{i}' for i in range(n)], [f'udpin:127.0.0.1:{p}' for p in ports],
        range(1, n + 1), homes, clock,
        autopilot=autopilot.AutopilotConfig(ready_delay=0.0, disarm_delay=0.0,
                                            takeoff_speed=1.0))
    station = Station(ports)
    send_all = getattr(sim, 'send', None)

    def send(now):
        if send_all is not None:
            send_all(now)
            return
        physics = sim.physics
        for i, vehicle in enumerate(sim.vehicles):
            vehicle.send_due(now, physics.position[i], physics.velocity[i],
                             physics.attitude[i], physics.rates[i])

    def step(now):
        sim.receive(now)
        sim.physics.advance(now)
        send(now)

    def gcs_heartbeats():
        for i in range(n):
            station.send(i, lambda e: e.heartbeat_send(mavlink.MAV_TYPE_GCS,
                                                       mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    try:
        gcs_heartbeats()
        for i in range(n):
            station.send(i, lambda e, s=i + 1: request_telemetry(e, s, mavlink))
        for what in ('mode', 'arm', 'takeoff'):
            for i in range(n):
                s = i + 1
                if what == 'mode':
                    make = (lambda e, s=s: e.command_long_send(
                        s, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                        *mav.set_mode_params(mav.AUTOPILOT_ARDUPILOT, 'GUIDED'), 0, 0, 0, 0))
                elif what == 'arm':
                    make = (lambda e, s=s: e.command_long_send(
                        s, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
                else:
                    make = (lambda e, s=s: e.command_long_send(
                        s, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, math.nan, math.nan,
                        math.nan, 1.5))
                station.send(i, make)
            time.sleep(0.01)
            clock += period
            step(clock)
            station.drain()
        for k in range(int(10 * rate)):         # climb and settle (takeoff at 1 m/s)
            clock += period
            if k % int(rate) == 0:
                gcs_heartbeats()
            step(clock)
            station.drain()
            if all(v.autopilot.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
                   for v in sim.vehicles):
                break
        flying = sum(v.autopilot.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
                     for v in sim.vehicles)
        if flying != n:
            raise SystemExit(f'bench: {package}: only {flying} of {n} vehicles took off')
        station.drain()
        station.received.clear()
        cpu = {'receive': 0.0, 'advance': 0.0, 'send': 0.0}
        setpoints0 = sum(v.counts['setpoints_accepted'] for v in sim.vehicles)
        profiler = None
        if profile:
            import cProfile
            profiler = cProfile.Profile()
        steps = int(round(seconds * rate))
        tick = time.thread_time
        for k in range(steps):
            clock += period
            if k % int(rate) == 0:
                gcs_heartbeats()
            for i in range(n):
                ax = 0.2 * math.sin(0.5 * k * period + i)
                ay = 0.2 * math.cos(0.3 * k * period + 2 * i)
                station.send(i, lambda e, s=i + 1, ax=ax, ay=ay, y=0.3 * (i % 5):
                             e.set_position_target_local_ned_send(
                                 int(clock * 1000) & 0xFFFFFFFF, s, 1,
                                 mavlink.MAV_FRAME_LOCAL_NED, mav.ACCELERATION_YAW,
                                 0, 0, 0, 0, 0, 0, ax, ay, 0.0, y, 0))
            if profiler is not None:
                profiler.enable()
            start = tick()
            sim.receive(clock)
            middle = tick()
            sim.physics.advance(clock)
            after = tick()
            send(clock)
            end = tick()
            if profiler is not None:
                profiler.disable()
            cpu['receive'] += middle - start
            cpu['advance'] += after - middle
            cpu['send'] += end - after
            station.drain(parse=True)
        if profiler is not None:
            profiler.dump_stats(profile)
        setpoints = sum(v.counts['setpoints_accepted'] for v in sim.vehicles) - setpoints0
        if setpoints != steps * n:
            raise SystemExit(f'bench: {package}: {setpoints} of {steps * n} setpoints taken')
        return {'step_us': 1e6 * cpu['advance'] / steps,
                'telemetry_ms': 1e3 * cpu['send'] / seconds,
                'setpoint_us': 1e6 * cpu['receive'] / setpoints,
                'core': sum(cpu.values()) / seconds,
                'position': sim.position.copy(), 'yaw': sim.physics.yaw.copy(),
                'received': dict(station.received), 'digest': station.digest.hexdigest()}
    finally:
        station.close()
        sim.close()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[10, 50])
    parser.add_argument('--seconds', type=float, default=20.0, help='simulated, measured')
    parser.add_argument('--rate', type=float, default=50.0, help='physics and setpoints, Hz')
    parser.add_argument('--baseline', default=BASELINE, metavar='REF')
    parser.add_argument('--repeat', type=int, default=1)
    parser.add_argument('--profile', metavar='FILE')
    parser.add_argument('--only-new', action='store_true', help='skip the baseline')
    args = parser.parse_args(argv)
    if not args.only_new:
        root = _baseline.extract(args.baseline, 'src/flight_sim/flight_sim',
                                 'flight_sim_baseline')
        sys.path.insert(0, root)
    print(f'flight_sim CPU, airborne, {args.rate:g} Hz physics and setpoints, 10 Hz '
          f'telemetry asked, {args.seconds:g} s simulated; old = {args.baseline}')
    header = (f'{"size":>5} {"version":>8} {"step us":>8} {"telem ms/s":>10} '
              f'{"setpt us":>9} {"core":>6} {"load avg":>8}')
    print(header)
    keys = ('step_us', 'telemetry_ms', 'setpoint_us', 'core')
    best = {}
    for _ in range(args.repeat):
        for n in args.sizes:
            load_avg = os.getloadavg()[0]
            results = {}
            versions = [('new', 'flight_sim')] if args.only_new else \
                [('old', 'flight_sim_baseline'), ('new', 'flight_sim')]
            for label, package in versions:
                profile = args.profile if label == 'new' and n == max(args.sizes) else None
                results[label] = run(package, n, args.seconds, args.rate, profile)
                r = results[label]
                print_row(n, label, [r[k] for k in keys], load_avg)
                kept = best.setdefault((n, label), [math.inf] * len(keys))
                best[(n, label)] = [min(b, r[k]) for b, k in zip(kept, keys)]
            if len(results) == 2:
                old, new = results['old'], results['new']
                print_row(n, 'old/new', [old[k] / new[k] for k in keys])
                moved = float(np.max(np.abs(old['position'] - new['position'])))
                turned = float(np.max(np.abs(old['yaw'] - new['yaw'])))
                same = old['received'] == new['received'] and old['digest'] == new['digest']
                print(f'      same state: position {moved:.2e} m, yaw {turned:.2e} rad, '
                      f'telemetry {"the same bytes" if same else "DIFFERENT"} '
                      f'({sum(new["received"].values())} messages)')
                if not same:
                    print(f'      old {old["received"]}\n      new {new["received"]}')
    if args.repeat > 1:
        print(f'best of {args.repeat} rounds (the least CPU of each figure; load avg now '
              f'{os.getloadavg()[0]:.2f})')
        for n in args.sizes:
            for label in ('old', 'new'):
                if (n, label) in best:
                    print_row(n, label, best[(n, label)])
            if (n, 'old') in best and (n, 'new') in best:
                print_row(n, 'old/new', [o / w for o, w in zip(best[(n, 'old')],
                                                               best[(n, 'new')])])


def print_row(n, label, values, load_avg=None):
    """One line of the table: step us, telemetry ms/s, setpoint us, core (ratios: 2 places)."""
    step, telemetry, setpoint, core = values
    ratio = label == 'old/new'
    line = (f'{n:>5} {label:>8} {step:>8.{2 if ratio else 0}f} {telemetry:>10.2f} '
            f'{setpoint:>9.{2 if ratio else 1}f} {core:>6.{2 if ratio else 3}f}')
    if load_avg is not None:
        line += f' {load_avg:>8.2f}'
    print(line, flush=True)


if __name__ == '__main__':
    main()
