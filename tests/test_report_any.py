"""`twmr report` on experiments that are not the thesis's: a thesis robot with d = 0, one
controller and one scenario on a circle of another radius (the thesis's gains apply, its
reported numbers do not), and a robot of its own on waypoints (neither applies), each a tiny
tune (population 4, 1 generation, T <= 0.5 s) built into a report."""

from __future__ import annotations

import pandas as pd
import pytest

from pipeline import cli
from pipeline.config import experiment_from_dict
from pipeline.report.results import Setup
from pipeline.report.thesis import THESIS_REPORTED, thesis_applies, thesis_reported
from pipeline.report_data import make_report
from pipeline.tune import summary, tune_experiment

GA = {"population": 4, "generations": 1}
# the thesis's robot (Table 3.1) with the centre of mass on the axle, as in Appendix A1
D0 = {"name": "d0", "controllers": ["afsmc"], "seeds": [1], "ga": GA,
      "robot": {"nominal": {"d": 0.0}},
      "scenarios": [{"trajectory": "circle", "q0": [0.0, 0.0, 0.0], "T": 0.3,
                     "path": {"radius": 1.0}}]}
KOBUKI = {"m": 2.4, "I": 0.0372, "d": 0.0, "r": 0.035, "L": 0.115}  # experiments/custom_robot
POINTS = [[0.0, 0.0], [0.8, 0.0], [1.5, 0.4], [1.8, 1.1]]
OWN = {"name": "own", "controllers": ["afsmc", "kanayama"], "seeds": [1], "ga": GA,
       "robot": {"nominal": KOBUKI, "plant": {"saturation": True, "tau_max": 1.0}},
       "scenarios": [{"trajectory": "waypoints", "name": "corridor", "T": 0.5,
                      "path": {"points": POINTS, "v_max": 0.5, "a_max": 1.0}}]}


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """Both experiments tuned into one results folder, and the own robot's alone in
    another (a user's folder): {name: TuneResult}, the root."""
    root = tmp_path_factory.mktemp("any_report")
    out = {}
    for d in (D0, OWN):
        out[d["name"]] = tune_experiment(experiment_from_dict(d, f"{d['name']}.toml"),
                                         root / "results", n_jobs=1, progress=False)
    (root / "mine").mkdir()
    (root / "mine" / "own").symlink_to(root / "results" / "own", target_is_directory=True)
    return out, root


@pytest.fixture(scope="module")
def d0_report(tuned):
    """The report with d0 as its main experiment (and own beside it)."""
    _, root = tuned
    return make_report(root / "results", root / "d0_report", log=lambda _: None, main="d0")


@pytest.fixture(scope="module")
def own_report(tuned):
    """`twmr report --results mine --out r` with no --config: what a user types."""
    _, root = tuned
    assert cli.main(["report", "--results", str(root / "mine"), "--out",
                     str(root / "own_report")]) == 0
    return root / "own_report"


def _setup(**scenario) -> Setup:
    return Setup.from_config({"name": "x", "scenarios": [{"q0": [0.0, 0.0, 0.0], "T": 0.3,
                                                          **scenario}]})


def test_thesis_numbers_key_on_the_built_in_path_with_its_defaults():
    (sc,) = _setup(trajectory="line").scenarios
    assert thesis_reported(sc) is THESIS_REPORTED[("line", (0.0, 0.0, 0.0))]
    for other in ({"trajectory": "line", "path": {"speed": 2.0}},
                  {"trajectory": "eight", "path": {"period": 30.0}},
                  {"trajectory": "circle", "path": {"radius": 1.0}},
                  {"trajectory": "waypoints", "path": {"points": POINTS, "v_max": 0.5}}):
        (sc,) = _setup(**other).scenarios
        assert thesis_reported(sc) == {}, other


def test_the_thesis_applies_to_its_robot_with_any_limits_or_d_and_to_no_other():
    d0 = Setup.from_config(D0)
    assert thesis_applies(d0)
    assert thesis_applies(Setup.from_config({**D0, "robot": {"plant": {"saturation": True}}}))
    assert not thesis_applies(Setup.from_config(OWN))
    # only the plant differs: the thesis's gains were not tuned for that robot either
    assert not thesis_applies(Setup.from_config({**D0, "robot": {"plant": {"m": 60.0}}}))


def test_the_tune_summary_shows_the_thesis_gains_only_for_the_thesis_robot(tuned):
    results, _ = tuned
    assert "thesis_gains" in summary(results["d0"])
    own = summary(results["own"])
    assert "thesis_gains" not in own and "afsmc" in own and "kanayama" in own


def test_d0_one_controller_one_scenario_on_another_circle(d0_report):
    """The reproduction notes run with d = 0 (one row set where the robot's d is 0); the
    thesis's gains are simulated, its reported numbers are nowhere (no such path)."""
    text = (d0_report / "README.md").read_text(encoding="utf-8")
    assert text.startswith("# twmr report: the thesis's AFSMC/SMC comparison, reproduced")
    assert "## 5. Reproduction notes" in text and "the robot's own d is 0" in text
    notes_d = pd.read_csv(d0_report / "tables" / "notes_d.csv")
    assert set(notes_d["d [m]"]) == {0.0} and len(notes_d) == 1
    track = pd.read_csv(d0_report / "tables" / "tracking.csv")
    rms = track[track["key"] == "rms_e_pos"]
    assert "thesis_reported" not in track and rms["thesis_gains_here"].notna().all()
    assert "thesis reported" not in text and "Table 5.2 gains, simulated here" in text
    assert not (d0_report / "figures" / "thesis_reported_vs_here.png").exists()
    # the other experiment (not the thesis's robot) gets no thesis fitness
    ctl = pd.read_csv(d0_report / "tables" / "controllers.csv").set_index("controller")
    assert ctl.loc["afsmc (d0)", "thesis gains"] > 0
    assert ctl.loc[["afsmc (own)", "kanayama"], "thesis gains"].isna().all()


def test_a_users_robot_is_reported_from_its_metadata_alone(tuned, own_report):
    """No --config: the experiment comes from the results' own tables, nothing is tuned into
    the folder, and nothing of the thesis appears: no thesis column, no Table heading."""
    _, root = tuned
    assert sorted(p.name for p in (root / "mine").iterdir()) == ["own", "report_data"]
    text = (own_report / "README.md").read_text(encoding="utf-8")
    assert text.startswith("# twmr report: tuned controllers of experiment own")
    heads = [ln for ln in text.splitlines() if ln.startswith("## ")]
    assert heads[:3] == ["## Headline: RMS e_pos [m] per scenario", "## 1. Gains",
                         "## 2. Tracking"]
    assert "Table 5.2 gains" not in text and "thesis reported" not in text
    assert "thesis gains:" not in text and "| corridor |" in text
    assert "(Figs 5." not in text and "dashed red" not in text  # no thesis figure or line
    for csv in (own_report / "tables").glob("*.csv"):
        cols = list(pd.read_csv(csv, nrows=0).columns)
        assert not [c for c in cols if c.startswith("thesis")], (csv.name, cols)
    assert not (own_report / "data").exists()  # not even empty: nothing of the thesis's
    assert "notes_d" not in {p.stem for p in (own_report / "tables").glob("*.csv")}


@pytest.mark.parametrize("extra, match", [
    (["--tune"], "--tune needs --config"),
    (["--results-is-the-experiment"], "is one experiment's folder"),
])
def test_report_refuses_what_it_cannot_do_in_one_line(tuned, tmp_path, capsys, extra, match):
    _, root = tuned
    results = root / "mine"
    if extra == ["--results-is-the-experiment"]:
        results, extra = results / "own", []
    with pytest.raises(SystemExit) as exc:
        cli.main(["report", "--results", str(results), "--out", str(tmp_path / "r"), *extra])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert match in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r").exists()
