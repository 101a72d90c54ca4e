"""Build the report from the tune results: report/README.md with its tables and figures.

Reads every experiment folder under --results (one subfolder per tune, each rebuilt from the
config its own tables store: no experiment file is needed) and, when present, the
robustness.parquet tables and results/tuners (which `make report` produces first). The main
experiment, shown first, is --config's when given, else `thesis` when present, else the first
folder. Writes into --out: README.md (the sections: setup, tuning, tracking, controllers,
feasibility, reproduction notes where the thesis applies, figures, robustness, tuners, the real
robot), tables/*.csv (every table the page shows), figures/*.png, headline.md (the headline
table, to paste into a top-level README; its link assumes --out report) and, on the thesis's
robot, data/thesis_gains_trajectories.parquet (the thesis's gains simulated). The simulations
the report shows are stored in --results/report_data and read back while the results do not
change, and so is the finished report: a report of results, code and libraries that have not
changed since the last build is that build, copied into --out in seconds (--no-store: keep
nothing, reuse nothing).

The report tunes nothing unless asked: with --tune and --config, a main experiment that has no
results under --results is tuned into --results first.

examples:
  twmr report --results results --out report
  twmr report --results /tmp/res --tune --config experiments/thesis.toml
"""

# argparse only; the work is in pipeline.report_data and pipeline.report, imported when the
# command runs (so that --help does not load the simulator). Tuning what is missing is this
# command's job, never the report library's.

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import UserError


def add_arguments(p):
    p.add_argument("--results", default="results",
                   help="folder of the tune results, one subfolder per experiment "
                        "(default: results)")
    p.add_argument("--out", default="report", help="output folder (default: report)")
    p.add_argument("--config", default=None,
                   help="the main experiment's file: shown first, and what --tune tunes "
                        "(default: none; every experiment is read from its own results)")
    p.add_argument("--tune", dest="tune", action="store_true",
                   help="tune --config into --results first when it has no results "
                        "there")
    p.add_argument("--no-tune", dest="tune", action="store_false",
                   help="never tune (the default): report what --results holds")
    p.add_argument("--n-jobs", type=int, default=2,
                   help="workers of the --tune run (default: 2)")
    p.add_argument("--no-store", action="store_true",
                   help="do not keep the report's simulations, nor the finished report, in "
                        "--results/report_data (and do not reuse them)")
    p.set_defaults(tune=False)


def prepare_results(results: Path, config: str | None = None, n_jobs: int = 2,
                    tune: bool = False) -> str | None:
    """Make sure ``results`` holds something to report; with ``tune``, tune ``config`` into it
    first when it holds no results for that experiment.

    Parameters
    ----------
    results : the results root (the folder the user named)
    config : path of the main experiment's TOML file, or None: every experiment is read from
        its results' metadata and none is tuned
    n_jobs : workers of that tune run
    tune : True: tune the missing main experiment into ``results``; False: report what
        ``results`` holds

    Returns
    -------
    str or None — the main experiment's name (None: no ``config``, the report's default)

    Raises
    ------
    UserError — nothing to report (and, with ``tune``, nothing to tune it from); ``results``
    is one experiment's folder rather than the folder that holds them
    """
    from ..config import load_experiment
    from ..report.results import find_result_sets

    if (results / "runs.parquet").exists():
        raise UserError(f"--results {results} is one experiment's folder: give the folder "
                        f"that holds it (--results {results.parent})")
    if config is None and tune:
        raise UserError("--tune needs --config FILE: the experiment to tune into --results")
    found = find_result_sets(results)
    if config is None:
        if not found:
            raise UserError(f"no tune results under {results} (no */runs.parquet): run "
                            f"twmr tune --config FILE --out {results} first")
        return None
    if not Path(config).exists():
        raise UserError(f"--config {config}: no such file")
    name = load_experiment(config).name
    missing = not (results / name / "runs.parquet").exists()
    if found and not missing:
        return name
    if not tune:
        if not found:
            raise UserError(f"no tune results under {results} (no */runs.parquet): run "
                            f"twmr tune --config {config} --out {results} first, or give "
                            "--tune")
        print(f"twmr report: {results / name} has no results (--tune tunes it first): "
              f"reporting {', '.join(p.name for p in found)} only", file=sys.stderr)
        return name
    from ..tune import summary, tune_experiment

    print(f"twmr report: no results for {name} under {results}; running twmr tune --config "
          f"{config} --out {results} first", file=sys.stderr)
    print(summary(tune_experiment(load_experiment(config), results, n_jobs=n_jobs)))
    if not find_result_sets(results):
        raise UserError(f"twmr tune wrote no results under {results}")
    return name


def run(args) -> int:
    from ..report_store import build_key, reuse_build
    from ..writer import refuse_snapshot, replaced_folder

    results = Path(args.results)
    if Path(args.out).resolve() == results.resolve():
        raise UserError("--out must differ from --results")
    out = replaced_folder(args.out, "--out", results)
    refuse_snapshot(results, "--results")  # a snapshot's folders would read as experiments
    name = prepare_results(results, args.config, args.n_jobs, tune=args.tune)
    key = None if args.no_store else build_key(results, name)
    if key is not None and reuse_build(results, out, key):
        # nothing it is built from changed: neither the simulator nor matplotlib is loaded
        print("report: the results, the code and the libraries are those of the kept build "
              f"{key[:12]} (in {results}/report_data/builds): reused", file=sys.stderr)
    else:
        from ..report_data import make_report

        make_report(results, out, log=lambda s: print(s, file=sys.stderr), main=name,
                    store=not args.no_store, build_key=key)
    print(f"wrote {out / 'README.md'}")
    return 0
