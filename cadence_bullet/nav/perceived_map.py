"""The map a flight builds from the depth it perceives, and the egocentric crops the policy sees.

Each step the depth map the policy perceived (ground truth in ``ground_truth`` mode, the network's
estimate at the width the policy chose otherwise, nothing at width 0) is projected into a top-down
grid of the episode, one cell per flight-grid cell: along each image column's ray at the horizon,
the cells before the depth it reads are free and the cell at that depth is occupied; the rest
stays unknown. By default an occupied cell stays occupied (later frames only free unknown cells),
so that a wall seen once is not erased by a ray that grazes its corner; with the network's
estimates, whose errors put obstacles where there are none, the frames can instead vote
(``OCCUPANCY_RULES``). The cells the drone has stood in are
counted (a blocked move counts its cell again: the memory changes when the drone is stuck), and
the target is marked. What the drone measured outranks what it saw: a cell a blocked move (or the
distance sensor) found occupied stays occupied (:meth:`PerceivedMap.occupy`), and a cell the
distance sensor measured free stays free (:meth:`PerceivedMap.clear`, ``nav.map_range_free``).

The observation is two egocentric crops in the drone's heading frame (row 0 ahead, the last row
behind; column 0 left), ``nav.map_cells`` square each: the cells around the drone at the grid's
resolution, and twice that extent at half of it (2 x 2 cells max-pooled). Each holds, as uint8
channels: occupied (255; the world beyond the map's edge counts as occupied), free (255), visits
(0, 85, 170, 255 for 0, 1, 2, 3 or more; with ``nav.map_visits``) and the target (255 at its
cell, or at the crop's border in its direction when it lies outside). Unknown cells are the ones
neither free nor occupied.

The map reads only the perceived depth map, so it is the same in the cache and the live backend
(their depth maps are) and it never sees the true occupancy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cadence_bullet.nav import depth_codec
from cadence_bullet.world.grid import goal_offsets
from cadence_bullet.world.motion import HEADING_STEP

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
"""Cell states of :attr:`PerceivedMap.state`."""
SAMPLES_PER_CELL = 3
"""Ray-march points per cell length along each column's ray (a ray cannot skip a cell corner by more)."""
SUPPORT_TOLERANCE = 0.1
"""Neighbouring columns read the same surface where their depths differ by at most this share (or
one cell)."""
CENTRAL_HALF_WIDTH = 0.3
"""A ray's sample frees its cell only within this of the cell's centre on both axes, cells: a ray
that grazes a corner says little of whether the drone fits through the cell."""
OCCUPANCY_RULES = ("sticky", "evidence")
"""How frames combine (``nav.map_occupancy``): 'sticky', a cell hit once stays occupied and later
frames free only unknown cells (right for the rendered depth, which never hits a free cell);
'evidence', each cell counts the frames that hit it and the frames whose rays passed it, and is
occupied while the hits outnumber the passes (an estimate's phantom obstacle is erased by the
next frames that see through it). A cell a blocked move could not enter stays occupied in both."""


def horizon_rows(height_px: int) -> slice:
    """The rows of a (height_px, W) depth map at the camera's horizon: the middle two (one where
    the height is odd), which look within about a row's angle of the flight altitude."""
    mid = height_px // 2
    return slice(mid - 1, mid + 1) if height_px % 2 == 0 else slice(mid, mid + 1)


@dataclass(frozen=True)
class MapGeometry:
    """Where each column's ray and each crop cell fall, relative to the drone's cell, per heading.

    Args:
        n: cells on a side of the world's grid.
        res_m: cell side, metres.
        width_px, height_px: the policy's depth maps.
        hfov_deg: the camera's horizontal field of view, degrees (pitch 0).
        planar_depth: the depth maps hold distances along the optical axis, not along the ray.
        range_m: depth beyond this maps nothing past it (the far range of an estimate is its least
            reliable), metres.
        crop_cells: side of each crop, cells (even).
        visits: whether the crops hold the visits channel.
    """

    n: int
    res_m: float
    width_px: int
    height_px: int
    hfov_deg: float
    planar_depth: bool
    range_m: float
    crop_cells: int
    visits: bool
    clearance_m: float = 0.0
    """A point hit marks every cell within this of it occupied (the world's safety margin), metres."""
    occupancy: str = "sticky"
    """How frames combine, one of ``OCCUPANCY_RULES``."""

    def __post_init__(self) -> None:
        if self.occupancy not in OCCUPANCY_RULES:
            raise ValueError(f"occupancy {self.occupancy!r} is not one of {OCCUPANCY_RULES}")
        c = np.arange(self.width_px)
        # column c's ray: straight ahead at the image centre, the left columns counter-clockwise
        u = (c + 0.5) / self.width_px * 2.0 - 1.0
        az = -np.arctan(u * math.tan(math.radians(self.hfov_deg) / 2))
        t = np.arange(int(math.ceil(self.range_m / self.res_m * SAMPLES_PER_CELL)) + 1) / SAMPLES_PER_CELL
        rays = []
        for h in range(4):
            yaw = math.radians(90.0 * h) + az  # (W,)
            rays.append((np.cos(yaw), np.sin(yaw)))
        cos_sin = np.array(rays, np.float64)  # (4, 2, W)
        pos = 0.5 + cos_sin[:, :, :, None] * t[None, None, None, :]  # (4, 2, W, K) cells from the cell's corner
        offsets = np.floor(pos).astype(np.int64)
        central = (np.abs(pos - offsets - 0.5) <= CENTRAL_HALF_WIDTH).all(axis=1)  # (4, W, K)
        # each ray's cells in order, once each: the distance of its first central sample in the cell
        # (inf pads the rays with fewer cells), and the cell's offset from the drone's
        same = np.zeros_like(central)
        same[..., 1:] = central[..., :-1] & (offsets[:, :, :, 1:] == offsets[:, :, :, :-1]).all(axis=1)
        first = central & ~same
        k = int(first.sum(axis=-1).max())
        cell_t = np.full((4, self.width_px, k), np.inf)
        cell_offsets = np.zeros((4, 2, self.width_px, k), np.int64)
        for h in range(4):
            for col in range(self.width_px):
                ks = np.flatnonzero(first[h, col])
                cell_t[h, col, :len(ks)] = t[ks]
                cell_offsets[h, :, col, :len(ks)] = offsets[h, :, col, ks].T
        object.__setattr__(self, "_cos_sin", cos_sin)
        object.__setattr__(self, "_ray_offsets", cell_offsets)
        object.__setattr__(self, "_cell_t", cell_t)
        # the horizontal distance of the point a horizon pixel sees, per metre of its depth (square
        # pixels, pitch 0)
        focal = (self.width_px / 2) / math.tan(math.radians(self.hfov_deg) / 2)
        px_u = (c + 0.5 - self.width_px / 2) / focal
        px_v = (np.arange(self.height_px)[horizon_rows(self.height_px)] + 0.5 - self.height_px / 2) / focal
        across = np.sqrt(1.0 + px_u[None, :] ** 2) * np.ones((len(px_v), 1))
        if not self.planar_depth:
            across = across / np.sqrt(1.0 + px_u[None, :] ** 2 + px_v[:, None] ** 2)
        object.__setattr__(self, "_across_per_m", across)  # (rows, W)
        object.__setattr__(self, "_flat", {})

    def _flat_offsets(self, side: int) -> np.ndarray:
        """(4, W, K) int64: each ray cell's offset in a (side, side) array's flat index."""
        if side not in self._flat:
            self._flat[side] = self._ray_offsets[:, 0] * side + self._ray_offsets[:, 1]
        return self._flat[side]

    def view_cells(self, heading: int) -> np.ndarray:
        """(k, 2) int64 offsets (dx, dy) from the drone's cell of the cells its horizon rays cross
        within the range facing ``heading``, each cell once (what the next frame can map)."""
        inside = np.isfinite(self._cell_t[heading]) & (self._cell_t[heading] > 0)
        return np.unique(self._ray_offsets[heading][:, inside].T, axis=0)

    @property
    def clearance_cells(self) -> float:
        return self.clearance_m / self.res_m

    @property
    def channels(self) -> int:
        """Channels of one crop: occupied, free, (visits), target."""
        return 4 if self.visits else 3

    @property
    def shape(self) -> tuple[int, int, int]:
        """(C, S, S) of the observation: the fine crop's channels, then the coarse crop's."""
        return 2 * self.channels, self.crop_cells, self.crop_cells

    @property
    def pad(self) -> int:
        """Cells of border around the episode's arrays: neither the crops' window nor a ray leaves them."""
        return max(2 * self.crop_cells, int(math.ceil(self.range_m / self.res_m + self.clearance_cells)) + 2)

    def column_ranges_cells(self, depth_m: np.ndarray) -> np.ndarray:
        """(W,) float64: the horizontal distance each column's ray travels before it hits
        something, cells; inf where nothing was hit within the range (sky, far), nan where the map
        is empty (width 0: no image).

        Args:
            depth_m: (height_px, width_px) uint8 metres as the policy perceives them (floored to
                whole metres, 0 where there is no image).
        """
        depth = np.asarray(depth_m)
        if not depth.any():
            return np.full(self.width_px, np.nan)
        band = depth[horizon_rows(self.height_px)]
        # the floor's half metre back; the far level is the sky (or beyond the camera's range)
        horizontal = np.where(depth_codec.is_far(band), np.inf, (band + 0.5) * self._across_per_m).min(axis=0)
        return np.where(horizontal >= self.range_m, np.inf, horizontal / self.res_m)


class PerceivedMap:
    """One episode's map (see the module docstring): :meth:`observe` each perceived depth map,
    :meth:`visit` each cell the drone stands in, :meth:`crops` for the observation.

    The crops' channels are kept up to date cell by cell as the map changes (``layers``), so that a
    crop is a rotated view of them and a 2 x 2 max-pool (the per-step cost is tens of microseconds).

    Args:
        geometry: the world's :class:`MapGeometry`.
        target: the target cell (tx, ty).
        goal_radius_cells: the goal disk's radius, cells (its cells are marked as the target).
    """

    def __init__(self, geometry: MapGeometry, target: tuple[int, int], goal_radius_cells: float = 0.0):
        g, p = geometry, geometry.pad
        self.geometry = g
        self.target = (int(target[0]), int(target[1]))
        side = self.side = g.n + 2 * p
        self.state = np.full((side, side), OCCUPIED, np.uint8)
        """(n + 2 pad, n + 2 pad) uint8 cell states, the world's cell (ix, iy) at [pad + ix, pad + iy];
        the border beyond the map's edge is occupied."""
        self.state[p:p + g.n, p:p + g.n] = UNKNOWN
        self.visits = np.zeros((side, side), np.uint8)
        """Steps spent in each cell (saturating at 255), laid out as ``state``."""
        if g.occupancy == "evidence":
            self.hits = np.zeros(side * side, np.uint8)
            """Frames that hit each cell (flat, laid out as ``state``; saturating at 255)."""
            self.passes = np.zeros(side * side, np.uint8)
            """Frames whose rays passed each cell without hitting it (saturating at 255)."""
            self.bumped = np.zeros(side * side, bool)
            """Cells a blocked move could not enter (occupied whatever the frames say)."""
            self.inside = (self.state == UNKNOWN).reshape(-1)
            """The world's cells (the border beyond its edge stays occupied)."""
        self.cleared = np.zeros(side * side, bool)
        """Cells the distance sensor measured free (flat, laid out as ``state``; :meth:`clear`): free
        whatever the frames say."""
        self.layers = np.zeros((side, side, g.channels), np.uint8)
        """(side, side, channels) uint8 the crops' channels of every cell (module docstring)."""
        self.layers[..., 0] = 255 * (self.state == OCCUPIED)
        dx, dy = goal_offsets(goal_radius_cells).T
        gx, gy = p + self.target[0] + dx, p + self.target[1] + dy
        on = (gx >= p) & (gx < p + g.n) & (gy >= p) & (gy < p + g.n)
        self.layers[gx[on], gy[on], -1] = 255

    def world_state(self) -> np.ndarray:
        """(n, n) uint8 the map's cell states indexed [ix, iy] (a view)."""
        p, n = self.geometry.pad, self.geometry.n
        return self.state[p:p + n, p:p + n]

    def observe(self, ix: int, iy: int, heading: int, depth_m: np.ndarray) -> None:
        """Project one perceived depth map, taken from cell (ix, iy) facing ``heading``."""
        g = self.geometry
        d = g.column_ranges_cells(depth_m)
        if np.isnan(d).all():
            return  # no image: nothing learned
        p, side = g.pad, self.side
        # a hit counts where a neighbouring column reads about the same depth: a lone reading is
        # most often a pixel that mixes a silhouette with what lies behind it (the block means of
        # the policy's resolution); such a column frees only up to its nearest neighbour's reading
        left, right = np.empty_like(d), np.empty_like(d)
        left[0], left[1:], right[-1], right[:-1] = np.inf, d[:-1], np.inf, d[1:]
        near = np.minimum(d, np.minimum(left, right))
        tol = np.maximum(1.0, SUPPORT_TOLERANCE * d)
        with np.errstate(invalid="ignore"):  # inf - inf: nothing to support
            supported = (np.abs(d - left) <= tol) | (np.abs(d - right) <= tol)
        d = np.where(supported | np.isinf(d), d, np.nan)
        reach = np.where(np.isnan(d), near, d)
        seen = g._cell_t[heading] < np.where(np.isinf(reach), g.range_m / g.res_m + 1, reach)[:, None]
        # the rays never leave the padded arrays (pad >= range); beyond the map's edge the border is
        # occupied and only unknown cells are freed, so a ray frees nothing past the edge
        idx = (p + ix) * side + (p + iy) + g._flat_offsets(side)[heading][seen]
        hit = np.isfinite(d)  # nan (unsupported) and inf (nothing within range) mark nothing
        cells = np.zeros(0, np.int64)
        if hit.any():
            cos, sin = g._cos_sin[heading]
            px, py = 0.5 + cos[hit] * d[hit], 0.5 + sin[hit] * d[hit]
            # every cell within the drone's clearance of the point hit: it cannot fly there
            m = g.clearance_cells
            cells = np.concatenate([(p + ix + np.floor(px + ox).astype(np.int64)) * side
                                    + (p + iy + np.floor(py + oy).astype(np.int64))
                                    for ox, oy in ((-m, -m), (-m, m), (m, -m), (m, m))])
        if g.occupancy == "evidence":
            self._vote(idx, cells)
            return
        state, layers = self.state.reshape(-1), self.layers.reshape(side * side, -1)
        idx = idx[state[idx] == UNKNOWN]
        state[idx] = FREE
        layers[idx, 1] = 255
        if len(cells):
            self._occupy(cells[~self.cleared[cells]])

    def _vote(self, passed: np.ndarray, hit: np.ndarray) -> None:
        """One frame's evidence ('evidence' rule): each cell in ``hit`` (flat indices) one more hit,
        each other cell in ``passed`` one more pass, then the states of the cells it touched."""
        hit = np.unique(hit)
        hit = hit[self.inside[hit]]
        passed = np.setdiff1d(passed, hit)
        passed = passed[self.inside[passed]]
        for counts, cells in ((self.hits, hit), (self.passes, passed)):
            counts[cells] = np.minimum(counts[cells].astype(np.int16) + 1, 255).astype(np.uint8)
        touched = np.concatenate([hit, passed])
        occupied = self.bumped[touched] | (~self.cleared[touched] & (self.hits[touched] > self.passes[touched]))
        state, layers = self.state.reshape(-1), self.layers.reshape(self.side * self.side, -1)
        state[touched] = np.where(occupied, OCCUPIED, FREE)
        layers[touched, 0] = 255 * occupied
        layers[touched, 1] = 255 * ~occupied

    def _occupy(self, cells: np.ndarray, bump: bool = False) -> None:
        """Mark cells (flat indices into the padded arrays) occupied (``bump``: for good, whatever
        the frames say under the 'evidence' rule)."""
        if bump and self.geometry.occupancy == "evidence":
            self.bumped[cells] = True
        self.state.reshape(-1)[cells] = OCCUPIED
        layers = self.layers.reshape(self.side * self.side, -1)
        layers[cells, 0], layers[cells, 1] = 255, 0

    def occupy(self, ix, iy) -> None:
        """Mark the world's cells (ix, iy) (ints or int arrays) occupied for good: what a blocked
        move measured of the cell it could not enter."""
        p = self.geometry.pad
        self._occupy((p + np.asarray(ix, np.int64)) * self.side + (p + np.asarray(iy, np.int64)), bump=True)

    def clear(self, ix, iy) -> None:
        """Mark the world's cells (ix, iy) (ints or int arrays) free for good: what the distance
        sensor measured of the cells a move can enter (a bump's cell stays occupied)."""
        p = self.geometry.pad
        cells = (p + np.asarray(ix, np.int64)) * self.side + (p + np.asarray(iy, np.int64))
        cells = np.atleast_1d(cells)
        if self.geometry.occupancy == "evidence":
            cells = cells[~self.bumped[cells]]
        self.cleared[cells] = True
        self.state.reshape(-1)[cells] = FREE
        layers = self.layers.reshape(self.side * self.side, -1)
        layers[cells, 0], layers[cells, 1] = 0, 255

    def visit(self, ix: int, iy: int) -> None:
        """The drone stands in cell (ix, iy) for a step."""
        p = self.geometry.pad
        v = min(int(self.visits[p + ix, p + iy]) + 1, 255)
        self.visits[p + ix, p + iy] = v
        if self.geometry.visits:
            self.layers[p + ix, p + iy, 2] = 85 * min(v, 3)

    def window(self, ix: int, iy: int, heading: int) -> np.ndarray:
        """(2s, 2s, channels) uint8 view: the layers around the drone in its heading frame, row i
        f = s - 1 - i cells ahead, column j r = j - s cells to the right."""
        s = self.geometry.crop_cells
        x, y, L = self.geometry.pad + ix, self.geometry.pad + iy, self.layers
        if heading == 0:  # ahead +x, right -y
            return L[x + s - 1:x - s - 1:-1, y + s:y - s:-1]
        if heading == 2:  # ahead -x, right +y
            return L[x - s + 1:x + s + 1, y - s:y + s]
        if heading == 1:  # ahead +y, right +x: rows run along y
            return L[x - s:x + s, y + s - 1:y - s - 1:-1].transpose(1, 0, 2)
        return L[x + s:x - s:-1, y - s + 1:y + s + 1].transpose(1, 0, 2)  # ahead -y, right -x

    def crops(self, ix: int, iy: int, heading: int) -> np.ndarray:
        """(C, S, S) uint8 the observation's two egocentric crops (the module docstring)."""
        s, c = self.geometry.crop_cells, self.geometry.channels
        window = self.window(ix, iy, heading)
        out = np.empty((2 * c, s, s), np.uint8)
        out[:c] = window[s // 2:s // 2 + s, s // 2:s // 2 + s].transpose(2, 0, 1)
        coarse = np.maximum(np.maximum(window[0::2, 0::2], window[1::2, 0::2]),
                            np.maximum(window[0::2, 1::2], window[1::2, 1::2]))  # 2 x 2 max-pool
        out[c:] = coarse.transpose(2, 0, 1)
        # the target at the border in its direction where it lies outside a crop
        fx, fy = HEADING_STEP[heading]
        dx, dy = self.target[0] - ix, self.target[1] - iy
        ahead, right = dx * fx + dy * fy, dx * fy - dy * fx
        row, col = s - 1 - ahead, right + s  # in the window
        if not (s // 2 <= row < s // 2 + s and s // 2 <= col < s // 2 + s):
            out[c - 1, min(max(row - s // 2, 0), s - 1), min(max(col - s // 2, 0), s - 1)] = 255
        if not (0 <= row < 2 * s and 0 <= col < 2 * s):
            out[-1, min(max(row // 2, 0), s - 1), min(max(col // 2, 0), s - 1)] = 255
        return out


def map_from_frames(geometry: MapGeometry, target: tuple[int, int], frames, goal_radius_cells: float = 0.0
                    ) -> PerceivedMap:
    """A map built afresh from a whole flight's ``frames``, in flight order: (ix, iy, heading,
    depth_m, bumped) tuples, each the drone's cell, heading and perceived depth map at that step,
    and the cell its move could not enter (``nav.map_bumps``; None where the move was not stopped)."""
    m = PerceivedMap(geometry, target, goal_radius_cells)
    for ix, iy, heading, depth, bumped in frames:
        if bumped is not None:
            m.occupy(*bumped)
        m.observe(ix, iy, heading, depth)
        m.visit(ix, iy)
    return m
