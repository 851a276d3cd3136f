import pytest


@pytest.fixture(scope="session")
def nav_data(tiny_pipeline):
    """(cache with the predictions of a 1-epoch tiny model, episode sets, the tiny preset): the
    shared tiny pipeline's, read-only."""
    return tiny_pipeline["cache"], tiny_pipeline["paths"], tiny_pipeline["cfg"]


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
