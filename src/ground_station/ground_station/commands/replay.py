"""``formation replay``: republish a recorded bag with its original timing."""

import sys

#: ``--clock`` without a rate, Hz: above the controllers' 50 Hz loop, whose timers fire only
#: when the simulated time advances (``ros2 bag play --clock`` defaults to 40).
CLOCK_RATE = 100.0

HELP = 'replay a recorded bag (original timing, rate factor, topic filter, loop, /clock)'


def add_arguments(parser):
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


def run(args):
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ground_station.bag import open_bag
    from ground_station.replay import Replayer

    with open_bag(args.bag) as bag:
        for warning in bag.warnings:
            print(f'formation replay: warning: {warning}', file=sys.stderr, flush=True)
        context = rclpy.context.Context()
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = None
        replayer = None
        try:
            node = rclpy.create_node('formation_replay', context=context)
            replayer = Replayer(node, bag, rate=args.rate, topics=args.topics, loop=args.loop,
                                start=args.start, duration=args.duration, clock=args.clock)
            replayer.prepare()
            count = sum(bag.topics[name].count for name in replayer.topics)
            print(f'replaying {bag.path}: {len(replayer.topics)} topics, {count} messages, '
                  f'{bag.duration:.2f} s at rate {args.rate:g}'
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
