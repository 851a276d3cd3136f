#!/usr/bin/env python
"""Benchmark the depth network here and write an energy profile:
python scripts/benchmark_mde.py --alpha 256 --rhos 1,0.5,0.25,0.125 --device cpu --out models/energy/local-cpu.json

Same as ``cadence mde bench``; see ``--help``.
"""

import sys

from cadence_bullet.cli import main

if __name__ == "__main__":
    sys.exit(main(["mde", "bench", *sys.argv[1:]]))
