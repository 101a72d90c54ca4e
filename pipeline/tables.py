"""The schema of every table the pipeline writes: the column lists, in order, and the run id.
Every column's unit, dtype and one-line description are in the one registry,
:mod:`pipeline.columns` (:data:`COLUMNS`, re-exported here).

One place for the layout of ``runs``, ``generations``, ``evaluations``, ``metrics`` and
``trajectories`` (written by :mod:`pipeline.tune`), ``robustness`` (written by
:mod:`pipeline.robustness`) and the time series of ``twmr simulate``, so that a writer and every
reader agree on it. :func:`pipeline.storage.write_table` stores each column's entry of
:data:`COLUMNS` as that column's Arrow field metadata (keys ``unit`` and ``description``);
:func:`pipeline.storage.describe` reads it back from a file. This module is the schema only:
it reads and writes no file.
"""

from __future__ import annotations

import numpy as np

from twmr_core import PUBLIC_COLUMNS
from twmr_core.metrics import METRIC_NAMES
from twmr_core.scenario import angle_label as angle_label  # one definition, re-exported
from twmr_core.scenario import scenario_label as scenario_label

from .columns import COLUMNS as COLUMNS  # the one registry, re-exported
from .columns import OBJECTIVE_PREFIX as OBJECTIVE_PREFIX
from .columns import Column as Column
from .columns import column_metadata as column_metadata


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

# The commanded wheel torques, logged next to the applied ones (they differ under saturation).
COMMANDED_TORQUES = ("tau_r_cmd", "tau_l_cmd")

RUNS_COLUMNS = (("run_id", "experiment", "controller", "seed", "config_hash", "algorithm")
                + GA_COLUMNS + ("best_fitness",) + ALL_GENES
                + ("n_evaluations", "generations_done", "wall_s", "finished",
                   "chosen_violation", "chosen_diverged", "chosen"))
GENERATIONS_COLUMNS = ("run_id", "controller") + LOG_FIELDS + ("hypervolume",)
EVALUATIONS_COLUMNS = ("run_id", "gen") + ALL_GENES + ("fitness", "diverged", "violation")
METRICS_COLUMNS = ("run_id", "controller", "seed", "scenario", "scenario_label", "trajectory",
                   "q0_x", "q0_y", "q0_theta", "T", "dt") + METRIC_NAMES
TRAJECTORY_LOG_COLUMNS = PUBLIC_COLUMNS + COMMANDED_TORQUES
TRAJECTORY_COLUMNS = ("run_id", "controller", "scenario", "scenario_label") + TRAJECTORY_LOG_COLUMNS

# The tables of a tune, in the order they are written, and their columns.
TUNE_TABLES = {"runs": RUNS_COLUMNS, "generations": GENERATIONS_COLUMNS,
               "evaluations": EVALUATIONS_COLUMNS, "metrics": METRICS_COLUMNS,
               "trajectories": TRAJECTORY_COLUMNS}
TABLES = tuple(TUNE_TABLES)

# pareto.parquet (NSGA-II runs): the final population with its rank, objectives (obj_<metric>),
# violation and crowding; validation.parquet (experiments with [[validation]]): the metrics of
# each run's chosen gains on the held-out scenarios.
PARETO_FIXED = ("run_id", "controller", "rank")
PARETO_TAIL = ("violation", "feasible", "crowding")
VALIDATION_COLUMNS = METRICS_COLUMNS + ("success",)
# final_pick.parquet (experiments with [final_pick]): each run's candidates re-scored on the
# final pick's fresh plants, and which one the run chose (pipeline.study.final_pick).
FINAL_PICK_COLUMNS = (("run_id", "controller", "seed", "candidate", "evaluation", "fitness",
                      "violation", "pick_success", "pick_objective", "pick_violation",
                      "chosen")
                     + ALL_GENES)


def pareto_columns(objectives) -> tuple:
    """The columns of pareto.parquet for the objective metrics ``objectives``."""
    return (PARETO_FIXED + tuple(OBJECTIVE_PREFIX + m for m in objectives) + PARETO_TAIL
            + ALL_GENES)


def experiment_tables(nsga2: bool, objectives, validation: bool,
                      final_pick: bool = False) -> dict:
    """{table: columns} of a tune: :data:`TUNE_TABLES`, plus pareto (an NSGA-II run),
    validation (held-out scenarios) and final_pick (the final pick on fresh plants), each only
    when the experiment has it."""
    out = dict(TUNE_TABLES)
    if nsga2:
        out["pareto"] = pareto_columns(objectives)
    if validation:
        out["validation"] = VALIDATION_COLUMNS
    if final_pick:
        out["final_pick"] = FINAL_PICK_COLUMNS
    return out

# robustness.parquet: the draw's plant (m [kg], I [kg m^2], d [m], r [m], L [m], disturbance
# scale [-]) and the metrics of one run on one scenario of one draw under one condition.
DRAW_FIELDS = ("m", "I", "d", "r", "L", "disturbance_scale")
ROBUSTNESS_COLUMNS = (("controller", "run_id", "seed", "is_best", "run_fitness", "saturation",
                       "disturbed", "noisy", "draw", "scenario_index", "scenario",
                       "scenario_label")
                      + DRAW_FIELDS + METRIC_NAMES + ("success",))


def with_dtypes(df):
    """``df`` with every registered column cast to its registry dtype (``df`` itself when
    every one has it already: no copy of a large table for nothing).

    Raises
    ------
    ValueError — a cast would change a value (a count that is not a whole number, a flag
        that is neither 0 nor 1)
    """
    casts = {c: COLUMNS[c].dtype for c in df.columns
             if c in COLUMNS and COLUMNS[c].dtype in ("int64", "bool")
             and str(df[c].dtype) != COLUMNS[c].dtype}
    if not casts:
        return df
    out = df.astype(casts)
    for c in casts:
        if not np.array_equal(out[c].to_numpy(float), df[c].to_numpy(float)):
            raise ValueError(f"column {c!r} does not hold {casts[c]} values")
    return out

