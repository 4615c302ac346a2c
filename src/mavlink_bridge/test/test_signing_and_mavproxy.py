"""MAVLink 2 signing between bridge and vehicle, and MAVProxy as a router between them."""

import os
import sys
import time

from formation_core import mavlink as mav
from formation_core.mavlink import mavlink
from formation_testing.isolation import free_udp_ports
import pytest

KEY = bytes.fromhex('5f' * 16 + 'a3' * 16)
OTHER = bytes(32)


@pytest.mark.parametrize('bridge_key', ['right', 'wrong', 'none'])
def test_signing_right_key_accepted_wrong_or_missing_key_rejected(rig, tmp_path, bridge_key):
    vehicle_file = tmp_path / 'vehicle.key'
    vehicle_file.write_text(KEY.hex())
    bridge = {'command_timeout': 1.0}
    if bridge_key != 'none':
        key_file = tmp_path / 'bridge.key'
        key_file.write_bytes(KEY if bridge_key == 'right' else OTHER)   # raw 32 bytes
        bridge['signing_key_file'] = str(key_file)
    r = rig(sim={'signing_key_file': str(vehicle_file)}, bridge=bridge)
    vehicle = r.vehicle()
    if bridge_key == 'right':
        r.wait_state(lambda s: s.connected, what='the signed link')
        assert r.call('mode').success
        response = r.call('arm', data=True)
        assert response.success, response.message
        assert vehicle.autopilot.armed and vehicle.counts['bad_signature'] == 0
        assert r.link().counts['bad_signature'] == 0
        # a spoofed, unsigned disarm on the same network is rejected by the vehicle
        spoofer = mav.open_connection(f'udpout:127.0.0.1:{r.ports[0]}', 255, 190)
        try:
            for _ in range(3):
                spoofer.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                              0, 21196, 0, 0, 0, 0, 0)
            r.ros.spin_for(0.5)
        finally:
            spoofer.close()
        assert vehicle.autopilot.armed and vehicle.counts['bad_signature'] >= 3
    else:
        # the vehicle rejects the bridge's unsigned or wrongly signed heartbeats and commands;
        # with a wrong key the bridge in turn rejects the vehicle's signed messages
        r.ros.spin_for(2.5)
        assert vehicle.counts['bad_signature'] >= 2
        assert not vehicle.autopilot.armed
        if bridge_key == 'wrong':
            r.wait_message('signature')
            assert not r.state().connected
            response = r.call('arm', data=True)
            assert not response.success and 'not connected' in response.message
        else:
            # unsigned bridge: it hears the (signed) vehicle but its commands go nowhere
            r.wait_state(lambda s: s.connected, what='the one-way link')
            response = r.call('mode')
            assert not response.success and 'no COMMAND_ACK' in response.message
            assert vehicle.autopilot.mode == 'STABILIZE'
        assert not vehicle.autopilot.armed


def _mavproxy():
    path = os.path.join(os.path.dirname(sys.executable), 'mavproxy.py')
    if not os.path.exists(path):
        pytest.skip(f'MAVProxy is not installed ({path})')
    return path


def test_through_mavproxy_as_a_router(rig, processes, tmp_path, recorder):
    r = rig(start_bridge=False)
    out_port, = free_udp_ports(1)
    router = processes.start([sys.executable, _mavproxy(),
                              f'--master=udpout:127.0.0.1:{r.ports[0]}',
                              f'--out=udpin:127.0.0.1:{out_port}', '--daemon',
                              '--non-interactive', '--no-state', '--mav20',
                              '--dialect=ardupilotmega'], cwd=tmp_path)
    r.bridge_parameters['urls'] = [f'udpout:127.0.0.1:{out_port}']
    r.start_bridge()
    r.wait_state(lambda s: s.connected, timeout=60.0, what='the link through MAVProxy')
    assert router.poll() is None
    r.fly()
    log = recorder(r.vehicle())
    start_time, start = time.monotonic(), r.position()
    r.stream((0.0, 0.6, 0.0), 1.0)                     # north
    assert r.position()[1] - start[1] > 0.1
    assert len(log.since(start_time, mav.ACCELERATION_YAW)) >= 25
    response = r.call('land')
    assert response.success, response.message
    out, err = processes.stop(router)
    assert 'Detected vehicle 1:1' in out + err
