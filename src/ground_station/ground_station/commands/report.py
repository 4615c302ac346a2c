"""``formation report``: figures and a short summary of a recorded flight."""

import sys

from formation_core.model import Limits

HELP = 'write the flight report of a bag: PNG figures and a text summary'


def add_arguments(parser):
    """Add the options of ``formation report`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument('bag', help='bag directory, or its .mcap / .db3 file')
    parser.add_argument('-o', '--output', required=True, metavar='DIR',
                        help='directory for the PNGs, summary.txt and summary.json')
    parser.add_argument('--radius', type=float, default=None,
                        help='vehicle radius, m (default: from the recorded plan check, else '
                             '0.75)')
    parser.add_argument('--half-height', type=float, default=None,
                        help='vehicle half-height, m (default: recorded, else 1.0)')
    parser.add_argument('--team', metavar='CONFIG',
                        help='team config YAML: take the vehicle size and limits from it')
    defaults = Limits()
    for name, unit in (('v_h', 'm/s'), ('a_h', 'm/s^2'), ('v_v', 'm/s'), ('a_v', 'm/s^2')):
        parser.add_argument(f'--{name.replace("_", "-")}', dest=name, type=float, default=None,
                            help=f'limit {name}, {unit} (default {getattr(defaults, name):g})')
    parser.add_argument('--tolerance', type=float, default=0.1,
                        help='slack for measured speeds/accelerations, fraction (default 0.1)')
    parser.add_argument('--airborne-height', type=float, default=0.1,
                        help='drones at or below this height (m) count as landed (default 0.1)')
    parser.add_argument('--drones', nargs='+', metavar='NAME', default=None,
                        help='per-drone figures only for these drones, or `all` (default: '
                        'every drone of a team of up to 12; of a larger one, those of a '
                        'conflict or violation and the worst-tracking ones, 12 in all)')


def run(args):
    """``formation report``: write a bag's flight report and print its summary; returns 0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: the bag, ``output``, the vehicle (m), ``team``, ``tolerance``,
        ``airborne_height`` (m) and ``drones``.
    """
    from ground_station.bag import open_bag
    from ground_station.report import make_report

    limits, radius, half_height = Limits(), args.radius, args.half_height
    if args.team:
        from formation_core.team import load_team
        team = load_team(args.team)
        limits = team.limits
        radius = team.vehicle.radius if radius is None else radius
        half_height = team.vehicle.half_height if half_height is None else half_height
    given = {n: getattr(args, n) for n in ('v_h', 'a_h', 'v_v', 'a_v')
             if getattr(args, n) is not None}
    limits = Limits(**{**vars(limits), **given})
    with open_bag(args.bag) as bag:
        for warning in bag.warnings:
            print(f'formation report: warning: {warning}', file=sys.stderr, flush=True)
        drones = 'all' if args.drones == ['all'] else args.drones
        _, _, files = make_report(bag, args.output, drones=drones, radius=radius,
                                  half_height=half_height, limits=limits,
                                  tolerance=args.tolerance,
                                  airborne_height=args.airborne_height)
    summary = [f for f in files if f.name == 'summary.txt'][0]
    sys.stdout.write(summary.read_text(encoding='utf-8'))
    print(f'wrote {len(files)} files to {args.output}')
    return 0
