"""``cadence experiment --preset paper --smoke``: every stage of the study at a preset's shapes on a
sliver of the work, and the whole study's cost extrapolated from the rates it measured.

Two parts, both resumable (a measured rate is kept in ``OUT/rates.json`` and not measured again):

- **rates on the full-size world** (``OUT/rates/``): the preset's own world (``worlds/PRESET-SEED``,
  kept for a real run) generated, its step table priced from a sample of poses, a few A* paths, a
  few RGB-D samples, one cache chunk, training steps and predictions of every depth network of the
  study;
- **the study on a sliver** (:func:`smoke_preset`): the preset's camera, grid, moves, networks and
  DQN on a small world with a few samples, one training epoch, a few hundred DQN steps on full-size
  depth stacks, the report; it gives the DQN's rates (environment steps with learning, test steps,
  environment steps alone).

:func:`study_cost` multiplies each rate by the count the full study needs (``plan_experiment`` of
the preset): disk, memory, hours on this machine, and the hours a GPU could not remove (rendering,
A*, the environment: a lower bound on one GPU, whose network speed this machine cannot measure).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np

from cadence_bullet import folders
from cadence_bullet.config import Preset, apply_overrides
from cadence_bullet.experiment.plan import Plan, plan_experiment
from cadence_bullet.fsutil import atomic_write_bytes, atomic_write_json, atomic_write_npz
from cadence_bullet.outputs import owned_output

SMOKE_WORLD_M = 24.0
"""Side of the sliver's world, metres: at the paper's 1 m grid about 1,000 views to render and to
predict at every width of an alpha-256 network (the sliver's largest costs)."""

SMOKE_FAMILIES = ("ground_truth", "adaptive_I")
"""The sliver's policies: one without a depth network and one that sees every width of one."""


def smoke_preset(cfg: Preset) -> Preset:
    """``cfg``'s shapes (grid, camera, moves, networks, DQN) on a sliver of the work, named
    ``NAME-smoke`` (its own worlds and data folders)."""
    d = cfg.dqn
    return apply_overrides(cfg, {
        "name": f"{cfg.name}-smoke",
        "world": {"size_m": SMOKE_WORLD_M, "block_min_m": 8.0, "block_max_m": 12.0, "tile_m": SMOKE_WORLD_M,
                  "park_fraction": 0.0, "field_fraction": 0.0},
        "collect": {"n_samples": 48, "shard_size": 24},
        "paths": {"n_train": 60, "n_val": 4, "n_test": 6},
        "cache": {"workers": max(1, min(2, os.cpu_count() or 1))},
        "mde": {"epochs": 1, "patience": 1, "bn_calibration_images": 0},
        "nav": {"world_seeds": []},
        # learning from the first batch on: nearly every step pays for its share of gradient steps
        "dqn": {"total_timesteps": 300, "learning_starts": d.batch_size, "buffer_size": 1000,
                "exploration_steps": 200, "checkpoint_steps": 300},
        "curriculum": {"burn_in_episodes": 0, "level_up_episodes": 1, "level_up_success": 0.0},
        "validation": {"val_every_episodes": 10, "val_paths": 2},
        "warm_start": {"demo_paths": min(cfg.warm_start.demo_paths, 20),
                       "dagger_paths": min(cfg.warm_start.dagger_paths, 5)},
        "experiment": {"seeds": [0], "policies": list(SMOKE_FAMILIES), "cpus_per_trial": 1.0},
    })


def _timed(fn, *args, **kwargs) -> tuple[object, float]:
    started = time.perf_counter()
    result = fn(*args, **kwargs)
    return result, time.perf_counter() - started


def _network_rates(plan: Plan, batch: int = 4, seed: int = 0) -> dict:
    """Seconds per training image and per predicted view at each width, for every depth network
    the full study trains (a fresh network of its shape; after a warm-up step, the fastest of two
    training steps and of three predictions: other work on the machine only slows a step down)."""
    import torch

    from cadence_bullet.perception.network import SlimmableDepthNet
    from cadence_bullet.perception.predict import predict_views
    from cadence_bullet.perception.train import memory_format, train_step

    cam = plan.cfg.camera
    layout = memory_format(plan.cfg.mde.memory_format)
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (batch, cam.height_px, cam.width_px, 3), dtype=np.uint8)
    x = torch.from_numpy(rgb).permute(0, 3, 1, 2).float().contiguous(memory_format=layout)
    y = torch.from_numpy(rng.uniform(1.0, 100.0, (batch, 1, cam.height_px, cam.width_px)).astype(np.float32))
    torch.manual_seed(seed)
    out = {}
    for model in plan.models:
        m = model.mde
        net = SlimmableDepthNet.from_config(m).to(memory_format=layout)
        opt = torch.optim.AdamW(net.parameters(), 1e-4)
        kw = {"loss": model.mde.loss, "grad_weight": model.mde.grad_weight}
        train_step(net, opt, x, y, **kw)
        seconds = min(_timed(train_step, net, opt, x, y, **kw)[1] for _ in range(2))
        predict = {}
        for rho in model.mde.rhos:
            predict_views(net, rgb[:1], rho)
            predict[f"{rho:g}"] = min(_timed(predict_views, net, rgb, rho)[1] for _ in range(3)) / batch
        out[model.name] = {"train_s_per_image": seconds / batch, "predict_s_per_view": predict,
                           "parameters": sum(p.numel() for p in net.parameters())}
    return out


def measure_rates(cfg: Preset, out: Path, log=print) -> dict:
    """The full-size world's rates (see the module), kept in ``out/rates.json``."""
    from cadence_bullet.data.cache import build_cache, plan_chunks
    from cadence_bullet.data.collect import collect_rgbd
    from cadence_bullet.data.paths import PathSet, make_paths
    from cadence_bullet.world.build import generate_world
    from cadence_bullet.world.spec import load_grids

    record_file = out / "rates.json"
    rates = json.loads(record_file.read_text()) if record_file.is_file() else {}
    work = out / "rates"
    world, side = folders.world(cfg.name, cfg.seed), work / "world"

    def measure(key: str, fn) -> None:
        if key not in rates:
            rates[key] = fn()
            atomic_write_json(record_file, rates)
            log(f"rates: {key} measured")

    def world_rate() -> dict:
        # a world written before (a real run's) is read back, not timed: time it into the side folder
        _, seconds = _timed(generate_world, cfg.world, cfg.seed, cfg.name, side, force=True)
        generate_world(cfg.world, cfg.seed, cfg.name, world)
        occupied = load_grids(world)[2]["occupied"]
        n_views = sum(len(c) for c in plan_chunks(occupied, cfg.cache.chunk_cells)[0])
        return {"world_s": seconds, "step_table_s": _step_table_seconds(side, cfg), "n_views": n_views,
                "n_free_cells": int((~occupied).sum()), "world_bytes": _bytes(world)}

    def paths_rate() -> dict:
        # A* on the full-size grid; its step table from the occupancy grid (the live drone's table
        # for a whole paper world takes longer than the smoke may: it is priced by world_rate)
        from cadence_bullet.sim.free_steps import moves_key
        from cadence_bullet.world.motion import steps_from_free

        table = steps_from_free(~load_grids(side)[2]["occupied"])
        atomic_write_npz(side / "moves" / f"{moves_key(side, cfg.drone)}.npz", {"step_free": table})
        small = apply_overrides(cfg, {"paths": {"n_train": 12, "n_val": 4, "n_test": 4}})
        manifest, seconds = _timed(make_paths, side, work / "paths", small, cfg.seed)
        n = sum(s["count"] for s in manifest["splits"].values())
        test = PathSet.load(work / "paths" / "test.npz")
        return {"s_per_path": seconds / max(n, 1), "paths": n, "test_mean_length": float(test.length.mean())}

    def collect_rate() -> dict:
        n = 16
        small = apply_overrides(cfg, {"collect": {"n_samples": n, "shard_size": n}})
        _, seconds = _timed(collect_rgbd, world, work / "dataset", small, cfg.seed, progress=False)
        return {"s_per_sample": seconds / n, "bytes_per_sample": _bytes(work / "dataset") / n}

    def cache_rate() -> dict:
        small = apply_overrides(cfg, {"cache": {"chunk_cells": 4, "workers": 1}})
        occupied = load_grids(world)[2]["occupied"]
        chunks = plan_chunks(occupied, 4)[0]
        k = int(np.argmax([len(c) for c in chunks]))  # a full chunk: views in one street, many buildings around
        summary, seconds = _timed(build_cache, world, work / "cache", small, progress=False, only_chunks=[k])
        n = summary["n_views"]
        return {"s_per_view": seconds / n, "bytes_per_view": _bytes(work / "cache" / "chunks") / n, "views": n}

    measure("world", world_rate)
    measure("paths", paths_rate)
    measure("collect", collect_rate)
    measure("cache", cache_rate)
    measure("networks", lambda: _network_rates(plan_experiment(cfg)))
    return rates


def _step_table_seconds(world: Path, cfg: Preset, n_poses: int = 2048, seed: int = 0) -> float:
    """Seconds the live drone's step table of ``world`` takes, from its free steps at ``n_poses``
    random free views (the table's own batch) times every free view."""
    from cadence_bullet.sim._bullet import pybullet as p
    from cadence_bullet.sim.drone import KinematicDrone
    from cadence_bullet.sim.scene import load_world

    scene = load_world(world, render=False)
    try:
        free = np.argwhere(~scene.grids["occupied"])
        rng = np.random.default_rng(seed)
        pick = free[rng.choice(len(free), min(n_poses, len(free)), replace=False)]
        headings = rng.integers(0, 4, len(pick))
        drone = KinematicDrone(scene, cfg.drone)
        _, seconds = _timed(drone.free_steps, pick[:, 0], pick[:, 1], headings)
    finally:
        p.disconnect(scene.client)
    return seconds / len(pick) * len(free) * 4


def _bytes(folder: Path) -> int:
    return sum(f.stat().st_size for f in Path(folder).rglob("*") if f.is_file())


def nav_rates(record: dict, cfg: Preset) -> dict:
    """The DQN's rates from the sliver's runs: seconds per environment step with learning, per test
    step, and (measured here) per environment step alone, and the replay buffer's bytes per stored
    transition."""
    from cadence_bullet.nav.env import CadenceNavEnv
    from cadence_bullet.nav.run import read_run

    rl, test = [], []
    for t in record["trials"]:
        run = Path(t["run"])
        result = read_run(run)
        timing, s = result.timing, result.summary
        steps = json.loads((run / "state.json").read_text())["timesteps"]
        rl.append(timing["rl_s"] / max(steps, 1))
        test.append(timing["test_s"] / max(s["paths"] * s["mean_steps"], 1))
    world = Path(record["worlds"][0])
    env = CadenceNavEnv(folders.cache(world), folders.paths(world), cfg, mode="ground_truth", seed=0)
    env.reset(seed=0)
    env.action_space.seed(0)

    def fly(n: int) -> float:
        started = time.perf_counter()
        for _ in range(n):
            _, _, done, truncated, _ = env.step(env.action_space.sample())
            if done or truncated:
                env.reset()
        return (time.perf_counter() - started) / n

    fly(200)  # the cache's chunks are read on first use: not a step's cost
    env_s = fly(1000)
    obs = env.observation_space
    obs_bytes = sum(int(np.prod(s.shape)) * s.dtype.itemsize for s in obs.spaces.values()) \
        if hasattr(obs, "spaces") else int(np.prod(obs.shape)) * obs.dtype.itemsize
    return {"rl_s_per_step": max(rl), "test_s_per_step": max(test), "env_s_per_step": env_s,
            "transition_bytes": 2 * obs_bytes}


def study_cost(cfg: Preset, rates: dict, cores: int = 2) -> dict:
    """The full study of ``cfg`` (``plan_experiment(cfg)``) priced by ``rates``: disk (GB), the
    largest replay buffer (GB), hours on this machine (``cores`` cores: data and networks one at a
    time, trials ``cores`` at a time), and the hours of rendering, A* and environment steps that a
    GPU would not remove. Every figure is a rate measured at the preset's shapes times a count."""
    plan = plan_experiment(cfg)
    w, n_worlds = rates["world"], len(set(plan.world_seeds) | {cfg.seed})
    n_views = w["n_views"]  # every world of the preset has about the seed world's free views
    p, d, v = cfg.paths, rates["collect"], rates["cache"]
    stage_s = {
        "worlds": n_worlds * (w["world_s"] + w["step_table_s"]),
        "paths": len(plan.worlds) * (p.n_train + p.n_val + p.n_test) * rates["paths"]["s_per_path"],
        "collection": cfg.collect.n_samples * d["s_per_sample"],
        "caches": len(plan.worlds) * n_views * v["s_per_view"],
    }
    train_images = cfg.collect.n_samples * cfg.collect.train_fraction
    if cfg.mde.max_train_images:
        train_images = min(train_images, cfg.mde.max_train_images)
    nets = rates["networks"]
    stage_s["depth_training"] = sum(cfg.mde.epochs * train_images * nets[m.name]["train_s_per_image"]
                                    for m in plan.models)
    stage_s["depth_predictions"] = sum(len(plan.worlds) * n_views * sum(nets[m.name]["predict_s_per_view"].values())
                                       for m in plan.models)
    nav = rates["nav"]
    # at most: every test episode that fails runs to its limit (factor x its A* length)
    test_steps = len(plan.worlds) * p.n_test * math.ceil(cfg.nav.time_limit_factor_eval
                                                          * rates["paths"]["test_mean_length"])
    trials = len(plan.policies) * len(plan.seeds)
    per_trial = cfg.dqn.total_timesteps * nav["rl_s_per_step"] + test_steps * nav["test_s_per_step"]
    stage_s["trials"] = trials * per_trial
    pixels = cfg.camera.width_px * cfg.camera.height_px
    disk = {"dataset": cfg.collect.n_samples * d["bytes_per_sample"],
            "caches": len(plan.worlds) * n_views * v["bytes_per_view"],
            "predictions": len(plan.worlds) * n_views * 2 * pixels * sum(len(m.mde.rhos) for m in plan.models),
            "worlds": n_worlds * w["world_bytes"]}
    serial = sum(s for k, s in stage_s.items() if k != "trials")
    hours_here = (serial + stage_s["trials"] / min(cores, trials)) / 3600
    # what stays on the CPU with a GPU doing every network pass for free: rendering, A*, the env
    cpu_bound = (stage_s["worlds"] + stage_s["paths"] + stage_s["collection"] + stage_s["caches"]
                 + trials * (cfg.dqn.total_timesteps + test_steps) * nav["env_s_per_step"])
    return {"preset": cfg.name, "cores": cores, "counts": {
                "worlds": n_worlds, "views_per_world": n_views, "samples": cfg.collect.n_samples,
                "depth_networks": [m.name for m in plan.models], "train_images": train_images,
                "epochs": cfg.mde.epochs, "trials": trials, "steps_per_trial": cfg.dqn.total_timesteps,
                "test_steps_per_trial": test_steps},
            "hours": {k: round(s / 3600, 2) for k, s in stage_s.items()},
            "hours_on_this_machine": round(hours_here, 1),
            "hours_on_one_gpu_at_least": round(cpu_bound / 3600, 1),
            "disk_gb": {k: round(b / 1e9, 1) for k, b in disk.items()} | {"total": round(sum(disk.values()) / 1e9, 1)},
            "replay_buffer_gb": round(cfg.dqn.buffer_size * nav["transition_bytes"] / 1e9, 1)}


def cost_md(cost: dict) -> str:
    """The study's cost as a Markdown page (``OUT/cost.md``)."""
    c = cost["counts"]
    lines = [f"# The {cost['preset']} preset's whole study: cost extrapolated from the smoke run", "",
             f"{c['worlds']} world(s) of {c['views_per_world']:,} views each, {c['samples']:,} RGB-D samples, "
             f"depth networks {', '.join(c['depth_networks'])} ({c['epochs']} epochs over {c['train_images']:,.0f} "
             f"images), {c['trials']} trials of {c['steps_per_trial']:,} environment steps and at most "
             f"{c['test_steps_per_trial']:,} test steps. Each figure is a rate the smoke run measured at the "
             "preset's shapes on this machine times its count.", "",
             f"| stage | hours (one after another, {cost['cores']} cores) |", "|---|---:|"]
    lines += [f"| {k.replace('_', ' ')} | {h:,.2f} |" for k, h in cost["hours"].items()]
    d = cost["disk_gb"]
    lines += ["", f"- **On this machine** ({cost['cores']} cores; data and networks one at a time, trials "
              f"{cost['cores']} at a time): about **{cost['hours_on_this_machine']:,.0f} hours** "
              f"({cost['hours_on_this_machine'] / 24 / 365:.1f} years).",
              f"- **On one GPU** beside {cost['cores']} such cores: at least "
              f"**{cost['hours_on_one_gpu_at_least']:,.0f} hours**: rendering, A* and the environment's own "
              "steps stay on the CPU even if every network pass were free (a GPU's network speed is not "
              "measured here).",
              f"- **Disk**: {d['total']:,.1f} GB (caches {d['caches']:,.1f}, predictions {d['predictions']:,.1f}, "
              f"data set {d['dataset']:,.1f}, worlds {d['worlds']:,.1f}).",
              f"- **Memory**: each trial's replay buffer holds {cost['replay_buffer_gb']:,.1f} GB of observations.",
              f"- The smoke run itself: {cost['smoke_s'] / 60:.1f} minutes.", ""]
    return "\n".join(lines)


def run_smoke(cfg: Preset, out: str | Path | None = None, ray_address: str | None = None, use_ray: bool = True,
              log=print) -> dict:
    """Measure the full-size world's rates, run the study on :func:`smoke_preset` (``OUT`` is
    ``runs/experiment-NAME-smoke`` by default) and write ``OUT/cost.json`` and ``OUT/cost.md``;
    returns the study's record with ``cost`` added."""
    from cadence_bullet.experiment.run import run_experiment

    sliver = smoke_preset(cfg)
    out = Path(out) if out is not None else Path("runs") / f"experiment-{sliver.name}"
    with owned_output(out, "experiment"):
        out.mkdir(parents=True, exist_ok=True)
        started = time.perf_counter()
        rates = measure_rates(cfg, out, log)
        record = run_experiment(sliver, out, ray_address, use_ray, log)
        if "nav" not in rates:
            rates["nav"] = nav_rates(record, sliver)
            atomic_write_json(out / "rates.json", rates)
        cost = study_cost(cfg, rates) | {"smoke_s": round(time.perf_counter() - started, 1)}
        atomic_write_json(out / "cost.json", cost)
        atomic_write_bytes(out / "cost.md", cost_md(cost).encode())
    log(f"wrote {out / 'cost.md'}: about {cost['hours_on_this_machine']:,.0f} hours on this machine, "
        f"{cost['disk_gb']['total']:,.1f} GB")
    return record | {"cost": cost}
