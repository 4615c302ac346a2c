"""The operator console's web server (aiohttp): the page, its live state, its commands.

One asyncio loop serves everything: ``GET /`` and ``/static/...`` (the page, package data in
``share/ground_station/console``), ``GET /ws`` (a WebSocket: the whole state as JSON, 10 times
a second, the same to every tab), ``GET /api/state`` (one snapshot) and ``POST /api/command``
(``{"op": ..., ...}``: takeoff, switch, hold, land, emergency). The ROS side
(:class:`ground_station.console_node.RosThread`) spins in a thread of its own; the supervisor's
status is asked over its operator socket (:func:`ground_station.operator.request`, what
``formation status`` asks) by a worker thread, and each command runs in a worker thread
through the very functions the ``formation`` commands run (their own argument parsers and
checks, :func:`ground_station.commands._team.team_answer`,
:func:`ground_station.commands.switch.switch_answer`), so the page and the CLI cannot drift.
Closing a page stops nothing: the state and the commands live in the server.
"""

import argparse
import asyncio
from concurrent.futures import ThreadPoolExecutor
import importlib
import json
import math
import os
import signal

from aiohttp import web, WSMsgType

from ground_station.cli import CommandError
from ground_station.console import COMMANDS, ConsoleState, json_safe
from ground_station.operator import NoSupervisor, request

#: the state is broadcast at this rate, Hz (the issue asks 5 to 10)
RATE = 10.0
#: how long the supervisor's status may take, s
STATUS_WAIT = 2.0
#: a tab that cannot take a state within this long is dropped, s
SEND_TIMEOUT = 2.0


class _Parser(argparse.ArgumentParser):
    """A subcommand's own parser whose errors are ValueErrors (the page shows them)."""

    def error(self, message):
        raise ValueError(' '.join(message.split()))


def command_args(command, argv):
    """``formation COMMAND ARGV`` parsed by that subcommand's own parser: (module, args).

    Parameters
    ----------
    command : str
        A ``formation`` subcommand name.
    argv : sequence
        Its command-line arguments (turned into strings).
    """
    module = importlib.import_module(f'ground_station.commands.{command}')
    parser = _Parser(prog=f'formation {command}', add_help=False)
    module.add_arguments(parser)
    return module, parser.parse_args([str(a) for a in argv])


def _number(body, key, default):
    value = body.get(key, default)
    if isinstance(value, str) and value.strip() == '':
        value = default
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{key} must be a number, got {value!r}') from None
    if not math.isfinite(value):
        raise ValueError(f'{key} must be a finite number, got {value!r}')
    return value


def run_command(op, body, config):
    """Run one command of the page as its ``formation`` command would; return the answer.

    Parameters
    ----------
    op : str
        One of :data:`ground_station.console.COMMANDS`.
    body : dict
        The page's fields: ``height`` (takeoff, m); ``pattern``, ``scale``, ``tilt``, ``yaw``
        (switch, degrees as on the command line).
    config : str
        The team config (land and emergency land through the bridge without a supervisor).
    """
    from ground_station.commands._team import team_answer
    reason = 'from the operator console'
    if op == 'takeoff':
        module, args = command_args('takeoff', ['--height', _number(body, 'height', 2.0)])
        return team_answer('takeoff', args, **module.fields(args))
    if op == 'switch':
        pattern = str(body.get('pattern', '')).strip()
        if not pattern:
            raise ValueError('pick a pattern')
        module, args = command_args('switch', [
            pattern, '--scale', _number(body, 'scale', 0.0), '--tilt', _number(body, 'tilt', 0.0),
            '--yaw', _number(body, 'yaw', 0.0)])
        return module.switch_answer(args)
    if op == 'hold':
        _, args = command_args('hold', ['--reason', reason])
        return team_answer('hold', args, reason=args.reason)
    if op in ('land', 'emergency'):
        _, args = command_args(op, ['--reason', reason, '--config', config])
        return team_answer(op, args, reason=args.reason)
    raise ValueError(f'unknown command {op!r} (one of {", ".join(COMMANDS)})')


def static_directory():
    """The page's files, installed by setup.py into ``share/ground_station/console``."""
    from ament_index_python.packages import (get_package_share_directory,
                                             PackageNotFoundError)
    try:
        share = get_package_share_directory('ground_station')
    except PackageNotFoundError:
        raise CommandError('the ground_station package is not installed (run make setup and '
                           'source tools/env.sh)') from None
    directory = os.path.join(share, 'console')
    if not os.path.isfile(os.path.join(directory, 'index.html')):
        raise CommandError(f'the console page is not installed in {directory} (run make '
                           'setup)')
    return directory


class Console:
    """The web server and its loops (see the module docstring).

    Parameters
    ----------
    team : formation_core.team.Team
        The team config.
    config : str or os.PathLike
        Path of the team config, passed on to the commands.
    static : str
        Directory of the page's files (:func:`static_directory`).
    state : ground_station.console.ConsoleState, optional
        The state to show; a new one for ``team`` by default.
    """

    def __init__(self, team, config, static, state=None):
        self.team, self.config, self.static = team, str(config), static
        self.state = state or ConsoleState(team)
        self.sockets = set()
        self.sending = None     # an asyncio.Lock, made in the loop: one broadcast at a time
        self.commands = ThreadPoolExecutor(max_workers=len(COMMANDS) + 2,
                                           thread_name_prefix='console-command')
        self.poller = ThreadPoolExecutor(max_workers=1, thread_name_prefix='console-status')
        self.app = web.Application()
        self.app.add_routes([
            web.get('/', self.index),
            web.get('/ws', self.websocket),
            web.get('/api/state', self.api_state),
            web.post('/api/command', self.api_command),
            web.get('/static/{name}', self.static_file),
        ])
        # the installed files (colcon --symlink-install links each one to the build tree):
        # served by name from this list only, resolved once
        self.files = {name: os.path.realpath(os.path.join(static, name))
                      for name in os.listdir(static)}

    # HTTP ----------------------------------------------------------------------------------
    async def index(self, _request):
        """``GET /``: the page (``index.html``), not cached.

        Parameters
        ----------
        _request : aiohttp.web.Request
            The request (unused).
        """
        return web.FileResponse(self.files['index.html'], headers={'Cache-Control': 'no-cache'})

    async def static_file(self, http_request):
        """``GET /<name>``: one of the page's files, not cached; 404 for any other name.

        Parameters
        ----------
        http_request : aiohttp.web.Request
            The request; ``match_info['name']`` is the file.
        """
        path = self.files.get(http_request.match_info['name'])
        if path is None:
            raise web.HTTPNotFound()
        return web.FileResponse(path, headers={'Cache-Control': 'no-cache'})

    async def api_state(self, _request):
        """``GET /api/state``: the state snapshot as JSON.

        Parameters
        ----------
        _request : aiohttp.web.Request
            The request (unused).
        """
        return web.json_response(self.state.snapshot())

    async def api_command(self, http_request):
        """``POST /api/command``: run the command of the JSON body (``op`` and its fields).

        The command runs in a worker; the answer (or the error, one line) is logged for
        every tab and returned as JSON; a body that is not JSON or names no known ``op``
        gets a 400.

        Parameters
        ----------
        http_request : aiohttp.web.Request
            The request.
        """
        try:
            body = await http_request.json()
        except ValueError:
            return web.json_response({'ok': False, 'message': 'bad request: expected JSON'},
                                     status=400)
        if not isinstance(body, dict) or body.get('op') not in COMMANDS:
            return web.json_response({'ok': False, 'message': 'bad request: "op" must be one '
                                      f'of {", ".join(COMMANDS)}'}, status=400)
        op = body['op']
        self.state.begin(op)
        await self.broadcast()
        loop = asyncio.get_running_loop()
        try:
            answer = await loop.run_in_executor(self.commands, run_command, op, body,
                                                self.config)
        except (CommandError, ValueError, OSError) as error:
            answer = {'ok': False, 'message': ' '.join(str(error).split())}
        except Exception as error:  # a bug costs this command, not the server
            answer = {'ok': False, 'message': f'internal error: {error!r}'}
        fields = {k: v for k, v in body.items() if k != 'op'}
        event = self.state.end(op, fields, answer)
        await self.broadcast()
        return web.json_response(json_safe(event))

    async def websocket(self, http_request):
        """``GET /ws``: a WebSocket that receives the state snapshot now and at every
        broadcast.

        Parameters
        ----------
        http_request : aiohttp.web.Request
            The upgrade request.
        """
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(http_request)
        self.sockets.add(ws)
        try:
            await ws.send_str(json.dumps(self.state.snapshot(), allow_nan=False))
            async for message in ws:   # the page sends nothing; this waits for the close
                if message.type == WSMsgType.ERROR:
                    break
        finally:
            self.sockets.discard(ws)
        return ws

    # the loops -----------------------------------------------------------------------------
    async def broadcast(self):
        """Send the state snapshot to every open WebSocket, one broadcast at a time.

        A socket that fails or takes longer than ``SEND_TIMEOUT`` s is closed and dropped.
        """
        if not self.sockets:
            return
        if self.sending is None:
            self.sending = asyncio.Lock()
        async with self.sending:
            text = json.dumps(self.state.snapshot(), allow_nan=False)
            for ws in list(self.sockets):
                try:
                    await asyncio.wait_for(ws.send_str(text), SEND_TIMEOUT)
                except (asyncio.TimeoutError, ConnectionError, RuntimeError):
                    self.sockets.discard(ws)
                    await ws.close()

    def poll_status(self):
        """The supervisor's status (its socket, as ``formation status``); in a worker."""
        try:
            self.state.set_status(request('status', wait=STATUS_WAIT)['status'])
        except NoSupervisor as error:
            self.state.set_status(None, f'{error} (start scripts/supervisor CONFIG)')
        except (TimeoutError, OSError, ValueError, KeyError) as error:
            self.state.set_status(None, f'the supervisor did not answer: {error}')

    async def ticker(self, stop):
        """Poll the supervisor's status and broadcast, ``RATE`` times a second, until ``stop``
        is set.

        Parameters
        ----------
        stop : asyncio.Event
            Set to end the loop.
        """
        loop = asyncio.get_running_loop()
        period = 1.0 / RATE
        while not stop.is_set():
            started = loop.time()
            await loop.run_in_executor(self.poller, self.poll_status)
            await self.broadcast()
            try:
                await asyncio.wait_for(stop.wait(), max(0.01, period - (loop.time() - started)))
            except asyncio.TimeoutError:
                pass

    async def serve(self, host, port, ros_args=None):
        """Serve until SIGINT or SIGTERM; ``OSError`` when the address cannot be bound.

        Parameters
        ----------
        host : str
            Address to listen on.
        port : int
            TCP port (0: any free one).
        ros_args : list of str, optional
            ROS arguments for the console's node.
        """
        runner = web.AppRunner(self.app, handle_signals=False, access_log=None)
        await runner.setup()
        site = web.TCPSite(runner, host, port, shutdown_timeout=1.0)
        try:
            await site.start()
        except OSError as error:
            await runner.cleanup()
            why = os.strerror(error.errno) if error.errno else str(error)
            raise OSError(f'cannot serve on {host}:{port}: {why}') from None
        from ground_station.console_node import RosThread
        ros = RosThread(self.state, ros_args)
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        bound = runner.addresses[0] if runner.addresses else (host, port)
        print(f'console: serving http://{bound[0]}:{bound[1]}/ for {len(self.team.names)} '
              f'drones ({", ".join(self.team.names)}); Ctrl-C stops it (the team flies on)',
              flush=True)
        try:
            await self.ticker(stop)
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)
            for ws in list(self.sockets):
                await ws.close()
            await runner.cleanup()
            ros.close()
            self.poller.shutdown(wait=False)
            self.commands.shutdown(wait=False)
