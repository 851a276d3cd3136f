"""The map a flight builds from the depth it perceives (nav.perceived_map) and its place in the env."""

import numpy as np
import pytest

from cadence_bullet.config import apply_overrides
from cadence_bullet.errors import ConfigError
from cadence_bullet.nav.env import CadenceNavEnv
from cadence_bullet.nav.perceived_map import FREE, OCCUPIED, UNKNOWN, MapGeometry, PerceivedMap, map_from_frames


def _map_env(nav_data, mode="ground_truth", **nav):
    cache, paths, cfg = nav_data
    cfg = apply_overrides(cfg, {"nav": {"map_in_obs": True, **nav}})
    return CadenceNavEnv(cache, paths, cfg, mode=mode)


def _fly(env, index, n_steps, seed):
    """Random actions on one val path; the frames (cell, heading, perceived depth, the cell a
    stopped move could not enter) of every step."""
    from cadence_bullet.world.motion import HEADING_STEP, move_heading

    gen = np.random.default_rng(seed)
    obs, _ = env.reset(options={"split": "val", "index": index})
    e = env.episode
    frames = [(e.ix, e.iy, e.heading, obs["depth"][0].copy(), None)]
    for _ in range(n_steps):
        action, heading = int(gen.integers(env.action_space.n)), e.heading
        obs, _, terminated, truncated, info = env.step(action)
        bumped = None
        if info["avoidance_triggered"]:
            dx, dy = HEADING_STEP[move_heading(heading, env.motion.actions[env.decode(action)[0]].kind)]
            bumped = (e.ix + dx, e.iy + dy)
        frames.append((e.ix, e.iy, e.heading, obs["depth"][0].copy(), bumped))
        if terminated or truncated:
            break
    return obs, frames


def test_the_map_from_true_depth_agrees_with_the_true_occupancy(nav_data):
    """On the tiny world with the rendered depth, what the map calls occupied is occupied and most
    of what it calls free is free. The free cells it gets wrong are cells an obstacle fills only in
    part, which the flight grid counts as occupied (with its safety margin) and a ray through the
    rest of the cell sees as open: 13.5 % of them on these flights (a mirrored camera: 52 %)."""
    env = _map_env(nav_data)
    occupied = env.backend.occupied
    free_cells = wrong_free = occupied_cells = wrong_occupied = 0
    for index in range(10):
        _fly(env, index, 40, seed=index)
        state = env.episode.map.world_state()
        free_cells += (state == FREE).sum()
        wrong_free += ((state == FREE) & occupied).sum()
        occupied_cells += (state == OCCUPIED).sum()
        wrong_occupied += ((state == OCCUPIED) & ~occupied).sum()
    assert free_cells > 500 and occupied_cells > 100, (free_cells, occupied_cells)
    assert wrong_free / free_cells < 0.25, wrong_free / free_cells
    assert wrong_occupied / occupied_cells < 0.05, wrong_occupied / occupied_cells


@pytest.mark.parametrize("rule", ["sticky", "evidence"])
def test_the_map_built_step_by_step_equals_the_map_built_from_the_whole_flight(nav_data, rule):
    env = _map_env(nav_data, map_occupancy=rule)
    for index in range(3):
        obs, frames = _fly(env, index, 30, seed=10 + index)
        m = env.episode.map
        again = map_from_frames(env.world.map_geometry, m.target, frames, env.cfg.paths.goal_radius_m / env.res)
        assert np.array_equal(again.state, m.state) and np.array_equal(again.visits, m.visits)
        e = env.episode
        assert np.array_equal(again.crops(e.ix, e.iy, e.heading), obs["map"])


def test_width_zero_adds_nothing_to_the_map_but_the_visit(nav_data):
    env = _map_env(nav_data, mode="adaptive")
    n_motion, zero = env.n_motion, env.rhos.index(0.0)
    env.reset(options={"split": "val", "index": 0})
    m = env.episode.map
    seen = m.state.copy()
    assert (m.world_state() != UNKNOWN).any()  # the first observation is at nav.initial_rho
    rotate = 0 + n_motion * zero  # rotate clockwise, no image
    for _ in range(2):
        env.step(rotate)
    assert np.array_equal(m.state, seen)
    e, p = env.episode, env.world.map_geometry.pad
    assert m.visits[p + e.ix, p + e.iy] == 3
    env.step(0)  # the same rotation at rho 1 sees a quarter not yet seen
    assert (m.state != seen).any()


def test_the_crops_are_in_the_heading_frame():
    """One occupied cell two cells ahead and the target behind, for each heading: the fine crop
    shows the cell straight above the drone and the target straight below it."""
    g = MapGeometry(n=20, res_m=2.0, width_px=64, height_px=36, hfov_deg=90.0, planar_depth=False, range_m=64.0,
                    crop_cells=8, visits=True)
    steps = ((1, 0), (0, 1), (-1, 0), (0, -1))
    for heading, (dx, dy) in enumerate(steps):
        m = PerceivedMap(g, target=(10 - 3 * dx, 10 - 3 * dy))
        m.occupy(10 + 2 * dx, 10 + 2 * dy)
        assert m.world_state()[10 + 2 * dx, 10 + 2 * dy] == OCCUPIED
        m.visit(10, 10)
        crop = m.crops(10, 10, heading)
        assert crop.shape == g.shape == (8, 8, 8)
        occupied, visits, target = crop[0], crop[2], crop[3]
        # the window's drone cell is row s - 1, column s; the fine crop starts at s / 2 = 4
        assert visits[3, 4] == 85 and visits.sum() == 85
        assert occupied[1, 4] == 255, (heading, np.argwhere(occupied))
        assert target[6, 4] == 255 and target.sum() == 255
    far = PerceivedMap(g, target=(19, 10))  # 9 cells ahead: beyond the fine crop, inside the coarse one
    crop = far.crops(10, 10, 0)
    assert crop[3, 0, 4] == 255 and crop[3].sum() == 255  # the border in its direction
    assert crop[7].sum() == 255



def _wall(depth_m: int, width_px: int = 64, height_px: int = 36) -> np.ndarray:
    """A depth map that reads depth_m metres in every pixel (a wall across the whole view), uint8."""
    return np.full((height_px, width_px), depth_m, np.uint8)


@pytest.mark.parametrize("rule", ["sticky", "evidence"])
def test_a_phantom_wall_is_erased_by_frames_that_see_through_it_only_under_evidence(rule):
    """A frame reads a wall 10 m ahead where two later frames see 40 m: sticky keeps the wall it
    saw once (right for the rendered depth), evidence lets the later frames outvote it; a cell a
    blocked move could not enter stays occupied under both."""
    g = MapGeometry(n=40, res_m=2.0, width_px=64, height_px=36, hfov_deg=90.0, planar_depth=True, range_m=64.0,
                    crop_cells=8, visits=False, occupancy=rule)
    m = PerceivedMap(g, target=(39, 20))
    m.observe(5, 20, 0, _wall(10))
    phantom = 5 + 5  # 10 m (5 cells) straight ahead
    assert m.world_state()[phantom, 20] == OCCUPIED
    m.occupy(6, 20)  # a bump in the cell ahead
    for _ in range(2):
        m.observe(5, 20, 0, _wall(40))
    state = m.world_state()
    assert state[6, 20] == OCCUPIED
    assert state[5 + 20, 20] == OCCUPIED  # the far wall, seen twice and passed never
    assert state[phantom, 20] == (OCCUPIED if rule == "sticky" else FREE)
    if rule == "evidence":
        assert m.hits.reshape(m.state.shape)[g.pad + phantom, g.pad + 20] == 1
        assert m.passes.reshape(m.state.shape)[g.pad + phantom, g.pad + 20] == 2
        # the layers follow the states cell by cell
        assert (m.layers[..., 0] == 255 * (m.state == OCCUPIED)).all()
        assert (m.layers[..., 1] == 255 * (m.state == FREE)).all()


@pytest.mark.parametrize("rule", ["sticky", "evidence"])
def test_cells_the_distance_sensor_measured_free_stay_free_whatever_the_frames_say(rule):
    """``clear`` (``nav.map_range_free``): a cell the sensor measured free is not made occupied by
    frames that read a wall in it, under either rule; the cells beyond it are mapped as before, and
    under evidence a bump's cell stays occupied even if cleared."""
    g = MapGeometry(n=40, res_m=2.0, width_px=64, height_px=36, hfov_deg=90.0, planar_depth=True, range_m=64.0,
                    crop_cells=8, visits=False, occupancy=rule)
    m = PerceivedMap(g, target=(39, 20))
    m.clear(np.arange(6, 11), 20)  # the five cells ahead, the phantom's among them
    for _ in range(3):
        m.observe(5, 20, 0, _wall(10))
    state = m.world_state()
    assert (state[6:11, 20] == FREE).all()
    assert state[10, 19] == OCCUPIED and state[10, 21] == OCCUPIED  # the wall beside the sensed line
    if rule == "evidence":
        m.occupy(12, 20)
        m.clear(12, 20)
        assert m.world_state()[12, 20] == OCCUPIED
    assert (m.layers[..., 0] == 255 * (m.state == OCCUPIED)).all()
    assert (m.layers[..., 1] == 255 * (m.state == FREE)).all()


def test_the_occupancy_rule_is_checked():
    with pytest.raises(ValueError, match="occupancy 'vote'"):
        MapGeometry(n=20, res_m=2.0, width_px=64, height_px=36, hfov_deg=90.0, planar_depth=True, range_m=64.0,
                    crop_cells=8, visits=False, occupancy="vote")


def test_the_world_beyond_the_edge_is_occupied_in_the_crops():
    g = MapGeometry(n=20, res_m=2.0, width_px=64, height_px=36, hfov_deg=90.0, planar_depth=False, range_m=64.0,
                    crop_cells=8, visits=False)
    crop = PerceivedMap(g, target=(5, 5)).crops(19, 5, 0)  # at the east edge, facing it
    assert crop.shape == (6, 8, 8)
    assert (crop[0, :3] == 255).all() and (crop[0, 3:] == 0).all()  # rows ahead of the drone: off the map


def test_the_env_with_the_map_passes_the_checkers(nav_data):
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = _map_env(nav_data, mode="adaptive")
    assert env.observation_space["map"].shape == (8, 32, 32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("nav", [{"map_cells": 31}, {"map_cells": 4}, {"map_range_m": 0.0}, {"map_range_m": 300.0},
                                 {"map_occupancy": "vote"}, {"map_range_sensor": True},
                                 {"map_in_obs": True, "map_range_free": True}])
def test_map_settings_out_of_range_are_refused(tiny_cfg, nav):
    with pytest.raises(ConfigError, match="nav.map_"):
        apply_overrides(tiny_cfg, {"nav": nav})


def test_a_policy_reads_the_map_and_the_warm_start_keeps_it(nav_data):
    """The features extractor gives the map its own CNN (its output changes with the map alone),
    and the demonstrations and DAgger's labels carry the map."""
    import torch as th

    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.warm_start import collect_demonstrations, label_policy_states

    env = _map_env(nav_data)
    model = make_model(env, env.cfg, seed=0)
    extractor = model.policy.q_net.features_extractor
    assert extractor.map_cnn is not None
    obs, _ = env.reset(options={"split": "val", "index": 0})
    batch = {k: th.as_tensor(v[None]).float() for k, v in obs.items()}
    batch["depth"], batch["map"] = batch["depth"] / 255, batch["map"] / 255
    blank = dict(batch, map=th.zeros_like(batch["map"]))
    with th.no_grad():
        assert not th.allclose(extractor(batch), extractor(blank))
    demos = collect_demonstrations(env, 4, seed=0)
    assert demos.obs["map"].shape == (len(demos), 8, 32, 32) and demos.next_obs["map"].shape == demos.obs["map"].shape
    assert (demos.obs["map"][1:] != demos.obs["map"][:1]).any()
    labelled, expert = label_policy_states(env, model, 3, seed=0)
    assert labelled["map"].shape[0] == len(expert) == len(labelled["depth"])


def test_a_stopped_move_marks_the_cell_it_could_not_enter(nav_data):
    """The distance sensor's bump: after a move the avoidance stopped, the cell beyond the drone in
    the move's direction is occupied in the map (and truly occupied or off the map)."""
    from cadence_bullet.world.motion import HEADING_STEP, move_heading

    env = _map_env(nav_data)
    occupied, n = env.backend.occupied, env.n
    forward = [a for a, act in enumerate(env.motion.actions) if act.kind == "forward"][-1]  # the longest
    bumps = 0
    for index in range(10):
        env.reset(options={"split": "val", "index": index})
        for _ in range(8):
            e = env.episode
            heading = e.heading
            _, _, te, tr, info = env.step(forward)
            if info["avoidance_triggered"]:
                dx, dy = HEADING_STEP[move_heading(heading, "forward")]
                bx, by = e.ix + dx, e.iy + dy
                p = env.world.map_geometry.pad
                assert e.map.state[p + bx, p + by] == OCCUPIED
                assert not (0 <= bx < n and 0 <= by < n) or occupied[bx, by]
                bumps += 1
            if te or tr:
                break
    assert bumps >= 5


def test_the_perceived_map_planner_reaches_the_goal_without_the_true_map(nav_data):
    """The classical pipeline on the map built from the rendered depth reaches the goal on nearly
    every tiny test path (40 of 40 here); without the bumps it loops on what the depth maps missed
    (30 %), and random flight reaches few."""
    from cadence_bullet.nav.evaluate import RandomPolicy, evaluate_policy
    from cadence_bullet.nav.map_planner import PerceivedMapPlannerPolicy

    env = _map_env(nav_data)
    planned, _ = evaluate_policy(PerceivedMapPlannerPolicy(env), env, "test")
    random, _ = evaluate_policy(RandomPolicy(env, seed=0), env, "test")
    assert planned["success_rate"] >= 0.9, planned["success_rate"]
    assert planned["success_rate"] >= random["success_rate"] + 0.3
    blind = _map_env(nav_data, map_bumps=False)
    assert evaluate_policy(PerceivedMapPlannerPolicy(blind), blind, "test")[0]["success_rate"] < planned[
        "success_rate"]


def test_the_perceived_map_planner_replans_only_when_its_plan_is_blocked():
    """A plan through unknown cells stands while the map only frees cells; a cell found occupied
    on the plan's way makes it replan, one found off its way does not."""
    from cadence_bullet.nav.map_planner import PerceivedMapPlan

    g = MapGeometry(n=20, res_m=2.0, width_px=64, height_px=36, hfov_deg=90.0, planar_depth=False, range_m=64.0,
                    crop_cells=8, visits=True)
    m = PerceivedMap(g, target=(15, 10))
    plan = PerceivedMapPlan(m, (2.0, 4.0, 8.0), goal_radius_m=2.0)
    assert plan.optimal_motions(5, 10, 0).any() and plan.replans == 1
    m.occupy(5, 2)  # off the way east
    plan.optimal_motions(5, 10, 0)
    assert plan.replans == 1
    m.occupy(8, 10)  # on the straight way east
    motions = plan.optimal_motions(5, 10, 0)
    assert plan.replans == 2 and motions.any()


@pytest.mark.parametrize("planner", ["seen_map", "map_plan"])
def test_the_optimistic_planners_replan_only_when_their_plan_is_blocked(nav_data, planner):
    """The seen-map expert and the planner on the perceived map replan only when a step of their
    plan's shortest paths has become blocked. A new obstacle can also stop a long move short at a
    better cell (the avoidance's stop is part of the motion model), which only a new plan sees: along
    random flights (which leave the plan as DAgger's learners do) the motions they give are optimal
    for a plan made afresh at nearly every step, and the whole set at most."""
    from cadence_bullet.nav.map_planner import PerceivedMapPlan

    env = _map_env(nav_data)
    gen = np.random.default_rng(5)
    steps = replans = same = optimal = 0
    for index in range(8):
        env.reset(options={"split": "val", "index": index})
        e = env.episode
        magnitudes, radius = env.cfg.drone.move_magnitudes_m, env.cfg.paths.goal_radius_m
        if planner == "seen_map":
            plan = env.seen_map.flight((e.tx, e.ty))
        else:
            plan = PerceivedMapPlan(e.map, magnitudes, radius)
        for _ in range(25):
            if planner == "seen_map":
                plan.observe(e.ix, e.iy, e.heading)
                fresh = env.seen_map.flight((e.tx, e.ty))
                fresh.seen = plan.seen.copy()
            else:
                fresh = PerceivedMapPlan(e.map, magnitudes, radius)
            got, want = plan.optimal_motions(e.ix, e.iy, e.heading), fresh.optimal_motions(e.ix, e.iy, e.heading)
            same += np.array_equal(got, want)
            optimal += bool(got.any()) == bool(want.any()) and not (got & ~want).any()
            steps += 1
            _, _, te, tr, _ = env.step(int(gen.integers(env.action_space.n)))
            if te or tr:
                break
        replans += plan.replans
    assert steps >= 100 and replans < 0.7 * steps, (replans, steps)
    assert optimal >= 0.9 * steps and same >= 0.75 * steps, (optimal, same, steps)


def test_seen_map_labels_are_the_same_over_any_number_of_processes(nav_data):
    """DAgger's seen-map labels are made after each flight, shared out over forked processes: the
    same states and labels with one process as with two, and the labels those of a flight labelled
    as it flies."""
    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.warm_start import label_policy_states

    env = _map_env(nav_data)
    model = make_model(env, env.cfg, seed=0)
    one = label_policy_states(env, model, 12, seed=3, expert="seen_map", workers=1)
    two = label_policy_states(env, model, 12, seed=3, expert="seen_map", workers=2)
    assert np.array_equal(one[1], two[1]) and len(one[1]) > 20
    assert all(np.array_equal(one[0][k], two[0][k]) for k in one[0])
    assert one[1].any(axis=1).all()  # only states with a way to the goal


def test_seen_map_demonstrations_are_the_same_over_any_number_of_processes(two_worlds):
    from cadence_bullet.nav.warm_start import collect_demonstrations

    root, worlds, cfg = two_worlds
    cfg = apply_overrides(cfg, {"nav": {"map_in_obs": True}})
    env = CadenceNavEnv([root / "caches" / w.name for w in worlds], [w / "paths" for w in worlds], cfg,
                        mode="ground_truth")
    one = collect_demonstrations(env, 6, seed=2, expert="seen_map", workers=1)
    two = collect_demonstrations(env, 6, seed=2, expert="seen_map", workers=2)
    assert len(one) == len(two) > 10 and env.world_index == 1
    for f in ("actions", "rewards", "dones", "expert", "returns"):
        assert np.array_equal(getattr(one, f), getattr(two, f)), f
    assert all(np.array_equal(one.obs[k], two.obs[k]) and np.array_equal(one.next_obs[k], two.next_obs[k])
               for k in one.obs)
