"""config/show50.yaml (the 50-drone show of issue 15) loads, and every switch of its sequence
plans: goals (pattern_server.switch), ORCA nominal paths and the smoothed, checked
trajectories, each switch from where the one before left the team (the first from the homes
at the show's 2 m takeoff height). The flight itself is ``make demo ARGS='--config
config/show50.yaml'`` (bench/show50.py), not a test: it takes minutes."""

import math
import os

from formation_core.flatness import ActuatorLimits
from formation_core.team import load_team
from ground_station.commands.plan import parse_pattern
from ground_station.show import Show, STEP_KEYS
import numpy as np
from orca_planner.orca import plan as orca_plan
from pattern_server.switch import plan_switch, Request, Settings
from spline_smoother.smoother import smooth_plan

CONFIG = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'config', 'show50.yaml')


def test_show50_is_fifty_drones_on_one_team_controller_with_three_switches_or_more(tmp_path):
    team = load_team(CONFIG)
    assert len(team.names) == 50 and team.controller == 'team'
    show = Show(CONFIG, tmp_path)
    assert len(show.sequence) >= 3
    assert [node for node, _ in show.nodes()].count('team_controller') == 1
    assert not any(node == 'rpt_controller' for node, _ in show.nodes())


def test_every_switch_of_show50_plans_and_passes_the_check():
    team = load_team(CONFIG)
    vehicle = team.planning_vehicle
    settings = Settings(vehicle=vehicle, limits=team.limits, room=team.room)
    positions = np.array([drone.home for drone in team.drones])
    positions[:, 2] = 2.0   # formation show's default --altitude
    for step in team.sequence:
        name, values = parse_pattern(step, STEP_KEYS)
        request = Request(pattern=name, scale=values.get('scale', 0.0),
                          yaw=math.radians(values.get('yaw', 0.0)),
                          tilt=math.radians(values.get('tilt', 0.0)))
        switch = plan_switch(request, team.names, positions, settings=settings)
        times, paths = orca_plan(positions, switch.goals, radius=vehicle.radius,
                                 half_height=vehicle.half_height, v_h=team.limits.v_h,
                                 v_v=team.limits.v_v, dt=0.25, seed=0, names=team.names,
                                 room=team.room)
        result = smooth_plan(np.asarray(times), np.asarray(paths), team.limits, vehicle.radius,
                             vehicle.half_height, ActuatorLimits(), team.room, team.names)
        assert result.check.safe, (step, result.check.message)
        assert result.check.min_horizontal_separation >= 2 * vehicle.radius - 1e-6, step
        positions = switch.goals
