#!/usr/bin/env python
"""``gp-overtake render``: see :mod:`experiments.render` (``python scripts/render_frame.py --help``)."""

import sys

from experiments.render import main

if __name__ == "__main__":
    sys.exit(main())
