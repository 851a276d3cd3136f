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


def _fingerprint(root: Path) -> dict[str, tuple[int, int]]:
    return {p.relative_to(root).as_posix(): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="session")
def tiny_pipeline(tiny_world, tmp_path_factory):
    """The tiny pipeline, built once per test worker and shared read-only: ``ds`` (48 RGB-D samples
    of tiny-7 in shards of 16), ``model`` (the slimmable network after 1 epoch on it), ``cache``
    (tiny-7's observation cache with that model's predictions), ``paths`` (its episode sets).

    A test that changes one of them works on a copy (``shutil.copytree`` into its ``tmp_path``); the
    fixture checks at the end of the session that no file of it was written."""
    from cadence_bullet.data.cache import build_cache
    from cadence_bullet.data.collect import collect_rgbd
    from cadence_bullet.data.paths import make_paths
    from cadence_bullet.perception.predict import predict_into_cache
    from cadence_bullet.perception.train import train_mde

    root = tmp_path_factory.mktemp("pipeline")
    cfg = get_preset("tiny")
    collect_rgbd(tiny_world, root / "ds", apply_overrides(cfg, {"collect": {"n_samples": 48, "shard_size": 16}}),
                 seed=1, progress=False)
    train_mde(root / "ds", root / "model", apply_overrides(cfg.mde, {"epochs": 1}), progress=False,
              log=lambda *a: None)
    build_cache(tiny_world, root / "cache", cfg, progress=False)
    predict_into_cache(root / "cache", root / "model", progress=False)
    make_paths(tiny_world, root / "paths", cfg, seed=0)
    built = _fingerprint(root)
    yield {"root": root, "world": tiny_world, "cfg": cfg, **{k: root / k for k in ("ds", "model", "cache", "paths")}}
    after = _fingerprint(root)
    changed = sorted(k for k in built.keys() | after.keys() if built.get(k) != after.get(k))
    assert not changed, f"a test wrote into the shared tiny pipeline: {changed[:5]}"


@pytest.fixture(scope="session")
def stages(tiny_pipeline, tmp_path_factory):
    """Small real artefacts of every stage: the tiny pipeline's data set, model, cache and paths
    (under ``root``) and a second world, tiny-17, with its own path sets (``root/paths-17``)."""
    from cadence_bullet.data.paths import make_paths

    root = tiny_pipeline["root"]
    other = tmp_path_factory.mktemp("other-world")
    generate_world(tiny_pipeline["cfg"].world, 17, "tiny", other / "tiny-17")
    make_paths(other / "tiny-17", other / "paths-17", tiny_pipeline["cfg"], seed=0)
    return {"root": root, "world": tiny_pipeline["world"], "other": other}


@pytest.fixture(autouse=True)
def _one_torch_thread_per_worker():
    """pytest -n 2 runs two workers on two cores: one torch thread each. More threads oversubscribe
    the cores and slow torch-heavy tests several times over (a CLI call inside a test may set its
    own count); no result depends on the count."""
    import torch

    torch.set_num_threads(1)
