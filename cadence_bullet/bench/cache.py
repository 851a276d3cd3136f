"""Cache benchmark: build rate with 1 and 2 workers, lookups, A* paths, sizes on disk."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from cadence_bullet.config import apply_overrides, get_preset
from cadence_bullet.data.cache import Cache, build_cache
from cadence_bullet.data.planning import Planner
from cadence_bullet.world.build import generate_world, world_solids
from cadence_bullet.world.layout import generate_objects
from cadence_bullet.world.motion import GridMotion
from cadence_bullet.world.occupancy import build_grids
from cadence_bullet.world.spec import load_grids


def run(seed: int = 7, log=print) -> dict:
    out: dict = {}
    cfg = get_preset("quick")
    with tempfile.TemporaryDirectory() as tmp:
        world = Path(tmp) / "quick"
        generate_world(cfg.world, seed, "quick", world)
        occ = load_grids(world)[2]["occupied"]
        # 1 worker on 4 chunks (a rate), then the whole cache with 2 workers
        t = time.perf_counter()
        s1 = build_cache(world, Path(tmp) / "c1", cfg, progress=False, only_chunks=[0, 1, 2, 3])
        out["build_views_per_s_1w"] = round(s1["n_views"] / (time.perf_counter() - t), 1)
        t = time.perf_counter()
        s2 = build_cache(world, Path(tmp) / "c2", apply_overrides(cfg, {"cache": {"workers": 2}}), progress=False)
        out["build_views_per_s_2w"] = round(s2["n_views"] / (time.perf_counter() - t), 1)
        out["cache_bytes_quick"] = int(s2["bytes"])
        out["cache_views_quick"] = int(s2["n_views"])
        log(f"build: {out['build_views_per_s_1w']:.0f} views/s with 1 worker, {out['build_views_per_s_2w']:.0f} "
            f"with 2 ({out['build_views_per_s_2w'] / out['build_views_per_s_1w']:.2f}x); quick cache "
            f"{s2['n_views']} views, {s2['bytes'] / 1e6:.0f} MB")

        cache = Cache(Path(tmp) / "c2")
        free = np.argwhere(~occ)
        rng = np.random.default_rng(0)
        q = free[rng.integers(len(free), size=20000)]
        hs = rng.integers(4, size=20000)
        for (ix, iy), h in zip(q[:2000], hs[:2000], strict=True):  # warm the page cache and the maps
            cache.observe(int(ix), int(iy), int(h))
        t = time.perf_counter()
        acc = 0
        for (ix, iy), h in zip(q, hs, strict=True):
            obs = cache.observe(int(ix), int(iy), int(h))
            acc += int(obs.depth_cm[0, 0])  # touch the data
        out["lookups_per_s"] = round(len(q) / (time.perf_counter() - t), 1)

        from cadence_bullet.bench.render import _views_per_s, free_poses
        from cadence_bullet.sim.camera import Camera
        from cadence_bullet.sim.scene import load_world

        scene = load_world(world, collision=False)
        out["live_views_per_s"] = round(_views_per_s(Camera(scene.client, cfg.camera).render,
                                                     free_poses(scene.grids, cfg.world.size_m, 100), 1.5), 1)
        log(f"lookups: {out['lookups_per_s']:.0f} observe()/s vs live render {out['live_views_per_s']:.0f} views/s "
            f"at {cfg.camera.width_px}x{cfg.camera.height_px} = {out['lookups_per_s'] / out['live_views_per_s']:.0f}x")

        motion = GridMotion(occ, cfg.world.grid_res_m, cfg.drone.move_magnitudes_m)
        planner = Planner(motion, cfg.world.grid_res_m, cfg.paths.goal_radius_m)
        t, found = time.perf_counter(), 0
        while time.perf_counter() - t < 3.0:
            s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
            found += planner.astar((int(s[0]), int(s[1]), int(rng.integers(4))), (int(g[0]), int(g[1]))) is not None
        out["astar_paths_per_s"] = round(found / (time.perf_counter() - t), 1)
        t, n_bfs = time.perf_counter(), 0
        while time.perf_counter() - t < 2.0:
            s = free[rng.integers(len(free))]
            planner.goal_distance_map(planner.bfs((int(s[0]), int(s[1]), 0)))
            n_bfs += 1
        out["bfs_per_s"] = round(n_bfs / (time.perf_counter() - t), 1)
        log(f"planning: {out['astar_paths_per_s']:.0f} A* paths/s (single query), {out['bfs_per_s']:.0f} BFS/s "
            f"(each gives the optimal length to every target)")

    paper = get_preset("paper")
    n = paper.world.grid_cells
    paper_occ = build_grids(world_solids(generate_objects(paper.world, seed)), paper.world)["occupied"]
    free_fraction = float((~paper_occ).mean())
    per_view = paper.camera.width_px * paper.camera.height_px * (3 + 2) + 2 * 128  # rgb + depth + npy headers
    out["cache_bytes_paper_est"] = int(n * n * free_fraction * 4 * per_view)
    log(f"paper cache (computed: {n}x{n} cells x {free_fraction:.2f} free x 4 headings x "
        f"{paper.camera.width_px}x{paper.camera.height_px} RGB + uint16 depth): "
        f"{out['cache_bytes_paper_est'] / 1e9:.0f} GB")
    log(f"targets: >= 50,000 lookups/s ({out['lookups_per_s'] / 5e4:.2f}x), >= 500x live "
        f"({out['lookups_per_s'] / out['live_views_per_s'] / 500:.2f}x)")
    return out
