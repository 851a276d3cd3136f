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
    scene = load_world(tiny_world)
    n = MAX_RAYS_PER_BATCH + 10
    origins = np.tile([[0.0, 0.0, 50.0]], (n, 1))
    ends = np.tile([[0.0, 0.0, -1.0]], (n, 1))
    bodies, fracs = ray_test(scene.client, origins, ends)
    assert bodies.shape == (n,)
    # every ray is answered the same way: chunking must not drop the tail
    assert len(set(bodies.tolist())) == 1 and len(set(fracs.tolist())) == 1
