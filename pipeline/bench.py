"""Benchmark the simulator and the GA; print a table, write <out>/bench.parquet.

Every figure is measured in this run next to its baseline and reported with the ratio, so that
a loaded machine moves both alike. Times are the best of several repeats (wall clock).

Sections
--------
kernel      ns per individual-step: the fast SIMD batch kernel (twmr_core.kernels.fast) against the
            jitted reference loop (kernels.reference._run through _batch), against _run.py_func (the
            Python loop calling jitted helpers) and against pure Python (a subprocess with
            NUMBA_DISABLE_JIT=1); the last two on a short horizon
population  one population (30 x the four thesis scenarios x 5 s = 600,000 individual-steps):
            1 thread; 2 threads splitting the (scenario, block) work items; 2 threads and 2
            processes splitting rows (pipeline.parallel.BatchEvaluator)
ga          one default GA run (30 x 30), its wall time split into evaluation and GA overhead
robust      one GA run with a robust fitness over K = 8 perturbed plants against the
            plain GA run of the same experiment, both measured here on 2 threads
scaling     population 30, 300, 3000 and T = 5, 10, 20 s (ns per individual-step stays flat if
            the cost is linear)
compile     the first calls of both kernels (afsmc and smc) in a fresh process: cold (empty
            NUMBA_CACHE_DIR, the reference kernel compiled ahead in a child) and cached, wall
            and CPU time; and cold with nothing compiled ahead
memory      peak RSS of a process that evaluates 30 or 3000 individuals
limits      the command limits and the adaptation freeze against them off (pipeline.bench_limits)
batch       the whole `make tune` batch (2 controllers x 5 seeds) on 2 workers against 1, and
            on a local Dask cluster of 2 worker processes against 2 threads
startup     --help and input errors against `python -c pass`; a whole `twmr tune` process of
            one run against that run's GA
report      `twmr report` on the batch's results (a first build, then one on existing
            results) against the batch that made them

Targets: <= 40 ns per individual-step per core; <= 12 ms per population on 2 cores;
<= 0.5 s per GA run; <= 10 s for `make tune`, and <= 0.55x on 2 workers against 1; a cold
process <= 10x a cached one; 3000 individuals within 50 MB of 30; a K = 8 robust GA run <=
about 8x the plain one; on a 2-process Dask cluster <= 1.2x threading; --help and input errors
<= 5x `python -c pass`; a whole one-run tune process <= 1.5x its GA; the report on existing
results <= 1x the batch.
``--sections`` runs some sections only (``--sections compile``). The compile and memory
sections, which run fresh processes, are in :mod:`pipeline.bench_processes`; batch, startup and
report in :mod:`pipeline.bench_batch`.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from . import bench_batch
from .bench_batch import (
    TARGET_BATCH_RATIO,
    TARGET_DASK_RATIO,
    TARGET_PROCESS_RATIO,
    TARGET_REPORT_RATIO,
    TARGET_STARTUP_RATIO,
    TARGET_TUNE_S,
)
from .bench_processes import (
    TARGET_COLD_RATIO,
    TARGET_RSS_MB,
    compile_section,
    in_fresh_process,
    memory_section,
)

TARGET_NS = 40.0          # per individual-step per core [ns]
TARGET_POP_MS = 12.0      # one population on 2 cores [ms]
TARGET_GA_S = 0.5         # one GA run [s]
ROBUST_DRAWS = 8          # K perturbed plants of the robust row
TARGET_ROBUST_RATIO = 8.0  # a K = 8 robust GA run against the plain one [x]

SECTIONS = ("kernel", "population", "ga", "robust", "scaling", "compile", "memory", "limits",
            "batch", "startup", "report")

# The rows of the population section, by which the 2-core splits are picked.
POP_ONE_THREAD = "fast, 1 thread"
POP_TWO_THREADS = "fast, 2 threads, work items split (tune default)"
POP_TWO_PROCESSES = "fast, 2 processes, rows split (BatchEvaluator)"
TWO_CORE_SPLITS = (POP_TWO_THREADS, POP_TWO_PROCESSES)


DEFAULT_CONFIG = "experiments/thesis.toml"  # relative to the working directory


def add_arguments(p):
    p.add_argument("--out", default="results/bench", help="output folder (default: %(default)s)")
    p.add_argument("--config", default=None,
                   help=f"experiment for the GA rows (default: {DEFAULT_CONFIG}, or the "
                        "built-in defaults where that file is missing); a file given here "
                        "must exist")
    p.add_argument("--repeats", type=int, default=5, help="repeats per timing (default: 5)")
    p.add_argument("--quick", action="store_true",
                   help="small sizes and no `make tune` row: a smoke test, not the targets")
    p.add_argument("--sections", nargs="+", choices=SECTIONS, default=list(SECTIONS),
                   metavar="SECTION",
                   help=f"run only these sections, of {', '.join(SECTIONS)} (default: all)")


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def _best(fn, repeats: int) -> float:
    """Best wall time [s] of ``repeats`` calls of ``fn``."""
    best = math.inf
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


class _Table:
    def __init__(self):
        self.rows = []

    def add(self, section, item, value, unit, baseline=None, ratio=None, target=None,
            met=None, note=""):
        self.rows.append({"section": section, "item": item, "value": float(value), "unit": unit,
                          "baseline": None if baseline is None else float(baseline),
                          "ratio": None if ratio is None else float(ratio),
                          "target": None if target is None else float(target),
                          "met": met, "note": note})

    def frame(self):
        import pandas as pd

        df = pd.DataFrame(self.rows)
        return df.astype({"baseline": float, "ratio": float, "target": float})

    def text(self) -> str:
        def num(x, unit=""):
            if x is None or (isinstance(x, float) and math.isnan(x)):
                return ""
            return f"{x:,.4g}{unit}"

        head = (f"{'section':<10} {'item':<52} {'value':>12} {'unit':<6} {'baseline':>10} "
                f"{'ratio':>8} {'target':>8} {'met':<4} note")
        lines = [head, "-" * len(head)]
        for r in self.rows:
            met = "" if r["met"] is None else ("yes" if r["met"] else "NO")
            lines.append(f"{r['section']:<10} {r['item']:<52} {num(r['value']):>12} "
                         f"{r['unit']:<6} {num(r['baseline']):>10} {num(r['ratio'], 'x'):>8} "
                         f"{num(r['target']):>8} {met:<4} {r['note']}")
        return "\n".join(lines)


def _experiment(path: str | None):
    """The experiment of the GA rows: the file ``path`` (given with --config); without it
    :data:`DEFAULT_CONFIG`, or the built-in defaults where that file is missing (outside the
    repository).

    Raises
    ------
    ConfigError — ``path`` is missing or invalid (the message names it)
    """
    from pipeline.config import experiment_from_dict, load_experiment

    if path is not None:
        return load_experiment(path)
    if Path(DEFAULT_CONFIG).exists():
        return load_experiment(DEFAULT_CONFIG)
    return experiment_from_dict({})


def _population(controller: str, n: int, seed: int = 0) -> np.ndarray:
    """Random genes inside the SPEC §9 default bounds (the GA's starting distribution)."""
    from pipeline.config import experiment_from_dict

    b = experiment_from_dict({}).bounds_array(controller)
    rng = np.random.default_rng(seed)
    return b[:, 0] + (b[:, 1] - b[:, 0]) * rng.random((n, b.shape[0]))


def _FastThreads(controller, packed, nominal, options, n_threads):
    """The tune's default evaluator: ``n_threads`` threads over the fast kernel's (scenario,
    block) work items, pool kept open across calls (a context manager)."""
    from pipeline.parallel import BatchEvaluator

    return BatchEvaluator(controller, packed, nominal, options, n_jobs=n_threads,
                          backend="threading")


class _Timed:
    """Wrap an evaluator and add up the wall time spent in it."""

    def __init__(self, fn):
        self.fn, self.seconds = fn, 0.0

    def __call__(self, genes):
        t0 = time.perf_counter()
        try:
            return self.fn(genes)
        finally:
            self.seconds += time.perf_counter() - t0


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


_PURE_PYTHON = """
import json, time, numpy as np
from twmr_core import Scenario, evaluate_batch
from twmr_core.params import DEFAULT_GAINS
sc = [Scenario("eight", (1.0, 2.0, 1.5707963267948966), T={T})]
g = np.array([DEFAULT_GAINS["afsmc"]])
evaluate_batch("afsmc", g, [Scenario("eight", (1.0, 2.0, 1.5707963267948966), T=0.002)],
               kernel="plain")
best = 1e9
for _ in range(2):
    t0 = time.perf_counter(); evaluate_batch("afsmc", g, sc, kernel="plain")
    best = min(best, time.perf_counter() - t0)
print(json.dumps({{"seconds": best, "steps": sc[0].n}}))
"""


def _kernel_section(tab, packed, repeats, quick):
    from twmr_core import N_LOG, Scenario, evaluate_batch
    from twmr_core.kernels.reference import _run
    from twmr_core.params import DEFAULT_GAINS, ControllerOptions, RobotParams, controller_code

    n_ind = 30
    steps = n_ind * int(packed.ns.sum())
    fast_ns = {}
    for controller in ("afsmc", "smc"):
        genes = np.tile(np.asarray(DEFAULT_GAINS[controller], float), (n_ind, 1))
        evaluate_batch(controller, genes[:1], packed, kernel="fast")
        evaluate_batch(controller, genes[:1], packed, kernel="plain")
        t_fast = _best(lambda g=genes, c=controller: evaluate_batch(c, g, packed, kernel="fast"),
                       repeats)
        t_plain = _best(lambda g=genes, c=controller: evaluate_batch(c, g, packed,
                                                                     kernel="plain"),
                        max(1, repeats // 2))
        ns_f, ns_p = t_fast / steps * 1e9, t_plain / steps * 1e9
        fast_ns[controller] = ns_f
        tab.add("kernel", f"{controller}: fast batch, 1 thread", ns_f, "ns", baseline=ns_p,
                ratio=ns_p / ns_f, target=TARGET_NS, met=ns_f <= TARGET_NS,
                note="per individual-step; baseline: jitted reference loop _run")
    # _run.py_func: the same loop in Python, its helpers still jitted
    opts, nom = ControllerOptions(), RobotParams()
    sc = Scenario("eight", (1.0, 2.0, math.pi / 2), T=0.05 if quick else 0.2)
    args = (controller_code("afsmc"), np.asarray(DEFAULT_GAINS["afsmc"], float),
            opts.to_array(), opts.membership, nom.to_array(), nom.to_array(),
            np.array(sc.q0), sc.dt, sc.n, sc.reference(), np.zeros((0, 2)), np.zeros((0, 5)),
            np.zeros((0, N_LOG)), np.empty(sc.n + 1), np.zeros(18))
    t_py = _best(lambda: _run.py_func(*args), 2)
    ns_py = t_py / sc.n * 1e9
    tab.add("kernel", "afsmc: _run.py_func (jitted helpers)", ns_py, "ns",
            baseline=fast_ns["afsmc"], ratio=ns_py / fast_ns["afsmc"],
            note=f"{sc.n} steps; ratio = this / fast")
    res, _, _ = in_fresh_process(_PURE_PYTHON.format(T=0.05 if quick else 0.2),
                         {"NUMBA_DISABLE_JIT": "1"})
    ns_pure = res["seconds"] / res["steps"] * 1e9
    tab.add("kernel", "afsmc: pure Python (NUMBA_DISABLE_JIT=1)", ns_pure, "ns",
            baseline=fast_ns["afsmc"], ratio=ns_pure / fast_ns["afsmc"],
            note=f"{res['steps']} steps, subprocess; ratio = this / fast")


def _population_section(tab, packed, nominal, options, repeats):
    from pipeline.parallel import BatchEvaluator
    from twmr_core import evaluate_batch

    genes = _population("afsmc", 30, seed=1)
    steps = genes.shape[0] * int(packed.ns.sum())

    def plain():
        return evaluate_batch("afsmc", genes, packed, nominal, options, kernel="plain")

    t_plain = _best(plain, max(1, repeats // 2))
    fast1 = _FastThreads("afsmc", packed, nominal, options, 1)
    t1 = _best(lambda: fast1(genes), repeats)
    tab.add("population", "plain kernel, 1 thread", t_plain * 1e3, "ms",
            note=f"{steps:,} individual-steps (random genes in the GA bounds)")
    tab.add("population", POP_ONE_THREAD, t1 * 1e3, "ms", baseline=t_plain * 1e3,
            ratio=t_plain / t1, note=f"{t1 / steps * 1e9:.1f} ns per individual-step")
    results = {POP_ONE_THREAD: t1}
    with _FastThreads("afsmc", packed, nominal, options, 2) as fast2:
        fast2(genes)
        results[POP_TWO_THREADS] = _best(lambda: fast2(genes), repeats)
    with BatchEvaluator("afsmc", packed, nominal, options, n_jobs=2, backend="loky") as ev:
        ev(genes)  # start the workers and load their JIT cache
        ev(genes)
        results[POP_TWO_PROCESSES] = _best(lambda: ev(genes), repeats)
    for label in TWO_CORE_SPLITS:
        t = results[label]
        ns_core = t * 2 / steps * 1e9
        tab.add("population", label, t * 1e3, "ms", baseline=t1 * 1e3, ratio=t1 / t,
                target=TARGET_POP_MS, met=t * 1e3 <= TARGET_POP_MS,
                note=f"{ns_core:.1f} ns per individual-step per core; ratio: speed-up on 1")
    return results


def fastest_two_core_split(times: dict) -> str:
    """The fastest 2-core split of the population section.

    Parameters
    ----------
    times : {row label: seconds per population} — what :func:`_population_section` returns

    Returns
    -------
    str — one of :data:`TWO_CORE_SPLITS`
    """
    return min(TWO_CORE_SPLITS, key=lambda label: times[label])


def _ga_section(tab, exp, evaluators, quick):
    """GA runs per evaluator (the fastest of three, as everywhere in this bench: the machine is
    shared), and `make tune`."""
    controller, seed = exp.controllers[0], exp.seeds[0]
    walls = {}
    for label, make in evaluators.items():
        with make() as ev:
            timed = _Timed(ev)
            wall, res = _best_ga_run(exp, controller, seed, timed, 1 if quick else 3)
        walls[label] = wall
        n = res.n_evaluations
        tab.add("ga", f"GA run {exp.ga.population}x{exp.ga.generations}, {label}", wall, "s",
                target=TARGET_GA_S, met=wall <= TARGET_GA_S,
                note=f"{controller} seed {seed}, {n} evaluations, no checkpoints")
        tab.add("ga", "  evaluation", timed.seconds, "s", baseline=wall,
                ratio=timed.seconds / wall, note="ratio: share of the run")
        tab.add("ga", "  GA overhead (DEAP, selection, variation, bookkeeping)",
                wall - timed.seconds, "s", baseline=wall, ratio=(wall - timed.seconds) / wall,
                note=f"{(wall - timed.seconds) / exp.ga.generations * 1e3:.2f} ms per generation")
    return walls  # the whole `make tune` batch: the batch section (pipeline.bench_batch)


def _best_ga_run(exp, controller, seed, timed: _Timed, repeats) -> tuple:
    """Best-of-``repeats`` wall time [s] of one GA run of ``exp`` on the evaluator ``timed``
    wraps (JIT and workers warmed first), and that run's result; ``timed.seconds`` is left at
    the fastest run's evaluation time."""
    from pipeline.study.algorithms.ga import run as run_ga
    from pipeline.study.objective import ExperimentFitness

    fit = ExperimentFitness(exp, timed)
    fit(_population(controller, 4))  # warm the workers and the JIT
    best = None
    for _ in range(repeats):
        timed.seconds = 0.0
        t0 = time.perf_counter()
        res = run_ga(exp, controller, seed, fit)
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, res, timed.seconds)
    wall, res, timed.seconds = best
    return wall, res


def _ga_wall(exp, controller, seed, repeats) -> float:
    """Best-of-``repeats`` wall time [s] of one GA run of ``exp`` on 2 threads (fitness on
    ``fitness_scenarios(exp)``)."""
    from pipeline.study.objective import fitness_scenarios
    from twmr_core import pack_scenarios

    packed = pack_scenarios(fitness_scenarios(exp), exp.nominal)
    with _FastThreads(controller, packed, exp.nominal, exp.options, 2) as ev:
        return _best_ga_run(exp, controller, seed, _Timed(ev), repeats)[0]


def _robust_section(tab, exp, quick):
    """A GA run scored over K = 8 perturbed plants (robust = 'mean', the experiment's
    [uncertainty]) against the plain GA run, measured in the same bench run."""
    from pipeline.config import experiment_from_dict

    controller, seed = exp.controllers[0], exp.seeds[0]
    repeats = 1 if quick else 3
    plain = _ga_wall(exp, controller, seed, repeats)
    d = exp.to_dict()
    d["fitness"].update(robust="mean", draws=ROBUST_DRAWS)
    robust = _ga_wall(experiment_from_dict(d, exp.source), controller, seed, repeats)
    ratio = robust / plain
    tab.add("robust", f"GA run, robust fitness over K = {ROBUST_DRAWS} plants", robust, "s",
            baseline=plain, ratio=ratio, target=TARGET_ROBUST_RATIO,
            met=ratio <= TARGET_ROBUST_RATIO,
            note=f"{controller} seed {seed}, 2 threads; baseline: the plain GA run; "
                 f"ratio: robust / plain ({ROBUST_DRAWS}x the scenarios)")


def _scaling_section(tab, scenarios_fn, nominal, options, quick):
    from twmr_core import pack_scenarios

    pops = (30, 100, 300) if quick else (30, 300, 3000)
    horizons = (1.0, 2.0, 4.0) if quick else (5.0, 10.0, 20.0)
    packed = pack_scenarios(scenarios_fn(horizons[0]), nominal)
    ev = _FastThreads("afsmc", packed, nominal, options, 1)
    base = None
    for n in pops:
        genes = _population("afsmc", n, seed=2)
        steps = n * int(packed.ns.sum())
        t = _best(lambda g=genes: ev(g), 3 if n <= 300 else 1)
        ns = t / steps * 1e9
        base = base or ns
        tab.add("scaling", f"population {n}, T = {horizons[0]:g} s", t * 1e3, "ms",
                baseline=base, ratio=ns / base,
                note=f"{ns:.1f} ns per individual-step; ratio: ns/step against the first row")
    genes = _population("afsmc", 30, seed=2)
    base = None
    for T in horizons:
        p = pack_scenarios(scenarios_fn(T), nominal)
        e = _FastThreads("afsmc", p, nominal, options, 1)
        steps = 30 * int(p.ns.sum())
        t = _best(lambda e=e: e(genes), 3)
        ns = t / steps * 1e9
        base = base or ns
        tab.add("scaling", f"population 30, T = {T:g} s", t * 1e3, "ms", baseline=base,
                ratio=ns / base,
                note=f"{ns:.1f} ns per individual-step; ratio: ns/step against the first row")


# --------------------------------------------------------------------------------------------
# Command
# --------------------------------------------------------------------------------------------


def run(args) -> int:
    from pipeline.errors import UserError
    from pipeline.parallel import BatchEvaluator
    from pipeline.storage import provenance, write_table
    from pipeline.study.objective import fitness_scenarios
    from pipeline.writer import output_folder
    from twmr_core import THESIS_SCENARIOS, Scenario, pack_scenarios
    from twmr_core.kernels import fast

    if args.repeats < 1:
        raise UserError(f"--repeats must be >= 1, got {args.repeats}")
    # refused before the minutes of measuring, not after
    out = output_folder(args.out, "--out")
    near = next(p for p in (out, *out.parents) if p.exists())
    if not near.is_dir() or not os.access(near, os.W_OK | os.X_OK):
        raise UserError(f"--out {out}: no permission to write in {near}")
    exp = _experiment(args.config)
    nominal, options = exp.nominal, exp.options
    packed = pack_scenarios(fitness_scenarios(exp), nominal)
    if not fast.supports(packed.plants, packed.noises, options.membership):
        raise UserError(f"{exp.source}: the fast kernel does not cover this experiment (DC "
                        "motor or measurement noise); the benchmark measures it")
    thesis = pack_scenarios(THESIS_SCENARIOS, nominal)
    tab = _Table()
    t_start = time.perf_counter()
    load0 = os.getloadavg()

    def step(name, fn, *a):
        t0 = time.perf_counter()
        print(f"twmr bench: {name} ...", file=sys.stderr, flush=True)
        r = fn(*a)
        print(f"twmr bench: {name} done in {time.perf_counter() - t0:.1f} s", file=sys.stderr,
              flush=True)
        return r

    wanted = set(args.sections)
    if "kernel" in wanted:
        step("kernel", _kernel_section, tab, thesis, args.repeats, args.quick)
    best2 = None
    if "population" in wanted:
        pop = step("population", _population_section, tab, thesis, nominal, options,
                   args.repeats)
        best2 = fastest_two_core_split(pop)
    evaluators = {
        "1 thread": lambda: _FastThreads(exp.controllers[0], packed, nominal, options, 1),
        "2 threads, work items split": lambda: _FastThreads(exp.controllers[0], packed, nominal,
                                                            options, 2),
        "2 processes (loky, rows split)": lambda: BatchEvaluator(
            exp.controllers[0], packed, nominal, options, n_jobs=2, backend="loky"),
    }
    if "ga" in wanted:
        step("ga", _ga_section, tab, exp, evaluators, args.quick)

    def scenarios_fn(T):
        return [Scenario(s.trajectory, s.q0, T=T, dt=s.dt, plant=s.plant) for s in
                fitness_scenarios(exp)]

    if "robust" in wanted:
        step("robust", _robust_section, tab, exp, args.quick)
    if "scaling" in wanted:
        step("scaling", _scaling_section, tab, scenarios_fn, nominal, options, args.quick)
    if "compile" in wanted:
        step("compile", compile_section, tab)
    if "memory" in wanted:
        step("memory", memory_section, tab, args.quick)
    if "limits" in wanted:
        from pipeline.bench_limits import limits_section

        step("limits", limits_section, tab, _population("afsmc", 30, seed=1), options,
             args.repeats)
    if wanted & {"batch", "startup", "report"}:
        with tempfile.TemporaryDirectory() as results:
            batch_s = None
            if "batch" in wanted or "report" in wanted:
                batch_s = step("batch", bench_batch.batch_section, tab, exp, Path(results),
                               args.quick or "batch" not in wanted,
                               min(args.repeats, 3) if "batch" in wanted else 1)
            if "startup" in wanted:
                step("startup", bench_batch.startup_section, tab,
                     args.config or DEFAULT_CONFIG, args.repeats,
                     lambda: _ga_wall(exp, "afsmc", 1, args.repeats))
            if "report" in wanted:
                step("report", bench_batch.report_section, tab, Path(results), batch_s,
                     args.repeats)

    load1 = os.getloadavg()
    text = tab.text()
    print(text)
    split = ("" if best2 is None else
             f"fastest 2-core split per generation: {best2} ({pop[best2] * 1e3:.2f} ms); ")
    print(f"\n{split}load average {load0[0]:.2f} -> {load1[0]:.2f} on {os.cpu_count()} CPUs; "
          f"bench wall {time.perf_counter() - t_start:.0f} s")
    meta = provenance(exp.to_dict(), command="twmr bench", quick=bool(args.quick),
                      sections=list(args.sections),
                      repeats=args.repeats, cpu_count=os.cpu_count(),
                      load_average=[load0[0], load1[0]], fastest_2core_split=best2,
                      block=fast.BLOCK, targets={"ns_per_step": TARGET_NS,
                                                 "population_ms": TARGET_POP_MS,
                                                 "ga_s": TARGET_GA_S, "tune_s": TARGET_TUNE_S,
                                                 "batch_ratio": TARGET_BATCH_RATIO,
                                                 "dask_ratio": TARGET_DASK_RATIO,
                                                 "startup_ratio": TARGET_STARTUP_RATIO,
                                                 "process_ratio": TARGET_PROCESS_RATIO,
                                                 "report_ratio": TARGET_REPORT_RATIO,
                                                 "cold_ratio": TARGET_COLD_RATIO,
                                                 "rss_mb": TARGET_RSS_MB,
                                                 "robust_ratio": TARGET_ROBUST_RATIO})
    path = write_table(tab.frame(), out / "bench.parquet", meta)
    print(f"wrote {path}")
    return 0

