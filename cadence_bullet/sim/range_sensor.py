"""Short-range distance sensor: bundles of horizontal rays ahead, to the right and to the left.

Each direction casts a bundle of parallel rays spread over the drone's swept cross-section
(``body_half_width_m`` to each side, nine heights over the flight slab; rays closer together than
the thinnest pole), so that a pole beside the centre line is seen as a rangefinder array sees it. The reading of a
direction is the smallest distance over its bundle.
"""

from __future__ import annotations

import numpy as np

from cadence_bullet.config import DroneConfig, WorldConfig
from cadence_bullet.sim.scene import ray_test

DIRECTIONS = ("forward", "right", "left")
_DIR_OFFSET_DEG = {"forward": 0.0, "right": -90.0, "left": 90.0}


class RangeSensor:
    """Args:
        client: PyBullet client id.
        max_range_m: distance returned when nothing is hit, metres.
        half_width_m: half the width of each ray bundle, metres.
        half_height_m: half the height of each ray bundle, metres (the flight slab).
        lateral_rays, vertical_rays: rays across and up each bundle.
    """

    def __init__(self, client: int, max_range_m: float, half_width_m: float, half_height_m: float,
                 lateral_rays: int = 17, vertical_rays: int = 9):
        self.client = client
        self.max_range_m = float(max_range_m)
        self._lat = np.linspace(-half_width_m, half_width_m, lateral_rays)
        self._vert = np.linspace(-half_height_m, half_height_m, vertical_rays) if vertical_rays > 1 else np.zeros(1)

    @classmethod
    def from_config(cls, client: int, drone: DroneConfig, world: WorldConfig) -> RangeSensor:
        """The drone's distance sensor: ``drone.range_max_m``, bundles ``drone.body_half_width_m`` to
        each side and ``world.vertical_margin_m`` up and down (the flight slab)."""
        return cls(client, drone.range_max_m, drone.body_half_width_m, world.vertical_margin_m)

    @property
    def rays_per_direction(self) -> int:
        return len(self._lat) * len(self._vert)

    def measure(self, poses: np.ndarray, directions: tuple[str, ...] = DIRECTIONS) -> np.ndarray:
        """Distances to the first surface for many poses at once.

        Args:
            poses: (N, 4) float64 rows of (x, y, z, yaw_deg) in the world frame.
            directions: which of forward, right, left to measure.

        Returns:
            (N, len(directions)) float64 metres in [0, max_range_m].
        """
        poses = np.atleast_2d(np.asarray(poses, np.float64))
        n, k = len(poses), len(directions)
        yaw = np.radians(poses[:, 3][:, None] + [_DIR_OFFSET_DEG[d] for d in directions])  # (N, k)
        fwd = np.stack([np.cos(yaw), np.sin(yaw)], -1)  # (N, k, 2)
        side = np.stack([-fwd[..., 1], fwd[..., 0]], -1)
        lat = self._lat[None, None, :, None, None]
        vert = self._vert[None, None, None, :]
        xy = poses[:, None, None, None, :2] + side[:, :, None, None, :] * lat  # (N, k, L, 1, 2)
        z = poses[:, 2][:, None, None, None] + vert  # (N, 1, 1, V)
        shape = (n, k, len(self._lat), len(self._vert))
        origin = np.concatenate([np.broadcast_to(xy, (*shape, 2)), np.broadcast_to(z[..., None], (*shape, 1))], -1)
        end = origin.copy()
        end[..., :2] += fwd[:, :, None, None, :] * self.max_range_m
        bodies, frac = ray_test(self.client, origin.reshape(-1, 3), end.reshape(-1, 3))
        dist = np.where(bodies >= 0, frac * self.max_range_m, self.max_range_m).reshape(n, k, -1)
        return dist.min(axis=2)
