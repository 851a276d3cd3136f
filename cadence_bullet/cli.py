"""The ``cadence`` command: one subcommand per stage.

    cadence world generate --preset quick --seed 7 --out worlds/quick-7
    cadence world validate worlds/quick-7
    cadence collect --world worlds/quick-7 --n 20000 --out datasets/quick-7
    cadence cache --world worlds/quick-7 --out caches/quick-7
    cadence paths --world worlds/quick-7 --out worlds/quick-7/paths

Bad input (an unknown preset, a malformed world.json, a missing stage output) prints one line
``error: ...`` on stderr and exits with code 2.
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
from pathlib import Path
from typing import get_args

from cadence_bullet import folders
from cadence_bullet.config import BACKENDS, EXPERTS, MODES, SPLITS, MapOccupancy, SplitMode
from cadence_bullet.errors import CadenceError


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="quick", help="tiny, quick (default) or paper")
    p.add_argument("--config", type=Path, default=None, help="YAML file of overrides, nested by section")
    p.add_argument("--seed", type=_seed, default=None, help="seed (default: the preset's)")


def _add_run_preset_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default=None, help="only for runs that predate stored presets: the one they used")
    p.add_argument("--config", type=Path, default=None, help="YAML overrides of --preset")


# Every flag that sets a config field, per subcommand: flag dest -> dotted config key. A flag left
# out (None) keeps the preset's (or the --config file's) value.
FLAG_KEYS: dict[str, dict[str, str]] = {
    "collect": {"n": "collect.n_samples", "workers": "collect.workers", "split_mode": "collect.split_mode"},
    "cache": {"workers": "cache.workers"},
    "mde train": {"alpha": "mde.alpha", "rhos": "mde.rhos", "epochs": "mde.epochs"},
    "mde experiments": {"alpha": "mde.alpha", "rhos": "mde.rhos", "epochs": "mde.epochs"},
    "train": {"rhos": "nav.rhos", "timesteps": "dqn.total_timesteps", "world_seeds": "nav.world_seeds"},
    "experiment": {"seeds": "experiment.seeds", "timesteps": "dqn.total_timesteps", "policies": "experiment.policies",
                   "cpus_per_trial": "experiment.cpus_per_trial"},
}
# keys that follow from another flag's value
DERIVED_KEYS = {"nav.rhos": lambda rhos: {"nav.initial_rho": max(rhos)}}  # start at the largest width


def flag_overrides(stage: str, args: argparse.Namespace) -> dict:
    """The nested config overrides that ``stage``'s flags in ``args`` ask for."""
    flat: dict[str, object] = {}
    for dest, key in FLAG_KEYS.get(stage, {}).items():
        value = getattr(args, dest, None)
        if value is not None:
            flat[key] = list(value) if isinstance(value, (list, tuple)) else value
            flat.update(DERIVED_KEYS.get(key, lambda v: {})(value))
    nested: dict = {}
    for key, value in flat.items():
        section, field = key.split(".")
        nested.setdefault(section, {})[field] = value
    return nested


def _config(args: argparse.Namespace):
    """(the preset, its --config file and the stage's flags applied; the seed: --seed or the preset's)."""
    from cadence_bullet.config import load_config

    cfg = load_config(args.preset, args.config, flag_overrides(getattr(args, "stage_key", ""), args))
    return cfg, (cfg.seed if args.seed is None else args.seed)


def cmd_world_generate(args: argparse.Namespace) -> int:
    from cadence_bullet.world.build import generate_world

    cfg, seed = _config(args)
    out = args.out or folders.world(cfg.name, seed)
    status = generate_world(cfg.world, seed, cfg.name, out, force=args.force)
    if status == "exists":
        print(f"{out}: valid world with seed {seed} already there; nothing to do")
    else:
        print(f"{out}: wrote world.json, meshes/, textures/, occupancy.npz, map.png")
    return cmd_world_validate(argparse.Namespace(world=out, quiet=True)) if not args.quiet else 0


def cmd_world_validate(args: argparse.Namespace) -> int:
    from cadence_bullet.world.spec import validate_world_dir

    data, cfg = validate_world_dir(args.world, check_hashes=True)
    kinds = collections.Counter(o["kind"] for o in data["objects"])
    b = data["bounds"]
    occ = data["occupancy"]
    tris = sum(m["triangles"] for m in data["render_meshes"])
    print(f"{args.world}: valid (schema {data['schema_version']}, preset {data['preset']}, seed {data['seed']})")
    print(f"  bounds x [{b['x_min']:g}, {b['x_max']:g}) y [{b['y_min']:g}, {b['y_max']:g}) m, "
          f"flight altitude {data['flight_alt_m']:g} m")
    print(f"  grid {occ['cells']} x {occ['cells']} cells of {data['grid_res_m']:g} m, "
          f"{occ['free_cells']} free ({100 * occ['free_cells'] / occ['cells'] ** 2:.1f}%)")
    print(f"  {len(data['objects'])} objects: " + ", ".join(f"{k} {n}" for k, n in sorted(kinds.items())))
    print(f"  {len(data['render_meshes'])} render meshes, {tris} triangles, {len(data['textures'])} textures")
    return 0


def cmd_collect(args: argparse.Namespace) -> int:
    from cadence_bullet.data.collect import collect_rgbd

    cfg, seed = _config(args)
    out = args.out or folders.dataset(args.world)
    summary = collect_rgbd(args.world, out, cfg, seed, progress=not args.quiet)
    print(f"{out}: {summary['n_samples']} samples in {summary['n_shards']} shards "
          f"({summary['rendered']} rendered now); splits " +
          ", ".join(f"{k} {v}" for k, v in summary["splits"].items()))
    return 0


def cmd_cache(args: argparse.Namespace) -> int:
    from cadence_bullet.data.cache import build_cache

    cfg, _ = _config(args)
    out = args.out or folders.cache(args.world)
    s = build_cache(args.world, out, cfg, progress=not args.quiet)
    print(f"{out}: {s['n_views']} views in {s['n_chunks']} chunks ({s['rendered']} rendered now), "
          f"{s['bytes'] / 1e6:.1f} MB")
    return 0


def cmd_paths(args: argparse.Namespace) -> int:
    from cadence_bullet.data.paths import make_paths
    from cadence_bullet.world.spec import read_world_json

    cfg, seed = _config(args)
    read_world_json(args.world)  # before the default output inside it is locked (which makes the folder)
    out = args.out or folders.paths(args.world, whole=args.whole_world)
    m = make_paths(args.world, out, cfg, seed, region="whole" if args.whole_world else "quadrants")
    for split, info in m["splits"].items():
        short = f"; levels short of their share: {info['levels_short']}" if info["levels_short"] else ""
        print(f"{out}/{info['file']}: {info['count']} {split} paths, per level {info['per_level']}{short}")
    return 0


def _seeds(text: str) -> list[int]:
    """A flag of comma-separated seeds: ``7,9,10``."""
    try:
        seeds = [int(t) for t in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of seeds") from None
    if any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"{text!r}: seeds must be >= 0")
    return seeds


def _floats(text: str) -> list[float]:
    """A flag of comma-separated finite numbers, fractions allowed: ``1,0.5,1/32``."""
    out = []
    for t in text.split(","):
        num, _, den = t.strip().partition("/")
        try:
            v = float(num) / float(den) if den else float(num)
        except (ValueError, ZeroDivisionError):
            raise argparse.ArgumentTypeError(
                f"expected comma-separated numbers like 1,0.5,1/32, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"expected finite numbers, got {t.strip()!r} in {text!r}")
        out.append(v)
    return out


def _finite(text: str) -> float:
    """A flag of one finite number."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def _int_at_least(lowest: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lowest:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lowest}, got {v}")
        return v

    parse.__name__ = "integer"
    return parse


_seed = _int_at_least(0)  # numpy's generators take non-negative seeds only
_count = _int_at_least(1)


def cmd_mde_bench(args: argparse.Namespace) -> int:
    from cadence_bullet.energy.benchmark import markdown_table, run_benchmark

    sizes = tuple(_alpha(a) for a in args.sizes) if args.sizes else None
    alpha = _alpha(args.alpha) if not sizes else 0
    prof = run_benchmark(args.out, alpha, tuple(args.rhos), sizes, args.device, args.dataset, args.images,
                         args.height, args.width, args.warmup, args.repeats)
    out = Path(args.out)
    print(markdown_table(prof))
    print(f"wrote {out}, {out.with_suffix('.md')}, {out.with_suffix('.png')}")
    return 0


def cmd_mde_train(args: argparse.Namespace) -> int:
    import torch

    from cadence_bullet.perception.train import train_mde

    torch.set_num_threads(args.threads)
    cfg, seed = _config(args)
    r = train_mde(args.dataset, args.out, cfg.mde, seed, progress=not args.quiet)
    print(f"{args.out}: best epoch {r['best_epoch']} of {r['epochs']}; val R2 " +
          ", ".join(f"rho {k} {v['r2']:.4f}" for k, v in r["val"].items()))
    return 0


def cmd_mde_eval(args: argparse.Namespace) -> int:
    import torch

    from cadence_bullet.perception.train import evaluate_model

    torch.set_num_threads(args.threads)
    metrics = evaluate_model(args.model, args.dataset)
    for split in ("test", "holdout_quadrant"):
        for rho, m in metrics[split].items():
            print(f"{split:16s} rho {rho:>6s}: R2 {m['r2']:.4f}  R2 w/o sky {m['r2_no_sky']:.4f}  "
                  f"AbsRel {m['abs_rel']:.3f}  RMSE {m['rmse']:.2f} m  "
                  f"RMSElog {m['rmse_log']:.3f}  d1 {m['delta1']:.3f}  d2 {m['delta2']:.3f}  d3 {m['delta3']:.3f}  "
                  f"< {m['near_m']:g} m: AbsRel {m['near_abs_rel']:.3f}  RMSE {m['near_rmse']:.2f} m  "
                  f"d1 {m['near_delta1']:.3f}")
    print(f"wrote {metrics['written_to']}")
    return 0


def cmd_mde_predict(args: argparse.Namespace) -> int:
    import torch

    from cadence_bullet.perception.predict import predict_into_cache

    torch.set_num_threads(args.threads)
    info = predict_into_cache(args.cache, args.model, progress=not args.quiet)
    print(f"{args.cache}: predictions of {args.model} at rho {info['rhos']} "
          f"({info['chunks_predicted_now']} chunks predicted now) as {', '.join(info['arrays'])}")
    return 0


def cmd_mde_experiments(args: argparse.Namespace) -> int:
    import torch

    from cadence_bullet.perception.experiments import run_experiments

    torch.set_num_threads(args.threads)
    cfg, seed = _config(args)
    dataset = args.dataset or folders.dataset(folders.world(cfg.name, seed))
    out = args.out or folders.mde_experiments(cfg.name)
    run_experiments(dataset, out, cfg.mde, None, args.epochs_each, args.images_per_epoch, args.n_test, seed,
                    rhos_ii=cfg.experiment.rhos_ii)
    print((out / "finding.md").read_text().strip())
    print(f"wrote {out}/r2_curves.png, r2_table.md, depth_examples.png, results.json")
    return 0


def _nav_inputs(args: argparse.Namespace) -> tuple[Path | list[Path], Path | list[Path]]:
    """The cache and path set of ``--world`` (``--cache`` / ``--paths`` where given), or lists of
    them for several worlds (each world's own caches/WORLD and WORLD/paths), every one checked."""
    from cadence_bullet.errors import ConfigError
    from cadence_bullet.nav.run import check_world_inputs

    worlds = [Path(w) for w in args.world]
    if len(worlds) > 1 and (args.cache is not None or args.paths is not None):
        raise ConfigError("--cache and --paths name one world's inputs; several worlds use caches/WORLD and "
                          "WORLD/paths")
    if len(worlds) == 1 and args.cache is not None:  # a cache elsewhere: the env checks it
        return args.cache, (args.paths or folders.paths(worlds[0]))
    caches, paths = check_world_inputs(worlds, args.mode == "ground_truth", _predictions_name(args.predictions),
                                       [args.paths] if args.paths is not None else None)
    return (caches[0], paths[0]) if len(worlds) == 1 else (caches, paths)


def _predictions_name(choice: str | None) -> str | None:
    """A model folder or the 16-hex name of its predictions in a cache -> that name (None: latest)."""
    if choice is None:
        return None
    if Path(choice).is_dir():
        from cadence_bullet.perception.model_folder import model_checksum

        return model_checksum(choice)
    if len(choice) == 16 and all(c in "0123456789abcdef" for c in choice):
        return choice
    from cadence_bullet.errors import ConfigError

    raise ConfigError(f"--predictions {choice}: neither a model folder nor the 16-hex name of a model's predictions")


def cmd_train(args: argparse.Namespace) -> int:
    import torch

    from cadence_bullet.config import apply_overrides
    from cadence_bullet.nav.train import train_policy

    torch.set_num_threads(args.threads)
    if args.resume is not None:  # everything from the run folder; only the step budget may change
        from cadence_bullet.nav.run import load_run

        cfg, record = load_run(args.resume)
        if args.timesteps is not None:
            cfg = apply_overrides(cfg, {"dqn": {"total_timesteps": args.timesteps}})
        args.out = args.resume
        r = train_policy(record["cache"], record["paths"], args.resume, cfg, record["mode"],
                         static_rho=record["static_rho"], seed=record["seed"], progress=not args.quiet,
                         predictions=(record.get("inputs") or {}).get("predictions"))
    else:
        if args.world is not None and args.world_seeds is not None:
            from cadence_bullet.errors import ConfigError

            raise ConfigError("give --world or --world-seeds, not both")
        cfg, seed = _config(args)
        if args.world is None and cfg.nav.world_seeds:  # the config's worlds, at their default folders
            args.world = [folders.world(cfg.name, s) for s in cfg.nav.world_seeds]
        if args.world is None or args.out is None:
            from cadence_bullet.errors import ConfigError

            raise ConfigError("train needs --world (or --world-seeds, nav.world_seeds) and --out (or --resume RUN)")
        cache, paths = _nav_inputs(args)
        r = train_policy(cache, paths, args.out, cfg, args.mode, static_rho=args.static_rho, seed=seed,
                         progress=not args.quiet, predictions=_predictions_name(args.predictions))
    t = r["test"]
    print(f"{args.out}: {r['timesteps']} steps, best validation {r['selected_by']} {r['best_val_score']:.3f}; "
          f"test success {t['success_rate']:.3f}, mean energy {t['mean_energy_mJ']:.1f} mJ, "
          f"mean steps {t['mean_steps']:.1f}")
    return 0


def _baseline_names(listed: str) -> tuple[str, ...]:
    """``--baselines``' comma-separated names, each one of ``nav.baselines.BASELINES``."""
    from cadence_bullet.errors import ConfigError
    from cadence_bullet.nav.baselines import BASELINES

    names = tuple(listed.split(","))
    unknown = [n for n in names if n not in BASELINES]
    if unknown:
        raise ConfigError(f"--baselines: unknown {', '.join(unknown)} (known: {', '.join(BASELINES)})")
    return names


def cmd_report(args: argparse.Namespace) -> int:
    from cadence_bullet.analysis.report import nav_report

    if args.results is not None:
        from cadence_bullet.analysis.results import results_report

        tables = results_report(args.results, args.out)
        print(tables["md"], end="")
        print(f"report.md, report.json and the figures in {args.out}, from {args.results} alone")
        return 0
    report = nav_report(args.runs, args.out, _fallback_preset(args), _baseline_names(args.baselines),
                        args.baseline_paths)
    for name, r in report["runs"].items():
        t = r["test"]
        share = r.get("energy_vs_largest_static")
        print(f"{name}: test success {t['success_rate']:.3f}, {t['mean_energy_mJ']:.1f} mJ per path"
              + (f" ({share:.0%} of the largest static pipeline's)" if share is not None else ""))
    for name, s in report["baselines"].items():
        print(f"{name} baseline: test success {s['success_rate']:.3f}")
    print(f"figures and report.md in {args.out}")
    return 0


def _fallback_preset(args: argparse.Namespace):
    """The --preset/--config given, for run folders that do not store their own (schema 1)."""
    from cadence_bullet.config import load_config

    return load_config(args.preset, args.config) if args.preset is not None else None


def cmd_replay(args: argparse.Namespace) -> int:
    import json

    from cadence_bullet.analysis.replay import replay

    r = replay(args.run, args.out, args.split, args.path, args.backend, args.fps)
    print(json.dumps({k: v for k, v in r.items() if k != "widths"}))
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    import json

    from cadence_bullet.nav.run import evaluate_run

    if args.paths is not None and args.world is None:
        from cadence_bullet.errors import ConfigError

        raise ConfigError("--paths needs --world (a run's own paths come from its config.json)")
    if args.width_context and (args.world or args.depth_rho is not None or args.backend != "cache"
                               or args.checkpoint != "best" or args.map_occupancy):
        from cadence_bullet.errors import ConfigError

        raise ConfigError("--width-context replays the run's own flights: no --world, --depth-rho, --backend, "
                          "--checkpoint or --map-occupancy with it")
    summary = evaluate_run(args.run, args.split, args.backend, args.n_paths, _fallback_preset(args), args.checkpoint,
                           world=args.world, paths=args.paths, agreement=args.expert_agreement,
                           depth_rho=args.depth_rho, predictions=_predictions_name(args.predictions),
                           map_occupancy=args.map_occupancy)
    if args.width_context:
        from cadence_bullet.analysis.width_context import width_context
        from cadence_bullet.fsutil import atomic_write_json

        context = width_context(args.run, args.split, flights_file=args.run / f"eval_{args.split}.json")
        atomic_write_json(args.run / f"width_context_{args.split}.json", context)
        summary["width_context"] = {"correlation": context["correlation"],
                                    "wrote": str(args.run / f"width_context_{args.split}.json")}
    print(json.dumps(summary, indent=1))
    return 0


def cmd_baselines(args: argparse.Namespace) -> int:
    import json

    from cadence_bullet.config import apply_overrides
    from cadence_bullet.errors import ConfigError
    from cadence_bullet.fsutil import atomic_write_json
    from cadence_bullet.nav.baselines import evaluate_baselines
    from cadence_bullet.nav.env import CadenceNavEnv

    names = _baseline_names(args.baselines)
    if args.out.exists():
        raise ConfigError(f"{args.out} exists: give a new --out (baselines never overwrite a file)")
    cfg, _ = _config(args)
    if args.world is None and cfg.nav.world_seeds:
        args.world = [folders.world(cfg.name, s) for s in cfg.nav.world_seeds]
    if args.world is None:
        raise ConfigError("baselines needs --world (or nav.world_seeds)")
    cache, paths = _nav_inputs(args)
    cfg = apply_overrides(cfg, {"nav": {"map_in_obs": True}})  # the map baselines fly on the perceived map
    env = CadenceNavEnv(cache, paths, cfg, mode=args.mode, static_rho=args.static_rho,
                        model=_predictions_name(args.predictions))
    summaries = evaluate_baselines(env, args.split, names, args.n_paths)
    atomic_write_json(args.out, {"split": args.split, "mode": args.mode, "static_rho": args.static_rho,
                                 "worlds": [str(w) for w in args.world], "baselines": summaries})
    for name, summary in summaries.items():
        print(f"{name}: {args.split} success {summary['success_rate']:.3f}"
              + "".join(f", {w} {v:.3f}" for w, v in summary.get("success_per_world", {}).items()))
    print(json.dumps({"wrote": str(args.out)}))
    return 0


def cmd_experiment(args: argparse.Namespace) -> int:
    from cadence_bullet.experiment.run import run_experiment

    cfg, _ = _config(args)
    if args.seed is not None:  # the data stages' seed (worlds, data set, paths)
        from cadence_bullet.config import apply_overrides

        cfg = apply_overrides(cfg, {"seed": args.seed})
    log = (lambda m: None) if args.quiet else (lambda m: print(m, flush=True))
    if args.smoke:
        from cadence_bullet.experiment.smoke import run_smoke

        record = run_smoke(cfg, args.out, args.ray_address, use_ray=not args.no_ray, log=log)
    else:
        record = run_experiment(cfg, args.out, args.ray_address, use_ray=not args.no_ray, log=log)
    for t in record["trials"]:
        r = t["result"]
        print(f"{t['policy']} seed {t['seed']}: test success {r['success_rate']:.3f}, "
              f"{r['mean_energy_mJ']:.1f} mJ per path")
    print(f"wrote {record['out']}/experiment.json and the report in {record['out']}/report")
    if args.smoke:
        print(f"the whole study's cost, extrapolated: {record['out']}/cost.md")
    return 0


def _alpha(a: float) -> int:
    from cadence_bullet.errors import ConfigError

    if a != int(a) or a < 8 or int(a) % 8:
        raise ConfigError(f"alpha {a:g} must be a multiple of 8 (the narrowest layers have alpha/8 channels)")
    return int(a)


PIPELINE = ("world", "collect", "cache", "paths", "mde", "train", "evaluate", "replay", "report", "baselines",
            "experiment")
"""The stages in the order a study runs them (``cadence --help`` lists them so)."""

EXAMPLES = {
    "world generate": "cadence world generate --preset tiny --seed 7 --out worlds/tiny-7",
    "world validate": "cadence world validate worlds/tiny-7",
    "collect": "cadence collect --preset tiny --world worlds/tiny-7 --out datasets/tiny-7 --workers 2",
    "cache": "cadence cache --preset tiny --world worlds/tiny-7 --out caches/tiny-7 --workers 2",
    "paths": "cadence paths --preset tiny --world worlds/tiny-7",
    "mde bench": "cadence mde bench --alpha 64 --rhos 1,0.5,0.25 --out runs/energy/local-cpu.json",
    "mde train": "cadence mde train --preset tiny --dataset datasets/tiny-7 --out runs/tiny-7/mde-slim-I",
    "mde eval": "cadence mde eval --model runs/tiny-7/mde-slim-I",
    "mde predict": "cadence mde predict --cache caches/tiny-7 --model runs/tiny-7/mde-slim-I",
    "mde experiments": "cadence mde experiments --preset tiny --dataset datasets/tiny-7",
    "train": "cadence train --preset tiny --world worlds/tiny-7 --mode adaptive --seed 0 --out runs/tiny-7/adaptive-s0",
    "evaluate": "cadence evaluate --run runs/tiny-7/adaptive-s0 --split test",
    "replay": "cadence replay --run runs/tiny-7/adaptive-s0 --path 3 --out flight.gif",
    "report": "cadence report --runs runs/tiny-7/adaptive-s0 runs/tiny-7/static-1-s0 --out runs/tiny-7/report",
    "baselines": "cadence baselines --preset tiny --world worlds/tiny-7 --out runs/tiny-7/baselines.json",
    "experiment": "cadence experiment --preset tiny --seeds 0",
}
"""One example per (sub)command, shown at the end of its --help."""


def _finish_help(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    """Order the stages as :data:`PIPELINE` and end every subcommand's help with its example."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            if not prefix:  # argparse lists subcommands in the order added; the pipeline's is clearer
                action.choices = {k: action.choices[k] for k in sorted(action.choices, key=PIPELINE.index)}
                action._choices_actions.sort(key=lambda a: PIPELINE.index(a.dest))
            for name, sub in action.choices.items():
                key = f"{prefix}{name}"
                if key in EXAMPLES:
                    sub.epilog = f"example: {EXAMPLES[key]}"
                    sub.formatter_class = argparse.RawDescriptionHelpFormatter  # the example on one line
                _finish_help(sub, f"{key} ")


def _world_parser(sub) -> None:
    """The ``cadence world`` parser and its flags."""
    world = sub.add_parser("world", help="generate or validate a procedural neighbourhood")
    wsub = world.add_subparsers(dest="action", required=True)
    gen = wsub.add_parser("generate", help="build a world folder from a preset and a seed")
    _add_config_args(gen)
    gen.add_argument("--out", type=Path, default=None, help="world folder (default worlds/PRESET-SEED)")
    gen.add_argument("--force", action="store_true", help="replace a different world already at --out")
    gen.add_argument("--quiet", action="store_true", help="skip the summary")
    gen.set_defaults(func=cmd_world_generate)
    val = wsub.add_parser("validate", help="check a world folder and print a summary")
    val.add_argument("world", type=Path)
    val.set_defaults(func=cmd_world_validate)


def _collect_parser(sub) -> None:
    """The ``cadence collect`` parser and its flags."""
    col = sub.add_parser("collect", help="render an RGB-D data set from a world")
    _add_config_args(col)
    col.add_argument("--world", type=Path, required=True, help="world folder")
    col.add_argument("--out", type=Path, default=None, help="dataset folder (default datasets/WORLD)")
    col.add_argument("--n", type=_count, default=None, help="number of samples (default: the preset's)")
    col.add_argument("--workers", type=_count, default=None, help="parallel render processes")
    col.add_argument("--split-mode", choices=get_args(SplitMode), default=None)
    col.add_argument("--quiet", action="store_true", help="no progress bar")
    col.set_defaults(func=cmd_collect, stage_key="collect")


def _cache_parser(sub) -> None:
    """The ``cadence cache`` parser and its flags."""
    cache = sub.add_parser("cache", help="render the observation cache of a world")
    _add_config_args(cache)
    cache.add_argument("--world", type=Path, required=True, help="world folder")
    cache.add_argument("--out", type=Path, default=None, help="cache folder (default caches/WORLD)")
    cache.add_argument("--workers", type=_count, default=None, help="parallel render processes")
    cache.add_argument("--quiet", action="store_true", help="no progress bar")
    cache.set_defaults(func=cmd_cache, stage_key="cache")


def _paths_parser(sub) -> None:
    """The ``cadence paths`` parser and its flags."""
    paths = sub.add_parser("paths", help="sample A* episode sets by difficulty level")
    _add_config_args(paths)
    paths.add_argument("--world", type=Path, required=True, help="world folder")
    paths.add_argument("--out", type=Path, default=None,
                       help="output folder (default WORLD/paths, WORLD/paths-whole with --whole-world)")
    paths.add_argument("--whole-world", action="store_true",
                       help="every split over the whole map (for testing on a world never trained on), not the "
                            "training quadrants and the hold-out quadrant")
    paths.set_defaults(func=cmd_paths)


def _mde_parser(sub) -> None:
    """The ``cadence mde`` parser and its flags."""
    mde = sub.add_parser("mde", help="the slimmable depth network")
    msub = mde.add_subparsers(dest="action", required=True)
    bench = msub.add_parser("bench", help="measure latency (and power where readable); write an energy profile")
    bench.add_argument("--alpha", type=_finite, default=256, help="width constant of the slimmable network")
    bench.add_argument("--rhos", type=_floats, default=[1.0, 0.5, 0.25, 0.125], help="widths, e.g. 1,0.5,1/32")
    bench.add_argument("--sizes", type=_floats, default=None, help="static networks of these alphas instead")
    bench.add_argument("--device", default="cpu", help="cpu or cuda")
    bench.add_argument("--dataset", type=Path, default=None, help="images from this data set (default: generated)")
    bench.add_argument("--images", type=_count, default=10, help="distinct images")
    bench.add_argument("--height", type=_count, default=144)
    bench.add_argument("--width", type=_count, default=256)
    bench.add_argument("--warmup", type=_int_at_least(0), default=5)
    bench.add_argument("--repeats", type=_count, default=3)
    bench.add_argument("--out", type=Path, default=Path("models/energy/local-cpu.json"))
    bench.set_defaults(func=cmd_mde_bench)

    tr = msub.add_parser("train", help="train the slimmable depth network on a collected data set")
    _add_config_args(tr)
    tr.add_argument("--dataset", type=Path, nargs="+", required=True,
                    help="a data set, or several (images of several worlds: their splits joined; the first is "
                         "the one `mde eval` tests on by default)")
    tr.add_argument("--out", type=Path, required=True, help="model folder")
    tr.add_argument("--alpha", type=_count, default=None)
    tr.add_argument("--rhos", type=_floats, default=None, help="widths, e.g. 1,0.5,0.25,0.125 or 1,1/32,1/64")
    tr.add_argument("--epochs", type=_count, default=None)
    tr.add_argument("--threads", type=_count, default=2, help="torch CPU threads")
    tr.add_argument("--quiet", action="store_true")
    tr.set_defaults(func=cmd_mde_train, stage_key="mde train")

    ev = msub.add_parser("eval", help="metrics per width on the test split and the hold-out quadrant")
    ev.add_argument("--model", type=Path, required=True)
    ev.add_argument("--dataset", type=Path, default=None, help="default: the one the model was trained on")
    ev.add_argument("--threads", type=_count, default=2)
    ev.set_defaults(func=cmd_mde_eval)

    pr = msub.add_parser("predict", help="add the model's predictions at every width to an observation cache")
    pr.add_argument("--cache", type=Path, required=True)
    pr.add_argument("--model", type=Path, required=True)
    pr.add_argument("--threads", type=_count, default=2)
    pr.add_argument("--quiet", action="store_true")
    pr.set_defaults(func=cmd_mde_predict)

    ex = msub.add_parser("experiments", help="static vs slimmable configurations I and II: R2 curves and figures")
    _add_config_args(ex)
    ex.add_argument("--dataset", type=Path, default=None, help="default datasets/PRESET-SEED")
    ex.add_argument("--out", type=Path, default=None, help="default runs/mde-experiments-PRESET")
    ex.add_argument("--epochs-each", type=_count, default=3, help="epochs per network")
    ex.add_argument("--images-per-epoch", type=_int_at_least(0), default=3000,
                    help="training images per epoch (0: all)")
    ex.add_argument("--n-test", type=_count, default=2000, help="test images the curves are measured on")
    ex.add_argument("--threads", type=_count, default=2)
    ex.set_defaults(func=cmd_mde_experiments, stage_key="mde experiments")


def _train_parser(sub) -> None:
    """The ``cadence train`` parser and its flags."""
    tr = sub.add_parser("train", help="train a navigation(-and-adaptation) policy with double DQN")
    _add_config_args(tr)
    tr.add_argument("--world", type=Path, nargs="+", default=None,
                    help="world folder (its cache and paths are found), or several of one preset: episodes "
                         "from every world's training quadrants, validation and test on every hold-out quadrant")
    tr.add_argument("--world-seeds", type=_seeds, default=None,
                    help="without --world: train on worlds/PRESET-SEED of each seed, e.g. 7,9,10 (nav.world_seeds)")
    tr.add_argument("--cache", type=Path, default=None, help="default caches/WORLD")
    tr.add_argument("--paths", type=Path, default=None, help="default WORLD/paths")
    tr.add_argument("--mode", choices=MODES, default="adaptive")
    tr.add_argument("--rhos", type=_floats, default=None, help="adaptive widths, e.g. 1,0.5,0.25,0.125,0")
    tr.add_argument("--static-rho", type=_finite, default=1.0, help="width of the static pipeline")
    tr.add_argument("--predictions", default=None,
                    help="the depth network whose cached predictions the policy sees: its model folder or "
                         "16-hex name (default: the network predicted into the cache last)")
    tr.add_argument("--timesteps", type=_count, default=None)
    tr.add_argument("--out", type=Path, default=None, help="run folder")
    tr.add_argument("--resume", type=Path, default=None,
                    help="continue this run folder with its own preset and inputs (other flags but --timesteps unused)")
    tr.add_argument("--threads", type=_count, default=2)
    tr.add_argument("--quiet", action="store_true")
    tr.set_defaults(func=cmd_train, stage_key="train")


def _experiment_parser(sub) -> None:
    """The ``cadence experiment`` parser and its flags."""
    xp = sub.add_parser("experiment", help="the paper's whole study: data, depth networks, every policy and seed "
                                           "(Ray Tune trials), the report; continues where it stopped")
    _add_config_args(xp)
    xp.add_argument("--seeds", type=_seeds, default=None, help="policy seeds, e.g. 0,1,2 (experiment.seeds)")
    xp.add_argument("--policies", type=lambda t: [p for p in t.split(",") if p], default=None,
                    help="families, e.g. ground_truth,adaptive_I (experiment.policies; default all)")
    xp.add_argument("--timesteps", type=_count, default=None, help="environment steps per policy")
    xp.add_argument("--cpus-per-trial", type=_finite, default=None, help="CPUs per trial (experiment.cpus_per_trial)")
    xp.add_argument("--out", type=Path, default=None, help="default runs/experiment-PRESET")
    xp.add_argument("--ray-address", default=None,
                    help="a running Ray cluster (e.g. ray://HOST:10001 or auto); default: a local Ray instance")
    xp.add_argument("--no-ray", action="store_true", help="run the trials one after another in this process")
    xp.add_argument("--smoke", action="store_true",
                    help="every stage at the preset's shapes on a sliver of the work, and the whole study's "
                         "cost extrapolated from its rates (OUT/cost.md; default OUT runs/experiment-PRESET-smoke)")
    xp.add_argument("--quiet", action="store_true")
    xp.set_defaults(func=cmd_experiment, stage_key="experiment")


def _report_parser(sub) -> None:
    """The ``cadence report`` parser and its flags."""
    rp = sub.add_parser("report", help="the navigation figures and table from finished training runs")
    _add_run_preset_args(rp)
    source = rp.add_mutually_exclusive_group(required=True)
    source.add_argument("--runs", type=Path, nargs="+", help="run folders (train_dqn.py --out)")
    source.add_argument("--results", type=Path,
                        help="a results folder (a report's results/, or a committed results/NAME): the tables, "
                             "the claims and the summary figures from its JSON alone")
    rp.add_argument("--baselines", default="random,greedy",
                    help="comma-separated, of random, greedy, astar, seen_map, map_plan, map_route (the map "
                         "planners also on the network's estimate at each width)")
    rp.add_argument("--baseline-paths", type=_count, default=None,
                    help="fly the baselines on an even spread of this many test paths (default: all)")
    rp.add_argument("--out", type=Path, required=True)
    rp.set_defaults(func=cmd_report)


def _evaluate_parser(sub) -> None:
    """The ``cadence evaluate`` parser and its flags."""
    ev2 = sub.add_parser("evaluate", help="evaluate a trained policy on every path of a split")
    _add_run_preset_args(ev2)
    ev2.add_argument("--run", type=Path, required=True)
    ev2.add_argument("--split", choices=SPLITS[1:], default="test")
    ev2.add_argument("--backend", choices=BACKENDS, default="cache",
                     help="live: PyBullet drone and camera with the depth network in the loop")
    ev2.add_argument("--n-paths", type=_count, default=None, help="evaluate an even spread of this many paths")
    ev2.add_argument("--checkpoint", choices=("best", "warm_start", "last"), default="best",
                     help="which saved model: the best on validation (default), the warm start before RL, the last")
    ev2.add_argument("--world", type=Path, default=None,
                     help="fly another world of the run's preset (its cache and --paths) instead of the run's own")
    ev2.add_argument("--expert-agreement", nargs="?", const="planner", default=None, choices=EXPERTS,
                     help="also the share of the states along the expert's flights of the split where the policy's "
                          "greedy motion is optimal (an imitation's hold-out step accuracy); the expert: planner "
                          "(A* on the whole map, default), seen_map (the map as far as the drone has seen it) or "
                          "route (the observation's route hint)")
    ev2.add_argument("--paths", type=Path, default=None,
                     help="with --world: its path set (default WORLD/paths; cadence paths --whole-world makes one "
                          "over the whole map)")
    ev2.add_argument("--depth-rho", type=_finite, default=None,
                     help="fly a ground-truth or static run on the depth network's estimate at this width (its "
                          "map built from it): what each width is worth to a policy trained on one")
    ev2.add_argument("--predictions", default=None,
                     help="with --depth-rho: the network's model folder or 16-hex name (default: the run's, else "
                          "the cache's latest)")
    ev2.add_argument("--map-occupancy", choices=get_args(MapOccupancy), default=None,
                     help="build the policy's map by this rule instead of its own (nav.map_occupancy): "
                          "eval_SPLIT..._map-RULE.json")
    ev2.add_argument("--width-context", action="store_true",
                     help="also relate each step's width to its context (the share of the next view its map "
                          "does not know yet, the target's distance, the clutter around): "
                          "RUN/width_context_SPLIT.json")
    ev2.set_defaults(func=cmd_evaluate)


def _replay_parser(sub) -> None:
    """The ``cadence replay`` parser and its flags."""
    rpl = sub.add_parser("replay", help="one flight of a trained policy as a GIF or MP4: camera, perceived depth, map")
    rpl.add_argument("--run", type=Path, required=True)
    rpl.add_argument("--split", choices=SPLITS[1:], default="test")
    rpl.add_argument("--path", type=int, default=0, help="the path's index in the split")
    rpl.add_argument("--backend", choices=BACKENDS, default="cache")
    rpl.add_argument("--fps", type=_finite, default=4.0)
    rpl.add_argument("--out", type=Path, required=True, help="a new .gif or .mp4 file")
    rpl.set_defaults(func=cmd_replay)


def _baselines_parser(sub) -> None:
    """The ``cadence baselines`` parser and its flags."""
    bl = sub.add_parser("baselines", help="random, greedy, A*, the seen-map expert and the planner on the "
                                          "perceived map, on every path of a split",
                        epilog="example: cadence baselines --preset quick --world worlds/quick-7 --split test "
                               "--out runs/quick-7/baselines-test.json")
    _add_config_args(bl)
    bl.add_argument("--world", type=Path, nargs="+", default=None,
                    help="world folders (default: the preset's nav.world_seeds at their default folders)")
    bl.add_argument("--cache", type=Path, default=None, help="default caches/WORLD")
    bl.add_argument("--paths", type=Path, default=None, help="default WORLD/paths")
    bl.add_argument("--mode", choices=[m for m in MODES if m != "adaptive"], default="ground_truth",
                    help="the depth the perceived map is built from: the rendered depth, or the network's at "
                         "--static-rho")
    bl.add_argument("--static-rho", type=float, default=1.0)
    bl.add_argument("--predictions", default=None, help="the depth network's model folder or 16-hex name")
    bl.add_argument("--split", choices=SPLITS[1:], default="test")
    bl.add_argument("--n-paths", type=_count, default=None, help="an even spread of this many paths")
    bl.add_argument("--baselines", default="random,greedy,astar,seen_map,map_plan,map_route",
                    help="comma-separated, of random, greedy, astar, seen_map, map_plan, map_route")
    bl.add_argument("--out", type=Path, required=True, help="a new JSON file")
    bl.set_defaults(func=cmd_baselines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cadence", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="stage", required=True)
    _world_parser(sub)
    _collect_parser(sub)
    _cache_parser(sub)
    _paths_parser(sub)
    _mde_parser(sub)
    _train_parser(sub)
    _experiment_parser(sub)
    _report_parser(sub)
    _evaluate_parser(sub)
    _replay_parser(sub)
    _baselines_parser(sub)
    _finish_help(parser)
    return parser


def _unknown_command(parser: argparse.ArgumentParser, argv: list[str]) -> str | None:
    """The error line for a (sub)command argparse does not know, with the nearest one; None if known."""
    import difflib

    words = [a for a in argv if not a.startswith("-")][:2]
    for depth, word in enumerate(words):
        sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
        if sub is None:
            return None
        if word not in sub.choices:
            near = difflib.get_close_matches(word, list(sub.choices), n=1, cutoff=0.5)
            where = " ".join(["cadence", *words[:depth]])
            hint = f"; did you mean '{near[0]}'?" if near else f" (one of {', '.join(sub.choices)})"
            return f"{where}: unknown command '{word}'{hint}"
        parser = sub.choices[word]
    return None


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    unknown = _unknown_command(parser, argv[:1] if argv and argv[0] not in ("world", "mde") else argv[:2])
    if unknown is not None and not (argv and argv[0] in ("-h", "--help")):
        print(f"error: {unknown}", file=sys.stderr)
        return 2
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CadenceError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a full disk, a read-only folder: every write is atomic, so what was there is whole
        where = f"{e.filename}: " if e.filename else ""
        print(f"error: {where}{e.strerror or e} (nothing half-written is left; free the space or fix the "
              "folder and rerun the same command to resume)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
