"""``formation land``: hold the team, then land every drone whose column below is clear."""

HELP = 'land the team (a team hold first; a drone above another is not landed: it says so)'


def add_arguments(parser):
    from ground_station.commands._team import add_common
    parser.add_argument('--reason', default='', help='said in the hold and the logs')
    parser.add_argument('--config', help='team config: without a supervisor, land these drones '
                        'through the bridge directly')
    add_common(parser, 30.0)


def run(args):
    from ground_station.commands._team import run_team_command
    return run_team_command('land', args, reason=args.reason)
