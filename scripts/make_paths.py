#!/usr/bin/env python
"""Sample A* episode sets: python scripts/make_paths.py --world worlds/quick-7 --out worlds/quick-7/paths

Same as ``cadence paths``; see ``--help``.
"""

import sys

from cadence_bullet.cli import main

if __name__ == "__main__":
    sys.exit(main(["paths", *sys.argv[1:]]))
