"""``formation fly``: fly a team of real vehicles (``real: true`` in the team config)."""

from ground_station.cli import CommandError
from ground_station.commands.show import add_skip, report_result

HELP = ('fly a real team: pre-flight check, take off, switch through the patterns, land, '
        'report')


def add_arguments(parser):
    """Add the options of ``formation fly`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    from ground_station.preflight import MIN_BATTERY
    parser.add_argument('--config', required=True,
                        help='team config with real: true (see config/real_team.example.yaml)')
    parser.add_argument('--runs-dir', default='runs', help='where runs/<timestamp>/ goes')
    parser.add_argument('--altitude', type=float, default=1.5,
                        help='takeoff height above the ground (m, default %(default)g)')
    parser.add_argument('--sequence', nargs='+', default=None, metavar='STEP',
                        help='patterns to switch through, each NAME[:key=value,...] '
                        "(default: the config's show.sequence, else circle)")
    parser.add_argument('--min-battery', type=float, default=MIN_BATTERY, metavar='PERCENT',
                        help='refuse to take off with a drone charged below this (percent, '
                        'default %(default)g)')
    parser.add_argument('--min-voltage', type=float, default=0.0, metavar='VOLTS',
                        help='refuse a drone whose pack voltage is below this (V, default 0: '
                        'not checked); a drone that reports no charge percent is flown only '
                        'when its voltage passes this')
    parser.add_argument('--preflight-timeout', type=float, default=30.0, metavar='SECONDS',
                        help='how long the pre-flight check waits for every drone to pass, '
                        "from the bridge's first vehicle state (s, default %(default)g)")
    add_skip(parser)


def run(args):
    """``formation fly``: fly a real team through its patterns and print the report; returns 0
    when every switch flew.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: ``config``, ``runs_dir``, ``altitude`` (m), ``sequence``,
        ``min_battery`` (percent), ``min_voltage`` (V), ``preflight_timeout`` (s) and
        ``skip``.
    """
    from ground_station.show import Fly, ShowError
    try:
        fly = Fly(args.config, args.runs_dir, args.altitude, args.sequence,
                  min_battery=args.min_battery, min_voltage=args.min_voltage,
                  preflight_timeout=args.preflight_timeout, skip=args.skip)
    except ShowError as error:
        raise CommandError(str(error)) from None
    result = fly.run()
    if result.refused:
        raise CommandError(result.error)
    return report_result('fly', fly, result)
