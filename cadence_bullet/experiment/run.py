"""Run or continue the paper's whole study for a preset (:func:`run_experiment`).

Stages, each skipping what is already done: the worlds, the RGB-D data set, the caches and path
sets (as Ray tasks on a cluster); the depth networks (trained, evaluated, predicted into every
cache; the slimmable configuration I last, so it stays the caches' latest predictions); one
trial per (policy, seed), on Ray Tune or one after another in this process; the report.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
from pathlib import Path

from cadence_bullet import folders
from cadence_bullet.config import Preset, preset_from_dict
from cadence_bullet.errors import CadenceError, DatasetError
from cadence_bullet.experiment.plan import Plan, plan_experiment
from cadence_bullet.fsutil import atomic_write_json
from cadence_bullet.outputs import owned_output


def _data_stages(plan: Plan, log) -> None:
    from cadence_bullet.data.cache import build_cache
    from cadence_bullet.data.collect import collect_rgbd
    from cadence_bullet.data.paths import make_paths
    from cadence_bullet.world.build import generate_world

    cfg = plan.cfg
    for seed in dict.fromkeys(plan.world_seeds + (cfg.seed,)):
        world = folders.world(cfg.name, seed)
        generate_world(cfg.world, seed, cfg.name, world)
        if seed in plan.world_seeds:
            build_cache(world, folders.cache(world), cfg, progress=False)
            make_paths(world, folders.paths(world), cfg, cfg.seed)
    collect_rgbd(plan.dataset_world, plan.dataset, cfg, cfg.seed, progress=False)
    log(f"data: worlds {', '.join(w.name for w in plan.worlds)}, their caches and paths; data set {plan.dataset}")


def _depth_networks(plan: Plan, log) -> dict[str, str]:
    """Train, evaluate and predict every depth network; returns name -> its predictions' name."""
    import torch

    from cadence_bullet.perception.model_folder import model_checksum
    from cadence_bullet.perception.predict import predict_into_cache
    from cadence_bullet.perception.train import evaluate_model, train_mde

    torch.set_num_threads(max(1, os.cpu_count() or 1))
    names = {}
    for model in plan.models:
        started = time.perf_counter()
        train_mde(plan.dataset, model.folder, model.mde, plan.cfg.seed, progress=False,
                  log=lambda m, n=model.name: log(f"{n}: {m}"))  # returns at once where it is trained
        if not (model.folder / "metrics.json").is_file():
            evaluate_model(model.folder)
        names[model.name] = model_checksum(model.folder)
        log(f"depth network {model.name}: ready ({time.perf_counter() - started:.0f} s)")
    for model in reversed(plan.models):  # slim-I last: the caches' latest predictions stay the default network's
        for world in plan.worlds:
            predict_into_cache(folders.cache(world), model.folder, progress=False)
    return names


def trial_spec(plan: Plan, policy, seed: int, predictions: dict[str, str]) -> dict:
    """Everything one trial needs, as JSON (a Ray Tune trial's config): absolute folders, the
    policy's whole preset, the predictions' name."""
    return {"policy": policy.name, "family": policy.family, "seed": seed, "cwd": str(Path.cwd()),
            "run_dir": str(plan.run_dir(policy, seed).resolve()), "worlds": [str(w.resolve()) for w in plan.worlds],
            "mode": policy.mode, "static_rho": policy.static_rho,
            "predictions": predictions[policy.model] if policy.model else None,
            "preset": policy.preset(plan.cfg).to_dict(), "threads": max(1, int(plan.cfg.experiment.cpus_per_trial))}


def run_trial(spec: dict) -> dict:
    """Train (or resume, or only read back) one (policy, seed) run; returns its test summary's
    success and energy. A finished run is not trained again; its replay buffer is deleted (only a
    resume needs it, and 33 quick runs would keep 46 GB)."""
    import torch

    from cadence_bullet.nav.checkpoints import drop_replay_buffer
    from cadence_bullet.nav.run import check_world_inputs, read_run
    from cadence_bullet.nav.train import run_finished, train_policy

    os.chdir(spec["cwd"])
    torch.set_num_threads(spec["threads"])
    cfg, run = preset_from_dict(spec["preset"]), Path(spec["run_dir"])
    started = time.perf_counter()
    if not run_finished(run, cfg):
        caches, paths = check_world_inputs(spec["worlds"], spec["mode"] == "ground_truth", spec["predictions"])
        one = len(caches) == 1
        train_policy(caches[0] if one else caches, paths[0] if one else paths, run, cfg, spec["mode"],
                     static_rho=spec["static_rho"], seed=spec["seed"], predictions=spec["predictions"])
    drop_replay_buffer(run)
    s = read_run(run).summary
    return {"success_rate": s["success_rate"], "mean_energy_mJ": s["mean_energy_mJ"],
            "seconds": round(time.perf_counter() - started, 1)}


def run_experiment(cfg: Preset, out: str | Path | None = None, ray_address: str | None = None,
                   use_ray: bool = True, log=print) -> dict:
    """Run every stage of ``plan_experiment(cfg, out)`` that is not done yet and write the report.

    ``use_ray``: the trials run on Ray Tune (a local instance, or the cluster at ``ray_address``,
    where the data stages' jobs also run as Ray tasks); False: one after another in this process.
    Returns ``experiment.json``'s content: the plan, each trial's outcome, the stages' seconds.

    Raises:
        CadenceError: Ray cannot start (the line says to use --no-ray), or a trial failed (every
        failed trial named, with its error's last line).
    """
    plan = plan_experiment(cfg, out)
    ray = None
    with contextlib.ExitStack() as stack:
        stack.enter_context(owned_output(plan.out, "experiment"))
        plan.out.mkdir(parents=True, exist_ok=True)
        if use_ray:
            from cadence_bullet.experiment.cluster import import_ray, start_ray

            started_here = not import_ray().is_initialized()
            ray = start_ray(ray_address)
            if started_here:  # a local instance ends with the study; a cluster only loses this driver
                stack.callback(ray.shutdown)
        return _run(plan, ray, ray_address, log)


def _depth_figures(plan: Plan, depth: dict[str, dict]) -> None:
    """The paper's depth figures from the study's own networks: R2 curves and depth examples."""
    from cadence_bullet.data.dataset import RGBDDataset
    from cadence_bullet.fsutil import atomic_write_bytes
    from cadence_bullet.perception.experiments import depth_examples_png, r2_curves_png

    results = {m.name: {"alpha": m.mde.alpha, "rhos": list(m.mde.rhos), "test": depth[m.name]["test"],
                        "priced_size": depth[m.name]["priced_size"]} for m in plan.models}
    report = plan.out / "report"
    atomic_write_bytes(report / "depth_r2_curves.png", r2_curves_png(results))
    atomic_write_bytes(report / "depth_examples.png",
                       depth_examples_png(plan.out / "models", results, RGBDDataset(plan.dataset, "test")))


def _energy_tables(cfg: Preset) -> list[tuple[str, str]]:
    """Table I under the shipped Jetson profile, the study's profile, and the local one where one
    was measured (runs/energy/local-cpu.json, as make demo writes it), each headed by the file it
    came from and that file's sha256 (the local one is whatever lies in the working directory)."""
    from cadence_bullet.energy.profile import load_profile
    from cadence_bullet.fsutil import sha256_file

    names = dict.fromkeys(["jetson-orin-nano", cfg.energy.profile])
    if Path("runs/energy/local-cpu.json").is_file():
        names["runs/energy/local-cpu.json"] = None
    tables = []
    for name in names:
        profile = load_profile(name)
        tables.append((f"Energy profile: {name} (file sha256 {sha256_file(Path(profile.path))[:16]})",
                       profile.table_md()))
    return tables


def _setup(plan: Plan) -> str:
    """The study's set-up in words, for the page."""
    c = plan.cfg
    return (f"Preset {c.name}: {c.world.size_m:g} m worlds {', '.join(w.name for w in plan.worlds)} on a "
            f"{c.world.grid_res_m:g} m grid, camera {c.camera.width_px}x{c.camera.height_px}, moves "
            f"{', '.join(f'{m:g}' for m in c.drone.move_magnitudes_m)} m. Depth networks trained on "
            f"{plan.dataset} ({c.mde.epochs} epochs, loss {c.mde.loss}): " + ", ".join(m.name for m in plan.models)
            + f". Policies ({', '.join(p.name for p in plan.policies)}), each trained with seeds "
            f"{', '.join(map(str, plan.seeds))} for {c.dqn.total_timesteps:,} environment steps after the "
            f"warm start, tested on every world's hold-out test paths; energy priced by the {c.energy.profile} "
            "profile. Percentages compare the means over seeds.")


def _run(plan: Plan, ray, ray_address: str | None, log) -> dict:
    from cadence_bullet.analysis.claims import paper_claims, study_page
    from cadence_bullet.analysis.replay import report_flights
    from cadence_bullet.analysis.report import nav_report
    from cadence_bullet.analysis.results import write_depth
    from cadence_bullet.nav.baselines import BASELINES
    from cadence_bullet.perception.model_folder import model_spec

    cfg, seconds = plan.cfg, {}
    started = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if ray is not None and ray_address is not None:
            from cadence_bullet.data.shards import job_executor
            from cadence_bullet.experiment.cluster import ray_job_executor

            stack.enter_context(job_executor(ray_job_executor()))
        _data_stages(plan, log)
    seconds["data"] = round(time.perf_counter() - started, 1)
    started = time.perf_counter()
    predictions = _depth_networks(plan, log)
    seconds["depth_networks"] = round(time.perf_counter() - started, 1)

    specs = [trial_spec(plan, p, s, predictions) for p, s in plan.trials()]
    from cadence_bullet.nav.train import run_finished

    todo = [s for s in specs if not run_finished(s["run_dir"], preset_from_dict(s["preset"]))]
    log(f"trials: {len(specs)} ({len(plan.policies)} policies x {len(plan.seeds)} seeds), "
        f"{len(specs) - len(todo)} finished before")
    started = time.perf_counter()
    if ray is not None:
        from cadence_bullet.experiment.cluster import run_on_tune

        name = "trials-" + hashlib.sha256(json.dumps(specs, sort_keys=True).encode()).hexdigest()[:12]
        outcomes = run_on_tune(run_trial, specs, plan.out / "tune", name, cfg.experiment.cpus_per_trial, log)
    else:
        outcomes = []
        for spec in specs:
            try:
                outcomes.append((spec, run_trial(spec), None))
            except CadenceError as e:
                outcomes.append((spec, None, str(e)))
    seconds["trials"] = round(time.perf_counter() - started, 1)
    record = {"preset": cfg.name, "seeds": list(plan.seeds), "out": str(plan.out.resolve()),
              "worlds": [str(w) for w in plan.worlds], "dataset": str(plan.dataset),
              "models": {m.name: {"folder": str(m.folder), "predictions": predictions[m.name]} for m in plan.models},
              "trials": [{"policy": s.get("policy"), "seed": s.get("seed"), "run": s.get("run_dir"),
                          "result": r, "error": e} for s, r, e in outcomes],
              "seconds": seconds, "ray": None if ray is None else (ray_address or "local")}
    atomic_write_json(plan.out / "experiment.json", record)
    failed = [t for t in record["trials"] if t["error"] is not None or t["result"] is None]
    if failed:
        raise CadenceError(f"{len(failed)} of {len(specs)} trials failed: " + "; ".join(
            f"{t['policy']} seed {t['seed']}: {t['error']}" for t in failed) + f" (see {plan.out / 'experiment.json'})")
    started = time.perf_counter()
    runs = [s["run_dir"] for s in specs]
    if not all(Path(r, "test.json").is_file() for r in runs):
        raise DatasetError(f"{plan.out}: some trials left no test.json")
    report = nav_report(runs, plan.out / "report", baselines=BASELINES,
                        baseline_paths=cfg.experiment.baseline_paths or None)
    depth = {m.name: {**json.loads((m.folder / "metrics.json").read_text()), "alpha": m.mde.alpha,
                      "priced_size": {f"{r:g}": model_spec(m.folder).priced_size(r) for r in m.mde.rhos}}
             for m in plan.models}
    write_depth(plan.out / "report" / "results", depth)
    claims = paper_claims(report["headline"], report["path_union"], depth, cfg.energy.profile)
    record["claims"] = claims
    if plan.models:
        _depth_figures(plan, depth)
    first_seed = [s["run_dir"] for s in specs if s["seed"] == plan.seeds[0]]
    flights = report_flights(first_seed, plan.out / "report")
    study_page(plan.out / "report", f"CADENCE on cadence-bullet: the {cfg.name} preset", _setup(plan), claims, depth,
               _energy_tables(cfg), flights)
    seconds["report"] = round(time.perf_counter() - started, 1)
    atomic_write_json(plan.out / "experiment.json", record)
    return record
