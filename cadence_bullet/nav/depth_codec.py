"""The policy's depth maps: how the env encodes them and the Q-network decodes them, in one place.

The env hands the policy its depth as uint8 whole metres, block means of the camera's centimetres
clipped to [``NEAR_M``, ``FAR_M``] = [1, 255] m (one metre per level; ``FAR_M`` is also the sky and
everything beyond the camera's range), and 0 where there is no image (width 0). SB3 divides a uint8
image box by its top, 255, before the features extractor, so the network sees ``metres / FAR_M``.
"""

from __future__ import annotations

import numpy as np
import torch as th

from cadence_bullet.config import DEPTH_ENCODINGS
from cadence_bullet.world.grid import cm_to_depth

NEAR_M = 1.0
"""The nearest depth the policy is given, metres (0 is kept for "no image")."""
FAR_M = 255.0
"""The farthest, metres: the uint8 top; the sky and everything beyond the camera's range read this."""


def encode(depth_cm: np.ndarray, height_px: int, width_px: int) -> np.ndarray:
    """(N, H, W) uint16 centimetres at the camera's resolution -> (N, height_px, width_px) uint8
    metres clipped to [NEAR_M, FAR_M], by block means (the camera's resolution is a multiple of the
    policy's)."""
    cm = np.asarray(depth_cm, np.float32)
    n, h, w = cm.shape
    if (h, w) != (height_px, width_px):
        cm = cm.reshape(n, height_px, h // height_px, width_px, w // width_px).mean(axis=(2, 4))
    return np.clip(cm_to_depth(cm), NEAR_M, FAR_M).astype(np.uint8)


def is_far(depth_m: np.ndarray) -> np.ndarray:
    """Where encoded depth (uint8 metres, any shape) hit nothing within the camera's range."""
    return np.asarray(depth_m) >= FAR_M


def network_input(fraction: th.Tensor, encoding: str) -> th.Tensor:
    """The CNN's input from the depth as SB3 passes it (float, metres / FAR_M, 0 where there is no
    image), same shape: ``linear`` keeps it; ``inverse`` gives 1 / metres (near 1, the sky 1 / FAR_M,
    no image 0), which spreads the near range out."""
    if encoding == "linear":
        return fraction
    if encoding != "inverse":
        raise ValueError(f"depth_encoding {encoding!r} is not one of {', '.join(DEPTH_ENCODINGS)}")
    metres = fraction * FAR_M
    return th.where(metres > 0.5, 1.0 / metres.clamp(min=NEAR_M), th.zeros_like(metres))
