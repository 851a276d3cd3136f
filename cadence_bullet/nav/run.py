"""Run folders that describe themselves.

A training run's ``config.json`` stores everything needed to rebuild its env and evaluate, resume
or report it without repeating a flag: the whole resolved preset, the algorithm, the mode and
widths, the seed, and its inputs (world, cache, path set, the depth network's predictions), each
with the checksum that names it. ``load_run`` reads it back; ``run_env`` rebuilds the env.
"""

from __future__ import annotations

import json
from pathlib import Path

from cadence_bullet.config import Preset, preset_from_dict
from cadence_bullet.errors import CadenceError, ConfigError, DatasetError

SCHEMA_VERSION = 2


def run_record(cfg: Preset, mode: str, static_rho: float, seed: int, env) -> dict:
    """The description of a run whose training env is ``env`` (a CadenceNavEnv on the cache)."""
    b = env.backend
    from cadence_bullet.nav.algorithms import model_class

    return {"schema_version": SCHEMA_VERSION, "algorithm": cfg.dqn.algorithm,
            "model_class": model_class(cfg).__name__, "mode": mode, "static_rho": static_rho,
            "seed": seed, "preset": cfg.to_dict(),
            "cache": str(Path(b.cache.folder).resolve()), "paths": str(Path(env.paths_dir).resolve()),
            "inputs": {"world": {"dir": str(b.world_dir.resolve()), "world_json_sha256": b.world_sha256},
                       "moves": b.moves_key, "paths_request": env.paths_request,
                       "predictions": None if b.ground_truth else b.model_sha}}


def load_run(run_dir: str | Path, fallback: Preset | None = None) -> tuple[Preset, dict]:
    """(the run's preset, its config.json).

    A run written before runs stored their preset (schema 1) needs ``fallback``, the preset it was
    trained with; its model class is DQfD (every run of schema 1 trained one).

    Raises:
        DatasetError: not a run folder, or a schema-1 run without ``fallback``.
    """
    path = Path(run_dir) / "config.json"
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing (not a training run folder)") from None
    except ValueError as e:
        raise DatasetError(f"{path}: not valid JSON ({e})") from None
    record.setdefault("model_class", "DQfD")
    if "preset" in record:
        try:
            return preset_from_dict(record["preset"]), record
        except ConfigError as e:
            raise DatasetError(f"{path}: preset: {e}") from None
    if fallback is None:
        raise DatasetError(f"{path}: written before run folders stored their preset; give --preset")
    return fallback, record


def run_env(record: dict, cfg: Preset, backend: str = "cache", seed: int = 0):
    """The env a run was trained and tested in: same cache, paths, mode, widths and predictions."""
    from cadence_bullet.nav.env import CadenceNavEnv

    model = (record.get("inputs") or {}).get("predictions")
    return CadenceNavEnv(record["cache"], record["paths"], cfg, mode=record["mode"], static_rho=record["static_rho"],
                         seed=seed, model=model, backend=backend)


CHECKPOINTS = {"best": "best_model.zip", "warm_start": "pretrained.zip", "last": "checkpoint.zip"}
"""The saved models of a run folder: the best on validation, the warm start before RL, the last."""


def evaluate_run(run_dir: str | Path, split: str = "test", backend: str = "cache", n_paths: int | None = None,
                 fallback: Preset | None = None, checkpoint: str = "best") -> dict:
    """Evaluate a run's ``checkpoint`` (one of CHECKPOINTS; the best model, or the last checkpoint
    where there is none) on ``split`` in the run's own env; writes ``eval_SPLIT.json``
    (``eval_SPLIT_live.json``; ``eval_SPLIT_CHECKPOINT.json`` for another checkpoint) and returns
    the summary. Flown live, the same paths are also flown on the cache: ``same_actions_as_cache``
    is the share of paths whose action sequence is identical (a policy should not tell the two
    apart)."""
    import numpy as np

    from cadence_bullet.fsutil import atomic_write_json
    from cadence_bullet.nav.algorithms import load_model
    from cadence_bullet.nav.evaluate import evaluate_policy

    run = Path(run_dir)
    cfg, record = load_run(run, fallback)
    env = run_env(record, cfg, backend=backend)
    name = CHECKPOINTS[checkpoint]
    if checkpoint == "best" and not (run / name).is_file():
        name = CHECKPOINTS["last"]
    if not (run / name).is_file():
        raise CadenceError(f"{run}: no {name} (the {checkpoint} model) in this run folder")
    model = load_model(run / name, record["model_class"])
    summary, records = evaluate_policy(model, env, split, n_paths)
    summary["backend"] = backend
    if backend == "live":
        _, on_cache = evaluate_policy(model, run_env(record, cfg), split, n_paths)
        same = [a["actions"] == b["actions"] for a, b in zip(records, on_cache, strict=True)]
        summary["same_actions_as_cache"] = float(np.mean(same))
        summary["success_rate_on_cache"] = float(np.mean([r["success"] for r in on_cache]))
        env.backend.close()
    suffix = ("" if backend == "cache" else f"_{backend}") + ("" if checkpoint == "best" else f"_{checkpoint}")
    atomic_write_json(run / f"eval_{split}{suffix}.json", {"summary": summary, "paths": records})
    return summary
