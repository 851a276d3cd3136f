"""Live/cache move agreement on quick worlds of three seeds: 2,000 random moves flown by the
ray-tested drone and on the cache's grid motion (the tabulated free steps), and, for comparison,
on a grid motion from the occupancy grid alone (the rule before the table)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from cadence_bullet.config import get_preset


def run(seed: int = 7, log=print, n_moves: int = 2000) -> dict:
    from cadence_bullet.sim._bullet import pybullet as p
    from cadence_bullet.sim.drone import KinematicDrone
    from cadence_bullet.sim.free_steps import move_agreement, world_motion
    from cadence_bullet.sim.scene import load_world
    from cadence_bullet.world.build import generate_world
    from cadence_bullet.world.motion import GridMotion

    cfg = get_preset("quick")
    out: dict = {"per_world": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for s in (seed, seed + 1, seed + 2):
            world = Path(tmp) / f"quick-{s}"
            generate_world(cfg.world, s, "quick", world)
            scene = load_world(world, render=False)
            t = time.perf_counter()
            grid, _ = world_motion(world, cfg.drone, scene=scene)
            table_s = time.perf_counter() - t
            drone = KinematicDrone(scene, cfg.drone)
            agree, _ = move_agreement(drone, grid, n_moves, seed=s)
            occupancy_only = GridMotion(grid.occupied, cfg.world.grid_res_m, cfg.drone.move_magnitudes_m)
            old, _ = move_agreement(drone, occupancy_only, n_moves, seed=s)
            p.disconnect(scene.client)
            out["per_world"][f"quick-{s}"] = {"agreement": agree, "occupancy_only_agreement": old,
                                              "table_s": round(table_s, 2)}
            log(f"quick-{s}: {agree:.2%} of {n_moves} random moves agree live/cache "
                f"(occupancy grid alone: {old:.2%}); move table {table_s:.1f} s")
    out["live_cache_move_agreement"] = min(w["agreement"] for w in out["per_world"].values())
    out["occupancy_only_move_agreement"] = min(w["occupancy_only_agreement"] for w in out["per_world"].values())
    log(f"live_cache_move_agreement {out['live_cache_move_agreement']:.2%} (target 100%) on the worst of 3 worlds")
    return out
