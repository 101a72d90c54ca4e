"""Experiment files: validation at the edge, the canonical form, fitness aggregation and the
uncertainty draws."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import (
    ConfigError,
    Experiment,
    experiment_from_dict,
    load_experiment,
)
from pipeline.uncertainty import DRAW_COLUMNS, draw_labels, draw_scenarios, draw_set
from twmr_core import THESIS_SCENARIOS
from twmr_core.metrics import M_DIVERGED, M_ITAE, METRIC_NAMES, N_METRICS

ROOT = Path(__file__).resolve().parent.parent
THESIS = ROOT / "experiments" / "thesis.toml"


def _write(tmp_path, text, name="x.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# -- the shipped experiment -----------------------------------------------------------------


def test_thesis_file_is_the_thesis_experiment():
    exp = load_experiment(THESIS)
    assert exp.name == "thesis"
    assert exp.controllers == ("afsmc", "smc")
    assert len(exp.seeds) == 5
    assert (exp.ga.population, exp.ga.generations) == (30, 30)
    assert exp.fitness.metric == "itae" and exp.fitness.robust == "none"
    base = exp.base_scenarios()
    assert [(s.trajectory, s.q0, s.T, s.dt) for s in base] == [
        (s.trajectory, s.q0, s.T, s.dt) for s in THESIS_SCENARIOS]
    b = exp.bounds_array("afsmc")
    assert b.shape == (11, 2)
    assert b[0].tolist() == [0.01, 10.0] and b[5].tolist() == [0.0, 100.0]


def test_empty_config_takes_the_documented_defaults():
    exp = experiment_from_dict({}, "empty.toml")
    assert exp.name == "empty"
    assert exp.controllers == ("afsmc", "smc")
    assert [s.name for s in exp.scenarios] == [s.name for s in THESIS_SCENARIOS]
    assert all(s.T == 5.0 and s.dt == 1e-3 for s in exp.scenarios)
    assert exp.fitness.weights == (1.0,) * 4
    assert exp.plant == exp.nominal
    kb = exp.bounds_array("kanayama")
    assert kb[:3].tolist() == [[0.0, 10.0]] * 3


def test_to_dict_round_trips_and_hash_tracks_content():
    exp = load_experiment(THESIS)
    d = exp.to_dict()
    again = experiment_from_dict(d, "copy.toml")
    assert again == exp
    assert again.to_dict() == d
    assert again.config_hash() == exp.config_hash()
    assert len(exp.config_hash()) == 12
    d["ga"]["population"] = 31
    assert experiment_from_dict(d, "copy.toml").config_hash() != exp.config_hash()


def test_experiment_is_frozen():
    exp = experiment_from_dict({})
    with pytest.raises(dataclasses.FrozenInstanceError):
        exp.seeds = (9,)
    with pytest.raises(dataclasses.FrozenInstanceError):
        exp.ga.population = 3


def test_plant_inherits_unset_keys_from_nominal():
    exp = experiment_from_dict({"robot": {"nominal": {"m": 100.0, "d": 0.0},
                                          "plant": {"saturation": True, "tau_max": 30.0}}})
    assert exp.nominal.m == 100.0 and exp.plant.m == 100.0 and exp.plant.d == 0.0
    assert exp.plant.saturation and not exp.nominal.saturation
    assert exp.plant.tau_max == 30.0
    assert all(s.plant == exp.plant for s in exp.base_scenarios())


def test_with_overrides_revalidates():
    exp = load_experiment(THESIS)
    assert exp.with_overrides(seeds=[7, 8]).seeds == (7, 8)
    with pytest.raises(ConfigError, match="seeds"):
        exp.with_overrides(seeds=[-1])


# -- errors ----------------------------------------------------------------------------------


@pytest.mark.parametrize("text, match", [
    ("populaton = 3\n", r"x\.toml: unknown key populaton"),
    ("[ga]\npopulaton = 3\n", r"unknown key ga\.populaton"),
    ("[ga]\npopulation = 1\n", r"x\.toml: ga\.population must be an integer >= 2, got 1"),
    ("[ga]\npopulation = 2.5\n", r"ga\.population must be an integer"),
    ("[ga]\npopulation = true\n", r"ga\.population must be an integer"),
    ("[ga]\ngenerations = 0\n", r"ga\.generations must be an integer >= 1"),
    ("[ga]\nelite = 30\n", r"ga\.elite must be smaller than ga\.population"),
    ("[ga]\ncx_prob = 1.5\n", r"ga\.cx_prob must be <= 1"),
    ("[ga]\ncrossover = \"onepoint\"\n", r"ga\.crossover must be one of sbx, blend"),
    ("ga = 3\n", r"ga must be a table"),
    ("controllers = [\"pid\"]\n", r"controllers\[0\] must be one of .*kanayama, got 'pid'"),
    ("controllers = \"afsmc\"\n", r"controllers must be a non-empty list"),
    ("controllers = [\"smc\", \"smc\"]\n", r"controllers lists 'smc' twice"),
    ("seeds = [1, -2]\n", r"seeds\[1\] must be an integer >= 0"),
    ("seeds = []\n", r"seeds must be a non-empty list"),
    ("[bounds.afsmc]\nkp1 = [10.0, 1.0]\n", r"bounds\.afsmc\.kp1 has lo > hi"),
    ("[bounds.afsmc]\nkp9 = [0.0, 1.0]\n", r"unknown key bounds\.afsmc\.kp9"),
    ("[bounds.afsmc]\nkp1 = [0.0]\n", r"bounds\.afsmc\.kp1 must be a pair"),
    ("[bounds.smc]\nlambda1 = [0.0, 1.0]\n", r"bounds\.smc\.lambda1 must have lo > 0"),
    ("[bounds.pid]\nkp = [0.0, 1.0]\n", r"unknown key bounds\.pid"),
    ("[[scenarios]]\ntrajectory = \"spiral\"\n", r"scenarios\[0\]\.trajectory must be one of"),
    ("[[scenarios]]\nq0 = [0, 0, 0]\n", r"scenarios\[0\]\.trajectory is missing"),
    ("[[scenarios]]\ntrajectory = \"line\"\nq0 = [0, 0]\n",
     r"scenarios\[0\]\.q0 must be a list of 3 numbers"),
    ("[[scenarios]]\ntrajectory = \"line\"\nT = -1\n", r"scenarios\[0\]\.T must be > 0"),
    ("[[scenarios]]\ntrajectory = \"line\"\nspeed = 2\n", r"unknown key scenarios\[0\]\.speed"),
    ("[[scenarios]]\ntrajectory = \"line\"\n[[scenarios]]\ntrajectory = \"line\"\n",
     r"scenarios\[1\]\.name 'line \[0, 0, 0\]' is used twice"),
    ("[robot.nominal]\nm = -5.0\n", r"robot\.nominal\.m must be > 0"),
    ("[robot.plant]\nmass = 5.0\n", r"unknown key robot\.plant\.mass"),
    ("[robot.plant]\nsaturation = 1\n", r"robot\.plant\.saturation must be true or false"),
    ("[robot.nominal]\nm = \"heavy\"\n", r"robot\.nominal\.m must be a finite number"),
    ("[controller]\nanti_windup = \"magic\"\n", r"controller\.anti_windup must be one of"),
    ("[controller]\nn_filter = 0.0\n", r"controller\.n_filter must be > 0"),
    ("[controller]\nfoo = 1\n", r"unknown key controller\.foo"),
    ("[fitness]\nmetric = \"fun\"\n", r"fitness\.metric must be one of"),
    ("[fitness]\nweights = [1, 1]\n", r"fitness\.weights must be a list of 4 numbers"),
    ("[fitness]\nweights = [0, 0, 0, 0]\n", r"fitness\.weights must have at least one"),
    ("[fitness]\nrobust = \"best\"\n", r"fitness\.robust must be one of none, mean, worst"),
    ("[fitness]\ndraws = 0\n", r"fitness\.draws must be an integer >= 1"),
    ("[disturbance]\nkind = \"gust\"\n", r"disturbance\.kind must be one of"),
    ("[disturbance]\namplitude = [1.0]\n", r"disturbance\.amplitude must be a list of 2"),
    ("[noise]\nstd = [0, 0, 0]\n", r"noise\.std must be a list of 5 numbers"),
    ("[noise]\nstd = [0, 0, -1, 0, 0]\n", r"noise\.std\[2\] must be >= 0"),
    ("[uncertainty]\nm = [1.3, 0.7]\n", r"uncertainty\.m has lo > hi"),
    ("[uncertainty]\nI = [0.0, 1.0]\n", r"uncertainty\.I\[0\] must be > 0"),
    ("[uncertainty]\nmu = [0.0, 1.0]\n", r"unknown key uncertainty\.mu"),
    ("name = \"../evil\"\n", r"name must be letters"),
    ("[controller]\nmembership = " + str([[[-1e9, -0.3, -0.2]] + [[-0.1, 0.0, 0.1]] * 5
                                          + [[0.2, 0.3, 1e9]]] * 2) + "\n", None),
    ("[controller]\nmembership = " + str([[[-1e9, -0.3, -0.2]] + [[0.0, 0.0, 0.1]] * 5
                                          + [[0.2, 0.3, 1e9]]] * 2) + "\n",
     r"controller\.membership\[0\]\[1\] = \[0\.0, 0\.0, 0\.1\]: a triangle needs a < b < c"),
])
def test_bad_config_names_the_key(tmp_path, text, match):
    if match is None:  # a valid neighbour of the bad case that follows it
        load_experiment(_write(tmp_path, text))
        return
    with pytest.raises(ConfigError, match=match):
        load_experiment(_write(tmp_path, text))


def test_config_error_is_a_value_error_and_one_line(tmp_path):
    with pytest.raises(ValueError) as info:
        load_experiment(_write(tmp_path, "[ga]\npopulation = 1\n"))
    assert "\n" not in str(info.value)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.toml: no such experiment file"):
        load_experiment(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match=r"x\.toml: invalid TOML"):
        load_experiment(_write(tmp_path, "[ga\npopulation = 3\n"))


# -- fitness -----------------------------------------------------------------------------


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
    f = exp.aggregate(m)
    assert f[0] == pytest.approx(1 + 4 + 0 + 2)
    assert f[1] == pytest.approx(1 + 2 * exp.options.penalty + 0.5)
    with pytest.raises(ValueError, match="metrics must have shape"):
        exp.aggregate(np.zeros((2, 3, N_METRICS)))


def test_aggregate_other_metric_counts_divergence_as_penalty():
    exp = experiment_from_dict({"fitness": {"metric": "rms_e_pos"}})
    m = np.zeros((1, 4, N_METRICS))
    m[0, :, METRIC_NAMES.index("rms_e_pos")] = 0.1
    m[0, 3, M_DIVERGED] = 1
    assert exp.aggregate(m)[0] == pytest.approx(0.3 + exp.options.penalty)


@pytest.mark.parametrize("mode", ["mean", "worst"])
def test_aggregate_robust_over_draws(mode):
    exp = experiment_from_dict({"fitness": {"robust": mode, "draws": 3},
                                "scenarios": [{"trajectory": "line"},
                                              {"trajectory": "eight"}]})
    itae = np.array([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]])  # draw-major: (3 draws) x (2 scenarios)
    per_draw = np.array([3.0, 7.0, 11.0])
    want = per_draw.mean() if mode == "mean" else per_draw.max()
    assert exp.aggregate(_metrics(itae))[0] == pytest.approx(want)


def test_fitness_scenarios_fixed_and_shaped():
    d = {"scenarios": [{"trajectory": "line", "T": 0.2}, {"trajectory": "eight", "T": 0.2}],
         "fitness": {"robust": "mean", "draws": 3, "draw_seed": 4},
         "noise": {"std": [0.001, 0.0, 0.0, 0.0, 0.0]},
         "disturbance": {"kind": "random", "std": [1.0, 0.5]}}
    exp = experiment_from_dict(d)
    a, b = exp.fitness_scenarios(), exp.fitness_scenarios()
    assert len(a) == 6
    for x, y in zip(a, b, strict=True):
        assert x.plant == y.plant
        np.testing.assert_array_equal(x.noise, y.noise)
        np.testing.assert_array_equal(x.disturbance, y.disturbance)
    nominal = experiment_from_dict({**d, "fitness": {"robust": "none"}}).fitness_scenarios()
    assert len(nominal) == 2 and nominal[0].noise is not None
    assert all(s.plant == exp.plant for s in nominal)


# -- uncertainty draws ---------------------------------------------------------------------


def test_draws_stay_in_their_ranges_and_repeat_per_seed():
    exp = experiment_from_dict({"uncertainty": {"m": [0.5, 1.5], "I": [0.9, 1.1],
                                                "d": [0.0, 0.05], "r": [0.95, 1.05]}})
    base = exp.base_scenarios()
    ds = draw_set(exp, base, np.random.default_rng(3), 50)
    tab = ds.table()
    assert len(tab) == 50 and len(ds.scenarios) == 200
    assert tab["m"].between(0.5 * exp.nominal.m, 1.5 * exp.nominal.m).all()
    assert tab["I"].between(0.9 * exp.nominal.I, 1.1 * exp.nominal.I).all()
    assert tab["d"].between(0.0, 0.05).all()
    assert (tab["L"] == exp.nominal.L).all()
    assert tab["m"].std() > 0.1 * exp.nominal.m  # actually spread, not constant
    assert len(DRAW_COLUMNS) == 6
    again = draw_scenarios(exp, base, np.random.default_rng(3), 50)
    assert [s.plant for s in again] == [s.plant for s in ds.scenarios]
    other = draw_scenarios(exp, base, np.random.default_rng(4), 50)
    assert [s.plant for s in other] != [s.plant for s in ds.scenarios]


def test_draw_labels_match_draw_major_order():
    exp = experiment_from_dict({})
    base = exp.base_scenarios()
    ds = draw_set(exp, base, np.random.default_rng(0), 3)
    k, b = draw_labels(len(base), 3)
    np.testing.assert_array_equal(k, ds.draw_index)
    np.testing.assert_array_equal(b, ds.base_index)
    for i, sc in enumerate(ds.scenarios):
        assert sc.plant == ds.draws[k[i]].plant
        assert sc.name == f"{base[b[i]].name} #{k[i]}"
        assert sc.q0 == base[b[i]].q0


def test_plants_do_not_depend_on_noise_settings():
    quiet = experiment_from_dict({})
    noisy = experiment_from_dict({"noise": {"std": [0.01] * 5}})
    a = draw_set(quiet, quiet.base_scenarios(), np.random.default_rng(1), 4)
    b = draw_set(noisy, noisy.base_scenarios(), np.random.default_rng(1), 4)
    assert [d.plant for d in a.draws] == [d.plant for d in b.draws]
    assert a.scenarios[0].noise is None and b.scenarios[0].noise.std() > 0


def test_disturbance_scale_multiplies_amplitude():
    exp = experiment_from_dict({"scenarios": [{"trajectory": "line", "T": 0.1}],
                                "disturbance": {"kind": "step", "amplitude": [10.0, 2.0],
                                                "t0": 0.0},
                                "uncertainty": {"disturbance": [0.5, 2.0]}})
    ds = draw_set(exp, exp.base_scenarios(), np.random.default_rng(0), 5)
    for d, sc in zip(ds.draws, ds.scenarios, strict=True):
        assert 0.5 <= d.disturbance_scale <= 2.0
        np.testing.assert_allclose(sc.disturbance[-1], [10.0 * d.disturbance_scale,
                                                        2.0 * d.disturbance_scale])


def test_experiment_type_and_constants():
    exp = experiment_from_dict({})
    assert isinstance(exp, Experiment)
    assert math.isclose(exp.scenarios[1].q0[2], math.pi / 2)
