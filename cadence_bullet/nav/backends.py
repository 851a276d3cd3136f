"""Where the navigation env's motion and depth maps come from.

Both backends answer the same two questions, on the flight grid:

- ``move(ix, iy, heading, action)`` -> (ix, iy, heading, stopped_by): one motion action with the
  drone's collision avoidance;
- ``depth_cm(ix, iy, heading, rho)`` -> (H, W) uint16 centimetres at the camera's resolution: the
  rendered depth (``ground_truth``) or the depth network's prediction at width rho.

``CacheBackend`` looks both up (the table of the live drone's free steps, computed once per world
by :mod:`cadence_bullet.sim.moves`; the observation cache with the network's predictions): no
PyBullet, no network, ~100,000 steps/s. ``LiveBackend`` flies the ray-tested drone in PyBullet,
renders the camera and runs the slimmable network on the image, quantised like the cache
(centimetres), so that the same episode and actions give the same moves and observations.

Each backend names its world (``world_sha256``, the checksum of world.json) and its motion
(``moves_key``), so that the env can refuse a path set planned on another world.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cadence_bullet.config import Preset
from cadence_bullet.data.cache import Cache
from cadence_bullet.errors import ConfigError, DatasetError
from cadence_bullet.perception.predict import pred_array, predict_views
from cadence_bullet.world.grid import Grid, depth_to_cm
from cadence_bullet.world.motion import HEADINGS_DEG


class CacheBackend:
    """Args:
        cache_dir: observation cache (with the model's predictions unless ``ground_truth``).
        cfg: the preset (drone moves).
        ground_truth: use the rendered depth, not a network's predictions.
        model: which model's predictions (16-hex sha in the cache manifest); default the latest.
    """

    def __init__(self, cache_dir: str | Path, cfg: Preset, ground_truth: bool, model: str | None = None):
        from cadence_bullet.sim.moves import world_motion

        self.cache = Cache(cache_dir)
        g = self.cache.manifest["grid"]
        self.grid = Grid(g["size_m"], g["grid_res_m"], g["flight_alt_m"])
        self.res, self.size_m, self.n = self.grid.res_m, self.grid.size_m, self.grid.n
        self.world_dir = Path(self.cache.manifest["world_dir"])
        if not (self.world_dir / "world.json").is_file():
            raise DatasetError(f"{Path(cache_dir) / 'manifest.json'}: its world {self.world_dir} is not there "
                               "(moved or deleted? rebuild the cache from the world folder)")
        self.world_sha256 = self.cache.manifest["world"]["world_json_sha256"]
        from cadence_bullet.world.spec import world_checksum

        if world_checksum(self.world_dir) != self.world_sha256:
            raise DatasetError(f"{cache_dir}: built from another world than the one now at {self.world_dir} "
                               "(world.json changed); rebuild the cache")
        self.motion, self.moves_key = world_motion(self.world_dir, cfg.drone)
        self.occupied = self.motion.occupied
        self.ground_truth = ground_truth
        preds = self.cache.manifest.get("predictions", {})
        self.model_sha = model or self.cache.manifest.get("latest_predictions")
        if ground_truth:
            self.alpha = cfg.mde.alpha
        elif self.model_sha not in preds:
            raise ConfigError(f"{cache_dir}: no depth-network predictions {self.model_sha or ''} in the cache "
                              "(run cadence mde predict first)")
        else:
            self.alpha = preds[self.model_sha]["alpha"]

    def move(self, ix: int, iy: int, heading: int, action: int) -> tuple[int, int, int, str | None]:
        ix, iy, heading, _, stopped = self.motion.step(ix, iy, heading, action)
        return ix, iy, heading, stopped

    def array_name(self, rho: float) -> str:
        return "depth" if self.ground_truth else pred_array(self.model_sha, rho)

    def depth_cm(self, ix: int, iy: int, heading: int, rho: float) -> np.ndarray:
        k, r = self.cache.locate(ix, iy, heading)
        return self.cache.array(self.array_name(rho))[k][r]


class LiveBackend:
    """Args:
        world_dir: the world (loaded into a new PyBullet DIRECT client, with collision bodies).
        cfg: the preset (camera, drone).
        ground_truth: use the rendered depth, not the network.
        model_dir: the slimmable network's folder (``best.safetensors``); not needed for
            ``ground_truth``.
    """

    def __init__(self, world_dir: str | Path, cfg: Preset, ground_truth: bool, model_dir: str | Path | None = None):
        from cadence_bullet.sim.camera import Camera
        from cadence_bullet.sim.drone import KinematicDrone
        from cadence_bullet.sim.moves import world_motion
        from cadence_bullet.sim.scene import connect, load_world
        from cadence_bullet.world.spec import world_checksum

        self.world_dir = Path(world_dir)
        self.scene = load_world(self.world_dir, client=connect(egl=cfg.camera.renderer == "egl"))
        self.grid = self.scene.grid
        self.res, self.size_m, self.n = self.grid.res_m, self.grid.size_m, self.grid.n
        self.occupied = self.scene.grids["occupied"]
        self.world_sha256 = world_checksum(self.world_dir)
        # the same table the cache flies on, for planners and baselines; the drone below flies live
        self.motion, self.moves_key = world_motion(self.world_dir, cfg.drone, scene=self.scene)
        self.drone = KinematicDrone(self.scene, cfg.drone)
        self.camera = Camera(self.scene.client, cfg.camera)
        self.ground_truth = ground_truth
        self.net = None
        self._view: tuple | None = None
        if ground_truth:
            self.alpha = cfg.mde.alpha
        else:
            if model_dir is None:
                raise ConfigError("the live backend needs model_dir (the depth network) outside ground_truth mode")
            from cadence_bullet.perception.train import load_model

            self.net = load_model(model_dir)
            self.alpha = json.loads((Path(model_dir) / "config.json").read_text())["network"]["alpha"]

    def move(self, ix: int, iy: int, heading: int, action: int) -> tuple[int, int, int, str | None]:
        self.drone.place(ix, iy, heading)
        r = self.drone.step(int(action))
        return r.ix, r.iy, r.heading, r.stopped_by

    def _render(self, ix: int, iy: int, heading: int) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) uint16 cm), rendered once per view."""
        if self._view is None or self._view[0] != (ix, iy, heading):
            x, y = self.drone.cell_centre(ix, iy)
            rgb, d = self.camera.render(x, y, self.grid.alt_m, HEADINGS_DEG[heading])
            self._view = ((ix, iy, heading), rgb, depth_to_cm(d))
        return self._view[1], self._view[2]

    def depth_cm(self, ix: int, iy: int, heading: int, rho: float) -> np.ndarray:
        rgb, depth = self._render(ix, iy, heading)
        if self.ground_truth:
            return depth
        return predict_views(self.net, rgb[None], rho)[0]

    def close(self) -> None:
        from cadence_bullet.sim._bullet import pybullet as p

        if p.isConnected(self.scene.client):
            p.disconnect(self.scene.client)
