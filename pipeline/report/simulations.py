"""The simulations the report runs itself: gain sets re-simulated on an experiment's scenarios,
with the check that tuned gains reproduce metrics.parquet."""

from __future__ import annotations

import math
from dataclasses import replace

import pandas as pd

from twmr_core import THESIS_GAINS, Scenario, simulate

from ..errors import UserError
from .results import Setup


def simulate_set(controller: str, gains, setup: Setup, *, nominal=None, options=None,
                 plant_changes: dict | None = None) -> dict:
    """One logged run per scenario of ``setup``: {scenario name: SimResult}.

    Parameters
    ----------
    controller : str; gains : array_like — the controller's gain vector
    setup : Setup — scenarios, controller model and options
    nominal, options : override the setup's controller model and options
    plant_changes : {RobotParams field: value} applied to every scenario's plant
    """
    out = {}
    nominal = nominal or setup.nominal
    for sc in setup.scenarios:
        if plant_changes:
            sc = replace(sc, plant=(sc.plant or nominal).replace(**plant_changes))
        out[sc.name] = simulate(controller, gains, sc, nominal=nominal,
                                options=options or setup.options)
    return out


def frames(results: dict) -> dict:
    """{scenario name: SimResult} as {scenario name: its time-series frame}."""
    return {name: r.to_pandas() for name, r in results.items()}


def log_frame(results: dict, label: str) -> pd.DataFrame:
    """The logs of a :func:`simulate_set` as one long frame with gains and scenario columns."""
    parts = []
    for name, res in results.items():
        df = res.to_pandas()
        df.insert(0, "scenario", name)
        df.insert(0, "gains", label)
        parts.append(df)
    return pd.concat(parts, ignore_index=True)


def check_reproduced(res: dict, stored: dict):
    """The tuned gains re-simulated here must give metrics.parquet's numbers.

    Parameters
    ----------
    res : {scenario name: SimResult} — simulated here
    stored : {scenario name: metrics.parquet row}

    Raises
    ------
    UserError — a scenario is missing, or its ITAE differs beyond 1e-9 (relative)
    """
    for name, r in res.items():
        if name not in stored:
            raise UserError(f"scenario {name!r} of the experiment is missing in metrics.parquet")
        a, b = r.metrics["itae"], float(stored[name]["itae"])
        if not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12):
            raise UserError(f"re-simulating the tuned gains on {name} gives ITAE {a!r}, but "
                            f"metrics.parquet holds {b!r}: the results do not match this code")


def spec11_itae() -> float:
    """The SPEC §11 check run measured here: AFSMC, Table 5.2, eight from [1, 2, pi/2], 5 s."""
    sc = Scenario("eight", (1.0, 2.0, math.pi / 2), T=5.0, dt=1e-3)
    return simulate("afsmc", THESIS_GAINS["afsmc"], sc).metrics["itae"]
