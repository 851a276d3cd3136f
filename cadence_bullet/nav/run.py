"""Run folders that describe themselves.

A training run's ``config.json`` stores everything needed to rebuild its env and evaluate, resume
or report it without repeating a flag: the whole resolved preset, the algorithm, the mode and
widths, the seed, and its inputs (world, cache, path set, the depth network's predictions), each
with the checksum that names it. ``load_run`` reads it back; ``run_env`` rebuilds the env;
``read_run`` reads a finished run's results (test.json, validation.json, timing.json), for every
reader of them.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from cadence_bullet.config import Preset, preset_from_dict
from cadence_bullet.data.shards import read_manifest
from cadence_bullet.errors import CadenceError, ConfigError, DatasetError
from cadence_bullet.fsutil import read_json
from cadence_bullet.outputs import owns_output

SCHEMA_VERSION = 2


@dataclass(frozen=True)
class RunResult:
    """A finished training run's folder, read.

    ``config``: its config.json (:func:`run_record`); ``summary``: its test evaluation's summary
    (success rate, energy in mJ, steps, per level and per world); ``paths``: one record per test
    path (world, path, success, steps, energy); ``validation``: one record per validation
    ([] before the first); ``timing``: seconds per phase and peak memory ({} where a run predates it).
    """

    folder: Path
    config: dict
    summary: dict
    paths: list[dict]
    validation: list[dict]
    timing: dict


def read_run(run_dir: str | Path) -> RunResult:
    """The results of the finished run in ``run_dir``.

    Raises:
        DatasetError: config.json or test.json missing (not a run, or not finished) or malformed.
    """
    folder = Path(run_dir)
    config = read_json(folder / "config.json", "not a training run folder")
    test = read_json(folder / "test.json", "train the policy to the end first")
    validation = read_json(folder / "validation.json", "") if (folder / "validation.json").is_file() else []
    timing = read_json(folder / "timing.json", "") if (folder / "timing.json").is_file() else {}
    return RunResult(folder, config, test["summary"], test["paths"], validation, timing)


def run_record(cfg: Preset, mode: str, static_rho: float, seed: int, env) -> dict:
    """The description of a run whose training env is ``env`` (a CadenceNavEnv on the cache).

    One world: ``cache`` and ``paths`` are folders and ``inputs`` names the world, its motion and
    its path request. Several: ``cache`` and ``paths`` are lists in the env's world order, and
    ``inputs`` has ``worlds``, one such entry per world. ``code``: the commit of the code that
    started (or last resumed) it (:func:`cadence_bullet.provenance.git_commit`)."""
    from cadence_bullet.nav.algorithms import model_class
    from cadence_bullet.provenance import git_commit

    def inputs(w) -> dict:
        b = w.backend
        return {"world": {"dir": str(b.world_dir.resolve()), "world_json_sha256": b.world_sha256},
                "moves": b.moves_key, "paths_request": w.paths_request}

    record = {"schema_version": SCHEMA_VERSION, "algorithm": cfg.dqn.algorithm,
              "model_class": model_class(cfg).__name__, "mode": mode, "static_rho": static_rho,
              "seed": seed, "preset": cfg.to_dict(), "observation": observation_spec(env.observation_space),
              "code": git_commit()}
    caches = [str(Path(w.backend.cache.folder).resolve()) for w in env.worlds]
    paths = [str(w.paths_dir.resolve()) for w in env.worlds]
    b = env.worlds[0].backend
    predictions = None if b.ground_truth else b.model_sha
    if len(env.worlds) == 1:
        return {**record, "cache": caches[0], "paths": paths[0],
                "inputs": {**inputs(env.worlds[0]), "predictions": predictions}}
    return {**record, "cache": caches, "paths": paths,
            "inputs": {"worlds": [inputs(w) for w in env.worlds], "predictions": predictions}}


def observation_spec(space) -> dict[str, list]:
    """{part: [shape, dtype]} of a Dict observation space (what a trained policy reads)."""
    return {k: [list(v.shape), str(v.dtype)] for k, v in space.spaces.items()}


def check_resumable(out: Path, record: dict) -> None:
    """Refuse to resume the run in ``out`` with an observation other than the one it was trained
    with (``record``: the new run's :func:`run_record`); a folder without a run passes.

    Raises:
        ConfigError: the observations differ (the message names the parts).
    """
    try:
        old = json.loads((Path(out) / "config.json").read_text()).get("observation")
    except (OSError, ValueError):
        return
    new = record["observation"]
    if old is not None and old != new:
        parts = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        def shown(spec) -> str:
            return "absent" if spec is None else f"{'x'.join(map(str, spec[0]))} {spec[1]}"

        said = ", ".join(f"{k} {shown(old.get(k))} -> {shown(new.get(k))}" for k in parts)
        raise ConfigError(f"{out}: trained with another observation ({said}); resume it with its own config "
                          f"(the preset in its config.json) or train into a new --out")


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


def run_env(record: dict, cfg: Preset, backend: str = "cache", seed: int = 0, world: str | Path | None = None,
            paths: str | Path | None = None, depth_rho: float | None = None, predictions: str | None = None):
    """The env a run was trained and tested in: same caches, paths, mode, widths and predictions;
    with ``world`` (a world folder; ``paths`` its path set, default WORLD/paths) the same policy
    inputs on that world instead (its cache at caches/WORLD). With ``depth_rho`` a run that flies
    one width (ground truth or static) sees the depth network's estimate at that width instead, its
    map built from it (``predictions``: the network's 16-hex name; None: the run's own, else the
    cache's latest).

    Raises:
        ConfigError: ``depth_rho`` for an adaptive run (it chooses its own widths).
    """
    from cadence_bullet import folders
    from cadence_bullet.nav.env import CadenceNavEnv

    model = predictions or (record.get("inputs") or {}).get("predictions")
    mode, static_rho = record["mode"], record["static_rho"]
    if depth_rho is not None:
        if mode == "adaptive":
            raise ConfigError("--depth-rho is for a run of one width (ground_truth or static): an adaptive "
                              "policy chooses its own")
        mode, static_rho = "static", float(depth_rho)
    caches, path_sets = record["cache"], record["paths"]
    if world is not None:
        caches, path_sets = check_world_inputs([world], mode == "ground_truth", model,
                                               [paths or folders.paths(world)])
    return CadenceNavEnv(caches, path_sets, cfg, mode=mode, static_rho=static_rho,
                         seed=seed, model=model, backend=backend)


def check_world_inputs(worlds: list[str | Path], ground_truth: bool, predictions: str | None = None,
                       paths: list[str | Path] | None = None) -> tuple[list[Path], list[Path]]:
    """The caches and path sets of ``worlds`` (caches/WORLD, ``paths`` or WORLD/paths), after
    checking that every one is there: the worlds of one preset, each with
    its cache, its path set and (outside ground-truth mode) the predictions the policy sees.

    Raises:
        ConfigError / DatasetError: one line naming the first missing stage and the command that
        makes it.
    """
    from cadence_bullet import folders

    worlds = [Path(w) for w in worlds]
    paths = [Path(p) for p in paths] if paths is not None else [folders.paths(w) for w in worlds]
    presets = {}
    for w in worlds:
        spec = w / "world.json"
        try:
            presets[w] = json.loads(spec.read_text())["preset"]
        except FileNotFoundError:
            raise DatasetError(f"{w}: no world.json (make it with: cadence world generate --preset PRESET "
                               f"--seed SEED --out {w})") from None
        except (ValueError, KeyError, TypeError) as e:
            raise DatasetError(f"{spec}: malformed ({type(e).__name__}: {e})") from None
    if len(set(presets.values())) > 1:
        listed = ", ".join(f"{w} ({p})" for w, p in presets.items())
        raise ConfigError(f"worlds of several presets ({listed}): the worlds of one policy share one preset")
    caches = []
    for w, p in zip(worlds, paths, strict=True):
        cache = folders.cache(w)
        if not (cache / "manifest.json").is_file():
            raise DatasetError(f"{cache}: missing (the cache of {w}; make it with: cadence cache --world {w} "
                               f"--out {cache})")
        if not (p / "manifest.json").is_file():
            raise DatasetError(f"{p}: missing (the path set of {w}; make it with: cadence paths --world {w} "
                               f"--out {p})")
        if not ground_truth:
            manifest = read_manifest(cache, "cadence cache")
            sha = predictions or manifest.get("latest_predictions")
            if sha not in manifest.get("predictions", {}):
                raise DatasetError(f"{cache}: no depth-network predictions {sha or ''} (make them with: "
                                   f"cadence mde predict --cache {cache} --model MODEL)")
        caches.append(cache)
    return caches, paths


@owns_output("run", arg="run_dir")
def evaluate_run(run_dir: str | Path, split: str = "test", backend: str = "cache", n_paths: int | None = None,
                 fallback: Preset | None = None, checkpoint: str = "best", world: str | Path | None = None,
                 paths: str | Path | None = None, agreement: bool = False, depth_rho: float | None = None,
                 predictions: str | None = None, map_occupancy: str | None = None) -> dict:
    """Evaluate a run's ``checkpoint`` (one of CHECKPOINTS; the best model, or the last checkpoint
    where there is none) on ``split`` in the run's own env, or on ``world`` (a world of the same
    preset, ``paths`` its path set: a world the policy never saw); writes ``eval_SPLIT.json``
    (``eval_SPLIT_live.json``; ``eval_SPLIT_CHECKPOINT.json`` for another checkpoint;
    ``eval_SPLIT_on_WORLD[_PATHS].json`` on another world) and returns the summary. Flown live,
    the same paths are also flown on the cache: ``same_actions_as_cache`` is the share of paths
    whose action sequence is identical (a policy should not tell the two apart). With
    ``agreement`` ("planner" or "seen_map", the expert; None: not measured) the summary adds
    ``expert_agreement``: the share of the states along that expert's flights of the split where
    the policy's greedy motion is one of its optimal ones (``nav.warm_start.expert_agreement``;
    ``seen_map_agreement`` for the seen-map expert). With ``depth_rho`` a ground-truth or static run
    flies on the network's depth at that width (:func:`run_env`; ``_rho-R`` in the file name); with
    ``map_occupancy`` its map combines frames by that rule instead of its own (``_map-RULE``)."""
    import numpy as np

    from cadence_bullet.fsutil import atomic_write_json
    from cadence_bullet.nav.algorithms import load_policy
    from cadence_bullet.nav.checkpoints import CHECKPOINTS, checkpoint_record, model_file
    from cadence_bullet.nav.evaluate import evaluate_policy

    run = Path(run_dir)
    cfg, record = load_run(run, fallback)
    if map_occupancy is not None:
        if not cfg.nav.map_in_obs:
            raise ConfigError(f"{run}: its policy has no map, so no map occupancy rule to change")
        cfg = dataclasses.replace(cfg, nav=dataclasses.replace(cfg.nav, map_occupancy=map_occupancy))
    if world is not None and backend != "cache":
        raise ConfigError("evaluating on another world uses the cache backend")
    env = run_env(record, cfg, backend=backend, world=world, paths=paths, depth_rho=depth_rho, predictions=predictions)
    scored = checkpoint
    if checkpoint == "best" and not (run / CHECKPOINTS["best"]).is_file():
        scored = "last"  # validation never saved one: said in the file, under "scored"
    if scored != "last" and not (run / CHECKPOINTS[scored]).is_file():
        raise CadenceError(f"{run}: no {CHECKPOINTS[scored]} (the {checkpoint} model) in this run folder")
    path = model_file(run, scored)
    model = load_policy(path, record["model_class"])
    summary, records = evaluate_policy(model, env, split, n_paths)
    summary["backend"] = backend
    summary["scored"] = checkpoint_record(run, scored, path)
    if agreement:
        from cadence_bullet.nav.warm_start import expert_agreement

        key = "expert_agreement" if agreement == "planner" else f"{agreement}_agreement"
        summary[key] = expert_agreement(model, env, split, expert=agreement)
    if backend == "live":
        _, on_cache = evaluate_policy(model, run_env(record, cfg, depth_rho=depth_rho, predictions=predictions),
                                      split, n_paths)
        same = [a["actions"] == b["actions"] for a, b in zip(records, on_cache, strict=True)]
        summary["same_actions_as_cache"] = float(np.mean(same))
        summary["success_rate_on_cache"] = float(np.mean([r["success"] for r in on_cache]))
        env.backend.close()
    suffix = ("" if backend == "cache" else f"_{backend}") + ("" if checkpoint == "best" else f"_{checkpoint}")
    if world is not None:
        suffix += f"_on_{Path(world).name}" + ("" if paths is None or Path(paths).name == "paths"
                                               else f"_{Path(paths).name}")
        summary["world"] = str(world)
    if depth_rho is not None:
        suffix += f"_rho-{depth_rho:g}"
        summary["depth_rho"], summary["predictions"] = float(depth_rho), env.worlds[0].backend.model_sha
    if map_occupancy is not None:
        suffix += f"_map-{map_occupancy}"
        summary["map_occupancy"] = map_occupancy
    atomic_write_json(run / f"eval_{split}{suffix}.json", {"summary": summary, "paths": records})
    return summary
