"""A bridge and a simulated team on one executor, talking MAVLink over loopback UDP."""

import time

from flight_sim.flight_sim_node import FlightSim
from formation_core import topics
from formation_msgs.msg import VehicleState
from formation_msgs.srv import Takeoff
from formation_testing.isolation import free_udp_ports
from geometry_msgs.msg import AccelStamped
from mavlink_bridge.bridge_node import MavlinkBridge, STATE_QOS
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from std_srvs.srv import SetBool, Trigger


def overrides(values):
    return [Parameter(name, value=value) for name, value in values.items()]


class Rig:
    """``n`` simulated vehicles (``d0``...) and one bridge for them."""

    def __init__(self, ros, n=1, sim=None, bridge=None, start_bridge=True):
        self.ros = ros
        self.names = [f'd{i}' for i in range(n)]
        self.ports = free_udp_ports(n)
        homes = []
        for i in range(n):
            homes += [1.0 + 2.0 * i, 2.0, 0.0]
        sim_parameters = {'drones': self.names, 'ports': self.ports, 'homes': homes,
                          'ready_delay': 0.5, 'takeoff_speed': 1.0, 'uwb_rate': 10.0,
                          'ground_truth_rate': 10.0, 'downwash_accel': 0.0}
        sim_parameters.update(sim or {})
        self.sim_node = ros.add(FlightSim(context=ros.context,
                                          parameter_overrides=overrides(sim_parameters)))
        self.bridge_parameters = {'drones': self.names,
                                  'urls': [f'udpout:127.0.0.1:{p}' for p in self.ports],
                                  **(bridge or {})}
        self.bridge = None
        # a deeper reader than the bridge's depth 1: a state published only to carry a
        # warning (then replaced) is kept for the tests
        history = QoSProfile(depth=50, reliability=STATE_QOS.reliability,
                             durability=STATE_QOS.durability)
        self.states = {d: ros.collect(VehicleState, topics.mavlink_state(d), history)
                       for d in self.names}
        self.publishers = {d: ros.publisher(AccelStamped, topics.setpoint_accel(d),
                                            qos_profile_sensor_data) for d in self.names}
        if start_bridge:
            self.start_bridge()

    def start_bridge(self, **extra):
        parameters = {**self.bridge_parameters, **extra}
        self.bridge = self.ros.add(MavlinkBridge(context=self.ros.context,
                                                 parameter_overrides=overrides(parameters)))
        return self.bridge

    # --- views --------------------------------------------------------------------------------
    @property
    def sim(self):
        return self.sim_node.sim

    def vehicle(self, drone='d0'):
        return self.sim.vehicles[self.names.index(drone)]

    def position(self, drone='d0'):
        return self.sim.position[self.names.index(drone)].copy()

    def velocity(self, drone='d0'):
        return self.sim.velocity[self.names.index(drone)].copy()

    def link(self, drone='d0'):
        return self.bridge.links[self.names.index(drone)]

    def state(self, drone='d0'):
        states = self.states[drone]
        return states[-1] if states else None

    def wait_message(self, text, drone='d0', timeout=15.0):
        """Wait until some VehicleState of ``drone`` carried ``text`` in its message."""
        self.ros.wait_for(lambda: any(text in s.message for s in self.states[drone]), timeout,
                          f'a VehicleState of {drone} saying {text!r}')

    def wait_state(self, predicate, drone='d0', timeout=15.0, what='the vehicle state'):
        self.ros.wait_for(lambda: self.state(drone) is not None and predicate(self.state(drone)),
                          timeout, f'{what} of {drone} (last: {self.state(drone)})')

    # --- actions ------------------------------------------------------------------------------
    def call(self, kind, drone='d0', timeout=20.0, **request):
        service = {'arm': (SetBool, topics.arm_service), 'mode': (Trigger, topics.mode_service),
                   'takeoff': (Takeoff, topics.takeoff_service),
                   'land': (Trigger, topics.land_service)}[kind]
        srv_type, name = service
        return self.ros.call(srv_type, name(drone), srv_type.Request(**request), timeout)

    def fly(self, drone='d0', altitude=0.6):
        """Setpoint mode, arm, take off (ArduPilot order; PX4: arm, take off, OFFBOARD)."""
        self.wait_state(lambda s: s.connected, drone, what='connection')
        px4 = self.state(drone).autopilot == VehicleState.AUTOPILOT_PX4
        if not px4:
            response = self.call('mode', drone)
            assert response.success, response.message
        response = self.call('arm', drone, data=True)
        assert response.success, response.message
        response = self.call('takeoff', drone, altitude=altitude)
        assert response.success, response.message
        self.wait_state(lambda s: s.landed_state == VehicleState.LANDED_STATE_IN_AIR, drone,
                        what='IN_AIR')
        if px4:
            response = self.call('mode', drone)
            assert response.success, response.message
        self.wait_state(lambda s: s.accepting_setpoints, drone, what='accepting setpoints')

    def publish(self, acceleration, drone='d0', frame='world'):
        msg = AccelStamped()
        msg.header.frame_id = frame
        msg.header.stamp = self.ros.helper.get_clock().now().to_msg()
        msg.accel.linear.x, msg.accel.linear.y, msg.accel.linear.z = acceleration
        self.publishers[drone].publish(msg)

    def stream(self, acceleration, seconds, rate=50.0, drone='d0', frame='world'):
        """Publish a constant setpoint at ``rate`` Hz for ``seconds`` while spinning."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.publish(acceleration, drone, frame)
            self.ros.spin_for(1.0 / rate)


class Recorder:
    """Every SET_POSITION_TARGET_LOCAL_NED a simulated vehicle receives: (time, message)."""

    def __init__(self, vehicle):
        self.received = []
        vehicle.on_setpoint = self

    def __call__(self, vehicle, msg, now, accepted):
        self.received.append((time.monotonic(), msg))

    def since(self, start, type_mask=None):
        return [m for t, m in self.received
                if t >= start and (type_mask is None or m.type_mask == type_mask)]


@pytest.fixture
def rig(ros):
    return lambda **kwargs: Rig(ros, **kwargs)


@pytest.fixture
def recorder():
    return Recorder
