"""Merge object geometry into one textured mesh per (material, tile) and encode it as OBJ.

TinyRenderer draws one texture per visual shape, so the whole map is merged into a few dozen
meshes (one per material and spatial tile) instead of thousands of bodies: load time and render
time both scale with the number of shapes. Texture coordinates are planar per face, in metres
divided by the material's repeat size, so a brick is the same size on every wall.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from cadence_bullet.world.geometry import Visual
from cadence_bullet.world.textures import MATERIALS

_UV_OFFSET = 1024.0  # keeps texture coordinates positive (TinyRenderer wraps with the fractional part)


def face_uvs(tri: np.ndarray, material: str) -> np.ndarray:
    """Planar texture coordinates of triangles.

    Args:
        tri: (M, 3, 3) float64 triangle corners, metres.
        material: key of :data:`MATERIALS`.

    Returns:
        (M, 3, 2) float64 (u, v): u runs horizontally along the face, v up the face (north on
        horizontal faces), each divided by the material's repeat size.
    """
    mat = MATERIALS[material]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    u_axis = np.stack([-n[:, 1], n[:, 0], np.zeros(len(n))], axis=1)
    horizontal = np.linalg.norm(u_axis, axis=1) < 1e-6
    u_axis[horizontal] = [1.0, 0.0, 0.0]
    u_axis /= np.linalg.norm(u_axis, axis=1, keepdims=True)
    v_axis = np.cross(n, u_axis)
    v_axis[horizontal] = [0.0, 1.0, 0.0]
    u = np.einsum("mkj,mj->mk", tri, u_axis) / mat.repeat_u_m
    v = np.einsum("mkj,mj->mk", tri, v_axis) / mat.repeat_v_m
    return np.stack([u, v], axis=2) + _UV_OFFSET


def group_by_tile(visuals: list[Visual], half_m: float, tile_m: float) -> dict[tuple[str, int, int], list[np.ndarray]]:
    """Triangles of all visual pieces grouped by (material, tile x index, tile y index).

    Returns:
        mapping to lists of (M, 3, 3) float64 triangle arrays; a piece goes to the tile of its centre.
    """
    groups: dict[tuple[str, int, int], list[np.ndarray]] = defaultdict(list)
    n_tiles = max(1, math.ceil(2 * half_m / tile_m - 1e-9))
    for material, v, f in visuals:
        if len(f) == 0:
            continue
        tri = v[f]
        c = tri.reshape(-1, 3).mean(axis=0)
        tx = int(np.clip((c[0] + half_m) // tile_m, 0, n_tiles - 1))
        ty = int(np.clip((c[1] + half_m) // tile_m, 0, n_tiles - 1))
        groups[(material, tx, ty)].append(tri)
    return groups


def obj_bytes(tri: np.ndarray, material: str) -> bytes:
    """Wavefront OBJ text of (M, 3, 3) triangles with per-corner UVs and per-face normals."""
    m = len(tri)
    uv = face_uvs(tri, material)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    lines = [f"# cadence_bullet render mesh: material {material}, {m} triangles"]
    lines += [f"v {x:.3f} {y:.3f} {z:.3f}" for x, y, z in tri.reshape(-1, 3)]
    lines += [f"vt {u:.4f} {v:.4f}" for u, v in uv.reshape(-1, 2)]
    lines += [f"vn {x:.4f} {y:.4f} {z:.4f}" for x, y, z in n]
    k = np.arange(m)
    lines += [f"f {3*i+1}/{3*i+1}/{i+1} {3*i+2}/{3*i+2}/{i+1} {3*i+3}/{3*i+3}/{i+1}" for i in k]
    return ("\n".join(lines) + "\n").encode()
