"""The committed quick depth network still predicts what it predicted when it was committed.

``models/quick-7/forward-check.npz`` holds four RGB views of the committed tiny world at the
network's image size (72 x 128) and the network's predictions at every width, in cm (uint16).
A change that breaks loading, the network's code or the shipped weights fails here. Regenerate it
after committing new weights: ``python tests/perception/test_committed_model.py --write``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "models" / "quick-7" / "mde-slim-I"
CHECK = REPO / "models" / "quick-7" / "forward-check.npz"


def _views() -> np.ndarray:
    """Four (72, 128, 3) uint8 views of worlds/tiny-7, rendered with the quick camera."""
    import tempfile

    from cadence_bullet.config import apply_overrides, get_preset
    from cadence_bullet.data.collect import collect_rgbd
    from cadence_bullet.data.dataset import RGBDDataset

    cfg = apply_overrides(get_preset("tiny"), {"camera": {"width_px": 128, "height_px": 72},
                                               "collect": {"n_samples": 24, "shard_size": 24}})
    with tempfile.TemporaryDirectory() as tmp:
        collect_rgbd(REPO / "worlds" / "tiny-7", Path(tmp) / "ds", cfg, seed=0, progress=False)
        ds = RGBDDataset(Path(tmp) / "ds", "train")
        return np.stack([ds[i]["rgb"].numpy().transpose(1, 2, 0) for i in range(4)])


def write() -> None:
    from cadence_bullet.fsutil import atomic_write_npz
    from cadence_bullet.perception.model_folder import load_model
    from cadence_bullet.perception.predict import predict_views

    net = load_model(MODEL)
    rgb = _views()
    atomic_write_npz(CHECK, {"rgb": rgb, "rhos": np.array(net.rhos),
                             **{f"cm_{r:g}": predict_views(net, rgb, r) for r in net.rhos}})


@pytest.mark.numerics
def test_the_committed_depth_network_predicts_what_it_did_when_committed():
    import torch

    from cadence_bullet.perception.model_folder import load_model
    from cadence_bullet.perception.predict import predict_views

    torch.set_num_threads(1)
    net = load_model(MODEL)
    with np.load(CHECK) as z:
        assert list(z["rhos"]) == list(net.rhos)
        for r in net.rhos:
            got = predict_views(net, z["rgb"], r).astype(np.int64)
            want = z[f"cm_{r:g}"].astype(np.int64)
            # float rounding of other CPU kernels moves a prediction by a fraction of a cm (a pixel may
            # round to the next cm); broken weights or code move it by metres
            assert np.abs(got - want).max() <= 3, (r, np.abs(got - want).max())
            assert want.std() > 100  # the check itself is not flat: depths vary by metres


if __name__ == "__main__" and sys.argv[1:] == ["--write"]:
    write()
