"""The forward-looking camera: RGB and metric depth from one PyBullet render.

Depth follows AirSim: ``planar`` is the distance along the optical axis (DepthPlanar),
``perspective`` the distance along each pixel's ray (DepthPerspective, the default the paper's
release used). Both are clipped to [min_range_m, max_range_m]; the sky is max_range_m.
"""

from __future__ import annotations

import math

import numpy as np

from cadence_bullet.config import CameraConfig
from cadence_bullet.sim._bullet import pybullet as p

# a fixed sun: from the south-east, 50 degrees up; soft ambient so that shadowed sides keep texture
LIGHT = {"lightDirection": [0.5, -0.6, 0.9], "lightColor": [1.0, 1.0, 0.97],
         "lightAmbientCoeff": 0.55, "lightDiffuseCoeff": 0.5, "lightSpecularCoeff": 0.04}


def vertical_fov_deg(cfg: CameraConfig) -> float:
    """Vertical field of view for square pixels, degrees."""
    return math.degrees(2 * math.atan(math.tan(math.radians(cfg.hfov_deg) / 2) * cfg.height_px / cfg.width_px))


def ray_length_factor(cfg: CameraConfig) -> np.ndarray:
    """(H, W) float32: perspective depth / planar depth for each pixel centre (>= 1)."""
    fx = (cfg.width_px / 2) / math.tan(math.radians(cfg.hfov_deg) / 2)
    u = (np.arange(cfg.width_px) + 0.5 - cfg.width_px / 2) / fx
    v = (np.arange(cfg.height_px) + 0.5 - cfg.height_px / 2) / fx
    return np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2).astype(np.float32)


def projection_matrix(cfg: CameraConfig, far_m: float) -> list[float]:
    """PyBullet's column-major 4x4 projection for the camera, sampling every pixel at its centre.

    TinyRenderer rasterises at integer viewport coordinates, the top-left corner of each pixel,
    where OpenGL (EGL) samples at pixel centres. For TinyRenderer the frustum is shifted by half a
    pixel (+1/W, +1/H in normalised device coordinates: entries [0][2] and [1][2] of the matrix) so
    that pixel (r, c) shows the ray through (c + 0.5, r + 0.5), the ray :func:`ray_length_factor`
    and every analytic check assume. Without it oblique surfaces are off by up to half a pixel's
    slope (2 % at 64x36) and objects spill one pixel past their edge.
    """
    m = list(p.computeProjectionMatrixFOV(fov=vertical_fov_deg(cfg), aspect=cfg.width_px / cfg.height_px,
                                          nearVal=cfg.near_m, farVal=far_m))
    if cfg.renderer == "tiny":
        m[8] += 1.0 / cfg.width_px
        m[9] += 1.0 / cfg.height_px
    return m


class Camera:
    """Renders (rgb, depth) at a pose; one instance per client and camera configuration.

    Args:
        client: PyBullet client id.
        cfg: camera configuration (resolution, FOV, pitch, ranges, depth kind, renderer).
    """

    def __init__(self, client: int, cfg: CameraConfig):
        self.client = client
        self.cfg = cfg
        self.far_m = cfg.max_range_m + 1.0  # planar <= perspective, so nothing within range is cut
        self.projection = projection_matrix(cfg, self.far_m)
        self._factor = ray_length_factor(cfg) if cfg.depth_kind == "perspective" else None
        self._renderer = p.ER_TINY_RENDERER if cfg.renderer == "tiny" else p.ER_BULLET_HARDWARE_OPENGL

    def view_matrix(self, x: float, y: float, z: float, yaw_deg: float, pitch_deg: float | None = None):
        pitch = math.radians(self.cfg.pitch_deg if pitch_deg is None else pitch_deg)
        yaw = math.radians(yaw_deg)
        fwd = (math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch))
        up = (-math.sin(pitch) * math.cos(yaw), -math.sin(pitch) * math.sin(yaw), math.cos(pitch))
        return p.computeViewMatrix([x, y, z], [x + fwd[0], y + fwd[1], z + fwd[2]], up)

    def render(self, x: float, y: float, z: float, yaw_deg: float,
               pitch_deg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Render at a pose (metres, degrees; yaw 0 faces +x, counter-clockwise positive).

        Returns:
            rgb: (H, W, 3) uint8.
            depth: (H, W) float32 metres, planar or perspective per the config, clipped to
            [min_range_m, max_range_m], max_range_m where nothing was hit. Same render as rgb.
        """
        cfg = self.cfg
        _, _, rgba, zbuf, _ = p.getCameraImage(
            cfg.width_px, cfg.height_px, self.view_matrix(x, y, z, yaw_deg, pitch_deg), self.projection,
            renderer=self._renderer, shadow=int(cfg.shadows), flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client, **LIGHT)
        rgb = np.asarray(rgba, np.uint8).reshape(cfg.height_px, cfg.width_px, 4)[:, :, :3].copy()
        return rgb, self.depth_from_buffer(np.asarray(zbuf, np.float32).reshape(cfg.height_px, cfg.width_px))

    def depth_from_buffer(self, zbuf: np.ndarray) -> np.ndarray:
        """Metric depth (H, W) float32 from PyBullet's non-linear depth buffer in [0, 1]."""
        near, far = self.cfg.near_m, self.far_m
        zbuf = zbuf.astype(np.float64)
        planar = far * near / (far - (far - near) * zbuf)
        depth = planar if self._factor is None else planar * self._factor
        depth[zbuf >= 1.0] = self.cfg.max_range_m  # sky
        return np.clip(depth, self.cfg.min_range_m, self.cfg.max_range_m).astype(np.float32)
