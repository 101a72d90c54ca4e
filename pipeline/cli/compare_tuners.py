"""Compare the built-in tuning algorithms on one experiment's fitness and budget.

Runs every single-objective algorithm of the registry (ga: the thesis's genetic algorithm; cmaes:
active CMA-ES with IPOP restarts; jade: adaptive differential evolution with surrogate
screening; nsga2 only when --algorithms names it), and, where Optuna is installed (the `peers`
extra, which `make install` installs), the outside reference optuna_cmaes (Optuna's
CmaEsSampler on the experiment's bounds), for every controller and seed, on the fitness
`twmr tune` uses (the experiment's aggregate over its fitness scenarios, through the fast
kernel), each run with the same budget of evaluations
(default: ga.population x ga.generations, 900 for the thesis; one evaluation is one gene vector
through the fitness). The experiment's own ga.algorithm is not used: every algorithm named by
--algorithms runs. Writes into OUT:

  tuners.parquet   one row per run and evaluation count: algorithm, controller, seed, budget,
                   n_evals (1 .. the evaluations the run spent), best (the best fitness among
                   the first n_evals evaluations), wall_s (the run's wall time [s])
  tuners.png       median and interquartile band of the best fitness over the seeds against
                   the evaluations, one panel per controller

and prints, per controller, the median, best and worst best fitness over the seeds after a
third, two thirds and all of the budget (300, 600, 900 for the thesis; a run that spent fewer,
as the GA does, counts with its final best), the two-sided Mann-Whitney U p-value of each
algorithm against the thesis GA, each algorithm's mean wall time per run, and the evaluations
each run needed to reach --target (default: the reference's final median). `twmr report`
shows the table and the figure when results/tuners/tuners.parquet exists.

On a constrained experiment (fitness.constraints) only the algorithms that handle constraints
run: by default the experiment's own (nsga2 with one objective is the constrained GA, the
reference; it spends ga.population x (ga.generations + 1) evaluations), jade, ga, and
optuna_tpe (Optuna's TPESampler with constraints_func) where Optuna is installed. Every figure
is then of the feasible evaluations: the share of runs that found one (tuners.parquet column
feasible), and the median, best and worst best feasible fitness of those runs
(best_feasible).

Identical seeds give identical tables for any --n-jobs and backend (the wall times aside).

examples:
  twmr compare-tuners --config experiments/thesis.toml --seeds 1..10
  twmr compare-tuners --config experiments/thesis.toml --seeds 1 2 3 --algorithms ga jade
  twmr compare-tuners --config experiments/thesis.toml --seeds 1..5,11 --budget 300 --out /tmp/t
"""

from __future__ import annotations

import math

from ..backends import BACKENDS
from ..errors import UserError
from ..study.algorithms import SINGLE_OBJECTIVE


def parse_seeds(items) -> list:
    """Seeds from the command line: integers and inclusive ranges ``A..B``, each item possibly a
    comma-separated list, e.g. ``["1..10"]``, ``["1", "2", "3"]`` or ``["1..3,7"]``.

    Raises
    ------
    UserError — an item that is neither, an empty range, or more than
        :data:`pipeline.resources.MAX_SEEDS` seeds (the values themselves are checked with the
        experiment's)
    """
    from ..config import MAX_SEEDS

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
                if len(out) + hi - lo + 1 > MAX_SEEDS:  # counted before it is expanded
                    raise UserError(f"--seeds: {part!r} is {hi - lo + 1:,} seeds, more than the "
                                    f"{MAX_SEEDS:,} one command runs")
                out.extend(range(lo, hi + 1))
            elif part:
                try:
                    out.append(int(part))
                except ValueError:
                    raise UserError(f"--seeds: {part!r} is not an integer") from None
    return out


def add_arguments(p):
    p.add_argument("--config", required=True, help="experiment TOML file (see experiments/)")
    p.add_argument("--out", default="results/tuners",
                   help="folder of tuners.parquet and tuners.png (default: results/tuners, "
                        "where twmr report looks)")
    p.add_argument("--seeds", nargs="+", metavar="SEED",
                   help="seeds: integers and ranges A..B, e.g. 1..10, 1 2 3 or 1..5,11 "
                        "(default: the experiment's)")
    p.add_argument("--controllers", nargs="+", metavar="NAME",
                   help="override the experiment's controllers (afsmc, smc, kanayama)")
    p.add_argument("--algorithms", nargs="+", metavar="NAME",
                   help="algorithms to compare (default: the single-objective ones, "
                        f"{', '.join(SINGLE_OBJECTIVE)}, and optuna_cmaes where Optuna is "
                        "installed)")
    p.add_argument("--budget", type=int, default=None, metavar="N",
                   help="evaluations per run, a multiple of ga.population (default: "
                        "ga.population x ga.generations)")
    p.add_argument("--target", type=float, default=None, metavar="OBJECTIVE",
                   help="report the evaluations each run needed to reach a feasible fitness "
                        "<= OBJECTIVE (default, per controller: the reference's final median)")
    p.add_argument("--n-jobs", type=int, default=2,
                   help="parallel workers per batch (default: 2)")
    p.add_argument("--backend", default="threading", choices=BACKENDS,
                   help="how each batch is split over --n-jobs workers (default: threading)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="dask.distributed scheduler address, with --backend dask")
    p.add_argument("--wait", action="store_true",
                   help="when another twmr process is writing OUT, wait for it to end "
                        "(default: fail at once, naming it)")


def run(args) -> int:
    from pathlib import Path

    from ..compare_tuners import compare_tuners, reference_of, summary, with_budget
    from ..config import load_experiment
    from ..report.figures.tuners import convergence_figure
    from ..study.algorithms.driver import budget
    from .overrides import with_flags

    if args.target is not None and not math.isfinite(args.target):
        raise UserError(f"--target {args.target}: give a finite objective")
    exp = load_experiment(args.config)
    flags = {}
    if args.seeds is not None:
        flags["--seeds"] = ("seeds", parse_seeds(args.seeds))
    if args.controllers is not None:
        flags["--controllers"] = ("controllers", args.controllers)
    exp = with_flags(exp, flags)
    exp = with_budget(exp, args.budget)
    table = compare_tuners(exp, args.out, algorithms=args.algorithms, n_jobs=args.n_jobs,
                           backend=args.backend, scheduler=args.scheduler, wait=args.wait,
                           figure=convergence_figure)
    print(f"experiment {exp.name}: budget {budget(exp)} evaluations per run, "
          f"seeds {', '.join(map(str, exp.seeds))}")
    reference = exp.ga.algorithm if exp.fitness.constraints else None
    print(summary(table, reference_of(table, reference), args.target))
    out = Path(args.out)
    print(f"table: {out / 'tuners.parquet'}\nfigure: {out / 'tuners.png'}")
    return 0
