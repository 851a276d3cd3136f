"""The seen-map expert: what a state shows, the optimistic map, and plans on it."""

import numpy as np
import pytest

from cadence_bullet.config import get_preset
from cadence_bullet.data.paths import load_path_sets, make_paths
from cadence_bullet.data.planning import Planner
from cadence_bullet.data.seen_map import SeenMap, visible_cells
from cadence_bullet.sim.free_steps import world_motion
from cadence_bullet.world.motion import GridMotion


def _walled(n: int = 12) -> np.ndarray:
    """(n, n) bool: a wall across x = 6 with a gap at y = 0."""
    occupied = np.zeros((n, n), bool)
    occupied[6, 1:] = True
    return occupied


def test_a_view_ends_at_the_first_wall_and_stays_in_the_field_of_view():
    occupied = _walled()
    seen = set(visible_cells(occupied, 2, 6, 0, 90.0, 20.0, 2.0).tolist())  # facing +x, the wall 4 cells ahead
    cell = lambda x, y: x * 12 + y  # noqa: E731
    assert cell(2, 6) in seen and cell(5, 6) in seen and cell(6, 6) in seen  # up to the wall, the wall itself
    assert not any(cell(x, y) in seen for x in range(7, 12) for y in range(1, 12))  # nothing behind it
    assert cell(0, 6) not in seen  # behind the drone: outside the camera, beyond the distance sensor
    assert cell(2, 8) in seen and cell(2, 9) not in seen  # beside it: the distance sensor's 2 cells only
    back = set(visible_cells(occupied, 2, 6, 2, 90.0, 20.0, 2.0).tolist())  # facing -x: the wall is behind
    assert cell(6, 6) not in back and cell(0, 6) in back


def test_the_optimistic_map_frees_only_unseen_cells():
    occupied = _walled()
    motion = GridMotion(occupied, 2.0, (2.0, 4.0))
    flight = SeenMap(motion, 2.0, 90.0, 40.0, 4.0).flight((10, 6))
    optimistic = flight.optimistic_step_free()
    assert optimistic[0, 5, 6] and not motion.step_free[0, 5, 6]  # into the unseen wall: assumed free
    assert not optimistic[0, 11, 6]  # off the map stays blocked
    flight.observe(2, 6, 0)
    assert not flight.optimistic_step_free()[0, 5, 6]  # seen now: the wall blocks
    flight.seen[:] = True
    assert np.array_equal(flight.optimistic_step_free(), motion.step_free)


def test_with_everything_seen_the_expert_is_the_planner(tiny_world):
    cfg = get_preset("tiny")
    motion, _ = world_motion(tiny_world, cfg.drone)
    planner = Planner(motion, motion.grid_res_m, cfg.paths.goal_radius_m)
    seen_map = SeenMap(motion, cfg.paths.goal_radius_m, cfg.camera.hfov_deg, cfg.camera.max_range_m,
                       cfg.drone.range_max_m)
    gen = np.random.default_rng(0)
    free = np.argwhere(~motion.occupied)
    for _ in range(5):
        tx, ty = free[gen.integers(len(free))]
        flight = seen_map.flight((tx, ty))
        flight.seen[:] = True
        ctg = planner.cost_to_go((tx, ty))
        for ix, iy in free[gen.choice(len(free), 20, replace=False)]:
            h = int(gen.integers(4))
            s = motion.state_index(ix, iy, h)
            expected = (ctg[planner.table[:, s]] == ctg[s] - 1) if ctg[s] > 0 else np.zeros(len(motion.actions), bool)
            assert np.array_equal(flight.optimal_motions(ix, iy, h), expected)


def test_seen_map_flights_reach_every_goal_and_replan_on_what_they_see(tiny_world, tmp_path):
    """With its memory the optimistic planner replans only on a newly seen blocked step (finitely
    many) and so arrives: on tiny every test path within the evaluation's time limit, never shorter
    than A*, and somewhere its choice is not A*'s."""
    cfg = get_preset("tiny")
    make_paths(tiny_world, tmp_path / "paths", cfg, seed=0)
    motion, _ = world_motion(tiny_world, cfg.drone)
    planner = Planner(motion, motion.grid_res_m, cfg.paths.goal_radius_m)
    seen_map = SeenMap(motion, cfg.paths.goal_radius_m, cfg.camera.hfov_deg, cfg.camera.max_range_m,
                       cfg.drone.range_max_m)
    test = load_path_sets(tmp_path / "paths")[1]["test"]
    disagreements = replans = 0
    for i in range(len(test)):
        (ix, iy, h), (tx, ty), length = (int(v) for v in test.start[i]), test.target[i], int(test.length[i])
        flight, ctg = seen_map.flight((tx, ty)), planner.goal_cost_to_go((int(tx), int(ty)))
        flown = 0
        while flown < cfg.nav.time_limit_factor_eval * length:
            flight.observe(ix, iy, h)
            optimal = flight.optimal_motions(ix, iy, h)
            s = motion.state_index(ix, iy, h)
            disagreements += not (optimal & (ctg[planner.table[:, s]] == ctg[s] - 1)).any()
            ix, iy, h, *_ = motion.step(ix, iy, h, int(np.flatnonzero(optimal)[0]))
            flown += 1
            if planner.in_goal(ix, iy, tx, ty):
                break
        assert planner.in_goal(ix, iy, tx, ty) and flown >= length, f"test path {i}"
        replans += flight.replans
    assert disagreements > 0 and replans > len(test)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_vectorised_transition_table_is_the_step_function(seed):
    gen = np.random.default_rng(seed)
    motion = GridMotion(gen.random((9, 9)) < 0.3, 2.0, (2.0, 4.0, 8.0))
    table = motion.transition_table()
    for s in range(table.shape[1]):
        (ix, iy), h = divmod(s // 4, 9), s % 4
        for a in range(table.shape[0]):
            nx, ny, nh, *_ = motion.step(ix, iy, h, a)
            assert table[a, s] == motion.state_index(nx, ny, nh)
