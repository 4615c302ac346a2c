"""A starved hover: how far a hovering drone wanders when its poses and setpoints starve.

``tools/with_env python bench/hover_starved.py`` hovers drones under ``rpt_controller``'s
:class:`~rpt_controller.tracker.Tracker` on flight_sim's vehicle (the ArduPilot GUIDED
acceleration-target handling of ``flight_sim.autopilot.control`` over ``flight_sim.dynamics``:
the acceleration setpoint is integrated into a kinematic velocity and position target the
vehicle's own loops track), fed as the overloaded 50-drone show fed them
(``rpt_controller.closed_loop.StarvedFeed``: 13-20 Hz poses with jitter, gaps of 0.2-0.6 s,
20-150 ms receipt delays, ~1 m outliers, late ticks, 10 % of the setpoints dropped and the
rest 0-60 ms late) and well fed (``WELL_FED``), and prints the worst horizontal wander from the
latched hold point and the worst horizontal setpoint over several seeds. ``--ablate`` also
runs the starved hover with one part of the loop switched off at a time.
"""

import argparse
import dataclasses
import sys
import time

from flight_sim.autopilot import AutopilotConfig, control, ControlTargets
from flight_sim.dynamics import DynamicsConfig, TeamDynamics
import numpy as np

from rpt_controller import closed_loop
from rpt_controller.tracker import TrackerConfig

#: The show's controller settings (config/show50.yaml: pose_timeout 0.5 s).
SHOW = TrackerConfig(pose_timeout=0.5)


class GuidedPlant:
    """flight_sim's vehicles in ArduPilot GUIDED, flying acceleration-only setpoints.

    What ``Autopilot.setpoint`` does with an acceleration-only target (the kinematic target
    integrates it, the position and velocity gains track it) and what ``TeamPhysics.integrate``
    runs (``control`` then ``TeamDynamics.step``), without the MAVLink and mode logic.
    """

    def __init__(self, positions):
        positions = np.array(positions, dtype=float).reshape(-1, 3)
        n = len(positions)
        self.config = AutopilotConfig()
        self.dynamics = TeamDynamics(positions, DynamicsConfig(downwash_accel=0.0),
                                     ground=np.zeros(n))
        self.targets = ControlTargets(n)
        t = self.targets
        t.position[:] = positions
        t.motors[:] = True
        t.grounded[:] = False
        t.position_gain[:] = self.config.position_gain
        t.velocity_gain[:] = self.config.velocity_gain

    @property
    def position(self):
        return self.dynamics.position

    @property
    def velocity(self):
        return self.dynamics.velocity

    def setpoint(self, i, acceleration):
        self.targets.acceleration[i] = acceleration

    def step(self, h):
        t = self.targets
        command = control(t, self.dynamics.position, self.dynamics.velocity, h, self.config)
        self.dynamics.step(command, t.motors, t.grounded, h)


def run(feed, config, seeds, duration, drones, plant='guided'):
    wander, command, stale, rates = [], [], [], []
    for seed in seeds:
        homes = np.zeros((drones, 3))
        homes[:, 0] = 2.5 * np.arange(drones)
        homes[:, 2] = 1.5
        vehicles = GuidedPlant(homes) if plant == 'guided' else closed_loop.LagPlant(homes)
        result = closed_loop.hover_starved(duration, feed, config, seed=seed, drones=drones,
                                           plant=vehicles)
        wander.append(result['wander'])
        command.append(result['command'])
        stale.append(result['stale'] / result['ticks'])
        # the settle phase (2 s of 25 Hz poses, 50 Hz ticks) left out
        rates.append(((result['poses'].mean() - 50.0) / duration,
                      (result['ticks'] - 100) / duration))
    return (np.concatenate(wander), np.concatenate(command), np.concatenate(stale),
            np.mean(rates, axis=0))


def row(name, figures):
    wander, command, stale, (poses, ticks) = figures
    print(f'| {name} | {np.max(wander):.3f} | {np.median(wander):.3f} | '
          f'{np.max(command):.2f} | {100 * np.mean(stale):.1f} | {poses:.1f} | {ticks:.1f} |')
    sys.stdout.flush()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--duration', type=float, default=120.0)
    parser.add_argument('--drones', type=int, default=2)
    parser.add_argument('--plant', choices=('guided', 'lag'), default='guided')
    parser.add_argument('--ablate', action='store_true',
                        help='also the starved hover with one part switched off at a time')
    args = parser.parse_args(argv)
    seeds = range(args.seeds)
    starved = closed_loop.StarvedFeed()
    print(f'{args.drones} drones x {args.seeds} seeds x {args.duration:g} s, plant '
          f'{args.plant}, pose_timeout {SHOW.pose_timeout:g} s')
    print('| case | worst wander (m) | median drone wander (m) | worst setpoint (m/s^2) | '
          'stale ticks (%) | poses per drone (Hz) | ticks (Hz) |')
    print('| --- | --- | --- | --- | --- | --- | --- |')
    began = time.monotonic()
    cases = [('well fed', closed_loop.WELL_FED, SHOW), ('starved', starved, SHOW)]
    if args.ablate:
        change = dataclasses.replace
        cases += [
            ('starved, no outliers', change(starved, outlier_rate=0.0), SHOW),
            ('starved, no gaps', change(starved, gap_rate=0.0), SHOW),
            ('starved, no receipt delay', change(starved, delay_low=0.0, delay_high=0.0),
             SHOW),
            ('starved, setpoints on time', change(starved, setpoint_drop=0.0,
                                                  setpoint_delay=0.0), SHOW),
            ('starved, ticks on time', change(starved, tick_late=0.0, stall_rate=0.0), SHOW),
            ('starved, gate off', starved, change(SHOW, gate=0.0)),
            ('starved, no command input', starved, change(SHOW, command_input=False)),
        ]
    for name, feed, config in cases:
        row(name, run(feed, config, seeds, args.duration, args.drones, args.plant))
    print(f'({time.monotonic() - began:.0f} s)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
