"""The problem the algorithms minimise: scenario sets, aggregation, the diverged flag and the
constraint violation (pipeline.study.objective)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.config import experiment_from_dict
from pipeline.study.objective import (
    ExperimentFitness,
    aggregate,
    evaluate,
    fitness_scenarios,
)
from twmr_core.metrics import M_DIVERGED, M_ITAE, METRIC_NAMES, N_METRICS


def _metrics(itae, diverged=None):
    itae = np.asarray(itae, dtype=float)
    m = np.zeros(itae.shape + (N_METRICS,))
    m[..., M_ITAE] = itae
    if diverged is not None:
        m[..., M_DIVERGED] = diverged
    return m


def test_aggregate_weighted_sum_and_penalty():
    exp = experiment_from_dict({"fitness": {"weights": [1.0, 2.0, 0.0, 0.5]}})
    m = _metrics([[1.0, 2.0, 3.0, 4.0], [1.0, 1.0, 1.0, 1.0]],
                 diverged=[[0, 0, 0, 0], [0, 1, 0, 0]])
    f = aggregate(exp, m)
    assert f[0] == pytest.approx(1 + 4 + 0 + 2)
    assert f[1] == pytest.approx(1 + 2 * exp.options.penalty + 0.5)
    with pytest.raises(ValueError, match="metrics must have shape"):
        aggregate(exp, np.zeros((2, 3, N_METRICS)))


def test_aggregate_other_metric_counts_divergence_as_penalty():
    exp = experiment_from_dict({"fitness": {"metric": "rms_e_pos"}})
    m = np.zeros((1, 4, N_METRICS))
    m[0, :, METRIC_NAMES.index("rms_e_pos")] = 0.1
    m[0, 3, M_DIVERGED] = 1
    assert aggregate(exp, m)[0] == pytest.approx(0.3 + exp.options.penalty)


@pytest.mark.parametrize("mode", ["mean", "worst"])
def test_aggregate_robust_over_draws(mode):
    exp = experiment_from_dict({"fitness": {"robust": mode, "draws": 3},
                                "scenarios": [{"trajectory": "line"},
                                              {"trajectory": "eight"}]})
    itae = np.array([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]])  # draw-major: (3 draws) x (2 scenarios)
    per_draw = np.array([3.0, 7.0, 11.0])
    want = per_draw.mean() if mode == "mean" else per_draw.max()
    assert aggregate(exp, _metrics(itae))[0] == pytest.approx(want)


def test_evaluation_flags_divergence_even_where_the_fitness_is_small():
    # robust mean over 3 draws with a tiny weight: one diverged draw lifts the fitness far less
    # than the penalty, and the flag still says so
    exp = experiment_from_dict({"fitness": {"robust": "mean", "draws": 3, "weights": [1e-9]},
                                "scenarios": [{"trajectory": "line"}]})
    m = _metrics([[0.1, 0.1, 0.1], [0.1, 0.2, 0.1]], diverged=[[0, 0, 0], [0, 1, 0]])
    ev = evaluate(exp, m)
    assert ev.objectives.shape == (2, 1)
    np.testing.assert_array_equal(ev.fitness, aggregate(exp, m))
    assert ev.fitness[1] < exp.options.penalty
    assert ev.diverged.tolist() == [False, True]
    assert ev.violation.tolist() == [0.0, 0.0]  # no constraints declared: all feasible


def test_experiment_fitness_is_the_evaluation_of_its_evaluator():
    exp = experiment_from_dict({})
    m = _metrics([[1.0, 2.0, 3.0, 4.0], [5.0, 5.0, 5.0, 5.0]], diverged=[[0] * 4, [0, 0, 1, 0]])
    seen = []

    def evaluator(genes):
        seen.append(np.asarray(genes).shape)
        return m

    fit, div, viol = ExperimentFitness(exp, evaluator)(np.zeros((2, 11)))
    assert seen == [(2, 11)]
    np.testing.assert_array_equal(fit, aggregate(exp, m))
    assert div.tolist() == [False, True]
    assert viol.tolist() == [0.0, 0.0]  # no constraints: feasible, diverged or not


def test_fitness_scenarios_fixed_and_shaped():
    d = {"scenarios": [{"trajectory": "line", "T": 0.2}, {"trajectory": "eight", "T": 0.2}],
         "fitness": {"robust": "mean", "draws": 3, "draw_seed": 4},
         "noise": {"std": [0.001, 0.0, 0.0, 0.0, 0.0]},
         "disturbance": {"kind": "random", "std": [1.0, 0.5]}}
    exp = experiment_from_dict(d)
    a, b = fitness_scenarios(exp), fitness_scenarios(exp)
    assert len(a) == 6
    for x, y in zip(a, b, strict=True):
        assert x.plant == y.plant
        np.testing.assert_array_equal(x.noise, y.noise)
        np.testing.assert_array_equal(x.disturbance, y.disturbance)
    nominal = fitness_scenarios(experiment_from_dict({**d, "fitness": {"robust": "none"}}))
    assert len(nominal) == 2 and nominal[0].noise is not None
    assert all(s.plant == exp.plant for s in nominal)
