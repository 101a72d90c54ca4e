"""Compare the built-in tuning algorithms on one experiment's fitness and budget.

Runs every algorithm of :data:`ALGORITHMS` ("ga" is the thesis GA, :func:`pipeline.ga.run_ga`)
for every controller and seed of the experiment, on the fitness ``twmr tune`` uses (the
experiment's aggregate over ``exp.fitness_scenarios()`` through the fast kernel), with the
budget ``ga.population * ga.generations`` evaluations (900 for the thesis), and writes under
OUT/<experiment>/:

  tuners.parquet   one row per run and evaluation count: algorithm, controller, seed, n_evals
                   (1 .. the evaluations the run spent), best (the best fitness among the first
                   n_evals evaluations), wall_s (the run's wall time [s])
  tuners.png       the convergence figure: median and interquartile band of the best fitness
                   over the seeds against the evaluations, one panel per controller

and prints, per controller, the median, best and worst of the best fitness after 300, 600 and
900 evaluations (a run that spent fewer counts with its final best), each algorithm's wall time
per run, and the two-sided Mann-Whitney U test of each algorithm against the thesis GA.

examples:
  twmr compare-tuners --config experiments/thesis.toml --seeds 1..10
  twmr compare-tuners --config experiments/thesis.toml --seeds 1 2 3 --algorithms ga cmaes
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from twmr_core import pack_scenarios

from .config import Experiment, load_experiment
from .errors import UserError
from .ga import ExperimentFitness, run_ga
from .parallel import BACKENDS, BatchEvaluator
from .storage import provenance, write_table
from .study.algorithms import cmaes, jade

# The built-in algorithms, the thesis GA first (the reference of the tests). When the algorithm
# registry (pipeline.study.algorithms.ALGORITHMS) lands, this becomes that registry.
ALGORITHMS = {"ga": run_ga, "cmaes": cmaes.run, "jade": jade.run}
REFERENCE = "ga"
CHECKPOINTS = (300, 600, 900)
TUNERS_COLUMNS = ("algorithm", "controller", "seed", "n_evals", "best", "wall_s")


def parse_seeds(items) -> list:
    """Seeds from the command line: integers and inclusive ranges ``A..B``, e.g. ``1..10``."""
    out = []
    for item in items:
        for part in str(item).split(","):
            if ".." in part:
                a, b = part.split("..", 1)
                try:
                    lo, hi = int(a), int(b)
                except ValueError:
                    raise UserError(f"--seeds: {part!r} is not a range A..B of integers") from None
                if hi < lo:
                    raise UserError(f"--seeds: empty range {part!r}")
                out.extend(range(lo, hi + 1))
            elif part:
                try:
                    out.append(int(part))
                except ValueError:
                    raise UserError(f"--seeds: {part!r} is not an integer") from None
    return out


# --------------------------------------------------------------------------------------------
# Statistics
# --------------------------------------------------------------------------------------------


def _exact_u_pmf(n1: int, n2: int) -> np.ndarray:
    """Probability of each U = 0 .. n1 n2 when both samples come from one continuous law
    (the recursion of Mann and Whitney 1947: counts c(n1, n2, u) over the orderings)."""
    # c[i][j] is the count vector for sample sizes (i, j); c(i, j, u) = c(i - 1, j, u - j)
    # + c(i, j - 1, u)
    c = [[None] * (n2 + 1) for _ in range(n1 + 1)]
    for i in range(n1 + 1):
        for j in range(n2 + 1):
            if i == 0 or j == 0:
                c[i][j] = np.ones(1, dtype=float)
                continue
            v = np.zeros(i * j + 1)
            a, b = c[i - 1][j], c[i][j - 1]
            v[j:j + len(a)] += a
            v[:len(b)] += b
            c[i][j] = v
    counts = c[n1][n2]
    return counts / counts.sum()


def mann_whitney_u(x, y) -> tuple:
    """Two-sided Mann-Whitney U test of ``x`` against ``y``.

    scipy.stats.mannwhitneyu where scipy is installed; otherwise the exact null distribution
    when there are no ties (and both samples have at most 50 values), else the normal
    approximation with the tie correction and a continuity correction (scipy's defaults).

    Parameters
    ----------
    x, y : array_like, 1-D

    Returns
    -------
    (U, p) : U of ``x`` (number of pairs with x > y, ties counting 1/2), two-sided p-value
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    try:
        from scipy.stats import mannwhitneyu
    except ImportError:
        pass
    else:
        r = mannwhitneyu(x, y, alternative="two-sided")
        return float(r.statistic), float(r.pvalue)
    n1, n2 = len(x), len(y)
    both = np.concatenate([x, y])
    ranks = pd.Series(both).rank(method="average").to_numpy()
    u = float(ranks[:n1].sum() - n1 * (n1 + 1) / 2.0)
    ties = pd.Series(both).value_counts().to_numpy()
    if (ties == 1).all() and max(n1, n2) <= 50:
        pmf = _exact_u_pmf(n1, n2)
        k = int(round(max(u, n1 * n2 - u)))
        return u, float(min(1.0, 2.0 * pmf[k:].sum()))
    n = n1 + n2
    mu = n1 * n2 / 2.0
    var = n1 * n2 / 12.0 * ((n + 1) - (ties ** 3 - ties).sum() / (n * (n - 1)))
    if var <= 0:
        return u, 1.0
    z = (abs(u - mu) - 0.5) / math.sqrt(var)
    return u, float(min(1.0, math.erfc(max(z, 0.0) / math.sqrt(2.0))))


# --------------------------------------------------------------------------------------------
# The comparison
# --------------------------------------------------------------------------------------------


def best_so_far(algorithm: str, controller: str, seed: int, res) -> pd.DataFrame:
    """One run's rows of ``tuners.parquet``: the best fitness after every evaluation count."""
    fit = res.evaluations()[2]
    return pd.DataFrame({"algorithm": algorithm, "controller": controller,
                         "seed": np.int64(seed), "n_evals": np.arange(1, len(fit) + 1),
                         "best": np.minimum.accumulate(fit), "wall_s": float(res.wall_s)})


def compare_tuners(exp: Experiment, out: str | Path = "results", *, algorithms=None,
                   n_jobs: int = 2, backend: str = "threading",
                   scheduler: str | None = None) -> pd.DataFrame:
    """Run every algorithm on every controller and seed of ``exp``; write tuners.parquet and
    tuners.png under ``out/<name>/``.

    Parameters
    ----------
    exp : Experiment — controllers, seeds, fitness and budget of the comparison
    out : path — results root
    algorithms : sequence of str, optional — names in :data:`ALGORITHMS` (default: all)
    n_jobs, backend, scheduler : how each batch is split (see pipeline.parallel); the results
        do not depend on them

    Returns
    -------
    DataFrame — the tuners table (:data:`TUNERS_COLUMNS`)
    """
    names = list(ALGORITHMS) if algorithms is None else list(algorithms)
    unknown = [a for a in names if a not in ALGORITHMS]
    if unknown:
        raise UserError(f"unknown algorithm {', '.join(unknown)}; choose from "
                        f"{', '.join(ALGORITHMS)}")
    packed = pack_scenarios(exp.fitness_scenarios(), exp.nominal)
    parts = []
    for controller in exp.controllers:
        with BatchEvaluator(controller, packed, exp.nominal, exp.options, n_jobs=n_jobs,
                            backend=backend, scheduler=scheduler) as evaluator:
            fitness = ExperimentFitness(exp, evaluator)
            # warm up (kernel loading, the worker pool) so that no run's wall time pays for it
            fitness(exp.bounds_array(controller).mean(axis=1)[None, :])
            # seed-major, so that a change of the machine's load hits every algorithm alike
            for seed in exp.seeds:
                for name in names:
                    res = ALGORITHMS[name](exp, controller, seed, fitness)
                    parts.append(best_so_far(name, controller, seed, res))
    table = pd.concat(parts, ignore_index=True)[list(TUNERS_COLUMNS)]
    out_dir = Path(out) / exp.name
    out_dir.mkdir(parents=True, exist_ok=True)
    write_table(table, out_dir / "tuners.parquet",
                provenance(exp.to_dict(), experiment=exp.name, config_hash=exp.config_hash(),
                           table="tuners", algorithms=names,
                           execution={"n_jobs": n_jobs, "backend": backend}))
    convergence_figure(table, out_dir / "tuners.png", exp.fitness.metric)
    return table


def best_at(table: pd.DataFrame, n_evals: int) -> pd.DataFrame:
    """Best fitness of every run after ``n_evals`` evaluations (its final best if it spent
    fewer): columns algorithm, controller, seed, best."""
    t = table[table["n_evals"] <= n_evals]
    return t.groupby(["algorithm", "controller", "seed"], sort=False)["best"].min().reset_index()


def summary(table: pd.DataFrame, checkpoints=CHECKPOINTS, reference: str = REFERENCE) -> str:
    """Median / best / worst after each checkpoint, wall time per run, and the Mann-Whitney U
    p-value against ``reference`` (the thesis GA), per controller."""
    blocks = []
    wall = (table.groupby(["algorithm", "controller", "seed"])["wall_s"].first()
            .groupby(level=["algorithm", "controller"]).mean())
    for controller in table["controller"].unique():
        rows = []
        for n in checkpoints:
            b = best_at(table[table["controller"] == controller], n)
            ref = b.loc[b["algorithm"] == reference, "best"].to_numpy()
            for algo in b["algorithm"].unique():
                v = b.loc[b["algorithm"] == algo, "best"].to_numpy()
                p = (mann_whitney_u(v, ref)[1] if algo != reference and len(ref) and len(v)
                     else np.nan)
                rows.append({"evals": n, "algorithm": algo, "median": np.median(v),
                             "best": v.min(), "worst": v.max(), "seeds": len(v),
                             f"p_vs_{reference}": p,
                             "wall_s/run": wall.loc[(algo, controller)]})
        blocks.append(f"{controller}:\n" + pd.DataFrame(rows).to_string(
            index=False, float_format=lambda v: f"{v:.4g}"))
    return "\n\n".join(blocks)


def convergence_figure(table: pd.DataFrame, path: str | Path, metric: str = "itae") -> Path:
    """Median and interquartile band (over the seeds) of the best fitness against the number of
    evaluations, one panel per controller, one colour per algorithm; log fitness axis, limited
    to the range after the first 10 % of the evaluations (before that, divergence penalties of
    1e9 and more would flatten every curve)."""
    from .figures import _save, colours, plt

    ctrls = list(table["controller"].unique())
    algos = list(table["algorithm"].unique())
    col = colours(algos)
    fig, axes = plt.subplots(1, len(ctrls), figsize=(5.6 * len(ctrls), 4.2), squeeze=False)
    for ax, controller in zip(axes[0], ctrls, strict=True):
        lo, hi = np.inf, 0.0
        for algo in algos:
            t = table[(table["controller"] == controller) & (table["algorithm"] == algo)]
            # a run that spent fewer evaluations keeps its final best up to the longest run
            wide = t.pivot(index="n_evals", columns="seed", values="best").ffill()
            q = wide.quantile([0.25, 0.5, 0.75], axis=1).T
            ax.fill_between(q.index, q[0.25], q[0.75], color=col[algo], alpha=0.25, lw=0)
            ax.plot(q.index, q[0.5], color=col[algo], lw=1.6,
                    label=f"{algo} (median, {wide.shape[1]} seeds)")
            late = q[q.index >= 0.1 * q.index.max()]
            lo, hi = min(lo, late[0.25].min()), max(hi, late[0.75].max())
        ax.set_yscale("log")
        if 0 < lo <= hi:
            ax.set_ylim(lo / 1.2, hi * 1.2)
        ax.set_xlabel("evaluations (gene vectors through the fitness) [-]")
        ax.set_ylabel(f"best fitness so far: {metric.upper()} summed over the scenarios")
        ax.set_title(f"{controller}: median and interquartile band over the seeds")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def add_arguments(p):
    p.add_argument("--config", required=True, help="experiment TOML file (see experiments/)")
    p.add_argument("--out", default="results",
                   help="results root; the table goes to OUT/<experiment>/ (default: results)")
    p.add_argument("--seeds", nargs="+", metavar="SEED",
                   help="seeds, e.g. 1..10 or 1 2 3 (default: the experiment's)")
    p.add_argument("--controllers", nargs="+", metavar="NAME",
                   help="override the experiment's controllers")
    p.add_argument("--algorithms", nargs="+", metavar="NAME",
                   help=f"algorithms to compare (default: all of {', '.join(ALGORITHMS)})")
    p.add_argument("--n-jobs", type=int, default=2, help="parallel workers (default: 2)")
    p.add_argument("--backend", default="threading", choices=BACKENDS,
                   help="how each batch is split over --n-jobs workers (default: threading)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="dask.distributed scheduler address, with --backend dask")


def run(args) -> int:
    exp = load_experiment(args.config)
    overrides = {}
    if args.seeds is not None:
        overrides["seeds"] = parse_seeds(args.seeds)
    if args.controllers is not None:
        overrides["controllers"] = args.controllers
    if overrides:
        exp = exp.with_overrides(**overrides)
    table = compare_tuners(exp, args.out, algorithms=args.algorithms, n_jobs=args.n_jobs,
                           backend=args.backend, scheduler=args.scheduler)
    print(f"experiment {exp.name}: budget {exp.ga.population * exp.ga.generations} "
          f"evaluations per run, seeds {', '.join(map(str, exp.seeds))}")
    print(summary(table))
    out_dir = Path(args.out) / exp.name
    print(f"table: {out_dir / 'tuners.parquet'}\nfigure: {out_dir / 'tuners.png'}")
    return 0
