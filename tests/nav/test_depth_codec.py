"""The policy's uint8 depth (cadence_bullet/nav/depth_codec.py): encoded by the backends, decoded by
the Q-network, the same metres both ways."""

import numpy as np
import pytest
import torch as th

from cadence_bullet.nav import depth_codec


def test_block_means_are_clipped_to_whole_metres_and_the_far_level():
    # (1, 4, 4) centimetres in 2 x 2 blocks of means 0.5 m, 10.75 m, 600 m (sky) and 255.5 m
    cm = np.array([[[40, 60, 1000, 1100],
                    [40, 60, 1100, 1100],
                    [60000, 60000, 25500, 25600],
                    [60000, 60000, 25500, 25600]]], np.uint16)
    out = depth_codec.encode(cm, 2, 2)
    assert out.dtype == np.uint8 and out.shape == (1, 2, 2)
    # 0.5 m clipped up to the near level, 10.75 m floored to whole metres, the rest the far level
    assert out[0].tolist() == [[1, 10], [255, 255]]
    assert depth_codec.is_far(out).tolist() == [[[False, False], [True, True]]]


def test_the_network_reads_back_the_metres_the_env_wrote():
    metres = th.tensor([0.0, 1.0, 2.0, 10.0, 255.0])  # 0: no image
    sb3 = metres / 255.0  # SB3's own scaling of a uint8 box
    assert th.equal(depth_codec.network_input(sb3, "linear"), sb3)
    inverse = depth_codec.network_input(sb3, "inverse")
    # float32 round trip through / 255 and * 255: within a few ulps of 1 / metres
    assert th.allclose(inverse, th.tensor([0.0, 1.0, 0.5, 0.1, 1 / 255]), rtol=1e-6, atol=0)


def test_an_unknown_encoding_is_refused():
    with pytest.raises(ValueError, match="'log' is not one of linear, inverse"):
        depth_codec.network_input(th.zeros(1), "log")
