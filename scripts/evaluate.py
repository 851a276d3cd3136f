#!/usr/bin/env python
"""Evaluate a trained policy: python scripts/evaluate.py --run runs/quick-7/adaptive-I --split test

Same as ``cadence evaluate``; writes RUN/eval_SPLIT.json (per-path records and a summary).
"""

import sys

from cadence_bullet.cli import main

if __name__ == "__main__":
    sys.exit(main(["evaluate", *sys.argv[1:]]))
