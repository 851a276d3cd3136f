"""Every derived random stream from one place.

A stage is given one seed; each random stream inside it (an env's episode sampler, a DAgger round,
an epoch's shuffle, ...) draws from a seed derived from (that seed, the stream's name, its indices)
by numpy's ``SeedSequence``, so that no two streams share a seed by accident (``seed + 1`` of run 0
is run 1's ``seed``) and adding a stream changes none of the others.

The world, path and data-set generators keep the entropy lists they were built with
(``default_rng([seed, k])``: already a ``SeedSequence``), so committed worlds and models stay
byte-identical.
"""

from __future__ import annotations

import zlib

import numpy as np

STREAMS = ("training env", "validation env", "warm-start world", "dagger round", "bn calibration",
           "validation images", "epoch shuffle")
"""The named streams; a name outside this tuple is refused, so that a typo cannot start a new one."""


def _sequence(seed: int, name: str, index: tuple[int, ...]) -> np.random.SeedSequence:
    if name not in STREAMS:
        raise ValueError(f"unknown random stream {name!r}; streams: {', '.join(STREAMS)}")
    if seed < 0 or any(i < 0 for i in index):
        raise ValueError(f"seeds and stream indices are non-negative, got seed {seed}, indices {index}")
    # the count of indices goes in too: SeedSequence pads its entropy with zeros, so that [s, name]
    # and [s, name, 0] would otherwise be one stream
    return np.random.SeedSequence([int(seed), zlib.crc32(name.encode()), len(index), *map(int, index)])


def derive(seed: int, name: str, *index: int) -> int:
    """The integer seed, in [0, 2**31), of stream ``name`` (at ``index``) of a stage run with ``seed``:
    for the APIs that take an int (an env's ``seed``, ``torch.Generator.manual_seed``)."""
    return int(_sequence(seed, name, index).generate_state(1, np.uint32)[0] >> 1)


def generator(seed: int, name: str, *index: int) -> np.random.Generator:
    """A numpy generator for stream ``name`` (at ``index``) of a stage run with ``seed``."""
    return np.random.default_rng(_sequence(seed, name, index))
