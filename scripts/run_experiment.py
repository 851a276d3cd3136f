#!/usr/bin/env python
"""The paper's whole study for a preset: worlds, data, the depth networks (slimmable I and II,
static networks of each size), every policy and seed as a Ray Tune trial, and the report:

    python scripts/run_experiment.py --preset quick --seeds 0,1,2

Rerun the same command after a kill: finished stages and trials are skipped, the rest resume.
Same as ``cadence experiment``; see ``--help``.
"""

import sys

from cadence_bullet.cli import main

if __name__ == "__main__":
    sys.exit(main(["experiment", *sys.argv[1:]]))
