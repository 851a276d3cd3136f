#!/usr/bin/env python
"""Build the observation cache: python scripts/build_cache.py --world worlds/quick-7 --out caches/quick-7

Same as ``cadence cache``; see ``--help``. Kill it at any point and rerun to resume.
"""

import sys

from cadence_bullet.cli import main

if __name__ == "__main__":
    sys.exit(main(["cache", *sys.argv[1:]]))
