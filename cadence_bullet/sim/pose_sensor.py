"""GPS/IMU: the drone's pose with optional seeded Gaussian noise.

Frame: the world frame (x east, y north, z up, metres; yaw degrees, 0 faces +x, counter-clockwise
positive). Configured by the ``drone`` section (``gps_noise_std_m``, ``yaw_noise_std_deg``); it
needs no PyBullet, so the cached env reads it as the live one does.
"""

from __future__ import annotations

import numpy as np

from cadence_bullet.config import DroneConfig


class PoseSensor:
    """Reads (x, y, z, yaw_deg) with noise of the given standard deviations (metres, degrees).

    Args:
        position_std_m: noise on x, y and z.
        yaw_std_deg: noise on the yaw; the reading is wrapped into [0, 360).
        rng: a seeded generator, or an int seed.
    """

    def __init__(self, position_std_m: float = 0.0, yaw_std_deg: float = 0.0,
                 rng: np.random.Generator | int | None = 0):
        self.position_std_m = float(position_std_m)
        self.yaw_std_deg = float(yaw_std_deg)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)

    @classmethod
    def from_config(cls, cfg: DroneConfig, seed: int | np.random.Generator | None = 0) -> PoseSensor:
        """The drone's GPS/IMU as configured; noise drawn from ``seed``."""
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng([seed or 0, 0x6E5])
        return cls(cfg.gps_noise_std_m, cfg.yaw_noise_std_deg, rng)

    @property
    def noiseless(self) -> bool:
        return self.position_std_m == 0 and self.yaw_std_deg == 0

    def read(self, x: float, y: float, z: float, yaw_deg: float) -> np.ndarray:
        """(4,) float64 noisy (x, y, z, yaw_deg)."""
        out = np.array([x, y, z, yaw_deg], np.float64)
        if self.position_std_m > 0:
            out[:3] += self.rng.normal(0.0, self.position_std_m, 3)
        if self.yaw_std_deg > 0:
            out[3] += self.rng.normal(0.0, self.yaw_std_deg)
        out[3] %= 360.0
        return out
