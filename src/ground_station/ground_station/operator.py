"""The ``formation`` command's fast way to the supervisor: its UNIX-domain socket.

A ``formation`` command pays Python start-up, then, through ROS, rclpy's import, a context, a
node and DDS discovery before it can call anything (``bench/operator_latency.py`` measures
each). The supervisor (:mod:`ground_station.supervisor_node`) runs all the time, already
discovered, and listens on an abstract UNIX-domain socket named after the user and the ROS
domain (:func:`formation_core.topics.supervisor_socket`), so this module reaches it with the
standard library only: one JSON object per line each way.

The ROS services (``/formation/takeoff``, ``land``, ``hold``, ``emergency_land``,
``/formation/switch``) stay the contract; the commands fall back to them when no supervisor
answers on this machine (one running elsewhere on the network, say).
"""

import json
import os
import socket

from formation_core.topics import supervisor_socket


class NoSupervisor(OSError):
    """No supervisor listens on this machine for the ROS domain."""


def domain_id():
    """The ROS domain id of this process (``ROS_DOMAIN_ID``, default 0)."""
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    try:
        return int(text) if text else 0
    except ValueError:
        raise ValueError(f'ROS_DOMAIN_ID must be an integer, got {text!r}') from None


def request(op, wait=10.0, domain=None, **fields):
    """Send one request to the supervisor and return its answer (a dict with ``ok``).

    Parameters
    ----------
    op : str
        The operation, e.g. ``'status'`` or ``'switch'``.
    wait : float, optional
        Time to wait for the answer, s.
    domain : int, optional
        ROS domain id of the supervisor; the environment's (:func:`domain_id`) by default.
    **fields
        The request's fields.

    Raises
    ------
    NoSupervisor
        When nothing listens on the socket of the domain.
    TimeoutError
        When the supervisor does not answer within ``wait`` s.
    """
    address = supervisor_socket(domain_id() if domain is None else domain)
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as connection:
        connection.settimeout(wait)
        try:
            connection.connect(address)
        except (ConnectionRefusedError, FileNotFoundError):
            raise NoSupervisor(f'no supervisor on this machine for ROS domain '
                               f'{domain_id() if domain is None else domain}') from None
        connection.sendall(json.dumps(dict(fields, op=op)).encode() + b'\n')
        data = b''
        try:
            while not data.endswith(b'\n'):
                chunk = connection.recv(65536)
                if not chunk:
                    break
                data += chunk
        except socket.timeout:
            raise TimeoutError(f'the supervisor did not answer {op!r} within {wait:g} s') \
                from None
    if not data:
        raise NoSupervisor('the supervisor closed the connection without an answer')
    return json.loads(data.decode())
