"""The flight simulator node: the whole team in one process.

Each drone is a simulated autopilot on its own MAVLink link (by default it listens on
``udpin:127.0.0.1:<14600 + i>``, the peer of the bridge's default ``udpout:127.0.0.1:<14600 +
i>``). Per drone ``d`` it publishes ``/<d>/uwb/pose`` (geometry_msgs/PoseStamped, world frame,
UWB-like noise, dropouts and outliers, sensor-data QoS) at ``uwb_rate`` and
``/<d>/ground_truth/odom`` (nav_msgs/Odometry: true position and attitude in ``world``, true
velocity and body rates in the FLU body frame ``child_frame_id``, as nav_msgs requires) at
``ground_truth_rate``. Physics, MAVLink input and telemetry run in one timer at
``physics_rate``; nothing blocks.
"""

import math
import time

from formation_core import mavlink as mav
from formation_core import cdr, ros, topics
from formation_core.flatness import ActuatorLimits, GRAVITY
from formation_core.ned import quaternion_from_euler, rotation_from_euler
from formation_core.team import check_drone_names
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.exceptions import (NameValidationException, ParameterException,
                              ParameterUninitializedException)
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from flight_sim.autopilot import AutopilotConfig
from flight_sim.battery import BatteryConfig
from flight_sim.dynamics import DynamicsConfig
from flight_sim.simulator import default_homes, TeamSimulator
from flight_sim.uwb import UwbConfig, UwbModel

POSE_QOS = qos_profile_sensor_data

#: Float parameters: default and the kind of its range (:data:`_RANGES`); all read-only.
_FLOATS = {
    'physics_rate': (100.0, 'positive'),
    'telemetry_rate': (10.0, 'positive'),
    'uwb_rate': (50.0, 'positive'),
    'ground_truth_rate': (50.0, 'positive'),
    'uwb_noise': (0.1, 'non-negative'),
    'uwb_dropout_rate': (0.002, 'probability'),
    'uwb_dropout_duration': (0.2, 'non-negative'),
    'uwb_outlier_rate': (0.002, 'probability'),
    'uwb_outlier_magnitude': (1.0, 'non-negative'),
    'lag': (0.1, 'non-negative'),
    'drag': (0.1, 'non-negative'),
    'downwash_accel': (3.0, 'non-negative'),
    'downwash_radius': (0.6, 'positive'),
    'downwash_height': (2.0, 'positive'),
    'max_tilt_deg': (30.0, 'positive'),
    'thrust_min_g': (0.4, 'non-negative'),
    'thrust_max_g': (1.6, 'positive'),
    'guid_timeout': (3.0, 'positive'),
    'offboard_loss_timeout': (1.0, 'positive'),
    'takeoff_speed': (0.5, 'positive'),
    'land_speed': (0.5, 'positive'),
    'position_gain': (1.0, 'non-negative'),
    'velocity_gain': (2.0, 'non-negative'),
    'ready_delay': (1.0, 'non-negative'),
    'disarm_delay': (10.0, 'non-negative'),
    'home_amsl': (100.0, 'finite'),
    'max_yaw_rate_deg': (60.0, 'positive'),
    'yaw_travel_speed': (0.5, 'positive'),
    'ekf_start_time': (1.0, 'non-negative'),
    'ext_nav_timeout': (7.0, 'positive'),
    'ext_nav_velocity_timeout': (10.0, 'positive'),
    'ekf_failsafe_delay': (0.9, 'non-negative'),
    'takeoff_acceptance': (0.4, 'non-negative'),
    'boot_time': (0.0, 'non-negative'),
    'battery_endurance': (900.0, 'positive'),
    'battery_start': (100.0, 'percent'),
}
#: The closed range of each kind of float parameter, checked by rclpy (the descriptor's range).
_RANGES = {
    'positive': ros.POSITIVE,
    'non-negative': ros.NON_NEGATIVE,
    'probability': (0.0, 1.0),
    'finite': (-ros.FINITE, ros.FINITE),
    'percent': (0.0, 100.0),
}


def _fixed():
    return ParameterDescriptor(read_only=True)


class FlightSim(Node):
    """Simulated team of autopilots with UWB-like positioning (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('flight_sim', **kwargs)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.declare_parameter('drones', ['drone_0'], _fixed())
        self.declare_parameter('urls', Parameter.Type.STRING_ARRAY, _fixed())
        self.declare_parameter('ports', Parameter.Type.INTEGER_ARRAY, _fixed())
        self.declare_parameter('host', '127.0.0.1', _fixed())
        ros.declare(self, 'base_port', 14600, 'first UDP port (ports unset)',
                    range=(1, 65535), read_only=True)
        self.declare_parameter('sysids', Parameter.Type.INTEGER_ARRAY, _fixed())
        self.declare_parameter('homes', Parameter.Type.DOUBLE_ARRAY, _fixed())
        self.declare_parameter('yaws', Parameter.Type.DOUBLE_ARRAY, _fixed())
        self.declare_parameter('external_nav', Parameter.Type.BOOL_ARRAY, _fixed())
        ros.declare(self, 'battery_cells', 4, 'battery cells in series', range=(1, 14),
                    read_only=True)
        self.declare_parameter('autopilot', 'ardupilot', _fixed())
        self.declare_parameter('signing_key_file', '', _fixed())
        self.declare_parameter('seed', 0, _fixed())
        for name, (default, kind) in _FLOATS.items():
            ros.declare(self, name, default, range=_RANGES[kind], read_only=True)

        value = self._value
        names = list(value('drones'))
        n = len(names)
        urls = list(value('urls') or [])
        if not urls:
            ports = list(value('ports') or [value('base_port') + i for i in range(n)])
            urls = [f'udpin:{value("host")}:{port}' for port in ports]
        sysids = list(value('sysids') or range(1, n + 1))
        homes = value('homes')
        homes = default_homes(n) if not homes else np.asarray(homes, dtype=float)
        yaws = list(value('yaws') or [0.0] * n)
        external_nav = list(value('external_nav') or [False] * n)
        if homes.size != 3 * n:
            raise ValueError(f'parameter homes has {homes.size} numbers, expected 3 per drone '
                             f'({3 * n} for {n} drones)')
        for what, values in (('urls/ports', urls), ('sysids', sysids), ('yaws', yaws),
                             ('external_nav', external_nav)):
            if len(values) != n:
                raise ValueError(f'parameter {what} has {len(values)} entries for {n} drones')
        if len(set(sysids)) != n:
            self.get_logger().warning(f'duplicate sysids {sysids}: simulating them anyway '
                                      '(a fault for the bridge to report)')
        key_file = value('signing_key_file')
        limits = ActuatorLimits(max_tilt=math.radians(value('max_tilt_deg')),
                                thrust_min=value('thrust_min_g') * GRAVITY,
                                thrust_max=value('thrust_max_g') * GRAVITY)
        dynamics = DynamicsConfig(lag=value('lag'), drag=value('drag'), limits=limits,
                                  downwash_accel=value('downwash_accel'),
                                  downwash_radius=value('downwash_radius'),
                                  downwash_height=value('downwash_height'))
        autopilot = AutopilotConfig(
            autopilot=value('autopilot'), guid_timeout=value('guid_timeout'),
            offboard_loss_timeout=value('offboard_loss_timeout'),
            takeoff_speed=value('takeoff_speed'), land_speed=value('land_speed'),
            position_gain=value('position_gain'), velocity_gain=value('velocity_gain'),
            ready_delay=value('ready_delay'), disarm_delay=value('disarm_delay'),
            home_amsl=value('home_amsl'), max_yaw_rate=math.radians(value('max_yaw_rate_deg')),
            yaw_travel_speed=value('yaw_travel_speed'), ekf_start_time=value('ekf_start_time'),
            ext_nav_timeout=value('ext_nav_timeout'),
            ext_nav_velocity_timeout=value('ext_nav_velocity_timeout'),
            ekf_failsafe_delay=value('ekf_failsafe_delay'),
            takeoff_acceptance=value('takeoff_acceptance'),
            boot_time=value('boot_time'),
            battery=BatteryConfig(cells=value('battery_cells'),
                                  endurance=value('battery_endurance'),
                                  start=value('battery_start')))
        uwb = UwbConfig(noise=value('uwb_noise'), dropout_rate=value('uwb_dropout_rate'),
                        dropout_duration=value('uwb_dropout_duration'),
                        outlier_rate=value('uwb_outlier_rate'),
                        outlier_magnitude=value('uwb_outlier_magnitude'))
        self.state_stamp = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        self.sim = TeamSimulator(names, urls, sysids, homes.reshape(n, 3), time.monotonic(),
                                 autopilot=autopilot, dynamics=dynamics,
                                 telemetry_rate=value('telemetry_rate'),
                                 signing_key=mav.read_signing_key(key_file) if key_file
                                 else None, yaws=yaws, external_nav=external_nav)
        self.uwb = UwbModel(n, uwb, np.random.default_rng(value('seed')))

        # no QoS event handlers: one waitable per publisher slows every executor wake-up
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self.uwb_publishers = [
            self.create_publisher(PoseStamped, topics.uwb_pose(d), POSE_QOS,
                                  event_callbacks=quiet) for d in names]
        self.truth_publishers = [
            self.create_publisher(Odometry, topics.ground_truth(d), POSE_QOS,
                                  event_callbacks=quiet) for d in names]
        # the messages are published serialized (formation_core.cdr): a third of the CPU of
        # filling and serializing message objects, for the 2 x 50 a tick of a 50-drone team
        self.uwb_writer = cdr.PoseStampedWriter(topics.WORLD_FRAME)
        self.truth_writers = [cdr.OdometryWriter(topics.WORLD_FRAME, f'{d}/base_link')
                              for d in names]
        self.physics_timer = self.create_timer(1.0 / value('physics_rate'), self._step)
        self.uwb_timer = self.create_timer(1.0 / value('uwb_rate'), self._publish_uwb)
        self.truth_timer = self.create_timer(1.0 / value('ground_truth_rate'),
                                             self._publish_truth)
        indoor = sum(bool(e) for e in external_nav)
        self.get_logger().info(
            f'simulating {n} {autopilot.autopilot} vehicle(s)'
            + (' with signing' if key_file else '')
            + (f', {indoor} without a position of their own (external nav)' if indoor else '')
            + ': ' + ', '.join(f'{d}={u}#{s}' for d, u, s in zip(names, urls, sysids)))

    def _value(self, name):
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:       # an array left unset: empty
            return None

    def _check_parameters(self, parameters):
        """What the descriptors' ranges cannot say: names, URLs, the arrays' entries."""
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            problem = None
            if name == 'drones':
                try:
                    check_drone_names(value)
                except ValueError as error:
                    problem = str(error)
            elif name == 'autopilot':
                try:
                    mav.autopilot_id(value)
                except ValueError as error:
                    problem = str(error)
            elif name == 'urls':
                try:
                    mav.check_urls(value)
                except ValueError as error:
                    problem = str(error)
            elif name == 'ports' and value is not None:
                if any(not 0 < p < 65536 for p in value):
                    problem = 'ports must be in 1..65535'
            elif name == 'sysids' and value is not None:
                if any(not 1 <= s <= 255 for s in value):
                    problem = 'entries must be in 1..255'
            elif name in ('homes', 'yaws') and value is not None:
                if not all(math.isfinite(v) for v in value):
                    problem = 'entries must be finite'
            if problem is not None:
                return SetParametersResult(successful=False, reason=f'{name}: {problem}')
        return SetParametersResult(successful=True)

    # --- timers -----------------------------------------------------------------------------
    def _step(self):
        # the publishers below stamp the state with the ROS time of this step, not their own:
        # under load they run late and out of step with physics, and differentiated
        # velocities would spike
        self.state_stamp = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        self.sim.step(time.monotonic())

    def _publish_uwb(self):
        sec, nanosec = self.state_stamp
        measured, valid, _ = self.uwb.measure(self.sim.position, self.sim.time)
        message = self.uwb_writer.message
        for publisher, fix, ok in zip(self.uwb_publishers,
                                      np.asarray(measured, dtype=float).tolist(),
                                      valid.tolist()):
            if ok:
                publisher.publish(message(sec, nanosec, fix))

    def _publish_truth(self):
        sec, nanosec = self.state_stamp
        sim = self.sim
        positions = np.asarray(sim.position, dtype=float).tolist()
        rates = np.asarray(sim.rates, dtype=float).tolist()
        for i, publisher in enumerate(self.truth_publishers):
            attitude = sim.attitude[i]
            # nav_msgs/Odometry: the twist is in child_frame_id (the FLU body)
            publisher.publish(self.truth_writers[i].message(
                sec, nanosec, positions[i], quaternion_from_euler(*attitude).tolist(),
                (rotation_from_euler(*attitude).T @ sim.velocity[i]).tolist(), rates[i]))

    def destroy_node(self):
        if hasattr(self, 'sim'):
            self.sim.close()
        return super().destroy_node()


def main(args=None):
    errors = (ValueError, OSError, ParameterException, NameValidationException)
    return ros.run_node('flight_sim', FlightSim, args, errors=errors, rclpy_signals=True,
                        spin_errors=errors)


if __name__ == '__main__':
    raise SystemExit(main())
