"""The honest-figure helpers of the report (issue 13): off-scale values are marked and listed,
torque ticks do not crowd, bar labels never round to 100 %, the thesis's reported numbers sit
beside ours, the eight runs a full lap."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from pipeline.report.figures.robustness import percent_label
from pipeline.report.figures.runs import _off_scale, _torque_axis
from pipeline.report.figures.style import subplots
from pipeline.report.figures.thesis import REPORTED
from pipeline.report.results import Setup
from pipeline.report.sections.figures import EIGHT_PERIOD, _full_lap_eight, reported_frame
from pipeline.report.simulations import simulate_set
from pipeline.report.thesis import THESIS_REPORTED
from twmr_core import THESIS_GAINS


def _texts(ax) -> list[str]:
    return [t.get_text() for t in ax.texts]


def test_off_scale_values_are_marked_and_listed_with_their_value():
    t = np.linspace(0.0, 1.0, 101)
    v = np.sin(t)
    v[3] = -91.25  # a spike far below the axis
    runs = {"a": pd.DataFrame({"t": t, "v": v, "v_c": np.sin(t)})}
    fig, (ax, note) = subplots(2, 1, figsize=(4, 4))
    ax.plot(t, v)
    ax.set_ylim(-1.0, 1.0)
    _off_scale(ax, note, runs, ("v", "v_c"), {"a": "tab:blue"}, "m/s")
    texts = _texts(note)
    assert any("v min -91.25 m/s, t = 0.03 s" in s for s in texts)
    assert not any("v_c" in s for s in texts)  # v_c stays inside the axis
    assert ax.get_ylim() == (-1.0, 1.0)  # the axis is not stretched
    markers = [ln for ln in ax.lines if ln.get_marker() == "v"]
    assert len(markers) == 1 and markers[0].get_ydata()[0] == -1.0


def test_nothing_off_scale_says_so():
    t = np.linspace(0.0, 1.0, 11)
    runs = {"a": pd.DataFrame({"t": t, "v": t, "v_c": t})}
    fig, (ax, note) = subplots(2, 1, figsize=(4, 4))
    ax.set_ylim(-2.0, 2.0)
    _off_scale(ax, note, runs, ("v", "v_c"), {"a": "k"}, "m/s")
    assert _texts(note) == ["no value off scale above"]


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
    lap = _full_lap_eight(setup, "afsmc", "thesis", [], {sc.name: sc.name
                                                         for sc in setup.scenarios})
    assert len(lap) == 2  # the two eight scenarios
    for runs in lap.values():
        df = runs["thesis"]
        assert df["t"].iloc[-1] >= EIGHT_PERIOD - 1e-9
        # one lap: the reference comes back to its start
        assert math.hypot(df["x_ref"].iloc[-1] - df["x_ref"].iloc[0],
                          df["y_ref"].iloc[-1] - df["y_ref"].iloc[0]) < 1e-2


def test_the_full_lap_runs_each_tuned_set_on_its_own_experiments_plant():
    """A set tuned with the torque limit keeps it on its full lap; the thesis's gains keep the
    main experiment's ideal actuators."""
    setup = Setup.from_config(None)
    limited = replace(setup, scenarios=tuple(
        replace(sc, T=0.05, plant=(sc.plant or setup.nominal).replace(saturation=True))
        for sc in setup.scenarios))
    tuned = simulate_set("afsmc", THESIS_GAINS["afsmc"], limited)
    lap = _full_lap_eight(setup, "afsmc", "thesis", [("limited", tuned)],
                          {sc.name: sc.name for sc in setup.scenarios}, {"limited": limited})
    tau_max = setup.nominal.tau_max
    for runs in lap.values():
        assert runs["limited"]["t"].iloc[-1] >= EIGHT_PERIOD - 1e-9
        applied = runs["limited"][["tau_r", "tau_l"]].abs().to_numpy().max()
        assert applied <= tau_max + 1e-12
        # the Table 5.2 gains need far more than tau_max without the limit (SPEC §12)
        assert runs["thesis"][["tau_r", "tau_l"]].abs().to_numpy().max() > 10 * tau_max
