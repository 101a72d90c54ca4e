"""`twmr`: the command line. Each subcommand is a module with two functions,
``add_arguments(parser)`` and ``run(args) -> int``; this package only parses and dispatches.

A subcommand's module is imported only when that subcommand runs (or its ``--help`` is asked),
so that ``twmr --help`` and ``twmr tune --help`` import no numerical library.

As a program (the ``twmr`` script, ``python -m pipeline.cli``) it ends through
:func:`program`, which skips the interpreter's teardown once the output is flushed.

Errors that the user can fix (bad input, a bad experiment file, a missing file) are raised as
:class:`pipeline.errors.UserError` (:class:`pipeline.config.ConfigError` is one) and printed as
one line ``twmr <command>: error: ...`` with exit status 2; nothing is written in that case. An
``OSError`` (no such file, a full disk, no permission) is the user's machine, not a bug, and
is printed the same way. Any other exception is a bug in twmr: its traceback is printed, then
one line that says so, with exit status 1.
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import os
import re
import sys
import threading
import traceback
import warnings

from ..errors import UserError

# name -> (module with add_arguments and run, one-line help)
COMMANDS = {
    "simulate": ("pipeline.cli.simulate", "run one closed-loop simulation, or replay tuned or "
                                          "exported gains on an experiment's scenarios"),
    "tune": ("pipeline.cli.tune", "tune controller gains (GA, NSGA-II, CMA-ES, JADE) over an "
                                  "experiment file"),
    "report": ("pipeline.cli.report", "build report/ (tables, figures) from results/"),
    "path": ("pipeline.cli.path", "preview a scenario's reference path (x-y, v_r, omega_r) "
                                  "before tuning"),
    "export": ("pipeline.cli.export", "write a tune's chosen gains with what they need to run "
                                      "(JSON, YAML, ROS 2 parameter file)"),
    "robustness": ("pipeline.cli.robustness", "Monte Carlo robustness of tuned gains"),
    "compare-tuners": ("pipeline.cli.compare_tuners",
                       "run the single-objective tuners on one fitness and budget, compare"),
    "bench": ("pipeline.bench", "performance benchmark of the simulator and the GA"),
}


_NEGATIVE_NUMBER = re.compile(r"^-(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf(?:inity)?|nan)$",
                              re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors, and negative numbers in any float notation (-1e308,
    -.5, -inf) read as values, not as options: argparse's own test knows only -1 and -1.5."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _command_of(argv) -> str | None:
    """The subcommand named in ``argv`` (its first word that is one), or None."""
    return next((a for a in argv if a in COMMANDS), None)


def build_parser(available=None, argv=None) -> argparse.ArgumentParser:
    """The `twmr` parser.

    Parameters
    ----------
    available : iterable of str, optional — the subcommands to offer (default: all); each one
        listed is loaded with its arguments
    argv : list of str, optional — the command line about to be parsed (default:
        ``sys.argv[1:]``); without ``available``, only the subcommand it names is loaded, the
        others are listed by name and help only
    """
    parser = _Parser(
        prog="twmr",
        description="Trajectory-tracking control of a differential-drive mobile robot: "
                    "AFSMC/SMC/Kanayama + NPID + computed torque, tuned by a genetic algorithm.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    if available is None:
        load = {_command_of(sys.argv[1:] if argv is None else argv)}
    else:
        load = set(available)
    for name, (modname, helptext) in COMMANDS.items():
        if available is not None and name not in available:
            continue
        if name not in load:
            sub.add_parser(name, help=helptext)
            continue
        mod = importlib.import_module(modname)
        p = sub.add_parser(name, help=helptext, description=(mod.__doc__ or helptext).strip(),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run, _parser=p)
    return parser


def _one_line_warning(command: str):
    """A :func:`warnings.showwarning` that prints a warning (NumPy's, a library's) as the
    command's own one-line message, without the file and source line, each text once."""
    seen = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        if text not in seen:
            seen.add(text)
            print(f"twmr {command}: warning: {text}", file=sys.stderr, flush=True)
    return show


def _os_error_text(exc: BaseException) -> str:
    """The error's line for the user. An OSError on a file the command stages beside its
    output (``.NAME.XXXX.tmp``, written and then renamed into place) names the folder it could
    not write in, not that temporary name, which the user never gave."""
    name = getattr(exc, "filename", None)
    if isinstance(exc, OSError) and isinstance(name, str):
        base = os.path.basename(name)
        if base.startswith(".") and (".tmp" in base or ".lock" in base):
            target = getattr(exc, "filename2", None)  # a rename's destination, when it was one
            where = (target if isinstance(target, str)
                     else f"in {os.path.dirname(name) or '.'}")
            return f"cannot write {where}: {exc.strerror or exc}"
    return str(exc)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv=argv)
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning(args.command)
            return int(args._run(args) or 0)
    except (UserError, OSError) as exc:
        # OSError: a missing file, a full disk, no permission, a directory where a file goes
        args._parser.exit(2, f"twmr {args.command}: error: {_os_error_text(exc)}\n")
    except KeyboardInterrupt:
        print(f"twmr {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: never disguised as the user's error
        traceback.print_exc()
        print(f"twmr {args.command}: internal error ({type(exc).__name__}): this is a bug in "
              "twmr, not in your input; the traceback above shows where", file=sys.stderr)
        return 1


def program(argv=None) -> None:
    """``twmr`` as a process: :func:`main`, then the end of the process as soon as its work is
    done. Python would wait for the threads, run the ``atexit`` handlers, flush the streams and
    then free every object of every module, one by one; once Numba's kernels are loaded that
    last step is a good part of a short command's wall time (``docs/research/performance.md``),
    spent on nothing the process leaves behind. So the first three are done here, in that
    order, and the process then ends with ``os._exit``. Where Python lacks the two hooks that
    takes (another interpreter), it ends the usual way."""
    try:
        code = main(argv)
    except SystemExit as exc:  # --help, a parser's error, a UserError: argparse's exit
        code = exc.code
    if isinstance(code, str):
        print(code, file=sys.stderr)
        code = 1
    code = 0 if code is None else int(code)
    shutdown = getattr(threading, "_shutdown", None)
    run_exitfuncs = getattr(atexit, "_run_exitfuncs", None)
    if shutdown is None or run_exitfuncs is None:
        sys.exit(code)
    shutdown()       # joins the non-daemon threads, runs their registered exits
    run_exitfuncs()  # temporary folders, multiprocessing, logging
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (twmr ... | head), a closed stream
            pass
    os._exit(code)
