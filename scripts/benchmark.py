#!/usr/bin/env python
"""``gp-overtake bench``: see :mod:`experiments.benchmark.cli` (``python scripts/benchmark.py --help``)."""

import sys

from experiments.benchmark.cli import main

if __name__ == "__main__":
    sys.exit(main())
