"""CPU cost of one rclpy executor wake-up with a team's entities in one node.

rclpy's SingleThreadedExecutor rebuilds its wait set from every entity it may run on every
wake-up (``Executor._wait_for_ready_callbacks``), so its cost per wake-up grows with the
number of subscriptions, services and QoS-event waitables, whether or not they have work. This
script builds, in one process, the entities of

* the team controller at N drones: N pose + N vehicle-state subscriptions, 2 N publishers;
  ``old``: as before issue 15's speed work (rclpy's default QoS event handlers, one waitable per
  publisher and subscription; the subscriptions dispatched by the executor), ``new``: no event
  handlers, the subscriptions in a callback group the executor never waits on (the timer takes
  their messages);
* the bridge at N vehicles: N setpoint subscriptions and 4 N services (arm, mode, takeoff,
  land), N state and N odometry publishers, without event handlers (as before and after);
  ``old``: all in the executor's wait set, ``new``: subscriptions and services taken by timers;

and a 500 Hz timer that does nothing, spins the executor for ``--seconds`` and prints the CPU
time of the process per wake-up (user + system, so DDS threads count too; nothing is published,
so that is the executor), old, new and the ratio. ``--events`` adds a column: the ``new``
entities spun by rclpy's ``rclpy.experimental.EventsExecutor`` instead (it waits on no wait
set; the figure is its CPU per timer call, with the same entities idle). CPU time, unlike
rates, depends little on what else the machine runs (the figures still move by some 20 % with
the load).

Usage: ``tools/with_env python bench/executor_wakeup.py [--drones 10 100] [--seconds 3]
[--events] [--kinds team bridge]``.
"""

import argparse
import os
import sys
import time

import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data

from formation_msgs.msg import TrackingStatus, VehicleState
from formation_msgs.srv import Takeoff
from formation_testing.isolation import isolate
from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry
from rpt_controller.team_controller_node import TakenInTimer
from std_srvs.srv import SetBool, Trigger


def build(node, kind, way, count):
    quiet_pub = dict(event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
    quiet_sub = dict(event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
    taken = dict(callback_group=TakenInTimer()) if way == 'new' else {}
    qos = qos_profile_sensor_data
    for i in range(count):
        if kind == 'team':
            pub = quiet_pub if way == 'new' else {}
            sub = dict(quiet_sub, **taken) if way == 'new' else {}
            node.create_subscription(PoseStamped, f'/b{i}/uwb/pose', lambda m: None, qos, **sub)
            node.create_subscription(VehicleState, f'/b{i}/mavlink/state', lambda m: None, 1,
                                     **sub)
            node.create_publisher(AccelStamped, f'/b{i}/setpoint/accel', qos, **pub)
            node.create_publisher(TrackingStatus, f'/b{i}/tracking', qos, **pub)
        else:
            node.create_subscription(AccelStamped, f'/b{i}/setpoint/accel', lambda m: None,
                                     qos, **quiet_sub, **taken)
            for srv_type, name in ((SetBool, 'arm'), (Trigger, 'set_setpoint_mode'),
                                   (Takeoff, 'takeoff'), (Trigger, 'land')):
                node.create_service(srv_type, f'/b{i}/{name}', lambda a, b: b, **taken)
            node.create_publisher(VehicleState, f'/b{i}/mavlink/state', 1, **quiet_pub)
            node.create_publisher(Odometry, f'/b{i}/mavlink/odom', qos, **quiet_pub)


def per_wakeup(kind, way, count, seconds, events=False):
    """CPU microseconds per executor wake-up (``events``: rclpy's EventsExecutor)."""
    context = rclpy.context.Context()
    rclpy.init(args=['--ros-args', '--log-level', 'warn'], context=context)
    try:
        node = rclpy.create_node(f'wakeup_{kind}_{way}', context=context)
        build(node, kind, way, count)
        ticks = [0]
        node.create_timer(0.002, lambda: ticks.__setitem__(0, ticks[0] + 1))
        if events:
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor(context=context)
        else:
            executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        cpu0, start, ticks0 = time.process_time(), time.monotonic(), ticks[0]
        while time.monotonic() < start + seconds:
            executor.spin_once(timeout_sec=0.1)
        cpu, wakeups = time.process_time() - cpu0, ticks[0] - ticks0
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown(timeout_sec=1.0)
    finally:
        rclpy.try_shutdown(context=context)
    return 1e6 * cpu / max(wakeups, 1)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--drones', type=int, nargs='+', default=[10, 100])
    parser.add_argument('--seconds', type=float, default=3.0)
    parser.add_argument('--events', action='store_true',
                        help='also the new entities on rclpy.experimental.EventsExecutor')
    parser.add_argument('--kinds', nargs='+', choices=('team', 'bridge'),
                        default=['team', 'bridge'])
    args = parser.parse_args(argv)
    isolate()
    print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}')
    extra = ' EventsExecutor, new (us) |' if args.events else ''
    print(f'| node | drones | CPU per wake-up, old (us) | new (us) | old / new |{extra}')
    print('| --- | --- | --- | --- | --- |' + (' --- |' if args.events else ''))
    for kind in args.kinds:
        for count in args.drones:
            old = per_wakeup(kind, 'old', count, args.seconds)
            new = per_wakeup(kind, 'new', count, args.seconds)
            label = 'team_controller' if kind == 'team' else 'mavlink_bridge'
            events = (f' {per_wakeup(kind, "new", count, args.seconds, events=True):.0f} |'
                      if args.events else '')
            print(f'| {label} | {count} | {old:.0f} | {new:.0f} | {old / new:.1f} |{events}',
                  flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
