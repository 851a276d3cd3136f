"""Render benchmark: RGB+depth views per second on the quick world, against a naive scene.

The naive baseline is what common PyBullet environments do: one primitive body per object part
(boxes, cylinders, spheres in flat colours) rendered with shadows on. Both run in this process on
the same poses. Also: distance-sensor readings per second.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from cadence_bullet.config import CameraConfig, get_preset
from cadence_bullet.sim._bullet import pybullet as p
from cadence_bullet.sim.camera import Camera
from cadence_bullet.sim.range_sensor import RangeSensor
from cadence_bullet.sim.scene import connect, load_world
from cadence_bullet.world.build import generate_world
from cadence_bullet.world.geometry import object_geometry
from cadence_bullet.world.grid import Grid
from cadence_bullet.world.textures import draw_texture

RESOLUTIONS = ((256, 144), (128, 72))


def free_poses(grids: dict, size_m: float, n: int, seed: int = 0) -> np.ndarray:
    """(n, 4) poses (x, y, z, yaw) at free cell centres facing one of the four headings."""
    rng = np.random.default_rng(seed)
    free = np.argwhere(~grids["occupied"])
    cells = free[rng.integers(len(free), size=n)]
    grid = Grid(size_m, size_m / grids["occupied"].shape[0], float(grids["flight_alt_m"].ravel()[0]))
    x, y = grid.centre(cells[:, 0], cells[:, 1])
    return np.column_stack([x, y, np.full(n, grid.alt_m), 90.0 * rng.integers(4, size=n)])


def naive_scene(world: dict) -> int:
    """One primitive body per object part in a new client: houses as boxes, trees as a cylinder
    and a sphere, cars as boxes, flat surfaces as thin boxes; flat colours."""
    c = connect()
    colour = {}
    for o in world["objects"]:
        visuals, _ = object_geometry(o)
        for material, v, _f in visuals:
            if material not in colour:
                colour[material] = list(draw_texture(material, 16, 0).reshape(-1, 3).mean(0) / 255) + [1.0]
            lo, hi = v.min(0), v.max(0)
            half = np.maximum((hi - lo) / 2, 0.01)
            centre = (lo + hi) / 2
            if o["kind"] == "tree" and material.startswith("leaves"):
                vs = p.createVisualShape(p.GEOM_SPHERE, radius=float(half[:2].mean()), rgbaColor=colour[material],
                                         physicsClientId=c)
            elif o["kind"] in ("tree", "pole") and material in ("bark", "metal") and half[2] > 1.0:
                vs = p.createVisualShape(p.GEOM_CYLINDER, radius=float(half[:2].mean()), length=float(2 * half[2]),
                                         rgbaColor=colour[material], physicsClientId=c)
            else:
                vs = p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=colour[material],
                                         physicsClientId=c)
            p.createMultiBody(0, -1, vs, centre.tolist(), physicsClientId=c)
    plane = p.createVisualShape(p.GEOM_BOX, halfExtents=[500, 500, 0.01], rgbaColor=[0.3, 0.5, 0.2, 1],
                                physicsClientId=c)
    p.createMultiBody(0, -1, plane, [0, 0, -0.02], physicsClientId=c)
    return c


def _views_per_s(render, poses: np.ndarray, min_s: float = 2.0) -> float:
    for x, y, z, yaw in poses[:5]:  # warm-up
        render(x, y, z, yaw)
    n, t0 = 0, time.perf_counter()
    while True:
        for x, y, z, yaw in poses:
            render(x, y, z, yaw)
            n += 1
        if time.perf_counter() - t0 >= min_s:
            return n / (time.perf_counter() - t0)


def run(seed: int = 7, log=print) -> dict:
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        cfg = get_preset("quick")
        generate_world(cfg.world, seed, "quick", Path(tmp) / "quick")
        scene = load_world(Path(tmp) / "quick")
        naive = naive_scene(scene.world)
        poses = free_poses(scene.grids, cfg.world.size_m, 200)
        for w, h in RESOLUTIONS:
            cam_cfg = CameraConfig(width_px=w, height_px=h)
            ours = _views_per_s(Camera(scene.client, cam_cfg).render, poses)
            base = _views_per_s(Camera(naive, CameraConfig(width_px=w, height_px=h, shadows=True)).render, poses)
            out[f"views_per_s_{w}x{h}"] = round(ours, 1)
            out[f"naive_views_per_s_{w}x{h}"] = round(base, 1)
            log(f"{w}x{h}: {ours:7.1f} views/s (RGB + depth, TinyRenderer, one process) vs naive "
                f"{base:6.1f} views/s = {ours / base:.2f}x")
        sensor = RangeSensor(scene.client, cfg.drone.range_max_m, cfg.drone.body_half_width_m,
                             cfg.world.vertical_margin_m)
        t0, n = time.perf_counter(), 0
        while time.perf_counter() - t0 < 1.0:
            sensor.measure(poses)
            n += len(poses)
        out["range_queries_per_s"] = round(n / (time.perf_counter() - t0), 1)
        out["rays_per_range_query"] = 3 * sensor.rays_per_direction
        out["triangles_quick"] = scene.triangles
        log(f"distance sensor: {out['range_queries_per_s']:.0f} readings/s (forward, right, left; "
            f"{out['rays_per_range_query']} rays each)")
        log(f"targets: >= 60 views/s at 256x144 ({out['views_per_s_256x144'] / 60:.2f}x), >= 200 at 128x72 "
            f"({out['views_per_s_128x72'] / 200:.2f}x), >= 2x naive "
            f"({min(out[f'views_per_s_{w}x{h}'] / out[f'naive_views_per_s_{w}x{h}'] for w, h in RESOLUTIONS):.2f}x)")
    return out
