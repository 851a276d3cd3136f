"""The worlds a navigation env flies in: each world's backend, path sets, per-world lookups and
experts, loaded and checked together.

A world's path sets must have been planned on its backend's world (``world.json``'s checksum) and
with its motion settings; the worlds of one env must be of one preset, one grid and one depth
network width multiplier (alpha), so that one policy's observation and action spaces fit them all.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cadence_bullet.config import Preset
from cadence_bullet.data.paths import load_path_sets
from cadence_bullet.errors import ConfigError, DatasetError
from cadence_bullet.nav import observation
from cadence_bullet.nav.backends import CacheBackend, LiveBackend
from cadence_bullet.nav.perceived_map import MapGeometry


@dataclass
class NavWorld:
    """One world an env flies in: its backend, its path sets and the lookups made from them."""

    backend: CacheBackend | LiveBackend
    cfg: Preset
    paths_dir: Path
    paths_request: dict
    paths: dict
    """split -> PathSet."""
    range_values: list | None
    """[heading][ix][iy] -> the 3 range values of the vector (``nav.range_in_vec``), else None."""
    map_geometry: MapGeometry | None = None
    """How perceived depth maps project onto this world's grid (``nav.map_in_obs``)."""
    movable: np.ndarray | None = None
    """(4, n, n, n_motion) uint8: which motions move the drone from each state (``nav.mask_blocked_moves``)."""
    _planner: object = field(default=None, repr=False)
    _seen_map: object = field(default=None, repr=False)

    @property
    def name(self) -> str:
        return self.backend.world_dir.name

    @property
    def planner(self):
        """The planner on this world's motion model (:class:`cadence_bullet.data.planning.Planner`),
        built on first use; it remembers recent targets' cost-to-go."""
        from cadence_bullet.data.planning import Planner

        if self._planner is None:
            self._planner = Planner(self.backend.motion, self.backend.res, self.cfg.paths.goal_radius_m)
        return self._planner

    @property
    def seen_map(self):
        """The seen-map expert on this world (:class:`cadence_bullet.data.seen_map.SeenMap`: the
        camera's field of view and range, the distance sensor's range), built on first use."""
        from cadence_bullet.data.seen_map import SeenMap

        if self._seen_map is None:
            c = self.cfg
            self._seen_map = SeenMap(self.backend.motion, c.paths.goal_radius_m, c.camera.hfov_deg,
                                     c.camera.max_range_m, c.drone.range_max_m)
        return self._seen_map


def load_world(backend: CacheBackend | LiveBackend, paths_dir: str | Path, cfg: Preset) -> NavWorld:
    """One world's path sets, checked against its backend's world and motion, with the lookups the
    configured observation needs."""
    paths_manifest, paths = load_path_sets(paths_dir)
    req = paths_manifest["request"]
    kind = "live" if isinstance(backend, LiveBackend) else "cache"
    if req["world_json_sha256"] != backend.world_sha256:
        w = req.get("world", {})
        raise DatasetError(f"{paths_dir}: planned on another world (preset {w.get('preset', '?')}, seed "
                           f"{w.get('seed', '?')}) than the {kind} backend's {backend.world_dir}; "
                           "give a path set and a cache of the same world")
    if req.get("moves") != backend.moves_key:
        raise DatasetError(f"{paths_dir}: planned with other drone motion settings than these (moves "
                           f"{req.get('moves')} vs {backend.moves_key}); rerun scripts/make_paths.py")
    nav, cam = cfg.nav, cfg.camera
    ranges = observation.range_table(backend.motion) if nav.range_in_vec else None
    movable = observation.movable_table(backend.motion) if nav.mask_blocked_moves else None
    geometry = None
    if nav.map_in_obs:
        geometry = MapGeometry(backend.n, backend.res, nav.policy_width_px, nav.policy_height_px, cam.hfov_deg,
                               cam.depth_kind == "planar", nav.map_range_m, nav.map_cells, nav.map_visits,
                               cfg.world.safety_margin_m, nav.map_occupancy)
    return NavWorld(backend, cfg, Path(paths_dir), req, paths, ranges, map_geometry=geometry, movable=movable)


def check_one_preset(worlds: list[NavWorld]) -> None:
    """Refuse worlds that one policy cannot fly: of different presets, grids or alphas."""
    first = worlds[0]
    for w in worlds[1:]:
        a, b = first.paths_request.get("world", {}), w.paths_request.get("world", {})
        if a.get("preset") != b.get("preset") or w.backend.n != first.backend.n:
            raise ConfigError(f"{first.backend.world_dir} (preset {a.get('preset', '?')}) and "
                              f"{w.backend.world_dir} (preset {b.get('preset', '?')}): the worlds of one "
                              "policy must be of one preset")
        if w.backend.alpha != first.backend.alpha:
            raise ConfigError(f"{w.backend.world_dir}: its cache's predictions are of alpha {w.backend.alpha}, "
                              f"{first.backend.world_dir}'s of alpha {first.backend.alpha}")
