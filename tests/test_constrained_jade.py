"""JADE under constraints: Deb's rules in its selection and p-best order, its surrogate on a
Deb-ordered merit, the config and the run loop (determinism, resume, the hall of fame), and
compare-tuners on a constrained experiment (feasibility columns, the reach table, the
constrained peer, the refusal of an algorithm that ignores constraints)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline import peers
from pipeline.compare_tuners import (
    compare_tuners,
    default_algorithms,
    reach_table,
    summary,
    summary_table,
)
from pipeline.config import experiment_from_dict
from pipeline.errors import UserError
from pipeline.parallel import BatchEvaluator
from pipeline.study.algorithms import jade
from pipeline.study.algorithms.jade import JADE, deb_merit, deb_order, no_worse
from pipeline.study.algorithms.settings import JADESettings
from pipeline.study.objective import ExperimentFitness, fitness_scenarios
from twmr_core import pack_scenarios

LINE = {"trajectory": "line", "q0": [2.0, 1.0, 1.5707963267948966], "T": 0.5}
# final e_pos <= 1.2 m after 0.5 s from 2.2 m away: some gains meet it, many do not
TINY = {"name": "cjade", "controllers": ["afsmc"], "seeds": [1, 2], "scenarios": [LINE],
        "ga": {"population": 6, "generations": 4, "algorithm": "jade"},
        "jade": {"popsize": 6, "screen": 4, "screen_start": 12, "fit_points": 12},
        "fitness": {"metric": "rms_e_pos", "constraints": ["final_e_pos <= 1.2"]}}


# -- the rules -----------------------------------------------------------------------------------


def test_deb_order_puts_feasible_by_fitness_then_infeasible_by_violation():
    f = np.array([5.0, 1.0, 0.5, 3.0, 2.0])
    v = np.array([0.0, 2.0, 0.5, 0.0, 0.5])
    assert deb_order(f, v).tolist() == [3, 0, 2, 4, 1]
    a = no_worse(np.array([9.0, 1.0, 1.0, 2.0]), np.array([0.0, 1.0, 0.3, 0.0]),
                 np.array([1.0, 9.0, 0.1, 2.0]), np.array([1.0, 0.0, 0.3, 0.0]))
    assert a.tolist() == [True, False, True, True]
    strict = no_worse(np.array([2.0, 1.0]), np.array([0.0, 0.3]),
                      np.array([2.0, 1.0]), np.array([0.0, 0.3]), strict=True)
    assert not strict.any()
    merit = deb_merit(f, v)
    assert np.argsort(merit, kind="stable").tolist() == deb_order(f, v).tolist()


def test_the_core_replaces_a_parent_by_deb_rules_not_by_fitness():
    core = JADE(3, 1, JADESettings(popsize=4, screen=1))
    core.ask(4)
    core.tell(np.array([1.0, 1.0, 1.0, 1.0]), np.array([0.0, 0.0, 2.0, 2.0]))
    trials = core.ask(4)
    # a better fitness but infeasible loses to a feasible parent; between feasible ones the
    # fitness decides; a feasible trial beats an infeasible parent whatever its fitness; among
    # infeasible ones the violation decides
    core.tell(np.array([0.1, 5.0, 9.0, 0.1]), np.array([1.0, 0.0, 0.0, 3.0]))
    st = core.state
    assert st["v"].tolist() == [0.0, 0.0, 0.0, 2.0]
    assert st["f"].tolist() == [1.0, 1.0, 9.0, 1.0]
    np.testing.assert_array_equal(st["x"][2], trials[2])
    assert not np.isin(trials[[0, 1, 3]], st["x"]).all(axis=1).any()
    assert len(st["archive"]) == 1  # only the replaced parent


def test_without_violations_the_core_is_the_unconstrained_one():
    a, b = JADE(4, 7), JADE(4, 7)
    for _ in range(8):
        ua, ub = a.ask(30), b.ask(30)
        np.testing.assert_array_equal(ua, ub)
        f = ((ua - 0.3) ** 2).sum(axis=1) + 1e-3
        a.tell(f)
        b.tell(f, np.zeros(len(f)))
    np.testing.assert_array_equal(a.state["x"], b.state["x"])


def test_the_core_finds_a_feasible_point_near_the_constrained_optimum():
    core = JADE(4, 3, JADESettings(popsize=12))
    for _ in range(40):
        u = core.ask(12)
        core.tell(((u - 0.2) ** 2).sum(axis=1), np.maximum(0.0, 2.0 - u.sum(axis=1)))
    best = int(deb_order(core.state["f"], core.state["v"])[0])
    assert core.state["v"][best] == 0.0
    # the optimum of |u - 0.2|^2 on sum(u) >= 2 is u = 0.5 (value 0.36)
    assert core.state["f"][best] < 0.45


def test_the_epsilon_schedule_starts_at_the_initial_violations_and_ends_at_deb_rules():
    s = JADESettings(popsize=5, screen=1, constraint_rule="epsilon", eps_theta=0.4,
                     eps_generations=2, eps_cp=1.0)
    core = JADE(3, 1, s)
    core.ask(5)
    core.tell(np.ones(5), np.array([0.0, 4.0, 2.0, 8.0, 6.0]))
    assert core.state["eps0"] == 4.0 and core.state["eps"] == 4.0  # the 3rd of 5 by violation
    core.ask(5)
    # within eps(0) = 4 the fitness decides: a violation of 3 beats a feasible parent of worse
    # fitness, and a parent of violation 2 beats a feasible trial of worse fitness; above the
    # level the violation decides (5 loses to 4, 0 beats 8 and 6)
    core.tell(np.array([0.5, 0.5, 9.0, 9.0, 9.0]), np.array([3.0, 5.0, 0.0, 0.0, 0.0]))
    assert core.state["v"].tolist() == [3.0, 4.0, 2.0, 0.0, 0.0]
    assert core.state["eps"] == 2.0  # 4 (1 - 1/2)
    core.ask(5)
    core.tell(np.full(5, 9.0), np.array([0.0, 0.0, 1.0, 3.0, 3.0]))
    assert core.state["v"].tolist() == [0.0, 0.0, 2.0, 0.0, 0.0]
    assert core.state["eps"] == 0.0  # T_c reached: Deb's rules from now on
    core.ask(5)
    core.tell(np.zeros(5), np.array([0.5, 0.5, 1.0, 0.5, 0.5]))
    assert core.state["v"].tolist() == [0.0, 0.0, 1.0, 0.0, 0.0]


def test_the_epsilon_rule_without_violations_is_the_unconstrained_core():
    a, b = JADE(4, 7), JADE(4, 7, JADESettings(constraint_rule="epsilon"))
    for _ in range(6):
        ua, ub = a.ask(30), b.ask(30)
        np.testing.assert_array_equal(ua, ub)
        f = ((ua - 0.3) ** 2).sum(axis=1) + 1e-3
        a.tell(f)
        b.tell(f)
    assert "eps" not in b.state


# -- the run -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small():
    exp = experiment_from_dict(TINY, "cjade.toml")
    return exp, pack_scenarios(fitness_scenarios(exp), exp.nominal)


def _run(exp, packed, seed=1, n_jobs=1, backend="threading", **kw):
    with BatchEvaluator("afsmc", packed, exp.nominal, exp.options, n_jobs=n_jobs,
                        backend=backend) as ev:
        return jade.run(exp, "afsmc", seed, ExperimentFitness(exp, ev), **kw)


def _same(a, b):
    for x, y in zip(a.evaluations(), b.evaluations(), strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.violations(), b.violations())


def test_constrained_jade_runs_with_deb_rules_in_its_hall_of_fame(small):
    exp, packed = small
    res = _run(exp, packed)
    viol, fit = res.violations(), res.evaluations()[2]
    assert res.finished and res.n_evaluations == 24
    assert (viol > 0).any() and (viol == 0).any()  # the constraint bites on this problem
    assert res.chosen_violation == 0.0
    assert res.chosen_fitness == fit[viol == 0].min()


def test_constrained_jade_is_identical_for_any_n_jobs_and_resumes_bit_for_bit(small, tmp_path):
    exp, packed = small
    a = _run(exp, packed)
    _same(a, _run(exp, packed, n_jobs=2))
    ck = tmp_path / "jade.pkl"
    part = _run(exp, packed, checkpoint=ck, stop_after=2)
    assert not part.finished
    _same(_run(exp, packed, checkpoint=ck, resume=True, n_jobs=2), a)


def test_the_epsilon_rule_resumes_bit_for_bit(small, tmp_path):
    exp, packed = small
    # eps(0) the largest initial violation, 0 from the third generation on
    eps = exp.with_overrides(jade={**TINY["jade"], "constraint_rule": "epsilon",
                                   "eps_theta": 1.0, "eps_generations": 2})
    a = _run(eps, packed)
    assert a.algo_state["eps0"] > 0 and a.algo_state["eps"] == 0.0
    ck = tmp_path / "eps.pkl"
    assert not _run(eps, packed, checkpoint=ck, stop_after=1).finished
    _same(_run(eps, packed, checkpoint=ck, resume=True, n_jobs=2), a)


# -- compare-tuners ----------------------------------------------------------------------------


def test_compare_tuners_on_constraints_reports_the_feasible_runs(small, tmp_path):
    exp, _ = small
    names = default_algorithms(exp)
    assert names[0] == "jade" and "cmaes" not in names and "optuna_cmaes" not in names
    algos = ["nsga2", "jade"] + (["optuna_tpe"] if peers.available() else [])
    table = compare_tuners(exp, tmp_path, algorithms=algos, n_jobs=1)
    runs = table.groupby(["algorithm", "seed"])
    assert runs["feasible"].apply(lambda f: (np.diff(f.to_numpy(int)) >= 0).all()).all()
    feasible = table[table["feasible"]]
    assert (feasible["best_feasible"] >= feasible["best"]).all()
    assert table.loc[~table["feasible"], "best_feasible"].isna().all()
    # the GA evaluates its initial population and up to one population per generation
    assert set(table.loc[table.algorithm == "nsga2", "budget"]) == {30}
    st = summary_table(table, "nsga2")
    full = st[st["evals"] == 30].set_index("algorithm")
    for algo in algos:
        last = table[table.algorithm == algo].groupby("seed")["best_feasible"].min()
        assert full.loc[algo, "feasible"] == last.notna().mean()
        assert full.loc[algo, "median"] == pytest.approx(last.dropna().median())
    reach = reach_table(table, reference="nsga2").set_index("algorithm")
    assert reach.loc["nsga2", "evals/nsga2"] == 1.0
    never = reach_table(table, target=-1.0, reference="nsga2")
    assert np.isinf(never["evals"]).all() and (never["reached"] == 0).all()
    assert "evaluations to reach a feasible" in summary(table, "nsga2")


def test_compare_tuners_refuses_an_algorithm_that_ignores_the_constraints(small, tmp_path):
    exp, _ = small
    with pytest.raises(UserError, match="--algorithms cmaes: it ignores fitness.constraints"):
        compare_tuners(exp, tmp_path / "x", algorithms=["jade", "cmaes"], n_jobs=1)
    assert not (tmp_path / "x").exists()


def test_an_old_tuners_table_reads_as_all_feasible():
    old = pd.DataFrame({"algorithm": "ga", "controller": "afsmc", "seed": [1, 1, 2, 2],
                        "budget": 2, "n_evals": [1, 2, 1, 2], "best": [3.0, 2.0, 5.0, 4.0],
                        "wall_s": 1.0})
    st = summary_table(old)
    assert st["feasible"].eq(1.0).all() and st["median"].iloc[-1] == 3.0


def test_the_constrained_peer_replays_its_checkpoint(small):
    pytest.importorskip("optuna")
    exp, packed = small
    with BatchEvaluator("afsmc", packed, exp.nominal, exp.options, n_jobs=1) as ev:
        fitness = ExperimentFitness(exp, ev)
        run = peers.runner("optuna_tpe")
        a = run(exp, "afsmc", 1, fitness)
        part = run(exp, "afsmc", 1, fitness, stop_after=1)
    assert a.n_evaluations == 24 and [len(f) for f in a.eval_fitness] == [6, 6, 6, 6]
    core = peers.OptunaTPE(exp.bounds_array("afsmc"), 1, 6, part.algo_state)
    np.testing.assert_array_equal(core.ask(6), a.algo_state["batches"][2][0])
