#!/usr/bin/env python
"""``gp-overtake difficulty``: see :mod:`experiments.difficulty` (``python scripts/difficulty_sweep.py --help``)."""

import sys

from experiments.difficulty import main

if __name__ == "__main__":
    sys.exit(main())
