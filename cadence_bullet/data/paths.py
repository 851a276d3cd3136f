"""Episode sets: start/target pairs with their optimal action sequences, graded by difficulty.

Folder layout (``make_paths``)::

    manifest.json     world, config, counts per split and level, levels the map cannot fill
    train.npz         arrays per split (also val.npz, test.npz):
                        start (N, 3) int16 ix, iy, heading; target (N, 2) int16 ix, iy;
                        length (N,) int16 optimal actions; level (N,) int8;
                        actions (sum of lengths,) int8 and offsets (N + 1,) int64 into it

Train paths lie wholly in the three training quadrants, validation and test paths wholly in the
hold-out (top-left) quadrant, and no (start, heading, target) is in both validation and test.
With ``region="whole"`` every split is sampled over the whole map: the test set of a world a
policy never trained on (its quadrants hold few long paths: quick-8's hold-out quadrant has none
of 9 or more actions).
Sampling aims at an equal share per level and says in the manifest where the map cannot fill one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cadence_bullet.config import SPLITS, PathsConfig, Preset
from cadence_bullet.data.planning import Planner
from cadence_bullet.data.shards import read_manifest
from cadence_bullet.errors import ConfigError, DatasetError
from cadence_bullet.fsutil import atomic_write_json, atomic_write_npz, sha256_file
from cadence_bullet.outputs import owns_output

SCHEMA_VERSION = 1


def level_of(length, edges: tuple[int, ...]):
    """Difficulty level of path lengths: 0 for <= edges[0], ..., len(edges) for > edges[-1]."""
    return np.searchsorted(np.asarray(edges), np.asarray(length), side="left")


@dataclass
class PathSet:
    """The paths of one split (see the module docstring for the arrays)."""

    start: np.ndarray
    target: np.ndarray
    length: np.ndarray
    level: np.ndarray
    actions: np.ndarray
    offsets: np.ndarray

    def __len__(self) -> int:
        return len(self.length)

    def actions_of(self, i: int) -> np.ndarray:
        return self.actions[self.offsets[i]:self.offsets[i + 1]]

    def arrays(self) -> dict[str, np.ndarray]:
        return dataclasses.asdict(self)

    @classmethod
    def load(cls, path: Path) -> PathSet:
        """Read one split's file; DatasetError with one line for a missing or malformed one."""
        path = Path(path)
        if not path.is_file():
            raise DatasetError(f"{path}: missing (run scripts/make_paths.py first)")
        try:
            with np.load(path, allow_pickle=False) as z:
                ps = cls(**{f.name: z[f.name] for f in dataclasses.fields(cls)})
        except (OSError, ValueError, KeyError, EOFError) as e:
            raise DatasetError(f"{path}: not a path set ({type(e).__name__}: {e})") from None
        if (ps.start.shape != (len(ps), 3) or ps.target.shape != (len(ps), 2) or len(ps.offsets) != len(ps) + 1
                or ps.offsets[-1] != len(ps.actions)):
            raise DatasetError(f"{path}: inconsistent array shapes (corrupt path set)")
        return ps


    @classmethod
    def from_rows(cls, rows: list[tuple], edges: tuple[int, ...]) -> PathSet:
        acts = [np.asarray(r[2], np.int8) for r in rows]
        lengths = np.array([len(a) for a in acts], np.int16)
        return cls(start=np.array([r[0] for r in rows], np.int16).reshape(-1, 3),
                   target=np.array([r[1] for r in rows], np.int16).reshape(-1, 2),
                   length=lengths, level=level_of(lengths, edges).astype(np.int8),
                   actions=np.concatenate(acts) if acts else np.zeros(0, np.int8),
                   offsets=np.concatenate([[0], np.cumsum(lengths, dtype=np.int64)]))


def load_path_sets(paths_dir: str | Path) -> tuple[dict, dict[str, PathSet]]:
    """The manifest and the train, val and test sets of a ``make_paths`` folder.

    Raises:
        DatasetError: the folder, its manifest or a split is missing or malformed.
    """
    paths_dir = Path(paths_dir)
    mpath = paths_dir / "manifest.json"
    manifest = read_manifest(paths_dir, "scripts/make_paths.py")
    try:
        manifest["request"]["world_json_sha256"]
    except (KeyError, TypeError) as e:
        raise DatasetError(f"{mpath}: malformed ({type(e).__name__}: {e})") from None
    return manifest, {s: PathSet.load(paths_dir / f"{s}.npz") for s in SPLITS}


def _sample_split(planner: Planner, region: np.ndarray, count: int, cfg: PathsConfig,
                  rng: np.random.Generator, exclude: set) -> tuple[list[tuple], list[int]]:
    """Sample ``count`` paths whose visited cells and target all lie in ``region`` ((n, n) bool).

    Returns the rows (start, target, actions) and the levels that could not get their share.
    """
    n_levels = cfg.n_levels
    free = np.argwhere(region & ~planner.motion.occupied)
    if count == 0 or len(free) < 2:
        return [], list(range(n_levels)) if count else []
    quota = math.ceil(count / n_levels)
    by_level: list[list[tuple]] = [[] for _ in range(n_levels)]
    seen = set(exclude)
    n = planner.n
    since_progress = 0  # starts since a level below its share last got a path
    for _ in range(cfg.max_starts):
        wanted = [lv for lv in range(n_levels) if len(by_level[lv]) < quota]
        enough = sum(min(len(b), quota) for b in by_level) + sum(max(0, len(b) - quota) for b in by_level) >= count
        if not wanted or (enough and since_progress >= 300):
            break
        ix, iy = free[rng.integers(len(free))]
        start = (int(ix), int(iy), int(rng.integers(4)))
        bfs = planner.bfs(start)
        dmap, smap = planner.goal_distance_map(bfs)
        ok = region & ~planner.motion.occupied & (dmap > 0)
        levels = np.where(ok, level_of(np.maximum(dmap, 0), cfg.level_edges), -1)
        progress = False
        # fill the levels below their share; once the total is reached, only those
        for lv in (wanted if enough else range(n_levels)):
            cand = np.argwhere(levels == lv)
            if not len(cand):
                continue
            for _ in range(3):  # a few tries: the chosen optimal path must stay in the region
                tx, ty = cand[rng.integers(len(cand))]
                key = (*start, int(tx), int(ty))
                if key in seen:
                    continue
                actions, states = planner.path_to(bfs, int(smap[tx, ty]))
                cells = np.array(states) // 4
                if region[cells // n, cells % n].all():
                    progress |= len(by_level[lv]) < quota
                    by_level[lv].append((start, (int(tx), int(ty)), actions))
                    seen.add(key)
                    break
        since_progress = 0 if progress else since_progress + 1
    short = [lv for lv in range(n_levels) if len(by_level[lv]) < quota]
    # levels the map cannot fill hand their share to the others, easiest last
    rows = [r for b in by_level for r in b[:quota]]
    spare = [r for b in by_level for r in b[quota:]]
    rows += spare[: max(0, count - len(rows))]
    return rows[:count], short


REGIONS = ("quadrants", "whole")


@owns_output("paths")
def make_paths(world_dir: str | Path, out: str | Path, cfg: Preset, seed: int, region: str = "quadrants") -> dict:
    """Write the episode sets of ``world_dir`` to ``out``; returns the manifest.

    ``region``: 'quadrants' (train in the training quadrants, val and test in the hold-out one) or
    'whole' (every split over the whole map). Deterministic under ``seed``; a rerun with the same
    inputs over a complete folder does nothing.
    """
    if region not in REGIONS:
        raise ConfigError(f"region {region!r} is not one of {', '.join(REGIONS)}")
    from cadence_bullet.sim.free_steps import world_motion
    from cadence_bullet.world.spec import load_grids

    world_dir, out = Path(world_dir).resolve(), Path(out)
    world, wcfg, grids = load_grids(world_dir)
    motion, moves = world_motion(world_dir, cfg.drone)
    request = {"world_json_sha256": sha256_file(world_dir / "world.json"), "seed": int(seed),
               "paths": dataclasses.asdict(cfg.paths), "move_magnitudes_m": list(cfg.drone.move_magnitudes_m),
               "moves": moves, "world": {"seed": world["seed"], "preset": world["preset"]}}
    if region != "quadrants":  # only then: the requests of the path sets made before stay as they were
        request["region"] = region
    manifest_path = out / "manifest.json"
    if manifest_path.is_file():
        import json

        old = json.loads(manifest_path.read_text())
        if old.get("request") == json.loads(json.dumps(request)) and all((out / f"{s}.npz").is_file() for s in SPLITS):
            return old
    holdout = grids["holdout"]
    planner = Planner(motion, wcfg.grid_res_m, cfg.paths.goal_radius_m)
    counts = {"train": cfg.paths.n_train, "val": cfg.paths.n_val, "test": cfg.paths.n_test}
    if region == "whole":
        regions = {split: np.ones_like(holdout) for split in SPLITS}
    else:
        regions = {"train": ~holdout, "val": holdout, "test": holdout}
    manifest = {"schema_version": SCHEMA_VERSION, "request": request, "world_dir": str(world_dir),
                "level_edges": list(cfg.paths.level_edges), "n_levels": cfg.paths.n_levels,
                "actions": [a.name for a in motion.actions], "splits": {}}
    used: set = set()
    for k, split in enumerate(SPLITS):
        rng = np.random.default_rng([seed, k])
        rows, short = _sample_split(planner, regions[split], counts[split], cfg.paths, rng,
                                    used if split == "test" else set())
        if split == "val":
            used = {(*r[0], *r[1]) for r in rows}
        ps = PathSet.from_rows(rows, cfg.paths.level_edges)
        atomic_write_npz(out / f"{split}.npz", ps.arrays())
        per_level = np.bincount(ps.level.astype(np.int64), minlength=cfg.paths.n_levels).tolist()
        manifest["splits"][split] = {"file": f"{split}.npz", "count": len(ps), "requested": counts[split],
                                     "per_level": per_level, "levels_short": short}
    atomic_write_json(manifest_path, manifest)
    return manifest
