"""Offline data: RGB-D collection and its torch Dataset, checksummed shards and the worker pool,
the observation cache, A* planning, the episode sets graded by difficulty and the curriculum."""
