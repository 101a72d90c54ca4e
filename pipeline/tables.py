"""The schema of every table the pipeline writes: the column lists, in order, and the run id.

One place for the layout of ``runs``, ``generations``, ``evaluations``, ``metrics`` and
``trajectories`` (written by :mod:`pipeline.tune`) and ``robustness`` (written by
:mod:`pipeline.robustness`), so that a writer and every reader agree on it.
"""

from __future__ import annotations

from twmr_core.metrics import METRIC_NAMES
from twmr_core.simulation import PUBLIC_COLUMNS


def run_id(controller: str, seed: int) -> str:
    """The id of the run of ``controller`` with ``seed``, e.g. 'afsmc-s3' (every table's key)."""
    return f"{controller}-s{seed}"


# Every gene column any controller can have, in one fixed order, so that the tables have the same
# schema whatever the experiment's controllers (a gene a controller lacks is NaN).
ALL_GENES = ("lambda1", "lambda2", "lambda3", "k1", "k2", "q1", "q2", "kx", "ky", "ktheta",
             "kp1", "ki1", "kd1", "kp2", "ki2", "kd2")

# The GA operator settings of the experiment, one column each in ``runs``.
GA_COLUMNS = ("population", "generations", "selection", "tournsize", "crossover", "cx_prob",
              "cx_eta", "cx_alpha", "mutation", "mut_prob", "mut_indpb", "mut_eta", "mut_sigma",
              "elite")

# One record per generation of a run; n_penalized counts the individuals of the population for
# which some fitness scenario diverged (the kernels' flag).
LOG_FIELDS = ("gen", "nevals", "min", "median", "mean", "std", "max", "best", "n_penalized")

RUNS_COLUMNS = (("run_id", "experiment", "controller", "seed", "config_hash", "algorithm")
                + GA_COLUMNS + ("best_fitness",) + ALL_GENES
                + ("n_evaluations", "generations_done", "wall_s", "finished"))
GENERATIONS_COLUMNS = ("run_id",) + LOG_FIELDS
EVALUATIONS_COLUMNS = ("run_id", "gen") + ALL_GENES + ("fitness", "diverged")
METRICS_COLUMNS = ("run_id", "controller", "seed", "scenario", "trajectory", "q0_x", "q0_y",
                   "q0_theta", "T", "dt") + METRIC_NAMES
TRAJECTORY_COLUMNS = ("run_id", "controller", "scenario") + PUBLIC_COLUMNS

# The tables of a tune, in the order they are written, and their columns.
TUNE_TABLES = {"runs": RUNS_COLUMNS, "generations": GENERATIONS_COLUMNS,
               "evaluations": EVALUATIONS_COLUMNS, "metrics": METRICS_COLUMNS,
               "trajectories": TRAJECTORY_COLUMNS}
TABLES = tuple(TUNE_TABLES)

# robustness.parquet: the draw's plant (m [kg], I [kg m^2], d [m], r [m], L [m], disturbance
# scale [-]) and the metrics of one run on one scenario of one draw under one condition.
DRAW_FIELDS = ("m", "I", "d", "r", "L", "disturbance_scale")
ROBUSTNESS_COLUMNS = (("controller", "run_id", "seed", "is_best", "run_fitness", "saturation",
                       "disturbed", "draw", "scenario_index", "scenario") + DRAW_FIELDS
                      + METRIC_NAMES + ("success",))
