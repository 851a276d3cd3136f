#!/usr/bin/env python
"""Collect RGB-D pairs: python scripts/collect_rgbd.py --world worlds/quick-7 --n 20000 --out datasets/quick-7

Same as ``cadence collect``; see ``--help``. Kill it at any point and rerun to resume.
"""

import sys

from cadence_bullet.cli import main

if __name__ == "__main__":
    sys.exit(main(["collect", *sys.argv[1:]]))
