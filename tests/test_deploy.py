"""The sensor-noise condition of twmr robustness and the [deploy] verdict (pipeline.deploy,
the report's Deployability section): config, the extra rows, the judging rule, a tiny tune."""

import numpy as np
import pandas as pd
import pytest

from pipeline import cli
from pipeline.config import ConfigError, experiment_from_dict
from pipeline.deploy import best, deployable, judge, judge_folder, verdict_lines
from pipeline.report.sections.deploy import find_folders, section_deploy
from pipeline.robustness import needs_noise, study, summarize, without_noise
from pipeline.study.problem import run_key
from pipeline.study.scenarios import STUDY_NOISE, Condition, robustness_conditions
from pipeline.tune import tune_experiment

SCEN = [{"trajectory": "line", "q0": [0.0, 0.0, 0.0], "T": 0.3},
        {"trajectory": "eight", "q0": [1.0, 2.0, 1.5707963267948966], "T": 0.3}]
DEPLOY = {"min_success": 0.5, "min_validation": 0.0, "max_median_chattering": 1e6,
          "max_chattering": 1e6, "max_median_sat_share": 1.0, "max_sat_share": 1.0}


def _cfg(deploy=None, **extra):
    d = {"name": "dep", "controllers": ["kanayama"], "seeds": [1], "scenarios": SCEN,
         "robot": {"plant": {"saturation": True, "tau_max": 28.0}},
         "ga": {"population": 4, "generations": 1},
         "fitness": {"metric": "rms_e_pos"}, **extra}
    if deploy is not None:
        d["deploy"] = deploy
    return d


# -- config --------------------------------------------------------------------------------------

def test_no_deploy_table_keeps_the_hash_and_a_deploy_table_stays_off_the_run_key():
    off = experiment_from_dict(_cfg())
    on = experiment_from_dict(_cfg({}))
    assert off.deploy is None and "deploy" not in off.to_dict() and not needs_noise(off)
    assert on.deploy.max_median_chattering == 30.0 and needs_noise(on)
    assert on.config_hash() != off.config_hash() and run_key(on) == run_key(off)
    assert experiment_from_dict(on.to_dict()).deploy == on.deploy  # the canonical form reads back
    quiet = experiment_from_dict(_cfg({"conditions": ["saturated+disturbed"]}))
    assert not needs_noise(quiet)


@pytest.mark.parametrize("table, words", [
    ({"min_success": 1.5}, "deploy.min_success must be <= 1"),
    ({"max_chattering": -1.0}, "deploy.max_chattering must be >= 0"),
    ({"conditions": ["ideal"]}, "deploy.conditions[0]"),
    ({"conditions": []}, "deploy.conditions must be a non-empty list"),
    ({"rank_by": "speed"}, "deploy.rank_by"),
    ({"chattering": 30}, "chattering"),
])
def test_a_bad_deploy_table_is_one_line_naming_the_key(table, words):
    with pytest.raises(ConfigError) as err:
        experiment_from_dict(_cfg(table), "x.toml")
    assert words in str(err.value) and "\n" not in str(err.value)


# -- the sensor-noise condition --------------------------------------------------------------------

def test_the_noisy_condition_is_the_disturbed_one_with_the_study_noise():
    exp = experiment_from_dict(_cfg(noise={"std": [0.1, 0.0, 0.0, 0.0, 0.0]}))
    conds = robustness_conditions(exp, noise=True)
    assert list(conds) == [Condition(False), Condition(True), Condition(True, True)]
    assert conds[Condition(True, True)].noise.std == STUDY_NOISE
    assert conds[Condition(True, True)].disturbance == conds[Condition(True)].disturbance
    assert list(robustness_conditions(exp)) == [Condition(False), Condition(True)]


def test_noise_adds_rows_and_leaves_the_four_conditions_as_they_are():
    exp = experiment_from_dict(_cfg())
    runs = pd.DataFrame({"controller": ["kanayama"], "seed": [1], "run_id": ["kanayama-s1"],
                         "kx": [1.0], "ky": [5.0], "ktheta": [2.0], "kp1": [1.0], "ki1": [0.0],
                         "kd1": [0.0], "kp2": [1.0], "ki2": [0.0], "kd2": [0.0]})
    plain = study(exp, runs, draws=2, seed=3)
    noisy = study(exp, runs, draws=2, seed=3, noise=True)
    assert not plain.noisy.any()
    pd.testing.assert_frame_equal(without_noise(noisy), plain)
    extra = noisy[noisy.noisy]
    assert len(extra) == len(plain[plain.disturbed]) and extra.disturbed.all()
    loud = plain[plain.disturbed].reset_index(drop=True)
    extra = extra.reset_index(drop=True)
    assert (extra[["m", "I", "d"]] == loud[["m", "I", "d"]]).all().all()  # the same plants
    assert not np.allclose(extra.chattering, loud.chattering)  # the noise reaches the loop
    assert "noisy" in summarize(noisy).columns and "noisy" not in summarize(plain).columns


# -- the verdict ---------------------------------------------------------------------------------

def _rob(controller, run, chattering, success, noisy_success=None):
    rows = []
    for noisy, succ in ((False, success), (True, noisy_success)):
        if succ is None:
            continue
        for k, (ch, ok) in enumerate(zip(chattering, succ, strict=True)):
            rows.append({"controller": controller, "run_id": run, "saturation": True,
                         "disturbed": True, "noisy": noisy, "draw": k, "chattering": ch,
                         "saturated_samples": 10, "n_samples": 100, "rms_e_pos": ch / 100,
                         "success": ok})
    return pd.DataFrame(rows)


def test_judge_names_the_deployable_controllers_and_the_best():
    exp = experiment_from_dict(_cfg({"min_success": 0.75, "max_median_chattering": 30.0,
                                     "max_chattering": 100.0, "min_validation": 0.5}))
    rob = pd.concat([
        _rob("afsmc", "afsmc-s1", [20.0, 25.0, 28.0, 90.0], [1, 1, 1, 0], [1, 1, 1, 1]),
        _rob("smc", "smc-s2", [10.0, 12.0, 11.0, 13.0], [1, 1, 1, 1], [1, 1, 1, 1]),
        _rob("kanayama", "kanayama-s1", [5.0, 35.0, 40.0, 40.0], [1, 1, 1, 1], [1, 1, 1, 1]),
        _rob("adhoc", "adhoc-s1", [1.0, 1.0, 1.0, 1.0], [1, 1, 1, 1])])  # no noisy rows
    rob["success"] = rob.success.astype(bool)
    val = pd.DataFrame({"run_id": ["afsmc-s1", "smc-s2", "smc-s2", "kanayama-s1", "adhoc-s1"],
                        "success": [True, True, False, True, True]})
    chosen = {"afsmc": "afsmc-s1", "smc": "smc-s2", "kanayama": "kanayama-s1",
              "adhoc": "adhoc-s1"}
    v = judge(exp, chosen, rob, val)
    # afsmc: 3 of 4 draws succeed (>= 0.75) and one chatters at 90 (<= 100)
    assert deployable(v) == ["afsmc", "smc"]
    k = v[(v.controller == "kanayama") & ~v.passed]
    assert list(k.criterion) == ["median chattering <="] and list(k.value) == [37.5]
    assert best(exp, v, rob) == "smc"  # the lower median RMS e_pos
    a = v[(v.controller == "adhoc") & ~v.passed]
    assert list(a.set) == ["saturated + disturbance + sensor noise"] and a.value.isna().all()
    assert judge(exp, chosen, None, None).passed.sum() == 0  # nothing measured: none passes


def test_a_tiny_tune_gets_its_verdict_and_section(tmp_path, capsys):
    exp = experiment_from_dict(_cfg(DEPLOY, validation=SCEN[:1]))
    tune_experiment(exp, tmp_path, progress=False, n_jobs=1)
    folder = tmp_path / "dep"
    _, verdict, first = judge_folder(folder)
    assert verdict.value.isna().sum() == 6  # no robustness table yet: 2 successes, 4 stats
    assert first is None
    # [deploy] asks for the noise rows; a 0.3 s horizon needs a loose tolerance to succeed
    assert cli.main(["robustness", "--results", str(folder), "--draws", "2", "--n-jobs", "1",
                     "--success-tol", "10", "--no-progress"]) == 0
    assert "best deployable: kanayama" in capsys.readouterr().out
    assert pd.read_parquet(folder / "robustness.parquet").noisy.any()
    _, verdict, first = judge_folder(folder)
    assert not verdict.value.isna().any() and first == "kanayama"
    assert verdict_lines(verdict, first)[-1] == "best deployable: kanayama"
    assert judge_folder(folder, experiment_from_dict(_cfg()))[1:] == (None, None)
    assert find_folders(tmp_path) == [folder]
    part = section_deploy(folder, tmp_path / "report")
    assert "The best deployable controller is kanayama" in part.text
    assert set(part.tables) == {"deploy_dep"}
    # tuned again for longer: the same run, other gains; the old robustness table judges
    # nothing (before, it judged the new gains by the old gains' draws)
    again = experiment_from_dict(_cfg(DEPLOY, validation=SCEN[:1],
                                      ga={"population": 4, "generations": 3}))
    tune_experiment(again, tmp_path, progress=False, n_jobs=1, force=True)
    _, verdict, first = judge_folder(folder)
    assert verdict.value.isna().sum() == 6 and first is None  # only validation measured
