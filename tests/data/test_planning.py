"""A* is length-optimal (checked against a plain breadth-first search), live and grid motion agree,
and A* paths replayed by the live drone reach their goals in the same number of actions."""

from collections import deque

import numpy as np
import pybullet as p
import pytest

from cadence_bullet.config import get_preset
from cadence_bullet.data.paths import level_of
from cadence_bullet.data.planning import Planner, by_target
from cadence_bullet.sim.drone import KinematicDrone
from cadence_bullet.sim.free_steps import move_agreement, world_motion
from cadence_bullet.sim.scene import load_world
from cadence_bullet.world.build import generate_world
from cadence_bullet.world.motion import GridMotion


def _plain_bfs(m: GridMotion, planner: Planner, start, target):
    """Textbook BFS over (ix, iy, heading) with the step function: the reference optimum."""
    seen = {start}
    q = deque([(start, 0)])
    while q:
        (ix, iy, h), d = q.popleft()
        if planner.in_goal(ix, iy, *target):
            return d
        for a in range(len(m.actions)):
            s = m.step(ix, iy, h, a)[:3]
            if s not in seen:
                seen.add(s)
                q.append((s, d + 1))
    return None


@pytest.mark.parametrize("seed", range(4))
def test_astar_is_optimal_on_small_maps(seed):
    rng = np.random.default_rng(seed)
    occ = rng.random((14, 14)) > 0.72
    m = GridMotion(occ, 2.0, (2.0, 4.0, 8.0))
    planner = Planner(m, 2.0, goal_radius_m=2.0)
    free = np.argwhere(~occ)
    for _ in range(25):
        s = free[rng.integers(len(free))]
        t = free[rng.integers(len(free))]
        start = (int(s[0]), int(s[1]), int(rng.integers(4)))
        ref = _plain_bfs(m, planner, start, (int(t[0]), int(t[1])))
        path = planner.astar(start, (int(t[0]), int(t[1])))
        assert (path is None) == (ref is None)
        if path is not None:
            assert len(path) == ref
            ix, iy, h = start
            for a in path:  # the path really gets there
                ix, iy, h = m.step(ix, iy, h, a)[:3]
            assert planner.in_goal(ix, iy, *t)
        # the vectorised BFS agrees too, and the heuristic never overestimates
        dmap, _ = planner.goal_distance_map(planner.bfs(start))
        assert dmap[t[0], t[1]] == (-1 if ref is None else ref)
        assert ref is None or planner.heuristic(start[0], start[1], *t) <= ref


@pytest.mark.parametrize("seed", range(3))
def test_cost_to_go_equals_the_optimum_from_every_state(seed):
    """The backward search gives, for every state, the textbook BFS optimum to the goal disk (and
    -1 exactly where the goal cannot be reached); a cap stops it at that many actions."""
    rng = np.random.default_rng(seed)
    occ = rng.random((12, 12)) > 0.7
    m = GridMotion(occ, 2.0, (2.0, 4.0, 8.0))
    planner = Planner(m, 2.0, goal_radius_m=2.0)
    free = np.argwhere(~occ)
    target = tuple(int(v) for v in free[rng.integers(len(free))])
    ctg = planner.cost_to_go(target)
    for ix, iy in free:
        for h in range(4):
            want = _plain_bfs(m, planner, (int(ix), int(iy), h), target)
            assert ctg[m.state_index(ix, iy, h)] == (-1 if want is None else want)
    capped = planner.cost_to_go(target, max_actions=2)
    assert np.array_equal(capped, np.where(ctg <= 2, ctg, -1))
    remembered = planner.goal_cost_to_go(target)  # the same search, kept read-only for the next path
    assert np.array_equal(remembered, ctg) and not remembered.flags.writeable
    assert planner.goal_cost_to_go(target) is remembered


def test_paths_grouped_by_target_keep_their_order_within_a_target():
    targets = np.array([[3, 1], [0, 2], [3, 1], [0, 2], [1, 1]])
    assert by_target([4, 3, 2, 1, 0], targets) == [3, 1, 4, 2, 0]
    assert by_target([], targets) == []


def test_levels_follow_the_paper():
    edges = get_preset("quick").paths.level_edges
    assert level_of([1, 4, 5, 9, 13, 14, 30], edges).tolist() == [0, 0, 1, 5, 9, 10, 10]
    assert get_preset("quick").paths.n_levels == 11


@pytest.fixture(scope="module")
def live(tiny_world):
    scene = load_world(tiny_world)
    cfg = get_preset("tiny")
    yield scene, KinematicDrone(scene, cfg.drone), world_motion(tiny_world, cfg.drone)[0]
    p.disconnect(scene.client)


def test_live_and_grid_moves_stop_in_the_same_cell(live):
    _, drone, grid = live
    assert move_agreement(drone, grid, 1000, seed=0)[1] == []


@pytest.mark.parametrize("world_seed", [11, 12, 13])  # seeds no other test uses
def test_live_and_cache_agree_on_every_move_of_other_worlds(tmp_path, world_seed):
    """2,000 random moves flown by the ray-tested drone and on the cache's grid motion end in the
    same cell, for the same reason. With the occupancy grid alone as the rule, tiny-11 disagreed
    on 4 % of moves (its sensor stops short of surfaces the 1.5 m grid margin lets through)."""
    cfg = get_preset("tiny")
    generate_world(cfg.world, world_seed, "tiny", tmp_path / "w")
    scene = load_world(tmp_path / "w")
    grid, _ = world_motion(tmp_path / "w", cfg.drone)
    assert move_agreement(KinematicDrone(scene, cfg.drone), grid, 2000, seed=world_seed)[1] == []
    p.disconnect(scene.client)


def test_astar_paths_replayed_live_reach_the_goal(live):
    scene, drone, grid = live
    planner = Planner(grid, 2.0, 4.0)
    free = np.argwhere(~grid.occupied)
    rng = np.random.default_rng(1)
    replayed = 0
    while replayed < 200:
        s, t = free[rng.integers(len(free))], free[rng.integers(len(free))]
        start = (int(s[0]), int(s[1]), int(rng.integers(4)))
        path = planner.astar(start, (int(t[0]), int(t[1])))
        if not path:
            continue
        drone.place(*start)
        steps = 0
        for a in path:
            drone.step(a)
            steps += 1
            if planner.in_goal(drone.ix, drone.iy, *t):
                break
        assert steps == len(path) and planner.in_goal(drone.ix, drone.iy, *t)
        replayed += 1
