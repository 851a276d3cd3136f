import math
import warnings

import numpy as np
import pytest

from cadence_bullet.data.paths import PathSet
from cadence_bullet.nav.env import CadenceNavEnv


@pytest.fixture
def env(nav_data):
    cache, paths, cfg = nav_data
    return CadenceNavEnv(cache, paths, cfg, mode="adaptive")


@pytest.mark.parametrize("mode", ["adaptive", "static", "ground_truth"])
def test_env_checkers_pass_without_warnings(nav_data, mode):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    cache, paths, cfg = nav_data
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(CadenceNavEnv(cache, paths, cfg, mode=mode), skip_render_check=True)
        sb3_check_env(CadenceNavEnv(cache, paths, cfg, mode=mode), warn=True)


def test_action_decoding_and_spaces(env, nav_data):
    _, _, cfg = nav_data
    n_motion = 2 + 3 * len(cfg.drone.move_magnitudes_m)
    assert env.action_space.n == len(cfg.nav.rhos) * n_motion
    assert env.decode(0) == (0, 1.0) and env.decode(n_motion + 3) == (3, 0.5)
    assert env.decode(env.action_space.n - 1) == (n_motion - 1, 0.0)
    obs, _ = env.reset(seed=0)
    v = cfg.nav.vec_per_step  # 4 pose values, 3 ranges, 2 for the last move
    assert obs["depth"].shape == (3, 36, 64) and obs["vec"].shape == (3 * v,) and v == 9
    assert obs["depth"][0].any() and not obs["depth"][1:].any()  # zero-filled before tau steps
    assert (obs["vec"][:v] >= 0.1).all() and not obs["vec"][v:].any()


def test_rho_zero_acquires_nothing_and_costs_nothing(env, nav_data):
    _, _, cfg = nav_data
    n_motion = env.n_motion
    env.reset(seed=0)
    skip = (len(cfg.nav.rhos) - 1) * n_motion  # rho 0 with the first motion action (a rotation)
    obs, reward, *_, info = env.step(skip)
    assert info["rho"] == 0.0 and not info["acquired"] and info["energy_mJ"] == 0.0
    assert not obs["depth"][0].any() and obs["depth"][1].any()  # the FIFO shifted, newest first
    _, _, _, _, info = env.step(0)  # rho 1 costs the profile's energy for alpha 16, priced for the image skip's work
    profile, size = env.backend.profile, env.backend.priced_sizes["1"]
    assert size > env.alpha == 16
    assert info["acquired"] and info["energy_mJ"] == pytest.approx(profile.cost(env.alpha, 1.0, size).energy_mJ)
    assert info["energy_mJ"] > profile.cost(env.alpha, 1.0).energy_mJ


def test_replaying_astar_reaches_the_goal_and_val_covers_every_path(env, nav_data):
    _, paths, cfg = nav_data
    val = PathSet.load(paths / "val.npz")
    for i in range(len(val)):
        obs, info = env.reset(options={"split": "val"})
        assert info["path_id"] == ("val", i)
        for a in val.actions_of(i):
            obs, reward, terminated, truncated, info = env.step(int(a))  # rho 1 for every step
            if terminated:
                break
        assert terminated and not truncated and reward == cfg.nav.goal_reward
        assert info["is_success"] and info["termination_reason"] == "goal" and info["steps"] == val.length[i]


def test_time_limit_and_step_reward(nav_data):
    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="ground_truth")
    env.reset(options={"split": "test", "index": 0})
    limit = math.ceil(cfg.nav.time_limit_factor_eval * int(PathSet.load(paths / "test.npz").length[0]))
    rewards = []
    for _ in range(limit):
        _, r, terminated, truncated, info = env.step(0)  # rotating in place never arrives
        rewards.append(r)
    assert truncated and not terminated and info["termination_reason"] == "time_limit"
    assert rewards[-1] == -cfg.nav.timeout_penalty
    x, y = info["position"]
    assert all(r < -cfg.nav.step_penalty for r in rewards[:-1])  # distance term, no energy (ground truth)
    assert info["energy_mJ"] == 0.0


def test_curriculum_state_round_trip_through_the_env(env):
    for _ in range(5):
        env.reset()
    state = env.sampler.state_dict()
    ids = [env.reset()[1]["path_id"] for _ in range(5)]
    env.sampler.load_state_dict(state)
    assert [env.reset()[1]["path_id"] for _ in range(5)] == ids


def test_registered_with_gymnasium(nav_data):
    import gymnasium

    import cadence_bullet  # noqa: F401

    cache, paths, cfg = nav_data
    env = gymnasium.make("cadence_bullet/CadenceNav-v0", cache_dir=cache, paths_dir=paths, cfg=cfg)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


def test_baselines_run_on_every_path(nav_data):
    from cadence_bullet.nav.evaluate import GreedyPolicy, RandomPolicy, evaluate_policy

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    greedy, records = evaluate_policy(GreedyPolicy(env), env, "test")
    rand, _ = evaluate_policy(RandomPolicy(env, seed=0), env, "test")
    assert greedy["paths"] == rand["paths"] == 40 and len(records) == 40
    assert greedy["success_rate"] >= rand["success_rate"]
    assert all(r["rhos"][1:] == [1.0] * r["steps"] for r in records)  # greedy perceives at full width


@pytest.mark.numerics
@pytest.mark.slow
@pytest.mark.parametrize("mode", ["adaptive", "ground_truth"])
def test_live_backend_gives_the_cached_observations(nav_data, mode):
    """Same episodes, same actions: the live backend (PyBullet drone and camera, the network in
    the loop) and the cache give the same observations (the perceived map and its route included),
    rewards and infos on the tiny world.

    The rendered depth is identical, and so are the map and the route built from it; the network's is within one
    level of the observation's uint8 depth on a few pixels: the cache predicts batches of 64 in worker
    processes, the live backend one image, and oneDNN's convolutions sum in an order that follows the
    batch and the threads (the tiny network's depth in cm: 15-32 of 147,456 values 1 cm apart between
    batch 64 and batch 1); the map built from it then differs in at most a few cells, which can
    change the route's first moves on a few steps."""
    from cadence_bullet.config import apply_overrides

    cache, paths, cfg = nav_data
    cfg = apply_overrides(cfg, {"nav": {"map_in_obs": True, "map_plan_in_obs": True, "map_range_sensor": True}})
    cached = CadenceNavEnv(cache, paths, cfg, mode=mode)
    live = CadenceNavEnv(cache, paths, cfg, mode=mode, backend="live")
    assert live.backend.__class__.__name__ == "LiveBackend" and (mode == "ground_truth") == (live.backend.net is None)
    gen = np.random.default_rng(0)
    steps = other_route = 0
    for index in range(6):
        o1, i1 = cached.reset(options={"split": "val", "index": index})
        o2, i2 = live.reset(options={"split": "val", "index": index})
        for _ in range(12):
            for k in o1:
                if k == "depth" and mode != "ground_truth":
                    gap = np.abs(o1[k].astype(np.int16) - o2[k].astype(np.int16))
                    assert gap.max() <= 1 and np.mean(gap > 0) < 0.002, (index, steps, gap.max(), np.mean(gap > 0))
                elif k == "map" and mode != "ground_truth":
                    assert np.mean(o1[k] != o2[k]) < 0.01, (index, steps, np.mean(o1[k] != o2[k]))
                elif k == "plan" and mode != "ground_truth":
                    other_route += not np.array_equal(o1[k], o2[k])  # a cell of the map can move it
                else:
                    assert np.array_equal(o1[k], o2[k]), (index, steps, k)
            assert {k: i1[k] for k in i1} == {k: i2[k] for k in i2}
            a = int(gen.integers(cached.action_space.n))
            o1, r1, te1, tr1, i1 = cached.step(a)
            o2, r2, te2, tr2, i2 = live.step(a)
            assert (r1, te1, tr1) == (r2, te2, tr2)
            steps += 1
            if te1 or tr1:
                break
    assert steps >= 30 and other_route <= 0.1 * steps, (steps, other_route)
    live.backend.close()


def test_live_backend_needs_a_world(nav_data):
    from cadence_bullet.errors import ConfigError

    _, paths, cfg = nav_data
    with pytest.raises(ConfigError, match="world_dir"):
        CadenceNavEnv(None, paths, cfg, mode="ground_truth", backend="live")
    with pytest.raises(ConfigError, match="backend"):
        CadenceNavEnv(None, paths, cfg, backend="remote")


def _episode(ix, iy, h, tx, ty):
    from cadence_bullet.nav.env import Episode

    return Episode(ix, iy, h, tx, ty, 0, "train", 0, 0, 1, np.zeros((3, 36, 64), np.uint8), np.zeros(12, np.float32))


def test_bearing_frames(nav_data):
    """World frame (the paper): 0 along +x. Egocentric: relative to the heading, straight ahead at
    the middle of the range (0.55), a target on the left (+90 degrees) at 0.775."""
    from cadence_bullet.config import apply_overrides

    cache, paths, cfg = nav_data
    world = CadenceNavEnv(cache, paths, apply_overrides(cfg, {"nav": {"egocentric_bearing": False}}))
    ego = CadenceNavEnv(cache, paths, apply_overrides(cfg, {"nav": {"egocentric_bearing": True}}))
    ahead_x = _episode(5, 5, 0, 9, 5)  # at (5, 5) facing +x (heading 0), target 4 cells along +x
    ahead_y = _episode(5, 5, 1, 5, 9)  # facing +y (heading 1), target along +y
    left = _episode(5, 5, 0, 5, 9)  # facing +x, target along +y: 90 degrees to the left
    assert world._vec(ahead_x)[1] == pytest.approx(0.1) and world._vec(ahead_y)[1] == pytest.approx(0.325)
    assert ego._vec(ahead_x)[1] == pytest.approx(0.55) and ego._vec(ahead_y)[1] == pytest.approx(0.55)
    assert ego._vec(left)[1] == pytest.approx(0.775)
    assert world._vec(left)[0] == ego._vec(left)[0]  # only the bearing differs
    # noiseless GPS/IMU: the exact distances (4 cells of 2 m to the target; 18.5 cells to the edge ahead)
    v = world._vec(ahead_x)
    assert v[0] == np.float32(0.1 + 0.9 * 8.0 / (48 * np.sqrt(2))) and v[2] == np.float32(0.1 + 0.9 * 37.0 / 48)
    assert v[3] == np.float32(0.1)


def test_gps_imu_noise_is_seeded_and_the_same_live(nav_data):
    """With drone.gps_noise_std_m and yaw_noise_std_deg set, the pose vector is noisy, the same for
    the same seed, and the live backend reads the same sensor as the cache."""
    from cadence_bullet.config import apply_overrides

    cache, paths, cfg = nav_data
    noisy = apply_overrides(cfg, {"drone": {"gps_noise_std_m": 0.5, "yaw_noise_std_deg": 2.0}})
    exact = CadenceNavEnv(cache, paths, cfg, mode="ground_truth", seed=3).reset(options={"split": "val", "index": 0})
    a = CadenceNavEnv(cache, paths, noisy, mode="ground_truth", seed=3)
    b = CadenceNavEnv(cache, paths, noisy, mode="ground_truth", seed=3)
    live = CadenceNavEnv(cache, paths, noisy, mode="ground_truth", seed=3, backend="live")
    obs = [env.reset(options={"split": "val", "index": 0})[0]["vec"] for env in (a, b, live)]
    assert np.array_equal(obs[0], obs[1]) and np.array_equal(obs[0], obs[2])
    assert not np.array_equal(obs[0], exact[0]["vec"]) and np.abs(obs[0] - exact[0]["vec"]).max() < 0.05
    for _ in range(5):
        steps = [env.step(4)[0]["vec"] for env in (a, live)]
        assert np.array_equal(*steps)
    live.backend.close()


def test_range_and_last_move_in_the_vector(nav_data):
    """With nav.range_in_vec and nav.last_move_in_vec each step's vector carries the avoidance's
    free distance forward / right / left and whether the last move was stopped and how far it went;
    the pose part stays what it was; a blocked move now changes the observation."""
    from gymnasium.utils.env_checker import check_env

    from cadence_bullet.config import apply_overrides
    from cadence_bullet.nav.observation import unit as _unit

    cache, paths, cfg = nav_data
    rich = apply_overrides(cfg, {"nav": {"range_in_vec": True, "last_move_in_vec": True}})
    paper = apply_overrides(cfg, {"nav": {"range_in_vec": False, "last_move_in_vec": False}})  # the paper's vector
    plain_env, env = CadenceNavEnv(cache, paths, paper, mode="static"), CadenceNavEnv(cache, paths, rich, mode="static")
    check_env(env, skip_render_check=True)
    assert plain_env.observation_space["vec"].shape == (4 * cfg.nav.tau,)
    assert env.observation_space["vec"].shape == (9 * cfg.nav.tau,)
    plain, _ = plain_env.reset(options={"split": "val", "index": 0})
    obs, _ = env.reset(options={"split": "val", "index": 0})
    assert np.array_equal(obs["vec"][:4], plain["vec"][:4]) and np.array_equal(obs["depth"], plain["depth"])
    m, longest = env.motion, max(int(s) for s in env.motion.steps)
    blocked_seen = False
    rng = np.random.default_rng(0)
    for _ in range(60):
        e = env.episode
        ranges = [_unit(min(int(m.run[(e.heading + t) % 4, e.ix, e.iy]), longest) / longest) for t in (0, -1, 1)]
        assert np.allclose(obs["vec"][4:7], ranges)
        action = int(rng.integers(env.action_space.n))
        before = (e.ix, e.iy)
        _, _, _, cells, stopped = m.step(e.ix, e.iy, e.heading, action)
        obs, _, terminated, truncated, info = env.step(action)
        want = int(m.steps[action])
        share = cells / want if want else 1.0
        assert np.allclose(obs["vec"][7:9], [_unit(float(stopped is not None)), _unit(share)])
        assert abs(env.episode.ix - before[0]) + abs(env.episode.iy - before[1]) == cells
        blocked_seen |= stopped is not None and cells == 0
        assert np.array_equal(obs["vec"][9:18], env.episode.vec[9:18])  # the FIFO shifts whole steps
        if terminated or truncated:
            obs, _ = env.reset()
    assert blocked_seen


def test_failures_that_repeat_a_blocked_move_are_counted(nav_data):
    from cadence_bullet.nav.evaluate import STUCK_STEPS, repeats_blocked_move

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="static")
    forward = next(i for i, a in enumerate(env.motion.actions) if a.kind == "forward")
    rotate = next(i for i, a in enumerate(env.motion.actions) if a.kind.startswith("rotate"))
    stuck = {"success": False, "actions": [rotate] + [forward] * STUCK_STEPS,
             "trajectory": [(0.0, 0.0)] + [(2.0, 0.0)] * (STUCK_STEPS + 1)}
    assert repeats_blocked_move(env, stuck)
    assert not repeats_blocked_move(env, {**stuck, "success": True})
    moving = {**stuck, "trajectory": [(0.0, 0.0)] + [(2.0 * k, 0.0) for k in range(STUCK_STEPS + 1)]}
    assert not repeats_blocked_move(env, moving)
    spinning = {**stuck, "actions": [rotate] * (STUCK_STEPS + 1)}
    assert not repeats_blocked_move(env, spinning)


def test_shaping_adds_the_potential_difference_in_training_only(nav_data):
    """nav.shaping_per_action, reward.TrainingShaping around the training envs: on an A* replay of
    a training path every step brings the goal one action nearer, so the shaped reward exceeds the
    plain one by k (c - gamma (c - 1)) with c the actions left, k at the goal step; validation and
    test rewards stay the paper's."""
    from cadence_bullet.config import apply_overrides

    cache, paths, cfg = nav_data
    k = 0.5
    shaped_cfg = apply_overrides(cfg, {"nav": {"shaping_per_action": k}})
    plain = CadenceNavEnv(cache, paths, cfg, mode="static")
    from cadence_bullet.nav.env import training_envs
    from cadence_bullet.nav.reward import TrainingShaping

    unwrapped = CadenceNavEnv(cache, paths, shaped_cfg, mode="static")
    shaped = TrainingShaping(unwrapped, cfg.dqn.gamma)
    assert isinstance(training_envs(cache, paths, shaped_cfg, mode="static").envs[0], TrainingShaping)
    assert not isinstance(training_envs(cache, paths, cfg, mode="static").envs[0], TrainingShaping)
    train = PathSet.load(paths / "train.npz")
    i = int(np.argmax(train.length))
    for env in (plain, shaped):
        env.reset(options={"split": "train", "index": i})
    gamma, n = cfg.dqn.gamma, int(train.length[i])
    for step, a in enumerate(train.actions_of(i)):
        _, r0, term0, _, _ = plain.step(int(a))
        _, r1, term1, _, _ = shaped.step(int(a))
        left = n - step  # actions to the goal before this one
        want = k * left if term1 else k * (left - gamma * (left - 1))
        assert term0 == term1 and r1 - r0 == pytest.approx(want, abs=1e-9)
    assert term1
    for env in (plain, shaped):
        env.reset(options={"split": "val", "index": 0})
    assert [plain.step(0)[1] for _ in range(3)] == [shaped.step(0)[1] for _ in range(3)]
    unwrapped.reset(options={"split": "train", "index": i})  # the env alone: the paper's reward
    plain.reset(options={"split": "train", "index": i})
    assert unwrapped.step(int(train.actions_of(i)[0]))[1] == plain.step(int(train.actions_of(i)[0]))[1]
    assert shaped.paths is unwrapped.paths  # the warm start reads the env's state through the wrapper


def test_a_floored_width_is_priced_at_the_static_size_of_equal_work(env, nav_data):
    from cadence_bullet.data.cache import Cache
    from cadence_bullet.perception.model_folder import model_spec

    cache, _, cfg = nav_data
    spec = model_spec(cache.parent / "model")
    assert spec.min_channels == cfg.mde.min_channels > 1  # the tiny preset trains with the quick floor
    info = Cache(cache).manifest["predictions"][env.backend.model_sha]
    assert info["priced_size"] == {f"{r:g}": spec.priced_size(r) for r in spec.rhos}
    n_motion = env.n_motion
    env.reset(seed=0)
    k = list(cfg.nav.rhos).index(0.125)  # the narrowest width: its small layers are floored at tiny's alpha 16
    *_, step = env.step(k * n_motion)
    priced = env.backend.profile.cost(env.alpha, 0.125, spec.priced_size(0.125)).energy_mJ
    assert spec.priced_size(0.125) > env.alpha * 0.125
    assert step["energy_mJ"] == pytest.approx(priced) and priced > env.backend.profile.cost(env.alpha, 0.125).energy_mJ


def test_without_the_absolute_pose_the_vector_keeps_the_target_and_the_ranges(nav_data):
    """nav.absolute_pose_in_vec off drops the distance to the edge ahead and the heading from each
    step's vector (what localises the drone on the map), and keeps everything else as it was."""
    from cadence_bullet.config import apply_overrides

    cache, paths, cfg = nav_data
    full = CadenceNavEnv(cache, paths, cfg, mode="static")
    relative = CadenceNavEnv(cache, paths, apply_overrides(cfg, {"nav": {"absolute_pose_in_vec": False}}),
                             mode="static")
    v = cfg.nav.vec_per_step
    assert relative.observation_space["vec"].shape == ((v - 2) * cfg.nav.tau,)
    a, _ = full.reset(options={"split": "val", "index": 3})
    b, _ = relative.reset(options={"split": "val", "index": 3})
    for _ in range(5):
        per_step_a, per_step_b = a["vec"].reshape(cfg.nav.tau, v), b["vec"].reshape(cfg.nav.tau, v - 2)
        assert np.array_equal(per_step_a[:, :2], per_step_b[:, :2]) and np.array_equal(per_step_a[:, 4:],
                                                                                        per_step_b[:, 2:])
        a, *_ = full.step(2)
        b, *_ = relative.step(2)
