"""The sections of ``twmr bench`` that measure fresh interpreters: ``compile`` (the first
calls of both kernels with an empty Numba cache, then with the cache the first process filled)
and ``memory`` (the peak RSS of a process that evaluates a small and a large batch), and the
helper that runs code in a fresh interpreter. Each section adds its rows to the bench's table
(any object with the ``add`` method of :class:`pipeline.bench._Table`)."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_RSS_MB = 50.0      # 3000 vs 30 individuals [MB]
TARGET_COLD_RATIO = 10.0  # cold process / cached process, wall [-]


def children_cpu() -> float:
    """User + system CPU time [s] of the finished child processes so far."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def in_fresh_process(code: str, env_extra: dict, timeout: float = 600.0) -> tuple:
    """Run ``code`` in a fresh interpreter; return (its last stdout line as JSON, wall [s],
    CPU [s] (user + system of that process and of any child it waited for, such as the
    compile-ahead child))."""
    env = dict(os.environ)
    env.update(env_extra)
    cpu0 = children_cpu()
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=timeout, cwd=Path(__file__).resolve().parent.parent)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark subprocess failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1]), wall, children_cpu() - cpu0


_COMPILE = """
import json, time
t0 = time.perf_counter()
import numpy as np
from twmr_core import THESIS_SCENARIOS, Scenario, evaluate_batch
from twmr_core.params import DEFAULT_GAINS
t_import = time.perf_counter() - t0
sc = [Scenario(s.trajectory, s.q0, T=0.01) for s in THESIS_SCENARIOS]
out = {"import": t_import}
for kernel in ("fast", "plain"):
    t0 = time.perf_counter()
    for c in ("afsmc", "smc"):
        evaluate_batch(c, np.array([DEFAULT_GAINS[c]]), sc, kernel=kernel)
    out[kernel] = time.perf_counter() - t0
print(json.dumps(out))
"""

_RSS = """
import json, resource, numpy as np
from twmr_core import THESIS_SCENARIOS, evaluate_batch, pack_scenarios
from twmr_core.params import DEFAULT_GAINS


def hwm_kb():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


packed = pack_scenarios(THESIS_SCENARIOS)
genes = np.tile(np.array(DEFAULT_GAINS["afsmc"]), ({n}, 1))
evaluate_batch("afsmc", genes[:1], packed)  # load (or compile) the kernels
try:  # reset the peak to the current RSS (Linux >= 4.0), so that a compile peak hides nothing
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")
    reset = True
except OSError:
    reset = False
before = hwm_kb()
m = evaluate_batch("afsmc", genes, packed)
after = hwm_kb()
print(json.dumps({{"before_kb": before, "after_kb": after, "reset": reset,
                  "shape": list(m.shape)}}))
"""


def compile_section(tab):
    """What a user pays on a fresh clone (no `make install` warm-up, empty cache) against
    every later process: two fresh processes, the second loading what the first compiled. The
    first compiles the reference kernel ahead, in a child, while it compiles the fast one
    (:mod:`twmr_core.compile_ahead`); a third process, on another empty cache with that
    switched off, shows what the child saves."""
    with tempfile.TemporaryDirectory() as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        cold, wall_cold, cpu_cold = in_fresh_process(_COMPILE, env)
        warm, wall_warm, cpu_warm = in_fresh_process(_COMPILE, env)
    with tempfile.TemporaryDirectory() as cache:
        serial, wall_serial, cpu_serial = in_fresh_process(
            _COMPILE, {"NUMBA_CACHE_DIR": cache, "TWMR_COMPILE_AHEAD": "0"})
    notes = {"fast": "first calls in a process with an empty NUMBA_CACHE_DIR",
             "plain": "first calls after the fast kernel's, which compiled this one ahead in "
                      "a child process"}
    for kernel in ("fast", "plain"):
        tab.add("compile", f"{kernel} kernel (afsmc + smc), cold cache", cold[kernel], "s",
                note=notes[kernel])
        tab.add("compile", f"{kernel} kernel (afsmc + smc), cached", warm[kernel], "s",
                baseline=cold[kernel], ratio=cold[kernel] / warm[kernel],
                note="second process, same cache; ratio: cold / cached")
        tab.add("compile", f"{kernel} kernel (afsmc + smc), cold, nothing compiled ahead",
                serial[kernel], "s", note="TWMR_COMPILE_AHEAD=0, another empty cache")
    ratio = wall_cold / wall_warm
    tab.add("compile", "whole process, cold / cached", wall_cold, "s", baseline=wall_warm,
            ratio=ratio, target=TARGET_COLD_RATIO, met=ratio <= TARGET_COLD_RATIO,
            note=f"wall; cached process: {wall_warm:.2f} s (import {warm['import']:.2f} s)")
    tab.add("compile", "whole process, cold / cached, CPU time", cpu_cold, "s",
            baseline=cpu_warm, ratio=cpu_cold / cpu_warm,
            note="user + system CPU of the process and its compile-ahead child")
    tab.add("compile", "whole process, cold, nothing compiled ahead / cached", wall_serial, "s",
            baseline=wall_warm, ratio=wall_serial / wall_warm,
            note=f"wall, TWMR_COMPILE_AHEAD=0 (CPU {cpu_serial:.2f} s): both kernels compiled "
                 "in turn in one process")


def memory_section(tab, quick):
    sizes = (30, 300) if quick else (30, 3000)
    peak, before, reset = {}, {}, True
    for n in sizes:
        res, _, _ = in_fresh_process(_RSS.format(n=n), {})
        peak[n], before[n] = res["after_kb"] / 1024.0, res["before_kb"] / 1024.0
        reset = reset and res["reset"]
    small, big = sizes
    how = ("peak reset after warm-up" if reset
           else "lifetime peak: a compile peak may hide growth")
    for n in sizes:
        tab.add("memory", f"peak RSS during a batch of {n} x 4 scenarios", peak[n], "MB",
                baseline=None if n == small else peak[small],
                ratio=None if n == small else peak[n] / peak[small],
                note=f"subprocess, {how}; RSS before the batch {before[n]:.0f} MB")
    diff = peak[big] - peak[small]
    tab.add("memory", f"  difference {big} - {small}", diff, "MB", target=TARGET_RSS_MB,
            met=diff <= TARGET_RSS_MB, note="no time series are kept (online settling time)")
