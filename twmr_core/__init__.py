"""twmr_core: a Numba closed-loop simulator of a differential-drive mobile robot under SMC,
AFSMC or Kanayama kinematic control with an NPID + computed-torque velocity loop.

The simulator is pure computation: it never writes files (I/O lives in ``pipeline``).
"""

from .metrics import METRIC_NAMES
from .params import (
    DEFAULT_GAINS,
    GENE_NAMES,
    THESIS_GAINS,
    ControllerOptions,
    RobotParams,
)
from .references import Path, circle, eight, line
from .simulation import (
    LOG_COLUMNS,
    PUBLIC_COLUMNS,
    THESIS_SCENARIOS,
    Scenario,
    SimResult,
    evaluate_batch,
    pack_scenarios,
    simulate,
)

__version__ = "0.1.0"

__all__ = [
    "METRIC_NAMES", "DEFAULT_GAINS", "GENE_NAMES", "THESIS_GAINS", "ControllerOptions",
    "RobotParams", "Path", "circle", "eight", "line", "LOG_COLUMNS", "PUBLIC_COLUMNS",
    "THESIS_SCENARIOS", "Scenario", "SimResult", "evaluate_batch", "pack_scenarios", "simulate",
]
