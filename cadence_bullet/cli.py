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
import sys
from pathlib import Path

from cadence_bullet.errors import CadenceError


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="quick", help="tiny, quick (default) or paper")
    p.add_argument("--config", type=Path, default=None, help="YAML file of overrides, nested by section")
    p.add_argument("--seed", type=int, default=None, help="seed (default: the preset's)")


def _config(args: argparse.Namespace):
    from cadence_bullet.config import load_config

    cfg = load_config(args.preset, args.config)
    return cfg, (cfg.seed if args.seed is None else args.seed)


def cmd_world_generate(args: argparse.Namespace) -> int:
    from cadence_bullet.world.build import generate_world

    cfg, seed = _config(args)
    out = args.out or Path("worlds") / f"{cfg.name}-{seed}"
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
    overrides = {}
    if args.n is not None:
        overrides["n_samples"] = args.n
    if args.workers is not None:
        overrides["workers"] = args.workers
    if args.split_mode is not None:
        overrides["split_mode"] = args.split_mode
    if overrides:
        from cadence_bullet.config import apply_overrides

        cfg = apply_overrides(cfg, {"collect": overrides})
    out = args.out or Path("datasets") / Path(args.world).name
    summary = collect_rgbd(args.world, out, cfg, seed, progress=not args.quiet)
    print(f"{out}: {summary['n_samples']} samples in {summary['n_shards']} shards "
          f"({summary['rendered']} rendered now); splits " +
          ", ".join(f"{k} {v}" for k, v in summary["splits"].items()))
    return 0


def cmd_cache(args: argparse.Namespace) -> int:
    from cadence_bullet.config import apply_overrides
    from cadence_bullet.data.cache import build_cache

    cfg, _ = _config(args)
    if args.workers is not None:
        cfg = apply_overrides(cfg, {"cache": {"workers": args.workers}})
    out = args.out or Path("caches") / Path(args.world).name
    s = build_cache(args.world, out, cfg, progress=not args.quiet)
    print(f"{out}: {s['n_views']} views in {s['n_chunks']} chunks ({s['rendered']} rendered now), "
          f"{s['bytes'] / 1e6:.1f} MB")
    return 0


def cmd_paths(args: argparse.Namespace) -> int:
    from cadence_bullet.data.paths import make_paths

    cfg, seed = _config(args)
    out = args.out or Path(args.world) / "paths"
    m = make_paths(args.world, out, cfg, seed)
    for split, info in m["splits"].items():
        short = f"; levels short of their share: {info['levels_short']}" if info["levels_short"] else ""
        print(f"{out}/{info['file']}: {info['count']} {split} paths, per level {info['per_level']}{short}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cadence", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="stage", required=True)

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

    col = sub.add_parser("collect", help="render an RGB-D data set from a world")
    _add_config_args(col)
    col.add_argument("--world", type=Path, required=True, help="world folder")
    col.add_argument("--out", type=Path, default=None, help="dataset folder (default datasets/WORLD)")
    col.add_argument("--n", type=int, default=None, help="number of samples (default: the preset's)")
    col.add_argument("--workers", type=int, default=None, help="parallel render processes")
    col.add_argument("--split-mode", choices=("random", "quadrant"), default=None)
    col.add_argument("--quiet", action="store_true", help="no progress bar")
    col.set_defaults(func=cmd_collect)

    cache = sub.add_parser("cache", help="render the observation cache of a world")
    _add_config_args(cache)
    cache.add_argument("--world", type=Path, required=True, help="world folder")
    cache.add_argument("--out", type=Path, default=None, help="cache folder (default caches/WORLD)")
    cache.add_argument("--workers", type=int, default=None, help="parallel render processes")
    cache.add_argument("--quiet", action="store_true", help="no progress bar")
    cache.set_defaults(func=cmd_cache)

    paths = sub.add_parser("paths", help="sample A* episode sets by difficulty level")
    _add_config_args(paths)
    paths.add_argument("--world", type=Path, required=True, help="world folder")
    paths.add_argument("--out", type=Path, default=None, help="output folder (default WORLD/paths)")
    paths.set_defaults(func=cmd_paths)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CadenceError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
