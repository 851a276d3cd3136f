#!/usr/bin/env python
"""Train a policy with double DQN and the curriculum:

    python scripts/train_dqn.py --preset quick --world worlds/quick-7 --mode adaptive \\
        --rhos 1,0.5,0.25,0.125,0 --seed 0 --out runs/quick-7/adaptive-I

Same as ``cadence train``; see ``--help``. Kill it and rerun to resume from the last checkpoint.
"""

import sys

from cadence_bullet.cli import main

if __name__ == "__main__":
    sys.exit(main(["train", *sys.argv[1:]]))
