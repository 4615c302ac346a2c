"""``formation emergency``: hold the team and land every drone at once, where it is."""

HELP = 'emergency land: hold, then land every drone at once where it is (no column check)'


def add_arguments(parser):
    """Add the options of ``formation emergency`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    from ground_station.commands._team import add_common
    parser.add_argument('--reason', default='', help='said in the hold and the logs')
    parser.add_argument('--config', help='team config: without a supervisor, land these drones '
                        'through the bridge directly')
    add_common(parser, 30.0)


def run(args):
    """``formation emergency``: ask the supervisor for an emergency landing of the team; returns 0
    when it complied.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: ``reason``, ``config`` (for landing through the bridge without a
        supervisor), ``timeout`` and ``discovery`` (s).
    """
    from ground_station.commands._team import run_team_command
    return run_team_command('emergency', args, reason=args.reason)
