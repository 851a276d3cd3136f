"""Depth is metrically right: a wall and a box at known distances, planar and perspective."""

import dataclasses
import math

import numpy as np
import pybullet as p
import pytest

from cadence_bullet.config import CameraConfig
from cadence_bullet.errors import RendererError
from cadence_bullet.sim.camera import Camera, ray_length_factor
from cadence_bullet.sim.scene import connect


def _box(client, centre, half, rgba=(0.8, 0.3, 0.2, 1)):
    vs = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=client)
    return p.createMultiBody(0, -1, vs, centre, physicsClientId=client)


@pytest.fixture
def wall_scene():
    """A 200 m wide wall whose face is the plane x = 10 m, a box whose face is at x = 6 m."""
    c = connect()
    _box(c, [10.5, 0, 0], [0.5, 100, 100])
    _box(c, [6.5, -3.0, 4.0], [0.5, 1.0, 1.0], rgba=(0.1, 0.4, 0.9, 1))
    yield c
    p.disconnect(c)


@pytest.mark.parametrize("kind", ["planar", "perspective"])
def test_wall_and_box_depth_within_one_percent(wall_scene, kind):
    cfg = CameraConfig(width_px=128, height_px=72, depth_kind=kind)
    rgb, depth = Camera(wall_scene, cfg).render(0.0, 0.0, 4.0, 0.0)
    assert rgb.shape == (72, 128, 3) and rgb.dtype == np.uint8
    assert depth.shape == (72, 128) and depth.dtype == np.float32
    fx = 64 / math.tan(math.radians(45))
    u = (np.arange(128) + 0.5 - 64) / fx
    v = (np.arange(72) + 0.5 - 36) / fx
    factor = np.sqrt(1 + u[None] ** 2 + v[:, None] ** 2) if kind == "perspective" else np.ones((72, 128))
    box_px = rgb[:, :, 2].astype(int) > rgb[:, :, 0]  # the blue box (the wall is red)
    assert box_px.sum() > 50
    # where each pixel's ray meets the planes x = 6 and x = 7 (camera looks along +x from z = 4)
    y6, z6 = -6 * u[None, :] + 0 * v[:, None], 4 - 6 * v[:, None] + 0 * u[None, :]
    y7, z7 = -7 * u[None, :] + 0 * v[:, None], 4 - 7 * v[:, None] + 0 * u[None, :]
    front = (y6 > -3.9) & (y6 < -2.1) & (z6 > 3.1) & (z6 < 4.9)
    clear = lambda y, z: (y < -4.1) | (y > -1.9) | (z < 2.9) | (z > 5.1)  # noqa: E731
    wall = clear(y6, z6) & clear(y7, z7)
    assert front.sum() > 20 and box_px[front].all() and not box_px[wall].any()
    assert np.allclose(depth[front], (6.0 * factor)[front], rtol=0.01)
    assert np.allclose(depth[wall], (10.0 * factor)[wall], rtol=0.01)


def test_rgb_and_depth_align_pixel_for_pixel(wall_scene):
    rgb, depth = Camera(wall_scene, CameraConfig(width_px=96, height_px=54)).render(0.0, 0.0, 4.0, 0.0)
    box_px = rgb[:, :, 2].astype(int) > rgb[:, :, 0]
    near = depth < 8.0  # box at 6 m (at most 6 * 1.73 m along the ray at the image corner)
    assert np.array_equal(box_px, near)


def test_sky_is_max_range_and_values_are_clipped():
    c = connect()
    _box(c, [0.5, 0, 4.0], [0.2, 0.2, 0.2])  # 0.3 m in front: closer than min_range
    cfg = CameraConfig(width_px=64, height_px=36, min_range_m=1.0, max_range_m=255.0)
    _, depth = Camera(c, cfg).render(0.0, 0.0, 4.0, 0.0)
    assert depth.max() == 255.0 and depth.min() == 1.0
    assert (depth == 255.0).mean() > 0.3  # the sky and beyond
    p.disconnect(c)


def test_pitch_and_yaw_point_the_camera(wall_scene):
    cam = Camera(wall_scene, CameraConfig(width_px=64, height_px=36, depth_kind="planar"))
    _, ahead = cam.render(0.0, 0.0, 4.0, 0.0)
    _, behind = cam.render(0.0, 0.0, 4.0, 180.0)
    assert ahead.max() < 20 and (behind == 255.0).all()
    _, up = cam.render(0.0, 0.0, 4.0, 0.0, pitch_deg=30.0)
    # planar depth at the image centre is the distance along the pitched axis: 10 m / cos(30 deg)
    assert np.isclose(up[17:19, 31:33].mean(), 10.0 / math.cos(math.radians(30)), rtol=0.01)


def test_ray_length_factor_is_one_at_the_centre_and_grows_outwards():
    f = ray_length_factor(dataclasses.replace(CameraConfig(), width_px=256, height_px=144))
    assert f.shape == (144, 256) and f.min() >= 1.0 and f.min() < 1.0001
    assert np.isclose(f[72, 0], math.sqrt(1 + (127.5 / 128) ** 2), rtol=1e-3)


def test_egl_where_it_cannot_load_is_a_clear_error(monkeypatch):
    import importlib.util

    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    with pytest.raises(RendererError, match="EGL plugin could not be loaded"):
        connect(egl=True)


def test_ground_has_no_holes(tiny_world):
    """Where meshes meet, TinyRenderer leaves hairline cracks; the world's underlay must fill them."""
    from cadence_bullet.bench.render import free_poses
    from cadence_bullet.sim.scene import load_world

    scene = load_world(tiny_world, collision=False)
    cam = Camera(scene.client, CameraConfig(width_px=128, height_px=72, pitch_deg=-10.0))
    for x, y, z, yaw in free_poses(scene.grids, scene.cfg.size_m, 40):
        _, depth = cam.render(x, y, z, yaw)
        assert (depth[40:] < 255.0).all(), (x, y, yaw)  # below the horizon there is always ground


def test_egl_renderer_renders_the_world(tiny_world):
    """The opt-in EGL plugin (Mesa's llvmpipe on this CPU machine) renders the same scene layout.

    Its depth is not yet pixel-compatible with TinyRenderer (the horizon and far ground differ by
    up to ~20%): TinyRenderer stays the default and the renderer the data sets are made with.
    """
    from cadence_bullet.sim.scene import load_world

    cfg = CameraConfig(width_px=64, height_px=36)
    tiny = load_world(tiny_world, collision=False)
    egl = load_world(tiny_world, client=connect(egl=True), collision=False)
    _, d_tiny = Camera(tiny.client, cfg).render(0.0, -10.0, 4.0, 90.0)
    rgb, d_egl = Camera(egl.client, dataclasses.replace(cfg, renderer="egl")).render(0.0, -10.0, 4.0, 90.0)
    assert rgb.shape == (36, 64, 3) and d_egl.shape == (36, 64) and rgb.std() > 5
    assert abs((d_egl == 255.0).mean() - (d_tiny == 255.0).mean()) < 0.1  # about the same sky
    assert 1.0 <= d_egl.min() and np.median(np.abs(d_egl - d_tiny) / d_tiny) < 0.1


# -- depth is sampled at pixel centres: an independent ray/box intersection -------------------------

# (centre, half extents, yaw deg, pitch deg) of oriented boxes, and the ground as a thin slab
_BOXES = [((12.0, 3.0, 2.0), (1.5, 4.0, 3.0), 30.0, 0.0), ((6.0, -6.0, 1.0), (1.0, 1.0, 2.0), 60.0, 0.0),
          ((-8.0, 10.0, 2.0), (2.0, 3.0, 2.5), 10.0, 25.0), ((3.0, 14.0, 2.0), (2.0, 2.0, 5.0), 45.0, -20.0),
          ((-9.0, -7.0, 3.0), (1.5, 2.5, 1.0), 75.0, 35.0), ((0.0, 0.0, -0.5), (100.0, 100.0, 0.5), 0.0, 0.0)]


def _rotation(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    cy, sy = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    cp, sp = math.cos(math.radians(pitch_deg)), math.sin(math.radians(pitch_deg))
    return np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])


def _analytic_depth(cfg: CameraConfig, pose, boxes) -> tuple[np.ndarray, np.ndarray]:
    """(planar, perspective) depth and the id of the box hit through every pixel centre (slab method)."""
    x, y, z, yaw, pitch = pose
    w, h = cfg.width_px, cfg.height_px
    fx = (w / 2) / math.tan(math.radians(cfg.hfov_deg) / 2)
    u = (np.arange(w) + 0.5 - w / 2) / fx
    v = (np.arange(h) + 0.5 - h / 2) / fx
    pr, yr = math.radians(pitch), math.radians(yaw)
    fwd = np.array([math.cos(pr) * math.cos(yr), math.cos(pr) * math.sin(yr), math.sin(pr)])
    up = np.array([-math.sin(pr) * math.cos(yr), -math.sin(pr) * math.sin(yr), math.cos(pr)])
    right = np.cross(fwd, up)
    d = fwd + u[None, :, None] * right - v[:, None, None] * up  # (H, W, 3), unit length along the axis
    best = np.full((h, w), np.inf)
    which = np.full((h, w), -1)
    for k, (c, half, byaw, bpitch) in enumerate(boxes):
        rot = _rotation(byaw, bpitch)
        o = rot.T @ (np.array([x, y, z]) - c)
        dl = d @ rot  # rows: R^T d
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-np.array(half) - o) / dl, (np.array(half) - o) / dl
        tmin, tmax = np.minimum(t1, t2).max(-1), np.maximum(t1, t2).min(-1)
        hit = (tmax >= tmin) & (tmin > 0) & (tmin < best)
        best[hit], which[hit] = tmin[hit], k
    return best, best * np.linalg.norm(d, axis=-1), which


def _box_bodies(client, boxes):
    for c, half, yaw, pitch in boxes:
        q = p.getQuaternionFromEuler([0.0, math.radians(pitch), math.radians(yaw)])
        vs = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.7, 0.4, 0.3, 1], physicsClientId=client)
        p.createMultiBody(0, -1, vs, c, q, physicsClientId=client)


@pytest.mark.parametrize("size", [(64, 36), (128, 72), (256, 144)])
@pytest.mark.parametrize("kind", ["planar", "perspective"])
def test_depth_is_exact_at_pixel_centres_on_oblique_yawed_and_pitched_boxes(size, kind):
    """Within 0.5 % of the analytic distance at every pixel whose neighbours see the same surface
    (a pixel on a silhouette may be either side: its centre lies within a hair of the edge), and
    sky wherever the pixel and its neighbours see nothing. Corner sampling errs by up to 2 %."""
    c = connect()
    _box_bodies(c, _BOXES)
    cfg = CameraConfig(width_px=size[0], height_px=size[1], depth_kind=kind)
    cam = Camera(c, cfg)
    checked = 0
    for yaw in (0.0, 90.0, 225.0):
        for pitch in (-15.0, 0.0, 20.0):
            _, depth = cam.render(0.0, 0.0, 4.0, yaw, pitch)
            planar, persp, which = _analytic_depth(cfg, (0.0, 0.0, 4.0, yaw, pitch), _BOXES)
            ref = planar if kind == "planar" else persp
            pad = np.pad(which, 1, mode="edge")
            same = np.ones_like(which, bool)
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    same &= pad[1 + dr:1 + dr + which.shape[0], 1 + dc:1 + dc + which.shape[1]] == which
            inner = same & (which >= 0) & (ref < cfg.max_range_m)
            assert np.allclose(depth[inner], ref[inner], rtol=0.005), (yaw, pitch)
            assert (depth[same & (which < 0)] == cfg.max_range_m).all(), (yaw, pitch)
            checked += inner.sum()
    p.disconnect(c)
    assert checked > 0.3 * 9 * size[0] * size[1]  # the test saw surfaces, not only sky


def test_objects_end_at_their_true_edge():
    """The issue's case: a face in the plane x = 6 m, y in [0, 5] m, below z = 4 m; camera at
    (0, 0, 4) facing +x, 64x36 planar. Pixels whose centre ray passes beside or above it see sky."""
    c = connect()
    _box_bodies(c, [((6.5, 2.5, 2.0), (0.5, 2.5, 2.0), 0.0, 0.0)])
    cfg = CameraConfig(width_px=64, height_px=36, depth_kind="planar")
    _, depth = Camera(c, cfg).render(0.0, 0.0, 4.0, 0.0)
    planar, _, which = _analytic_depth(cfg, (0.0, 0.0, 4.0, 0.0, 0.0), [((6.5, 2.5, 2.0), (0.5, 2.5, 2.0), 0, 0)])
    p.disconnect(c)
    assert depth[20, 32] == 255.0 and depth[17, 20] == 255.0
    assert np.array_equal(depth < 255.0, which >= 0)
    assert np.allclose(depth[which >= 0], planar[which >= 0], rtol=0.005)
