"""`twmr`: the command line. Each subcommand lives in its own module of ``pipeline`` with two
functions, ``add_arguments(parser)`` and ``run(args) -> int``; this file only dispatches.

Errors that the user can fix (bad input, a missing file) are raised as :class:`UserError` or
``ValueError`` and printed as one line ``twmr <command>: error: ...`` with exit status 2; nothing
is written in that case.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .errors import UserError

COMMANDS = {
    "simulate": ("pipeline.simulate_cmd", "run one closed-loop simulation, write its time series"),
    "tune": ("pipeline.tune", "tune controller gains with the GA over an experiment file"),
    "report": ("pipeline.report", "build report/ (tables, figures) from results/"),
    "robustness": ("pipeline.robustness", "Monte Carlo robustness of tuned gains"),
    "bench": ("pipeline.bench", "performance benchmark of the simulator and the GA"),
}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser(available=None) -> argparse.ArgumentParser:
    parser = _Parser(
        prog="twmr",
        description="Trajectory-tracking control of a differential-drive mobile robot: "
                    "AFSMC/SMC/Kanayama + NPID + computed torque, tuned by a genetic algorithm.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, (modname, helptext) in COMMANDS.items():
        if available is not None and name not in available:
            continue
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name == modname:
                continue  # not built yet
            raise
        p = sub.add_parser(name, help=helptext, description=(mod.__doc__ or helptext).strip(),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run, _parser=p)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except (UserError, ValueError, OSError) as exc:
        # OSError: a missing file, a full disk, no permission, a directory where a file goes
        args._parser.exit(2, f"twmr {args.command}: error: {exc}\n")
    except KeyboardInterrupt:
        print(f"twmr {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
