"""The observation cache: the camera rendered once at every free cell centre and heading.

Training a DQN for millions of episodes cannot wait for a renderer, so (as the paper's data tool
does) every free cell centre of the flight grid is rendered once per heading, and the env looks
observations up. Folder layout::

    cache.json                  what was asked (world, camera, chunking): the resume key
    index.npz                   chunk, row: (n, n, 4) int32, -1 for occupied cells
    chunks/chunk_00000.rgb.npy  (count, H, W, 3) uint8
    chunks/chunk_00000.depth.npy (count, H, W) uint16 centimetres (lossless to 1 cm)
    chunks/chunk_00000.json     checksums, written last: the chunk is done
    manifest.json               world, camera, grid, counts, checksums, arrays (written at the end)

Chunks are square blocks of ``chunk_cells`` cells, rendered in parallel (identical output for any
number of workers) and skipped on a rerun when their checksums match. Later stages add arrays
under the same index (``chunk_00000.pred-<model>-rho0.5.npy`` for a depth network's predictions).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cadence_bullet.config import CameraConfig, Preset
from cadence_bullet.data.shards import (
    check_or_write_request,
    read_manifest,
    run_jobs,
    shard_checksums,
    write_shard,
)
from cadence_bullet.errors import DatasetError
from cadence_bullet.fsutil import atomic_write_json, atomic_write_npz, sha256_file
from cadence_bullet.outputs import owns_output
from cadence_bullet.world.grid import Grid, cm_to_depth, depth_to_cm
from cadence_bullet.world.motion import HEADINGS_DEG

SCHEMA_VERSION = 1
ARRAYS = ("rgb", "depth")


def chunk_name(k: int) -> str:
    return f"chunk_{k:05d}"


def plan_chunks(occupied: np.ndarray, chunk_cells: int) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Split the free (cell, heading) views into spatial chunks.

    Returns:
        views per chunk: list of (count, 3) int32 rows of ix, iy, heading (ix-major order);
        chunk and row index arrays, (n, n, 4) int32 each, -1 at occupied cells.
    """
    n = occupied.shape[0]
    chunk = np.full((n, n, 4), -1, np.int32)
    row = np.full((n, n, 4), -1, np.int32)
    chunks = []
    for cx in range(0, n, chunk_cells):
        for cy in range(0, n, chunk_cells):
            block = ~occupied[cx:cx + chunk_cells, cy:cy + chunk_cells]
            cells = np.argwhere(block) + [cx, cy]
            if not len(cells):
                continue
            views = np.concatenate([np.repeat(cells, 4, axis=0), np.tile(np.arange(4), len(cells))[:, None]], 1)
            k = len(chunks)
            chunk[views[:, 0], views[:, 1], views[:, 2]] = k
            row[views[:, 0], views[:, 1], views[:, 2]] = np.arange(len(views))
            chunks.append(views.astype(np.int32))
    return chunks, chunk, row


_worker: dict = {}


def _init_worker(world_dir: str, camera_cfg: dict, size_m: float, res_m: float, alt_m: float) -> None:
    from cadence_bullet.sim.camera import Camera
    from cadence_bullet.sim.scene import connect, load_world

    cam = CameraConfig(**camera_cfg)
    scene = load_world(world_dir, client=connect(egl=cam.renderer == "egl"), collision=False)
    _worker.update(camera=Camera(scene.client, cam), grid=Grid(size_m, res_m, alt_m))


def render_views(camera, views: np.ndarray, grid: Grid):
    """RGB (N, H, W, 3) uint8 and depth (N, H, W) uint16 cm at cell centres and headings.

    Args:
        views: (N, 3) int rows of (ix, iy, heading index).
    """
    h, w = camera.cfg.height_px, camera.cfg.width_px
    rgb = np.empty((len(views), h, w, 3), np.uint8)
    depth = np.empty((len(views), h, w), np.uint16)
    for j, (ix, iy, hd) in enumerate(views):
        x, y = grid.centre(ix, iy)
        rgb[j], d = camera.render(x, y, grid.alt_m, HEADINGS_DEG[hd])
        depth[j] = depth_to_cm(d)
    return rgb, depth


def _render_chunk(job: tuple[int, str, np.ndarray]) -> int:
    k, chunk_dir, views = job
    w = _worker
    rgb, depth = render_views(w["camera"], views, w["grid"])
    write_shard(Path(chunk_dir), chunk_name(k), {"rgb": rgb, "depth": depth}, len(views))
    return len(views)


@owns_output("cache")
def build_cache(world_dir: str | Path, out: str | Path, cfg: Preset, progress: bool = True,
                only_chunks: list[int] | None = None) -> dict:
    """Render every free view of ``world_dir`` into ``out`` (resumable); returns a summary.

    ``only_chunks`` renders just those chunks and writes no manifest (for benchmarks).
    """
    from cadence_bullet.world.spec import load_grids

    world_dir, out = Path(world_dir).resolve(), Path(out)
    world, wcfg, grids = load_grids(world_dir)
    occupied = grids["occupied"]
    request = {"schema_version": SCHEMA_VERSION,
               "world": {"seed": world["seed"], "preset": world["preset"],
                         "world_json_sha256": sha256_file(world_dir / "world.json")},
               "camera": dataclasses.asdict(cfg.camera), "chunk_cells": cfg.cache.chunk_cells}
    check_or_write_request(out / "cache.json", request)
    chunks, chunk_idx, row_idx = plan_chunks(occupied, cfg.cache.chunk_cells)
    chunk_dir = out / "chunks"
    chunk_dir.mkdir(parents=True, exist_ok=True)
    todo = [k for k, v in enumerate(chunks) if shard_checksums(chunk_dir, chunk_name(k), ARRAYS, len(v)) is None]
    total = sum(len(v) for v in chunks)
    if only_chunks is not None:
        todo = [k for k in todo if k in set(only_chunks)]
        total = sum(len(chunks[k]) for k in only_chunks)
    jobs = [(k, str(chunk_dir), chunks[k]) for k in todo]
    init_args = (str(world_dir), dataclasses.asdict(cfg.camera), wcfg.size_m, wcfg.grid_res_m, wcfg.flight_alt_m)
    rendered = run_jobs(_render_chunk, jobs, _init_worker, init_args, cfg.cache.workers, progress, total=total,
                        done=total - sum(len(j[2]) for j in jobs), desc="cache")
    if only_chunks is not None:
        return {"n_views": total, "n_chunks": len(only_chunks), "rendered": rendered, "bytes": None}
    atomic_write_npz(out / "index.npz", {"chunk": chunk_idx, "row": row_idx}, compress=True)
    entries = []
    for k, v in enumerate(chunks):
        meta = json.loads((chunk_dir / f"{chunk_name(k)}.json").read_text())
        entries.append({"index": k, "count": len(v), "sha256": meta["sha256"]})
    size = sum(f.stat().st_size for n in ARRAYS for f in chunk_dir.glob(f"*.{n}.npy"))
    old = json.loads((out / "manifest.json").read_text()) if (out / "manifest.json").is_file() else {}
    manifest = {**request, "kind": "observation_cache", "world_dir": str(world_dir),
                "grid": {"cells": wcfg.grid_cells, "grid_res_m": wcfg.grid_res_m, "flight_alt_m": wcfg.flight_alt_m,
                         "size_m": wcfg.size_m},
                "image": {"height_px": cfg.camera.height_px, "width_px": cfg.camera.width_px},
                "depth": {"dtype": "uint16", "unit": "cm", "kind": cfg.camera.depth_kind},
                "n_views": total, "n_free_cells": int((~occupied).sum()), "n_chunks": len(chunks),
                "arrays": sorted(set(ARRAYS) | set(old.get("arrays", []))),  # keep arrays added later
                "predictions": old.get("predictions", {}), "latest_predictions": old.get("latest_predictions"),
                "bytes": size, "chunks": entries}
    atomic_write_json(out / "manifest.json", manifest)
    return {"n_views": total, "n_chunks": len(chunks), "rendered": rendered, "bytes": size}


@dataclass(frozen=True)
class Observation:
    """Views into the cache (read-only): rgb (H, W, 3) uint8, depth_cm (H, W) uint16."""

    rgb: np.ndarray
    depth_cm: np.ndarray

    @property
    def depth_m(self) -> np.ndarray:
        """(H, W) float32 metres."""
        return cm_to_depth(self.depth_cm)


class Cache:
    """Look up cached observations by (ix, iy, heading); no PyBullet involved.

    Args:
        folder: a cache folder written by ``build_cache``.
    """

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.manifest = read_manifest(self.folder, "scripts/build_cache.py")
        with np.load(self.folder / "index.npz") as z:
            self.chunk, self.row = z["chunk"], z["row"]
        self.n = self.chunk.shape[0]
        self._maps: dict[str, list] = {}

    def register_predictions(self, model_sha: str, info: dict) -> None:
        """Record a depth network's predictions, already written beside every chunk, in the
        manifest (and as the latest); the arrays are listed in ``info["arrays"]``."""
        manifest = read_manifest(self.folder, "scripts/build_cache.py")
        manifest["predictions"][model_sha] = info
        manifest["latest_predictions"] = model_sha
        manifest["arrays"] = sorted(set(manifest["arrays"]) | set(info["arrays"]))
        atomic_write_json(self.folder / "manifest.json", manifest)
        self.manifest = manifest

    def array(self, name: str) -> list[np.ndarray]:
        """The memory-mapped chunk arrays of ``name`` ('rgb', 'depth', or a prediction)."""
        if name not in self._maps:
            self._maps[name] = [np.load(self._chunk_file(name, k), mmap_mode="r")
                                for k in range(self.manifest["n_chunks"])]
        return self._maps[name]

    def _chunk_file(self, name: str, k: int) -> Path:
        f = self.folder / "chunks" / f"{chunk_name(k)}.{name}.npy"
        if not f.is_file():
            raise DatasetError(f"{f}: missing (cache array {name!r} not built)")
        return f

    def read_chunk(self, name: str, k: int) -> np.ndarray:
        """Chunk ``k`` of array ``name`` read into memory (no mapping kept: a caller that converts
        each chunk once does not keep the file's pages resident)."""
        return np.load(self._chunk_file(name, k))

    def locate(self, ix: int, iy: int, heading: int) -> tuple[int, int]:
        """(chunk, row) of a view; raises DatasetError for an occupied or out-of-map cell."""
        if not (0 <= ix < self.n and 0 <= iy < self.n and 0 <= heading < 4):
            raise DatasetError(f"view ({ix}, {iy}, {heading}) is outside the {self.n} x {self.n} x 4 cache")
        k = int(self.chunk[ix, iy, heading])
        if k < 0:
            raise DatasetError(f"cell ({ix}, {iy}) is occupied: the cache holds no view there")
        return k, int(self.row[ix, iy, heading])

    def observe(self, ix: int, iy: int, heading: int) -> Observation:
        """The cached RGB and ground-truth depth at cell (ix, iy) facing heading index 0..3."""
        k, r = self.locate(ix, iy, heading)
        return Observation(self.array("rgb")[k][r], self.array("depth")[k][r])
