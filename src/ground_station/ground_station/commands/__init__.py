"""Subcommands of ``formation``, in help order. Add a module here and its name to COMMANDS.

A module is imported only when its subcommand runs (or for ``formation --help``), so that the
operator's in-flight commands start fast; keep their top-level imports light.

Each module has ``HELP``, ``add_arguments(parser)`` and ``run(args)``, which returns the exit
status; it raises ``CommandError`` (or ``ValueError``/``OSError``) for an error, which
:func:`ground_station.cli.main` prints on one line with exit status 1.
"""

COMMANDS = ['takeoff', 'switch', 'hold', 'land', 'emergency', 'status', 'console', 'patterns',
            'show', 'fly', 'plan', 'check', 'record', 'replay', 'report']
