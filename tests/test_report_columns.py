"""The data dictionary of the report's tables folder (tables/COLUMNS.csv and README.md): every
column of every CSV the report writes is described, from one registry."""

from __future__ import annotations

import pandas as pd
import pytest
from test_report import _config

from pipeline import cli
from pipeline.report.build import TABLES
from pipeline.report.columns import DICTIONARY, dictionary, entry
from pipeline.tables import COLUMNS


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The tiny tune of tests/test_report.py with a robustness study, and its report."""
    root = tmp_path_factory.mktemp("columns")
    results = root / "results"
    assert cli.main(["tune", "--config", str(_config(root / "tiny.toml")), "--out", str(results),
                     "--n-jobs", "1", "--no-progress"]) == 0
    assert cli.main(["robustness", "--results", str(results / "tiny"), "--draws", "2",
                     "--n-jobs", "1"]) == 0
    assert cli.main(["report", "--results", str(results), "--out", str(root / "report"),
                     "--no-tune"]) == 0
    return root / "report" / "tables"


def test_every_column_of_every_csv_is_described(report):
    written = {p.stem: list(pd.read_csv(p, nrows=0).columns) for p in report.glob("*.csv")}
    assert set(TABLES) | {DICTIONARY, "robustness_tiny_summary",
                          "robustness_tiny_scenarios"} <= set(written)
    d = pd.read_csv(report / f"{DICTIONARY}.csv", keep_default_na=False)
    assert list(d.columns) == written[DICTIONARY]
    described = set(zip(d["table"], d["column"], strict=True))
    pairs = {(t, c) for t, cols in written.items() for c in cols}
    assert described == pairs  # each column once, nothing made up
    assert len(d) == len(described)
    assert (d["description"] != "").all(), d[d["description"] == ""]
    # a column with an empty cell in this build says what the empty cell means
    for t, cols in written.items():
        df = pd.read_csv(report / f"{t}.csv")
        for c in cols:
            if df[c].isna().any():
                row = d[(d["table"] == t) & (d["column"] == c)].iloc[0]
                assert row["empty_means"], (t, c)
    page = (report / "README.md").read_text(encoding="utf-8")
    assert all(f"## {t}.csv" in page for t in written)


def test_the_dictionary_reuses_the_tables_registry_and_derives_the_statistics(report):
    d = pd.read_csv(report / f"{DICTIONARY}.csv", keep_default_na=False).set_index(
        ["table", "column"])
    best = d.loc[("controllers_best_run", "rms_e_pos")]
    assert (best["unit"], best["description"]) == (COLUMNS["rms_e_pos"].unit,
                                                   COLUMNS["rms_e_pos"].description)
    assert d.loc[("controllers_best_run", "max_abs_tau"), "unit"] == "N m"
    assert "never settled" in d.loc[("controllers_best_run", "settling_time"), "empty_means"]
    p90 = d.loc[("robustness_tiny_summary", "p90_max_abs_tau")]
    assert p90["unit"] == "N m"
    assert p90["description"].startswith("90th percentile")
    assert p90["description"].endswith(COLUMNS["max_abs_tau"].description)
    rate = d.loc[("robustness_tiny_summary", "success_rate"), "description"]
    assert "fraction in [0, 1]" in rate
    # a report column named after a metric has the metric's unit
    assert d.loc[("saturation", "RMS e_pos [m]"), "unit"] == "m"


def test_controllers_flags_the_thesis_gains_fitness_that_holds_the_penalty(report):
    ctl = pd.read_csv(report / "controllers.csv").set_index("controller")
    assert ctl["thesis gains diverged"].dtype == bool
    # the tiny experiment's SMC thesis gains diverge (section 5.5), its AFSMC's do not
    assert ctl.loc["smc", "thesis gains diverged"] and ctl.loc["smc", "thesis gains"] >= 1e12
    assert not ctl.loc["afsmc", "thesis gains diverged"] and ctl.loc["afsmc",
                                                                     "thesis gains"] < 1e12
    assert pd.isna(ctl.loc["smc", "thesis / median"])


def test_entries_of_columns_no_registry_knows_are_left_empty_for_the_test_to_catch():
    assert entry("gains", "no such column").description == ""
    assert entry("robustness_x_summary", "median_no_such").description == ""
    # the same name, two tables, two meanings
    assert entry("gains", "median").unit == "see gene"
    assert entry("controllers", "median").description.startswith("median of the runs' best")
    d = dictionary({"tracking": ["thesis_best_gains_here"],
                    "real_robot_validation_scenarios": ["afsmc final e_pos [m]",
                                                        "kanayama diverged"]})
    assert (d["description"] != "").all() and list(d["unit"])[1:] == ["m", ""]
    assert entry("real_robot_validation_scenarios", "afsmc").description == ""
