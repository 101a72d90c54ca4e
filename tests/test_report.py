"""`twmr report`: built end to end from a tiny tune (population 6, 3 generations, T = 0.3 s).

The tracking table is checked number by number against values recomputed here from the Parquet
files (metrics.parquet, trajectories.parquet of the tune; the report's own re-simulation of the
thesis's gains in data/thesis_gains_trajectories.parquet).
"""

from __future__ import annotations

import math
import re
import shutil

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

from pipeline import cli, report
from pipeline.report import THESIS_REPORTED, fmt, md_table
from pipeline.storage import read_meta, write_table
from twmr_core import GENE_NAMES, THESIS_GAINS
from twmr_core.metrics import metrics_from_series

TINY = """
name = "tiny"
controllers = ["afsmc", "smc"]
seeds = [1, 2]
{scenarios}
[ga]
population = 6
generations = 3
"""
STARTS = (("line", "[0.0, 0.0, 0.0]"), ("line", "[2.0, 1.0, 1.5707963267948966]"),
          ("eight", "[0.0, 0.0, 0.0]"), ("eight", "[1.0, 2.0, 1.5707963267948966]"))
EXPECTED_FIGURES = {"xy_paths.png", "membership.png", "ga_convergence.png", "fitness_box.png",
                    "beta_1.png", "beta_2.png"} | {f"errors_{i}.png" for i in range(1, 5)} | {
                    f"velocities_torques_{i}.png" for i in range(1, 5)}


def _config(path):
    sc = "".join(f'\n[[scenarios]]\ntrajectory = "{t}"\nq0 = {q}\nT = 0.3\n' for t, q in STARTS)
    path.write_text(TINY.format(scenarios=sc))
    return path


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """No results yet: `twmr report` runs the tune of --config first, then builds the report."""
    root = tmp_path_factory.mktemp("report")
    cfg = _config(root / "tiny.toml")
    rc = cli.main(["report", "--results", str(root / "results"), "--out", str(root / "report"),
                   "--config", str(cfg), "--n-jobs", "1"])
    assert rc == 0
    return root


def _md_table(text: str, heading: str) -> list[list[str]]:
    """The first Markdown table after ``heading``, as rows of cells (header first)."""
    part = text[text.index(heading):]
    lines = [ln for ln in part.splitlines() if ln.startswith("|")]
    start = part.splitlines().index(lines[0])
    rows = []
    for ln in part.splitlines()[start:]:
        if not ln.startswith("|"):
            break
        cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", ln)[1:-1]]
        rows.append(cells)
    return [rows[0]] + rows[2:]


def test_every_table_and_figure_exists(built):
    out = built / "report"
    text = (out / "README.md").read_text()
    for name in report.TABLES:
        assert (out / "tables" / f"{name}.csv").is_file(), name
        assert f"(tables/{name}.csv)" in text, name
    figs = re.findall(r"\]\((figures/[^)]+\.png)\)", text)
    assert {f.split("/")[-1] for f in figs} == EXPECTED_FIGURES
    for f in figs:
        assert (out / f).is_file(), f
    for link in re.findall(r"\]\(((?:tables|figures)/[^)]+)\)", text):
        assert (out / link).is_file(), link
    assert (out / "headline.md").read_text().count("\n|") >= 5
    # the tune ran into --results, and no temporary folder is left next to the report
    assert (built / "results" / "tiny" / "runs.parquet").is_file()
    assert [p.name for p in built.iterdir() if p.name.startswith(".")] == []


def test_figures_are_not_blank(built):
    for png in (built / "report" / "figures").glob("*.png"):
        img = mpimg.imread(png)[..., :3]
        assert img.shape[0] > 300 and img.shape[1] > 400, png.name
        # drawn content: real variation, and a fair share of pixels that are not background
        assert img.std() > 0.05, png.name
        nonwhite = np.mean(np.any(img < 0.9, axis=-1))
        assert nonwhite > 0.02, (png.name, nonwhite)


def _best_afsmc(results):
    runs = pd.read_parquet(results / "runs.parquet")
    runs = runs[runs["controller"] == "afsmc"]
    return runs.loc[runs["best_fitness"].idxmin()]


def _recompute(df: pd.DataFrame, tau_cols) -> dict:
    dt = float(df["t"].iloc[1] - df["t"].iloc[0])
    out = metrics_from_series(df, dt)
    out["max_abs_tau"] = float(np.max(np.abs(df[list(tau_cols)].to_numpy())))
    return out


def _same(a, b, rtol=1e-9):
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return math.isclose(a, b, rel_tol=rtol, abs_tol=1e-12)


def test_tracking_table_equals_the_parquet_files(built):
    out, results = built / "report", built / "results" / "tiny"
    tab = pd.read_csv(out / "tables" / "tracking.csv")
    best = _best_afsmc(results)
    met = pd.read_parquet(results / "metrics.parquet")
    met = met[met["run_id"] == best["run_id"]].set_index("scenario")
    traj = pd.read_parquet(results / "trajectories.parquet")
    thesis = pd.read_parquet(out / "data" / "thesis_gains_trajectories.parquet")
    thesis = thesis[thesis["gains"] == "Table 5.2 afsmc"]
    assert set(tab["scenario"]) == set(met.index) and len(tab) == 8 * len(met)
    checked = 0
    for scen, rows in tab.groupby("scenario"):
        tuned = _recompute(traj[(traj["run_id"] == best["run_id"]) & (traj["scenario"] == scen)]
                           .reset_index(drop=True), ("tau_r", "tau_l"))
        th = _recompute(thesis[thesis["scenario"] == scen].reset_index(drop=True),
                        ("tau_r_cmd", "tau_l_cmd"))
        for _, r in rows.iterrows():
            key = r["key"]
            assert _same(r["tuned_gains_here"], float(met.loc[scen, key]), 1e-12), (scen, key)
            assert _same(r["tuned_gains_here"], tuned[key]), (scen, key)
            assert _same(r["thesis_gains_here"], th[key]), (scen, key)
            checked += 3
    assert checked == 3 * len(tab)
    # the thesis column is the one place the thesis's numbers come from
    for _, r in tab.iterrows():
        rep = report.thesis_reported(next(s for s in report.Setup.from_config(None).scenarios
                                          if s.name == r["scenario"]))
        assert _same(r["thesis_reported"], rep.get(r["key"], float("nan")))
    # and the page shows exactly these numbers
    md = _md_table((out / "README.md").read_text(), "## 2. Tracking")
    assert len(md) - 1 == len(tab)
    for cells, (_, r) in zip(md[1:], tab.iterrows(), strict=True):
        assert cells[0] == r["scenario"]
        assert cells[4] == fmt(r["thesis_gains_here"]) and cells[5] == fmt(r["tuned_gains_here"])
        assert cells[3] == ("—" if math.isnan(r["thesis_reported"]) else fmt(r["thesis_reported"]))


def test_ga_tables_equal_the_runs(built):
    out, results = built / "report", built / "results" / "tiny"
    runs = pd.read_parquet(results / "runs.parquet")
    ctl = pd.read_csv(out / "tables" / "controllers.csv").set_index("controller")
    gains = pd.read_csv(out / "tables" / "gains.csv")
    for c, sub in runs.groupby("controller"):
        f = sub["best_fitness"].to_numpy()
        assert _same(ctl.loc[c, "median"], float(np.median(f)))
        assert _same(ctl.loc[c, "IQR"], float(np.subtract(*np.quantile(f, [0.75, 0.25]))))
        assert ctl.loc[c, "seeds"] == len(sub)
        g = gains[gains["controller"] == c].set_index("gene")
        assert list(g.index) == list(GENE_NAMES[c])
        for i, name in enumerate(GENE_NAMES[c]):
            assert _same(g.loc[name, "median"], float(sub[name].median()))
            assert _same(g.loc[name, "thesis"], THESIS_GAINS[c][i])
            v = sub[name].to_numpy()
            assert v.min() <= g.loc[name, "median"] <= v.max()
    feas = pd.read_csv(out / "tables" / "feasibility.csv")
    assert (feas["feasible"] == (feas["peak |τ| [N m]"] <= 20.45)).all()
    # SMC with Table 5.1 diverges from the two offset starts (a finding the notes must show)
    smc = pd.read_csv(out / "tables" / "notes_smc.csv")
    assert smc["diverged"].sum() == 2


def test_failure_leaves_the_old_report_and_no_temp(built, tmp_path, monkeypatch):
    results = tmp_path / "results"
    shutil.copytree(built / "results", results)
    out = tmp_path / "report"
    out.mkdir()
    (out / "README.md").write_text("old report\n")
    # results that this code does not reproduce: the report refuses them
    met = pd.read_parquet(results / "tiny" / "metrics.parquet")
    met["itae"] *= 1.5
    met.to_parquet(results / "tiny" / "metrics.parquet")
    with pytest.raises(cli.UserError, match="do not match"):
        report.build_report(results, out, log=lambda s: None)
    assert (out / "README.md").read_text() == "old report\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report", "results"]


def test_no_results_and_no_tune_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["report", "--results", str(tmp_path / "none"), "--out", str(tmp_path / "r"),
                  "--no-tune"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "no tune results" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_formatting_helpers():
    assert fmt(float("nan")) == "n/s" and fmt(None) == "—" and fmt(0.07488123) == "0.07488"
    assert fmt(26728.4) == "26728" and fmt(2.5e12) == "2.500e+12" and fmt(True) == "yes"
    table = md_table(pd.DataFrame({"max |τ|": [1.0], "n": [3]}))
    assert "max \\|τ\\|" in table and "| 1 | 3 |" in table
    # THESIS_REPORTED holds Tables 5.3-5.6 for the four thesis starts, e_pos >= e_x, e_y
    assert len(THESIS_REPORTED) == 4
    for vals in THESIS_REPORTED.values():
        assert vals["rms_e_pos"] >= max(vals["rms_e_x"], vals["rms_e_y"])
        assert vals["rms_e_pos"] ** 2 == pytest.approx(vals["rms_e_x"] ** 2 + vals["rms_e_y"] ** 2,
                                                       rel=0.1)


def test_robustness_section_when_its_table_exists(built, tmp_path):
    results = tmp_path / "results"
    shutil.copytree(built / "results", results)
    assert cli.main(["robustness", "--results", str(results / "tiny"), "--draws", "2",
                     "--n-jobs", "1"]) == 0
    logged = []
    out = report.build_report(results, tmp_path / "report", log=logged.append)
    text = (out / "README.md").read_text()
    assert "## 7. Robustness" in text
    assert "[7 robustness](#7-robustness)" in text.split("\n## ")[0]  # in the contents line
    # the count printed is the count written
    n_csv, n_png = len(list((out / "tables").glob("*.csv"))), len(list(
        (out / "figures").glob("*.png")))
    assert f"report: {n_csv} tables (CSV), {n_png} figures (PNG)" in logged
    figs = set(re.findall(r"\]\((figures/[^)]+\.png)\)", text))
    assert len(figs) > len(EXPECTED_FIGURES)
    assert all((out / f).is_file() for f in figs)
    # without the table there is no such section (the main fixture's report)
    plain = (built / "report" / "README.md").read_text()
    assert "## 7. Robustness" not in plain and "#7-robustness" not in plain
    # each experiment's line names its plant
    assert "- experiment `tiny`: afsmc, smc; 2 seeds; ideal actuators" in plain


def test_unfinished_runs_are_left_out_and_listed(built, tmp_path):
    src = built / "results" / "tiny"
    dst = tmp_path / "tiny"
    shutil.copytree(src, dst)
    # a tune caught between its writes: smc-s2 is in runs.parquet but has no metrics yet
    met = pd.read_parquet(dst / "metrics.parquet")
    met[met["run_id"] != "smc-s2"].to_parquet(dst / "metrics.parquet")
    exp = report.load_experiment(dst)
    assert exp.left_out == ["smc-s2"]
    assert "smc-s2" not in set(exp.runs["run_id"]) and len(exp.runs) == 3


def test_robustness_boxes_mark_an_all_diverged_group(tmp_path, monkeypatch):
    """A condition where every run diverged gets no box (its metrics stop at the divergence)."""
    import matplotlib.axes

    from pipeline import report_robustness as rr

    rows = []
    for sat in (False, True):
        for dist in (False, True):
            for draw in range(6):
                # saturated, undisturbed: all diverged; saturated + disturbance: 2 survivors
                div = (sat and not dist) or (sat and dist and draw >= 2)
                rows.append({"controller": "smc", "saturation": sat, "disturbed": dist,
                             "scenario": "line", "scenario_index": 0, "draw": draw,
                             "diverged": div, "rms_e_pos": 0.1 + 0.01 * draw})
    best = pd.DataFrame(rows)
    boxed = []
    real = matplotlib.axes.Axes.boxplot

    def spy(self, data, *a, positions=None, **kw):
        boxed.extend(p for p, d in zip(positions, data, strict=True) if np.isfinite(d).any())
        return real(self, data, *a, positions=positions, **kw)

    notes = []
    real_note = matplotlib.axes.Axes.annotate

    def spy_note(self, text, *a, **kw):
        notes.append(text)
        return real_note(self, text, *a, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "boxplot", spy)
    monkeypatch.setattr(matplotlib.axes.Axes, "annotate", spy_note)
    out = rr._boxes(best, "rms_e_pos", "RMS e_pos [m]", "t", tmp_path / "b.png")
    assert out.is_file()
    # boxes only for the ideal conditions (0, 1); 2 survivors of 6 are points, not a box
    assert sorted(boxed) == [0, 1]
    assert "all 6\ndiverged" in notes and "4\ndiv." in notes


def test_runs_the_config_asks_for_but_never_ran_are_listed(built, tmp_path):
    """A batch killed before its last runs: the report names what is missing."""
    dst = tmp_path / "tiny"
    shutil.copytree(built / "results" / "tiny", dst)
    meta = read_meta(dst / "runs.parquet")
    runs = pd.read_parquet(dst / "runs.parquet")
    write_table(runs[runs["run_id"] != "smc-s2"], dst / "runs.parquet", meta)
    exp = report.load_experiment(dst)
    assert exp.left_out == ["smc-s2 (never run)"]
