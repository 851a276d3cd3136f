"""GPS/IMU: the drone's pose with optional seeded Gaussian noise."""

from __future__ import annotations

import numpy as np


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

    def read(self, x: float, y: float, z: float, yaw_deg: float) -> np.ndarray:
        """(4,) float64 noisy (x, y, z, yaw_deg)."""
        out = np.array([x, y, z, yaw_deg], np.float64)
        if self.position_std_m > 0:
            out[:3] += self.rng.normal(0.0, self.position_std_m, 3)
        if self.yaw_std_deg > 0:
            out[3] += self.rng.normal(0.0, self.yaw_std_deg)
        out[3] %= 360.0
        return out
