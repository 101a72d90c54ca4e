"""twmr_core: a Numba closed-loop simulator of a differential-drive mobile robot under SMC,
AFSMC or Kanayama kinematic control with an NPID + computed-torque velocity loop.

The simulator is pure computation: it never writes files (I/O lives in ``pipeline``).
Data path: :class:`Scenario` -> :func:`pack_scenarios` -> a kernel (:mod:`twmr_core.kernels`)
through :func:`evaluate_batch` or :func:`simulate` -> metrics or a :class:`SimResult`.
"""

from .batch import (
    PackedScenarios,
    evaluate_batch,
    pack_scenarios,
    simulate,
    split_over_threads,
)
from .disturbances import DisturbanceSpec, make_disturbance
from .metrics import METRIC_NAMES, N_METRICS
from .params import (
    DEFAULT_GAINS,
    GENE_NAMES,
    THESIS_GAINS,
    ControllerOptions,
    RobotParams,
)
from .references import Path, circle, eight, line
from .results import COLUMN_UNITS, LOG_COLUMNS, N_LOG, PUBLIC_COLUMNS, SimResult
from .scenario import THESIS_SCENARIOS, Scenario

__version__ = "0.1.0"

__all__ = [
    "METRIC_NAMES", "N_METRICS", "DEFAULT_GAINS", "GENE_NAMES", "THESIS_GAINS",
    "ControllerOptions", "RobotParams", "Path", "circle", "eight", "line", "COLUMN_UNITS",
    "LOG_COLUMNS", "N_LOG", "PUBLIC_COLUMNS", "THESIS_SCENARIOS", "Scenario", "SimResult",
    "PackedScenarios", "evaluate_batch", "pack_scenarios", "simulate", "split_over_threads",
    "DisturbanceSpec", "make_disturbance",
]
