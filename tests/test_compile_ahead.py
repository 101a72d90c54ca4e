"""On an empty cache, the first use of the fast kernel compiles the reference kernel ahead in a
child process (twmr_core.compile_ahead), and the first use of the reference kernel waits for it
and loads what it cached."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from twmr_core import THESIS_SCENARIOS, Scenario, compile_ahead, evaluate_batch
from twmr_core.kernels import reference


class _Recorder:
    """Stands in for subprocess.Popen: records the command and environment, waits at once."""

    calls: list = []

    def __init__(self, argv, **kw):
        self.argv, self.env, self.waited = argv, kw.get("env"), 0
        self.returncode = None
        _Recorder.calls.append(self)

    def wait(self, timeout=None):
        self.waited += 1
        self.returncode = 0
        return 0


@pytest.fixture
def fresh_state(monkeypatch):
    """The module as in a new process, with Popen recorded and the reference cache 'cold'."""
    monkeypatch.setattr(compile_ahead, "_started", False)
    monkeypatch.setattr(compile_ahead, "_child", None)
    monkeypatch.setattr(compile_ahead, "_reference_cold", lambda: True)
    monkeypatch.setattr(compile_ahead, "_cpus", lambda: 2)
    monkeypatch.setattr(compile_ahead.subprocess, "Popen", _Recorder)
    monkeypatch.setattr(compile_ahead.atexit, "register", lambda fn: None)
    monkeypatch.delenv(compile_ahead.ENV, raising=False)
    _Recorder.calls = []
    return _Recorder.calls


def test_the_first_fast_use_starts_one_child_for_the_reference_steps(fresh_state):
    compile_ahead.before_fast()
    compile_ahead.before_fast()
    assert len(fresh_state) == 1
    child = fresh_state[0]
    assert child.argv[1:] == ["-m", "twmr_core.warmup", "--child", "2,3"]
    assert child.env[compile_ahead.ENV] == "0"  # a child never starts its own
    compile_ahead.before_reference()
    compile_ahead.before_reference()
    assert child.waited == 1  # once it ended, not again


def test_a_child_that_hangs_is_killed_and_not_waited_for_forever(monkeypatch):
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    monkeypatch.setattr(compile_ahead, "_child", child)
    compile_ahead.wait(timeout=0.2)
    assert child.returncode is not None and child.returncode != 0  # killed, not ended
    compile_ahead.before_reference()  # returns at once: the child is gone


@pytest.mark.parametrize("how", ["env", "one_cpu", "warm", "disabled"])
def test_nothing_is_compiled_ahead(fresh_state, monkeypatch, how):
    if how == "env":
        monkeypatch.setenv(compile_ahead.ENV, "0")
    elif how == "one_cpu":
        monkeypatch.setattr(compile_ahead, "_cpus", lambda: 1)
    elif how == "warm":
        monkeypatch.setattr(compile_ahead, "_reference_cold", lambda: False)
    if how == "disabled":
        with compile_ahead.disabled():
            compile_ahead.before_fast()
        assert not compile_ahead._started  # a later use outside may still start it
    else:
        compile_ahead.before_fast()
    assert fresh_state == []
    compile_ahead.before_reference()  # no child: returns at once


def test_the_installed_cache_holds_the_reference_kernel_for_this_cpu():
    """The check reads Numba's index: the test session's kernels are in it (they have run)."""
    evaluate_batch("afsmc", np.zeros((1, 11)) + 1.0,
                   [Scenario(THESIS_SCENARIOS[0].trajectory, THESIS_SCENARIOS[0].q0, T=0.01)],
                   kernel="plain")
    if not os.environ.get("NUMBA_DISABLE_JIT"):
        assert compile_ahead.cached_for_this_cpu(reference._batch)


_COUNT = """
import json
from numba.core import event
import numpy as np
from twmr_core import THESIS_SCENARIOS, Scenario, compile_ahead, evaluate_batch, simulate
from twmr_core.params import DEFAULT_GAINS
sc = [Scenario(s.trajectory, s.q0, T=0.01) for s in THESIS_SCENARIOS]
g = np.array([DEFAULT_GAINS["afsmc"]])
evaluate_batch("afsmc", g, sc, kernel="fast")
started = compile_ahead.child() is not None
rec = event.RecordingListener()
event.register("numba:compile", rec)
evaluate_batch("afsmc", g, sc, kernel="plain")
simulate("afsmc", scenario=sc[0])
print(json.dumps({"child": started, "compiled_here": sum(1 for _, e in rec.buffer if e.is_end)}))
"""


@pytest.mark.slow
@pytest.mark.parametrize("ahead", ["1", "0"])
def test_on_an_empty_cache_the_reference_kernel_comes_from_the_child(tmp_path, ahead):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), TWMR_COMPILE_AHEAD=ahead)
    env.pop("NUMBA_DISABLE_JIT", None)
    proc = subprocess.run([sys.executable, "-c", _COUNT], capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rec = json.loads(proc.stdout.strip().splitlines()[-1])
    if ahead == "1":
        assert rec == {"child": True, "compiled_here": 0}
    else:
        assert not rec["child"] and rec["compiled_here"] > 0
