"""Fill Numba's on-disk cache with the kernels, once, so that no later process compiles.

``python -m twmr_core.warmup`` (run by ``make install``) calls each jitted entry point once on a
tiny scenario set, with the argument types every caller passes (C-contiguous float64 arrays,
the read-only membership table of ``ControllerOptions``), so that each kernel has one
specialisation and it is the one the tune, ``simulate`` and the bench load. The cache sits next
to the sources (``__pycache__``, or ``NUMBA_CACHE_DIR``) and is keyed by the CPU and by one digest
of every twmr_core source the jitted code depends on (:mod:`twmr_core.kernels.jitcache`): after
an edit of any of them, the first process recompiles every kernel, and later ones load that.

Numba compiles in one thread per process, so with two or more CPUs the fast kernel and the
reference kernel are compiled at the same time, in two child processes (``--jobs``, default:
up to 2). Each child writes a dot per function compiled; each step's line follows when its child
ends. A last check then loads every kernel in this process and says how many functions it still
had to compile (0, unless the two children raced on a shared cache index; that check compiles
what was lost, so the cache is complete either way).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time

from numba.core import event

from . import compile_ahead

# The steps each child process compiles when there are two: the fast kernel alone, and the
# reference kernel with the logged run (which share `_run`), so that the two children take
# comparable times (`python -m twmr_core.warmup` prints each step's).
_GROUPS = ((1,), (2, 3))


def _steps():
    """(label, function) pairs: the fast batch kernel, the reference batch kernel (which also
    makes the runs the fast kernel leaves to ``_run``), and one logged run."""
    import numpy as np

    from . import THESIS_SCENARIOS, Scenario, evaluate_batch, simulate
    from .params import DEFAULT_GAINS

    scenarios = [Scenario(s.trajectory, s.q0, T=0.01) for s in THESIS_SCENARIOS]
    genes = np.array([DEFAULT_GAINS["afsmc"]])

    return (
        ("fast batch kernel (kernels.blocks._fast_batch)",
         lambda: evaluate_batch("afsmc", genes, scenarios, kernel="fast")),
        ("reference batch kernel (kernels.reference._batch)",
         lambda: evaluate_batch("afsmc", genes, scenarios, kernel="plain")),
        ("logged run (simulate; reuses reference._run from step 2)",
         lambda: simulate("afsmc", scenario=scenarios[0])),
    )


class _Dots(event.Listener):
    """Numba's compile events: one dot on ``out`` per function compiled (the progress within a
    step), counted in ``n``."""

    def __init__(self, out):
        self.out, self.n = out, 0

    def on_start(self, ev):
        pass

    def on_end(self, ev):
        self.n += 1
        print(".", end="", file=self.out, flush=True)


def _run_steps(numbers, dots):
    """Run the steps ``numbers`` (1-based) here; yield (number, label, seconds, compiled)."""
    steps = _steps()
    with compile_ahead.disabled(), event.install_listener("numba:compile", dots):
        for n in numbers:
            label, fn = steps[n - 1]
            t0, n0 = time.perf_counter(), dots.n
            fn()
            yield n, label, time.perf_counter() - t0, dots.n - n0


def default_jobs() -> int:
    """Up to 2 processes, no more than the CPUs this process may use."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cpus = os.cpu_count() or 1
    return max(1, min(len(_GROUPS), cpus))


def _relay(stream, out, lock, other):
    """Copy a child's dots to ``out`` as they come; keep anything else (a traceback) in
    ``other``."""
    for ch in iter(lambda: stream.read(1), ""):
        if ch == ".":
            with lock:
                print(".", end="", file=out, flush=True)
        else:
            other.append(ch)


def _in_children(out):
    """Run each group of steps in a child process, all at once; return the step results
    ``{number: (seconds, compiled)}``. Raises RuntimeError, with the child's message, if one
    fails."""
    lock, children = threading.Lock(), []
    for group in _GROUPS:
        proc = subprocess.Popen(
            [sys.executable, "-m", "twmr_core.warmup", "--child", ",".join(map(str, group))],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        other = []
        relay = threading.Thread(target=_relay, args=(proc.stderr, out, lock, other),
                                 daemon=True)
        relay.start()
        children.append((group, proc, relay, other))
    results, failed = {}, []
    for group, proc, relay, other in children:
        stdout = proc.stdout.read()
        proc.wait()
        relay.join()
        if proc.returncode != 0:
            failed.append(f"steps {group}: exit {proc.returncode}\n{''.join(other).strip()}")
            continue
        for line in stdout.splitlines():
            rec = json.loads(line)
            results[rec["step"]] = (rec["seconds"], rec["compiled"])
    if failed:
        raise RuntimeError("twmr warm-up: a compile process failed:\n" + "\n".join(failed))
    return results


def warm_up(out=sys.stderr, jobs: int | None = None) -> float:
    """Compile (or load from the cache) every kernel; print one line per step to ``out``, with
    a dot per function compiled.

    Parameters
    ----------
    out : text stream — where the progress goes
    jobs : int or None — processes that compile at once: 1 compiles every step here, in turn;
        2 compiles the fast and the reference kernel in two child processes at the same time
        (None: :func:`default_jobs`)

    Returns
    -------
    float — the wall time [s] of all steps
    """
    t_all = time.perf_counter()
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    parallel = jobs > 1
    labels = [label for label, _ in _steps()]
    how = f"{len(labels)} steps in {len(_GROUPS)} processes" if parallel else (
        f"{len(labels)} steps")
    print(f"twmr warm-up: compiling the Numba kernels into the cache ({how}, once per clone; "
          "a cached step takes well under a second)", file=out, flush=True)
    dots = _Dots(out)
    if parallel:
        print("  compiling (a dot per function, from both processes) ", end="", file=out,
              flush=True)
        results = _in_children(out)
        print(file=out, flush=True)
        for n, label in enumerate(labels, 1):
            seconds, compiled = results[n]
            print(f"  [{n}/{len(labels)}] {label} {seconds:.1f} s, {compiled} functions "
                  "compiled", file=out, flush=True)
        print("  check: every kernel from the cache in this process ", end="", file=out,
              flush=True)
        t0, n0 = time.perf_counter(), dots.n
        for _ in _run_steps(range(1, len(labels) + 1), dots):
            pass
        print(f" {time.perf_counter() - t0:.1f} s, {dots.n - n0} functions left to compile",
              file=out, flush=True)
    else:
        for n, label in enumerate(labels, 1):
            print(f"  [{n}/{len(labels)}] {label} ", end="", file=out, flush=True)
            for _, _, seconds, compiled in _run_steps((n,), dots):
                print(f" {seconds:.1f} s, {compiled} functions compiled", file=out,
                      flush=True)
    total = time.perf_counter() - t_all
    print(f"twmr warm-up: done in {total:.1f} s", file=out, flush=True)
    return total


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python -m twmr_core.warmup",
        description="Compile the Numba kernels into their on-disk cache (the last step of "
                    "`make install`), so that no later process compiles them.")
    parser.add_argument("--jobs", type=int, default=None,
                        help=f"processes that compile at once (default: {default_jobs()} here, "
                             "up to 2; 1 compiles everything in this process)")
    parser.add_argument("--child", help=argparse.SUPPRESS)  # internal: the steps of one child
    args = parser.parse_args(argv)
    if args.child:
        numbers = [int(s) for s in args.child.split(",")]
        for n, _, seconds, compiled in _run_steps(numbers, _Dots(sys.stderr)):
            print(json.dumps({"step": n, "seconds": seconds, "compiled": compiled}),
                  flush=True)
        return
    if args.jobs is not None and args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    warm_up(jobs=args.jobs)


if __name__ == "__main__":
    main()
