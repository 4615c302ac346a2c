"""``formation switch PATTERN``: ask pattern_server for a formation and wait for the answer.

Through the supervisor's socket when one runs on this machine (it relays the request to
pattern_server, already discovered: no ROS start-up here), else by calling
``/formation/switch`` through ROS.
"""

import math

from ground_station.cli import CommandError

HELP = 'switch the team to a formation (calls SwitchFormation and waits for the result)'


def _numbers(text, count, what):
    try:
        values = [float(v) for v in text.split(',')]
    except ValueError:
        raise CommandError(f'{what}: expected {count} comma-separated numbers, got {text!r}')
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise CommandError(f'{what}: expected {count} finite comma-separated numbers, '
                           f'got {text!r}')
    return values


def _polygon(text):
    vertices = []
    for index, pair in enumerate(text.split(';')):
        vertices.append(_numbers(pair, 2, f'--polygon vertex {index}'))
    if len(vertices) < 3:
        raise CommandError('--polygon needs at least 3 vertices "x,y;x,y;x,y"')
    return vertices


def add_arguments(parser):
    """Add the options of ``formation switch`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument('pattern', help='pattern name (formation patterns shows them), or '
                        'polygon with --polygon')
    parser.add_argument('--polygon', help='custom polygon vertices "x,y;x,y;..." (m)')
    parser.add_argument('--scale', type=float, default=0.0, help='size multiplier (0: default)')
    parser.add_argument('--center', help='formation centre x,y,z (m, world; default: room '
                        'centre)')
    parser.add_argument('--yaw', type=float, default=0.0, help='pattern yaw (deg)')
    parser.add_argument('--tilt', type=float, default=0.0, help='pattern plane tilt (deg)')
    parser.add_argument('--assign', choices=('hungarian', 'labelled'), default='hungarian')
    parser.add_argument('--arrival-time', type=float, default=0.0,
                        help='transition time (s; 0: as fast as the limits allow)')
    parser.add_argument('--angle', type=float, default=0.0,
                        help='rotation angle (deg) for rotation patterns (0: default)')
    parser.add_argument('--duration', type=float, default=0.0,
                        help='length of a dynamic pattern (s; 0: default)')
    parser.add_argument('--timeout', type=float, default=90.0,
                        help='how long to wait for the answer (s)')


def request_fields(args):
    """The SwitchFormation request fields for parsed ``args``, as plain values.

    Parameters
    ----------
    args : argparse.Namespace
        The options of :func:`add_arguments` (angles in degrees, converted to rad).
    """
    for name in ('scale', 'yaw', 'tilt', 'arrival_time', 'angle', 'duration'):
        if not math.isfinite(getattr(args, name)):
            raise CommandError(f'--{name.replace("_", "-")} must be a finite number')
    fields = dict(pattern=args.pattern, scale=args.scale, yaw=math.radians(args.yaw),
                  tilt=math.radians(args.tilt), assignment=args.assign,
                  arrival_time=args.arrival_time, angle=math.radians(args.angle),
                  duration=args.duration)
    if args.center:
        fields['center'] = _numbers(args.center, 3, '--center')
    if args.polygon:
        fields['polygon'] = _polygon(args.polygon)
    return fields


def build_request(args):
    """The SwitchFormation request for parsed ``args``.

    Parameters
    ----------
    args : argparse.Namespace
        The options of :func:`add_arguments`.
    """
    from formation_msgs.srv import SwitchFormation
    from geometry_msgs.msg import Point
    fields = request_fields(args)
    request = SwitchFormation.Request()
    for key, value in fields.items():
        if key == 'center':
            request.center = Point(**dict(zip('xyz', value)))
        elif key == 'polygon':
            request.polygon = [Point(x=x, y=y) for x, y in value]
        else:
            setattr(request, key, value)
    return request


def _by_ros(args):
    from formation_core import topics
    from formation_msgs.srv import SwitchFormation
    from formation_testing.harness import RosHarness
    request = build_request(args)
    with RosHarness() as ros:
        try:
            response = ros.call(SwitchFormation, topics.SWITCH, request, timeout=args.timeout)
        except AssertionError:
            raise CommandError(f'no answer from {topics.SWITCH} within {args.timeout:g} s '
                               '(is pattern_server running?)') from None
    return {'ok': response.accepted, 'message': response.message,
            'switch_id': response.switch_id, 'duration': response.duration,
            'min_separation': response.min_separation}


def switch_answer(args):
    """Ask for the switch of parsed ``args``; return the answer (``ok``, ``message``, ...).

    Through the supervisor's socket, else ``/formation/switch`` through ROS; the operator
    console calls the same. ``CommandError`` on a bad option or no answer in time.

    Parameters
    ----------
    args : argparse.Namespace
        The options of :func:`add_arguments` (``timeout`` among them, s).
    """
    from ground_station.operator import NoSupervisor, request
    fields = request_fields(args)
    try:
        return request('switch', wait=args.timeout + 10.0, fields=fields,
                       timeout=args.timeout)
    except NoSupervisor:
        return _by_ros(args)
    except TimeoutError as error:
        raise CommandError(str(error)) from None


def run(args):
    """``formation switch``: ask for a formation switch and print the answer; returns 0 when
    accepted.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: the pattern, ``polygon``, ``scale``, ``center`` (m), ``yaw``,
        ``tilt`` and ``angle`` (deg), ``assign``, ``arrival_time``, ``duration`` and
        ``timeout`` (s).
    """
    answer = switch_answer(args)
    if not answer['ok']:
        raise CommandError(f'refused: {answer["message"]}')
    print(f'switch {answer["switch_id"]} to {args.pattern} accepted: {answer["message"]}')
    print(f'  duration {answer["duration"]:.2f} s, minimum separation '
          f'{answer["min_separation"]:.2f} m')
    return 0
