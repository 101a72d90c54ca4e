"""Section 4: the peak wheel torque each gain set needs against tau_max, and what is left of
the tracking when the plant enforces the limit."""

from __future__ import annotations

from dataclasses import replace

import pandas as pd

from ..figures.robustness import percent_label
from ..markdown import Part, Section, fmt
from ..results import Setup


def share_text(share: float) -> str:
    """A share of samples as a percentage: whole percent, except that a share strictly
    between 0 and 1 never reads '0%' or '100%' (13 of 9,300 samples: '0.1%')."""
    pct = 100.0 * share
    if pct in (0.0, 100.0) or 1.0 <= pct <= 99.0:
        return f"{pct:.0f}%"
    return f"{percent_label(pct)}%"


def section_feasibility(setup: Setup, sets: list[tuple[str, str, object]],
                        tuned_rows: list[dict], *,
                        labels: dict | None = None, thesis: bool = True) -> Part:
    """Table 4: the peak wheel torque each gain set needs against tau_max.

    Parameters
    ----------
    sets : [(label, controller, {scenario: SimResult})] — runs simulated here, on ``setup``
    tuned_rows : [{gains, controller, scenario, plant limits τ, peak |τ| [N m], saturated share,
        diverged}] — from metrics.parquet
    thesis : whether the robot is the thesis's (Table 3.1), whose motors set τ_max
    """
    sec = Section(scenario_labels=labels or {})
    tau_max = setup.plant.tau_max
    rows = []
    for label, ctrl, res in sets:
        for name, r in res.items():
            m = r.metrics
            rows.append({"gains": label, "controller": ctrl, "scenario": name,
                         "plant limits τ": bool(r.params["plant"]["saturation"]),
                         "peak |τ| [N m]": m["max_abs_tau"],
                         "saturated share": m["saturated_samples"] / max(m["n_samples"], 1),
                         "diverged": bool(m["diverged"])})
    rows += tuned_rows
    df = pd.DataFrame(rows)
    df["peak / τ_max"] = df["peak |τ| [N m]"] / tau_max
    df["feasible"] = df["peak |τ| [N m]"] <= tau_max
    sec.h(2, "4. Feasibility: peak wheel torque against τ_max")
    nfeas = int(df["feasible"].sum())
    t52 = df.loc[(df["gains"] == "Table 5.2") & ~df["diverged"], "peak / τ_max"]
    tuned = df.loc[df["gains"].str.startswith("tuned") & ~df["diverged"], "peak / τ_max"]
    txt = (f"Table 3.1 limits each wheel to τ_max = {tau_max:g} N m (4 A through the gear); the "
           f"thesis reports no torque. " if thesis else
           f"The experiment's robot limits each wheel to τ_max = {tau_max:g} N m. ")
    txt += (f"{nfeas} of the {len(df)} simulations below (gain sets × scenarios) stay "
            f"within τ_max. ")
    if len(t52):
        txt += (f"The Table 5.2 gains ask for {fmt(t52.min())}–{fmt(t52.max())} × τ_max on "
                f"these scenarios")
        if t52.min() > 1:
            txt += (f": with m = {setup.nominal.m:g} kg the responses behind Tables 5.3–5.6 "
                    f"need far more torque than the thesis's motors give (section 4.1 shows what "
                    f"is left of them under the limit)")
        txt += ". "
    if len(tuned):
        txt += (f"The tuned runs ask for {fmt(tuned.median())} × τ_max (median over runs and "
                f"scenarios; range {fmt(tuned.min())}–{fmt(tuned.max())}).")
    sec.p(txt)
    sec.p("peak |τ| is the larger *commanded* wheel torque (before any limit), what the control "
          "law asks for. Where the plant limits τ, the applied torque is clipped to τ_max and the "
          "cell also gives the share of samples at the limit. 'div.': the run diverged; the "
          "number is its last finite demand.")

    def cell(v, d, lim, sh):
        text = fmt(v) + (" (div.)" if d else "")
        return text + (f" ({share_text(sh)} sat.)" if lim and not d else "")

    cells = df.assign(cell=[cell(*a) for a in zip(df["peak |τ| [N m]"], df["diverged"],
                                                  df["plant limits τ"], df["saturated share"],
                                                  strict=True)])
    pivot = cells.pivot(index=["gains", "controller", "plant limits τ"], columns="scenario",
                        values="cell")
    order = list(dict.fromkeys(df["scenario"]))
    keys = list(dict.fromkeys(zip(df["gains"], df["controller"], df["plant limits τ"],
                                  strict=True)))
    pivot = pivot.loc[keys, order].reset_index()
    pivot.columns.name = None
    sec.table("feasibility", df, pivot)
    return sec.part()


def section_saturation(setup: Setup, gain_sets: list[tuple[str, str, object]],
                       sims, *, labels: dict | None = None) -> Part:
    """With the torque limit switched on in the plant: how much tracking is left (``sims``:
    :class:`pipeline.report_data.Simulations`)."""
    sec = Section(scenario_labels=labels or {})
    tau_max = setup.plant.tau_max
    rows = []
    for label, ctrl, gains in gain_sets:
        for aw in ("none", "clamp"):
            opts = replace(setup.options, anti_windup=aw)
            res = sims.simulate_set(ctrl, gains, setup, options=opts,
                               plant_changes={"saturation": True, "tau_max": tau_max},
                               columns=())
            for name, r in res.items():
                rows.append({"gains": label, "anti-windup": aw, "scenario": name,
                             "RMS e_pos [m]": r.metrics["rms_e_pos"],
                             "final e_pos [m]": r.metrics["final_e_pos"],
                             "ITAE": r.metrics["itae"],
                             "saturated share": r.metrics["saturated_samples"]
                             / max(r.metrics["n_samples"], 1),
                             "diverged": bool(r.metrics["diverged"])})
    df = pd.DataFrame(rows)
    sec.h(3, "4.1 The same gains with the torque limit in the plant")
    sec.p(f"Measured effect of the limit: the gains with |τ| ≤ {tau_max:g} N m enforced "
          f"in the plant, without anti-windup and with conditional integration ('clamp'). "
          f"'saturated share': samples with a wheel at the limit.")
    sec.table("saturation", df)
    return sec.part()

