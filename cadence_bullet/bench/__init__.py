"""Benchmarks: ``python -m cadence_bullet.bench {world,render,cache,moves,network,env} [--json]``.

Each measures the real code path and prints ratios against a baseline run in the same process.
"""
