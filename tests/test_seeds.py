"""The derived random streams (cadence_bullet/seeds.py): distinct, deterministic, closed."""

import numpy as np
import pytest

from cadence_bullet import seeds


def test_every_stream_and_index_gets_its_own_seed():
    # an ad-hoc "seed + 1" would collide: stream 1 of run 0 would be run 1's seed
    drawn = [seeds.derive(s, name, i) for s in range(4) for name in seeds.STREAMS for i in range(8)]
    drawn += [seeds.derive(s, name) for s in range(4) for name in seeds.STREAMS]
    assert len(set(drawn)) == len(drawn)
    assert all(0 <= d < 2**31 for d in drawn)  # fits torch's manual_seed and gymnasium's seed


def test_a_stream_is_the_same_on_every_call():
    assert seeds.derive(7, "dagger round", 2) == seeds.derive(7, "dagger round", 2)
    a = seeds.generator(7, "epoch shuffle", 3).integers(0, 1000, 16)
    b = seeds.generator(7, "epoch shuffle", 3).integers(0, 1000, 16)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, seeds.generator(7, "epoch shuffle", 4).integers(0, 1000, 16))


def test_an_unknown_stream_name_is_refused():
    with pytest.raises(ValueError, match="unknown random stream 'dagger rounds'"):
        seeds.derive(0, "dagger rounds", 1)


@pytest.mark.parametrize("seed, index", [(-1, ()), (0, (-2,))])
def test_negative_seeds_and_indices_are_refused(seed, index):
    with pytest.raises(ValueError, match="non-negative"):
        seeds.derive(seed, "training env", *index)
