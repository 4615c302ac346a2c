"""``formation hold``: every drone brakes and hovers where it is (the supervisor's team hold)."""

HELP = 'hold the team: every drone stops its plan and hovers where it is'


def add_arguments(parser):
    """Add the options of ``formation hold`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    from ground_station.commands._team import add_common
    parser.add_argument('--reason', default='', help='said in the hold and the logs')
    add_common(parser, 5.0)


def run(args):
    """``formation hold``: ask the supervisor for a team hold; returns 0 when it complied.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: ``reason``, ``timeout`` and ``discovery`` (s).
    """
    from ground_station.commands._team import run_team_command
    return run_team_command('hold', args, reason=args.reason)
