"""preview.png of a data set: RGB over colourised depth for a few evenly spaced samples."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from cadence_bullet.data.shards import read_manifest
from cadence_bullet.fsutil import atomic_write_bytes
from cadence_bullet.world.grid import cm_to_depth


def colourise_depth(depth_m: np.ndarray, max_m: float = 255.0) -> np.ndarray:
    """(H, W) metres -> (H, W, 3) uint8 RGB, log scale, near = warm, far = cool."""
    t = np.log(np.clip(depth_m, 1.0, max_m)) / np.log(max_m)
    bgr = cv2.applyColorMap((255 * (1 - t)).astype(np.uint8), cv2.COLORMAP_TURBO)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def write_preview(folder: Path, n: int = 8, cols: int = 4) -> Path:
    folder = Path(folder)
    m = read_manifest(folder, "cadence collect")
    total = m["n_samples"]
    picks = np.linspace(0, total - 1, min(n, total)).astype(int)
    tiles = []
    for i in picks:
        s = m["shards"][i // m["shards"][0]["count"]] if m["shards"][0]["count"] else m["shards"][0]
        j = i - s["start"]
        rgb = np.load(folder / s["files"]["rgb"], mmap_mode="r")[j]
        depth = cm_to_depth(np.load(folder / s["files"]["depth"], mmap_mode="r")[j])
        tile = np.vstack([rgb, colourise_depth(depth, m["depth"]["max_m"])])
        scale = max(1, 256 // tile.shape[1])
        tiles.append(cv2.resize(tile, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST))
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    grid = np.vstack([np.hstack(tiles[r:r + cols]) for r in range(0, len(tiles), cols)])
    ok, png = cv2.imencode(".png", cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
    assert ok
    atomic_write_bytes(folder / "preview.png", png.tobytes())
    return folder / "preview.png"
