"""What the team commands share: the supervisor first through its socket, then ROS.

``formation hold | land | emergency | takeoff`` ask the supervisor (:mod:`ground_station.
operator`: its UNIX socket on this machine, no ROS start-up), else its ROS service (a
supervisor elsewhere on the network). ``land`` and ``emergency`` with ``--config`` land
every drone through the bridge's own services when no supervisor answers at all (the
supervisor is the one process whose death must not leave the operator without a way down).
"""

import sys

from ground_station.cli import CommandError
from ground_station.operator import domain_id, NoSupervisor, request

#: op -> the supervisor's ROS service (formation_core.topics names)
SERVICES = {'hold': 'HOLD', 'land': 'LAND', 'emergency': 'EMERGENCY_LAND',
            'takeoff': 'TAKEOFF'}


def add_common(parser, timeout):
    """Add ``--timeout`` and ``--discovery`` to a team command's parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    timeout : float
        Default of ``--timeout``, s.
    """
    parser.add_argument('--timeout', type=float, default=timeout,
                        help='how long to wait for the answer (s, default %(default)g)')
    parser.add_argument('--discovery', type=float, default=5.0,
                        help='without a supervisor on this machine: how long to look for one '
                             'through ROS (s, default %(default)g)')


def _by_ros(op, fields, args):
    """Call the supervisor's ROS service; None when it is not found."""
    from formation_core import topics
    from formation_msgs.srv import TeamCommand, TeamTakeoff
    from formation_testing.harness import RosHarness
    name = getattr(topics, SERVICES[op])
    if op == 'takeoff':
        srv_type, ros_request = TeamTakeoff, TeamTakeoff.Request(**fields)
    else:
        srv_type, ros_request = TeamCommand, TeamCommand.Request(reason=fields.get('reason', ''))
    with RosHarness() as ros:
        client = ros.helper.create_client(srv_type, name)
        if not ros.spin_until(client.service_is_ready, args.discovery):
            return None
        future = client.call_async(ros_request)
        if not ros.spin_until(future.done, args.timeout):
            raise CommandError(f'no answer from {name} within {args.timeout:g} s')
        response = future.result()
    return {'ok': response.success, 'message': response.message,
            'failed': list(response.failed)}


def _by_bridge(op, args):
    """Land every drone of ``--config`` through the bridge's own land service.

    The bridges' services are discovered together, within one ``--discovery`` window (not one
    window per drone), then every one found is called and its answer awaited for
    ``--timeout``.
    """
    from formation_core import topics
    from formation_core.team import load_team
    from formation_testing.harness import RosHarness
    from std_srvs.srv import Trigger
    names = load_team(args.config).names
    failed, notes = [], []
    with RosHarness() as ros:
        clients = {name: ros.helper.create_client(Trigger, topics.land_service(name))
                   for name in names}
        ros.spin_until(lambda: all(c.service_is_ready() for c in clients.values()),
                       args.discovery)
        futures = {}
        for name, client in clients.items():
            if client.service_is_ready():
                futures[name] = client.call_async(Trigger.Request())
            else:
                failed.append(name)
                notes.append(f'{name}: no service {topics.land_service(name)} within '
                             f'{args.discovery:g} s')
        ros.spin_until(lambda: all(f.done() for f in futures.values()), args.timeout)
        for name, future in futures.items():
            response = future.result() if future.done() else None
            if response is None:
                failed.append(name)
                notes.append(f'{name}: no answer within {args.timeout:g} s')
            elif not response.success:
                failed.append(name)
                notes.append(f'{name}: {response.message}')
        for client in clients.values():
            ros.helper.destroy_client(client)
    message = (f'no supervisor: {op} through mavlink_bridge for {len(names) - len(failed)} of '
               f'{len(names)} drones (no team hold: each controller ends its plan when its '
               'vehicle lands)')
    return {'ok': not failed, 'message': message + ('; ' + '; '.join(notes) if notes else ''),
            'failed': failed}


def team_answer(op, args, **fields):
    """Run ``op`` through the supervisor; return its answer (``ok``, ``message``, ``failed``).

    The way ``formation OP`` goes (its socket, else its ROS service, else for land and
    emergency with ``--config`` the bridge); the operator console calls the same. Raises
    :class:`CommandError` when no supervisor answers at all or in time.

    Parameters
    ----------
    op : str
        The supervisor operation, e.g. ``'land'``.
    args : argparse.Namespace
        The command's arguments (``timeout``, ``discovery``, ``config``).
    **fields
        The request's fields.
    """
    try:
        answer = request(op, wait=args.timeout + 5.0, **fields)
    except NoSupervisor:
        answer = _by_ros(op, fields, args)
        if answer is None:
            if op in ('land', 'emergency') and getattr(args, 'config', None):
                answer = _by_bridge(op, args)
            else:
                hint = (' (or give --config to land through the bridge directly)'
                        if op in ('land', 'emergency') else '')
                raise CommandError(f'no supervisor in ROS domain {domain_id()} (start it with '
                                   f'scripts/supervisor CONFIG){hint}')
    except TimeoutError as error:
        raise CommandError(str(error)) from None
    return answer


def run_team_command(op, args, **fields):
    """Run ``op`` through the supervisor; print the answer; return the exit status.

    Parameters
    ----------
    op : str
        The supervisor operation.
    args : argparse.Namespace
        The command's arguments.
    **fields
        The request's fields.
    """
    answer = team_answer(op, args, **fields)
    if not answer.get('ok'):
        failed = answer.get('failed') or []
        who = f' ({", ".join(failed)} did not comply)' if failed else ''
        raise CommandError(f'{op} failed{who}: {answer.get("message", "")}')
    print(answer.get('message', ''))
    sys.stdout.flush()
    return 0
