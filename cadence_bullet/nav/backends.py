"""Where the navigation env's motion and depth maps come from.

Both backends answer the same questions, on the flight grid: the perception seam of the env,
which itself keeps only the task (reward, time limit, the FIFO, where episodes come from).

- ``move(ix, iy, heading, action)`` -> (ix, iy, heading, stopped_by): one motion action with the
  drone's collision avoidance;
- ``perceive(ix, iy, heading, rho)`` -> (policy_height_px, policy_width_px) uint8 metres
  (:mod:`cadence_bullet.nav.depth_codec`): what the policy sees at width rho (zeros at rho = 0: no image);
- ``cost(rho)`` -> (energy mJ, latency ms, image acquired) of perceiving at width rho, from the
  configured energy profile (nothing for the rendered depth);
- ``depth_cm(ix, iy, heading, rho)`` -> (H, W) uint16 centimetres at the camera's resolution: the
  rendered depth (``ground_truth``) or the depth network's prediction at width rho.

``CacheBackend`` looks both up (the table of the live drone's free steps, computed once per world
by :mod:`cadence_bullet.sim.free_steps`; the observation cache with the network's predictions): no
PyBullet, no network, ~75,000 steps/s. ``LiveBackend`` flies the ray-tested drone in PyBullet,
renders the camera and runs the slimmable network on the image, quantised like the cache
(centimetres), so that the same episode and actions give the same moves and observations.

Each backend names its world (``world_sha256``, the checksum of world.json) and its motion
(``moves_key``), so that the env can refuse a path set planned on another world.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cadence_bullet.config import BACKENDS, Preset
from cadence_bullet.data.cache import Cache
from cadence_bullet.errors import ConfigError, DatasetError
from cadence_bullet.nav import depth_codec
from cadence_bullet.perception.predict import pred_array, predict_views
from cadence_bullet.world.grid import Grid, depth_to_cm
from cadence_bullet.world.motion import HEADINGS_DEG


class _Perception:
    """``perceive`` and ``cost`` over a backend's ``depth_cm`` (see the module docstring)."""

    def _init_perception(self, cfg: Preset, ground_truth: bool, priced_sizes: dict[str, float] | None = None) -> None:
        """``priced_sizes``: the network size each width (by f"{rho:g}") is priced at, where it is
        not alpha * rho (a channel floor: perception.network.priced_size)."""
        from cadence_bullet.energy.profile import load_profile

        self.policy_hw = (cfg.nav.policy_height_px, cfg.nav.policy_width_px)
        self.profile = load_profile(cfg.energy.profile)
        self.priced_sizes = dict(priced_sizes or {})
        self._costs: dict[float, tuple[float, float, bool]] = {}

    def cost(self, rho: float) -> tuple[float, float, bool]:
        """(energy mJ, latency ms, image acquired) of perceiving at width rho (looked up once)."""
        if rho not in self._costs:
            if self.ground_truth:
                self._costs[rho] = (0.0, 0.0, True)  # the rendered depth: no network runs
            else:
                c = self.profile.cost(self.alpha, rho, self.priced_sizes.get(f"{rho:g}"))
                self._costs[rho] = ((c.energy_mJ or 0.0), c.latency_ms, c.acquired)
        return self._costs[rho]

    def perceive(self, ix: int, iy: int, heading: int, rho: float) -> np.ndarray:
        """(H, W) uint8 metres at the policy resolution; zeros at rho = 0 (no image)."""
        if rho == 0:
            return np.zeros(self.policy_hw, np.uint8)
        return depth_codec.encode(self.depth_cm(ix, iy, heading, rho)[None], *self.policy_hw)[0]


class CacheBackend(_Perception):
    """Args:
        cache_dir: observation cache (with the model's predictions unless ``ground_truth``).
        cfg: the preset (drone moves).
        ground_truth: use the rendered depth, not a network's predictions.
        model: which model's predictions (16-hex sha in the cache manifest); default the latest.
    """

    def __init__(self, cache_dir: str | Path, cfg: Preset, ground_truth: bool, model: str | None = None):
        from cadence_bullet.sim.free_steps import world_motion
        from cadence_bullet.world.spec import world_checksum

        self.cache = Cache(cache_dir)
        g = self.cache.manifest["grid"]
        self.grid = Grid(g["size_m"], g["grid_res_m"], g["flight_alt_m"])
        self.res, self.size_m, self.n = self.grid.res_m, self.grid.size_m, self.grid.n
        self.world_dir = Path(self.cache.manifest["world_dir"])
        if not (self.world_dir / "world.json").is_file():
            raise DatasetError(f"{Path(cache_dir) / 'manifest.json'}: its world {self.world_dir} is not there "
                               "(moved or deleted? rebuild the cache from the world folder)")
        self.world_sha256 = self.cache.manifest["world"]["world_json_sha256"]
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
            if "priced_size" not in preds[self.model_sha]:
                # priced at alpha * rho it would disagree with the live backend (which prices the
                # network's real multiply-accumulates) on the energy of the same policy
                raise DatasetError(f"{cache_dir}: its predictions {self.model_sha[:12]} record no priced sizes "
                                   f"(predicted by an older cadence-bullet); re-predict them: cadence mde predict "
                                   f"--model {preds[self.model_sha].get('model', 'MODEL')} --cache {cache_dir}")
        self._init_perception(cfg, ground_truth, {} if ground_truth else preds[self.model_sha]["priced_size"])
        self._maps: dict[tuple[int, float], np.ndarray] = {}

    def move(self, ix: int, iy: int, heading: int, action: int) -> tuple[int, int, int, str | None]:
        ix, iy, heading, _, stopped = self.motion.step(ix, iy, heading, action)
        return ix, iy, heading, stopped

    def array_name(self, rho: float) -> str:
        return "depth" if self.ground_truth else pred_array(self.model_sha, rho)

    def depth_cm(self, ix: int, iy: int, heading: int, rho: float) -> np.ndarray:
        k, r = self.cache.locate(ix, iy, heading)
        return self.cache.array(self.array_name(rho))[k][r]

    def rgb(self, ix: int, iy: int, heading: int) -> np.ndarray:
        """(H, W, 3) uint8 the camera's view of a cell and heading (for replays; the policy sees depth)."""
        k, r = self.cache.locate(ix, iy, heading)
        return self.cache.array("rgb")[k][r]

    def perceive(self, ix: int, iy: int, heading: int, rho: float) -> np.ndarray:
        """As the base class; whole chunks are converted to the policy resolution once (the fast path)."""
        if rho == 0:
            return np.zeros(self.policy_hw, np.uint8)
        k, r = self.cache.locate(ix, iy, heading)
        if (k, rho) not in self._maps:  # read, not mapped: only the policy-resolution maps stay in memory
            self._maps[(k, rho)] = depth_codec.encode(self.cache.read_chunk(self.array_name(rho), k), *self.policy_hw)
        return self._maps[(k, rho)][r]


class LiveBackend(_Perception):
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
        from cadence_bullet.sim.free_steps import world_motion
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
        priced = None
        if ground_truth:
            self.alpha = cfg.mde.alpha
        else:
            if model_dir is None:
                raise ConfigError("the live backend needs model_dir (the depth network) outside ground_truth mode")
            from cadence_bullet.perception.model_folder import load_model, model_spec

            self.net = load_model(model_dir)
            spec = model_spec(model_dir)
            self.alpha = spec.alpha
            priced = {f"{r:g}": spec.priced_size(r) for r in spec.rhos}
        self._init_perception(cfg, ground_truth, priced)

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

    def rgb(self, ix: int, iy: int, heading: int) -> np.ndarray:
        """(H, W, 3) uint8 the camera's view of a cell and heading (for replays; the policy sees depth)."""
        return self._render(ix, iy, heading)[0]

    def depth_cm(self, ix: int, iy: int, heading: int, rho: float) -> np.ndarray:
        rgb, depth = self._render(ix, iy, heading)
        if self.ground_truth:
            return depth
        return predict_views(self.net, rgb[None], rho)[0]

    def close(self) -> None:
        from cadence_bullet.sim._bullet import pybullet as p

        if p.isConnected(self.scene.client):
            p.disconnect(self.scene.client)


def open_backends(cache_dirs: list, n_worlds: int, cfg: Preset, ground_truth: bool, model: str | None = None,
                  backend: str | CacheBackend | list = "cache", world_dir: str | Path | None = None,
                  model_dir: str | Path | None = None) -> list:
    """One backend per world: ``backend`` names the kind (``cache`` over ``cache_dirs``; ``live``
    for one world, its world and model by default the ones its cache was built from), or is a
    CacheBackend (a list of them) to share, since a backend holds no episode state."""
    if isinstance(backend, CacheBackend) or (isinstance(backend, list) and backend):
        backends = list(backend) if isinstance(backend, list) else [backend]
        if any(b.ground_truth != ground_truth for b in backends):
            raise ConfigError(f"a shared backend of ground_truth={not ground_truth} for ground_truth={ground_truth}")
    elif backend == "cache":
        backends = [CacheBackend(c, cfg, ground_truth, model) for c in cache_dirs]
    elif backend == "live":
        if n_worlds > 1:
            raise ConfigError("the live backend flies one world: give one cache and one path set")
        cache_dir = cache_dirs[0]
        if world_dir is None or (model_dir is None and not ground_truth):  # the cache's world and model
            manifest = Cache(cache_dir).manifest if cache_dir is not None else {}
            world_dir = world_dir or manifest.get("world_dir")
            sha = model or manifest.get("latest_predictions")
            model_dir = model_dir or manifest.get("predictions", {}).get(sha, {}).get("model")
        if world_dir is None:
            raise ConfigError("the live backend needs world_dir (or a cache_dir that names its world)")
        backends = [LiveBackend(world_dir, cfg, ground_truth, model_dir)]
    else:
        raise ConfigError(f"backend {backend!r} is not one of {', '.join(BACKENDS)}")
    if len(backends) != n_worlds:
        raise ConfigError(f"{len(backends)} backends for {n_worlds} path sets")
    return backends
