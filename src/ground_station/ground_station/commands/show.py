"""``formation show``: the simulated formation show, end to end (what ``make demo`` runs)."""

from ground_station.cli import CommandError

HELP = 'fly the simulated show: take off, switch through the patterns, land, report'


def add_arguments(parser):
    """Add the options of ``formation show`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    from ground_station.show import SEQUENCE
    parser.add_argument('--config', default='config/show.yaml',
                        help='team config with a home for every drone')
    parser.add_argument('--runs-dir', default='runs', help='where runs/<timestamp>/ goes')
    parser.add_argument('--altitude', type=float, default=2.0, help='takeoff height (m)')
    parser.add_argument('--sequence', nargs='+', default=None, metavar='STEP',
                        help='patterns to switch through, each NAME[:key=value,...] '
                        "(default: the config's show.sequence, else "
                        f'{" ".join(SEQUENCE)})')
    add_skip(parser)


def add_skip(parser):
    """Add ``--skip NODE...`` (nodes another host runs) to a parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument('--skip', nargs='+', default=[], metavar='NODE',
                        help='nodes not to start here: another host runs them with their run '
                        'scripts and the same config (its network section), e.g. '
                        "team_controller mavlink_bridge; rpt_controller is every drone's, "
                        'rpt_controller_drone_3 one')


def run(args):
    """``formation show``: run the simulated show and print the report; returns 0 when every
    switch flew.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: ``config``, ``runs_dir``, ``altitude`` (m), ``sequence`` and
        ``skip``.
    """
    from ground_station.show import Show, ShowError
    try:
        show = Show(args.config, args.runs_dir, args.altitude, args.sequence,
                    skip=args.skip)
    except ShowError as error:
        raise CommandError(str(error)) from None
    return report_result('show', show, show.run())


def report_result(command, show, result):
    """Print the report and the tally of a run of ``show`` (a Show or a Fly); raise
    :class:`CommandError` when it stopped early or a switch was refused or held.

    Parameters
    ----------
    command : str
        ``'show'`` or ``'fly'``, for the messages.
    show : ground_station.show.Show
        The show (or Fly) that ran.
    result : ground_station.show.ShowResult
        What its run returned.
    """
    print(result.report.rstrip())
    flown = sum(step.flown for step in result.steps)
    held = [step for step in result.steps if step.held]
    print(f'{command}: {flown} of {len(show.sequence)} switches flown'
          + (f', {len(held)} held' if held else '')
          + f'; bag {result.bag}; run {result.run_dir}')
    if result.error:
        what = 'show' if command == 'show' else 'flight'
        raise CommandError(f'the {what} stopped early: {result.error}')
    refused = [step for step in result.steps if not step.accepted]
    if refused:
        raise CommandError('switches refused: ' + '; '.join(
            f'{s.pattern}: {s.message}' for s in refused))
    if held:
        raise CommandError('switches held: ' + '; '.join(
            f'{s.pattern} (switch {s.switch_id}): {s.held}' for s in held))
    return 0
