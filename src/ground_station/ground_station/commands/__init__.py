"""Subcommands of ``formation``, in help order. Add a module here and its name to COMMANDS.

A module is imported only when its subcommand runs (or for ``formation --help``), so that the
operator's in-flight commands start fast; keep their top-level imports light.
"""

COMMANDS = ['takeoff', 'switch', 'hold', 'land', 'emergency', 'status', 'console', 'patterns',
            'show', 'fly', 'plan', 'check', 'record', 'replay', 'report']
