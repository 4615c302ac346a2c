"""Vehicle, limit and room types with the defaults of DESIGN.md.

Units: metres, seconds. Frame: world, ENU, origin at one floor corner of the room.
"""

from dataclasses import dataclass
import math

import numpy as np

from formation_core.validate import positive

#: Horizontal safety radius flown in the room (1.5 m horizontal safety distance), m.
FLIGHT_RADIUS = 0.75
#: Virtual radius of the paper's simulation studies (Section 7), m.
STUDY_RADIUS = 1.0
#: Downwash half-height: two drones need 2 m of vertical clearance, m.
HALF_HEIGHT = 1.0
#: Nominal (ORCA) time step, s.
NOMINAL_DT = 0.25
#: Sampling step of the smoothed trajectories, s.
SMOOTH_DT = 0.05
#: Outer-loop rate, Hz.
CONTROL_RATE = 50.0


@dataclass(frozen=True)
class Vehicle:
    """A drone as the cylinder of the separation rule.

    Parameters
    ----------
    radius : float
        Horizontal radius r, m.
    half_height : float
        Half-height h of the cylinder (downwash), m.
    """

    radius: float = FLIGHT_RADIUS
    half_height: float = HALF_HEIGHT

    def __post_init__(self):
        positive('radius', self.radius)
        positive('half_height', self.half_height)


@dataclass(frozen=True)
class Limits:
    """Translational limits of the team.

    Parameters
    ----------
    v_h, a_h : float
        Horizontal speed (m/s) and acceleration (m/s^2) norm limits.
    v_v, a_v : float
        Vertical speed (m/s) and acceleration (m/s^2) magnitude limits.
    """

    v_h: float = 1.0
    a_h: float = 1.0
    v_v: float = 0.5
    a_v: float = 0.5

    def __post_init__(self):
        for name in ('v_h', 'a_h', 'v_v', 'a_v'):
            positive(name, getattr(self, name))


@dataclass(frozen=True)
class Room:
    """Axis-aligned flight volume, world frame, m. Default: 7 m x 16 m x 6 m.

    Attributes
    ----------
    x_min, x_max : float
        Bounds along world x (east), m.
    y_min, y_max : float
        Bounds along world y (north), m.
    z_min, z_max : float
        Floor and ceiling heights (world z, up), m.
    """

    x_min: float = 0.0
    x_max: float = 7.0
    y_min: float = 0.0
    y_max: float = 16.0
    z_min: float = 0.0
    z_max: float = 6.0

    def __post_init__(self):
        for axis in 'xyz':
            low, high = getattr(self, axis + '_min'), getattr(self, axis + '_max')
            if not (math.isfinite(low) and math.isfinite(high)) or low >= high:
                raise ValueError(f'room {axis} range must be finite with min < max, '
                                 f'got [{low}, {high}]')

    @classmethod
    def from_bounds(cls, bounds):
        """Build from ``(x0, x1, y0, y1, z0, z1)``.

        Parameters
        ----------
        bounds : iterable of 6 numbers
            ``(x_min, x_max, y_min, y_max, z_min, z_max)``, m, world ENU.
        """
        values = [float(v) for v in bounds]
        if len(values) != 6:
            raise ValueError(f'room needs 6 numbers x0,x1,y0,y1,z0,z1, got {len(values)}')
        return cls(*values)

    @property
    def bounds(self):
        """``(x0, x1, y0, y1, z0, z1)``, m."""
        return (self.x_min, self.x_max, self.y_min, self.y_max, self.z_min, self.z_max)

    @property
    def lower(self):
        """Lower corner ``[x0, y0, z0]``, m."""
        return np.array([self.x_min, self.y_min, self.z_min])

    @property
    def upper(self):
        """Upper corner ``[x1, y1, z1]``, m."""
        return np.array([self.x_max, self.y_max, self.z_max])

    @property
    def center(self):
        """Centre of the volume, m."""
        return 0.5 * (self.lower + self.upper)

    def contains(self, points, margin=0.0):
        """Tell which points lie inside the room shrunk by ``margin`` on every side.

        Parameters
        ----------
        points : array_like, shape (..., 3)
            Positions, m, world frame.
        margin : float or array_like of shape (3,) or (..., 3)
            Clearance to keep from every wall, floor and ceiling, m (per point when it
            has the shape of ``points``, or broadcasts to it).

        Returns
        -------
        numpy.ndarray of bool, shape (...)
        """
        points = np.asarray(points, dtype=float)
        if points.shape[-1:] != (3,):
            raise ValueError(f'points must have shape (..., 3), got {points.shape}')
        margin = np.asarray(margin, dtype=float)
        margin = np.broadcast_to(margin, (3,) if margin.ndim <= 1 else points.shape)
        inside = (points >= self.lower + margin) & (points <= self.upper - margin)
        return np.all(inside, axis=-1)

    def fits(self, points, radius):
        """Tell which drone positions keep the whole cylinder inside the walls.

        The project's one room rule: x and y at least ``radius`` from the walls, z within
        ``[z_min, z_max]`` (a drone may stand on the floor).

        Parameters
        ----------
        points : array_like, shape (..., 3)
            Positions, m, world frame.
        radius : float or array_like of shape (...)
            Vehicle radius, m; an array gives each point (for example each drone) its own.
        """
        radius = np.asarray(radius, dtype=float)
        return self.contains(points, margin=np.stack([radius, radius, np.zeros_like(radius)],
                                                     axis=-1))

    def clearance(self, points):
        """Horizontal distance of each point to the nearest side wall, m (negative outside).

        Parameters
        ----------
        points : array_like, shape (..., 2) or (..., 3)
            Positions, m, world frame.

        Returns
        -------
        numpy.ndarray, shape (...)
        """
        points = np.asarray(points, dtype=float)
        return np.minimum.reduce([points[..., 0] - self.x_min, self.x_max - points[..., 0],
                                  points[..., 1] - self.y_min, self.y_max - points[..., 1]])
