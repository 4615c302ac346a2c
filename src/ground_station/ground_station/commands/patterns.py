"""``formation patterns``: what pattern_server can switch to."""

from formation_core import topics
from formation_msgs.srv import ListPatterns

from ground_station.cli import CommandError

HELP = 'list the patterns pattern_server offers'


def add_arguments(parser):
    """Add the options of ``formation patterns`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument('--timeout', type=float, default=10.0, help='seconds to wait')


def run(args):
    """``formation patterns``: list pattern_server's patterns; returns 0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: ``timeout``: how long to wait for pattern_server, s.
    """
    from formation_testing.harness import RosHarness
    with RosHarness() as ros:
        try:
            response = ros.call(ListPatterns, topics.LIST_PATTERNS, ListPatterns.Request(),
                                timeout=args.timeout)
        except AssertionError:
            raise CommandError(f'no answer from {topics.LIST_PATTERNS} within '
                               f'{args.timeout:g} s (is pattern_server running?)') from None
    kinds = {ListPatterns.Response.KIND_STATIC: 'static',
             ListPatterns.Response.KIND_DYNAMIC: 'dynamic'}
    for name, kind, description in zip(response.names, response.kinds, response.descriptions):
        print(f'{name:<14} {kinds.get(kind, "?"):<8} {description}')
    return 0
