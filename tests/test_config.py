"""Experiment files: validation at the edge, the canonical form, the SPEC §9 defaults and the
uncertainty draws (the fitness built on them is tested in test_objective.py)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import (
    ConfigError,
    GASettings,
    config_diff,
    default_bounds,
    experiment_from_dict,
    load_experiment,
)
from pipeline.storage import jsonable
from pipeline.study.algorithms import ALGORITHMS
from pipeline.study.objective import base_scenarios
from pipeline.uncertainty import DRAW_COLUMNS, draw_labels, draw_scenarios, draw_set
from twmr_core import GENE_NAMES, THESIS_SCENARIOS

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
    base = base_scenarios(exp)
    assert [(s.trajectory, s.q0, s.T, s.dt) for s in base] == [
        (s.trajectory, s.q0, s.T, s.dt) for s in THESIS_SCENARIOS]
    for c in ("afsmc", "smc"):
        want = [list(default_bounds(c)[g]) for g in GENE_NAMES[c]]
        assert exp.bounds_array(c).tolist() == want


def test_default_bounds_are_the_spec_9_table():
    # SPEC §9: lambda in [0.01, 10], K|Q in [0, 10], Kp in [0, 100], Ki in [0, 10], Kd in [0, 10]
    spec = {"lambda1": (0.01, 10.0), "lambda2": (0.01, 10.0), "lambda3": (0.01, 10.0),
            "k1": (0.0, 10.0), "k2": (0.0, 10.0), "q1": (0.0, 10.0), "q2": (0.0, 10.0),
            "kp1": (0.0, 100.0), "kp2": (0.0, 100.0), "ki1": (0.0, 10.0), "ki2": (0.0, 10.0),
            "kd1": (0.0, 10.0), "kd2": (0.0, 10.0)}
    for c in ("afsmc", "smc"):
        assert default_bounds(c) == {g: spec[g] for g in GENE_NAMES[c]}


def test_empty_config_takes_the_documented_defaults():
    exp = experiment_from_dict({}, "empty.toml")
    assert exp.name == "empty"
    assert exp.controllers == ("afsmc", "smc")
    assert [s.name for s in exp.scenarios] == [s.name for s in THESIS_SCENARIOS]
    assert all(s.T == 5.0 and s.dt == 1e-3 for s in exp.scenarios)
    assert exp.fitness.weights == (1.0,) * 4
    assert exp.plant == exp.nominal
    for c in ("afsmc", "smc", "kanayama"):
        assert exp.bounds_array(c).tolist() == [list(default_bounds(c)[g])
                                                for g in GENE_NAMES[c]]
    assert exp.ga == GASettings() and exp.ga.algorithm == "ga"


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
    assert all(s.plant == exp.plant for s in base_scenarios(exp))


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
    ("[ga]\nalgorithm = \"simplex\"\n",
     r"x\.toml: ga\.algorithm must be one of " + ", ".join(ALGORITHMS) + ", got 'simplex'$"),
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


# -- the algorithm key and the config hash ------------------------------------------------


def test_default_algorithm_stays_out_of_the_canonical_form_and_the_hash():
    exp = load_experiment(THESIS)
    assert "algorithm" not in exp.to_dict()["ga"]
    explicit = exp.to_dict()
    explicit["ga"]["algorithm"] = "ga"
    same = experiment_from_dict(explicit, "explicit.toml")
    assert same == exp and same.config_hash() == exp.config_hash()
    # the hash is the sha256 of exactly that canonical JSON, so old results keep theirs
    text = json.dumps(exp.to_dict(), sort_keys=True, separators=(",", ":"))
    assert exp.config_hash() == hashlib.sha256(text.encode()).hexdigest()[:12]


def test_another_algorithm_enters_the_canonical_form_and_changes_the_hash(monkeypatch):
    monkeypatch.setitem(ALGORITHMS, "other", ALGORITHMS["ga"])
    exp = load_experiment(THESIS)
    d = exp.to_dict()
    d["ga"]["algorithm"] = "other"
    other = experiment_from_dict(d, "other.toml")
    assert other.ga.algorithm == "other" and other.to_dict()["ga"]["algorithm"] == "other"
    assert other.config_hash() != exp.config_hash()
    assert experiment_from_dict(other.to_dict()) == other  # round trip keeps it


# -- uncertainty draws ---------------------------------------------------------------------


def test_draws_stay_in_their_ranges_and_repeat_per_seed():
    exp = experiment_from_dict({"uncertainty": {"m": [0.5, 1.5], "I": [0.9, 1.1],
                                                "d": [0.0, 0.05], "r": [0.95, 1.05]}})
    base = base_scenarios(exp)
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
    base = base_scenarios(exp)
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
    a = draw_set(quiet, base_scenarios(quiet), np.random.default_rng(1), 4)
    b = draw_set(noisy, base_scenarios(noisy), np.random.default_rng(1), 4)
    assert [d.plant for d in a.draws] == [d.plant for d in b.draws]
    assert a.scenarios[0].noise is None and b.scenarios[0].noise.std() > 0


def test_disturbance_scale_multiplies_amplitude():
    exp = experiment_from_dict({"scenarios": [{"trajectory": "line", "T": 0.1}],
                                "disturbance": {"kind": "step", "amplitude": [10.0, 2.0],
                                                "t0": 0.0},
                                "uncertainty": {"disturbance": [0.5, 2.0]}})
    ds = draw_set(exp, base_scenarios(exp), np.random.default_rng(0), 5)
    for d, sc in zip(ds.draws, ds.scenarios, strict=True):
        assert 0.5 <= d.disturbance_scale <= 2.0
        np.testing.assert_allclose(sc.disturbance[-1], [10.0 * d.disturbance_scale,
                                                        2.0 * d.disturbance_scale])


def test_default_scenarios_are_the_core_thesis_scenarios_bit_for_bit():
    exp = experiment_from_dict({})
    got = [(s.trajectory, s.q0, s.T, s.dt, s.name) for s in exp.scenarios]
    want = [(s.trajectory, s.q0, s.T, s.dt, s.name) for s in THESIS_SCENARIOS]
    assert got == want
    assert exp.scenarios[1].q0[2] == math.pi / 2  # exactly, not to a printed precision


# The hash of every shipped experiment: it keys the stored results, so a change of the schema's
# canonical form must not move it.
SHIPPED_HASHES = {"thesis.toml": "6087582e289b", "thesis_best.toml": "e2a5d35f8850",
                  "saturated.toml": "21d56ab4eb7d", "real_robot.toml": "c72e54335b3e"}


@pytest.mark.parametrize("name", sorted(SHIPPED_HASHES))
def test_the_shipped_experiments_keep_their_config_hash(name):
    exp = load_experiment(Path(__file__).parent.parent / "experiments" / name)
    assert exp.config_hash() == SHIPPED_HASHES[name]


def test_config_diff_names_each_key_that_differs():
    base = experiment_from_dict({"seeds": [1, 2]})
    other = base.with_overrides(seeds=[1], ga={**base.to_dict()["ga"], "population": 8},
                                fitness={**base.to_dict()["fitness"], "robust": "mean"})
    assert config_diff(base.to_dict(), other.to_dict()) == [
        "seeds ([1, 2] -> [1])", "ga.population (30 -> 8)", "fitness.robust ('none' -> 'mean')"]
    assert config_diff(base.to_dict(), base.to_dict()) == []
    # a table only one side has, and a value too long to print, are named by their key
    assert config_diff({"a": 1}, {"a": 1, "final_pick": {"candidates": 4}}) == [
        "final_pick ((none) -> {'candidates': 4})"]
    assert config_diff({"scenarios": ["x" * 50]}, {"scenarios": ["y" * 50]}) == ["scenarios"]
    # a config read back from a table's metadata against a fresh one in its stored form: the
    # membership's infinite ends (strings in JSON) are no difference, a changed mass is
    stored = json.loads(json.dumps(jsonable(base.to_dict())))
    assert config_diff(stored, jsonable(base.to_dict())) == []
    heavier = base.with_overrides(robot={"nominal": {"m": 5.0}})
    assert [d.split(" ")[0] for d in config_diff(stored, jsonable(heavier.to_dict()))] == [
        "robot.nominal.m", "robot.plant.m"]
