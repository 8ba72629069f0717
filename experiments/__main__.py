"""``python -m experiments``: the ``gp-overtake`` command (:mod:`experiments.cli`)."""

import sys

from experiments.cli import main

sys.exit(main())
