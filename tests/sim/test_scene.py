import numpy as np
import pybullet as p

from cadence_bullet.sim.scene import MAX_RAYS_PER_BATCH, load_world, ray_test


def test_load_creates_render_and_collision_bodies(tiny_world):
    scene = load_world(tiny_world)
    n_meshes = len(scene.world["render_meshes"])
    assert len(scene.render_bodies) == n_meshes
    assert len(scene.collision_bodies) > 0
    assert p.getNumBodies(physicsClientId=scene.client) == n_meshes + len(scene.collision_bodies)
    assert scene.triangles == sum(m["triangles"] for m in scene.world["render_meshes"])
    p.disconnect(scene.client)


def test_two_scenes_live_side_by_side(tiny_world):
    a, b = load_world(tiny_world), load_world(tiny_world, collision=False)
    assert a.client != b.client
    assert p.getNumBodies(physicsClientId=b.client) == len(b.render_bodies)


def test_ray_batches_larger_than_the_pybullet_limit(tiny_world):
    """Rays past PyBullet's per-call limit each report their own hit: a 3 m box placed away from
    the world is hit by every even ray (straight down from 50 m: at fraction 47 / 51), and every
    odd ray, beside it over nothing, hits nothing; the tail past the limit included."""
    scene = load_world(tiny_world)
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[2.0, 2.0, 1.5], physicsClientId=scene.client)
    box = p.createMultiBody(0, shape, basePosition=[1000.0, 0.0, 1.5], physicsClientId=scene.client)
    n = MAX_RAYS_PER_BATCH + 11
    x = np.where(np.arange(n) % 2 == 0, 1000.0, 2000.0) + np.linspace(-1.0, 1.0, n)
    origins = np.stack([x, np.zeros(n), np.full(n, 50.0)], axis=1)
    ends = origins * [1.0, 1.0, 0.0] + [0.0, 0.0, -1.0]
    bodies, fracs = ray_test(scene.client, origins, ends)
    assert bodies.shape == fracs.shape == (n,)
    assert (bodies[0::2] == box).all() and np.allclose(fracs[0::2], 47.0 / 51.0, atol=1e-6)  # float32 inside Bullet
    assert (bodies[1::2] == -1).all() and (fracs[1::2] == 1.0).all()
    p.disconnect(scene.client)
