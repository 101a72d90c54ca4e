"""JADE's settings for an expensive constrained budget: the linear population reduction
(``popsize_end``), the local phase (``local_evals``, ``local_step``) and the surrogate of the
feasible points (``feasible_fit``): what they do to the core, that their defaults leave a run and
its config hash as they are, that they resume bit for bit, and their bad values."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.config import experiment_from_dict
from pipeline.errors import UserError
from pipeline.parallel import BatchEvaluator
from pipeline.study.algorithms import jade
from pipeline.study.algorithms.jade import JADE, deb_order
from pipeline.study.algorithms.settings import JADESettings
from pipeline.study.objective import ExperimentFitness, fitness_scenarios
from twmr_core import pack_scenarios

LINE = {"trajectory": "line", "q0": [2.0, 1.0, 1.5707963267948966], "T": 0.5}
TINY = {"name": "endgame", "controllers": ["afsmc"], "seeds": [1], "scenarios": [LINE],
        "ga": {"population": 6, "generations": 6, "algorithm": "jade"},
        "jade": {"popsize": 6, "screen": 4, "screen_start": 12, "fit_points": 12},
        "fitness": {"metric": "rms_e_pos", "constraints": ["final_e_pos <= 1.2"]}}


def _sphere(u, centre=0.3):
    return ((u - centre) ** 2).sum(axis=1) + 1e-3


def _drive(core, budget, f=_sphere, v=None):
    """Ask and tell until ``budget`` evaluations are spent; the sizes of the population after
    each tell and the points asked."""
    spent, sizes, asked = 0, [], []
    while spent < budget:
        u = core.ask(budget - spent)
        core.tell(f(u), None if v is None else v(u))
        spent += len(u)
        sizes.append(len(core.state["x"]))
        asked.append(u)
    return sizes, asked


# -- the core ------------------------------------------------------------------------------------


def test_the_population_shrinks_linearly_to_popsize_end_and_keeps_its_best():
    core = JADE(3, 1, JADESettings(popsize=10, popsize_end=4, screen=1))
    best_so_far = np.inf
    spent = 0
    for _ in range(40):
        u = core.ask(120 - spent)
        if not len(u):
            break
        f = _sphere(u)
        core.tell(f)
        spent += len(u)
        best_so_far = min(best_so_far, f.min())
        st = core.state
        assert len(st["x"]) == max(4, int(round(10 - 6 * spent / 120)))
        assert st["f"].min() == best_so_far  # the reduction removes the worst, never the best
        assert len(st["archive"]) <= len(st["x"])
    assert spent == 120 and len(core.state["x"]) == 4


def test_popsize_end_equal_to_popsize_is_the_plain_core():
    a, b = JADE(4, 7), JADE(4, 7, JADESettings(popsize_end=30))
    _, ua = _drive(a, 300)
    _, ub = _drive(b, 300)
    for x, y in zip(ua, ub, strict=True):
        np.testing.assert_array_equal(x, y)


def test_the_local_phase_spends_the_last_evaluations_around_the_best_point():
    s = JADESettings(popsize=8, screen=1, local_evals=48)
    core = JADE(3, 2, s)
    plain = JADE(3, 2, JADESettings(popsize=8, screen=1))
    _, asked = _drive(core, 160, lambda u: _sphere(u, 0.9))
    _, asked_plain = _drive(plain, 160, lambda u: _sphere(u, 0.9))
    n_jade = 160 - 48
    before = np.concatenate(asked)[:n_jade]
    np.testing.assert_array_equal(before, np.concatenate(asked_plain)[:n_jade])
    last = np.concatenate(asked)[n_jade:]
    assert len(last) == 48 and ((last >= 0) & (last <= 1)).all()
    f_before = _sphere(before, 0.9)
    centre = before[np.argmin(f_before)]
    # the first batch lies within a few of the population's spreads of the best point
    spread = core.state["local"]["sigma"] / s.local_step
    assert (np.abs(last[:8] - centre) < 5 * spread + 1e-9).all()
    # and the phase improves on the best point found by the generations before it, and on
    # what JADE's own last generations found
    assert core.state["local"]["f"] < f_before.min()
    assert core.state["local"]["f"] < _sphere(np.concatenate(asked_plain), 0.9).min()


def test_the_local_centre_moves_by_deb_rules():
    core = JADE(2, 3, JADESettings(popsize=4, screen=1, local_evals=8))
    core.ask(12)
    core.tell(np.array([1.0, 2.0, 3.0, 4.0]), np.array([0.0, 0.0, 1.0, 1.0]))
    u = core.ask(8)  # the local phase: the last 8 of the 12 evaluations
    centre = core.state["local"]["x"].copy()
    # a better fitness but infeasible does not move the centre; the step shrinks
    core.tell(np.array([0.1, 5.0, 6.0, 7.0]), np.array([0.5, 0.0, 0.0, 0.0]))
    loc = core.state["local"]
    np.testing.assert_array_equal(loc["x"], centre)
    assert loc["f"] == 1.0 and loc["m"] < 1.0
    u = core.ask(4)
    core.tell(np.array([0.5, 0.9, 5.0, 0.2]), np.array([0.0, 0.0, 0.0, 0.1]))
    np.testing.assert_array_equal(core.state["local"]["x"], u[0])
    assert core.state["local"]["f"] == 0.5
    assert deb_order(np.array([0.5, 0.2]), np.array([0.0, 0.1])).tolist() == [0, 1]


def test_feasible_fit_models_the_objective_of_the_feasible_points_once_there_are_enough():
    # the objective falls towards u = 0, the constraint sum(u) >= 1.2 cuts it off: the merit
    # of Deb's order and the feasible points' objective rank the candidates differently
    s = dict(popsize=8, screen=6, screen_start=16, fit_points=16)
    merit, split = JADE(3, 5, JADESettings(**s)), JADE(3, 5, JADESettings(**s, feasible_fit=6))
    f = lambda u: (u ** 2).sum(axis=1) + 1e-3  # noqa: E731
    v = lambda u: np.maximum(0.0, 1.2 - u.sum(axis=1)) * 100.0  # noqa: E731
    differ = False
    for _ in range(12):
        ua, ub = merit.ask(8), split.ask(8)
        n_feasible = int((merit.state["all_v"] <= 0).sum())
        if n_feasible < 6 or len(merit.state["all_f"]) < 16:
            np.testing.assert_array_equal(ua, ub)  # the merit's model until then
        elif not np.array_equal(ua, ub):
            differ = True
            break
        merit.tell(f(ua), v(ua))
        split.tell(f(ub), v(ub))
    assert differ


# -- the run and the config ------------------------------------------------------------------


@pytest.fixture(scope="module")
def small():
    exp = experiment_from_dict(TINY, "endgame.toml")
    return exp, pack_scenarios(fitness_scenarios(exp), exp.nominal)


def _run(exp, packed, n_jobs=1, **kw):
    with BatchEvaluator("afsmc", packed, exp.nominal, exp.options, n_jobs=n_jobs,
                        backend="threading") as ev:
        return jade.run(exp, "afsmc", 1, ExperimentFitness(exp, ev), **kw)


def _same(a, b):
    for x, y in zip(a.evaluations(), b.evaluations(), strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.violations(), b.violations())


def test_reduction_and_local_phase_resume_bit_for_bit(small, tmp_path):
    exp, packed = small
    end = exp.with_overrides(jade={**TINY["jade"], "popsize_end": 4, "local_evals": 8,
                                   "feasible_fit": 3})
    a = _run(end, packed)
    assert a.finished and a.n_evaluations == 36 and "local" in a.algo_state
    assert a.algo_state["budget"] == 36
    ck = tmp_path / "end.pkl"
    assert not _run(end, packed, checkpoint=ck, stop_after=3).finished
    _same(_run(end, packed, checkpoint=ck, resume=True, n_jobs=2), a)
    # the defaults spelled out are the run without them, and hash the same
    plain = exp.with_overrides(jade={**TINY["jade"], "popsize_end": 0, "local_evals": 0,
                                     "local_step": 1.0, "feasible_fit": 0})
    assert plain.config_hash() == exp.config_hash()
    assert "popsize_end" not in plain.to_dict()["jade"]
    _same(_run(plain, packed), _run(exp, packed))


@pytest.mark.parametrize("table, words", [
    ({"popsize_end": 3}, "jade.popsize_end must be 0 (off) or in [4, popsize = 30], got 3"),
    ({"popsize": 8, "popsize_end": 9},
     "jade.popsize_end must be 0 (off) or in [4, popsize = 8], got 9"),
    ({"local_evals": -30}, "jade.local_evals must be an integer >= 0, got -30"),
    ({"local_step": 0}, "jade.local_step must be > 0, got 0"),
    ({"feasible_fit": -1}, "jade.feasible_fit must be an integer >= 0, got -1"),
    ({"popsize": 6, "local_evals": 25},
     "jade.local_evals = 25 leaves JADE less than one generation of the budget "
     "ga.population x ga.generations = 36 evaluations (at most 24 with jade.popsize = 6)"),
])
def test_a_bad_end_of_budget_key_is_one_line_naming_it(table, words):
    with pytest.raises(UserError) as err:
        experiment_from_dict({**TINY, "jade": table}, "endgame.toml")
    assert str(err.value).startswith(f"endgame.toml: {words}")
    assert "\n" not in str(err.value)
