"""The compiled core: ORCA half-planes and the 2D LP against RVO2, windows against sampling."""

import math

import numpy as np
import pytest
import pyrvo
from scipy.optimize import minimize

from orca_planner import core


def rvo2_velocities(p, v, pref, radius, tau, dt, vmax):
    """New velocities from the RVO2 C++ library (pyrvo) for one step, all agents neighbours."""
    n = len(p)
    sim = pyrvo.RVOSimulator(dt, 1e6, n, tau, tau, radius, vmax)
    for i in range(n):
        sim.add_agent(tuple(p[i]))
        sim.set_agent_velocity(i, tuple(v[i]))
        sim.set_agent_pref_velocity(i, tuple(pref[i]))
    sim.do_step()
    return np.array([sim.get_agent_velocity(i).to_tuple() for i in range(n)])


def all_pairs(n, tau):
    i, j = np.triu_indices(n, 1)
    return (i.astype(np.int64), j.astype(np.int64), np.zeros(len(i)), np.full(len(i), tau))


@pytest.mark.parametrize('seed', range(6))
def test_velocities_match_rvo2_when_feasible(seed):
    # same altitude for everyone: the cylinder planner must reduce to planar ORCA (RVO2)
    rng = np.random.default_rng(seed)
    compared = 0
    for _ in range(40):
        n = 7
        p = rng.uniform(-6.0, 6.0, (n, 2))
        if np.min(np.linalg.norm(p[:, None] - p[None], axis=2) + 9 * np.eye(n)) < 1.05:
            continue
        v = rng.uniform(-1.0, 1.0, (n, 2))
        pref = rng.uniform(-1.5, 1.5, (n, 2))
        ours, infeasible = core.orca_velocities(p, v, pref, np.full(n, 1.2),
                                                *all_pairs(n, 3.0), 1.0, 0.25, seed,
                                                core.NO_WALLS, 1.0)
        if infeasible:
            continue
        reference = rvo2_velocities(p, v, pref, 0.5, 3.0, 0.25, 1.2)
        np.testing.assert_allclose(ours, reference, atol=2e-5)
        compared += 1
    assert compared >= 10


def test_lp_is_the_closest_feasible_velocity():
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(60):
        m = 5
        normals = rng.normal(size=(m, 2))
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        offsets = rng.uniform(-0.3, 0.6, m)
        # half-plane k: normal . v <= offset; as a line: direction = (-n_y, n_x)
        dirs = np.stack([-normals[:, 1], normals[:, 0]], axis=1)
        points = normals * offsets[:, None]
        opt = rng.uniform(-2, 2, 2)
        velocity, feasible = core.solve_lp(points, dirs, 1.0, opt[0], opt[1])
        best = minimize(lambda x: np.sum((x - opt) ** 2), np.zeros(2), method='SLSQP',
                        constraints=[{'type': 'ineq', 'fun': lambda x: offsets - normals @ x},
                                     {'type': 'ineq', 'fun': lambda x: 1.0 - x @ x}],
                        options={'ftol': 1e-12, 'maxiter': 200})
        if not feasible:
            assert not (best.success and np.all(normals @ best.x <= offsets + 1e-7)
                        and best.x @ best.x <= 1 + 1e-7)
            continue
        assert np.all(normals @ velocity <= offsets + 1e-9)
        assert velocity @ velocity <= 1.0 + 1e-9
        np.testing.assert_allclose(velocity, best.x, atol=1e-5)
        checked += 1
    assert checked >= 20


def test_infeasible_lp_minimises_the_largest_penetration():
    # three half-planes that leave no common point: v_x >= 0.5, v_x <= -0.5, v_y >= 0.2
    normals = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0]])
    offsets = np.array([-0.5, -0.5, -0.2])
    dirs = np.stack([-normals[:, 1], normals[:, 0]], axis=1)
    points = normals * offsets[:, None]
    velocity, feasible = core.solve_lp(points, dirs, 1.0, 0.3, -0.4)
    assert not feasible
    penetration = np.max(normals @ velocity - offsets)
    # the least largest penetration is 0.5 (v_x = 0, and v_y >= 0.2 costs nothing extra)
    assert penetration == pytest.approx(0.5, abs=1e-9)
    assert velocity @ velocity <= 1.0 + 1e-12


def test_empty_lp_clips_to_the_speed_disc():
    velocity, feasible = core.solve_lp(np.zeros((0, 2)), np.zeros((0, 2)), 1.0, 3.0, 4.0)
    assert feasible
    np.testing.assert_allclose(velocity, [0.6, 0.8])


def test_line_is_reciprocal():
    # drone j's half-plane is the mirror of drone i's: u_ji = -u_ij
    p = np.array([[0.0, 0.0], [3.0, 0.4]])
    v = np.array([[1.0, 0.0], [-1.0, 0.0]])
    pi, pj, lo, hi = all_pairs(2, 2.0)
    new, _ = core.orca_velocities(p, v, v.copy(), np.full(2, 1.0), pi, pj, lo, hi, 2.0, 0.25, 0,
                                  core.NO_WALLS, 1.0)
    np.testing.assert_allclose(new[0], -new[1], atol=1e-12)
    # both moved out of the collision course: the relative velocity leaves the VO
    rel = new[0] - new[1]
    times = np.linspace(0.0, 2.0, 2001)
    gap = np.linalg.norm((p[1] - p[0])[None] - rel[None] * times[:, None], axis=1)
    assert gap.min() >= 2.0 - 1e-6


def brute_windows(z_i, z_j, vz_i, vz_j, t_linear, tau, h_sum):
    s = np.linspace(0.0, tau, 200001)
    zi = z_i + vz_i * np.minimum(s, t_linear)
    zj = z_j + vz_j * np.minimum(s, t_linear)
    inside = np.abs(zj - zi) < h_sum
    if not inside.any():
        return None
    return s[inside].min(), s[inside].max()


@pytest.mark.parametrize('z_j, vz_i, vz_j, t_linear', [
    (0.5, 0.0, 0.0, 1.0),        # overlapping and staying
    (3.0, 0.0, 0.0, 1.0),        # clear and staying
    (3.5, 0.5, -0.5, 10.0),      # closing: overlap starts at 1.5 s
    (3.5, 0.5, -0.5, 1.0),       # closing, but the vertical motion ends first
    (0.0, 0.5, -0.5, 10.0),      # overlapping, separating: ends at 2 s
    (-4.0, -0.5, 0.5, 10.0),     # crossing through: overlap from 2 s to 6 s (cut at tau)
    (2.5, 0.0, -0.5, 0.5),       # closes to 2.25 m, then holds: clear
])
def test_pair_windows_match_sampling(z_j, vz_i, vz_j, t_linear):
    tau, h_sum = 4.0, 2.0
    ki, kj, lo, hi = core.pair_windows(np.array([0]), np.array([1]), np.zeros((2, 2)),
                                       np.array([0.0, z_j]), np.array([vz_i, vz_j]),
                                       np.full(2, t_linear), tau, h_sum, 2.0, 2.0)
    expected = brute_windows(0.0, z_j, vz_i, vz_j, t_linear, tau, h_sum)
    assert len(ki) == (expected is not None)
    if expected is not None:
        assert lo[0] == pytest.approx(expected[0], abs=1e-4)
        assert hi[0] == pytest.approx(expected[1], abs=1e-4)


def test_pair_windows_drop_pairs_out_of_reach():
    # 20 m apart at 2 m/s relative: cannot come within 2 m in a 4 s window; 9 m can
    for distance, kept in ((20.0, 0), (9.0, 1)):
        ki, _, _, _ = core.pair_windows(np.array([0]), np.array([1]),
                                        np.array([[0.0, 0.0], [distance, 0.0]]), np.zeros(2),
                                        np.zeros(2), np.zeros(2), 4.0, 2.0, 2.0, 2.0)
        assert len(ki) == kept


def test_stacked_drones_separate_before_their_overlap():
    # one directly above the other, their heights closing: overlap in 1.5 s; the horizontal
    # VO is the disc of that time, so both move apart sideways at once
    p = np.zeros((2, 2))
    v = np.zeros((2, 2))
    new, infeasible = core.orca_velocities(p, v, np.zeros((2, 2)), np.full(2, 1.0),
                                           np.array([0]), np.array([1]), np.array([1.5]),
                                           np.array([4.0]), 2.0, 0.25, 0, core.NO_WALLS, 1.0)
    assert infeasible == 0
    rel = np.linalg.norm(new[0] - new[1])
    assert rel * 1.5 >= 2.0 - 1e-9
    assert math.isclose(np.linalg.norm(new[0]), np.linalg.norm(new[1]))


def test_preferred_velocities_follow_algorithm_1():
    position = np.array([[0.0, 0.0], [0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    goal = np.array([[10.0, 0.0], [0.1, 0.0], [10.0, 10.0], [20.0, 10.0]])
    velocity = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0], [0.0, 0.1]])
    speeds = np.full(4, 1.0)
    noise = np.full((4, 2), 0.5)
    empty = np.zeros(0, dtype=np.int64)
    none = np.zeros((4, 2)), np.zeros(4, dtype=bool)   # no sidesteps
    # no perturbation, no neighbours: straight at the preferred speed, or exactly onto the goal
    pref = core.preferred_velocities(position, goal, velocity, speeds, 0.25, 0.0, noise, 0.25,
                                     0.5, empty, empty, False, *none)
    np.testing.assert_allclose(pref, [[1, 0], [0.4, 0], [0, 1], [0, 1]])
    # the random vector turns the velocity but keeps its speed (and spares the last step)
    pref = core.preferred_velocities(position, goal, velocity, speeds, 0.25, 0.1, noise, 0.25,
                                     0.5, empty, empty, False, *none)
    np.testing.assert_allclose(np.hypot(*pref[[0, 2, 3]].T), 1.0)
    assert abs(pref[0, 1]) > 0.0
    np.testing.assert_allclose(pref[1], [0.4, 0])
    # neighbours: turn right of the goal direction, twice as hard when stalled
    pairs = np.array([2], dtype=np.int64), np.array([3], dtype=np.int64)
    pref = core.preferred_velocities(position, goal, velocity, speeds, 0.25, 0.0, noise, 0.25,
                                     0.5, *pairs, False, *none)
    np.testing.assert_allclose(pref[2], np.array([0.25, 1.0]) / np.hypot(0.25, 1.0))
    np.testing.assert_allclose(pref[3], np.array([0.5, 1.0]) / np.hypot(0.5, 1.0))


def test_walls_are_hard_constraints():
    """A drone heading into a wall stops in time; the wall wins over a neighbour's half-plane."""
    walls = np.array([0.0, 5.0, 0.0, 5.0])
    # alone, 0.3 m from the x_lo wall, wanting to go into it at full speed
    p = np.array([[0.3, 2.5]])
    new, _ = core.orca_velocities(p, np.zeros((1, 2)), np.array([[-1.0, 0.0]]), np.ones(1),
                                  np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0),
                                  np.zeros(0), 2.0, 0.25, 0, walls, 2.0)
    assert new[0, 0] == pytest.approx(-0.3 / 2.0)
    # pushed towards the wall by a neighbour on collision course: the wall still holds
    p = np.array([[0.3, 2.5], [2.0, 2.5]])
    v = np.array([[0.0, 0.0], [-1.0, 0.0]])
    new, _ = core.orca_velocities(p, v, np.array([[-1.0, 0.0], [-1.0, 0.0]]), np.ones(2),
                                  np.array([0]), np.array([1]), np.array([0.0]),
                                  np.array([4.0]), 2.0, 0.25, 0, walls, 2.0)
    assert new[0, 0] >= -0.3 / 2.0 - 1e-12
    # every wall at once: a drone in a corner may not move out of the box
    for corner, pref in (((0.2, 0.2), (-1.0, -1.0)), ((4.9, 4.9), (1.0, 1.0))):
        new, _ = core.orca_velocities(np.array([corner]), np.zeros((1, 2)), np.array([pref]),
                                      np.ones(1), np.zeros(0, np.int64), np.zeros(0, np.int64),
                                      np.zeros(0), np.zeros(0), 2.0, 0.25, 0, walls, 2.0)
        step = np.array(corner) + new[0] * 2.0
        assert np.all(step >= -1e-9) and np.all(step <= 5.0 + 1e-9)
