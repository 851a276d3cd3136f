"""Default folder names of every stage's output, relative to the working directory: the one place
the CLI, the benchmarks and the Makefile take them from.

    worlds/PRESET-SEED            generate_world         datasets/WORLD     collect_rgbd
    caches/WORLD                  build_cache            WORLD/paths        make_paths
                                                         WORLD/paths-whole  make_paths --whole-world
    runs/WORLD/...                training runs          runs/mde-experiments-PRESET

``python -m cadence_bullet.folders world quick 7`` prints one (for the Makefile).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

OneOrMore = str | Path | Sequence[str | Path]
"""A folder of one world (a cache, a path set, a data set) or one per world, in world order: what
the env, the trainer and a run's config.json take (one world: a folder; several: a list)."""


def as_list(folders: OneOrMore | None) -> list[Path | None]:
    """``folders`` as a list, one a world, each a Path; None (for the whole, or for a world) stays None:
    a world the env opens no cache folder for (the live backend, or backends passed in)."""
    if folders is None or isinstance(folders, (str, Path)):
        folders = [folders]
    return [None if f is None else Path(f) for f in folders]



def world(preset: str, seed: int) -> Path:
    return Path("worlds") / f"{preset}-{seed}"


def dataset(world_dir: str | Path) -> Path:
    return Path("datasets") / Path(world_dir).name


def cache(world_dir: str | Path) -> Path:
    return Path("caches") / Path(world_dir).name


def paths(world_dir: str | Path, whole: bool = False) -> Path:
    """The episode sets; ``whole``: those sampled over the whole map (``make_paths --whole-world``)."""
    return Path(world_dir) / ("paths-whole" if whole else "paths")


def runs(world_dir: str | Path) -> Path:
    return Path("runs") / Path(world_dir).name


def mde_experiments(preset: str) -> Path:
    return Path("runs") / f"mde-experiments-{preset}"


def main(argv: list[str]) -> int:
    kinds = {"world": lambda p, s: world(p, int(s)), "dataset": lambda p, s: dataset(world(p, int(s))),
             "cache": lambda p, s: cache(world(p, int(s))), "paths": lambda p, s: paths(world(p, int(s))),
             "runs": lambda p, s: runs(world(p, int(s))), "mde-experiments": lambda p, s: mde_experiments(p)}
    if len(argv) != 3 or argv[0] not in kinds:
        print(f"usage: python -m cadence_bullet.folders {{{','.join(kinds)}}} PRESET SEED", file=sys.stderr)
        return 2
    print(kinds[argv[0]](argv[1], argv[2]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
