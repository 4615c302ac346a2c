"""The ``formation`` command: one subcommand per module of :mod:`ground_station.commands`.

A subcommand module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``. Errors a user can fix (bad input files, refused requests) are raised as
:class:`CommandError` or ``ValueError``/``OSError`` and end as one line on stderr with a
non-zero exit status, never a stack trace.
"""

import argparse
import importlib
import sys

from ground_station.commands import COMMANDS


class CommandError(Exception):
    """A failure to report to the user in one line (exit status 1)."""


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (``--help`` shows the usage)."""

    def error(self, message):
        """Exit with status 2 and the usage error on one line.

        Parameters
        ----------
        message : str
            argparse's message; its whitespace is collapsed.
        """
        self.exit(2, f'{self.prog}: error: {" ".join(message.split())} (see --help)\n')


def build_parser(only=None):
    """The ``formation`` parser; with ``only`` (a subcommand), the other subcommands' modules
    are not imported (their parsers are empty placeholders).

    Parameters
    ----------
    only : str, optional
        The one subcommand whose module is imported.
    """
    parser = OneLineParser(
        prog='formation',
        description='Ground station for indoor quadrotor formation flight.')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND',
                                       parser_class=OneLineParser)
    for name in COMMANDS:
        if only is not None and name != only:
            subparsers.add_parser(name)
            continue
        module = importlib.import_module(f'ground_station.commands.{name}')
        sub = subparsers.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(sub)
        sub.set_defaults(run=module.run)
    return parser


def main(argv=None):
    """The ``formation`` command: parse ``argv`` and run the subcommand.

    Returns the exit status: the subcommand's, 2 for a usage error or no subcommand, 130 when
    interrupted, 1 with one line on stderr for a :class:`CommandError`, ``ValueError`` or
    ``OSError``.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments; ``sys.argv[1:]`` when None.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    # import only the subcommand that runs (an in-flight command must start fast)
    parser = build_parser(argv[0] if argv and argv[0] in COMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, 'run', None):
        parser.print_help()
        return 2
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print(f'formation {args.command}: interrupted', file=sys.stderr)
        return 130
    except (CommandError, ValueError, OSError) as error:
        message = ' '.join(str(error).split())
        print(f'formation {args.command}: error: {message}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
