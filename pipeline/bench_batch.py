"""The sections of ``twmr bench`` that time what a user waits for as a whole: ``batch`` (the
`make tune` batch on 2 workers against 1, and on a local Dask cluster of 2 worker processes
against 2 threads), ``startup`` (``--help`` and input errors against a bare ``python -c pass``;
one whole ``twmr tune`` process of a single run against that run's GA alone) and ``report``
(``twmr report`` on results that exist, against the batch that made them). Each adds its rows
to the bench's table (any object with the ``add`` method of :class:`pipeline.bench._Table`);
every ratio is against a baseline measured in the same call.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_TUNE_S = 10.0        # `make tune` [s]
TARGET_BATCH_RATIO = 0.55   # the batch on 2 workers / on 1 [-]
TARGET_DASK_RATIO = 1.2     # the batch on 2 Dask worker processes / on 2 threads [-]
TARGET_STARTUP_RATIO = 5.0  # --help or an input error / `python -c pass` [-]
TARGET_PROCESS_RATIO = 1.5  # a whole `twmr tune` process of one run / its GA run [-]
TARGET_REPORT_RATIO = 1.0   # `twmr report` on existing results / the batch that made them [-]

ROOT = Path(__file__).resolve().parent.parent


def _timed_tune(exp, out, **kw) -> float:
    """Wall time [s] of :func:`pipeline.tune.tune_experiment` of ``exp`` into ``out``."""
    from pipeline.tune import tune_experiment

    t0 = time.perf_counter()
    tune_experiment(exp, out, progress=False, force=True, **kw)
    return time.perf_counter() - t0


def _process_wall(argv: list, repeats: int, cwd: Path = ROOT, ok=(0,)) -> float:
    """Best wall time [s] of ``repeats`` runs of the process ``argv``."""
    best = float("inf")
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        done = subprocess.run(argv, capture_output=True, text=True, cwd=cwd)
        wall = time.perf_counter() - t0
        if done.returncode not in ok:
            raise RuntimeError(f"benchmark process {argv} failed:\n{done.stderr[-2000:]}")
        best = min(best, wall)
    return best


def batch_section(tab, exp, results: Path, quick: bool, repeats: int = 1) -> float:
    """The batch of ``exp`` (every controller x seed) with n_jobs 1 and 2 (threading), and on a
    local Dask cluster of 2 worker processes, each the fastest of ``repeats`` (n_jobs 1 and 2
    alternated, so that a change of the machine's load falls on both); leaves the n_jobs 2
    tables in ``results`` and returns that batch's wall time [s]."""
    runs = len(exp.controllers) * len(exp.seeds)
    repeats = max(1, repeats)
    one = two = float("inf")
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            one = min(one, _timed_tune(exp, tmp, n_jobs=1))
        two = min(two, _timed_tune(exp, results, n_jobs=2))
    best = f"fastest of {repeats}, alternated" if repeats > 1 else "one batch each"
    tab.add("batch", f"{exp.name} batch ({runs} runs + tables), n_jobs=1", one, "s",
            note="pipeline.tune.tune_experiment with checkpoints and tables, as `make tune`")
    ratio = two / one
    tab.add("batch", f"{exp.name} batch, n_jobs=2 (threading: runs side by side)", two, "s",
            baseline=one, ratio=ratio, target=TARGET_BATCH_RATIO,
            met=ratio <= TARGET_BATCH_RATIO, note=f"ratio: n_jobs 2 / n_jobs 1 ({best})")
    ser, par = _two_thread_ceiling(max(5, 3 * repeats))
    tab.add("batch", "ceiling: two kernel batches on 2 threads, against in turn", par, "s",
            baseline=ser, ratio=par / ser,
            note="no Python between the kernel calls: what two cores give this kernel here")
    tab.add("batch", f"  {exp.name} batch, n_jobs=2, against {TARGET_TUNE_S:g} s", two, "s",
            target=TARGET_TUNE_S, met=two <= TARGET_TUNE_S, note="the `make tune` target")
    if quick:
        return two
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - dask[distributed] is a dependency
        return two
    with (LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                       dashboard_address=None) as cluster,
          Client(cluster) as client):
        client.run(_load_kernels)  # each worker loads the cached kernels once, as it would
        dask = float("inf")
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                dask = min(dask, _timed_tune(exp, tmp, n_jobs=2, backend="dask",
                                             scheduler=cluster.scheduler_address))
    ratio = dask / two
    tab.add("batch", f"{exp.name} batch on a local Dask cluster, 2 worker processes", dask, "s",
            baseline=two, ratio=ratio, target=TARGET_DASK_RATIO, met=ratio <= TARGET_DASK_RATIO,
            note=f"one task per run; workers warmed; ratio: against threading n_jobs 2 "
                 f"(fastest of {repeats})")
    return two


def _two_thread_ceiling(repeats: int) -> tuple:
    """Fastest of ``repeats`` (alternated) wall times [s] of two fast-kernel batches (320
    individuals near the thesis gains x the 4 thesis scenarios each) run in turn in one thread,
    and side by side in two: the batch's ratio cannot beat theirs, since its runs are that
    kernel plus the GA's Python."""
    import threading

    import numpy as np

    from twmr_core import THESIS_SCENARIOS, evaluate_batch, pack_scenarios
    from twmr_core.params import DEFAULT_GAINS

    packed = pack_scenarios(THESIS_SCENARIOS)
    noise = np.random.default_rng(0).standard_normal((320, 11))
    genes = np.array(DEFAULT_GAINS["afsmc"]) * (1.0 + 0.01 * noise)
    evaluate_batch("afsmc", genes[:2], packed)  # loaded before the clock starts

    def one():
        evaluate_batch("afsmc", genes, packed)

    ser = par = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        one()
        one()
        ser = min(ser, time.perf_counter() - t0)
        threads = [threading.Thread(target=one) for _ in range(2)]
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        par = min(par, time.perf_counter() - t0)
    return ser, par


def _load_kernels() -> None:
    """Load (or compile) both kernels in this process: a Dask worker's warm-up."""
    import numpy as np

    from twmr_core import THESIS_SCENARIOS, Scenario, evaluate_batch, simulate
    from twmr_core.params import DEFAULT_GAINS

    sc = [Scenario(s.trajectory, s.q0, T=0.01) for s in THESIS_SCENARIOS]
    for c in ("afsmc", "smc"):
        evaluate_batch(c, np.array([DEFAULT_GAINS[c]]), sc)
        simulate(c, DEFAULT_GAINS[c], sc[0])


def startup_section(tab, config: str, repeats: int, ga_alone=None) -> None:
    """``--help`` and input errors against ``python -c pass``; a whole ``twmr tune`` process
    of one run of the experiment file ``config`` (``--controllers afsmc --seeds 1``) against
    that GA run alone: ``ga_alone()`` [s], the same run in this process with the kernel loaded
    and warm (the process's own ``wall_s`` includes the first load of the kernel from the
    cache, which belongs to the start-up), or, without it, the ``wall_s`` of its runs table."""
    import pandas as pd

    py = sys.executable
    bare = _process_wall([py, "-c", "pass"], repeats)
    tab.add("startup", "python -c pass", bare, "s", note="the baseline of the rows below")
    with tempfile.TemporaryDirectory() as tmp:
        bad = Path(tmp) / "bad.toml"
        bad.write_text('name = "bad"\nseedz = [1]\n')
        cases = {"twmr tune --help": (["tune", "--help"], (0,)),
                 "twmr simulate --help": (["simulate", "--help"], (0,)),
                 "twmr tune --config missing.toml": (["tune", "--config", "missing.toml"], (2,)),
                 "twmr tune --config (an unknown key)": (["tune", "--config", str(bad)], (2,))}
        for label, (argv, ok) in cases.items():
            wall = _process_wall([py, "-m", "pipeline.cli", *argv], repeats, cwd=Path(tmp),
                                 ok=ok)
            ratio = wall / bare
            tab.add("startup", label, wall, "s", baseline=bare, ratio=ratio,
                    target=TARGET_STARTUP_RATIO, met=ratio <= TARGET_STARTUP_RATIO,
                    note="a fresh process; ratio: against python -c pass")
        if not Path(config).exists():  # outside the repository: no experiment file to run
            return
        config = str(Path(config).resolve())
        best = None
        for _ in range(max(1, min(repeats, 3))):
            t0 = time.perf_counter()
            done = subprocess.run([py, "-m", "pipeline.cli", "tune", "--config", config,
                                   "--controllers", "afsmc", "--seeds", "1", "--out", tmp,
                                   "--force", "--no-progress"],
                                  capture_output=True, text=True, cwd=ROOT)
            wall = time.perf_counter() - t0
            if done.returncode != 0:
                raise RuntimeError(f"twmr tune failed:\n{done.stderr[-2000:]}")
            name = next(p for p in Path(tmp).iterdir() if (p / "runs.parquet").exists())
            ga = float(pd.read_parquet(name / "runs.parquet")["wall_s"].iloc[0])
            if best is None or wall < best[0]:
                best = (wall, ga)
    wall, wall_s = best
    ga = wall_s if ga_alone is None else ga_alone()
    ratio = wall / ga
    note = ("ratio: against the run's own GA wall time (wall_s of its runs table)"
            if ga_alone is None else
            f"ratio: against the same GA run in this process, kernel warm; the process's own "
            f"wall_s {wall_s:.2f} s")
    tab.add("startup", "whole twmr tune process, --controllers afsmc --seeds 1", wall, "s",
            baseline=ga, ratio=ratio, target=TARGET_PROCESS_RATIO,
            met=ratio <= TARGET_PROCESS_RATIO, note=note)


def report_section(tab, results: Path, batch_s: float, repeats: int) -> None:
    """``twmr report`` on the results in ``results`` (a first build stores its simulations,
    then the best of the next builds), against ``batch_s``, the batch that made them."""
    argv = [sys.executable, "-m", "pipeline.cli", "report", "--results", str(results)]
    with tempfile.TemporaryDirectory() as tmp:
        first = _process_wall([*argv, "--out", str(Path(tmp) / "r1")], 1)
        again = _process_wall([*argv, "--out", str(Path(tmp) / "r2")], max(1, min(repeats, 2)))
    tab.add("report", "twmr report, first build on new results", first, "s",
            baseline=batch_s, ratio=first / batch_s,
            note="simulates what it shows and stores it under report_data/")
    ratio = again / batch_s
    tab.add("report", "twmr report on existing results", again, "s", baseline=batch_s,
            ratio=ratio, target=TARGET_REPORT_RATIO, met=ratio <= TARGET_REPORT_RATIO,
            note="a fresh process; ratio: against the batch that made the results")
