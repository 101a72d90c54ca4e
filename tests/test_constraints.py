"""Constraints on metrics and Deb's constraint-domination (pipeline.study.constraints)."""

import copy
import random

import numpy as np
import pytest
from deap import tools

from pipeline.study.constraints import (
    DIVERGENCE_WEIGHT,
    Constraint,
    constrained_dominates,
    deb_key,
    parse_constraint,
    total_violation,
    violations,
)
from pipeline.study.state import constrained_individual
from twmr_core import METRIC_NAMES

TAU = METRIC_NAMES.index("max_abs_tau")
FINAL = METRIC_NAMES.index("final_e_pos")
DIV = METRIC_NAMES.index("diverged")


def _ind(values, violation, n_obj=1):
    cls = constrained_individual(n_obj)
    ind = cls([float(values[0]), float(violation)])  # distinct genes: HallOfFame skips twins
    ind.fitness.set(values, violation)
    return ind


def _metrics(tau, final, diverged):
    """(n_ind, n_scen, N_METRICS) with the given max_abs_tau, final_e_pos, diverged."""
    m = np.zeros(np.shape(tau) + (len(METRIC_NAMES),))
    m[..., TAU], m[..., FINAL], m[..., DIV] = tau, final, diverged
    return m


# -- Deb's rules on hand-made individuals ----------------------------------------------------


def test_feasible_beats_infeasible_even_with_a_worse_objective():
    feasible = _ind([100.0], 0.0)
    infeasible = _ind([1.0], 0.01)
    assert feasible.fitness > infeasible.fitness
    assert deb_key(100.0, 0.0) < deb_key(1.0, 0.01)
    assert constrained_dominates([100.0], 0.0, [1.0], 0.01)
    assert not constrained_dominates([1.0], 0.01, [100.0], 0.0)


def test_smaller_violation_wins_between_infeasible_ones_whatever_the_objective():
    a, b = _ind([50.0], 0.5), _ind([1.0], 2.0)
    assert a.fitness > b.fitness
    assert a.fitness.dominates(b.fitness) and not b.fitness.dominates(a.fitness)


def test_objectives_decide_between_feasible_ones():
    a, b = _ind([1.0, 5.0], 0.0, 2), _ind([2.0, 6.0], 0.0, 2)
    c = _ind([0.5, 7.0], 0.0, 2)
    assert a.fitness.dominates(b.fitness)
    assert not a.fitness.dominates(c.fitness) and not c.fitness.dominates(a.fitness)


def test_full_order_of_a_hand_made_population():
    spec = [([3.0], 0.0), ([9.0], 0.0), ([0.1], 4.0), ([0.2], 0.3), ([1.0], 0.0)]
    pop = [_ind(v, c) for v, c in spec]
    by_fitness = sorted(pop, key=lambda i: i.fitness, reverse=True)
    by_key = sorted(pop, key=lambda i: deb_key(i.fitness.values[0], i.fitness.violation))
    expected = [([1.0], 0.0), ([3.0], 0.0), ([9.0], 0.0), ([0.2], 0.3), ([0.1], 4.0)]
    got = [(list(i.fitness.values), i.fitness.violation) for i in by_fitness]
    assert got == expected
    assert [id(i) for i in by_key] == [id(i) for i in by_fitness]


def test_tournament_and_hall_of_fame_follow_deb_rules():
    """DEAP's own selection and HallOfFame, unchanged, become constraint-aware."""
    pop = [_ind([0.001 * k], 1.0 + k) for k in range(10)] + [_ind([1e6], 0.0)]
    rng = random.Random(0)
    winners = [max(rng.sample(pop, len(pop)), key=lambda i: i.fitness) for _ in range(5)]
    assert all(w.fitness.values == (1e6,) for w in winners)
    hof = tools.HallOfFame(2)
    hof.update(pop)
    assert hof[0].fitness.feasible and hof[1].fitness.violation == 1.0


def test_deepcopy_keeps_violation_and_crowding():
    a = _ind([2.0], 0.7)
    a.fitness.crowding_dist = 3.5
    b = copy.deepcopy(a)
    assert b.fitness.violation == 0.7 and b.fitness.crowding_dist == 3.5
    assert b.fitness == a.fitness and b.fitness is not a.fitness


# -- violations from metrics -----------------------------------------------------------------


def test_violation_is_the_relative_excess_summed_over_scenarios():
    tau = [[30.0, 10.0, 20.45], [5.0, 6.0, 7.0]]
    m = _metrics(tau, 0.0, 0.0)
    c = parse_constraint("max_abs_tau <= tau_max", {"tau_max": 20.45})
    v = violations(m, [c])
    assert v.shape == (2, 2)
    assert v[0, 0] == pytest.approx((30.0 - 20.45) / 20.45)
    assert v[1].sum() == 0.0 and v[0, 1] == 0.0


def test_divergence_is_a_violation_and_hides_the_other_metrics():
    m = _metrics([[1e9, 1.0]], [[0.0, 0.0]], [[1.0, 0.0]])
    c = Constraint("max_abs_tau", "<=", 20.45)
    v = violations(m, [c])
    assert v[0, 0] == 0.0  # the diverged scenario's torque is not counted
    assert v[0, 1] == DIVERGENCE_WEIGHT
    assert total_violation(m, [c])[0] == DIVERGENCE_WEIGHT


def test_greater_or_equal_constraints():
    m = _metrics([[0.0, 0.0]], [[0.02, 0.2]], [[0.0, 0.0]])
    v = total_violation(m, [Constraint("final_e_pos", ">=", 0.1)])
    assert v[0] == pytest.approx((0.1 - 0.02) / 0.1)


@pytest.mark.parametrize("text, words", [
    ("max_tau <= 20", "unknown constraint metric 'max_tau'"),
    ("diverged <= 0", "unknown constraint metric 'diverged'"),
    ("max_abs_tau < 20", "must read 'metric <= bound'"),
    ("max_abs_tau <= tau_mx", "'tau_mx' is neither a number nor a known name (known: tau_max)"),
])
def test_bad_constraints_say_what_is_wrong(text, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        parse_constraint(text, {"tau_max": 20.45})


def test_bad_metrics_shape_is_refused():
    with pytest.raises(ValueError, match="metrics must have shape"):
        violations(np.zeros((2, 3)), [])
