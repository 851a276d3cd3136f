"""Env benchmark: random-policy steps per second of the cached env in one process, and training
steps per second of the double DQN on it (the gradient step bounds training), and the live
backend's (PyBullet drone and camera, the depth network in the loop) for the same random policy.
Also evaluation paths per second, one path at a time and batched, and one quick ground-truth
policy trained with the defaults in a child process: its warm-start, RL and test seconds and its
peak memory. Needs a built quick world, cache with predictions and episode sets (``make demo``)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from cadence_bullet import folders
from cadence_bullet.config import DQNConfig, get_preset
from cadence_bullet.errors import DatasetError


def _random_steps_per_s(env, seconds: float, warm_up: int) -> float:
    """Random-policy steps/s over ``seconds`` after ``warm_up`` steps (resets included)."""
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(env.action_space.n, size=400000)
    for k in range(warm_up):
        _, _, term, trunc, _ = env.step(int(actions[k]))
        if term or trunc:
            env.reset()
    t, n = time.perf_counter(), 0
    while time.perf_counter() - t < seconds:
        _, _, term, trunc, _ = env.step(int(actions[n % len(actions)]))
        n += 1
        if term or trunc:
            env.reset()
    return round(n / (time.perf_counter() - t), 1)


BASELINE_DQN = DQNConfig(n_envs=1, batch_size=32, train_freq=4, gradient_steps=1, learning_rate=1e-4,
                         target_update_interval=1000, cnn_channels=(32, 64, 64))
"""The training set-up before the fast defaults: one env, batch 32 every 4 steps, NatureCNN's filters."""


def _train_steps_per_s(cfg, d: DQNConfig, cache, paths) -> tuple[float, object]:
    """Env transitions/s of plain double-DQN training (no warm start) with the ``dqn`` section ``d``
    (a 20,000-transition buffer) and ``cfg``'s observation, over 8,000 transitions after 2,000 of
    warm-up."""
    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.env import training_envs

    d = dataclasses.replace(d, learning_starts=500, buffer_size=20000)
    plain = dataclasses.replace(cfg, dqn=d, warm_start=dataclasses.replace(cfg.warm_start, demo_paths=0))
    model = make_model(training_envs(cache, paths, plain, mode="adaptive", seed=0), plain, seed=0)
    model.learn(2000)
    t = time.perf_counter()
    model.learn(8000, reset_num_timesteps=False)
    return round(8000 / (time.perf_counter() - t), 1), model


def _one_policy(seed: int) -> dict:
    """Train one quick ground-truth policy with the defaults (warm start, RL, test) in a child
    process (so that its peak memory is its own), into a temporary folder; its timing.json and
    test success."""
    import subprocess
    import sys
    import tempfile

    from cadence_bullet.nav.run import read_run

    world = folders.world("quick", seed)
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cadence_bullet.cli", "train", "--preset", "quick", "--world",
                        str(world), "--mode", "ground_truth", "--seed", "0", "--out", tmp], check=True,
                       stdout=subprocess.DEVNULL)
        total = time.perf_counter() - started
        result = read_run(tmp)
        timing, test = result.timing, result.summary
    return {"warm_start_s": timing["pretrain_s"], "warm_start_phases_s": timing.get("pretrain_phases_s"),
            "policy_rl_s": timing["rl_s"], "policy_test_s": timing["test_s"], "policy_total_s": round(total, 1),
            "peak_rss_gb": timing["peak_rss_gb"], "policy_test_success": test["success_rate"]}


def observation_variants(cfg):
    """``cfg`` with three observations: ``route`` (the perceived map and its route, the quick
    defaults), ``map`` (the map without its route) and ``no_map`` (neither: the memoryless vector
    and depth stack); the variants without the route take A* as the warm start's teacher (the
    route teacher reads the route from the observation)."""
    from cadence_bullet.config import apply_overrides

    def observe(map_on: bool, route_on: bool):
        nav = {"map_in_obs": map_on, "map_plan_in_obs": route_on,
               "map_range_sensor": map_on and cfg.nav.map_range_sensor}
        teacher = cfg.warm_start.expert if route_on or cfg.warm_start.expert != "route" else "planner"
        return apply_overrides(cfg, {"nav": nav, "warm_start": {"expert": teacher}})

    return {"route": observe(True, True), "map": observe(True, False), "no_map": observe(False, False)}


def run(seed: int = 7, log=print, policy: bool = True) -> dict:
    from cadence_bullet.nav.env import CadenceNavEnv

    cfg = get_preset("quick")
    world = folders.world("quick", seed)
    cache, paths = folders.cache(world), folders.paths(world)
    if not (cache / "manifest.json").is_file() or not (paths / "manifest.json").is_file():
        raise DatasetError(f"{cache} or {paths} missing: run `make demo` first")
    out = {}
    variants = observation_variants(cfg)
    with_route, with_map, without_map = variants["route"], variants["map"], variants["no_map"]
    for mode in ("adaptive", "ground_truth"):
        env = CadenceNavEnv(cache, paths, without_map, mode=mode, seed=0)
        # the warm-up builds every chunk's policy-resolution maps once
        out[f"env_steps_per_s_{mode}"] = _random_steps_per_s(env, 3.0, warm_up=20000)
        env = CadenceNavEnv(cache, paths, with_map, mode=mode, seed=0)
        out[f"env_steps_per_s_{mode}_map"] = _random_steps_per_s(env, 3.0, warm_up=20000)
        env = CadenceNavEnv(cache, paths, with_route, mode=mode, seed=0)
        out[f"env_steps_per_s_{mode}_route"] = _random_steps_per_s(env, 3.0, warm_up=20000)
    live = CadenceNavEnv(cache, paths, cfg, mode="adaptive", seed=0, backend="live")
    out["live_env_steps_per_s"] = _random_steps_per_s(live, 5.0, warm_up=20)
    live.backend.close()
    out["env_steps_per_s"] = out["env_steps_per_s_adaptive"]
    # training throughput: the set-up before the fast defaults (the baseline) and the quick defaults
    # without and with the perceived map in the observation, same process
    for suffix, c, d in (("_baseline", without_map, BASELINE_DQN), ("_no_map", without_map, cfg.dqn),
                         ("_map", with_map, cfg.dqn), ("_route", with_route, cfg.dqn)):
        steps_per_s, model = _train_steps_per_s(c, d, cache, paths)
        out[f"train_env_steps_per_s{suffix}"], out[f"replay_ratio{suffix}"] = steps_per_s, d.replay_ratio
        if c.nav == cfg.nav and d is cfg.dqn:  # the quick defaults
            out["train_env_steps_per_s"], out["replay_ratio"], default_model = steps_per_s, d.replay_ratio, model
    model = default_model
    out["train_map_cost"] = round(out["train_env_steps_per_s_no_map"] / out["train_env_steps_per_s_map"], 2)
    out["train_route_cost"] = round(out["train_env_steps_per_s_no_map"] / out["train_env_steps_per_s_route"], 2)
    # the training set-up's own speed-up: the same observation, the baseline's DQN against the defaults'
    out["train_speedup"] = round(out["train_env_steps_per_s_no_map"] / out["train_env_steps_per_s_baseline"], 2)
    # evaluation: 200 test paths one at a time, then 64 at a time (one forward pass per step)
    from cadence_bullet.nav.evaluate import evaluate_policy

    test_env = CadenceNavEnv(cache, paths, cfg, mode="adaptive", seed=1)  # the defaults' observation
    timed = {}
    for batch in (1, 64):
        t = time.perf_counter()
        timed[batch] = evaluate_policy(model, test_env, "test", 200, batch=batch)
        out[f"eval_paths_per_s_batch{batch}"] = round(200 / (time.perf_counter() - t), 1)
    out["eval_paths_per_s"] = out["eval_paths_per_s_batch64"]
    out["eval_batched_same_actions"] = float(np.mean([a["actions"] == b["actions"]
                                                      for a, b in zip(timed[1][1], timed[64][1], strict=True)]))
    log(f"cached env without the map, random policy, one process: {out['env_steps_per_s_adaptive']:.0f} steps/s "
        "adaptive, "
        f"{out['env_steps_per_s_ground_truth']:.0f} ground truth (target 20,000: "
        f"{out['env_steps_per_s'] / 2e4:.2f}x)")
    log(f"with the perceived map in the observation: {out['env_steps_per_s_adaptive_map']:.0f} steps/s adaptive, "
        f"{out['env_steps_per_s_ground_truth_map']:.0f} ground truth; with the map and its route "
        f"{out['env_steps_per_s_adaptive_route']:.0f} adaptive, {out['env_steps_per_s_ground_truth_route']:.0f} "
        "ground truth")
    log(f"live env (PyBullet drone and camera, depth network in the loop): {out['live_env_steps_per_s']:.0f} "
        f"steps/s; the cache is {out['env_steps_per_s'] / out['live_env_steps_per_s']:.0f}x faster")
    log(f"double DQN training: {out['train_env_steps_per_s_baseline']:.0f} env steps/s with one env, batch 32 "
        f"every 4 steps, NatureCNN (replay ratio {out['replay_ratio_baseline']:g}); "
        f"{out['train_env_steps_per_s_no_map']:.0f} with the quick defaults' DQN without the map: "
        f"{out['train_speedup']:.2f}x (target 5x); with the map {out['train_env_steps_per_s_map']:.0f} "
        f"({out['train_map_cost']:.2f}x the time a step), with the map and its route "
        f"{out['train_env_steps_per_s_route']:.0f} ({out['train_route_cost']:.2f}x; the quick defaults; "
        "target 2,000 steps/s)")
    log(f"evaluation, 200 test paths: {out['eval_paths_per_s_batch1']:.1f} paths/s one at a time, "
        f"{out['eval_paths_per_s']:.1f} batched ({out['eval_paths_per_s'] / out['eval_paths_per_s_batch1']:.1f}x; "
        f"same actions on {out['eval_batched_same_actions']:.1%} of the paths; target 50 paths/s)")
    if policy:
        out.update(_one_policy(seed))
        log(f"one quick ground-truth policy with the defaults: {out['policy_total_s']:.0f} s in all (warm start "
            f"{out['warm_start_s']:.0f} s, target 180; RL {out['policy_rl_s']:.0f} s; test {out['policy_test_s']:.0f} "
            f"s), test success {out['policy_test_success']:.1%}, peak memory {out['peak_rss_gb']:.2f} GB (target 4)")
    return out
