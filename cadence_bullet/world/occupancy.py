"""The flight-plane occupancy grid, height map and quadrant map of a world.

Grids are (n, n) arrays indexed ``[ix, iy]`` over the cells of :class:`cadence_bullet.world.grid.Grid`.

Layers (all computed exactly from the convex collision solids of :mod:`geometry`):

- ``solid``: the horizontal slice of some solid at exactly the flight altitude meets the cell
  square (no margin). This is what horizontal ray tests at flight altitude see.
- ``occupied``: some solid within ``flight_alt +- vertical_margin`` meets the cell square grown by
  ``safety_margin`` on every side. This is the grid the drone and A* fly on; ``solid`` implies it.
- ``height``: the highest solid surface above the cell centre, metres (0 on open ground). This is
  what a vertical ray from above sees.
- ``quadrant``, ``holdout``: the quadrant of each cell centre and the hold-out mask (``grid``).
"""

from __future__ import annotations

import numpy as np

from cadence_bullet.config import WorldConfig
from cadence_bullet.world.geometry import Mesh
from cadence_bullet.world.grid import Grid

_EPS = 1e-9


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _hull_2d(pts: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise, Andrew's monotone chain) of (K, 2) points."""
    pts = np.unique(np.round(pts, 9), axis=0)
    if len(pts) <= 2:
        return pts

    def half(points):
        out: list[np.ndarray] = []
        for p in points:
            while len(out) >= 2 and _cross2(out[-1] - out[-2], p - out[-2]) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _edges(faces: np.ndarray) -> np.ndarray:
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def slab_footprint(solid: Mesh, z0: float, z1: float) -> np.ndarray:
    """Convex (K, 2) outline of the part of a convex solid between heights z0 <= z1 (K may be 0)."""
    v, f = solid
    pts = [v[(v[:, 2] >= z0) & (v[:, 2] <= z1), :2]]
    e = _edges(f)
    a, b = v[e[:, 0]], v[e[:, 1]]
    for z in {z0, z1}:
        cross = (a[:, 2] - z) * (b[:, 2] - z) < 0
        t = (z - a[cross, 2]) / (b[cross, 2] - a[cross, 2])
        pts.append(a[cross, :2] + t[:, None] * (b[cross, :2] - a[cross, :2]))
    pts = np.concatenate(pts)
    return _hull_2d(pts) if len(pts) else pts


def polygon_hits_squares(poly: np.ndarray, cx: np.ndarray, cy: np.ndarray, half: float) -> np.ndarray:
    """Whether a convex polygon meets axis-aligned squares (separating-axis test).

    Args:
        poly: (K, 2) convex polygon (K >= 1; a point or a segment also works).
        cx, cy: (M,) square centres, metres.
        half: half side of every square, metres.

    Returns:
        (M,) bool, True where the polygon and the square overlap by more than a hair.
    """
    hit = ((poly[:, 0].min() < cx + half - _EPS) & (poly[:, 0].max() > cx - half + _EPS)
           & (poly[:, 1].min() < cy + half - _EPS) & (poly[:, 1].max() > cy - half + _EPS))
    k = len(poly)
    if k >= 2:
        d = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-d[:, 1], d[:, 0]], axis=1)
        normals = normals[np.linalg.norm(normals, axis=1) > 1e-12]
        for n in normals:
            proj = poly @ n
            c = cx * n[0] + cy * n[1]
            r = half * (abs(n[0]) + abs(n[1]))
            hit &= (proj.max() > c - r + _EPS) & (proj.min() < c + r - _EPS)
    return hit


def _top_at(solid: Mesh, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Top surface height of a convex solid above points (x, y), or -inf where it is not above."""
    v, f = solid
    a = v[f[:, 0]]
    n = np.cross(v[f[:, 1]] - a, v[f[:, 2]] - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = np.einsum("ij,ij->i", n, a)
    up, down, side = n[:, 2] > 1e-9, n[:, 2] < -1e-9, np.abs(n[:, 2]) <= 1e-9
    z = lambda m: (d[m, None] - n[m, 0:1] * x - n[m, 1:2] * y) / n[m, 2:3]  # noqa: E731
    zmax = z(up).min(axis=0)
    zmin = z(down).max(axis=0) if down.any() else np.full_like(x, -np.inf)
    inside = zmin <= zmax + 1e-9
    if side.any():
        inside &= ((n[side, 0:1] * x + n[side, 1:2] * y) <= d[side, None] + 1e-9).all(axis=0)
    return np.where(inside, zmax, -np.inf)


def build_grids(solids: list[Mesh], cfg: WorldConfig) -> dict[str, np.ndarray]:
    """All layers of the module docstring for the given collision solids."""
    grid = Grid.of(cfg)
    n, res = grid.n, grid.res_m
    centres = grid.centres()
    x0 = grid.x0
    solid = np.zeros((n, n), bool)
    occupied = np.zeros((n, n), bool)
    height = np.zeros((n, n), np.float32)
    alt, vm, margin = cfg.flight_alt_m, cfg.vertical_margin_m, cfg.safety_margin_m

    def cells_in(lo: np.ndarray, hi: np.ndarray, grow: float):
        i0 = np.clip(np.floor((lo - grow - x0) / res).astype(int), 0, n - 1)
        i1 = np.clip(np.floor((hi + grow - x0) / res).astype(int), 0, n - 1)
        ix, iy = np.meshgrid(np.arange(i0[0], i1[0] + 1), np.arange(i0[1], i1[1] + 1), indexing="ij")
        return ix.ravel(), iy.ravel()

    for s in solids:
        v = s[0]
        lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
        if (hi < x0).any() or (lo > -x0).any():
            continue
        ix, iy = cells_in(lo, hi, 0.0)
        top = _top_at(s, centres[ix], centres[iy])
        np.maximum.at(height, (ix, iy), np.maximum(top, 0.0).astype(np.float32))
        if v[:, 2].min() > alt + vm or v[:, 2].max() < alt - vm:
            continue
        fp = slab_footprint(s, alt, alt)
        if len(fp):
            solid[ix, iy] |= polygon_hits_squares(fp, centres[ix], centres[iy], res / 2)
        fp = slab_footprint(s, alt - vm, alt + vm)
        if len(fp):
            gx, gy = cells_in(fp.min(axis=0), fp.max(axis=0), margin)
            occupied[gx, gy] |= polygon_hits_squares(fp, centres[gx], centres[gy], res / 2 + margin)
    return {
        "solid": solid,
        "occupied": occupied | solid,
        "height": height,
        "quadrant": grid.quadrant_map(),
        "holdout": grid.holdout_mask(),
        "centres_m": centres,
        "grid_res_m": np.float64(res),
        "flight_alt_m": np.float64(alt),
        "safety_margin_m": np.float64(margin),
    }
