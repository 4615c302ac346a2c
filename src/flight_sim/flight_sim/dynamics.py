"""Translational dynamics of a simulated team, vectorized over the drones.

Each drone is a point mass in world ENU. The autopilot's inner loop turns a commanded kinematic
acceleration into an achieved one with a first-order lag, after clipping it to what the airframe
can do (tilt and thrust, :func:`formation_core.flatness.limit_acceleration`); linear drag and the
downwash of drones flying above act on top. The floor stops a falling drone; a drone that sits
on the ground is held there. Time steps are passed in (s); nothing reads a clock.
"""

from dataclasses import dataclass, field
import math

from formation_core.flatness import ActuatorLimits, GRAVITY, limit_acceleration
import numpy as np


@dataclass(frozen=True)
class DynamicsConfig:
    """Physical settings of the simulated airframes.

    Parameters
    ----------
    lag : float
        Time constant of the inner loop (commanded -> achieved acceleration), s; 0 = none.
    drag : float
        Linear drag coefficient, 1/s (drag acceleration ``-drag * v``).
    limits : ActuatorLimits
        Tilt and thrust limits applied to the commanded acceleration.
    downwash_accel : float
        Downward acceleration, m/s^2, on a drone right below another one (0 = no downwash).
    downwash_radius : float
        Horizontal distance, m, at which the downwash vanishes (it falls off linearly).
    downwash_height : float
        Vertical distance below the upper drone, m, at which the downwash vanishes.
    """

    lag: float = 0.1
    drag: float = 0.1
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)
    downwash_accel: float = 3.0
    downwash_radius: float = 0.6
    downwash_height: float = 2.0

    def __post_init__(self):
        for name in ('lag', 'drag', 'downwash_accel'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be finite and >= 0, got {value}')
        for name in ('downwash_radius', 'downwash_height'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be finite and > 0, got {value}')


def downwash(positions, peak, radius, height):
    """Downwash acceleration on every drone from the drones above it.

    A drone at horizontal distance ``d`` and height ``h > 0`` below another one gets
    ``-peak * (1 - d / radius) * (1 - h / height)`` along z when ``d < radius`` and
    ``h < height``; contributions of several drones above add up.

    Parameters
    ----------
    positions : array_like, shape (n, 3)
        Drone positions, m, world ENU.
    peak : float
        m/s^2.
    radius, height : float
        m.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        Disturbance accelerations, m/s^2 (only z is non-zero, and it is <= 0).
    """
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f'positions must have shape (n, 3), got {positions.shape}')
    result = np.zeros_like(positions)
    n = len(positions)
    if peak == 0.0 or n < 2:
        return result
    # the pairs that can feel anything, found with cheap tests on the (n, n) grid: j above i
    # by less than the height and within the radius along x and along y; the weight only of
    # those (every other pair weighs exactly 0)
    x, y, z = positions[:, 0], positions[:, 1], positions[:, 2]
    above = z[None, :] - z[:, None]                            # [i, j] = z_j - z_i
    near = (above > 0.0) & (above < height)
    near &= np.abs(x[None, :] - x[:, None]) < radius
    near &= np.abs(y[None, :] - y[:, None]) < radius
    i, j = np.nonzero(near)
    delta = positions[j] - positions[i]
    horizontal = np.hypot(delta[:, 0], delta[:, 1])
    weight = (np.clip(1.0 - horizontal / radius, 0.0, None)
              * np.clip(1.0 - delta[:, 2] / height, 0.0, None))
    result[:, 2] = -peak * np.bincount(i, weights=weight, minlength=n)
    return result


class TeamDynamics:
    """Point-mass states of the team (world ENU, m, m/s, m/s^2).

    Parameters
    ----------
    positions : array_like, shape (n, 3)
        Initial positions; drones start at rest.
    config : DynamicsConfig
    ground : array_like, shape (n,)
        Floor height under each drone, m (default: the initial z).
    """

    def __init__(self, positions, config=DynamicsConfig(), ground=None):
        positions = np.asarray(positions, dtype=float)
        if positions.ndim != 2 or positions.shape[1] != 3 or not np.all(np.isfinite(positions)):
            raise ValueError(f'positions must be a finite (n, 3) array, got {positions.shape}')
        self.config = config
        self.position = positions.copy()
        self.velocity = np.zeros_like(positions)
        self.acceleration = np.zeros_like(positions)   # achieved (inner loop output)
        self.disturbance = np.zeros_like(positions)    # downwash of the last step
        self.ground = (positions[:, 2].copy() if ground is None
                       else np.asarray(ground, dtype=float).reshape(len(positions)))
        self.saturated = np.zeros(len(positions), dtype=bool)

    def __len__(self):
        return len(self.position)

    def step(self, command, motors, grounded, dt):
        """Advance the team by ``dt`` seconds.

        Parameters
        ----------
        command : array_like, shape (n, 3)
            Commanded kinematic acceleration, m/s^2, world ENU (hover = 0).
        motors : array_like of bool, shape (n,)
            Motors spinning (armed); a drone without them only has gravity (and the floor).
        grounded : array_like of bool, shape (n,)
            The autopilot keeps the drone on the ground (landed, not taking off).
        dt : float
            s, > 0.
        """
        if not dt > 0.0:
            raise ValueError(f'dt must be > 0, got {dt}')
        config = self.config
        motors = np.asarray(motors, dtype=bool)
        grounded = np.asarray(grounded, dtype=bool)
        command = np.asarray(command, dtype=float)
        # (the masked updates are skipped where their mask is empty: a flying team has all
        # motors on, none grounded and none on the floor)
        every = bool(motors.all())
        if every:
            target, saturated = limit_acceleration(command, config.limits)
            self.saturated[:] = saturated
        else:
            target = np.empty_like(self.acceleration)
            target[:] = (0.0, 0.0, -GRAVITY)
            if motors.any():
                limited, saturated = limit_acceleration(command[motors], config.limits)
                target[motors] = limited
                self.saturated[:] = False
                self.saturated[motors] = saturated
        alpha = 1.0 if config.lag == 0.0 else 1.0 - math.exp(-dt / config.lag)
        self.acceleration += alpha * (target - self.acceleration)
        if not every:
            self.acceleration[~motors] = target[~motors]
        self.disturbance = downwash(self.position, config.downwash_accel,
                                    config.downwash_radius, config.downwash_height)
        total = self.acceleration + self.disturbance - config.drag * self.velocity
        any_grounded = bool(grounded.any())
        if any_grounded:
            held = self.position[grounded].copy()
        self.velocity += total * dt
        self.position += self.velocity * dt
        if any_grounded:
            self.position[grounded] = held
        # the floor: nothing goes through it; a grounded drone sits still on it
        floor = self.position[:, 2] <= self.ground
        if not (any_grounded or floor.any()):
            return
        self.position[floor, 2] = self.ground[floor]
        self.velocity[floor, 2] = np.maximum(self.velocity[floor, 2], 0.0)
        resting = grounded | (floor & ~motors)
        self.position[resting, 2] = self.ground[resting]
        self.velocity[resting] = 0.0
        self.acceleration[resting] = 0.0

    def on_floor(self, tolerance=0.02):
        """Which drones touch the floor (within ``tolerance`` m).

        Parameters
        ----------
        tolerance : float, optional
            Height above the floor that still counts as touching, m.
        """
        return self.position[:, 2] <= self.ground + tolerance
