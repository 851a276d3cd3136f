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


@pytest.fixture(scope="session")
def two_worlds(nav_data, tmp_path_factory):
    """Two tiny worlds (seeds 7 and 8) laid out as the stages' default folders under one root
    (worlds/W, caches/W, worlds/W/paths), each cache with the predictions of nav_data's model."""
    from cadence_bullet.data.cache import build_cache
    from cadence_bullet.data.paths import make_paths
    from cadence_bullet.perception.predict import predict_into_cache
    from cadence_bullet.world.build import generate_world

    cache7, _, cfg = nav_data
    root = tmp_path_factory.mktemp("two-worlds")
    worlds = []
    for seed in (7, 8):
        world = root / "worlds" / f"tiny-{seed}"
        generate_world(cfg.world, seed, "tiny", world)
        build_cache(world, root / "caches" / world.name, cfg, progress=False)
        predict_into_cache(root / "caches" / world.name, cache7.parent / "model", progress=False)
        make_paths(world, world / "paths", cfg, seed=0)
        worlds.append(world)
    return root, worlds, cfg
