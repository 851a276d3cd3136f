#!/usr/bin/env python
"""Build a procedural neighbourhood: python scripts/generate_world.py --preset quick --seed 7 --out worlds/quick-7

Same as ``cadence world generate``; see ``--help``.
"""

import sys

from cadence_bullet.cli import main

if __name__ == "__main__":
    sys.exit(main(["world", "generate", *sys.argv[1:]]))
