"""NSGA-II with constraint-domination (pipeline.study.algorithms.nsga2) on analytic problems."""

import random
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.config import ConfigError, GASettings, NSGA2Settings, experiment_from_dict
from pipeline.study.algorithms import nsga2
from pipeline.study.constraints import constrained_dominates
from pipeline.study.state import constrained_individual

N_VAR = 5
# ZDT1's front is f2 = 1 - sqrt(f1), f1 in [0, 1]. Its hypervolume against (1.1, 1.1) is
# int_0^1 (1.1 - (1 - sqrt(f1))) df1 + 0.1 * 1.1 = 0.1 + 2/3 + 0.11.
ZDT1_REF = (1.1, 1.1)
ZDT1_HV = 0.1 + 2.0 / 3.0 + 0.11
HV_TOLERANCE = 0.01  # relative: 60 generations of 40 reach 99 % of the front's hypervolume
F1_MIN = 0.3         # the constrained variant: f1 >= 0.3 cuts the front's left end away


def zdt1(x):
    f1 = x[:, 0]
    g = 1.0 + 9.0 * x[:, 1:].mean(axis=1)
    return np.stack([f1, g * (1.0 - np.sqrt(f1 / g))], axis=1), np.zeros(len(x), dtype=bool)


def zdt1_constrained(x):
    obj, div = zdt1(x)
    return obj, div, np.maximum(F1_MIN - obj[:, 0], 0.0)


def _exp(population=40, generations=60, ref_point=ZDT1_REF, choose="knee"):
    ga = GASettings(population=population, generations=generations, cx_eta=15.0, mut_eta=20.0,
                    mut_prob=1.0, mut_indpb=1.0 / N_VAR)
    return SimpleNamespace(ga=ga, bounds_array=lambda c: np.array([[0.0, 1.0]] * N_VAR),
                           fitness=SimpleNamespace(objective_names=("f1", "f2")),
                           nsga2=NSGA2Settings(ref_point=ref_point, choose=choose))


@pytest.fixture(scope="module")
def zdt1_run():
    return nsga2.run(_exp(), "zdt1", 1, zdt1)


@pytest.fixture(scope="module")
def constrained_run():
    return nsga2.run(_exp(generations=30), "zdt1c", 2, zdt1_constrained)


def test_reaches_the_zdt1_front(zdt1_run):
    hv = zdt1_run.algo_state["hypervolume"]
    assert len(hv) == 61
    assert hv[-1] == pytest.approx(ZDT1_HV, rel=HV_TOLERANCE)
    assert hv[-1] <= ZDT1_HV  # nothing beats the true front
    # the archive only gains: its hypervolume never falls
    assert np.all(np.diff(hv) >= 0)
    # every archived point lies on or above the analytic front
    pts = nsga2.feasible_points(zdt1_run.algo_state["front"])
    assert np.all(pts[:, 1] >= 1.0 - np.sqrt(pts[:, 0]) - 1e-12)


def test_logbook_records_every_generation(zdt1_run):
    log = zdt1_run.logbook
    assert [r["gen"] for r in log] == list(range(61))
    assert log[-1]["hypervolume"] == zdt1_run.algo_state["hypervolume"][-1]
    assert zdt1_run.algo_state["ref_point"] == ZDT1_REF
    assert sum(len(f) for f in zdt1_run.eval_fitness) == sum(r["nevals"] for r in log)


def test_pareto_table_ranks_are_consistent(constrained_run):
    tab = nsga2.pareto_table(constrained_run, ["f1", "f2"], [f"x{i}" for i in range(N_VAR)],
                             "zdt1c-s2")
    assert len(tab) == 40 and list(tab.columns[:5]) == ["run_id", "controller", "rank",
                                                       "obj_f1", "obj_f2"]
    obj, viol, rank = tab[["obj_f1", "obj_f2"]].to_numpy(), tab.violation.to_numpy(), tab["rank"]
    for i in range(len(tab)):
        dominated_by = [j for j in range(len(tab))
                        if constrained_dominates(obj[j], viol[j], obj[i], viol[i])]
        if rank[i] == 0:
            assert not dominated_by
        else:  # rank r is dominated by someone of rank r - 1, and by no one of rank >= r
            assert any(rank[j] == rank[i] - 1 for j in dominated_by)
            assert all(rank[j] < rank[i] for j in dominated_by)


def test_constraint_domination_keeps_the_front_feasible(constrained_run):
    pop = constrained_run.population
    assert all(ind.fitness.feasible for ind in pop)
    assert min(ind.fitness.values[0] for ind in pop) >= F1_MIN
    chosen = constrained_run.hof[0]
    assert chosen.fitness.feasible
    assert np.allclose(constrained_run.best_genes, list(chosen))
    # the violation of every evaluation is recorded, one array per generation
    viol = constrained_run.eval_violation
    assert len(viol) == len(constrained_run.eval_fitness)
    assert np.concatenate(viol).max() > 0  # the initial population had infeasible points


def test_chosen_rules():
    cls = constrained_individual(2)
    pts = [([0.0, 1.0], 0.0), ([0.2, 0.3], 0.0), ([1.0, 0.0], 0.0), ([-1.0, -1.0], 5.0)]
    front = []
    for k, (values, viol) in enumerate(pts):
        ind = cls([float(k)])
        ind.fitness.set(values, viol)
        front.append(ind)
    assert nsga2.choose(front, "knee") is front[1]
    assert nsga2.choose(front, "first") is front[0]  # the infeasible one never wins
    assert nsga2.choose(front[3:], "knee") is front[3]


def test_tournament_never_prefers_an_infeasible_individual():
    cls = constrained_individual(1)
    pop = []
    for k in range(8):
        ind = cls([float(k)])
        ind.fitness.set([float(k)], 0.0 if k == 7 else 1.0)
        ind.fitness.crowding_dist = 0.0 if k == 7 else 100.0
        pop.append(ind)
    rng = random.Random(3)
    for _ in range(20):
        chosen = nsga2.sel_tournament_dcd(pop, 8, rng)
        assert len(chosen) == 8
        # 8 tournaments are two shuffled passes of 4 pairs; it is in one pair of each, and wins
        assert sum(c is pop[7] for c in chosen) == 2


def test_same_seed_same_run_and_other_seed_differs():
    a = nsga2.run(_exp(population=12, generations=5), "zdt1", 7, zdt1)
    b = nsga2.run(_exp(population=12, generations=5), "zdt1", 7, zdt1)
    c = nsga2.run(_exp(population=12, generations=5), "zdt1", 8, zdt1)
    assert np.array_equal(np.concatenate(a.eval_genes), np.concatenate(b.eval_genes))
    assert a.algo_state["hypervolume"] == b.algo_state["hypervolume"]
    assert not np.array_equal(np.concatenate(a.eval_genes), np.concatenate(c.eval_genes))


def test_resume_ends_with_the_uninterrupted_result(tmp_path):
    exp = _exp(population=12, generations=8, ref_point=None)
    full = nsga2.run(exp, "zdt1", 5, zdt1_constrained)
    ck = tmp_path / "run.pkl"
    part = nsga2.run(exp, "zdt1", 5, zdt1_constrained, checkpoint=ck, stop_after=3)
    assert not part.finished and part.gen == 3
    resumed = nsga2.run(exp, "zdt1", 5, zdt1_constrained, checkpoint=ck, resume=True)
    assert resumed.finished and resumed.gen == 8
    assert np.array_equal(np.concatenate(full.eval_genes), np.concatenate(resumed.eval_genes))
    assert np.array_equal(np.concatenate(full.eval_fitness),
                          np.concatenate(resumed.eval_fitness))
    assert full.algo_state["hypervolume"] == resumed.algo_state["hypervolume"]
    assert full.algo_state["ref_point"] == resumed.algo_state["ref_point"]
    assert [list(i) for i in full.population] == [list(i) for i in resumed.population]
    assert np.array_equal(full.best_genes, resumed.best_genes)
    with pytest.raises(ValueError, match="belongs to another run"):
        nsga2.run(exp, "zdt1", 6, zdt1_constrained, checkpoint=ck, resume=True)


def test_reference_point_from_generation_zero_ignores_diverged_rows():
    obj = np.array([[1.0, 2.0], [3.0, 1.0], [1e12, 1e12]])
    ref = nsga2.initial_ref_point(obj, np.array([False, False, True]))
    assert ref == pytest.approx((3.3, 2.2))


def test_bad_settings_say_which_key():
    with pytest.raises(ConfigError, match="nsga2.choose"):
        experiment_from_dict({"nsga2": {"choose": "middle"}})
    with pytest.raises(ConfigError, match="nsga2.ref_point must be a list of 2 numbers"):
        experiment_from_dict({"ga": {"algorithm": "nsga2"}, "nsga2": {"ref_point": [1, 1, 1]},
                              "fitness": {"objectives": ["itae", "max_abs_tau"]}})
    with pytest.raises(ValueError, match="nsga2.ref_point has 3 values for 2 objectives"):
        nsga2.run(_exp(population=4, generations=1, ref_point=(1, 1, 1)), "zdt1", 0, zdt1)
