#!/usr/bin/env python
"""``gp-overtake calibrate``: see :mod:`experiments.calibration` (``python scripts/calibration_study.py --help``)."""

import sys

from experiments.calibration import main

if __name__ == "__main__":
    sys.exit(main())
