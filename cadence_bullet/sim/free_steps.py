"""The table of every free step of a world, computed once with the live drone, and the grid motion
over it.

Cache mode, A* and the live drone must move identically, or a policy trained on the cache meets
different transitions when it flies. So there is one definition of a free step,
:meth:`cadence_bullet.sim.drone.KinematicDrone.free_steps` (occupancy and the distance sensor),
and the grid motion is that definition tabulated for every free cell and heading. The table is
stored in the world folder under ``moves/`` (a few kB; a few seconds to compute for quick), keyed by
the world's checksum and every drone setting the definition reads, and recomputed when missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cadence_bullet.config import DroneConfig
from cadence_bullet.errors import WorldSpecError
from cadence_bullet.fsutil import atomic_write_npz, json_bytes, sha256_bytes
from cadence_bullet.world.motion import GridMotion
from cadence_bullet.world.spec import load_grids, world_checksum

VERSION = 1
_BATCH_POSES = 2048  # forward bundles per ray-test call (2048 x 153 rays)


def moves_key(world_dir: Path, drone: DroneConfig) -> str:
    """16 hex digits naming the table: the world's checksum, the sensing settings, the version."""
    # the fields free_steps reads (the world's vertical margin is in world.json)
    sensing = {k: getattr(drone, k) for k in ("collision_threshold_m", "body_half_width_m", "range_max_m")}
    return sha256_bytes(json_bytes({"world_json_sha256": world_checksum(world_dir), "drone": sensing,
                                    "version": VERSION}))[:16]


def compute_step_table(drone) -> np.ndarray:
    """(4, n, n) bool: ``free_steps`` of the drone for every cell and heading (False from occupied cells)."""
    occupied = drone.scene.grids["occupied"]
    ix, iy = np.nonzero(~occupied)
    n = occupied.shape[0]
    table = np.zeros((4, n, n), bool)
    for h in range(4):
        for s in range(0, len(ix), _BATCH_POSES):
            bx, by = ix[s:s + _BATCH_POSES], iy[s:s + _BATCH_POSES]
            table[h, bx, by] = drone.free_steps(bx, by, np.full(len(bx), h))
    return table


def step_table(world_dir: str | Path, drone: DroneConfig, scene=None) -> tuple[np.ndarray, str]:
    """The world's table of free steps for these drone settings, and its key.

    Read from ``WORLD/moves/KEY.npz``; computed with a live drone (in ``scene``, or a new PyBullet
    client) and written there when missing or unreadable. A read-only world folder is fine: the
    table is then computed each time.
    """
    from cadence_bullet.sim.drone import KinematicDrone
    from cadence_bullet.sim.scene import load_world

    world_dir = Path(world_dir)
    key = moves_key(world_dir, drone)
    path = world_dir / "moves" / f"{key}.npz"
    n = load_grids(world_dir)[1].grid_cells
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                table = z["step_free"]
            if table.shape == (4, n, n) and table.dtype == bool:
                return table, key
        except (OSError, ValueError, KeyError, EOFError):
            pass  # corrupt: computed again below
    own = scene is None
    if own:
        scene = load_world(world_dir, render=False)
    try:
        table = compute_step_table(KinematicDrone(scene, drone))
    finally:
        if own:
            from cadence_bullet.sim._bullet import pybullet as p

            p.disconnect(scene.client)
    try:
        atomic_write_npz(path, {"step_free": table})
    except OSError:
        pass  # read-only world folder
    return table, key


def world_motion(world_dir: str | Path, drone: DroneConfig, scene=None) -> tuple[GridMotion, str]:
    """The grid motion of the live drone on this world (cache mode, A*), and the table's key."""
    world_dir = Path(world_dir)
    _, wcfg, grids = load_grids(world_dir)
    table, key = step_table(world_dir, drone, scene)
    for m in drone.move_magnitudes_m:
        if abs(m / wcfg.grid_res_m - round(m / wcfg.grid_res_m)) > 1e-9:
            raise WorldSpecError(f"{world_dir}: drone.move_magnitudes_m {m:g} is not a multiple of the grid's "
                                 f"{wcfg.grid_res_m:g} m")
    return GridMotion(grids["occupied"], wcfg.grid_res_m, drone.move_magnitudes_m, step_free=table), key


def move_agreement(drone, grid: GridMotion, n_moves: int, seed: int) -> tuple[float, list[tuple[int, int, int, int]]]:
    """Fly ``n_moves`` random moves (random free cell, heading and move action) with the live drone
    and on the grid motion; the share that end in the same cell for the same reason, and the
    (ix, iy, heading, action) of those that do not."""
    free = np.argwhere(~grid.occupied)
    rng = np.random.default_rng(seed)
    bad = []
    for _ in range(n_moves):
        ix, iy = (int(v) for v in free[rng.integers(len(free))])
        h, a = int(rng.integers(4)), int(rng.integers(2, len(grid.actions)))
        drone.place(ix, iy, h)
        r = drone.step(a)
        gx, gy, gh, _, stopped = grid.step(ix, iy, h, a)
        if (r.ix, r.iy, r.heading, r.stopped_by) != (gx, gy, gh, stopped):
            bad.append((ix, iy, h, a))
    return 1.0 - len(bad) / n_moves, bad
