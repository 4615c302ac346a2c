"""``formation record``: record the flight topics to a bag until Ctrl-C or ``--duration``."""

import time

from ground_station.recording import DEFAULT_DRONES, STORAGES

HELP = 'record the show (plans, poses, ground truth, setpoints, tracking, MAVLink) to a bag'


def add_arguments(parser):
    """Add the options of ``formation record`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument('-o', '--output', default='',
                        help='bag directory to create (default flight_<date>_<time>)')
    parser.add_argument('--storage', choices=sorted(STORAGES), default='mcap',
                        help='storage plugin (default mcap)')
    team = parser.add_mutually_exclusive_group()
    team.add_argument('--drones', default=None,
                      help='team: a count N (drone_0..drone_N-1) or comma-separated names '
                           f'(default {len(DEFAULT_DRONES)})')
    team.add_argument('--team', metavar='CONFIG', help='team config YAML: record its drones')
    parser.add_argument('--topic', action='append', default=[], metavar='TOPIC:TYPE[:QOS]',
                        help='also record this topic (repeatable); QOS: latched, sensor, '
                             'status, state, reliable, best_effort, auto (default)')
    parser.add_argument('--no-default-topics', action='store_true',
                        help='record only the --topic entries')
    parser.add_argument('--duration', type=float, default=None,
                        help='stop after this many seconds (default: until Ctrl-C)')
    parser.add_argument('--flush-period', type=float, default=1.0,
                        help='seconds between flushes to disk (default 1.0)')


def drone_names(text):
    """``--drones`` as a list of names: a count or comma-separated names.

    Parameters
    ----------
    text : str
        ``N`` (``drone_0`` .. ``drone_N-1``) or ``name,name,...``.
    """
    text = text.strip()
    if text.isdigit():
        return [f'drone_{i}' for i in range(int(text))]
    names = [n.strip() for n in text.split(',') if n.strip()]
    if not names:
        raise ValueError(f'--drones: expected a count or names, got {text!r}')
    return names


def run(args):
    """``formation record``: record the team to a bag until interrupted or ``--duration``; returns
    0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: ``output``, ``storage``, ``drones`` or ``team``, ``topic`` entries,
        ``no_default_topics``, ``duration`` and ``flush_period`` (s).
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from ground_station.recorder_node import RecorderNode, spin_until_stopped

    if args.duration is not None and not args.duration > 0:
        raise ValueError(f'--duration must be positive, got {args.duration}')
    if args.team:
        from formation_core.team import load_team
        drones = load_team(args.team).names
    else:
        drones = drone_names(args.drones) if args.drones else list(DEFAULT_DRONES)
    overrides = [Parameter('output', value=args.output),
                 Parameter('storage', value=args.storage),
                 Parameter('drones', value=drones),
                 Parameter('default_topics', value=not args.no_default_topics),
                 Parameter('flush_period', value=float(args.flush_period))]
    if args.topic:
        overrides.append(Parameter('topics', value=list(args.topic)))
    context = rclpy.context.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        try:
            node = RecorderNode(context=context, parameter_overrides=overrides)
        except ParameterException as error:
            raise ValueError(str(error)) from None
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        print(f'recording {len(node.specs)} topics to {node.bag.path} ({args.storage}); '
              + (f'{args.duration:g} s' if args.duration else 'Ctrl-C to stop'), flush=True)
        deadline = None if args.duration is None else time.monotonic() + args.duration
        spin_until_stopped(executor, deadline)
        node.close_bag()
        counts = node.counts
        print(f'wrote {node.bag.path}: {sum(counts.values())} messages on '
              f'{sum(1 for n in counts.values() if n)} of {len(counts)} topics', flush=True)
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
