"""`python -m twmr_core.warmup` (the last step of `make install`): after it, a fresh process
compiles nothing."""

from __future__ import annotations

import io
import os
import subprocess
import sys

import pytest

from twmr_core.warmup import warm_up

# A fresh process that runs what `make tune` and `twmr simulate` run first, and prints how many
# functions Numba compiled on the way.
_COUNT = """
from numba.core import event
import numpy as np
from twmr_core import THESIS_SCENARIOS, Scenario, evaluate_batch, simulate
from twmr_core.params import DEFAULT_GAINS
rec = event.RecordingListener()
event.register("numba:compile", rec)
sc = [Scenario(s.trajectory, s.q0, T=0.01) for s in THESIS_SCENARIOS]
for c in ("afsmc", "smc"):
    for kernel in ("fast", "plain"):
        evaluate_batch(c, np.array([DEFAULT_GAINS[c]]), sc, kernel=kernel)
simulate("smc", scenario=sc[1])
print(sum(1 for _, e in rec.buffer if e.is_end))
"""


def test_warm_up_prints_one_line_per_step():
    out = io.StringIO()
    total = warm_up(out, jobs=1)
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("twmr warm-up: compiling")
    steps = [ln for ln in lines if ln.lstrip().startswith("[")]
    assert [ln.split("]")[0].strip() for ln in steps] == ["[1/3", "[2/3", "[3/3"]
    assert all(ln.endswith("functions compiled") for ln in steps)
    assert lines[-1] == f"twmr warm-up: done in {total:.1f} s"


def test_parallel_warm_up_reports_every_step_and_a_complete_cache():
    """Two child processes compile (here: load) the kernels; the check in this process then
    finds nothing left to compile, since the children filled the cache it reads."""
    out = io.StringIO()
    total = warm_up(out, jobs=2)
    lines = out.getvalue().splitlines()
    assert "3 steps in 2 processes" in lines[0]
    steps = [ln for ln in lines if ln.lstrip().startswith("[")]
    assert [ln.split("]")[0].strip() for ln in steps] == ["[1/3", "[2/3", "[3/3"]
    assert all(ln.endswith("functions compiled") for ln in steps)
    check = [ln for ln in lines if ln.lstrip().startswith("check:")]
    assert len(check) == 1 and check[0].endswith(" 0 functions left to compile")
    assert lines[-1] == f"twmr warm-up: done in {total:.1f} s"


def test_warm_up_refuses_zero_jobs():
    with pytest.raises(ValueError, match="jobs must be >= 1"):
        warm_up(io.StringIO(), jobs=0)
    proc = subprocess.run([sys.executable, "-m", "twmr_core.warmup", "--jobs", "0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--jobs must be >= 1" in proc.stderr


@pytest.mark.slow
def test_after_the_warm_up_a_fresh_process_compiles_nothing(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))

    def count():
        proc = subprocess.run([sys.executable, "-c", _COUNT], env=env, capture_output=True,
                              text=True, check=True, timeout=600)
        return int(proc.stdout.split()[-1])

    subprocess.run([sys.executable, "-m", "twmr_core.warmup"], env=env, check=True,
                   capture_output=True, timeout=600)
    assert count() == 0
    # the count can fail: with an empty cache the same process compiles the kernels
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "empty")
    assert count() > 10
