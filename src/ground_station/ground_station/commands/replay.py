"""``formation replay``: republish a recorded bag with its original timing.

Replay isolation: by default the bag is published into a ROS domain of its own
(:data:`REPLAY_DOMAIN`, or ``--domain N``), never the live one (``ROS_DOMAIN_ID``): a replayed
FormationGoals or TrajectorySet there would be re-planned by the live orca_planner and
spline_smoother and flown by the live controllers. Nodes that should hear the replay run with
that ``ROS_DOMAIN_ID``. Publishing into the live domain takes ``--live``, and is refused while
any drone there is armed (asked of the supervisor's socket, else heard from every
formation_msgs/VehicleState topic with a publisher in the domain for ``--discovery`` s; a state
topic that stays silent counts as armed: unknown is not safe). There the recorded
``/formation/markers`` are left out unless ``--topics`` names them: the live markers node
draws the live team with the same markers.
"""

import math
import sys
import time

#: ``--clock`` without a rate, Hz: above the controllers' 50 Hz loop, whose timers fire only
#: when the simulated time advances (``ros2 bag play --clock`` defaults to 40).
CLOCK_RATE = 100.0

HELP = 'replay a recorded bag (original timing, rate factor, topic filter, loop, /clock)'

#: The default ROS domain of a replay: outside 0..100, where the team and the tests run (the
#: highest id the ROS 2 docs call safe on Linux).
REPLAY_DOMAIN = 101


def add_arguments(parser):
    """Add the options of ``formation replay`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument('bag', help='bag directory, or its .mcap / .db3 file')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='speed factor (default 1.0; 2 plays twice as fast)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', default=None,
                        help='replay only these topics (default: all)')
    parser.add_argument('--loop', action='store_true', help='start over at the end')
    parser.add_argument('--start', type=float, default=0.0,
                        help='seconds into the bag to start at (default 0)')
    parser.add_argument('--duration', type=float, default=None,
                        help='seconds of the bag to play (default: to the end)')
    parser.add_argument('--delay', type=float, default=1.0,
                        help='seconds to wait before the first message, for subscribers to '
                             'match the new publishers (default 1.0)')
    parser.add_argument('--clock', type=float, nargs='?', const=CLOCK_RATE, default=None,
                        metavar='HZ',
                        help='also publish /clock from the bag time at HZ (default %(const)g '
                             'when given without a rate), for nodes run with use_sim_time:=true, '
                             'like ros2 bag play --clock')
    parser.add_argument('--domain', type=int, default=None, metavar='ID',
                        help=f'ROS domain to publish into (default {REPLAY_DOMAIN}, or '
                             f'{REPLAY_DOMAIN - 1} when the live domain is {REPLAY_DOMAIN}); '
                             'never the live one without --live')
    parser.add_argument('--live', action='store_true',
                        help='publish into the live ROS domain (ROS_DOMAIN_ID); refused while '
                             'any drone is armed')
    parser.add_argument('--discovery', type=float, default=5.0,
                        help='with --live and no supervisor on this machine: how long to listen '
                             "for the drones' VehicleState (s, default %(default)g)")


def replay_domain(args, live):
    """The domain id to publish into; CommandError when it would be the live one.

    Parameters
    ----------
    args : argparse.Namespace
        The options (``live``, ``domain``).
    live : int
        The live ROS domain id.
    """
    from ground_station.cli import CommandError
    if args.live:
        if args.domain is not None and args.domain != live:
            raise CommandError(f'--live publishes into the live domain {live}; '
                               f'--domain {args.domain} contradicts it')
        return live
    domain = args.domain
    if domain is None:
        domain = REPLAY_DOMAIN if live != REPLAY_DOMAIN else REPLAY_DOMAIN - 1
    if not 0 <= domain <= 232:
        raise CommandError(f'--domain must be a ROS domain id in 0..232, got {domain}')
    if domain == live:
        raise CommandError(f'--domain {domain} is the live ROS domain (ROS_DOMAIN_ID): give '
                           '--live to publish there')
    return domain


def armed_drones(discovery):
    """Drones of the live domain that are armed or cannot be told apart from armed.

    Returns ``(armed, how)``: a list of ``'name (why)'`` and where the answer came from.

    Parameters
    ----------
    discovery : float
        Without a supervisor: how long to listen to ROS for vehicle states, s.
    """
    from ground_station.operator import NoSupervisor, request
    try:
        status = request('status', wait=5.0)['status']
    except (NoSupervisor, TimeoutError, KeyError):
        status = None
    if status is not None:
        armed = [f'{row["drone"]} (armed)' for row in status['drones'] if row.get('armed')]
        return armed, 'the supervisor'
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from formation_msgs.msg import VehicleState
    context = rclpy.context.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = executor = None
    heard, subscriptions = {}, {}
    try:
        node = rclpy.create_node('formation_replay_live_check', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + max(0.0, discovery)
        last_look = -math.inf
        while time.monotonic() < deadline:
            if time.monotonic() - last_look > 0.2:
                last_look = time.monotonic()
                for topic, types in node.get_topic_names_and_types():
                    if 'formation_msgs/msg/VehicleState' in types and topic not in \
                            subscriptions and node.count_publishers(topic) > 0:
                        subscriptions[topic] = node.create_subscription(
                            VehicleState, topic,
                            lambda msg, t=topic: heard.__setitem__(t, msg), 10)
            executor.spin_once(timeout_sec=0.05)
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    armed = []
    for topic in sorted(subscriptions):
        msg = heard.get(topic)
        if msg is None:
            armed.append(f'{topic} (no state heard in {discovery:g} s)')
        elif msg.armed:
            armed.append(f'{msg.drone or topic} (armed)')
    return armed, f'{len(subscriptions)} VehicleState topics'


def run(args):
    """``formation replay``: replay a bag into a ROS domain; returns 0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: the bag, ``rate``, ``topics``, ``loop``, ``start``, ``duration``
        and ``delay`` (s), ``clock``, ``domain``, ``live`` and ``discovery`` (s).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from formation_core import topics
    from ground_station.bag import open_bag
    from ground_station.cli import CommandError
    from ground_station.operator import domain_id
    from ground_station.replay import Replayer

    live = domain_id()
    domain = replay_domain(args, live)
    with open_bag(args.bag) as bag:
        if args.live:
            armed, how = armed_drones(args.discovery)
            if armed:
                raise CommandError(f'--live refused: drones armed in the live ROS domain {live} '
                                   f'({how}): {", ".join(armed)}')
        for warning in bag.warnings:
            print(f'formation replay: warning: {warning}', file=sys.stderr, flush=True)
        context = rclpy.context.Context()
        rclpy.init(context=context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = None
        replayer = None
        try:
            node = rclpy.create_node('formation_replay', context=context)
            chosen = args.topics
            if args.live and chosen is None and topics.MARKERS in bag.topics:
                # the live markers node draws the live team with the same markers: a replayed
                # past flight would be drawn over it, drones where none are
                chosen = [name for name in sorted(bag.topics) if name != topics.MARKERS]
                print(f'formation replay: leaving out {topics.MARKERS} in the live domain '
                      '(name it in --topics to replay it)', file=sys.stderr, flush=True)
            replayer = Replayer(node, bag, rate=args.rate, topics=chosen, loop=args.loop,
                                start=args.start, duration=args.duration, clock=args.clock)
            replayer.prepare()
            count = sum(bag.topics[name].count for name in replayer.topics)
            where = 'the LIVE domain' if domain == live else 'its own domain'
            print(f'replaying {bag.path}: {len(replayer.topics)} topics, {count} messages, '
                  f'{bag.duration:.2f} s at rate {args.rate:g} into ROS domain {domain} '
                  f'({where})'
                  + (f', /clock at {args.clock:g} Hz' if args.clock else '')
                  + (', looping (Ctrl-C to stop)' if args.loop else ''), flush=True)
            try:
                result = replayer.run(delay=max(0.0, args.delay))
            except KeyboardInterrupt:
                result = replayer.result
                result.stopped = True
            print(f'published {result.published} messages in {result.loops} pass(es)'
                  + (' (stopped)' if result.stopped else ''), flush=True)
            return 0
        finally:
            if replayer is not None:
                replayer.close()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown(context=context)
