"""``formation land``: hold the team, then land every drone whose column below is clear."""

HELP = 'land the team (a team hold first; a drone above another is not landed: it says so)'


def add_arguments(parser):
    """Add the options of ``formation land`` to its parser.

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
    """``formation land``: ask the supervisor to land the team; returns 0 when it complied.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: ``reason``, ``config`` (for landing through the bridge without a
        supervisor), ``timeout`` and ``discovery`` (s).
    """
    from ground_station.commands._team import run_team_command
    return run_team_command('land', args, reason=args.reason)
