"""Load a world folder into a PyBullet client: merged textured render meshes plus invisible
per-solid collision bodies that ray tests hit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cadence_bullet.config import WorldConfig
from cadence_bullet.errors import WorldSpecError
from cadence_bullet.sim._bullet import pybullet as p
from cadence_bullet.world.geometry import object_geometry
from cadence_bullet.world.grid import Grid
from cadence_bullet.world.spec import load_grids

MAX_RAYS_PER_BATCH = 16383  # rayTestBatch silently returns nothing for 16,384 rays or more


@dataclass
class Scene:
    """A world loaded into one PyBullet client."""

    client: int
    world_dir: Path
    world: dict
    cfg: WorldConfig
    grids: dict[str, np.ndarray]
    grid: Grid
    render_bodies: list[int] = field(default_factory=list)
    collision_bodies: list[int] = field(default_factory=list)
    body_object: dict[int, int] = field(default_factory=dict)
    """Collision body id -> world.json object id."""
    triangles: int = 0
    load_s: float = 0.0


def connect(egl: bool = False) -> int:
    """A new headless PyBullet client (DIRECT); with ``egl`` the EGL render plugin is loaded."""
    client = p.connect(p.DIRECT)
    if egl:
        import importlib.util

        from cadence_bullet.errors import RendererError

        spec = importlib.util.find_spec("eglRenderer")
        pid = p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client) if spec and spec.origin else -1
        if pid < 0:
            p.disconnect(client)
            raise RendererError("renderer 'egl' requested but the EGL plugin could not be loaded on this "
                                "machine (no GPU/EGL driver?); use camera.renderer: tiny")
    return client


def load_world(world_dir: str | Path, client: int | None = None, collision: bool = True,
               render: bool = True) -> Scene:
    """Validate ``world_dir`` and load it into ``client`` (a new DIRECT client when None).

    Args:
        world_dir: folder written by ``generate_world``.
        client: PyBullet client id.
        collision: also create the collision bodies (needed by ray tests and the drone).
        render: also load the textured render meshes (needed by cameras).

    Raises:
        WorldSpecError: the folder or its world.json is missing, malformed or incomplete.
    """
    t0 = time.perf_counter()
    world_dir = Path(world_dir)
    world, cfg, grids = load_grids(world_dir)
    if client is None:
        client = connect()
    kw = {"physicsClientId": client}
    scene = Scene(client, world_dir, world, cfg, grids, Grid.of(cfg))
    textures: dict[str, int] = {}
    for m in world["render_meshes"] if render else ():
        vs = p.createVisualShape(p.GEOM_MESH, fileName=str(world_dir / m["file"]), **kw)
        if vs < 0:
            raise WorldSpecError(f"{world_dir / m['file']}: PyBullet could not load this mesh")
        body = p.createMultiBody(baseMass=0, baseVisualShapeIndex=vs, **kw)
        mat = m["material"]
        if mat not in textures:
            textures[mat] = p.loadTexture(str(world_dir / world["textures"][mat]["file"]), **kw)
        p.changeVisualShape(body, -1, textureUniqueId=textures[mat], rgbaColor=[1, 1, 1, 1], **kw)
        scene.render_bodies.append(body)
        scene.triangles += int(m["triangles"])
    if collision:
        for obj in world["objects"]:
            for v, f in object_geometry(obj)[1]:
                cs = p.createCollisionShape(p.GEOM_MESH, vertices=v.tolist(), indices=f.ravel().tolist(),
                                            flags=p.GEOM_FORCE_CONCAVE_TRIMESH, **kw)
                body = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=cs, **kw)
                # collision-only bodies would otherwise be drawn by TinyRenderer
                p.changeVisualShape(body, -1, rgbaColor=[0, 0, 0, 0], **kw)
                scene.collision_bodies.append(body)
                scene.body_object[body] = obj["id"]
    scene.load_s = time.perf_counter() - t0
    return scene


def ray_test(client: int, origins: np.ndarray, ends: np.ndarray,
             hit_number: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Batched ray tests, chunked below PyBullet's per-call limit.

    Args:
        origins, ends: (N, 3) float64 ray start and end points, metres.
        hit_number: None for the closest hit, or k for the k-th hit along the ray (any order).

    Returns:
        body ids (N,) int (-1: no hit) and hit fractions (N,) float64 in [0, 1].
    """
    origins = np.ascontiguousarray(origins, dtype=np.float64)
    ends = np.ascontiguousarray(ends, dtype=np.float64)
    bodies = np.empty(len(origins), np.int64)
    fracs = np.empty(len(origins), np.float64)
    extra = {} if hit_number is None else {"reportHitNumber": int(hit_number)}
    for s in range(0, len(origins), MAX_RAYS_PER_BATCH):
        res = p.rayTestBatch(origins[s:s + MAX_RAYS_PER_BATCH], ends[s:s + MAX_RAYS_PER_BATCH],
                             numThreads=1, physicsClientId=client, **extra)
        bodies[s:s + len(res)] = [r[0] for r in res]
        fracs[s:s + len(res)] = [r[2] for r in res]
    return bodies, fracs


def all_hits(client: int, origins: np.ndarray, ends: np.ndarray, max_hits: int = 64) -> list[list[int]]:
    """Every body each ray crosses, one entry per surface crossing (a body entered and left counts twice).

    Collision bodies are closed triangle meshes, so a point is inside a body exactly when a ray
    from it to the outside crosses that body's surface an odd number of times.
    """
    hits: list[list[int]] = [[] for _ in range(len(origins))]
    for k in range(max_hits):
        bodies, _ = ray_test(client, origins, ends, hit_number=k)
        if (bodies < 0).all():
            break
        for i in np.flatnonzero(bodies >= 0):
            hits[i].append(int(bodies[i]))
    return hits
