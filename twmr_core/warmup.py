"""Fill Numba's on-disk cache with the kernels, once, so that no later process compiles.

``python -m twmr_core.warmup`` (run by ``make install``) calls each jitted entry point once on a
tiny scenario set, with the argument types every caller passes (C-contiguous float64 arrays,
the read-only membership table of ``ControllerOptions``), so that each kernel has one
specialisation and it is the one the tune, ``simulate`` and the bench load. One step per
kernel is printed to stderr with its time. The cache sits next to the sources
(``__pycache__``, or ``NUMBA_CACHE_DIR``) and is keyed by each source file's time stamp and the
CPU: after an edit of a kernel module, the first process recompiles what that edit touched.
"""

from __future__ import annotations

import sys
import time

from numba.core import event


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
        ("logged run (simulate)", lambda: simulate("afsmc", scenario=scenarios[0])),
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


def warm_up(out=sys.stderr) -> float:
    """Compile (or load from the cache) every kernel; print one line per step to ``out``, with
    a dot per function compiled.

    Returns
    -------
    float — the wall time [s] of all steps
    """
    t_all = time.perf_counter()
    steps = _steps()
    dots = _Dots(out)
    print(f"twmr warm-up: compiling the Numba kernels into the cache ({len(steps)} steps, "
          "once per clone; a cached step takes well under a second)", file=out, flush=True)
    with event.install_listener("numba:compile", dots):
        for n, (label, fn) in enumerate(steps, 1):
            print(f"  [{n}/{len(steps)}] {label} ", end="", file=out, flush=True)
            t0, n0 = time.perf_counter(), dots.n
            fn()
            print(f" {time.perf_counter() - t0:.1f} s, {dots.n - n0} functions compiled",
                  file=out, flush=True)
    total = time.perf_counter() - t_all
    print(f"twmr warm-up: done in {total:.1f} s", file=out, flush=True)
    return total


if __name__ == "__main__":
    warm_up()
