"""`twmr report`: built end to end from a tiny tune (population 6, 3 generations, T = 0.3 s).

The tracking table is checked number by number against values recomputed here from the Parquet
files (metrics.parquet, trajectories.parquet of the tune; the report's own re-simulation of the
thesis's gains in data/thesis_gains_trajectories.parquet).
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

from pipeline import cli
from pipeline.errors import UserError
from pipeline.report import TABLES
from pipeline.report.divergence import quantile_diverged
from pipeline.report.markdown import Document, fmt, md_table
from pipeline.report.results import Setup, labelled_runs, load_results
from pipeline.report.sections.tuning import section_controllers
from pipeline.report.thesis import THESIS_ABSTRACT, THESIS_REPORTED, thesis_reported
from pipeline.report_data import fitness, make_report
from pipeline.storage import read_meta, write_table
from pipeline.tables import TUNE_TABLES, scenario_label
from twmr_core import GENE_NAMES, THESIS_GAINS, RobotParams
from twmr_core.metrics import metrics_from_series

EXPECTED_FIGURES = {"xy_paths.png", "membership.png", "ga_convergence.png", "fitness_box.png",
                    "beta_1.png", "beta_2.png", "thesis_reported_vs_here.png",
                    "xy_paths_eight_full_lap.png"} | {f"errors_{i}.png" for i in range(1, 5)} | {
                    f"velocities_torques_{i}.png" for i in range(1, 5)}


@pytest.fixture(scope="module")
def built(tiny_report):
    """No results yet: `twmr report --tune` runs the tune of --config first, then builds the
    report (the session's tests/tiny_report.py build, shared with the other report tests)."""
    return tiny_report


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
    for name in TABLES:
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
    assert (built / "results" / "tiny" / "runs.parquet").is_dir()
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
        rep = thesis_reported(next(s for s in Setup.from_config(None).scenarios
                                   if s.name == r["scenario"]))
        assert _same(r["thesis_reported"], rep.get(r["key"], float("nan")))
    # and the page shows exactly these numbers
    md = _md_table((out / "README.md").read_text(), "## 2. Tracking")
    assert len(md) - 1 == len(tab)
    for cells, (_, r) in zip(md[1:], tab.iterrows(), strict=True):
        assert cells[0] == r["scenario_label"]  # the page shows the readable label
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
    assert (feas["feasible"] == (feas["peak |τ| [N m]"] <= RobotParams().tau_max)).all()
    # SMC with Table 5.1 diverges from the two offset starts (a finding the notes must show)
    smc = pd.read_csv(out / "tables" / "notes_smc.csv")
    assert smc["diverged"].sum() == 2


def _single_files(folder):
    """Turn a tune's table set into the older layout (one file per table, no manifest), which
    a test may then edit as a tune caught between its writes would have left it."""
    for name in TUNE_TABLES:
        path = folder / f"{name}.parquet"
        df, meta = pd.read_parquet(path), read_meta(path)
        shutil.rmtree(path)
        write_table(df, path, meta)
    (folder / "manifest.json").unlink()
    shutil.rmtree(folder / ".current")


def test_failure_leaves_the_old_report_and_no_temp(built, tmp_path, monkeypatch):
    results = tmp_path / "results"
    shutil.copytree(built / "results", results)
    _single_files(results / "tiny")
    out = tmp_path / "report"
    out.mkdir()
    (out / "README.md").write_text("old report\n")
    # results that this code does not reproduce: the report refuses them
    met = pd.read_parquet(results / "tiny" / "metrics.parquet")
    met["itae"] *= 1.5
    met.to_parquet(results / "tiny" / "metrics.parquet")
    with pytest.raises(UserError, match="do not match"):
        make_report(results, out, log=lambda s: None)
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


def _spec_section_10() -> tuple[dict, str]:
    """The table of SPEC §10 (docs/SPEC.md, the thesis's RMS values) as {(trajectory, q0):
    {rms_e_x, rms_e_y, rms_e_theta, rms_e_pos}}, and the text of the section."""
    spec = (Path(__file__).resolve().parent.parent / "docs" / "SPEC.md").read_text()
    part = spec[spec.index("## 10."):spec.index("## 11.")]
    out = {}
    for line in part.splitlines():
        m = re.match(r"\| (line|eight), \[([^]]+)\] \|(.*)\|$", line)
        if m:
            q0 = tuple(math.pi / 2 if q.strip() == "π/2" else float(q) for q in
                       m.group(2).split(","))
            vals = [float(v) for v in m.group(3).split("|")]
            out[(m.group(1), q0)] = dict(zip(("rms_e_x", "rms_e_y", "rms_e_theta", "rms_e_pos"),
                                             vals, strict=True))
    return out, part


def test_thesis_numbers_are_the_specs():
    """THESIS_REPORTED holds exactly the RMS values of SPEC §10 (copied from Tables 5.3-5.6)
    for the four thesis starts, and the abstract's settling time and peak error."""
    table, text = _spec_section_10()
    assert len(table) == 4
    assert set(table) == set(THESIS_REPORTED)
    for key, vals in table.items():
        for metric, v in vals.items():
            assert THESIS_REPORTED[key][metric] == v, (key, metric)
    assert f"settling time of {THESIS_ABSTRACT['settling_time']:g} s" in text
    assert f"peak tracking error of {THESIS_ABSTRACT['peak_e_pos']:g} m" in text


def test_robustness_section_when_its_table_exists(built, tiny_robust_report):
    root, logged = tiny_robust_report
    out = root / "report"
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
    _single_files(dst)
    # a tune caught between its writes: smc-s2 is in runs.parquet but has no metrics yet
    met = pd.read_parquet(dst / "metrics.parquet")
    met[met["run_id"] != "smc-s2"].to_parquet(dst / "metrics.parquet")
    exp = load_results(dst)
    assert exp.left_out == ["smc-s2"]
    assert "smc-s2" not in set(exp.runs["run_id"]) and len(exp.runs) == 3


def test_robustness_boxes_mark_an_all_diverged_group(tmp_path, monkeypatch):
    """A condition where every run diverged gets no box (its metrics stop at the divergence)."""
    import matplotlib.axes

    from pipeline.report.figures.robustness import boxes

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
    out = boxes(best, "rms_e_pos", "RMS e_pos [m]", "t", tmp_path / "b.png")
    assert out.is_file()
    # boxes only for the ideal conditions (0, 1); 2 survivors of 6 are points, not a box
    assert sorted(boxed) == [0, 1]
    assert "all 6\ndiverged" in notes and "4 div." in notes


def test_runs_the_config_asks_for_but_never_ran_are_listed(built, tmp_path):
    """A batch killed before its last runs: the report names what is missing."""
    dst = tmp_path / "tiny"
    shutil.copytree(built / "results" / "tiny", dst)
    _single_files(dst)
    meta = read_meta(dst / "runs.parquet")
    runs = pd.read_parquet(dst / "runs.parquet")
    write_table(runs[runs["run_id"] != "smc-s2"], dst / "runs.parquet", meta)
    exp = load_results(dst)
    assert exp.left_out == ["smc-s2 (never run)"]


# --------------------------------------------------------------------------------------------
# The report's text is the golden one
# --------------------------------------------------------------------------------------------

# tests/data/report_tiny_main.md: README.md of the `built` fixture's config (tiny.toml),
# normalised by _normalise. A change of the page made on purpose regenerates it with
# `make golden` (pytest --regen-golden); the diff of the file is then the review of the change.
GOLDEN = Path(__file__).parent / "data" / "report_tiny_main.md"


def _normalise(text: str) -> str:
    """What differs between two builds of the same results: their folder, the git commit and
    the wall time per run."""
    text = re.sub(r"from the tune results under `[^`]*`",
                  "from the tune results under `<results>`", text)
    text = re.sub(r"git commit ([0-9a-f]{40}(-dirty)?|unknown)", "git commit <commit>", text)
    out, wall = [], False
    for line in text.splitlines():
        if line.startswith("|") and "wall per run [s]" in line:
            wall = True
        elif wall and line.startswith("| "):
            line = " | ".join(line.split(" | ")[:-1] + ["<wall> |"])
        elif not line.startswith("|"):
            wall = False
        out.append(line)
    return "\n".join(out) + "\n"


def test_report_text_is_the_golden_one(built, request):
    """Every line of README.md is the golden file's (the tune results are bit-identical, so
    are the numbers simulated from them); ``--regen-golden`` writes the file instead."""
    now = _normalise((built / "report" / "README.md").read_text(encoding="utf-8"))
    if request.config.getoption("--regen-golden"):
        GOLDEN.write_text(now, encoding="utf-8")
        pytest.skip(f"regenerated {GOLDEN}")
    assert now.splitlines() == GOLDEN.read_text(encoding="utf-8").splitlines()
    assert "simulated here" in now.split("## 6. Figures")[1]


def test_importing_the_report_keeps_the_users_matplotlib_backend():
    code = ("import matplotlib; matplotlib.use('svg'); import sys\n"
            "import pipeline.report, pipeline.report.figures.runs, "
            "pipeline.report.figures.fitness, pipeline.report.figures.robustness\n"
            "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["svg", "False"]


# --------------------------------------------------------------------------------------------
# Divergence: by the flags, not by the size of the fitness
# --------------------------------------------------------------------------------------------


def test_quantile_diverged_follows_numpys_interpolation():
    f, d = [1.0, 2.0, 3.0, 1e12], [False, False, False, True]
    assert not quantile_diverged(f, d, 0.5)            # between 2 and 3
    assert quantile_diverged(f, d, 1.0) and not quantile_diverged(f, d, 0.0)
    assert quantile_diverged(f, d, 0.75)               # between 3 and the diverged one
    assert quantile_diverged([1.0, 5e9], [False, True], 0.5)  # half diverged: the median is
    assert not quantile_diverged([], [], 0.5)


def test_a_small_weight_does_not_hide_a_divergence(built, tmp_path):
    """With weights of 1e-3 a diverged scenario adds 1e9, far below the penalty 1e12: the old
    0.5 * penalty test called that finite. The flag says it diverged (SMC with Table 5.1
    diverges from the two offset starts), and the report marks it."""
    rs = load_results(built / "results" / "tiny")
    cfg = {**rs.config, "fitness": {**rs.config["fitness"], "weights": [1e-3] * 4}}
    f, diverged = fitness(Setup.from_config(cfg).config, "smc", THESIS_GAINS["smc"])
    assert diverged and 1e9 <= f < 0.5 * rs.setup.options.penalty
    f_af, div_af = fitness(Setup.from_config(cfg).config, "afsmc", THESIS_GAINS["afsmc"])
    assert not div_af and f_af < 1.0
    doc = Document(tmp_path)
    doc.add(section_controllers([rs], labelled_runs([rs]),
                                {"smc": (f, diverged), "afsmc": (f_af, div_af)}))
    rows = {r[0]: r for r in _md_table(doc.text(), "## 3.")[1:]}
    assert rows["smc"][8].endswith("(≥ penalty)") and rows["smc"][9] == "—"
    assert "penalty" not in rows["afsmc"][8]
    # the runs' own flags come from evaluations.parquet: a tiny tune's best runs all converge
    ev = pd.read_parquet(built / "results" / "tiny" / "evaluations.parquet")
    assert not rs.runs["best_diverged"].any() and ev["diverged"].any()


def test_every_csv_with_scenarios_names_them_readably(built):
    """Each report table keyed by scenario carries the readable label next to the key, as the
    tune tables do; the page shows only the label."""
    labels = {sc.name: scenario_label(str(sc.trajectory), sc.q0)
              for sc in Setup.from_config(None).scenarios}
    keyed = 0
    for path in sorted((built / "report" / "tables").glob("*.csv")):
        df = pd.read_csv(path)
        if "scenario" not in df.columns or not df["scenario"].isin(list(labels)).any():
            continue
        keyed += 1
        assert list(df.columns).index("scenario_label") == list(df.columns).index("scenario") + 1
        assert (df["scenario_label"] == df["scenario"].map(labels)).all(), path.name
    assert keyed >= 5
    assert "line [2, 1, π/2]" in set(labels.values())
    page = (built / "report" / "README.md").read_text(encoding="utf-8")
    assert "line [2, 1, 1.571]" not in page and "line [2, 1, π/2]" in page


def test_the_report_tunes_nothing_unasked_and_simulates_nothing_twice(built, tmp_path, capsys):
    """Without --tune a missing main experiment is reported as missing, never tuned into the
    results folder; the first report of the results (the fixture's) simulated every run it
    shows and kept it in results/report_data, and a second report reads them all from there
    and gives the same tables."""
    assert "0 simulation tables read" in (built / "report.log").read_text(encoding="utf-8")
    results = tmp_path / "results"
    shutil.copytree(built / "results", results)
    argv = ["report", "--results", str(results), "--config", "experiments/thesis.toml"]
    assert cli.main([*argv, "--out", str(tmp_path / "b")]) == 0
    second = capsys.readouterr().err
    assert "reporting tiny only" in second and ", 0 simulated" in second
    assert sorted(p.name for p in results.iterdir()) == ["report_data", "tiny"]
    first = sorted((built / "report" / "tables").glob("*.csv"))
    assert first and [p.name for p in first] == sorted(
        p.name for p in (tmp_path / "b" / "tables").glob("*.csv"))
    for csv in first:
        assert csv.read_bytes() == (tmp_path / "b" / "tables" / csv.name).read_bytes()


def test_a_report_of_unchanged_results_is_the_kept_build_and_any_change_rebuilds(
        built, tmp_path, capsys):
    results = tmp_path / "results"
    shutil.copytree(built / "results", results)
    argv = ["report", "--results", str(results)]
    assert cli.main([*argv, "--out", str(tmp_path / "a")]) == 0
    assert "simulation tables read" in capsys.readouterr().err  # built
    assert cli.main([*argv, "--out", str(tmp_path / "b")]) == 0
    assert "reused" in capsys.readouterr().err
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*"))
    assert files == sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*"))
    for rel in files:
        if (tmp_path / "a" / rel).is_file():
            assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes()
    # a file of the results changes: a new build (its simulations still read from the store)
    (results / "tiny" / "notes.txt").write_text("a note\n")
    assert cli.main([*argv, "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "reused" not in err and ", 0 simulated" in err
    assert len(list((results / "report_data" / "builds").iterdir())) == 1  # the newest only


def test_the_report_folder_is_readable_by_others(built):
    """It is built in a tempfile.mkdtemp folder (0700) and renamed into place."""
    assert (built / "report").stat().st_mode & 0o777 == 0o755


@pytest.mark.parametrize("holds", [{".git/HEAD": "ref\n", "main.py": "code\n"},
                                   {"README.md": "# my project\n"},
                                   {"figures/a.png": "x", "notes.txt": "keep me\n"},
                                   {"data/field_log.csv": "precious\n"}])
def test_a_report_never_replaces_a_folder_that_is_not_a_report(built, tmp_path, capsys, holds,
                                                                monkeypatch):
    """The report replaces its --out as a whole: a folder of the user's own is refused, in one
    line and before any work, and keeps every file."""
    out = tmp_path / "mine"
    for name, text in holds.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text)
    monkeypatch.setattr("pipeline.report_data.make_report",
                        lambda *a, **k: pytest.fail("the report was built"))
    with pytest.raises(SystemExit) as exc:
        cli.main(["report", "--results", str(built / "results"), "--out", str(out),
                  "--no-store"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "not a report" in err and len(err.splitlines()) == 1
    assert {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()} == set(holds)
    assert all((out / n).read_text() == t for n, t in holds.items())


def test_a_report_into_the_working_folder_is_refused_before_any_work(built, tmp_path, capsys,
                                                                     monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        cli.main(["report", "--results", str(built / "results"), "--out", "."])
    assert exc.value.code == 2
    assert "working folder" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_an_earlier_report_is_recognised_by_its_title():
    from pipeline.report.sections.overview import OWN_ROBOT_TITLE, TITLE
    from pipeline.writer import REPORT_HEADING

    assert f"# {TITLE}".startswith(REPORT_HEADING)
    assert f"# {OWN_ROBOT_TITLE}".startswith(REPORT_HEADING)


def test_a_robustness_table_of_other_gains_is_left_out_and_named(tiny_robust_report, tmp_path):
    """A tune run again (or resumed) after `twmr robustness` leaves a table of gains the runs
    no longer hold: the report says so instead of showing it as theirs."""
    import json

    import pyarrow.parquet as pq

    from pipeline.report.sections.robustness import section_robustness
    from pipeline.robustness import stale_reason

    results = tmp_path / "results"
    shutil.copytree(tiny_robust_report[0] / "results", results)
    path = results / "tiny" / "robustness.parquet"
    assert stale_reason(path) is None
    current = section_robustness(results, tmp_path / "a").text
    assert "out of date" not in current and "### Experiment `tiny`" in current
    table = pq.read_table(path)
    meta = json.loads(table.schema.metadata[b"twmr"])
    rid = next(iter(meta["robustness"]["gains"]))
    meta["robustness"]["gains"][rid]["genes"][0] += 1.0  # what another tune's gains look like
    pq.write_table(table.replace_schema_metadata({b"twmr": json.dumps(meta).encode()}), path)
    assert stale_reason(path) == f"the gains of run {rid} changed since it was computed"
    text = section_robustness(results, tmp_path / "b").text
    assert "### Experiment `tiny` (out of date)" in text and f"run {rid}" in text
    assert "twmr robustness --results" in text and "success" not in text.lower()


def test_an_earlier_report_opened_in_a_file_browser_is_still_replaced(built, tmp_path):
    """What Finder or Jupyter leaves in a folder is not the user's work."""
    out = tmp_path / "r"
    shutil.copytree(built / "report", out)
    (out / ".DS_Store").write_text("x")
    (out / ".ipynb_checkpoints").mkdir()
    from pipeline.writer import replaced_folder

    assert replaced_folder(out, "--out", built / "results") == out

