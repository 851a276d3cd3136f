import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from cadence_bullet.config import apply_overrides
from cadence_bullet.data.cache import Cache, build_cache
from cadence_bullet.errors import DatasetError
from cadence_bullet.sim.camera import Camera
from cadence_bullet.sim.scene import load_world
from cadence_bullet.world.motion import HEADINGS_DEG


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny_cache(tiny_world, tiny_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("cache") / "c"
    build_cache(tiny_world, out, tiny_cfg, progress=False)
    return out


def test_every_free_view_is_indexed(tiny_cache, tiny_world):
    cache = Cache(tiny_cache)
    with np.load(tiny_world / "occupancy.npz") as z:
        occ = z["occupied"]
    assert cache.manifest["n_views"] == 4 * int((~occ).sum())
    assert ((cache.chunk >= 0) == ~occ[..., None]).all()
    pairs = {(int(k), int(r)) for k, r in zip(cache.chunk[cache.chunk >= 0], cache.row[cache.chunk >= 0], strict=True)}
    assert len(pairs) == cache.manifest["n_views"]  # one row per view, no two views share one


def test_cached_views_equal_live_renders(tiny_cache, tiny_world, tiny_cfg):
    cache = Cache(tiny_cache)
    scene = load_world(tiny_world, collision=False)
    cam = Camera(scene.client, tiny_cfg.camera)
    free = np.argwhere(cache.chunk[..., 0] >= 0)
    for ix, iy in free[:: max(1, len(free) // 12)]:
        for h in range(4):
            x, y = -24 + (ix + 0.5) * 2.0, -24 + (iy + 0.5) * 2.0
            rgb, depth = cam.render(x, y, 4.0, HEADINGS_DEG[h])
            obs = cache.observe(int(ix), int(iy), h)
            assert np.array_equal(obs.depth_cm, np.round(depth * 100).astype(np.uint16))  # bit-exact
            assert np.array_equal(obs.rgb, rgb)
            assert np.allclose(obs.depth_m, depth, atol=0.005)


def test_occupied_and_outside_views_are_clear_errors(tiny_cache):
    cache = Cache(tiny_cache)
    ix, iy = np.argwhere(cache.chunk[..., 0] < 0)[0]
    with pytest.raises(DatasetError, match="is occupied"):
        cache.observe(int(ix), int(iy), 0)
    with pytest.raises(DatasetError, match="outside"):
        cache.observe(99, 0, 0)
    with pytest.raises(DatasetError, match="not built"):
        cache.array("pred-0000-rho0.5")


def test_workers_and_resume_give_identical_files(tiny_cache, tiny_world, tiny_cfg, tmp_path):
    two = tmp_path / "two"
    build_cache(tiny_world, two, apply_overrides(tiny_cfg, {"cache": {"workers": 2}}), progress=False)
    strip = lambda f: {k: v for k, v in f.items() if k != "manifest.json"}  # noqa: E731 (world_dir differs)
    assert strip(_files(two)) == strip(_files(tiny_cache))
    copy = tmp_path / "copy"
    shutil.copytree(tiny_cache, copy)
    (copy / "chunks" / "chunk_00002.rgb.npy").unlink()
    summary = build_cache(tiny_world, copy, tiny_cfg, progress=False)
    count = json.loads((tiny_cache / "manifest.json").read_text())["chunks"][2]["count"]
    assert summary["rendered"] == count
    assert strip(_files(copy)) == strip(_files(tiny_cache))


def test_a_cache_built_with_a_relative_world_works_from_any_directory(tiny_world, tiny_cfg, tmp_path, monkeypatch):
    from cadence_bullet.nav.backends import CacheBackend

    shutil.copytree(tiny_world, tmp_path / "a" / "tiny-7")
    monkeypatch.chdir(tmp_path / "a")
    build_cache(Path("tiny-7"), Path("cache"), tiny_cfg, progress=False)
    monkeypatch.chdir(tmp_path)
    world = Path(Cache(tmp_path / "a" / "cache").manifest["world_dir"])
    assert world.is_absolute() and world == (tmp_path / "a" / "tiny-7").resolve()
    assert CacheBackend(tmp_path / "a" / "cache", tiny_cfg, ground_truth=True).motion.n == 24
