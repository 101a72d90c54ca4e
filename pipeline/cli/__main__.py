"""``python -m pipeline.cli``: the same as ``twmr``."""

from . import program

program()
