#!/usr/bin/env python
"""Train the slimmable depth network:

    python scripts/train_mde.py --dataset datasets/quick-7 --alpha 64 --rhos 1,0.5,0.25,0.125 \
        --out models/quick-7/mde-slim-I

Same as ``cadence mde train``; see ``--help``. Kill it and rerun to resume after the last epoch.
"""

import sys

from cadence_bullet.cli import main

if __name__ == "__main__":
    sys.exit(main(["mde", "train", *sys.argv[1:]]))
