"""Numba's on-disk cache is keyed by every twmr_core source the jitted code depends on
(twmr_core.kernels.jitcache): after an edit of a module whose code another module's kernel
inlines, a fresh process with a filled cache runs the edited code."""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from twmr_core.kernels import jitcache

# A jitted function in one module that reads a constant of another (libm), as _fast_batch
# holds the loops and constants of fast.py and libm.py: added to a copy of the package.
_PROBE = '''
from .kernels.jitcache import njit
from .kernels.libm import EXP_HI


@njit(cache=True)
def probe():
    return EXP_HI
'''


def _copy_package(tmp_path: Path) -> Path:
    """A copy of twmr_core (sources only) under ``tmp_path``; returns the copy's root."""
    root = tmp_path / "src"
    shutil.copytree(jitcache.PACKAGE, root / "twmr_core",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return root


def _fresh(root: Path, cache: Path, code: str) -> str:
    """Run ``code`` in a fresh interpreter that imports twmr_core from ``root``, with its
    Numba cache in ``cache``; return its stdout's last line."""
    env = dict(os.environ, PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(cache),
               TWMR_COMPILE_AHEAD="0")
    env.pop("NUMBA_DISABLE_JIT", None)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, cwd=root, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout.strip().splitlines()[-1]


def _edit(path: Path, old: str, new: str):
    text = path.read_text()
    assert text.count(old) == 1, old
    path.write_text(text.replace(old, new))


def test_an_edit_of_an_imported_module_reaches_a_cached_caller(tmp_path):
    """Same sources: the second process loads the entry the first wrote (nothing compiled).
    After an edit of libm.py alone, the third compiles again and returns the new constant."""
    root = _copy_package(tmp_path)
    (root / "twmr_core" / "probe.py").write_text(_PROBE)
    cache = tmp_path / "cache"
    run = ("from numba.core import event\n"
           "rec = event.RecordingListener()\n"
           "event.register('numba:compile', rec)\n"
           "from twmr_core.probe import probe\n"
           "value = probe()\n"
           "print(repr(value), sum(1 for _, e in rec.buffer if e.is_end))")
    assert _fresh(root, cache, run) == "709.782712893384 1"
    assert any(cache.rglob("probe.probe-*.nbi"))
    assert _fresh(root, cache, run) == "709.782712893384 0"
    _edit(root / "twmr_core" / "kernels" / "libm.py", "EXP_HI = 709.782712893384",
          "EXP_HI = 700.5")
    assert _fresh(root, cache, run) == "700.5 1"


def _ast_imports(path: Path) -> set[Path]:
    """What ``path`` imports from twmr_core, from its syntax tree (the oracle of the scan)."""
    package = path.relative_to(jitcache.PACKAGE).parts[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = [*package[:len(package) - node.level + 1], *filter(None, [node.module])]
            for name in [None] + [a.name for a in node.names]:
                f = jitcache._module_file(".".join(base + ([name] if name else [])))
                if f is not None:
                    found.add(f)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                    else [node.module])
            for mod in mods:
                if mod.split(".")[0] == "twmr_core":
                    found.add(jitcache._module_file(mod.partition(".")[2]))
    return found


def test_the_digest_covers_every_module_jitted_code_imports():
    sources = set(jitcache.jitted_sources())
    kernels = jitcache.PACKAGE / "kernels"
    for name in ("fast.py", "libm.py", "limits.py", "blocks.py", "reference.py"):
        assert kernels / name in sources
    for path in sources:
        assert _ast_imports(path) <= sources, path
    assert jitcache.PACKAGE / "batch.py" not in sources  # drivers do not reset the cache


def test_every_jitted_module_takes_njit_from_jitcache():
    """A module that took Numba's njit directly would be decorated before the locator is in
    place, if it were the first one imported, and keep Numba's one-file stamp."""
    for path in jitcache.PACKAGE.rglob("*.py"):
        text = path.read_text()
        if path.name != "jitcache.py" and re.search(r"\bnjit\(", text):
            assert "from numba import njit" not in text, path
            assert jitcache._MARK in text, path


_FAST = """
import numpy as np
from twmr_core import THESIS_SCENARIOS, Scenario, evaluate_batch
from twmr_core.params import DEFAULT_GAINS
sc = [Scenario(s.trajectory, s.q0, T=0.05) for s in THESIS_SCENARIOS[:1]]
m = evaluate_batch("afsmc", np.array([DEFAULT_GAINS["afsmc"]]), sc, kernel="fast")
print(repr(float(m[0, 0, 0])))
"""


@pytest.mark.slow
def test_an_edit_of_libm_reaches_the_cached_fast_kernel(tmp_path):
    """The case that went stale: blocks._fast_batch, cached, inlines libm's sine."""
    root = _copy_package(tmp_path)
    cache = tmp_path / "cache"
    before = _fresh(root, cache, _FAST)
    assert _fresh(root, cache, _FAST) == before
    _edit(root / "twmr_core" / "kernels" / "libm.py", "S1, S2, S3 = -1.66666666666666324348e-01",
          "S1, S2, S3 = -1.5e-01")
    assert _fresh(root, cache, _FAST) != before
