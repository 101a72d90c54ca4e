"""The honest-figure helpers of the report: off-scale values are marked and listed,
torque ticks do not crowd, bar labels never round to 100 %, the thesis's reported numbers sit
beside ours, the eight runs a full lap."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from pipeline.report.figures import fitness as fitness_figures
from pipeline.report.figures import robustness as robustness_figures
from pipeline.report.figures import runs as run_figures
from pipeline.report.figures.fitness import by_metric, carried_median
from pipeline.report.figures.robustness import percent_label
from pipeline.report.figures.runs import (
    NOTHING_OFF_SCALE,
    OFF_SCALE_TITLE,
    _mark_off_scale,
    _off_scale_key,
    _torque_axis,
    off_scale,
    velocities_torques,
)
from pipeline.report.figures.style import colours, subplots
from pipeline.report.figures.thesis import REPORTED
from pipeline.report.results import Setup
from pipeline.report.sections.figures import (
    EIGHT_PERIOD,
    _full_lap_eight,
    _quiet_label,
    reported_frame,
)
from pipeline.report.thesis import THESIS_REPORTED
from pipeline.report_data import Simulations, simulate_set
from twmr_core import THESIS_GAINS


def _texts(ax) -> list[str]:
    return [t.get_text() for t in ax.texts]


def test_off_scale_values_are_marked_and_listed_with_their_value():
    t = np.linspace(0.0, 1.0, 101)
    v = np.sin(t)
    v[3] = -91.25  # a spike far below the axis
    runs = {"a": pd.DataFrame({"t": t, "v": v, "v_c": np.sin(t)})}
    found = off_scale(runs, ("v", "v_c"), -1.0, 1.0)
    assert found == [("a", "v", "min", -91.25, 0.03)]  # v_c stays inside the axis
    fig, (ax, note) = subplots(2, 1, figsize=(4, 4))
    ax.plot(t, v)
    ax.set_ylim(-1.0, 1.0)
    entries = _mark_off_scale(ax, found, {"a": "tab:blue"}, "m/s")
    leg = _off_scale_key(note, entries)
    texts = [x.get_text() for x in leg.get_texts()]
    assert texts == ["v min -91.25 m/s, t = 0.03 s"]
    assert "▲ above / ▼ below" in leg.get_title().get_text()
    assert ax.get_ylim() == (-1.0, 1.0)  # the axis is not stretched
    markers = [ln for ln in ax.lines if ln.get_marker() == "v"]
    assert len(markers) == 1 and markers[0].get_ydata()[0] == -1.0


def test_nothing_off_scale_says_so():
    t = np.linspace(0.0, 1.0, 11)
    runs = {"a": pd.DataFrame({"t": t, "v": t, "v_c": t})}
    assert off_scale(runs, ("v", "v_c"), -2.0, 2.0) == []
    fig, note = subplots(figsize=(4, 1))
    assert _off_scale_key(note, []) is None
    assert _texts(note) == [NOTHING_OFF_SCALE]


def _run_frame(t, spike: float, seed: int) -> pd.DataFrame:
    """A run of every column the run figures draw, with spikes of ``spike``
    in the speeds and their commands (off any sensible axis)."""
    rng = np.random.default_rng(seed)
    base = np.sin(t) + 0.1 * rng.standard_normal(t.size)
    df = pd.DataFrame({"t": t, "x": t, "y": base, "x_ref": t, "y_ref": np.sin(t)})
    for c in ("v", "v_c", "omega", "omega_c"):
        col = base.copy()
        col[5 + seed] = spike * (seed + 1.37)
        col[40 + seed] = -spike * (seed + 2.11)
        df[c] = col
    df["v_ref"], df["omega_ref"] = np.sin(t), np.cos(t)
    for c in ("e_x", "e_y", "e_theta", "e_pos"):
        df[c] = np.abs(base)
    for side in ("r", "l"):
        df[f"tau_{side}"] = 30.0 * base
        df[f"tau_{side}_cmd"] = 3000.0 * base
    return df


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def _saved(monkeypatch, module) -> list:
    """The Figures ``module``'s figure functions save from now on (they return only paths)."""
    figs, save = [], module.save
    monkeypatch.setattr(module, "save", lambda fig, path: figs.append(fig) or save(fig, path))
    return figs


def test_velocities_torques_keeps_every_key_inside_the_figure_and_apart(tmp_path, monkeypatch):
    """Five runs, each off scale above and below in v, v_c, ω and ω_c (40 entries): the
    off-scale key and the legend lie inside the figure, no two entries overlap, and the key
    covers no panel."""
    t = np.linspace(0.0, 5.0, 200)
    labels = [f"tuned AFSMC, experiment number {i} (seed {i})" for i in range(5)]
    runs = {lab: _run_frame(t, 50.0, i) for i, lab in enumerate(labels)}
    col = colours(labels)
    figs = _saved(monkeypatch, run_figures)
    velocities_torques(runs, "title", tmp_path / "vt.png", 20.45, col=col)
    fig = figs[0]
    fig.canvas.draw()  # at the figure's own dpi (savefig drew at DPI)
    renderer = fig.canvas.get_renderer()
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend()] + fig.legends
    assert len(legends) == 2
    key = next(leg for leg in legends if leg.get_title().get_text() == OFF_SCALE_TITLE)
    assert len(key.get_texts()) == len(runs) * 4 * 2  # min and max of v, v_c, ω, ω_c
    for leg in legends:
        box = leg.get_window_extent(renderer)
        assert box.x0 >= 0 and box.x1 <= fig.bbox.width and box.y0 >= 0
    boxes = [x.get_window_extent(renderer) for x in key.get_texts()]
    assert not any(_overlap(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    panels = [ax for ax in fig.axes if ax.axison]
    assert len(panels) == 4
    kbox = key.get_window_extent(renderer)
    assert not any(_overlap(kbox, ax.get_tightbbox(renderer)) for ax in panels)
    # each entry in its run's colour
    assert {x.get_color() for x in key.get_texts()} == set(col.values())


def test_torque_ticks_skip_decades_closer_than_ten_tau_max():
    fig, ax = subplots(figsize=(4, 3))
    ax.plot([0, 1], [-3000.0, 2969.0])
    _torque_axis(ax, 20.45)
    ticks = [t for t in ax.get_yticks() if t > 0]
    assert ticks[0] == 20.45 and ticks[1] == 1000.0  # no 100 next to 20.45
    assert max(ticks) >= 2969.0


@pytest.mark.parametrize("v, text", [(100.0, "100"), (0.0, "0"), (99.9, "99.9"),
                                     (99.8, "99.8"), (99.96, "99.96"), (0.04, "0.04"),
                                     (54.25, "54.2"), (100 - 1e-9, ">99.9999")])
def test_percent_labels_never_round_to_the_bounds(v, text):
    assert percent_label(v) == text


def test_reported_frame_puts_each_reported_number_beside_ours():
    setup = Setup.from_config(None)  # the thesis experiment's scenarios
    sims = simulate_set("afsmc", THESIS_GAINS["afsmc"], setup)
    labels = {sc.name: sc.name for sc in setup.scenarios}
    df = reported_frame(setup, labels, [("here", sims)])
    rep = df[df.source == REPORTED]
    n_reported = sum(len(v) - 1 for v in THESIS_REPORTED.values())  # minus 'source'
    assert len(rep) == n_reported and len(df) == 2 * n_reported
    sc = setup.scenarios[1]  # line [2, 1, pi/2]: Table 5.4
    row = df[(df.scenario == sc.name) & (df.metric == "rms_e_pos")].set_index("source")
    assert row.loc[REPORTED, "value"] == 0.1018
    assert row.loc["here", "value"] == sims[sc.name].metrics["rms_e_pos"]


def test_the_eight_runs_one_full_lap():
    setup = Setup.from_config(None)
    lap, quiet = _full_lap_eight(setup, "afsmc", "thesis", [], {sc.name: sc.name
                                                                for sc in setup.scenarios},
                                 sims=Simulations())
    assert len(lap) == 2 and quiet == {}  # the two eight scenarios, neither disturbed
    for runs in lap.values():
        df = runs["thesis"]
        assert df["t"].iloc[-1] >= EIGHT_PERIOD - 1e-9
        # one lap: the reference comes back to its start
        assert math.hypot(df["x_ref"].iloc[-1] - df["x_ref"].iloc[0],
                          df["y_ref"].iloc[-1] - df["y_ref"].iloc[0]) < 1e-2


def test_the_full_lap_runs_each_tuned_set_on_its_own_experiments_plant(monkeypatch):
    """A set tuned with the torque limit keeps it on its full lap; the thesis's gains keep the
    main experiment's ideal actuators."""
    from pipeline.report.sections import figures

    # the lap keeps the columns its figure draws; this test reads the torques too
    monkeypatch.setattr(figures, "_LAP_COLUMNS", (*figures._LAP_COLUMNS, "tau_r", "tau_l"))
    setup = Setup.from_config(None)
    limited = replace(setup, scenarios=tuple(
        replace(sc, T=0.05, plant=(sc.plant or setup.nominal).replace(saturation=True))
        for sc in setup.scenarios))
    tuned = simulate_set("afsmc", THESIS_GAINS["afsmc"], limited)
    lap, _ = _full_lap_eight(setup, "afsmc", "thesis", [("limited", tuned)],
                             {sc.name: sc.name for sc in setup.scenarios}, {"limited": limited},
                             Simulations())
    tau_max = setup.nominal.tau_max
    for runs in lap.values():
        assert runs["limited"]["t"].iloc[-1] >= EIGHT_PERIOD - 1e-9
        applied = runs["limited"][["tau_r", "tau_l"]].abs().to_numpy().max()
        assert applied <= tau_max + 1e-12
        # the Table 5.2 gains need far more than tau_max without the limit (SPEC §12)
        assert runs["thesis"][["tau_r", "tau_l"]].abs().to_numpy().max() > 10 * tau_max


def test_a_disturbed_experiment_runs_its_full_lap_without_its_disturbance_and_says_so():
    """real_robot's scenarios carry a disturbance sampled for 5 s: its gains still get a full
    lap of every eight, without the disturbance, under a label that says so."""
    setup = Setup.from_config(None)
    push = np.full((2 * 50 + 1, 2), 5.0)  # [N], [N m]
    disturbed = replace(setup, scenarios=tuple(
        replace(sc, T=0.05, disturbance=push) for sc in setup.scenarios))
    tuned = simulate_set("afsmc", THESIS_GAINS["afsmc"], disturbed)
    lap, quiet = _full_lap_eight(setup, "afsmc", "thesis", [("robot", tuned)],
                                 {sc.name: sc.name for sc in setup.scenarios},
                                 {"robot": disturbed}, Simulations())
    shown = "robot, lap without its disturbance"
    assert quiet == {shown: "robot"}
    assert len(lap) == 2
    for runs in lap.values():
        assert set(runs) == {"thesis", shown}
        assert runs[shown]["t"].iloc[-1] >= EIGHT_PERIOD - 1e-9
        # without a disturbance, the gains on the same plant retrace the thesis's run
        np.testing.assert_array_equal(runs[shown]["x"], runs["thesis"]["x"])
    noisy = replace(setup.scenarios[0], T=0.05, noise=np.zeros((51, 5)))
    assert _quiet_label("robot", [noisy]) == "robot, lap without its measurement noise"


def _lines_of(ax) -> dict:
    return {ln.get_label(): ln.get_color() for ln in ax.lines
            if not ln.get_label().startswith("_")}


def test_a_label_keeps_its_colour_in_a_figure_that_leaves_another_out(tmp_path, monkeypatch):
    """The report's colour map goes to every run figure: a panel (or figure) without the
    first label draws the others in their own colours, not shifted up the palette."""
    t = np.linspace(0.0, 1.0, 60)
    labels = ["thesis", "best", "robot", "saturated"]
    col = colours(labels)
    frame = _run_frame(t, 0.0, 0)
    figs = _saved(monkeypatch, run_figures)
    run_figures.xy_paths({"all": dict.fromkeys(labels, frame),
                          "some": dict.fromkeys(labels[1:], frame)}, tmp_path / "a.png",
                         col=col)
    run_figures.xy_paths({"lap": {"thesis": frame, "saturated": frame}}, tmp_path / "b.png",
                         col=col)
    run_figures.errors({"best": frame, "saturated": frame}, "e", tmp_path / "c.png", col=col)
    for fig in figs:
        for ax in fig.axes:
            for lab, c in _lines_of(ax).items():
                if lab in col:
                    assert c == col[lab], (lab, c)
    assert _lines_of(figs[1].axes[0])["saturated"] == col["saturated"] != col["robot"]


def _gens(rows) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=["controller", "seed", "gen", "best", "diverged"])


def test_the_median_best_so_far_never_rises_when_a_run_stops_earlier():
    """As in the trial's JADE panel: only seed 1 has a last generation, its best so far is
    the worst; the median of that generation is not seed 1's alone."""
    rows = []
    for seed, vals in ((1, [30.0, 25.0, 20.0, 19.08]), (2, [20.0, 16.0, 15.06]),
                       (3, [18.0, 14.0, 12.0])):
        b = np.minimum.accumulate(vals)
        rows += [("smc", seed, g, v, False) for g, v in enumerate(b)]
    med, div = carried_median(_gens(rows))
    assert list(med.index) == [0, 1, 2, 3]
    assert (np.diff(med.to_numpy()) <= 0).all()
    assert med.iloc[-1] == 15.06  # median of 19.08 and the carried 15.06, 12.0
    assert not div.any()


def test_the_carried_median_keeps_the_diverged_flag_of_a_carried_run():
    rows = [("a", 1, 0, 1e12, True), ("a", 1, 1, 1e12, True), ("a", 2, 0, 1e12, True),
            ("a", 3, 0, 5.0, False), ("a", 3, 1, 4.0, False)]
    med, div = carried_median(_gens(rows))
    assert div.tolist() == [True, True]  # seed 2's penalty stays the median at gen 1


def test_fitness_of_two_metrics_never_shares_an_axis(tmp_path, monkeypatch):
    rows = []
    for ctrl, scale in (("itae afsmc", 1.0), ("itae smc", 10.0), ("rms afsmc", 0.1)):
        for seed in (1, 2):
            rows += [(ctrl, seed, g, scale * (5.0 - g + seed), False) for g in range(4)]
    gens = _gens(rows)
    gens["metric"] = gens["controller"].str.split().str[0].map(
        {"itae": "itae", "rms": "rms_e_pos"})
    assert by_metric(gens) == {"itae": ["itae afsmc", "itae smc"], "rms_e_pos": ["rms afsmc"]}
    figs = _saved(monkeypatch, fitness_figures)
    fitness_figures.convergence(gens, tmp_path / "c.png")
    axes = {ax.get_title(): ax for ax in figs[0].axes if ax.get_visible()}
    itae, itae2, rms = axes["ITAE AFSMC"], axes["ITAE SMC"], axes["RMS AFSMC"]
    # one metric's panels on the same limits (not shared: only a panel with a diverged value
    # gets the cut axis and its band)
    assert itae.get_ylim() == itae2.get_ylim() and itae.get_ylim() != rms.get_ylim()
    # a new row for the other metric, each row labelled with its metric and unit
    assert rms.get_subplotspec().rowspan.start > itae.get_subplotspec().rowspan.start
    assert itae.get_ylabel() == ("best so far, fitness: weighted Σ ITAE\n"
                                 "[m·s² + rad·s² + m·s + rad·s]")
    assert rms.get_ylabel() == "best so far, fitness: weighted Σ RMS_E_POS [m]"
    best = gens[gens["gen"] == 3].rename(columns={"best": "best_fitness"})
    fitness_figures.fitness_box(best, tmp_path / "b.png")
    box_axes = [ax for ax in figs[1].axes if ax.get_ylabel()]
    assert [ax.get_ylabel() for ax in box_axes] == [
        "best fitness: weighted Σ ITAE\n[m·s² + rad·s² + m·s + rad·s]",
        "best fitness: weighted Σ RMS_E_POS [m]"]
    assert not box_axes[0].get_shared_y_axes().joined(*box_axes)
    assert [len(ax.get_xticklabels()) for ax in box_axes] == [2, 1]


def test_the_count_above_a_robustness_axis_sits_above_its_top(tmp_path, monkeypatch):
    """Values above ``ymax`` are counted above the axis top, on a box, clear of the data and of
    the panel's title."""
    rng = np.random.default_rng(0)
    rows = [{"controller": "afsmc", "scenario": "eight", "scenario_index": 0,
             "saturation": sat, "disturbed": dist, "diverged": False,
             "max_abs_tau": v}
            for sat in (False, True) for dist in (False, True)
            for v in np.append(10.0 ** rng.uniform(3, 8.9, 40), 2e9)]
    figs = _saved(monkeypatch, robustness_figures)
    robustness_figures.boxes(pd.DataFrame(rows), "max_abs_tau", "max |τ|", "t",
                             tmp_path / "r.png", ymax=1e9)
    fig = figs[0]
    fig.canvas.draw()  # at the figure's own dpi (savefig drew at DPI)
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    marks = [a for a in ax.texts if a.get_text() == "1 ↑"]
    assert len(marks) == 4
    top = ax.get_window_extent(renderer).y1
    title = ax.title.get_window_extent(renderer)
    for m in marks:
        box = m.get_bbox_patch().get_window_extent(renderer)
        assert box.y0 >= top and not _overlap(box, title)


def test_a_fitness_axis_of_less_than_a_decade_below_the_cut_keeps_readable_ticks(tmp_path,
                                                                                   monkeypatch):
    """RMS e_pos sums of 3 to 8 m under a penalty band: more than the one decade tick."""
    rows = [("rms", seed, g, v, False) for seed, vals in ((1, [8.0, 5.0, 3.2]),
                                                          (2, [6.0, 4.0, 3.5]))
            for g, v in enumerate(vals)] + [("rms", 3, 0, 1e12, True)]
    figs = _saved(monkeypatch, fitness_figures)
    fitness_figures.convergence(_gens(rows), tmp_path / "c.png")
    ax = figs[0].axes[0]
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels[-1] == "diverged"
    below = [float(s) for s in labels[:-1]]
    assert len(below) >= 2 and min(below) <= 3.2 and max(below) >= 8.0


@pytest.mark.parametrize("vals", [[0.0705, 0.06, 0.0502],   # between 5 and 8 x 10^-2
                                  [0.058, 0.055, 0.052],    # inside 5 to 6 x 10^-2
                                  [0.9, 0.6, 0.45]])        # no 2, 3 or 5 twice
def test_a_fitness_axis_within_a_small_factor_labels_at_least_two_ticks(tmp_path, monkeypatch,
                                                                        vals):
    """A custom robot's fitness can span 0.05 to 0.07: a log axis with one or no labelled
    tick cannot be read, so every multiple of the decade, or round values, get labels."""
    rows = [("rms", 1, g, v, False) for g, v in enumerate(vals)]
    figs = _saved(monkeypatch, fitness_figures)
    fitness_figures.convergence(_gens(rows), tmp_path / "c.png")
    ax = figs[0].axes[0]
    lo, hi = ax.get_ylim()
    ticks = [(t, lab.get_text()) for t, lab in zip(ax.get_yticks(), ax.get_yticklabels(),
                                                     strict=True) if lab.get_text()]
    assert len(ticks) >= 2
    assert all(lo <= t <= hi and float(text) == pytest.approx(t) for t, text in ticks)


def test_the_runs_are_drawn_over_the_reference_each_with_its_own_dashes(tmp_path, monkeypatch):
    """A run that tracks the reference stays visible: the reference is a band under the runs,
    and two runs that lie on each other differ in their dashes."""
    t = np.linspace(0.0, 1.0, 60)
    frame = _run_frame(t, 0.0, 0)
    figs = _saved(monkeypatch, run_figures)
    run_figures.xy_paths({"s": {"a": frame, "b": frame}}, tmp_path / "xy.png")
    lines = {ln.get_label(): ln for ln in figs[0].axes[0].lines}
    ref = next(ln for lab, ln in lines.items() if lab.startswith("reference"))
    assert ref.get_zorder() < min(lines[k].get_zorder() for k in ("a", "b"))
    assert ref.get_linewidth() > lines["a"].get_linewidth()
    assert lines["a"].get_linestyle() != lines["b"].get_linestyle()


def test_the_torque_limit_band_takes_no_colour_of_a_gain_set(tmp_path, monkeypatch):
    from matplotlib.colors import to_rgb

    t = np.linspace(0.0, 1.0, 60)
    labels = [f"set {i}" for i in range(6)]
    figs = _saved(monkeypatch, run_figures)
    run_figures.velocities_torques({lab: _run_frame(t, 0.0, i) for i, lab in enumerate(labels)},
                                   "v", tmp_path / "v.png", 20.45)
    palette = {to_rgb(c) for c in colours(labels).values()}
    bands = [p for ax in figs[0].axes for p in ax.patches]
    assert bands and all(to_rgb(p.get_facecolor()[:3]) not in palette for p in bands)


def test_a_beta_that_stays_zero_is_named_not_hidden_under_the_others(tmp_path, monkeypatch):
    """Rules of very different size stay apart (a symmetric-log axis), and one that never
    leaves 0 is named in the title instead of drawn on the zero line."""
    t = np.linspace(0.0, 1.0, 50)
    df = pd.DataFrame({"t": t})
    for i in (1, 2):
        for j in range(1, 8):
            df[f"beta{i}_{j}"] = 0.0 if j in (4, 5) else (10.0 ** (j - 7)) * t
    figs = _saved(monkeypatch, run_figures)
    run_figures.betas({"line": df}, "b", tmp_path / "b.png")
    ax = figs[0].axes[0]
    assert [ln.get_label() for ln in ax.lines] == ["NB", "NM", "NS", "PM", "PB"]
    assert "0 throughout: ZE, PS" in ax.get_title()
    assert ax.get_yscale() == "symlog"
    # the smallest drawn rule (1e-6) lies in the linear part, the others on decades
    assert ax.yaxis.get_transform().linthresh == pytest.approx(1e-3)


def test_only_a_panel_with_a_diverged_value_gets_the_penalty_band(tmp_path, monkeypatch):
    rows = ([("ok", s, g, 5.0 - g, False) for s in (1, 2) for g in range(3)]
            + [("bad", s, g, 1e12 if g == 0 else 9.0 - g, g == 0) for s in (1, 2)
               for g in range(3)])
    figs = _saved(monkeypatch, fitness_figures)
    fitness_figures.convergence(_gens(rows), tmp_path / "c.png")
    axes = {ax.get_title(): ax for ax in figs[0].axes if ax.get_visible()}
    ticks = {k: [t.get_text() for t in ax.get_yticklabels()] for k, ax in axes.items()}
    assert ticks["BAD"][-1] == "diverged" and "diverged" not in ticks["OK"]
    assert not any("none in this panel" in t.get_text() for t in axes["OK"].texts)
    assert axes["OK"].get_ylim()[0] == axes["BAD"].get_ylim()[0]


def test_the_tradeoff_panels_share_their_axes(tmp_path, monkeypatch):
    """Two controllers whose torques are 300 times apart: one x axis shows the gap."""
    from pipeline.report.figures import real_robot as rr_figures

    pts = pd.DataFrame([{"controller": c, "kind": k, "feasible": True, "diverged": False,
                         "max_abs_tau": tau * f, "rms_e_pos": 3.0 + 0.1 * f}
                        for c, tau in (("afsmc", 3e5), ("kanayama", 1e3))
                        for k in ("population", "chosen") for f in (1.0, 1.5, 2.0)])
    figs = _saved(monkeypatch, rr_figures)
    rr_figures.tradeoff(pts, 20.45, tmp_path / "t.png")
    a, k = figs[0].axes[:2]
    assert a.get_xlim() == k.get_xlim() and a.get_ylim() == k.get_ylim()
    assert a.get_xlim()[0] < 1e3 and a.get_xlim()[1] > 6e5
    assert a.get_legend() is None and k.get_legend() is None  # one legend, under the panels


def test_the_diverged_counts_sit_under_a_robustness_axis(tmp_path, monkeypatch):
    """The 'n div.' counts go below the axis, where no τ_max line or box can lie."""
    rows = [{"controller": "afsmc", "scenario": "eight", "scenario_index": 0,
             "saturation": sat, "disturbed": dist, "diverged": i < 2,
             "max_abs_tau": 10.0 + i}
            for sat in (False, True) for dist in (False, True) for i in range(8)]
    figs = _saved(monkeypatch, robustness_figures)
    robustness_figures.boxes(pd.DataFrame(rows), "max_abs_tau", "max |τ|", "t",
                             tmp_path / "r.png", hline=20.45, hlabel="τ_max")
    fig = figs[0]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    counts = [a for a in ax.texts if a.get_text() == "2 div."]
    assert len(counts) == 4
    bottom = ax.get_window_extent(renderer).y0
    assert all(c.get_window_extent(renderer).y1 <= bottom + 0.5 for c in counts)


@pytest.mark.parametrize(("share", "text"), [(0.0, "0%"), (13 / 9300, "0.1%"), (0.37, "37%"),
                                             (0.994, "99.4%"), (1.0, "100%")])
def test_a_saturated_share_never_reads_0_or_100_unless_it_is(share, text):
    from pipeline.report.sections.feasibility import share_text

    assert share_text(share) == text
