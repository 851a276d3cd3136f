"""A torch Dataset over one split of a collected RGB-D data set, with memory-mapped shards."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from cadence_bullet.config import SPLITS
from cadence_bullet.data.shards import read_manifest, verify_manifest_shards
from cadence_bullet.errors import DatasetError
from cadence_bullet.world.grid import cm_to_depth


class RGBDDataset(Dataset):
    """Samples of one split of a data set folder written by ``collect_rgbd``.

    Each item is a dict:
        rgb: (3, H, W) uint8 tensor; depth: (1, H, W) float32 tensor, metres;
        pose: (5,) float32 tensor (x, y, z metres, yaw, pitch degrees); index: int sample index.

    Args:
        folder: the data set folder.
        split: 'train', 'val', 'test' or 'all'.
    """

    def __init__(self, folder: str | Path, split: str = "train"):
        self.folder = Path(folder)
        self.manifest = read_manifest(self.folder, "scripts/collect_rgbd.py")
        if split != "all" and split not in SPLITS:
            raise DatasetError(f"split {split!r} is not one of {', '.join(SPLITS)}, all")
        verify_manifest_shards(self.folder, self.manifest, "scripts/collect_rgbd.py")
        try:
            labels = np.load(self.folder / self.manifest["splits"]["file"], allow_pickle=False)
        except (OSError, ValueError, KeyError) as e:
            raise DatasetError(f"{self.folder}: split labels unreadable ({type(e).__name__}: {e})") from None
        if labels.shape != (self.manifest.get("n_samples", len(labels)),):
            raise DatasetError(f"{self.folder / self.manifest['splits']['file']}: {labels.shape} labels for "
                               f"{self.manifest.get('n_samples')} samples")
        self.indices = np.arange(len(labels)) if split == "all" else np.flatnonzero(labels == SPLITS.index(split))
        self._starts = np.array([s["start"] for s in self.manifest["shards"]])
        self._maps: dict[int, dict[str, np.ndarray]] = {}

    def __len__(self) -> int:
        return len(self.indices)

    def _shard(self, k: int) -> dict[str, np.ndarray]:
        if k not in self._maps:  # opened lazily so that DataLoader workers each map their own
            files = self.manifest["shards"][k]["files"]
            self._maps[k] = {n: np.load(self.folder / f, mmap_mode="r") for n, f in files.items()}
        return self._maps[k]

    def __getitem__(self, item: int) -> dict:
        i = int(self.indices[item])
        k = int(np.searchsorted(self._starts, i, side="right") - 1)
        s = self._shard(k)
        j = i - int(self._starts[k])
        return {
            "rgb": torch.from_numpy(np.ascontiguousarray(s["rgb"][j]).transpose(2, 0, 1).copy()),
            "depth": torch.from_numpy(cm_to_depth(s["depth"][j]))[None],
            "pose": torch.from_numpy(np.asarray(s["pose"][j], np.float32).copy()),
            "index": i,
        }
