#!/usr/bin/env python
"""``gp-overtake train``: see :mod:`experiments.train_cli` (``python scripts/train_rl.py --help``)."""

import sys

from experiments.train_cli import main

if __name__ == "__main__":
    sys.exit(main())
