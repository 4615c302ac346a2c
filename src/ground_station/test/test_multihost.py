"""Nodes on two hosts find each other over DDS: two network namespaces joined by a veth pair.

Each namespace is a host of its own (its own interfaces, addresses, loopback and UDP ports);
the test makes both, their veth pair and addresses, and deletes them afterwards, also when a
case fails. Every process gets ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: Fast DDS's shared-memory
transport does not stop at a network namespace (``/dev/shm`` is the machine's), so without it
the data of participants that discovered each other could skip the network; with UDP only,
what crosses has crossed the veth link.

- the config's ``network: {discovery_range: SUBNET, domain_id: ...}``: pattern_server started by
  its run script in one namespace answers ``ListPatterns`` from a client in the other whose
  environment is ``launch.network_environment`` of the same config;
- LOCALHOST with ``ROS_STATIC_PEERS`` naming the other host: a talker's messages reach a
  listener in the other namespace;
- LOCALHOST without peers (the default): they do not, for as long as the others took.

Needs root and ``ip`` (iproute2); skipped with the reason otherwise.
"""

import os
import shutil
import subprocess
import sys
import textwrap
import time

from formation_core import topics
from formation_core.team import load_team
from ground_station.launch import network_environment
import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))
ADDRESS_A, ADDRESS_B = '10.231.0.1', '10.231.0.2'

TALKER = textwrap.dedent("""\
    import sys, time
    import rclpy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node('multihost_talker')
    publisher = node.create_publisher(String, '/multihost_probe', 10)
    deadline = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < deadline:
        publisher.publish(String(data='across'))
        rclpy.spin_once(node, timeout_sec=0.1)
    """)

LISTENER = textwrap.dedent("""\
    import signal, sys, time
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))   # asked to stop: report
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('multihost_listener')
    got = []
    node.create_subscription(String, '/multihost_probe', got.append, 10)
    deadline = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < deadline and len(got) < 3 and not stop:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(f'received {len(got)}', flush=True)
    """)

CLIENT = textwrap.dedent("""\
    import sys, time
    import rclpy
    from formation_msgs.srv import ListPatterns
    rclpy.init()
    node = rclpy.create_node('multihost_client')
    client = node.create_client(ListPatterns, sys.argv[2])
    deadline = time.monotonic() + float(sys.argv[1])
    answer = None
    while time.monotonic() < deadline and answer is None:
        if client.wait_for_service(timeout_sec=0.5):
            future = client.call_async(ListPatterns.Request())
            rclpy.spin_until_future_complete(node, future,
                                             timeout_sec=max(0.1, deadline - time.monotonic()))
            answer = future.result()
    print('patterns: ' + (' '.join(answer.names) if answer else 'none'), flush=True)
    """)


def _ip(*args):
    subprocess.run(['ip', *args], check=True, capture_output=True, text=True, timeout=10)


@pytest.fixture
def hosts():
    """Two namespaces ``(a, b)`` joined by a veth pair, 10.231.0.1/24 and 10.231.0.2/24."""
    if shutil.which('ip') is None:
        pytest.skip('needs ip (iproute2) to create network namespaces')
    if os.geteuid() != 0:
        pytest.skip('needs root to create network namespaces')
    tag = os.getpid()
    a, b = f'fmhost_a_{tag}', f'fmhost_b_{tag}'
    made = []
    try:
        for name in (a, b):
            _ip('netns', 'add', name)
            made.append(name)
        _ip('link', 'add', f'fva{tag}', 'type', 'veth', 'peer', 'name', f'fvb{tag}')
        for name, link, address in ((a, f'fva{tag}', ADDRESS_A), (b, f'fvb{tag}', ADDRESS_B)):
            _ip('link', 'set', link, 'netns', name)
            _ip('-n', name, 'addr', 'add', f'{address}/24', 'dev', link)
            _ip('-n', name, 'link', 'set', link, 'up')
            _ip('-n', name, 'link', 'set', 'lo', 'up')
            # the LAN's route for multicast (SUBNET discovery), as a host's default route is
            _ip('-n', name, 'route', 'add', '224.0.0.0/4', 'dev', link)
    except (subprocess.CalledProcessError, OSError) as error:
        for name in made:
            subprocess.run(['ip', 'netns', 'del', name], capture_output=True, timeout=10)
        pytest.skip(f'cannot create network namespaces here: {error}')
    processes = []
    try:
        yield a, b, processes
    finally:
        for process in processes:
            if process.poll() is None:
                process.kill()
            process.wait(timeout=10)
        for name in made:
            subprocess.run(['ip', 'netns', 'del', name], capture_output=True, timeout=10)


def _env(**values):
    env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    env.pop('ROS_STATIC_PEERS', None)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.update(values)
    return env


def _start(processes, namespace, args, env):
    process = subprocess.Popen(['ip', 'netns', 'exec', namespace, *args], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    processes.append(process)
    return process


def _output(process, timeout):
    out, _ = process.communicate(timeout=timeout)
    return out


def test_nodes_in_two_namespaces_meet_over_subnet_and_static_peers_not_over_localhost(
        hosts, tmp_path):
    a, b, processes = hosts
    config = tmp_path / 'two_hosts.yaml'
    config.write_text(textwrap.dedent("""\
        drones:
          - {name: drone_0, mavlink_url: 'udpout:127.0.0.1:14600', home: [2.0, 4.0, 0.0]}
          - {name: drone_1, mavlink_url: 'udpout:127.0.0.1:14601', home: [5.0, 4.0, 0.0]}
        network: {discovery_range: SUBNET, domain_id: 41}
        """))
    network = network_environment(load_team(config), {})
    assert network['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert network['ROS_DOMAIN_ID'] == '41'
    wait = 25.0
    # 1. the config's SUBNET: a project node started by its run script, a client elsewhere
    server = _start(processes, a, [os.path.join(ROOT, 'scripts', 'pattern_server'),
                                   str(config), '--params-dir', str(tmp_path)], _env())
    client = _start(processes, b, [sys.executable, '-c', CLIENT, str(wait),
                                   topics.LIST_PATTERNS],
                    _env(**{k: v for k, v in network.items() if v is not None}))
    # 2. LOCALHOST with static peers: each side names the other host (domain 42)
    peers = [
        _start(processes, a, [sys.executable, '-c', TALKER, str(wait)],
               _env(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_STATIC_PEERS=ADDRESS_B,
                    ROS_DOMAIN_ID='42')),
        _start(processes, b, [sys.executable, '-c', LISTENER, str(wait)],
               _env(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_STATIC_PEERS=ADDRESS_A,
                    ROS_DOMAIN_ID='42'))]
    # 3. LOCALHOST, no peers (domain 43): must not meet
    alone = [
        _start(processes, a, [sys.executable, '-c', TALKER, str(wait)],
               _env(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID='43')),
        _start(processes, b, [sys.executable, '-c', LISTENER, str(wait)],
               _env(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID='43'))]
    started = time.monotonic()
    answer = _output(client, wait + 15.0)
    assert 'patterns: ' in answer and 'circle' in answer, answer + _stop(server)
    heard = _output(peers[1], wait + 15.0)
    assert 'received 3' in heard, heard
    # the LOCALHOST pair had as long as both crossings took, and 2 s more: it heard nothing
    took = time.monotonic() - started
    assert alone[1].poll() is None, 'the LOCALHOST listener ended before it was asked to'
    time.sleep(2.0)
    alone[1].terminate()
    lonely = _output(alone[1], 15.0)
    assert 'received 0' in lonely, lonely
    assert took < wait, f'the crossings took {took:.1f} s of the {wait:.0f} s the pair had'


def _stop(process):
    if process.poll() is None:
        process.terminate()
    try:
        out, _ = process.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        out, _ = process.communicate(timeout=10)
    return '\n--- pattern_server ---\n' + (out or '')[-2000:]
