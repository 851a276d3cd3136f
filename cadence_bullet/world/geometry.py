"""Triangle geometry of every world object, rebuilt deterministically from its world.json entry.

``object_geometry(obj)`` returns two lists:

- visuals: ``(material, vertices (N, 3) float64 metres, faces (M, 3) int64)`` pieces that are
  merged per material into the render meshes;
- solids: ``(vertices, faces)`` closed convex polyhedra with outward-facing triangles, one
  PyBullet collision body each. The solids of one object never overlap in volume, so a ray's
  crossings with one solid tell inside from outside by parity. The occupancy grid is computed
  from the same solids, so the grid and the ray tests see the same shapes.

All coordinates are in the world frame (x east, y north, z up, metres).
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

Mesh = tuple[np.ndarray, np.ndarray]
Visual = tuple[str, np.ndarray, np.ndarray]

FLAT_KINDS = ("road", "sidewalk", "marking", "driveway", "lawn", "path")
SOLID_KINDS = ("house", "garage", "fence", "hedge", "tree", "pole", "car")
KINDS = FLAT_KINDS + SOLID_KINDS
FLAT_PIECE_M = 8.0  # flat surfaces are split into pieces of at most this side


def _oriented(v: np.ndarray, f: np.ndarray) -> Mesh:
    """Flip the triangles of a convex solid so that every normal points away from its centroid."""
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f, dtype=np.int64).copy()
    c = v.mean(axis=0)
    a, b, d = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, d - a)
    flip = np.einsum("ij,ij->i", n, (a + b + d) / 3 - c) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    return v, f


def box(x0: float, y0: float, z0: float, x1: float, y1: float, z1: float) -> Mesh:
    m = trimesh.creation.box(bounds=[[x0, y0, z0], [x1, y1, z1]])
    return _oriented(m.vertices, m.faces)


def prism_roof(x0: float, y0: float, x1: float, y1: float, z0: float, h: float, hip: bool) -> Mesh:
    """Gable (hip=False) or hip roof over a rectangle, ridge along its longer side."""
    along_x = (x1 - x0) >= (y1 - y0)
    if not along_x:  # build along x in a swapped frame, then swap back
        v, f = prism_roof(y0, x0, y1, x1, z0, h, hip)
        return _oriented(v[:, [1, 0, 2]], f)
    cy = 0.5 * (y0 + y1)
    inset = min(0.5 * (y1 - y0), 0.5 * (x1 - x0) - 1e-3) if hip else 0.0
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0 + inset, cy, z0 + h], [x1 - inset, cy, z0 + h]])
    f = np.array([[0, 1, 2], [0, 2, 3],            # bottom
                  [0, 1, 5], [0, 5, 4],            # south slope
                  [2, 3, 4], [2, 4, 5],            # north slope
                  [3, 0, 4], [1, 2, 5]])           # west and east ends (gable or hip)
    return _oriented(v, f)


def frustum_box(x0, y0, z0, x1, y1, z1, shrink_x: float, shrink_y: float) -> Mesh:
    """A box whose top face is shrunk by the given margins (a car cabin)."""
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0 + shrink_x, y0 + shrink_y, z1], [x1 - shrink_x * 0.6, y0 + shrink_y, z1],
                  [x1 - shrink_x * 0.6, y1 - shrink_y, z1], [x0 + shrink_x, y1 - shrink_y, z1]])
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return _oriented(v, f)


def cylinder(x: float, y: float, z0: float, z1: float, r: float, sections: int = 8) -> Mesh:
    m = trimesh.creation.cylinder(radius=r, height=z1 - z0, sections=sections)
    return _oriented(m.vertices + [x, y, 0.5 * (z0 + z1)], m.faces)


def ellipsoid(x: float, y: float, zc: float, r: float, rz: float, yaw_rad: float) -> Mesh:
    """A low-poly ellipsoid (8 segments, 4 rings: 48 triangles, cheap for TinyRenderer)."""
    seg, bands = 8, 4
    lat = np.linspace(-np.pi / 2, np.pi / 2, bands + 1)[1:-1]
    lon = np.arange(seg) * 2 * np.pi / seg
    ring = np.stack([np.outer(np.cos(lat), np.cos(lon)), np.outer(np.cos(lat), np.sin(lon)),
                     np.repeat(np.sin(lat)[:, None], seg, 1)], axis=2).reshape(-1, 3)
    v = np.concatenate([[[0.0, 0.0, -1.0]], ring, [[0.0, 0.0, 1.0]]]) * [r, r, rz]
    top, k = len(v) - 1, np.arange(seg)
    faces = [np.stack([np.zeros(seg, int), 1 + k, 1 + (k + 1) % seg], 1)]
    for b in range(bands - 2):
        a0, a1 = 1 + b * seg, 1 + (b + 1) * seg
        faces += [np.stack([a0 + k, a0 + (k + 1) % seg, a1 + (k + 1) % seg], 1),
                  np.stack([a0 + k, a1 + (k + 1) % seg, a1 + k], 1)]
    faces.append(np.stack([np.full(seg, top), a1 + (k + 1) % seg, a1 + k], 1))
    f = np.concatenate(faces)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    v = v @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    return _oriented(v + [x, y, zc], f)


def cone(x: float, y: float, z0: float, r: float, h: float, sections: int = 10) -> Mesh:
    m = trimesh.creation.cone(radius=r, height=h, sections=sections)
    return _oriented(m.vertices + [x, y, z0], m.faces)


def _faces_where(v: np.ndarray, f: np.ndarray, keep) -> np.ndarray:
    a, b, d = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, d - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return f[keep(n)]


def _sides(mesh: Mesh) -> Mesh:
    """Only the vertical faces (walls) of a box."""
    v, f = mesh
    return v, _faces_where(v, f, lambda n: np.abs(n[:, 2]) < 0.5)


def _no_bottom(mesh: Mesh) -> Mesh:
    v, f = mesh
    return v, _faces_where(v, f, lambda n: n[:, 2] > -0.5)


def _top(mesh: Mesh) -> Mesh:
    v, f = mesh
    return v, _faces_where(v, f, lambda n: n[:, 2] > 0.5)


def flat_pieces(x0: float, y0: float, x1: float, y1: float, z: float,
                piece_m: float = FLAT_PIECE_M) -> Mesh:
    """A horizontal rectangle at height z split into square-ish pieces no larger than piece_m."""
    nx = max(1, math.ceil((x1 - x0) / piece_m - 1e-9))
    ny = max(1, math.ceil((y1 - y0) / piece_m - 1e-9))
    xs = np.linspace(x0, x1, nx + 1)
    ys = np.linspace(y0, y1, ny + 1)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    v = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], axis=1)
    idx = np.arange(gx.size).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return v, f


def _rect(obj: dict) -> tuple[float, float, float, float]:
    p, d = obj["pose"], obj["dims"]
    return (p["x"] - d["size_x_m"] / 2, p["y"] - d["size_y_m"] / 2,
            p["x"] + d["size_x_m"] / 2, p["y"] + d["size_y_m"] / 2)


def object_geometry(obj: dict) -> tuple[list[Visual], list[Mesh]]:
    """Visual pieces and collision solids of one world.json object (see the module docstring)."""
    kind, p, d, mat = obj["kind"], obj["pose"], obj["dims"], obj["material"]
    visuals: list[Visual] = []
    solids: list[Mesh] = []

    if kind in FLAT_KINDS:
        x0, y0, x1, y1 = _rect(obj)
        z = p["z"]
        if kind == "sidewalk":  # a kerb: top and sides, no collision body
            visuals.append((mat, *_sides(box(x0, y0, 0.0, x1, y1, z))))
            visuals.append((mat, *flat_pieces(x0, y0, x1, y1, z, piece_m=2 * FLAT_PIECE_M)))
        else:
            visuals.append((mat, *flat_pieces(x0, y0, x1, y1, z)))
    elif kind == "house":
        wall_h, roof_h = d["wall_height_m"], d["roof_height_m"]
        for dx0, dy0, dx1, dy1 in d["parts"]:
            x0, y0, x1, y1 = p["x"] + dx0, p["y"] + dy0, p["x"] + dx1, p["y"] + dy1
            walls = box(x0, y0, 0.0, x1, y1, wall_h)
            roof = prism_roof(x0, y0, x1, y1, wall_h, roof_h, hip=d["roof"] == "hip")
            solids += [walls, roof]
            visuals.append((mat["walls"], *_sides(walls)))
            rv, rf = roof
            # gable ends are wall-coloured, slopes are roof-coloured
            visuals.append((mat["roof"], rv, _faces_where(rv, rf, lambda n: n[:, 2] > 0.05)))
            visuals.append((mat["walls"], rv, _faces_where(rv, rf, lambda n: np.abs(n[:, 2]) <= 0.05)))
    elif kind == "garage":
        x0, y0, x1, y1 = _rect(obj)
        g = box(x0, y0, 0.0, x1, y1, d["height_m"])
        solids.append(g)
        visuals.append((mat["walls"], *_sides(g)))
        visuals.append((mat["roof"], *_top(g)))
    elif kind in ("fence", "hedge"):
        x0, y0, x1, y1 = _rect(obj)
        m = box(x0, y0, 0.0, x1, y1, d["height_m"])
        solids.append(m)
        visuals.append((mat, *_no_bottom(m)))
    elif kind == "tree":
        x, y = p["x"], p["y"]
        base, top, r = d["crown_base_m"], d["height_m"], d["crown_radius_m"]
        crown_h = top - base
        if d["species"] == "conifer":
            crown = cone(x, y, base, r, crown_h)
        else:
            crown = ellipsoid(x, y, base + crown_h / 2, r, crown_h / 2, math.radians(p["yaw_deg"]))
        # the collision trunk stops at the crown base (no overlap); the visible one reaches into it
        solids += [cylinder(x, y, 0.0, base, d["trunk_radius_m"], 6), crown]
        visuals.append((mat["bark"], *_sides(cylinder(x, y, 0.0, base + 0.3 * crown_h, d["trunk_radius_m"], 5))))
        visuals.append((mat["leaves"], *crown))
    elif kind == "pole":
        x, y, h, r = p["x"], p["y"], d["height_m"], d["radius_m"]
        yaw = math.radians(p["yaw_deg"])
        pole = cylinder(x, y, 0.0, h, r, 8)
        pole_visual = _sides(cylinder(x, y, 0.0, h, r, 5))
        ca, sa = math.cos(yaw), math.sin(yaw)
        r_out = r / math.cos(math.pi / 8) + 0.01  # clear of the octagon
        arm_len = 1.6
        ax0, ay0 = x + ca * r_out, y + sa * r_out
        ax1, ay1 = x + ca * (r_out + arm_len), y + sa * (r_out + arm_len)
        w = 0.06
        arm = box(min(ax0, ax1) - w * abs(sa), min(ay0, ay1) - w * abs(ca), h - 0.35,
                  max(ax0, ax1) + w * abs(sa), max(ay0, ay1) + w * abs(ca), h - 0.25)
        solids += [pole, arm]
        visuals.append((mat, *pole_visual))
        visuals.append((mat, *_no_bottom(arm)))
    elif kind == "car":
        x, y, yaw = p["x"], p["y"], math.radians(p["yaw_deg"])
        L, W, H = d["length_m"], d["width_m"], d["height_m"]
        body_z0, body_z1 = 0.3, 0.3 + 0.45 * H
        body = box(-L / 2, -W / 2, body_z0, L / 2, W / 2, body_z1)
        cabin = frustum_box(-L * 0.3, -W / 2 + 0.05, body_z1, L * 0.25, W / 2 - 0.05, H, 0.35, 0.15)
        wheels = [box(sx * L * 0.32 - 0.33, sy * (W / 2 - 0.12) - 0.12, 0.0,
                      sx * L * 0.32 + 0.33, sy * (W / 2 - 0.12) + 0.12, body_z0)
                  for sx in (-1, 1) for sy in (-1, 1)]
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
        place = lambda m: (m[0] @ rot + [x, y, 0.0], m[1])  # noqa: E731
        body, cabin, wheels = place(body), place(cabin), [place(w) for w in wheels]
        solids += [body, cabin, *wheels]
        visuals.append((mat["paint"], *body))
        visuals.append((mat["glass"], *cabin))
        visuals += [("rubber", *_sides(w)) for w in wheels]
    else:
        raise ValueError(f"unknown object kind {kind!r}")
    return visuals, solids


def ground_geometry(half_m: float) -> list[Visual]:
    """Lawn around the map, out to one map size beyond it on every side (the horizon).

    Inside the map every square metre is covered by exactly one flat object (a road, a
    sidewalk, a block's lawn), so nothing is drawn twice there.
    """
    e, h = 3 * half_m, half_m
    piece = max(2 * FLAT_PIECE_M, e / 8)
    rings = [(-e, -e, e, -h), (-e, h, e, e), (-e, -h, -h, h), (h, -h, e, h)]
    out = [("grass", *flat_pieces(x0, y0, x1, y1, 0.0, piece_m=piece)) for x0, y0, x1, y1 in rings]
    # a coarse underlay just below the map fills the hairline cracks that TinyRenderer leaves where
    # meshes meet; it is drawn last, so it is shaded only where such a crack lets it through
    out.append(("underlay", *flat_pieces(-h, -h, h, h, -0.05, piece_m=max(2 * FLAT_PIECE_M, h / 4))))
    return out
