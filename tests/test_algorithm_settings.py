"""The algorithms' own sections ([cmaes], [jade]): parsed into their settings, checked key by
key in one line, hashed only when they differ from the defaults, and read by the algorithm
objects that twmr tune and pipeline.api build from the experiment."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import tomllib

from pipeline import api
from pipeline.config import ConfigError, experiment_from_dict
from pipeline.study.algorithms import ALGORITHMS, SETTINGS_SECTIONS
from pipeline.study.algorithms.settings import CMAESSettings, JADESettings
from pipeline.tune import tune_experiment

ROOT = Path(__file__).resolve().parent.parent
LINE = {"trajectory": "line", "q0": [2.0, 1.0, 1.5707963267948966], "T": 0.5}


def _cfg(algorithm="jade", **sections):
    d = {"name": "algo", "controllers": ["afsmc"], "seeds": [3], "scenarios": [LINE],
         "ga": {"population": 6, "generations": 2, "algorithm": algorithm}, **sections}
    return experiment_from_dict(d, "algo.toml")


def test_the_registry_names_each_settings_section_and_class():
    assert SETTINGS_SECTIONS == {"cmaes": "cmaes", "jade": "jade"}
    assert ALGORITHMS["cmaes"].settings_class() is CMAESSettings
    assert ALGORITHMS["jade"].settings_class() is JADESettings
    assert ALGORITHMS["ga"].settings_class() is None


@pytest.mark.parametrize("name", ["thesis", "thesis_best"])
def test_the_defaults_written_out_hash_as_no_section(name):
    d = tomllib.loads((ROOT / "experiments" / f"{name}.toml").read_text())
    plain = experiment_from_dict(d, f"{name}.toml")
    spelled = experiment_from_dict({**d, "cmaes": dataclasses.asdict(CMAESSettings()),
                                    "jade": dataclasses.asdict(JADESettings())},
                                   f"{name}.toml")
    assert spelled == plain
    assert spelled.config_hash() == plain.config_hash()
    assert "jade" not in spelled.to_dict() and "cmaes" not in spelled.to_dict()


def test_a_jade_value_changes_the_hash_and_survives_the_canonical_form():
    exp = _cfg(jade={"zero_decades": 0, "popsize": 6})
    assert exp.settings_of("jade") == JADESettings(zero_decades=0.0, popsize=6)
    assert exp.settings_of("cmaes") == CMAESSettings()
    assert exp.config_hash() != _cfg().config_hash()
    assert exp.to_dict()["jade"]["zero_decades"] == 0.0
    again = exp.with_overrides(seeds=[4])
    assert again.settings_of("jade") == exp.settings_of("jade")


def test_minimize_with_the_experiments_algorithm_uses_its_section():
    exp, plain = _cfg(jade={"zero_decades": 0.0, "popsize": 6}), _cfg()
    algo = api.algorithm_from_experiment(exp)
    assert algo == api.JADE(JADESettings(zero_decades=0.0, popsize=6), 12, 2)
    with api.Problem.from_experiment(exp, "afsmc") as problem:
        a = api.minimize(problem, api.algorithm_from_experiment(exp), seed=3)
        b = api.minimize(problem, seed=3)
    with api.Problem.from_experiment(plain, "afsmc") as problem:
        c = api.minimize(problem, seed=3)
    np.testing.assert_array_equal(a.X, b.X)
    assert a.X.shape == c.X.shape and not np.array_equal(a.X, c.X)


def test_the_constraint_keys_hash_only_when_they_leave_their_defaults():
    searched = _cfg(jade={"popsize": 6})
    assert "constraint_rule" not in searched.to_dict()["jade"]
    assert _cfg(jade={"popsize": 6, "constraint_rule": "deb"}) == searched
    eps = _cfg(jade={"popsize": 6, "constraint_rule": "epsilon", "eps_generations": 9})
    assert eps.config_hash() != searched.config_hash()
    assert eps.with_overrides(seeds=[4]).settings_of("jade") == eps.settings_of("jade")


def test_cmaes_reads_its_section():
    exp = _cfg("cmaes", cmaes={"popsize": 6, "sigma0": 0.1})
    assert api.algorithm_from_experiment(exp).settings == CMAESSettings(popsize=6, sigma0=0.1)


@pytest.mark.parametrize("section, table, words", [
    ("jade", {"popsze": 6}, "unknown key jade.popsze (allowed: popsize,"),
    ("jade", {"popsize": 6.5}, "jade.popsize must be an integer >= 4, got 6.5"),
    ("jade", {"popsize": 2}, "jade.popsize must be an integer >= 4, got 2"),
    ("jade", {"p_best": 1.5}, "jade.p_best must be <= 1, got 1.5"),
    ("jade", {"c": "fast"}, "jade.c must be a finite number, got 'fast'"),
    ("jade", {"constraint_rule": "eps"},
     "jade.constraint_rule must be one of deb, epsilon, got 'eps'"),
    ("jade", {"eps_generations": 0}, "jade.eps_generations must be an integer >= 1, got 0"),
    ("cmaes", {"sigma0": 0}, "cmaes.sigma0 must be > 0, got 0"),
    ("cmaes", {"popsize": 80}, "cmaes.max_popsize must be >= popsize = 80, got 64"),
    ("cmaes", 3, "cmaes must be a table, got int 3"),
])
def test_a_bad_key_is_one_line_naming_it(section, table, words):
    with pytest.raises(ConfigError) as err:
        _cfg(**{section: table})
    assert str(err.value).startswith(f"algo.toml: {words}")
    assert "\n" not in str(err.value)


def test_a_section_of_another_algorithm_is_warned_of(tmp_path, capsys):
    exp = _cfg("ga", jade={"stall": 5})
    assert exp.unused_settings() == ("jade",)
    assert _cfg("jade", jade={"stall": 5}).unused_settings() == ()
    tune_experiment(exp.with_overrides(ga={"population": 4, "generations": 1}), tmp_path)
    err = capsys.readouterr().err
    assert "warning: [jade] is set but ga.algorithm = 'ga' does not read it" in err
