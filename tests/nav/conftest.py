import pytest

from cadence_bullet.config import apply_overrides, get_preset


@pytest.fixture(scope="session")
def nav_data(tiny_world, tmp_path_factory):
    """Tiny world -> cache with the predictions of a 1-epoch tiny model, and episode sets."""
    from cadence_bullet.data.cache import build_cache
    from cadence_bullet.data.collect import collect_rgbd
    from cadence_bullet.data.paths import make_paths
    from cadence_bullet.perception.predict import predict_into_cache
    from cadence_bullet.perception.train import train_mde

    root = tmp_path_factory.mktemp("nav")
    cfg = get_preset("tiny")
    collect_rgbd(tiny_world, root / "ds", apply_overrides(cfg, {"collect": {"n_samples": 32}}), seed=1,
                 progress=False)
    train_mde(root / "ds", root / "model", apply_overrides(cfg.mde, {"epochs": 1}), progress=False,
              log=lambda *a: None)
    build_cache(tiny_world, root / "cache", cfg, progress=False)
    predict_into_cache(root / "cache", root / "model", progress=False)
    make_paths(tiny_world, root / "paths", cfg, seed=0)
    return root / "cache", root / "paths", cfg
