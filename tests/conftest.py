"""Shared fixtures: tiny worlds generated once per test session (headless, seconds)."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from cadence_bullet.config import apply_overrides, get_preset  # noqa: E402
from cadence_bullet.world.build import generate_world  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def tiny_cfg():
    return get_preset("tiny")


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory, tiny_cfg) -> Path:
    """The tiny preset's world, seed 7, in a temporary folder."""
    out = tmp_path_factory.mktemp("worlds") / "tiny-7"
    generate_world(tiny_cfg.world, 7, "tiny", out)
    return out


@pytest.fixture(scope="session")
def tiny_world_fine(tmp_path_factory, tiny_cfg) -> Path:
    """The tiny world on a 1 m grid: 48 x 48 = 2,304 cells for the ray-agreement test."""
    out = tmp_path_factory.mktemp("worlds") / "tiny-7-fine"
    generate_world(apply_overrides(tiny_cfg.world, {"grid_res_m": 1.0}), 7, "tiny", out)
    return out


@pytest.fixture(scope="session")
def stages(tiny_world, tmp_path_factory):
    """Small real artefacts of every stage: a tiny dataset, a 1-epoch model, a cache, two path sets."""
    from cadence_bullet.data.cache import build_cache
    from cadence_bullet.data.collect import collect_rgbd
    from cadence_bullet.data.paths import make_paths
    from cadence_bullet.perception.train import train_mde

    root = tmp_path_factory.mktemp("bad")
    cfg = get_preset("tiny")
    collect_rgbd(tiny_world, root / "ds", apply_overrides(cfg, {"collect": {"n_samples": 24, "shard_size": 8}}),
                 seed=3, progress=False)
    train_mde(root / "ds", root / "model", apply_overrides(cfg.mde, {"epochs": 1}), progress=False,
              log=lambda *a: None)
    build_cache(tiny_world, root / "cache", cfg, progress=False)
    make_paths(tiny_world, root / "paths", cfg, seed=0)
    generate_world(cfg.world, 17, "tiny", root / "tiny-17")
    make_paths(root / "tiny-17", root / "paths-17", cfg, seed=0)
    return {"root": root, "world": tiny_world}


@pytest.fixture(autouse=True)
def _one_torch_thread_per_worker():
    """pytest -n 2 runs two workers on two cores: one torch thread each. More threads oversubscribe
    the cores and slow torch-heavy tests several times over (a CLI call inside a test may set its
    own count); no result depends on the count."""
    import torch

    torch.set_num_threads(1)
