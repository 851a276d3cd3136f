#!/usr/bin/env python
"""The paper's navigation figures (learning curves, success against energy, success per level,
where and why the adaptive policy slims the network) and a table, from finished runs:

    python scripts/nav_report.py --runs runs/quick-7/ground-truth-s0 \\
        runs/quick-7/static-1-s0 runs/quick-7/adaptive-I-s0 --out runs/quick-7/report

Same as ``cadence report``; see ``--help``.
"""

import sys

from cadence_bullet.cli import main

if __name__ == "__main__":
    sys.exit(main(["report", *sys.argv[1:]]))
