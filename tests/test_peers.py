"""The outside reference of compare-tuners (pipeline.peers): Optuna's CmaEsSampler through the
shared ask/tell loop: budget, bounds, determinism across n_jobs, resume, and the errors."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import peers
from pipeline.compare_tuners import compare_tuners
from pipeline.config import experiment_from_dict
from pipeline.errors import UserError
from pipeline.parallel import BatchEvaluator
from pipeline.study.algorithms.driver import budget
from pipeline.study.objective import ExperimentFitness, fitness_scenarios
from twmr_core import pack_scenarios

SMALL = {"ga": {"population": 30, "generations": 2}, "controllers": ["afsmc"],
         "scenarios": [{"trajectory": "line", "q0": [2.0, 1.0, 1.5707963267948966], "T": 0.3}]}


def test_an_unknown_peer_names_the_allowed_ones():
    with pytest.raises(UserError, match="unknown peer 'nope'; choose one of optuna_cmaes"):
        peers.runner("nope")


@pytest.fixture(scope="module")
def small():
    pytest.importorskip("optuna")
    exp = experiment_from_dict(SMALL, "small.toml")
    return exp, pack_scenarios(fitness_scenarios(exp), exp.nominal)


def _run(exp, packed, seed=3, n_jobs=1, **kw):
    with BatchEvaluator("afsmc", packed, exp.nominal, exp.options, n_jobs=n_jobs) as ev:
        return peers.runner("optuna_cmaes")(exp, "afsmc", seed, ExperimentFitness(exp, ev),
                                            **kw)


def test_optuna_spends_the_budget_within_bounds_in_generations(small):
    exp, packed = small
    res = _run(exp, packed)
    _, genes, fit, _ = res.evaluations()
    b = exp.bounds_array("afsmc")
    assert res.finished and len(fit) == budget(exp) == 60
    assert (genes >= b[:, 0]).all() and (genes <= b[:, 1]).all()
    # one random trial, then CMA-ES generations of 4 + floor(3 ln 11) = 11
    assert [len(f) for f in res.eval_fitness] == [1, 11, 11, 11, 11, 11, 4]
    assert res.best_fitness == fit.min()


def test_optuna_is_identical_for_any_n_jobs_and_resumes_bit_for_bit(small, tmp_path):
    exp, packed = small
    a = _run(exp, packed)
    b = _run(exp, packed, n_jobs=2)
    np.testing.assert_array_equal(a.evaluations()[1], b.evaluations()[1])
    np.testing.assert_array_equal(a.evaluations()[2], b.evaluations()[2])
    assert not np.array_equal(a.evaluations()[1], _run(exp, packed, seed=4).evaluations()[1])
    ck = tmp_path / "optuna.pkl"
    part = _run(exp, packed, checkpoint=ck, stop_after=2)
    assert not part.finished and part.n_evaluations == 23
    resumed = _run(exp, packed, checkpoint=ck, resume=True)
    np.testing.assert_array_equal(resumed.evaluations()[1], a.evaluations()[1])
    np.testing.assert_array_equal(resumed.evaluations()[2], a.evaluations()[2])


def test_optuna_generations_count_only_the_free_genes(small):
    exp, packed = small
    fixed = exp.with_overrides(bounds={"afsmc": {"kp1": [50.0, 50.0], "kp2": [50.0, 50.0]}})
    res = _run(fixed, packed)
    # 9 free genes: 4 + floor(3 ln 9) = 10 per generation; the fixed genes stay at 50
    assert [len(f) for f in res.eval_fitness][:3] == [1, 10, 10]
    genes = res.evaluations()[1]
    assert (genes[:, [5, 8]] == 50.0).all()


def test_compare_tuners_adds_the_installed_peer_by_default(small, tmp_path):
    exp, _ = small
    table = compare_tuners(exp.with_overrides(ga={**exp.to_dict()["ga"], "generations": 1}),
                           tmp_path, n_jobs=1)
    assert "optuna_cmaes" in set(table.algorithm)
    assert table[table.algorithm == "optuna_cmaes"].n_evals.max() == 30
