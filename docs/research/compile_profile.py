"""Where a cold process's compile time goes: per compiled function, its own time and the time
including what it compiled on the way, from Numba's compile events.

usage: python docs/research/compile_profile.py [KERNELS] [N]

It runs what the bench's compile row runs (the first fast- and reference-kernel calls of AFSMC
and SMC on the four thesis scenarios, T = 0.01 s) in a fresh process with an empty
``NUMBA_CACHE_DIR``, and prints the total and the N (default 15) functions with the largest own
time. KERNELS is ``fast,plain`` (default), ``fast`` or ``plain``. Each function's ``llvm`` column
is Numba's own timer of the LLVM work (optimisation and machine code) while that function was
compiled; like ``incl``, it includes the functions compiled on the way.
"""

import os
import subprocess
import sys
import tempfile

CODE = r'''
import sys, time
import numpy as np
from numba.core import event
from twmr_core import THESIS_SCENARIOS, Scenario, evaluate_batch
from twmr_core.params import DEFAULT_GAINS


class Times(event.Listener):
    """Each compile's own time: its wall time minus the compiles nested in it."""

    def __init__(self):
        self.stack, self.rows = [], []

    def on_start(self, ev):
        self.stack.append([ev.data["dispatcher"], time.perf_counter(), 0.0])

    def on_end(self, ev):
        disp, t0, nested = self.stack.pop()
        dt = time.perf_counter() - t0
        if self.stack:
            self.stack[-1][2] += dt
        self.rows.append((dt - nested, dt, disp))


def llvm_time(disp):
    """Numba's timer of the LLVM work of the dispatcher's (one) compiled library [s]."""
    return max([(cres.metadata or {}).get("timers", {}).get("llvm_lock", 0.0)
                for cres in disp.overloads.values()] or [0.0])


sc = [Scenario(s.trajectory, s.q0, T=0.01) for s in THESIS_SCENARIOS]
rec = Times()
t0 = time.perf_counter()
with event.install_listener("numba:compile", rec):
    for kernel in sys.argv[1].split(","):
        for c in ("afsmc", "smc"):
            evaluate_batch(c, np.array([DEFAULT_GAINS[c]]), sc, kernel=kernel)
total = time.perf_counter() - t0
print(f"compile of {sys.argv[1]}: {total:.2f} s wall, {len(rec.rows)} functions, "
      f"own times sum to {sum(r[0] for r in rec.rows):.2f} s")
print(f"{'own [s]':>8} {'incl [s]':>9} {'llvm [s]':>9}  function")
for own, incl, d in sorted(rec.rows, key=lambda r: -r[0])[:int(sys.argv[2])]:
    name = f"{d.py_func.__module__}.{d.py_func.__qualname__}"
    print(f"{own:8.2f} {incl:9.2f} {llvm_time(d):9.2f}  {name}")
'''


def main(argv):
    kernels = argv[1] if len(argv) > 1 else "fast,plain"
    n = argv[2] if len(argv) > 2 else "15"
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        subprocess.run([sys.executable, "-c", CODE, kernels, n], env=env, check=True)


if __name__ == "__main__":
    main(sys.argv)
