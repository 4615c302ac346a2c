"""Differential flatness of the quadrotor: thrust and attitude from acceleration.

With the flat outputs position and a fixed yaw, the specific thrust vector is
``f = a + g e_z`` (world ENU, m/s^2): the collective thrust per unit mass is ``|f|`` and the
body z axis points along ``f``. Roll and pitch are the ZYX Euler angles (body FLU) that turn
``e_z`` onto ``f`` after the yaw. The one implementation for the smoother's feasibility check,
the controller's output limits and the simulator's actuator limits.
"""

from dataclasses import dataclass
import math

import numpy as np

#: Standard gravity, m/s^2.
GRAVITY = 9.80665


@dataclass(frozen=True)
class ActuatorLimits:
    """What the airframe can do.

    Parameters
    ----------
    max_tilt : float
        Largest angle between body z and world z, rad (default 30 degrees).
    thrust_min, thrust_max : float
        Range of the collective thrust per unit mass (specific thrust), m/s^2
        (default 0.4 g .. 1.6 g).
    """

    max_tilt: float = math.radians(30.0)
    thrust_min: float = 0.4 * GRAVITY
    thrust_max: float = 1.6 * GRAVITY

    def __post_init__(self):
        if not 0.0 < self.max_tilt < math.pi / 2:
            raise ValueError(f'max_tilt must be in (0, pi/2) rad, got {self.max_tilt}')
        if not 0.0 <= self.thrust_min < GRAVITY < self.thrust_max:
            raise ValueError('thrust range must satisfy 0 <= thrust_min < g < thrust_max, got '
                             f'[{self.thrust_min}, {self.thrust_max}]')


def _acceleration(acceleration):
    acceleration = np.asarray(acceleration, dtype=float)
    if acceleration.shape[-1:] != (3,):
        raise ValueError(f'acceleration must have shape (..., 3), got {acceleration.shape}')
    return acceleration


def thrust_attitude(acceleration, yaw=0.0, gravity=GRAVITY):
    """Collective specific thrust, roll and pitch that produce an acceleration.

    Parameters
    ----------
    acceleration : array_like, shape (..., 3)
        Kinematic acceleration, m/s^2, world ENU (hover is zero).
    yaw : float or array_like
        Heading, rad, about world z from world x.
    gravity : float
        m/s^2.

    Returns
    -------
    thrust : numpy.ndarray, shape (...)
        ``|a + g e_z|``, m/s^2.
    roll, pitch : numpy.ndarray, shape (...)
        ZYX Euler angles of the body (FLU), rad.
    """
    force = _acceleration(acceleration) + np.array([0.0, 0.0, gravity])
    cos_yaw, sin_yaw = np.cos(yaw), np.sin(yaw)
    forward = cos_yaw * force[..., 0] + sin_yaw * force[..., 1]
    left = -sin_yaw * force[..., 0] + cos_yaw * force[..., 1]
    up = force[..., 2]
    thrust = np.linalg.norm(force, axis=-1)
    pitch = np.arctan2(forward, up)
    roll = np.arctan2(-left, np.hypot(forward, up))
    return thrust, roll, pitch


def tilt(acceleration, gravity=GRAVITY):
    """Angle between the thrust vector and world z, rad, for a kinematic acceleration.

    Parameters
    ----------
    acceleration : array_like, shape (..., 3)
        Kinematic acceleration, m/s^2, world ENU (gravity not included).
    gravity : float, optional
        Gravitational acceleration, m/s^2, added along world +z.
    """
    force = _acceleration(acceleration) + np.array([0.0, 0.0, gravity])
    return np.arctan2(np.hypot(force[..., 0], force[..., 1]), force[..., 2])


def limit_acceleration(acceleration, limits=ActuatorLimits(), gravity=GRAVITY):
    """Clip a commanded acceleration to what the airframe can produce.

    The vertical part is kept first (the thrust range bounds ``a_z + g``), then the horizontal
    part is scaled down, direction kept, until tilt and maximum thrust hold.

    Parameters
    ----------
    acceleration : array_like, shape (3,) or (n, 3)
        Commanded kinematic acceleration, m/s^2, world ENU.
    limits : ActuatorLimits
    gravity : float

    Returns
    -------
    limited : numpy.ndarray, same shape
    saturated : bool or numpy.ndarray of bool
        True where the command was changed.
    """
    acceleration = _acceleration(acceleration)
    if not np.all(np.isfinite(acceleration)):
        raise ValueError('acceleration must be finite')
    vertical = np.clip(acceleration[..., 2], max(limits.thrust_min, 1e-6) - gravity,
                       limits.thrust_max - gravity)
    up = vertical + gravity
    horizontal = acceleration[..., :2]
    norm = np.hypot(horizontal[..., 0], horizontal[..., 1])
    allowed = np.minimum(up * math.tan(limits.max_tilt),
                         np.sqrt(np.maximum(limits.thrust_max ** 2 - up ** 2, 0.0)))
    scale = np.where(norm > allowed, allowed / np.maximum(norm, 1e-12), 1.0)
    limited = np.empty_like(acceleration)
    limited[..., :2] = horizontal * scale[..., None]
    limited[..., 2] = vertical
    saturated = np.any(np.abs(limited - acceleration) > 1e-12, axis=-1)
    return limited, (bool(saturated) if saturated.ndim == 0 else saturated)


def feasible(acceleration, limits=ActuatorLimits(), gravity=GRAVITY):
    """True where an acceleration needs no clipping: tilt and thrust within ``limits``.

    Parameters
    ----------
    acceleration : array_like, shape (..., 3)
        Kinematic acceleration, m/s^2, world ENU.
    limits : ActuatorLimits, optional
        Tilt (rad) and mass-normalised thrust (m/s^2) limits of the airframe.
    gravity : float, optional
        Gravitational acceleration, m/s^2.
    """
    thrust, _, _ = thrust_attitude(acceleration, 0.0, gravity)
    return ((tilt(acceleration, gravity) <= limits.max_tilt + 1e-12)
            & (thrust >= limits.thrust_min - 1e-12) & (thrust <= limits.thrust_max + 1e-12))
