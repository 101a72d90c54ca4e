"""``python -m pipeline.cli``: the same as ``twmr``."""

import sys

from . import main

sys.exit(main())
