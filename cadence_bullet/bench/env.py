"""Env benchmark: random-policy steps per second of the cached env in one process, and training
steps per second of the double DQN on it (the gradient step bounds training), and the live
backend's (PyBullet drone and camera, the depth network in the loop) for the same random policy.
Also evaluation paths per second, one path at a time and batched. Needs a built quick world, cache
with predictions and episode sets (``make demo``)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from cadence_bullet import folders
from cadence_bullet.config import get_preset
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


def run(seed: int = 7, log=print) -> dict:
    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.env import CadenceNavEnv

    cfg = get_preset("quick")
    world = folders.world("quick", seed)
    cache, paths = folders.cache(world), folders.paths(world)
    if not (cache / "manifest.json").is_file() or not (paths / "manifest.json").is_file():
        raise DatasetError(f"{cache} or {paths} missing: run `make demo` first")
    out = {}
    for mode in ("adaptive", "ground_truth"):
        env = CadenceNavEnv(cache, paths, cfg, mode=mode, seed=0)
        # the warm-up builds every chunk's policy-resolution maps once
        out[f"env_steps_per_s_{mode}"] = _random_steps_per_s(env, 3.0, warm_up=20000)
    live = CadenceNavEnv(cache, paths, cfg, mode="adaptive", seed=0, backend="live")
    out["live_env_steps_per_s"] = _random_steps_per_s(live, 5.0, warm_up=20)
    live.backend.close()
    out["env_steps_per_s"] = out["env_steps_per_s_adaptive"]
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive", seed=0)
    d = dataclasses.replace(cfg.dqn, learning_starts=500, buffer_size=20000, batch_size=32, train_freq=4,
                            net_arch=(128, 128, 128))
    plain = dataclasses.replace(cfg, dqn=d, warm_start=dataclasses.replace(cfg.warm_start, demo_paths=0))
    model = make_model(env, plain, seed=0)  # the plain double DQN, no warm start
    model.learn(1000)
    t = time.perf_counter()
    model.learn(4000, reset_num_timesteps=False)
    out["train_env_steps_per_s"] = round(4000 / (time.perf_counter() - t), 1)
    # evaluation: 200 test paths one at a time, then 64 at a time (one forward pass per step)
    from cadence_bullet.nav.evaluate import evaluate_policy

    test_env = CadenceNavEnv(cache, paths, cfg, mode="adaptive", seed=1)
    timed = {}
    for batch in (1, 64):
        t = time.perf_counter()
        timed[batch] = evaluate_policy(model, test_env, "test", 200, batch=batch)
        out[f"eval_paths_per_s_batch{batch}"] = round(200 / (time.perf_counter() - t), 1)
    out["eval_paths_per_s"] = out["eval_paths_per_s_batch64"]
    out["eval_batched_same_actions"] = float(np.mean([a["actions"] == b["actions"]
                                                      for a, b in zip(timed[1][1], timed[64][1], strict=True)]))
    log(f"cached env, random policy, one process: {out['env_steps_per_s_adaptive']:.0f} steps/s adaptive, "
        f"{out['env_steps_per_s_ground_truth']:.0f} ground truth (target 20,000: "
        f"{out['env_steps_per_s'] / 2e4:.2f}x)")
    log(f"live env (PyBullet drone and camera, depth network in the loop): {out['live_env_steps_per_s']:.0f} "
        f"steps/s; the cache is {out['env_steps_per_s'] / out['live_env_steps_per_s']:.0f}x faster")
    log(f"double DQN training (train_freq 4, batch 32): {out['train_env_steps_per_s']:.0f} env steps/s")
    log(f"evaluation, 200 test paths: {out['eval_paths_per_s_batch1']:.1f} paths/s one at a time, "
        f"{out['eval_paths_per_s']:.1f} batched ({out['eval_paths_per_s'] / out['eval_paths_per_s_batch1']:.1f}x; "
        f"same actions on {out['eval_batched_same_actions']:.1%} of the paths; target 50 paths/s)")
    return out
