"""Build the report: report/README.md with tables (each also as CSV) and PNG figures.

Reads the tune results under --results (results/<experiment>/{runs,generations,metrics,
trajectories}.parquet). When the main experiment (--config, the thesis's by default) has no
results there yet, it first runs `twmr tune --config FILE --out RESULTS`, unless --no-tune is
given. The main experiment's best AFSMC run fills the tracking table; every experiment found
is reported in the GA, feasibility and figure sections.

Beside the GA results, the report re-simulates the thesis's own gains (Tables 5.1, 5.2) and the
tuned gains on the experiment's scenarios, sets the numbers the thesis reports (SPEC §10) against
them, checks the torques against tau_max (Table 3.1), and measures the effect of every place where
the project had to decide something the thesis leaves open (SPEC §2, §3, §5, §6, §9).

The report is built in a temporary folder next to --out and renamed into place at the end, so an
error never leaves a half-written report.

example:
  twmr report --results results --out report
"""

from __future__ import annotations

import importlib
import math
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from twmr_core import (
    DEFAULT_GAINS,
    GENE_NAMES,
    THESIS_GAINS,
    ControllerOptions,
    RobotParams,
    Scenario,
    evaluate_batch,
    simulate,
)
from twmr_core.metrics import METRIC_UNITS

from . import figures
from .errors import UserError
from .storage import read_meta
from .study.objective import aggregate, fitness_scenarios, nominal_scenarios

DEFAULT_CONFIG = "experiments/thesis.toml"
CONTROLLER_ORDER = ("afsmc", "smc", "kanayama")  # the order of every per-controller listing
TABLES = ("gains", "tracking", "controllers", "controllers_best_run", "feasibility",
          "saturation", "notes_filter", "notes_d", "notes_bounds", "notes_smc")

# --------------------------------------------------------------------------------------------
# What the thesis reports. This is the ONE place where its numbers live.
#   RMS values: Tables 5.3 (line, [0, 0, 0]), 5.4 (line, [2, 1, pi/2]), 5.5 (eight, [0, 0, 0])
#   and 5.6 (eight, [1, 2, pi/2]) of the thesis, as copied in SPEC §10.
#   Peak e_pos, its time and the settling time: the text of §5.2.1.1 ("0.015 m peak value at
#   0.018 sec", "needs only about 0.18 sec") and §5.2.1.2 ("error peak value of 0.015 m at a
#   0.018 sec peak time"; "settling time of 0.1205 sec"). The thesis does not say how it
#   measures a settling time.
#   The abstract (and SPEC §10) gives 0.1203 s and a peak of 0.019 m without naming a scenario.
#   No torque is reported anywhere.
# --------------------------------------------------------------------------------------------
THESIS_REPORTED = {
    ("line", (0.0, 0.0, 0.0)): {
        "source": "Table 5.3; text of §5.2.1.1",
        "rms_e_x": 0.0007, "rms_e_y": 0.0006, "rms_e_theta": 0.059, "rms_e_pos": 0.0009,
        "peak_e_pos": 0.015, "peak_time": 0.018, "settling_time": 0.18},
    ("line", (2.0, 1.0, math.pi / 2)): {
        "source": "Table 5.4",
        "rms_e_x": 0.0746, "rms_e_y": 0.0694, "rms_e_theta": 0.3436, "rms_e_pos": 0.1018},
    ("eight", (0.0, 0.0, 0.0)): {
        "source": "Table 5.5; text of §5.2.1.2",
        "rms_e_x": 0.0002, "rms_e_y": 0.0025, "rms_e_theta": 0.0799, "rms_e_pos": 0.0025,
        "peak_e_pos": 0.015, "peak_time": 0.018},
    ("eight", (1.0, 2.0, math.pi / 2)): {
        "source": "Table 5.6; text of §5.2.1.2",
        "rms_e_x": 0.0439, "rms_e_y": 0.0372, "rms_e_theta": 0.0792, "rms_e_pos": 0.0596,
        "settling_time": 0.1205},
}
SPEC_11_ITAE = 3.85258152  # SPEC §11, the project's own check value (not a thesis number)
THESIS_ABSTRACT = {"settling_time": 0.1203, "peak_e_pos": 0.019}  # abstract, SPEC §10
# Table 4.2: 10 bounds for 11 genes.
THESIS_TABLE_4_2 = {"lb": (0,) * 10, "ub": (100, 1, 1, 100, 1, 1, 10, 10, 10, 10)}

TRACKING_METRICS = (
    ("rms_e_x", "RMS e_x", "m"), ("rms_e_y", "RMS e_y", "m"),
    ("rms_e_theta", "RMS e_θ", "rad"), ("rms_e_pos", "RMS e_pos", "m"),
    ("peak_e_pos", "peak e_pos", "m"), ("peak_time", "time of peak e_pos", "s"),
    ("settling_time", "settling time", "s"), ("max_abs_tau", "max |τ|", "N m"),
)


def add_arguments(p):
    p.add_argument("--results", default="results",
                   help="folder of the tune results, one subfolder per experiment "
                        "(default: results)")
    p.add_argument("--out", default="report", help="output folder (default: report)")
    p.add_argument("--config", default=DEFAULT_CONFIG,
                   help=f"the main experiment: tuned first when --results has no results for "
                        f"it (default: {DEFAULT_CONFIG})")
    p.add_argument("--n-jobs", type=int, default=2,
                   help="workers for that tune run (default: 2)")
    p.add_argument("--no-tune", action="store_true",
                   help="never tune: report what --results holds (fail if it holds nothing)")


# --------------------------------------------------------------------------------------------
# Reading the results
# --------------------------------------------------------------------------------------------

@dataclass
class Setup:
    """How an experiment simulates, rebuilt from its stored config (pipeline.config).

    Attributes
    ----------
    config : pipeline.config.Experiment — the validated experiment
    scenarios : tuple of Scenario — its nominal scenario set (plant, disturbance and noise as
        configured): the scenarios metrics.parquet and trajectories.parquet describe
    nominal : RobotParams — the controller's model
    options : ControllerOptions
    bounds : dict — {controller: {gene: (lo, hi)}} of the GA
    """

    config: object
    scenarios: tuple = ()
    nominal: RobotParams = field(default_factory=RobotParams)
    options: ControllerOptions = field(default_factory=ControllerOptions)
    bounds: dict = field(default_factory=dict)

    @classmethod
    def from_config(cls, config: dict | None, source: str = "<results>") -> Setup:
        from .config import experiment_from_dict

        exp = experiment_from_dict(dict(config or {"name": "thesis"}), source)
        bounds = {c: {g: (lo, hi) for g, lo, hi in b} for c, b in exp.bounds}
        return cls(exp, tuple(nominal_scenarios(exp)), exp.nominal, exp.options, bounds)

    @property
    def plant(self) -> RobotParams:
        return self.config.plant

    def fitness(self, controller: str, gains) -> float:
        """The GA's fitness of one gain vector (the experiment's metric, weights, penalty)."""
        met = evaluate_batch(controller, np.atleast_2d(gains), fitness_scenarios(self.config),
                             self.nominal, self.options)
        return float(aggregate(self.config, met)[0])


@dataclass
class Experiment:
    name: str
    path: Path
    config: dict
    runs: pd.DataFrame
    generations: pd.DataFrame
    metrics: pd.DataFrame
    setup: Setup
    left_out: list = field(default_factory=list)


def find_experiments(results: Path) -> list[Path]:
    """The experiment folders under ``results`` that hold a runs.parquet."""
    if not results.is_dir():
        return []
    return sorted(p.parent for p in results.glob("*/runs.parquet"))


def load_experiment(path: Path) -> Experiment:
    """Read an experiment's tables and rebuild its setup from the stored config.

    Only finished runs with metrics on every scenario are kept (a tune still running, or one
    interrupted, leaves others); the ones left out are listed in ``Experiment.left_out``.
    trajectories.parquet must exist but is not read: the report re-simulates the best runs
    and checks them against metrics.parquet.
    """
    tables = {}
    for name in ("runs", "generations", "metrics", "trajectories"):
        f = path / f"{name}.parquet"
        if not f.exists():
            raise UserError(f"{f} is missing: the experiment {path.name!r} is incomplete "
                            "(re-run twmr tune)")
        if name != "trajectories":
            tables[name] = pd.read_parquet(f)
    config = read_meta(path / "runs.parquet").get("config")
    if not config:
        raise UserError(f"{path / 'runs.parquet'} holds no experiment config in its metadata")
    try:
        setup = Setup.from_config(config, str(path / "runs.parquet"))
    except ValueError as exc:
        raise UserError(f"cannot rebuild the experiment of {path.name!r}: {exc}") from None
    runs, met = tables["runs"], tables["metrics"]
    n_scen = met.groupby("run_id")["scenario"].nunique()
    complete = set(n_scen[n_scen == len(setup.scenarios)].index) & set(
        tables["generations"]["run_id"])
    keep = runs["run_id"].isin(complete)
    if "finished" in runs:
        keep &= runs["finished"].astype(bool)
    left_out = runs.loc[~keep, "run_id"].tolist()
    # runs the config asks for that the tables do not hold at all (a batch killed before them)
    present = set(runs["run_id"])
    left_out += [f"{c}-s{sd} (never run)" for c in config.get("controllers", [])
                 for sd in config.get("seeds", []) if f"{c}-s{sd}" not in present]
    tables["runs"] = runs[keep].reset_index(drop=True)
    if tables["runs"].empty:
        raise UserError(f"the experiment {path.name!r} has no finished run yet "
                        f"({len(left_out)} unfinished)")
    return Experiment(path.name, path, config, setup=setup, left_out=left_out, **tables)


# --------------------------------------------------------------------------------------------
# Formatting
# --------------------------------------------------------------------------------------------

def fmt(v, digits: int = 4) -> str:
    """A number as the Markdown tables show it: 4 significant digits, '—' for missing, 'n/s'
    (not settled) for NaN."""
    if v is None or (isinstance(v, str) and not v):
        return "—"
    if isinstance(v, str):
        return v
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    v = float(v)
    if math.isnan(v):
        return "n/s"
    if math.isinf(v):
        return "∞"
    if v == 0:
        return "0"
    if abs(v) >= 1e6 or abs(v) < 1e-4:
        return f"{v:.{digits - 1}e}"
    if abs(v) >= 10 ** digits:
        return f"{v:.0f}"
    return f"{v:.{digits}g}"


def md_table(df: pd.DataFrame, formats: dict | None = None) -> str:
    """A DataFrame as a GitHub Markdown table (numbers through :func:`fmt`, '|' escaped)."""
    formats = formats or {}
    cols = list(df.columns)

    def cell(v, f):
        if f is not None:
            text = f(v)
        elif isinstance(v, (bool, np.bool_)):
            text = fmt(bool(v))
        elif isinstance(v, (int, np.integer)):
            text = str(int(v))
        elif isinstance(v, (float, np.floating)):
            text = fmt(v)
        elif v is None:
            text = "—"
        else:
            text = str(v)
        return text.replace("|", "\\|")

    lines = ["| " + " | ".join(str(c).replace("|", "\\|") for c in cols) + " |",
             "|" + "|".join("---" for _ in cols) + "|"]
    columns = [df[c].tolist() for c in cols]
    for i in range(len(df)):
        lines.append("| " + " | ".join(cell(columns[j][i], formats.get(c))
                                       for j, c in enumerate(cols)) + " |")
    return "\n".join(lines) + "\n"


def fmt_fitness(v, penalty: float) -> str:
    """A fitness; one at or above the divergence penalty says so instead of a huge number."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if float(v) >= 0.5 * penalty:
        return f"{fmt(v, 2)} (≥ penalty)"
    return fmt(v)


def _na_missing(v):
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt(v)


def scenario_key(sc: Scenario) -> tuple:
    traj = sc.trajectory if isinstance(sc.trajectory, str) else sc.trajectory.name
    return traj, tuple(round(q, 6) for q in sc.q0)


def thesis_reported(sc: Scenario) -> dict:
    """The thesis's reported numbers for the scenario with this trajectory and start, or {}."""
    key = scenario_key(sc)
    for (traj, q0), vals in THESIS_REPORTED.items():
        if traj == key[0] and np.allclose(q0, key[1], atol=1e-4):
            return vals
    return {}


# --------------------------------------------------------------------------------------------
# Simulations done by the report itself
# --------------------------------------------------------------------------------------------

def simulate_set(controller: str, gains, setup: Setup, *, nominal=None, options=None,
                 plant_changes: dict | None = None) -> dict:
    """One logged run per scenario: {scenario name: SimResult}."""
    out = {}
    nominal = nominal or setup.nominal
    for sc in setup.scenarios:
        if plant_changes:
            sc = replace(sc, plant=(sc.plant or nominal).replace(**plant_changes))
        out[sc.name] = simulate(controller, gains, sc, nominal=nominal,
                                options=options or setup.options)
    return out


def _log_frame(results: dict, label: str) -> pd.DataFrame:
    """The logs of a simulate_set as one long frame with a scenario column."""
    frames = []
    for name, res in results.items():
        df = res.to_pandas()
        df.insert(0, "scenario", name)
        df.insert(0, "gains", label)
        frames.append(df)
    return pd.concat(frames, ignore_index=True)


# --------------------------------------------------------------------------------------------
# The sections
# --------------------------------------------------------------------------------------------

@dataclass
class Report:
    """What the report collects before it is written: Markdown parts, tables, figures."""

    out: Path
    parts: list = field(default_factory=list)
    tables: dict = field(default_factory=dict)
    figures: list = field(default_factory=list)
    headline_md: str = ""

    def h(self, level: int, text: str):
        self.parts.append(f"{'#' * level} {text}\n")

    def p(self, text: str):
        self.parts.append(text.strip() + "\n")

    def table(self, name: str, df: pd.DataFrame, md: pd.DataFrame | None = None,
              formats: dict | None = None, caption: str | None = None):
        """Add a table: ``df`` goes to tables/<name>.csv, ``md`` (default ``df``) to the page."""
        path = self.out / "tables" / f"{name}.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(path, index=False)
        self.tables[name] = df
        if caption:
            self.p(caption)
        self.parts.append(md_table(df if md is None else md, formats))
        self.p(f"CSV: [tables/{name}.csv](tables/{name}.csv)")

    def figure(self, path: Path, caption: str):
        rel = Path(path).relative_to(self.out).as_posix()
        self.figures.append(rel)
        self.p(f"![{caption}]({rel})\n\n*{caption}*")

    def text(self) -> str:
        return "\n".join(self.parts)


def _primary(experiments: list[Experiment], main: str | None = None
             ) -> tuple[Experiment | None, str]:
    """The experiment and controller whose tuned gains the tracking table shows: the main
    experiment (default: named like the default config) if present, else the first; AFSMC (the
    thesis's controller) if it was tuned there, else the first controller."""
    if not experiments:
        return None, "afsmc"
    main = main or Path(DEFAULT_CONFIG).stem
    exp = next((e for e in experiments if e.name == main), experiments[0])
    ctrls = list(dict.fromkeys(exp.runs["controller"]))
    return exp, ("afsmc" if "afsmc" in ctrls else ctrls[0])


def best_run(exp: Experiment, controller: str) -> pd.Series:
    runs = exp.runs[exp.runs["controller"] == controller]
    return runs.loc[runs["best_fitness"].idxmin()]


def run_genes(exp: Experiment, run: pd.Series) -> np.ndarray:
    return run[list(GENE_NAMES[run["controller"]])].to_numpy(dtype=float)


def run_metrics(exp: Experiment, run_id) -> pd.DataFrame:
    """metrics.parquet rows of one run, in the experiment's scenario order."""
    met = exp.metrics[exp.metrics["run_id"] == run_id]
    order = {sc.name: i for i, sc in enumerate(exp.setup.scenarios)}
    return met.sort_values("scenario", key=lambda s: s.map(order)).reset_index(drop=True)


def section_tracking(rep: Report, setup: Setup, thesis_runs: dict, tuned: dict | None,
                     tuned_label: str, controller: str):
    """Table 2: the thesis's reported numbers, its gains simulated here, tuned gains here."""
    rows = []
    for sc in setup.scenarios:
        rep_vals = thesis_reported(sc)
        for key, label, unit in TRACKING_METRICS:
            row = {"scenario": sc.name, "metric": label, "unit": unit, "key": key,
                   "thesis_reported": rep_vals.get(key, np.nan),
                   "thesis_gains_here": thesis_runs[sc.name].metrics[key]}
            row["tuned_gains_here"] = (np.nan if tuned is None
                                       else float(tuned[sc.name][key]))
            rows.append(row)
    df = pd.DataFrame(rows)
    md = df.drop(columns="key").rename(columns={
        "thesis_reported": "thesis reported",
        "thesis_gains_here": f"Table {_table_no(controller)} gains, simulated here",
        "tuned_gains_here": f"{tuned_label}, simulated here"})
    md["thesis reported"] = [_na_missing(v) for v in df["thesis_reported"]]
    if tuned is None:
        md[f"{tuned_label}, simulated here"] = "— (no tune results)"
    T = setup.scenarios[0].T
    rep.h(2, "2. Tracking (Tables 5.3–5.6)")
    rep.p(f"{controller.upper()} on each scenario of the experiment (T = {T:g} s, "
          f"dt = {setup.scenarios[0].dt * 1e3:g} ms; {plant_text(setup)}). "
          f"*thesis reported*: SPEC §10 / the thesis's tables and text (T = 5 s; '—' where "
          f"the thesis gives no number); "
          f"the other two columns are simulated by this project. 'n/s': the error has not "
          f"settled (2 % of its peak or 1 mm) by the end of the run. max |τ| is the larger "
          f"commanded wheel torque.")
    rep.table("tracking", df, md)


def _table_no(controller: str) -> str:
    return {"afsmc": "5.2", "smc": "5.1"}.get(controller, "-")


# --------------------------------------------------------------------------------------------
# Reproduction notes: each measured here
# --------------------------------------------------------------------------------------------

def _npid_roots(kp: float, kd: float, dt: float) -> float:
    """Largest root modulus of z^2 - (1 - dt Kp - Kd) z - Kd (SPEC §6, unfiltered D)."""
    return float(np.max(np.abs(np.roots([1.0, -(1.0 - dt * kp - kd), -kd]))))


def section_notes(rep: Report, setup: Setup, thesis_runs: dict,
                  experiments: list[Experiment]):
    rep.h(2, "5. Reproduction notes")
    rep.p("Each place where the thesis is ambiguous, inconsistent or would not run as printed, "
          "what the project does instead (SPEC) and, where it can be measured, the effect. "
          "All runs below use the Table 5.2 (AFSMC) or 5.1 (SMC) gains on the experiment's "
          "scenarios unless stated.")
    g_af = THESIS_GAINS["afsmc"]
    sc = setup.scenarios
    dt = sc[0].dt

    # §6: filtered derivative
    rep.h(3, "5.1 Derivative of the NPID: filtered, not a plain difference (SPEC §6)")
    rows = []
    for nf in (100.0, 300.0, 1e3, 1e4, 1e9):
        opts = replace(setup.options, n_filter=nf)
        res = simulate_set("afsmc", g_af, setup, options=opts)
        div = [name for name, r in res.items() if r.diverged]
        first = min((r.metrics["n_samples"] for r in res.values() if r.diverged), default=None)
        rows.append({"N [1/s]": nf, "N dt": nf * dt,
                     "sum ITAE": sum(r.metrics["itae"] for r in res.values()),
                     "diverged scenarios": len(div), "of": len(res),
                     "earliest divergence [samples]": first})
    df = pd.DataFrame(rows)
    rho_v = _npid_roots(g_af[5], g_af[7], dt)
    rho_w = _npid_roots(g_af[8], g_af[10], dt)
    rep.p(f"The thesis's Simulink model has a PID block whose derivative filter is not given. "
          f"Sampled at dt = {dt * 1e3:g} ms with an unfiltered difference, the velocity loop has "
          f"the characteristic polynomial z² − (1 − dt Kp − Kd) z − Kd; with Table 5.2's "
          f"Kp1 = {g_af[5]}, Kd1 = {g_af[7]} its largest root has |z| = {rho_v:.3f} "
          f"(ω channel: {rho_w:.3f}), so it is unstable. The project uses N s/(s + N) with "
          f"N = 100 1/s (Simulink's default). N → ∞ is the unfiltered difference: measured "
          f"here (N = 1e9 ≈ plain difference):")
    rep.table("notes_filter", df, formats={"of": str, "diverged scenarios": str,
                                           "earliest divergence [samples]": _int_or_dash})

    # §2: d = 0 against d = 0.1
    rep.h(3, "5.2 Centre-of-mass offset d = 0.1 m (Table 3.1) against d = 0 (Appendix A1); "
             "dynamics (3.88) (SPEC §2)")
    rows = []
    for d in (setup.nominal.d, 0.0):
        nom = setup.nominal.replace(d=d)
        res = simulate_set("afsmc", g_af, setup, nominal=nom, plant_changes={"d": d})
        for name, r in res.items():
            rows.append({"d [m]": d, "scenario": name, "ITAE": r.metrics["itae"],
                         "RMS e_pos [m]": r.metrics["rms_e_pos"],
                         "max |τ| [N m]": r.metrics["max_abs_tau"],
                         "diverged": bool(r.metrics["diverged"])})
    df = pd.DataFrame(rows)
    sums = df.groupby("d [m]", sort=False)["ITAE"].sum()
    rep.p(f"Multiplying out SᵀHS from (3.62)–(3.63), as Appendix A1 does, gives "
          f"H̄ = diag(m, I − m d²) and C̄ = 0; the printed (3.88) keeps the Coriolis terms "
          f"m d ω. The project uses (3.88) with d = {setup.nominal.d:g} m in both the plant and "
          f"the controller's model; both forms agree when d = 0. Sum of ITAE with Table 5.2 "
          f"gains: d = {setup.nominal.d:g}: {fmt(sums.iloc[0])}, d = 0: {fmt(sums.iloc[1])}.")
    rep.table("notes_d", df)

    # §5: singular sliding surface
    rep.h(3, "5.3 The singular sliding surface λ2 x_e + λ3 = 0 (SPEC §5)")
    lam2, lam3 = g_af[1], g_af[2]
    mins = {name: float(np.min(np.abs(lam2 * r.column("x_e") + lam3)))
            for name, r in thesis_runs.items()}
    guards = {name: int(r.metrics["guard_count"]) for name, r in thesis_runs.items()}
    txt = (f"Condition (4.26) keeps the denominator λ2 x_e + λ3 away from 0 only if λ2 ≤ λ3; the "
           f"thesis's own gains have λ2 = {lam2:g} > λ3 = {lam3:g}, so x_e = −λ3/λ2 = "
           f"{-lam3 / lam2:.3f} m is singular. The project replaces |den| < "
           f"{setup.options.den_eps:g} by ±{setup.options.den_eps:g} and counts how often. "
           f"With Table 5.2 gains: guard fired {sum(guards.values())} times; smallest |den| per "
           f"scenario: " + ", ".join(f"{k}: {v:.3g}" for k, v in mins.items()) + ".")
    ga_lines = []
    for exp in experiments:
        if "guard_count" in exp.metrics:
            n_best = int(exp.metrics["guard_count"].sum())
            share = float((exp.runs["lambda2"] > exp.runs["lambda3"]).mean())
            ga_lines.append(f"{exp.name}: guard fired {n_best} times over the best runs' "
                            f"{len(exp.metrics)} scenario runs; {share:.0%} of the best gain "
                            f"sets have λ2 > λ3")
    if ga_lines:
        txt += " GA: " + "; ".join(ga_lines) + "."
    rep.p(txt)

    # §9: bounds
    rep.h(3, "5.4 Gene bounds: Table 4.2 gives 10 bounds for 11 genes (SPEC §9)")
    rep.p(_bounds_note(setup))
    rep.table("notes_bounds", _bounds_table(setup))
    at = _genes_at_bounds(experiments)
    if at:
        rep.p("Where the GA pressed against its bounds (best genes within 5 % of "
              "the range from a bound, in at least half of the seeds): " + "; ".join(at) + ".")
    elif experiments:
        rep.p("No best gene sits at a bound in half of the seeds or more.")

    # SMC with Table 5.1
    rep.h(3, "5.5 SMC with the Table 5.1 gains diverges")
    res = simulate_set("smc", THESIS_GAINS["smc"], setup)
    rows = [{"scenario": name, "diverged": bool(r.metrics["diverged"]),
             "samples before stop": int(r.metrics["n_samples"]),
             "time of stop [s]": (r.metrics["n_samples"] - 1) * dt if r.diverged else np.nan,
             "max |τ| [N m]": r.metrics["max_abs_tau"], "ITAE": r.metrics["itae"]}
            for name, r in res.items()]
    df = pd.DataFrame(rows)
    ndiv = int(df["diverged"].sum())
    rep.p(f"The exponential reaching law of Appendix A4, Q exp(α|σ*|) sign(σ*) with α = "
          f"{setup.options.alpha:g}, drives a fast NPID loop: from {ndiv} of the {len(df)} "
          f"starts the Table 5.1 gains blow up within a few samples (a diverged run gets the "
          f"penalty ITAE {setup.options.penalty:g}). The thesis reports no SMC response, so "
          f"this cannot be checked against it; it is a finding, not a bug hidden by the "
          f"project. 'time of stop': the last finite sample.")
    rep.table("notes_smc", df, formats={"samples before stop": str,
                                        "time of stop [s]": _na_missing})

    # the reported numbers themselves
    rep.h(3, "5.6 The reported numbers, checked against the scenarios")
    init = []
    for s in sc:
        ref = s.reference()[0]
        e0 = math.hypot(ref[0] - s.q0[0], ref[1] - s.q0[1])
        th0 = abs(math.remainder(ref[2] - s.q0[2], 2 * math.pi))
        init.append(f"{s.name}: e_pos(0) = {e0:.3f} m, |e_θ(0)| = {th0:.3f} rad")
    # RMS e_pos^2 = RMS e_x^2 + RMS e_y^2 holds exactly for one run (mean of e_x^2 + e_y^2)
    cons = []
    for (traj, q0), v in THESIS_REPORTED.items():
        implied = math.hypot(v["rms_e_x"], v["rms_e_y"])
        ux, uy, up = (_half_unit(v[k]) for k in ("rms_e_x", "rms_e_y", "rms_e_pos"))
        lo = math.hypot(v["rms_e_x"] - ux, v["rms_e_y"] - uy) - up
        hi = math.hypot(v["rms_e_x"] + ux, v["rms_e_y"] + uy) + up
        verdict = "within rounding" if lo <= v["rms_e_pos"] <= hi else "**beyond rounding**"
        cons.append(f"{v['source'].split(';')[0]} ({traj} from "
                    f"[{', '.join(f'{q:.3g}' for q in q0)}]): √(e_x² + e_y²) = {implied:.4f} m "
                    f"against e_pos = {v['rms_e_pos']} m, {verdict}")
    ts_text = THESIS_REPORTED[("eight", (1.0, 2.0, math.pi / 2))]["settling_time"]
    rep.p(f"The abstract's peak tracking error of {THESIS_ABSTRACT['peak_e_pos']:g} m cannot "
          "hold for the two offset starts, whose error at t = 0 is already far larger; nor can "
          "the RMS e_θ of Tables 5.3–5.6 come from a heading error that starts at these values "
          "unless it vanishes within a few tens of milliseconds: " + "; ".join(init) + ". The "
          f"thesis also gives {THESIS_ABSTRACT['settling_time']:g} s (abstract) and "
          f"{ts_text:g} s (§5.2.1.2) for the same settling time, and its figures run to 10 s "
          "while the stated stop time is 5 s. The project uses T = 5 s, and the settling time "
          "of SPEC §8 (first t after which e_pos stays within max(2 % of its peak, 1 mm)).")
    rep.p("For one run, RMS e_pos² = RMS e_x² + RMS e_y² exactly. The thesis's tables, rounded "
          "as printed, give: " + "; ".join(cons) + ". A gap beyond rounding means the columns "
          "of that table cannot all come from the same run.")
    rep.h(3, "5.7 Other decisions without a measurable effect")
    rep.p("- Eight-shape reference (SPEC §3): Appendix A6 has `yRef = cos(t/10)` where ẏ_r was "
          "meant; the project uses the analytic derivatives of (5.2).\n"
          "- Errors (SPEC §4): e_θ is wrapped into (−π, π]; the kinematic law works on the "
          "robot-frame errors of Appendix A7.\n"
          "- Step order (SPEC §7): β̂ is updated by forward Euler after it is used; the ITAE "
          f"sums samples k < n. The check value of SPEC §11 (AFSMC, Table 5.2, eight from "
          f"[1, 2, π/2], T = 5 s, d = 0.1) is ITAE = {SPEC_11_ITAE}; measured here: "
          f"{_spec11_itae():.8f}.\n"
          "- The GA operators (SPEC §9): the thesis names none; the ones used are recorded "
          "in runs.parquet and in section 3.")


def _half_unit(v: float) -> float:
    """Half a unit in the last printed decimal of a number copied from the thesis."""
    text = repr(float(v))
    decimals = len(text.split(".")[1]) if "." in text and "e" not in text else 0
    return 0.5 * 10.0 ** -decimals


def _spec11_itae() -> float:
    sc = Scenario("eight", (1.0, 2.0, math.pi / 2), T=5.0, dt=1e-3)
    return simulate("afsmc", THESIS_GAINS["afsmc"], sc).metrics["itae"]


def plant_text(setup: Setup) -> str:
    """The plant's actuator in words, for table captions."""
    pl = setup.plant
    if not (pl.saturation or pl.motor):
        return "ideal actuators (no torque limit, as in the thesis)"
    parts = []
    if pl.saturation:
        parts.append(f"|τ| ≤ τ_max = {pl.tau_max:g} N m")
    if pl.motor:
        parts.append("DC motor model")
    return (" and ".join(parts) + f" in the plant (anti-windup: {setup.options.anti_windup})")


def _int_or_dash(v):
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else str(int(v))


def _bounds_alignments() -> dict:
    """Two readings of Table 4.2's 10 bounds over the 11 genes."""
    lb, ub = THESIS_TABLE_4_2["lb"], THESIS_TABLE_4_2["ub"]
    in_order = {i: (lb[i], ub[i]) for i in range(10)}           # genes 1..10, Kd2 unbounded
    npid_first = {5 + i: (lb[i], ub[i]) for i in range(6)}      # Kp1..Kd2 first, then 4 more
    npid_first.update({i: (lb[6 + i], ub[6 + i]) for i in range(4)})
    return {"genes 1–10 in order": in_order, "NPID gains first": npid_first}


def _genes_at_bounds(experiments: list[Experiment]) -> list[str]:
    out = []
    for exp in experiments:
        for ctrl, sub in exp.runs.groupby("controller", sort=False):
            b = exp.setup.bounds.get(ctrl, {})
            hits = []
            for g in GENE_NAMES[ctrl]:
                lo, hi = b.get(g, (np.nan, np.nan))
                if not hi > lo:
                    continue
                v = sub[g].to_numpy(dtype=float)
                tol = 0.05 * (hi - lo)
                for side, mask in (("lo", v <= lo + tol), ("hi", v >= hi - tol)):
                    if mask.mean() >= 0.5:
                        hits.append(f"{g} at {side} = {lo if side == 'lo' else hi:g} "
                                    f"({int(mask.sum())}/{len(v)})")
            if hits:
                out.append(f"{ctrl} ({exp.name}): " + ", ".join(hits))
    return out


def _bounds_table(setup: Setup) -> pd.DataFrame:
    rows = []
    for ctrl in ("smc", "afsmc"):
        names = GENE_NAMES[ctrl]
        for reading, al in _bounds_alignments().items():
            out = [f"{names[i]} = {THESIS_GAINS[ctrl][i]:g} ∉ [{lo}, {hi}]"
                   for i, (lo, hi) in sorted(al.items())
                   if not lo <= THESIS_GAINS[ctrl][i] <= hi]
            rows.append({"gains": f"Table {_table_no(ctrl)} ({ctrl.upper()})",
                         "bounds": f"Table 4.2, {reading}",
                         "genes outside": "; ".join(out) or "none"})
        b = setup.bounds.get(ctrl)
        if b:
            out = [f"{n} = {THESIS_GAINS[ctrl][i]:g} ∉ [{b[n][0]:g}, {b[n][1]:g}]"
                   for i, n in enumerate(names) if not b[n][0] <= THESIS_GAINS[ctrl][i] <= b[n][1]]
            rows.append({"gains": f"Table {_table_no(ctrl)} ({ctrl.upper()})",
                         "bounds": "this experiment", "genes outside": "; ".join(out) or "none"})
    return pd.DataFrame(rows)


def _bounds_note(setup: Setup) -> str:
    txt = ("Table 4.2 lists LB = [0 … 0] and UB = [100 1 1 100 1 1 10 10 10 10]: ten entries for "
           "eleven genes, and under either reading the thesis's own Table 5.1/5.2 gains break "
           "them. The project's defaults (SPEC §9) are λ ∈ [0.01, 10], K|Q ∈ [0, 10], "
           "Kp ∈ [0, 100], Ki ∈ [0, 10], Kd ∈ [0, 10], which hold both tables.")
    for ctrl in ("afsmc", "smc"):
        b = setup.bounds.get(ctrl)
        if b:
            txt += f" This experiment's {ctrl.upper()} bounds: " + ", ".join(
                f"{k} ∈ [{v[0]:g}, {v[1]:g}]" for k, v in b.items()) + "."
    return txt


# --------------------------------------------------------------------------------------------
# Feasibility
# --------------------------------------------------------------------------------------------

def section_feasibility(rep: Report, setup: Setup, sets: list[tuple[str, str, object]],
                        tuned_rows: list[dict]):
    """Table 4: the peak wheel torque each gain set needs against tau_max.

    Parameters
    ----------
    sets : [(label, controller, {scenario: SimResult})] — runs simulated here, on ``setup``
    tuned_rows : [{gains, controller, scenario, plant limits τ, peak |τ| [N m], saturated share,
        diverged}] — from metrics.parquet
    """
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
    rep.h(2, "4. Feasibility: peak wheel torque against τ_max")
    nfeas = int(df["feasible"].sum())
    t52 = df.loc[(df["gains"] == "Table 5.2") & ~df["diverged"], "peak / τ_max"]
    tuned = df.loc[df["gains"].str.startswith("tuned") & ~df["diverged"], "peak / τ_max"]
    txt = (f"Table 3.1 limits each wheel to τ_max = {tau_max:g} N m (4 A through the gear); the "
           f"thesis reports no torque. {nfeas} of the {len(df)} runs below stay within τ_max. ")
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
    rep.p(txt)
    rep.p("peak |τ| is the larger *commanded* wheel torque (before any limit), what the control "
          "law asks for. Where the plant limits τ, the applied torque is clipped to τ_max and the "
          "cell also gives the share of samples at the limit. 'div.': the run diverged; the "
          "number is its last finite demand.")

    def cell(v, d, lim, sh):
        text = fmt(v) + (" (div.)" if d else "")
        return text + (f" ({sh:.0%} sat.)" if lim and not d else "")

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
    rep.table("feasibility", df, pivot)


def section_saturation(rep: Report, setup: Setup, gain_sets: list[tuple[str, str, object]]):
    """With the torque limit switched on in the plant: how much tracking is left."""
    tau_max = setup.plant.tau_max
    rows = []
    for label, ctrl, gains in gain_sets:
        for aw in ("none", "clamp"):
            opts = replace(setup.options, anti_windup=aw)
            res = simulate_set(ctrl, gains, setup, options=opts,
                               plant_changes={"saturation": True, "tau_max": tau_max})
            for name, r in res.items():
                rows.append({"gains": label, "anti-windup": aw, "scenario": name,
                             "RMS e_pos [m]": r.metrics["rms_e_pos"],
                             "final e_pos [m]": r.metrics["final_e_pos"],
                             "ITAE": r.metrics["itae"],
                             "saturated share": r.metrics["saturated_samples"]
                             / max(r.metrics["n_samples"], 1),
                             "diverged": bool(r.metrics["diverged"])})
    df = pd.DataFrame(rows)
    rep.h(3, "4.1 The same gains with the torque limit in the plant")
    rep.p(f"Measured effect of the limit: the gains with |τ| ≤ {tau_max:g} N m enforced "
          f"in the plant, without anti-windup and with conditional integration ('clamp'). "
          f"'saturated share': samples with a wheel at the limit.")
    rep.table("saturation", df)


# --------------------------------------------------------------------------------------------
# GA sections
# --------------------------------------------------------------------------------------------

def _labelled_runs(experiments: list[Experiment]) -> pd.DataFrame:
    """All runs with a 'label' column: the controller, or 'controller (experiment)' when a
    controller was tuned by more than one experiment."""
    frames = []
    for exp in experiments:
        r = exp.runs.copy()
        r["_exp"] = exp.name
        frames.append(r)
    runs = pd.concat(frames, ignore_index=True)
    # experiment (main first) then controller in a fixed order, everywhere the runs are shown
    exp_order = {e.name: i for i, e in enumerate(experiments)}
    ctrl_order = {c: i for i, c in enumerate(CONTROLLER_ORDER)}
    runs = runs.iloc[np.lexsort((runs["seed"].to_numpy(),
                                 runs["controller"].map(lambda c: ctrl_order.get(c, 99)),
                                 runs["_exp"].map(exp_order)))].reset_index(drop=True)
    n_exp = runs.groupby("controller")["_exp"].nunique()
    runs["label"] = [c if n_exp[c] == 1 else f"{c} ({e})"
                     for c, e in zip(runs["controller"], runs["_exp"], strict=True)]
    return runs


def section_gains(rep: Report, runs: pd.DataFrame):
    rows = []
    for label, sub in runs.groupby("label", sort=False):
        ctrl = sub["controller"].iloc[0]
        best = sub.loc[sub["best_fitness"].idxmin()]
        thesis = THESIS_GAINS.get(ctrl)
        for i, g in enumerate(GENE_NAMES[ctrl]):
            v = sub[g].to_numpy(dtype=float)
            rows.append({"controller": label, "gene": g,
                         "thesis": np.nan if thesis is None else thesis[i],
                         "median": float(np.median(v)), "q25": float(np.quantile(v, 0.25)),
                         "q75": float(np.quantile(v, 0.75)), "min": float(v.min()),
                         "max": float(v.max()), "best run": float(best[g]),
                         "seeds": len(v)})
    df = pd.DataFrame(rows)
    md = df.copy()
    md["IQR"] = [f"{fmt(a)} – {fmt(b)}" for a, b in zip(df["q25"], df["q75"], strict=True)]
    md["range"] = [f"{fmt(a)} – {fmt(b)}" for a, b in zip(df["min"], df["max"], strict=True)]
    md = md[["controller", "gene", "thesis", "median", "IQR", "range", "best run"]]
    md = md.rename(columns={"thesis": "thesis (Table 5.1/5.2)", "median": "GA median"})
    rep.h(2, "1. Gains (Tables 5.1, 5.2)")
    n = runs.groupby("label", sort=False)["seed"].nunique()
    rep.p("The thesis's gains beside the GA's best gains: median, interquartile range and "
          "range over the seeds (" + ", ".join(f"{k}: {v} seeds" for k, v in n.items())
          + "), and the genes of the best run.")
    rep.table("gains", df, md)


def section_controllers(rep: Report, experiments: list[Experiment], runs: pd.DataFrame,
                        thesis_fitness: dict):
    rows = []
    for label, sub in runs.groupby("label", sort=False):
        ctrl = sub["controller"].iloc[0]
        f = sub["best_fitness"].to_numpy(dtype=float)
        q25, q75 = np.quantile(f, [0.25, 0.75])
        tf = thesis_fitness.get(label, np.nan)
        rows.append({"controller": label, "seeds": len(f), "median": float(np.median(f)),
                     "q25": float(q25), "q75": float(q75), "IQR": float(q75 - q25),
                     "best": float(f.min()), "worst": float(f.max()),
                     "thesis gains": tf, "thesis / median": tf / float(np.median(f)),
                     "evaluations per run": float(sub["n_evaluations"].median())
                     if "n_evaluations" in sub else np.nan,
                     "wall per run [s]": float(sub["wall_s"].median())
                     if "wall_s" in sub else np.nan,
                     "gene names": " ".join(GENE_NAMES[ctrl])})
    df = pd.DataFrame(rows)
    pen = min(e.setup.options.penalty for e in experiments)
    bad = (df["thesis gains"] >= 0.5 * pen) | (df["median"] >= 0.5 * pen)
    df.loc[bad, "thesis / median"] = np.nan
    rep.h(2, "3. SMC against AFSMC over seeds")
    rep.p("Best fitness (the experiment's fitness: weighted sum of "
          + "/".join(sorted({e.setup.config.fitness.metric.upper() for e in experiments}))
          + " over its scenarios, SPEC §9) of each GA run: median, quartiles and interquartile "
          "range over seeds; 'thesis gains' is the same fitness of the Table 5.1/5.2 gains. "
          f"A diverged scenario adds the penalty {pen:g}; '≥ penalty' marks a fitness at that "
          f"level (a diverged scenario, or commands that blew up behind a torque limit).")
    fcols = ("median", "q25", "q75", "IQR", "best", "worst", "thesis gains")
    formats = {c: (lambda v, p=pen: fmt_fitness(v, p)) for c in fcols}
    formats.update({"seeds": str, "thesis / median": _na_missing})
    rep.table("controllers", df, df.drop(columns=["gene names"]), formats=formats)
    ops = _operator_summary(runs)
    if ops:
        rep.p("GA settings recorded with the runs: " + ops)
    # best run of each controller, per scenario
    rows = []
    for exp in experiments:
        for ctrl in dict.fromkeys(exp.runs["controller"]):
            best = best_run(exp, ctrl)
            label = runs.loc[(runs["_exp"] == exp.name) & (runs["controller"] == ctrl),
                             "label"].iloc[0]
            for _, m in run_metrics(exp, best["run_id"]).iterrows():
                rows.append({"controller": label, "seed": best["seed"],
                             "scenario": m["scenario"],
                             **{k: m[k] for k in ("rms_e_pos", "peak_e_pos", "settling_time",
                                                  "itae", "max_abs_tau", "diverged",
                                                  "guard_count")}})
    df = pd.DataFrame(rows)
    rep.p("Per-scenario metrics of each controller's best run (units: "
          + ", ".join(f"{k} [{METRIC_UNITS[k]}]" for k in ("rms_e_pos", "peak_e_pos",
                                                           "settling_time", "max_abs_tau"))
          + "):")
    rep.table("controllers_best_run", df, formats={"seed": str, "guard_count": _int_or_dash,
                                                   "diverged": lambda v: fmt(bool(v))})


def _operator_summary(runs: pd.DataFrame) -> str:
    """The GA settings recorded in runs.parquet, one group per experiment."""
    skip = {"run_id", "experiment", "controller", "seed", "best_fitness", "n_evaluations",
            "wall_s", "finished", "label", "_exp", "config_hash", "generations_done"}
    genes = {g for names in GENE_NAMES.values() for g in names}
    cols = [c for c in runs.columns if c not in skip and c not in genes]
    groups = []
    for exp, sub in runs.groupby("_exp", sort=False):
        parts = [f"{c} = {', '.join(dict.fromkeys(sub[c].astype(str)))}" for c in cols]
        groups.append(f"`{exp}`: " + "; ".join(parts))
    return " — ".join(groups)


def convergence_frame(experiments: list[Experiment], runs: pd.DataFrame) -> pd.DataFrame:
    """Best-so-far fitness per generation of every run: controller (label), title, seed, gen,
    best; in the order of ``runs`` (experiment, then controller)."""
    titles = panel_titles(runs)
    frames = []
    for exp in experiments:
        g = exp.generations.merge(
            runs.loc[runs["_exp"] == exp.name, ["run_id", "label", "seed"]], on="run_id")
        g = g.sort_values(["run_id", "gen"])
        g["best"] = g.groupby("run_id")["min"].cummin()
        g["title"] = g["label"].map(titles)
        frames.append(g.rename(columns={"label": "controller"})[
            ["controller", "title", "seed", "gen", "best"]])
    out = pd.concat(frames, ignore_index=True)
    order = {lab: i for i, lab in enumerate(dict.fromkeys(runs["label"]))}  # runs' order
    return out.iloc[np.lexsort((out["gen"].to_numpy(), out["seed"].to_numpy(),
                                out["controller"].map(order).to_numpy()))].reset_index(drop=True)


def panel_titles(runs: pd.DataFrame) -> dict:
    """{label: 'CONTROLLER, experiment NAME'} for the figures' panels and ticks."""
    return {lab: f"{c.upper()}, experiment {e}" for lab, c, e in
            zip(runs["label"], runs["controller"], runs["_exp"], strict=True)}


# --------------------------------------------------------------------------------------------
# Building the report
# --------------------------------------------------------------------------------------------

def _frames(res: dict) -> dict:
    return {name: r.to_pandas() for name, r in res.items()}


def build_report(results: Path, out: Path, log=print, main: str | None = None) -> Path:
    """Write the whole report into ``out`` (replaced atomically-ish: built aside, then renamed).

    Parameters
    ----------
    results : folder with one subfolder per experiment
    out : the report folder
    log : callable taking one str, for progress
    main : name of the main experiment (default: 'thesis'); see :func:`_primary`

    Returns
    -------
    Path — ``out``
    """
    results, out = Path(results), Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        _write(results, tmp, log, main)
        _swap(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _swap(tmp: Path, out: Path):
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        os.replace(out, old / out.name)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)


def _write(results: Path, out: Path, log, main: str | None):
    (out / "figures").mkdir(parents=True)
    (out / "data").mkdir()
    experiments = [load_experiment(p) for p in find_experiments(results)]
    primary, ctrl = _primary(experiments, main)
    if primary is not None:  # the main experiment first in every table and figure
        experiments = [primary] + [e for e in experiments if e is not primary]
    setup = primary.setup if primary else Setup.from_config(None)
    rep = Report(out)
    tau_max = setup.plant.tau_max

    log("report: simulating the thesis's gains")
    thesis_af = simulate_set("afsmc", THESIS_GAINS["afsmc"], setup)
    thesis_smc = simulate_set("smc", THESIS_GAINS["smc"], setup)
    thesis_main = thesis_af if ctrl == "afsmc" else thesis_smc
    pd.concat([_log_frame(thesis_af, "Table 5.2 afsmc"), _log_frame(thesis_smc, "Table 5.1 smc")],
              ignore_index=True).to_parquet(out / "data" / "thesis_gains_trajectories.parquet")

    tuned_metrics = tuned_res = tuned_gains = None
    tuned_label = f"tuned {ctrl.upper()}"
    if primary is not None:
        best = best_run(primary, ctrl)
        tuned_gains = run_genes(primary, best)
        met = run_metrics(primary, best["run_id"])
        tuned_metrics = {row["scenario"]: row for _, row in met.iterrows()}
        tuned_label = f"tuned {ctrl.upper()} (best seed, {best['seed']})"
        log("report: re-simulating the tuned gains")
        tuned_res = simulate_set(ctrl, tuned_gains, setup)
        _check_reproduced(tuned_res, tuned_metrics)
    # the same controller tuned by the other experiments (e.g. with saturation), for the figures
    others = []
    names = [sc.name for sc in setup.scenarios]
    for exp in experiments:
        if exp is primary or ctrl not in set(exp.runs["controller"]):
            continue
        if [sc.name for sc in exp.setup.scenarios] != names:
            continue
        b = best_run(exp, ctrl)
        res = simulate_set(ctrl, run_genes(exp, b), exp.setup)
        _check_reproduced(res, {r["scenario"]: r for _, r in run_metrics(exp, b["run_id"])
                                .iterrows()})
        others.append((f"tuned {ctrl.upper()}, {exp.name} (seed {b['seed']})", res))

    runs = _labelled_runs(experiments) if experiments else None
    thesis_fitness = {}
    if runs is not None:
        for label, sub in runs.groupby("label", sort=False):
            exp = next(e for e in experiments if e.name == sub["_exp"].iloc[0])
            c = sub["controller"].iloc[0]
            if c in THESIS_GAINS:
                thesis_fitness[label] = exp.setup.fitness(c, THESIS_GAINS[c])

    rep.h(1, "twmr report: the thesis's AFSMC/SMC comparison, reproduced")
    rep.p(_intro(results, experiments, setup, _robustness_module(results) is not None))
    _headline(rep, setup, thesis_main, tuned_metrics, tuned_label, ctrl, runs, thesis_fitness)
    if runs is not None:
        section_gains(rep, runs)
    else:
        rep.h(2, "1. Gains (Tables 5.1, 5.2)")
        rep.p(f"No tune results under {results}: only the thesis's gains are shown below.")
    section_tracking(rep, setup, thesis_main, tuned_metrics, tuned_label, ctrl)
    if runs is not None:
        section_controllers(rep, experiments, runs, thesis_fitness)

    # the thesis's gains as the thesis ran them: ideal actuators
    ideal = {"saturation": False, "motor": False}
    if setup.plant.saturation or setup.plant.motor:
        ideal_setup = replace(setup, scenarios=tuple(
            replace(sc, plant=sc.plant.replace(**ideal)) for sc in setup.scenarios))
        sets = [("Table 5.2", "afsmc", simulate_set("afsmc", THESIS_GAINS["afsmc"], ideal_setup)),
                ("Table 5.1", "smc", simulate_set("smc", THESIS_GAINS["smc"], ideal_setup))]
    else:
        sets = [("Table 5.2", "afsmc", thesis_af), ("Table 5.1", "smc", thesis_smc)]
    tuned_rows = []
    for exp in experiments:
        for _, run in exp.runs.iterrows():
            for _, m in run_metrics(exp, run["run_id"]).iterrows():
                tuned_rows.append({"gains": f"tuned, seed {run['seed']}"
                                   + (f" ({exp.name})" if len(experiments) > 1 else ""),
                                   "controller": run["controller"], "scenario": m["scenario"],
                                   "plant limits τ": exp.setup.plant.saturation,
                                   "peak |τ| [N m]": float(m["max_abs_tau"]),
                                   "saturated share": float(m["saturated_samples"])
                                   / max(float(m["n_samples"]), 1.0),
                                   "diverged": bool(m["diverged"])})
    section_feasibility(rep, setup, sets, tuned_rows)
    sat_sets = [("Table 5.2", "afsmc", THESIS_GAINS["afsmc"])]
    if tuned_gains is not None:
        sat_sets.append((tuned_label, ctrl, tuned_gains))
    section_saturation(rep, setup, sat_sets)

    log("report: measuring the reproduction notes")
    section_notes(rep, setup, thesis_af, experiments)

    log("report: drawing the figures")
    if tuned_res is not None:
        others.insert(0, (tuned_label, tuned_res))
    _figures(rep, setup, ctrl, thesis_main, others, experiments, runs, thesis_fitness, tau_max)
    _robustness(rep, results)
    (out / "README.md").write_text(rep.text(), encoding="utf-8")
    (out / "headline.md").write_text(_headline_md(rep), encoding="utf-8")
    n_csv = len(list((out / "tables").glob("*.csv")))
    n_png = len(list((out / "figures").glob("*.png")))
    log(f"report: {n_csv} tables (CSV), {n_png} figures (PNG)")


def _check_reproduced(res: dict, stored: dict):
    """The tuned gains re-simulated here must give metrics.parquet's numbers."""
    for name, r in res.items():
        if name not in stored:
            raise UserError(f"scenario {name!r} of the experiment is missing in metrics.parquet")
        a, b = r.metrics["itae"], float(stored[name]["itae"])
        if not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12):
            raise UserError(f"re-simulating the tuned gains on {name} gives ITAE {a!r}, but "
                            f"metrics.parquet holds {b!r}: the results do not match this code")


def _intro(results: Path, experiments: list[Experiment], setup: Setup,
           robustness: bool = False) -> str:
    lines = ["Built by `twmr report` from the tune results under "
             f"`{results.as_posix()}/`. Every number here is computed from those Parquet files "
             "or simulated by this project; the thesis's own numbers appear only in the "
             "columns marked *thesis* (SPEC §10)."]
    for exp in experiments:
        meta = read_meta(exp.path / "runs.parquet")
        ctrls = ", ".join(dict.fromkeys(exp.runs["controller"]))
        lines.append(f"- experiment `{exp.name}`: {ctrls}; {exp.runs['seed'].nunique()} seeds; "
                     f"{plant_text(exp.setup)}; "
                     f"git commit {meta.get('git_commit') or 'unknown'}"
                     + (f"; **left out (unfinished or missing): {', '.join(exp.left_out)}**"
                        if exp.left_out else ""))
    sc = setup.scenarios
    plant = "" if experiments else f"; plant: {plant_text(setup)}"
    lines.append(f"- scenarios: {'; '.join(s.name for s in sc)} (T = {sc[0].T:g} s, "
                 f"dt = {sc[0].dt * 1e3:g} ms){plant}")
    lines.append("- contents: [1 gains](#1-gains-tables-51-52), "
                 "[2 tracking](#2-tracking-tables-5356), "
                 "[3 SMC vs AFSMC](#3-smc-against-afsmc-over-seeds), "
                 "[4 feasibility](#4-feasibility-peak-wheel-torque-against-τ_max), "
                 "[5 reproduction notes](#5-reproduction-notes), [6 figures](#6-figures)"
                 + (", [7 robustness](#7-robustness)" if robustness else ""))
    return "\n".join(lines)


def _headline(rep: Report, setup, thesis_runs, tuned_metrics, tuned_label, ctrl, runs,
              thesis_fitness):
    rows = []
    for sc in setup.scenarios:
        rows.append({"scenario": sc.name,
                     "thesis reported": _na_missing(thesis_reported(sc).get("rms_e_pos")),
                     f"Table {_table_no(ctrl)} gains here": thesis_runs[sc.name]
                     .metrics["rms_e_pos"],
                     f"{tuned_label} here": (None if tuned_metrics is None
                                             else float(tuned_metrics[sc.name]["rms_e_pos"])),
                     "peak |τ| needed, tuned [N m]": (
                         None if tuned_metrics is None
                         else float(tuned_metrics[sc.name]["max_abs_tau"]))})
    df = pd.DataFrame(rows)
    rep.h(2, "Headline: RMS e_pos [m] per scenario")
    md = md_table(df)
    rep.parts.append(md)
    rep.headline_md = md
    if runs is not None:
        med = runs.groupby("label", sort=False)["best_fitness"].median()
        pen = setup.options.penalty
        rep.p("Median best fitness over seeds: " + "; ".join(
            f"{k}: {fmt_fitness(v, pen)} (thesis gains: "
            f"{fmt_fitness(thesis_fitness.get(k, np.nan), pen)})" for k, v in med.items()) + ".")


def _headline_md(rep: Report) -> str:
    """The headline table for the project's top-level README.md: its link is relative to the
    repository root (where it is pasted), not to report/ where this file is written."""
    return ("<!-- written by `twmr report` to be pasted into the top-level README.md: the link "
            "below is relative to the repository root, so it does not resolve from report/ "
            "itself -->\n"
            "Headline of [report/README.md](report/README.md): RMS position error [m] per "
            "scenario\n\n" + rep.headline_md)


def _figures(rep: Report, setup, ctrl, thesis_runs, tuned_sets, experiments, runs,
             thesis_fitness, tau_max):
    """All figures. ``tuned_sets``: [(label, {scenario: SimResult})], the primary's first."""
    fig_dir = rep.out / "figures"
    rep.h(2, "6. Figures")
    thesis_label = f"Table {_table_no(ctrl)} gains"
    by_scen = {}
    for sc in setup.scenarios:
        d = {thesis_label: thesis_runs[sc.name].to_pandas()}
        for label, res in tuned_sets:
            d[label] = res[sc.name].to_pandas()
        by_scen[sc.name] = d
    rep.figure(figures.xy_paths(by_scen, fig_dir / "xy_paths.png"),
               f"XY path against the reference, {ctrl.upper()} (Figs 5.5, 5.9, 5.14)")
    for i, (name, d) in enumerate(by_scen.items(), start=1):
        rep.figure(figures.errors(d, f"Tracking errors, {ctrl.upper()}, {name}",
                                  fig_dir / f"errors_{i}.png"),
                   f"e_x, e_y, e_θ, e_pos against time, {name} (Figs 5.3, 5.10, 5.15)")
    for i, (name, d) in enumerate(by_scen.items(), start=1):
        rep.figure(figures.velocities_torques(
            d, f"Velocities and wheel torques, {ctrl.upper()}, {name}",
            fig_dir / f"velocities_torques_{i}.png", tau_max),
            f"v, ω with their commands; wheel torques with the ±τ_max band (symmetric-log "
            f"axis, linear inside ±τ_max), {name}")
    af_sets = []
    if ctrl == "afsmc":
        af_sets.append(("Table 5.2 gains", thesis_runs))
        af_sets += tuned_sets
    for j, (label, res) in enumerate(af_sets, start=1):
        rep.figure(figures.betas(_frames(res), f"Adaptive consequents β̂ of AFSMC, {label}",
                                 fig_dir / f"beta_{j}.png"),
                   f"β̂_1j and β̂_2j against time, {label} (4.36)")
    rep.figure(figures.membership(np.asarray(setup.options.membership), fig_dir /
                                  "membership.png"),
               "Input membership functions of Table 4.1 (Fig 4.3)")
    if runs is not None:
        ref = dict(thesis_fitness)
        ref_name = dict.fromkeys(ref, "thesis gains")
        # Kanayama has no thesis gains: its textbook-style start (DEFAULT_GAINS) instead
        for label, sub in runs.groupby("label", sort=False):
            c = sub["controller"].iloc[0]
            if label not in ref and c in DEFAULT_GAINS:
                exp = next(e for e in experiments if e.name == sub["_exp"].iloc[0])
                ref[label] = exp.setup.fitness(c, DEFAULT_GAINS[c])
                ref_name[label] = "textbook gains"
        pen = min(e.setup.options.penalty for e in experiments)
        metrics = {e.setup.config.fitness.metric for e in experiments}
        ylabel = f"fitness: weighted Σ {'/'.join(sorted(metrics)).upper()}"
        rep.figure(figures.convergence(convergence_frame(experiments, runs),
                                       fig_dir / "ga_convergence.png", ref, ylabel=ylabel,
                                       penalty=pen, reference_name=ref_name),
                   "GA convergence: best fitness so far per generation, one line per seed, "
                   "median in black; dashed red: the thesis's gains (Tables 5.1, 5.2); "
                   "dash-dotted purple: Kanayama's textbook-style gains (not tuned); the red "
                   "band marks a cut axis: diverged (penalty) fitness, not to scale")
        box = runs.rename(columns={"controller": "_c", "label": "controller"})
        box["title"] = box["controller"].map(panel_titles(runs)).str.replace(
            ", experiment ", "\nexperiment ", regex=False)
        rep.figure(figures.fitness_box(box, fig_dir / "fitness_box.png", ref, ylabel=ylabel,
                                       penalty=pen, reference_name=ref_name),
                   "Best fitness per controller over seeds (the red band marks a cut axis: "
                   "diverged (penalty) fitness, true value in its label)")
    else:
        rep.p("No tune results: the GA figures are left out.")


def _robustness_module(results: Path):
    """pipeline.report_robustness when it exists and ``results`` holds a robustness table."""
    try:
        mod = importlib.import_module("pipeline.report_robustness")
    except ModuleNotFoundError as exc:
        if exc.name == "pipeline.report_robustness":
            return None
        raise
    return mod if mod.find_tables(results) else None


def _robustness(rep: Report, results: Path):
    """Section 7 from `twmr robustness` (pipeline.report_robustness), when its table exists."""
    mod = _robustness_module(results)
    if mod is None:
        return
    rep.h(2, "7. Robustness")
    rep.p(mod.robustness_section(results, rep.out))
    rep.figures += [p.relative_to(rep.out).as_posix()
                    for p in sorted((rep.out / "figures").glob("*.png"))
                    if p.relative_to(rep.out).as_posix() not in rep.figures]


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------

def _tune_first(config: str, results: Path, n_jobs: int):
    from .config import load_experiment
    from .tune import summary, tables_line, tune_experiment

    if not Path(config).exists():
        raise UserError(f"no results under {results} and no experiment file {config} to "
                        "tune them from (give --config FILE or run twmr tune first)")
    print(f"twmr report: no results under {results}; running twmr tune --config {config} "
          f"--out {results} first", file=sys.stderr)
    result = tune_experiment(load_experiment(config), results, n_jobs=n_jobs)
    print(summary(result))
    print(tables_line(result))


def _config_name(config: str) -> str | None:
    """The experiment name of --config, or None when the file does not exist."""
    from .config import load_experiment

    return load_experiment(config).name if Path(config).exists() else None


def run(args) -> int:
    results, out = Path(args.results), Path(args.out)
    if out.resolve() == results.resolve():
        raise UserError("--out must differ from --results")
    found = find_experiments(results)
    name = _config_name(args.config)
    missing = name is not None and not (results / name / "runs.parquet").exists()
    if not found or missing:
        if args.no_tune:
            if not found:
                raise UserError(f"no tune results under {results} (no */runs.parquet): run "
                                "twmr tune first, or drop --no-tune")
            print(f"twmr report: {results / name} has no results (--no-tune): reporting "
                  f"{', '.join(p.name for p in found)} only", file=sys.stderr)
        else:
            _tune_first(args.config, results, args.n_jobs)
            if not find_experiments(results):
                raise UserError(f"twmr tune wrote no results under {results}")
    build_report(results, out, log=lambda s: print(s, file=sys.stderr), main=name)
    print(f"wrote {out / 'README.md'}")
    return 0
