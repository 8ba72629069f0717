#!/usr/bin/env python
"""``gp-overtake paper``: see :mod:`experiments.paper` (``python scripts/reproduce_paper.py --help``)."""

import sys

from experiments.paper import main

if __name__ == "__main__":
    sys.exit(main())
