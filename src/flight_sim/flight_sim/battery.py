"""A simulated flight battery: drains while the motors run, reported in SYS_STATUS.

Linear model: the charge falls from ``start`` percent at a constant rate while the motors run
(``endurance`` seconds from 100 % to 0 %, about a hover's current) and not at all while they are
off; the voltage is ``cells * (empty + (full - empty) * charge)`` per cell, minus ``sag`` per
cell under load. Time is passed in (s).
"""

from dataclasses import dataclass
import math


@dataclass(frozen=True)
class BatteryConfig:
    """Settings of the simulated battery.

    Parameters
    ----------
    cells : int
        Cells in series.
    endurance : float
        Motor-on time from full to empty, s.
    start : float
        Charge at start, percent.
    full, empty, sag : float
        Cell voltage when full and when empty, and its drop under load, V.
    hover_current : float
        Current while the motors run, A (reported only).
    """

    cells: int = 4
    endurance: float = 900.0
    start: float = 100.0
    full: float = 4.2
    empty: float = 3.5
    sag: float = 0.1
    hover_current: float = 12.0

    def __post_init__(self):
        if int(self.cells) != self.cells or not 1 <= self.cells <= 14:
            raise ValueError(f'battery cells must be an integer in 1..14, got {self.cells}')
        if not (math.isfinite(self.endurance) and self.endurance > 0.0):
            raise ValueError(f'battery endurance must be > 0 s, got {self.endurance}')
        if not (math.isfinite(self.start) and 0.0 <= self.start <= 100.0):
            raise ValueError(f'battery start must be in [0, 100] %, got {self.start}')
        if not (0.0 < self.empty < self.full) or not 0.0 <= self.sag < self.empty:
            raise ValueError('battery voltages must satisfy 0 < empty < full and 0 <= sag < '
                             'empty')


class Battery:
    """The battery of one vehicle.

    Parameters
    ----------
    config : BatteryConfig, optional
        Cells, endurance, start charge and voltages.
    """

    def __init__(self, config=BatteryConfig()):
        self.config = config
        self.charge = config.start / 100.0
        self.loaded = False

    def drain(self, seconds, motors):
        """Run ``seconds`` with the motors on (``motors``) or off.

        Parameters
        ----------
        seconds : float
            Time run, s.
        motors : bool
            The motors are on (only then the charge drops).
        """
        self.loaded = bool(motors)
        if motors and seconds > 0.0:
            self.charge = max(0.0, self.charge - seconds / self.config.endurance)

    @property
    def remaining(self):
        """Charge, percent (0..100, integer as SYS_STATUS reports it)."""
        return int(round(100.0 * self.charge))

    @property
    def voltage(self):
        """Pack voltage, V."""
        c = self.config
        cell = c.empty + (c.full - c.empty) * self.charge - (c.sag if self.loaded else 0.0)
        return c.cells * cell

    @property
    def current(self):
        """Current drawn, A."""
        return self.config.hover_current if self.loaded else 0.2
