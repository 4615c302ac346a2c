"""The simulated team: N vehicles, each its own MAVLink endpoint, flying one shared physics.

:class:`TeamPhysics` is the team without the wire (autopilots, controllers, dynamics);
:class:`TeamSimulator` is the whole simulator without ROS: per call of :meth:`step` it reads
every vehicle's link, runs the controllers and the dynamics in sub-steps of at most
``max_step`` seconds, advances the autopilots' logic, and sends the telemetry that is due. The
ROS node (``flight_sim_node``) calls it from a timer and publishes UWB poses and ground truth;
benchmarks call it directly. Time is passed in (s, monotonic).
"""

import math
import select

from formation_core.flatness import thrust_attitude
from formation_core.ned import enu_to_ned, wrap_angle
import numpy as np

from flight_sim.autopilot import Autopilot, AutopilotConfig, control, ControlTargets, steer
from flight_sim.dynamics import DynamicsConfig, TeamDynamics
from flight_sim.vehicle import SimVehicle

#: A gap between two steps longer than this (a paused process) is not integrated, s.
MAX_GAP = 0.5
#: Most datagrams read from one vehicle's link per :meth:`TeamSimulator.receive`.
READ_LIMIT = 64


def default_homes(n, spacing=2.0, columns=3, origin=(1.5, 1.5, 0.0)):
    """Start positions on the floor: rows of ``columns`` drones, ``spacing`` m apart.

    Parameters
    ----------
    n : int
        Number of drones.
    spacing : float, optional
        Distance between neighbours, m.
    columns : int, optional
        Drones per row (along x).
    origin : tuple of 3 floats, optional
        Home of drone 0, m, world ENU.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        m, world ENU; the default room (7 m x 16 m) holds 24 drones this way.
    """
    index = np.arange(int(n))
    homes = np.zeros((int(n), 3))
    homes[:, 0] = origin[0] + spacing * (index % columns)
    homes[:, 1] = origin[1] + spacing * (index // columns)
    homes[:, 2] = origin[2]
    return homes


class TeamPhysics:
    """The team without the wire: autopilots, their controllers and the dynamics.

    Parameters
    ----------
    homes : array_like, shape (n, 3)
        Start positions on the floor, m, world ENU.
    now : float
        Start time, s.
    autopilot : AutopilotConfig
    dynamics : DynamicsConfig
    yaws : sequence of float or None
        Initial headings, rad, ENU (default 0: facing east); the autopilots turn them as their
        targets say (:func:`flight_sim.autopilot.steer`).
    max_step : float
        Longest integration sub-step, s.
    external_nav : sequence of bool or None
        Per vehicle: no position source of its own (indoors), it needs external positions and
        the EKF origin from the ground station (default: none does).
    """

    def __init__(self, homes, now, autopilot=AutopilotConfig(), dynamics=DynamicsConfig(),
                 yaws=None, max_step=0.01, external_nav=None):
        homes = np.asarray(homes, dtype=float).reshape(-1, 3)
        n = len(homes)
        if not n:
            raise ValueError('the simulator needs at least one vehicle')
        if not max_step > 0.0:
            raise ValueError(f'max_step must be > 0, got {max_step}')
        yaws = [0.0] * n if yaws is None else [float(y) for y in yaws]
        if len(yaws) != n:
            raise ValueError(f'yaws has {len(yaws)} entries for {n} drones')
        external_nav = [False] * n if external_nav is None else [bool(e) for e in external_nav]
        if len(external_nav) != n:
            raise ValueError(f'external_nav has {len(external_nav)} entries for {n} drones')
        self.time = float(now)
        self.max_step = float(max_step)
        self.config = autopilot
        self.dynamics = TeamDynamics(homes, dynamics)
        self.targets = ControlTargets(n)
        self.autopilots = [Autopilot(autopilot, self.targets, i, homes[i], yaws[i], now,
                                     external_nav[i]) for i in range(n)]
        self.attitude = np.zeros((n, 3))
        self.attitude[:, 2] = self.yaw
        self.rates = np.zeros((n, 3))

    def __len__(self):
        return len(self.autopilots)

    @property
    def position(self):
        """True positions, (n, 3), m, world ENU."""
        return self.dynamics.position

    @property
    def velocity(self):
        """True velocities, (n, 3), m/s, world ENU."""
        return self.dynamics.velocity

    @property
    def yaw(self):
        """Current headings, (n,), rad, ENU."""
        return self.targets.heading

    def advance(self, now):
        """Integrate up to ``now`` and let every autopilot's logic react.

        Parameters
        ----------
        now : float
            Simulation time, s; at most ``MAX_GAP`` s since the last call are
            integrated.
        """
        elapsed = now - self.time
        if elapsed > 0.0:
            self.integrate(min(elapsed, MAX_GAP))
        self.time = max(self.time, now)
        position, velocity = self.dynamics.position, self.dynamics.velocity
        floor = self.dynamics.on_floor().tolist()
        for i, autopilot in enumerate(self.autopilots):
            autopilot.update(now, position[i], velocity[i], floor[i])

    def integrate(self, duration):
        """Run controllers and dynamics for ``duration`` seconds in sub-steps.

        Parameters
        ----------
        duration : float
            Time to integrate, s, cut into sub-steps of at most ``max_step``.
        """
        steps = max(1, math.ceil(duration / self.max_step - 1e-9))
        dt = duration / steps
        targets = self.targets
        for _ in range(steps):
            command = control(targets, self.position, self.velocity, dt, self.config)
            self.dynamics.step(command, targets.motors, targets.grounded, dt)
            steer(targets, dt, self.config)
        _, roll, pitch = thrust_attitude(self.dynamics.acceleration, self.yaw)
        level = ~targets.motors | targets.grounded
        roll[level] = 0.0
        pitch[level] = 0.0
        attitude = np.stack([roll, pitch, self.yaw], axis=1)
        change = attitude - self.attitude
        change[:, 2] = wrap_angle(change[:, 2])          # a turn through +-pi is small
        self.rates = change / duration
        self.attitude = attitude


class TeamSimulator:
    """N simulated vehicles on the wire.

    Parameters
    ----------
    names : sequence of str
    urls : sequence of str
        Vehicle-side connection URLs (``udpin:127.0.0.1:14600`` ...).
    sysids : sequence of int
    homes : array_like, shape (n, 3)
        Start positions on the floor, m, world ENU.
    now : float
        Start time, s.
    autopilot, dynamics, yaws, max_step
        As for :class:`TeamPhysics`.
    telemetry_rate : float
        Default ``LOCAL_POSITION_NED``/``ATTITUDE`` rate, Hz.
    signing_key : bytes or None
        Enforce MAVLink 2 signing with this key on every vehicle.
    on_setpoint : callable or None
        Passed to every :class:`~flight_sim.vehicle.SimVehicle`.
    external_nav : sequence of bool or None
        As for :class:`TeamPhysics`.
    """

    def __init__(self, names, urls, sysids, homes, now, autopilot=AutopilotConfig(),
                 dynamics=DynamicsConfig(), telemetry_rate=10.0, signing_key=None, yaws=None,
                 max_step=0.01, on_setpoint=None, external_nav=None):
        names, urls, sysids = list(names), list(urls), [int(s) for s in sysids]
        n = len(names)
        for what, values in (('urls', urls), ('sysids', sysids)):
            if len(values) != n:
                raise ValueError(f'{what} has {len(values)} entries for {n} drones')
        if len(set(names)) != n:
            raise ValueError(f'drone names must be unique, got {names}')
        if np.asarray(homes).size != 3 * n:
            raise ValueError(f'homes needs 3 numbers per drone ({3 * n} for {n} drones)')
        self.names = names
        self.physics = TeamPhysics(homes, now, autopilot, dynamics, yaws, max_step,
                                   external_nav)
        self.vehicles = []
        try:
            for i, autopilot_i in enumerate(self.physics.autopilots):
                self.vehicles.append(SimVehicle(names[i], urls[i], sysids[i], autopilot_i, now,
                                                telemetry_rate=telemetry_rate,
                                                signing_key=signing_key,
                                                on_setpoint=on_setpoint))
        except Exception:
            self.close()
            raise
        # UDP sockets keep their descriptors (TCP and serial may not: read as they come)
        self._datagram_fds = None
        if all(v.datagram and v.fileno is not None for v in self.vehicles):
            self._datagram_fds = [v.fileno for v in self.vehicles]
            self._by_fd = dict(zip(self._datagram_fds, self.vehicles))

    def __len__(self):
        return len(self.vehicles)

    @property
    def position(self):
        """True positions, (n, 3), m, world ENU."""
        return self.physics.position

    @property
    def velocity(self):
        """True velocities, (n, 3), m/s, world ENU."""
        return self.physics.velocity

    @property
    def attitude(self):
        """Roll, pitch, yaw of every FLU body in ENU, (n, 3), rad."""
        return self.physics.attitude

    @property
    def rates(self):
        """Body rates (FLU), (n, 3), rad/s."""
        return self.physics.rates

    @property
    def time(self):
        """Time of the state above (the last :meth:`step`), s, on the clock given to it."""
        return self.physics.time

    def close(self):
        """Close every vehicle's connection."""
        for vehicle in self.vehicles:
            vehicle.close()

    def receive(self, now):
        """Handle what arrived on every link (without blocking).

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        if self._datagram_fds is not None:
            self._receive_datagrams(now)
            return
        waiting = self.vehicles
        fds = [v.fileno for v in self.vehicles]
        if all(fd is not None for fd in fds):
            ready, _, _ = select.select(fds, [], [], 0.0)
            ready = set(ready)
            waiting = [v for v, fd in zip(self.vehicles, fds) if fd in ready]
        for vehicle in waiting:
            i = vehicle.autopilot.index
            vehicle.receive(now, self.position[i].copy(), self.velocity[i].copy())

    def _receive_datagrams(self, now):
        """:meth:`receive` for a team all on UDP (fixed descriptors): one datagram from each
        vehicle select says has one, in rounds (at most ``READ_LIMIT``) until none has more,
        rather than one more read per vehicle to find its socket empty."""
        fds, by_fd = self._datagram_fds, self._by_fd
        position = velocity = None
        for _ in range(READ_LIMIT):
            ready, _, _ = select.select(fds, [], [], 0.0)
            if not ready:
                return
            if position is None:    # the state the handlers see (the physics does not move)
                position, velocity = self.position.copy(), self.velocity.copy()
            for fd in ready:
                vehicle = by_fd[fd]
                i = vehicle.autopilot.index
                vehicle.receive(now, position[i], velocity[i], limit=1)
            fds = ready

    def step(self, now):
        """Receive, integrate up to ``now``, update the autopilots, send due telemetry.

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        self.receive(now)
        self.physics.advance(now)
        self.send(now)

    def send(self, now):
        """Send every vehicle's telemetry that is due at ``now`` (the state of the last
        :meth:`step`).

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        physics = self.physics
        position, velocity = physics.position, physics.velocity
        attitude, rates = physics.attitude, physics.rates
        ned = [None] * len(self.vehicles)
        if any(now >= vehicle.earliest_due for vehicle in self.vehicles):
            # a stream is due: the team's LOCAL_POSITION_NED values in one conversion
            ned = np.concatenate((enu_to_ned(position), enu_to_ned(velocity)), axis=1).tolist()
        for i, vehicle in enumerate(self.vehicles):
            vehicle.send_due(now, position[i], velocity[i], attitude[i], rates[i], ned[i])
