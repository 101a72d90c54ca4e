"""The report's best-so-far curve (report section 6, ga_convergence.png): the running minimum of
the population's lowest fitness without constraints, the run's best by Deb's rules with them."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd

from pipeline.report.sections.tuning import convergence_frame

# one run, three generations: the lowest fitness of generation 1 (4.2) is infeasible, so the
# best by Deb's rules is the feasible 5.5 found in generation 2 (the stored `best` column)
GENERATIONS = pd.DataFrame({"run_id": ["afsmc-s1"] * 3, "gen": [0, 1, 2],
                            "min": [5.8, 4.2, 4.2], "best": [7.4, 7.4, 5.5]})
RUNS = pd.DataFrame({"run_id": ["afsmc-s1"], "label": ["afsmc"], "seed": [1], "_exp": ["x"],
                     "controller": ["afsmc"]})


def _experiment(constraints):
    return SimpleNamespace(
        name="x", generations=GENERATIONS,
        diverged=lambda ids, best: np.zeros(len(best), dtype=bool),
        setup=SimpleNamespace(config=SimpleNamespace(
            fitness=SimpleNamespace(constraints=constraints))))


def test_without_constraints_the_curve_is_the_running_minimum():
    g = convergence_frame([_experiment(())], RUNS)
    assert g["best"].tolist() == [5.8, 4.2, 4.2]


def test_with_constraints_the_curve_is_debs_best_and_ends_at_the_runs_best():
    g = convergence_frame([_experiment(("final_e_pos <= 0.05",))], RUNS)
    assert g["best"].tolist() == [7.4, 7.4, 5.5]
