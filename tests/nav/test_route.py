"""The route hint on the perceived map (nav.map_planner.PerceivedRoute, ``nav.map_plan_in_obs``)."""

import numpy as np
import pytest

from cadence_bullet.config import apply_overrides
from cadence_bullet.errors import ConfigError
from cadence_bullet.nav.env import CadenceNavEnv
from cadence_bullet.nav.map_planner import PerceivedRoute
from cadence_bullet.nav.perceived_map import MapGeometry, PerceivedMap
from cadence_bullet.world.motion import action_set

ACTIONS = action_set((2.0, 4.0, 8.0))  # rotate cw, ccw, strafe right 1/2/4 cells, strafe left, forward
KINDS = tuple(a.kind for a in ACTIONS)
CELLS = [0, 0] + [int(a.magnitude_m / 2.0) for a in ACTIONS[2:]]
FORWARD_4, STRAFE_LEFT_4 = ACTIONS.index(ACTIONS[-1]), KINDS.index("strafe_left") + 2


def _route(target, occupied=()):
    g = MapGeometry(n=20, res_m=2.0, width_px=64, height_px=36, hfov_deg=90.0, planar_depth=False, range_m=64.0,
                    crop_cells=8, visits=True)
    m = PerceivedMap(g, target=target, goal_radius_cells=1.0)
    for cell in occupied:
        m.occupy(*cell)
    m.visit(5, 10)
    return m, PerceivedRoute(m, KINDS, CELLS, goal_radius_cells=1.0)


def test_the_route_takes_the_move_that_gains_most():
    """Open map, target 10 cells ahead (facing +x): the longest forward move (4 cells) gains most;
    the target behind: no move gains, both rotations are on the route."""
    _, route = _route((15, 10))
    plan = route.first_motions(5, 10, 0)
    assert plan.tolist() == [i == FORWARD_4 for i in range(len(KINDS))]
    assert route.distance(5, 10) == 10 - 1  # the goal disk's edge, one cell short of the target
    _, behind = _route((0, 10))
    assert behind.first_motions(5, 10, 0).tolist() == [True, True] + [False] * (len(KINDS) - 2)


def test_the_route_goes_round_a_wall_and_stops_short_of_it():
    """A wall across the way one cell ahead, open to the left (+y) above it: forward moves end where
    they start (they gain nothing); the route strafes left, as far as the map lets it gain most."""
    wall = [(6, y) for y in range(0, 15)]
    _, route = _route((15, 10), wall)
    plan = route.first_motions(5, 10, 0)
    assert plan.any() and not plan[KINDS.index("forward") + 2:].any()
    assert all(KINDS[a] == "strafe_left" for a in np.flatnonzero(plan)), np.flatnonzero(plan)
    assert plan[STRAFE_LEFT_4]  # 4 cells of the 5 to the wall's end: the most it gains in one move


def test_no_route_no_hint():
    """The target walled in on every side: nothing is on the route."""
    box = [(x, y) for x in range(12, 19) for y in range(7, 14) if x in (12, 18) or y in (7, 13)]
    _, route = _route((15, 10), box)
    assert not route.first_motions(5, 10, 0).any() and route.distance(5, 10) == np.inf


def test_the_route_searches_again_only_where_a_distance_changes():
    """Open map, target (15, 10), goal disk of radius 1: a cell found occupied whose children all
    keep another parent as near the goal leaves every other distance as it was (no search); one on
    the way makes the route search again; a visit that frees a cell of a wall opens a shortcut and
    searches again, one that opens nothing does not."""
    m, route = _route((15, 10))
    route.first_motions(5, 10, 0)
    assert route.replans == 1
    m.occupy(2, 12)  # (1, 12) and (2, 13), one step farther, have (1, 11) and (3, 13) as near
    route.first_motions(5, 10, 0)
    assert route.replans == 1 and route.distance(2, 12) == np.inf
    m.occupy(9, 10)  # on the way: (8, 10) has no other neighbour as near the goal
    plan = route.first_motions(5, 10, 0)
    # the way round the cell is two steps longer; forward 4 stops at 8, still the move that gains most
    assert route.replans == 2 and route.distance(5, 10) == 9 + 2 and plan[FORWARD_4]
    m.visit(2, 12)  # the cell freed: it brings no neighbour nearer
    assert route.distance(5, 10) == 11 and route.replans == 2 and route.distance(2, 12) == 14
    m.visit(9, 10)  # freed again: the straight way is back
    assert route.distance(5, 10) == 9 and route.replans == 3


@pytest.mark.parametrize("seed", range(16))
def test_the_maintained_route_equals_a_route_planned_from_scratch_on_changing_maps(seed):
    """Random walls found and cells visited, a few a step, on a 20 x 20 map: every step, the route
    kept up to date (searched again only where needed) gives the distances and the hint of a route
    planned afresh on the same map, from every cell the drone could stand in."""
    gen = np.random.default_rng(seed)
    m, route = _route((15, 10))
    searches = checked = 0
    for _ in range(60):
        for _ in range(int(gen.integers(0, 4))):
            m.occupy(*gen.integers(0, 20, size=2))
        if gen.random() < 0.3:
            m.visit(*gen.integers(0, 20, size=2))
        fresh = PerceivedRoute(m, KINDS, CELLS, goal_radius_cells=1.0)
        ix, iy = gen.integers(0, 20, size=2)
        heading = int(gen.integers(0, 4))
        assert np.array_equal(route.first_motions(ix, iy, heading), fresh.first_motions(ix, iy, heading))
        assert np.array_equal(route._dist, fresh._dist)
        searches, checked = route.replans, checked + 1
    assert searches < checked  # kept up to date without a search on some steps


def _route_env(nav_data, mode="ground_truth", **nav):
    cache, paths, cfg = nav_data
    cfg = apply_overrides(cfg, {"nav": {"map_in_obs": True, "map_plan_in_obs": True, **nav}})
    return CadenceNavEnv(cache, paths, cfg, mode=mode)


@pytest.mark.parametrize("rule", ["sticky", "evidence"])
def test_the_replanned_route_equals_a_route_planned_from_scratch(nav_data, rule):
    """Every step of random flights, the env's ``plan`` (its route replanned only where needed) is
    the hint a route planned afresh on the same map gives."""
    env = _route_env(nav_data, mode="adaptive", map_occupancy=rule)
    gen = np.random.default_rng(4)
    checked = 0
    for index in range(4):
        obs, _ = env.reset(options={"split": "val", "index": index})
        for _ in range(25):
            e = env.episode
            fresh = PerceivedRoute(e.map, tuple(a.kind for a in env.motion.actions), env._move_cells,
                                   env.cfg.paths.goal_radius_m / env.res)
            assert np.array_equal(obs["plan"], fresh.first_motions(e.ix, e.iy, e.heading).astype(np.uint8))
            checked += 1
            obs, _, terminated, truncated, _ = env.step(int(gen.integers(env.action_space.n)))
            if terminated or truncated:
                break
        assert e.route.replans < checked  # not replanned at every step
    assert checked >= 60


def test_following_the_hint_reaches_the_goal(nav_data):
    """The hint flown as it is (the map_route baseline) reaches nearly every tiny test path, and the
    env with it passes gymnasium's checker."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    from cadence_bullet.nav.baselines import RoutePolicy
    from cadence_bullet.nav.evaluate import evaluate_policy

    env = _route_env(nav_data)
    assert env.observation_space["plan"].shape == (env.n_motion,)
    summary, _ = evaluate_policy(RoutePolicy(env), env, "test")
    assert summary["success_rate"] >= 0.9, summary["success_rate"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(_route_env(nav_data, mode="adaptive"), skip_render_check=True)


def test_the_hint_needs_the_map(tiny_cfg):
    with pytest.raises(ConfigError, match="nav.map_plan_in_obs needs nav.map_in_obs"):
        apply_overrides(tiny_cfg, {"nav": {"map_plan_in_obs": True}})


def test_the_route_expert_labels_what_the_observation_says(nav_data, tiny_cfg):
    """The route as the warm start's expert: its demonstrations follow the hint, every expert label
    is the observation's plan (every width of it in adaptive mode), DAgger's too; without the hint
    it is refused."""
    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.warm_start import collect_demonstrations, label_policy_states

    env = _route_env(nav_data, mode="adaptive")
    demos = collect_demonstrations(env, 8, seed=1, expert="route")
    n_rho = len(env.rhos)
    assert len(demos) > 10
    assert np.array_equal(demos.expert, np.tile(demos.obs["plan"].astype(bool), n_rho))
    assert demos.expert[np.arange(len(demos)), demos.actions].all()  # it flew what it labels
    obs, labels = label_policy_states(env, make_model(env, env.cfg, seed=0), 6, seed=2, expert="route")
    assert len(labels) > 5 and np.array_equal(labels, np.tile(obs["plan"].astype(bool), n_rho))
    with pytest.raises(ConfigError, match="route needs nav.map_plan_in_obs"):
        apply_overrides(tiny_cfg, {"nav": {"map_in_obs": True}, "warm_start": {"expert": "route"}})


def test_the_range_sensor_puts_what_it_measures_on_the_map(nav_data):
    """With ``nav.map_range_sensor`` the cell each move direction's free distance ends before is
    occupied on the map, so that with the blocked moves masked the hint never points only at
    moves the mask forbids (without it, it does)."""
    from cadence_bullet.nav.perceived_map import FREE, OCCUPIED
    from cadence_bullet.world.motion import HEADING_STEP, move_heading

    def conflicts(env):
        gen, n, checked = np.random.default_rng(5), 0, 0
        for index in range(6):
            obs, _ = env.reset(options={"split": "val", "index": index})
            for _ in range(20):
                e = env.episode
                if env.nav.map_range_sensor:
                    for kind in ("forward", "strafe_right", "strafe_left"):
                        h = move_heading(e.heading, kind)
                        k = int(env.motion.run[h, e.ix, e.iy])
                        x, y = np.array((e.ix, e.iy)) + (k + 1) * np.array(HEADING_STEP[h])
                        if k < max(env._move_cells) and 0 <= x < env.motion.n and 0 <= y < env.motion.n:
                            assert e.map.world_state()[x, y] == OCCUPIED
                        if env.nav.map_range_free:  # the cells before it: free whatever the frames said
                            for j in range(1, min(k, max(env._move_cells)) + 1):
                                cx, cy = np.array((e.ix, e.iy)) + j * np.array(HEADING_STEP[h])
                                assert e.map.world_state()[cx, cy] == FREE
                plan, movable = obs["plan"].astype(bool), obs["movable"].astype(bool)
                n += plan.any() and not (plan & movable).any()
                checked += 1
                allowed = np.flatnonzero(movable)
                obs, _, terminated, truncated, _ = env.step(int(gen.choice(allowed)))
                if terminated or truncated:
                    break
        return n, checked

    sensed, checked = conflicts(_route_env(nav_data, mask_blocked_moves=True, map_range_sensor=True))
    assert sensed == 0 and checked > 50
    for rule in ("sticky", "evidence"):
        assert conflicts(_route_env(nav_data, mask_blocked_moves=True, map_range_sensor=True, map_range_free=True,
                                    map_occupancy=rule))[0] == 0
    assert conflicts(_route_env(nav_data, mask_blocked_moves=True))[0] > 0
