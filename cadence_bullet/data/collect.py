"""RGB-D collection: render RGB and metric depth at random free poses into a sharded data set.

Folder layout::

    collect.json                 what was asked (world, seed, camera, collect config): resume key
    split.npy                    (n,) int8 split of every sample: 0 train, 1 val, 2 test
    shards/shard_00000.rgb.npy   (count, H, W, 3) uint8
    shards/shard_00000.depth.npy (count, H, W) uint16 centimetres (lossless to 1 cm)
    shards/shard_00000.pose.npy  (count, 5) float32 rows of x, y, z (m), yaw, pitch (deg)
    shards/shard_00000.json      checksums of the three arrays, written last: the shard is done
    manifest.json                world, camera, counts, checksums, splits (written at the end)
    preview.png                  RGB and colourised depth of a few samples

Sample ``i`` depends only on (seed, i), so the files are identical whatever the number of
workers, and a killed run resumes by verifying finished shards and redoing the rest.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from cadence_bullet.config import SPLITS, CameraConfig, CollectConfig, Preset
from cadence_bullet.data.shards import (
    check_or_write_request,
    npy_bytes,
    run_jobs,
    shard_checksums,
    write_shard,
)
from cadence_bullet.errors import PoseError
from cadence_bullet.fsutil import atomic_write_bytes, atomic_write_json, sha256_file
from cadence_bullet.outputs import owns_output
from cadence_bullet.world.grid import depth_to_cm, in_holdout

SCHEMA_VERSION = 1
ARRAYS = ("rgb", "depth", "pose")


def sample_pose(i: int, seed: int, occupied: np.ndarray, size_m: float, alt_m: float,
                cfg: CollectConfig, max_tries: int = 10000) -> np.ndarray:
    """(5,) float64 pose (x, y, z, yaw_deg, pitch_deg) of sample ``i``, in a free cell."""
    rng = np.random.default_rng([seed, i])
    n = occupied.shape[0]
    half = size_m / 2
    for _ in range(max_tries):
        x, y = rng.uniform(-half, half, 2)
        ix, iy = min(int((x + half) / size_m * n), n - 1), min(int((y + half) / size_m * n), n - 1)
        if not occupied[ix, iy]:
            break
    else:
        raise PoseError(f"no free cell found for sample {i} in {max_tries} tries (is the map all obstacles?)")
    yaw = rng.uniform(0.0, 360.0) if cfg.yaw_mode == "continuous" else 90.0 * rng.integers(4)
    z = alt_m + rng.uniform(-cfg.alt_jitter_m, cfg.alt_jitter_m)
    pitch = rng.uniform(-cfg.pitch_jitter_deg, cfg.pitch_jitter_deg)
    return np.array([x, y, z, yaw, pitch])


def assign_splits(poses_xy: np.ndarray, cfg: CollectConfig, seed: int) -> np.ndarray:
    """(n,) int8 split index per sample (0 train, 1 val, 2 test).

    'random': a seeded permutation cut by the configured fractions (the paper's 40/10/50).
    'quadrant': train quadrants -> train; the hold-out quadrant -> val and test, alternately.
    """
    n = len(poses_xy)
    split = np.empty(n, np.int8)
    if cfg.split_mode == "random":
        perm = np.random.default_rng([seed, 1]).permutation(n)
        n_train = int(round(cfg.train_fraction * n))
        n_val = int(round(cfg.val_fraction * n))
        split[perm[:n_train]] = 0
        split[perm[n_train:n_train + n_val]] = 1
        split[perm[n_train + n_val:]] = 2
    else:
        hold = in_holdout(poses_xy[:, 0], poses_xy[:, 1])
        split[~hold] = 0
        idx = np.flatnonzero(hold)
        split[idx[0::2]] = 1
        split[idx[1::2]] = 2
    return split


# -- rendering (runs in worker processes) -------------------------------------------------
_worker: dict = {}


def _init_worker(world_dir: str, camera_cfg: dict) -> None:
    from cadence_bullet.sim.camera import Camera
    from cadence_bullet.sim.scene import connect, load_world

    cam = CameraConfig(**camera_cfg)
    scene = load_world(world_dir, client=connect(egl=cam.renderer == "egl"), collision=False)
    _worker["camera"] = Camera(scene.client, cam)


def _render_shard(job: tuple[int, str, np.ndarray]) -> int:
    """Render one shard's poses and write its files; returns the number of samples."""
    k, shard_dir, poses = job
    cam = _worker["camera"]
    h, w = cam.cfg.height_px, cam.cfg.width_px
    rgb = np.empty((len(poses), h, w, 3), np.uint8)
    depth = np.empty((len(poses), h, w), np.uint16)
    for j, (x, y, z, yaw, pitch) in enumerate(poses):
        rgb[j], d = cam.render(x, y, z, yaw, pitch)
        depth[j] = depth_to_cm(d)
    write_shard(Path(shard_dir), shard_name(k), {"rgb": rgb, "depth": depth, "pose": poses.astype(np.float32)},
                len(poses))
    return len(poses)


def shard_name(k: int) -> str:
    return f"shard_{k:05d}"


# -- the stage ------------------------------------------------------------------------------
@owns_output("dataset")
def collect_rgbd(world_dir: str | Path, out: str | Path, cfg: Preset, seed: int, progress: bool = True) -> dict:
    """Collect ``cfg.collect.n_samples`` RGB-D pairs from ``world_dir`` into ``out`` (resumable).

    Returns:
        a summary: n_samples, n_shards, rendered (samples rendered by this call), splits.

    Raises:
        WorldSpecError: the world folder is missing or malformed.
        DatasetError: ``out`` holds a data set made with other settings.
    """
    from cadence_bullet.world.spec import load_grids

    world_dir, out = Path(world_dir).resolve(), Path(out)
    world, wcfg, grids = load_grids(world_dir)
    occupied = grids["occupied"]
    cc = cfg.collect
    request = {
        "schema_version": SCHEMA_VERSION,
        "world": {"seed": world["seed"], "preset": world["preset"],
                  "world_json_sha256": sha256_file(world_dir / "world.json")},
        "seed": int(seed),
        "camera": dataclasses.asdict(cfg.camera),
        "collect": {k: v for k, v in dataclasses.asdict(cc).items() if k != "workers"},
    }
    check_or_write_request(out / "collect.json", request)

    poses = np.stack([sample_pose(i, seed, occupied, wcfg.size_m, wcfg.flight_alt_m, cc)
                      for i in range(cc.n_samples)])
    split = assign_splits(poses[:, :2], cc, seed)
    if not (out / "split.npy").is_file() or not np.array_equal(np.load(out / "split.npy"), split):
        atomic_write_bytes(out / "split.npy", npy_bytes(split))
    shard_dir = out / "shards"
    shard_dir.mkdir(parents=True, exist_ok=True)
    n_shards = -(-cc.n_samples // cc.shard_size)
    bounds = [(k * cc.shard_size, min(cc.n_samples, (k + 1) * cc.shard_size)) for k in range(n_shards)]
    todo = [k for k, (a, b) in enumerate(bounds) if shard_checksums(shard_dir, shard_name(k), ARRAYS, b - a) is None]
    jobs = [(k, str(shard_dir), poses[bounds[k][0]:bounds[k][1]]) for k in todo]
    rendered = run_jobs(_render_shard, jobs, _init_worker, (str(world_dir), dataclasses.asdict(cfg.camera)),
                        cc.workers, progress, total=cc.n_samples,
                        done=cc.n_samples - sum(len(j[2]) for j in jobs), desc="collect")

    shards = []
    for k, (a, b) in enumerate(bounds):
        meta = json.loads((shard_dir / f"{shard_name(k)}.json").read_text())
        shards.append({"index": k, "start": a, "count": b - a,
                       "files": {n: f"shards/{shard_name(k)}.{n}.npy" for n in ARRAYS}, "sha256": meta["sha256"]})
    counts = {s: int((split == i).sum()) for i, s in enumerate(SPLITS)}
    manifest = {**request, "kind": "rgbd", "world_dir": str(world_dir), "n_samples": cc.n_samples, "n_shards": n_shards,
                "image": {"height_px": cfg.camera.height_px, "width_px": cfg.camera.width_px},
                "depth": {"dtype": "uint16", "unit": "cm", "kind": cfg.camera.depth_kind,
                          "min_m": cfg.camera.min_range_m, "max_m": cfg.camera.max_range_m},
                "pose_columns": ["x_m", "y_m", "z_m", "yaw_deg", "pitch_deg"],
                "splits": {"mode": cc.split_mode, "file": "split.npy", "counts": counts,
                           "fractions": {"train": cc.train_fraction, "val": cc.val_fraction}},
                "shards": shards}
    atomic_write_json(out / "manifest.json", manifest)
    if not (out / "preview.png").is_file():
        from cadence_bullet.data.preview import write_preview

        write_preview(out)
    return {"n_samples": cc.n_samples, "n_shards": n_shards, "rendered": rendered, "splits": counts}
