"""``formation console``: a local web page to watch and command the team."""

HELP = ('serve the operator console: a live view of the team and its commands in a web page '
        '(local, offline)')


def add_arguments(parser):
    """Add the options of ``formation console`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument('--config', required=True, help='team config (drones, vehicle, room)')
    parser.add_argument('--port', type=int, default=8080, help='TCP port (default %(default)d)')
    parser.add_argument('--host', default='127.0.0.1',
                        help='address to listen on (default %(default)s: this machine only)')


def run(args):
    """``formation console``: serve the operator console of a team config until interrupted;
    returns 0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: ``config`` (team config YAML), ``host`` and ``port`` (0..65535).
    """
    import asyncio

    from formation_core.team import load_team
    from ground_station.cli import CommandError
    if not 0 <= args.port <= 65535:
        raise CommandError(f'--port must be 0..65535, got {args.port}')
    team = load_team(args.config)
    from ground_station.console_server import Console, static_directory
    console = Console(team, args.config, static_directory())
    asyncio.run(console.serve(args.host, args.port))
    return 0
