"""The flight grid of a world, the goal test, and the centimetre codec of depth maps: one definition each.

The map is the square [-size_m/2, size_m/2) in x and y (x east, y north, metres). The flight grid
cuts it into n x n square cells of ``res_m``; cell ``(ix, iy)`` has its centre at
``x = -size_m/2 + (ix + 0.5) * res_m``, ``y = -size_m/2 + (iy + 0.5) * res_m``; the drone flies at
``alt_m``. Quadrants are named by sign: 0 NE (x >= 0, y >= 0), 1 NW (x < 0, y >= 0: the hold-out
region that validation and test paths and images come from), 2 SW, 3 SE.

A target is reached where the drone's cell centre lies within ``paths.goal_radius_m`` of the
target's (:func:`in_goal_disk`, :func:`goal_offsets`).

Depth maps are stored as uint16 centimetres (0.01 m steps up to 655 m; the camera clips at 255 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cadence_bullet.config import WorldConfig

QUADRANTS = ("NE", "NW", "SW", "SE")
HOLDOUT_QUADRANT = "NW"
QUADRANT_SIGNS = {"NE": (1, 1), "NW": (-1, 1), "SW": (-1, -1), "SE": (1, -1)}
"""(sign of x, sign of y) inside each quadrant."""


def quadrant_name(x: float, y: float) -> str:
    """The name of the quadrant a point lies in."""
    return QUADRANTS[int(quadrant_of(x, y))]


def quadrant_of(x, y) -> np.ndarray:
    """Quadrant index (see the module docstring) of points, int8 of the broadcast shape."""
    x, y = np.asarray(x), np.asarray(y)
    return np.where(x >= 0, np.where(y >= 0, 0, 3), np.where(y >= 0, 1, 2)).astype(np.int8)


def in_holdout(x, y) -> np.ndarray:
    """Whether points lie in the hold-out quadrant, bool of the broadcast shape."""
    return quadrant_of(x, y) == QUADRANTS.index(HOLDOUT_QUADRANT)


def in_goal_disk(dx, dy, radius):
    """Whether offsets (dx, dy) from a target lie in its goal disk of ``radius`` (one unit for all
    three: metres or cells; scalars or arrays, bool of the broadcast shape): the one goal test of
    the env, the planners and the perceived maps (the 1e-9 keeps the disk's rim inside)."""
    return np.asarray(dx) ** 2 + np.asarray(dy) ** 2 <= radius ** 2 + 1e-9


def goal_offsets(radius_cells: float) -> np.ndarray:
    """(K, 2) int64 cell offsets (dx, dy) of the goal disk of ``radius_cells``, dx-major order."""
    k = int(math.floor(radius_cells + 1e-9))
    dx, dy = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    disk = in_goal_disk(dx, dy, radius_cells)
    return np.stack([dx[disk], dy[disk]], axis=1).astype(np.int64)


def depth_to_cm(depth_m: np.ndarray) -> np.ndarray:
    """Metres (any float array, within [0, 655.35]) to the stored uint16 centimetres, rounded."""
    return np.round(np.asarray(depth_m) * 100.0).astype(np.uint16)


def cm_to_depth(depth_cm: np.ndarray) -> np.ndarray:
    """Stored uint16 centimetres to float32 metres."""
    return np.asarray(depth_cm).astype(np.float32) / 100.0


@dataclass(frozen=True)
class Grid:
    """The flight grid (see the module docstring); every method takes scalars or arrays."""

    size_m: float
    """Side of the square map, metres."""
    res_m: float
    """Cell side, metres."""
    alt_m: float
    """Flight altitude above the ground, metres."""

    @classmethod
    def of(cls, cfg: WorldConfig) -> Grid:
        return cls(float(cfg.size_m), float(cfg.grid_res_m), float(cfg.flight_alt_m))

    @property
    def n(self) -> int:
        """Cells per side."""
        return int(round(self.size_m / self.res_m))

    @property
    def x0(self) -> float:
        """The map's lower edge in x and in y, metres."""
        return -self.size_m / 2

    def centres(self) -> np.ndarray:
        """(n,) float64 centre coordinates of the cells along x (and, identically, along y), metres."""
        return self.x0 + (np.arange(self.n) + 0.5) * self.res_m

    def centre(self, ix, iy):
        """World (x, y) metres of cell centres."""
        return self.x0 + (ix + 0.5) * self.res_m, self.x0 + (iy + 0.5) * self.res_m

    def cell_of(self, x, y):
        """(ix, iy) of the cells containing points (ints for scalars, int64 arrays for arrays)."""
        ix, iy = np.floor((np.asarray(x) - self.x0) / self.res_m), np.floor((np.asarray(y) - self.x0) / self.res_m)
        if ix.ndim == 0:
            return int(ix), int(iy)
        return ix.astype(np.int64), iy.astype(np.int64)

    def contains(self, x, y):
        """Whether points lie on the map."""
        h = self.size_m / 2
        return (np.asarray(x) >= -h) & (np.asarray(x) < h) & (np.asarray(y) >= -h) & (np.asarray(y) < h)

    def on_grid(self, ix, iy):
        """Whether cell indices lie on the grid."""
        return (np.asarray(ix) >= 0) & (np.asarray(ix) < self.n) & (np.asarray(iy) >= 0) & (np.asarray(iy) < self.n)

    def quadrant_map(self) -> np.ndarray:
        """(n, n) int8 quadrant of every cell centre, indexed [ix, iy]."""
        gx, gy = np.meshgrid(self.centres(), self.centres(), indexing="ij")
        return quadrant_of(gx, gy)

    def holdout_mask(self) -> np.ndarray:
        """(n, n) bool: cells whose centre lies in the hold-out quadrant."""
        return self.quadrant_map() == QUADRANTS.index(HOLDOUT_QUADRANT)
