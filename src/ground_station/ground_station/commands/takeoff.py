"""``formation takeoff``: take the team off and wait until every drone hovers."""

import math

HELP = 'take the team off to a height and wait until every drone hovers accepting setpoints'


def add_arguments(parser):
    """Add the options of ``formation takeoff`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    from ground_station.commands._team import add_common
    parser.add_argument('--height', type=float, default=2.0,
                        help='takeoff height above each home (m, default %(default)g)')
    parser.add_argument('--stagger', type=float, default=0.0,
                        help="seconds between two drones' takeoffs (default 0: together)")
    add_common(parser, 120.0)


def fields(args):
    """The takeoff request fields of parsed ``args`` (``CommandError`` on a bad value).

    Parameters
    ----------
    args : argparse.Namespace
        The options (``height`` m, ``stagger`` s, ``timeout`` s).
    """
    from ground_station.cli import CommandError
    if not (math.isfinite(args.height) and args.height > 0):
        raise CommandError(f'--height must be a finite height > 0 m, got {args.height}')
    if not (math.isfinite(args.stagger) and args.stagger >= 0):
        raise CommandError(f'--stagger must be a finite number >= 0 s, got {args.stagger}')
    return dict(altitude=args.height, stagger=args.stagger, timeout=args.timeout)


def run(args):
    """``formation takeoff``: ask the supervisor to take the team off; returns 0 when it complied.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: ``height`` (m), ``stagger``, ``timeout`` and ``discovery`` (s).
    """
    from ground_station.commands._team import run_team_command
    return run_team_command('takeoff', args, **fields(args))
