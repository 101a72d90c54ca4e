"""On an empty Numba cache, compile the reference kernel in a child process while this process
compiles the fast one.

A tune needs both kernels: the fast one for the GA's populations, then the reference one for
the runs the fast kernel leaves to it and for the logged re-simulation of every run's best
gains. Numba compiles in one thread, so on a fresh clone whose cache ``make install`` did not
fill, the first process would compile the two in turn (about 9 s, then 5 s, on a 2-core AMD
EPYC). With two CPUs, the first use of the fast kernel here starts ``python -m twmr_core.warmup
--child`` for the reference kernel's steps, and the first use of the reference kernel here
waits for that child and then loads what it cached. The wall time of the first process falls by
the shorter compile; the CPU time does not.

The child is started only when the reference kernel's cache is empty for this CPU, only from
the fast kernel's first use (a command that starts with the reference kernel, ``twmr
simulate``, may never need the fast one, so nothing is compiled ahead for it), and never from
a child (``TWMR_COMPILE_AHEAD=0`` in its environment; set it to switch this off). Numba writes
each cache file to a temporary name and renames it, so the child and this process never read
a half-written entry. A child that fails costs nothing but its time: this process then
compiles the kernel itself; so it does after killing a child that has not ended within
:data:`WAIT_S`, which no compile on a loaded machine comes near. At a normal exit this process
waits for its child, so that no child writes into a cache after its parent is gone; a parent
killed by a signal leaves its child to finish, which writes whole cache entries only.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import subprocess
import sys
import threading

ENV = "TWMR_COMPILE_AHEAD"

# Seconds this process waits for its child before it kills it and compiles the kernel itself
# (the child's compile takes about 5 s on a 2-core AMD EPYC, several times that under load).
WAIT_S = 300.0

# The warm-up steps (twmr_core.warmup._steps, 1-based) that fill the reference kernel's cache:
# the reference batch kernel and the logged run.
_REFERENCE_STEPS = "2,3"

_lock = threading.Lock()
_started = False
_disabled = 0
_child: subprocess.Popen | None = None


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def cached_for_this_cpu(dispatcher) -> bool:
    """Whether Numba's on-disk cache holds an entry of ``dispatcher`` (a ``cache=True``
    function) compiled for this CPU and the current sources (the index's stamp; see
    :mod:`twmr_core.kernels.jitcache`)."""
    from numba.core.registry import cpu_target

    cache = getattr(dispatcher, "_cache", None)
    if cache is None or not hasattr(cache, "_cache_file"):
        return True  # not an on-disk cache: nothing to compile ahead
    magic = cpu_target.target_context.codegen().magic_tuple()
    return any(key[1] == magic for key in cache._cache_file._load_index())


def _reference_cold() -> bool:
    from .kernels import reference

    return not all(cached_for_this_cpu(f) for f in (reference._batch, reference._run))


def before_fast() -> None:
    """Called before each use of the fast kernel: the first call, on an empty reference-kernel
    cache with two or more CPUs, starts the child that compiles it."""
    global _started, _child
    if _started or _disabled:
        return
    with _lock:
        if _started or _disabled:
            return
        _started = True
        if os.environ.get(ENV, "1") == "0" or _cpus() < 2 or not _reference_cold():
            return
        env = dict(os.environ)
        env[ENV] = "0"
        try:
            _child = subprocess.Popen(
                [sys.executable, "-m", "twmr_core.warmup", "--child", _REFERENCE_STEPS],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL, env=env)
        except OSError:
            return
        atexit.register(wait)


@contextlib.contextmanager
def disabled():
    """Within it, nothing is compiled ahead (the warm-up, which schedules its own processes)."""
    global _disabled
    with _lock:
        _disabled += 1
    try:
        yield
    finally:
        with _lock:
            _disabled -= 1


def before_reference() -> None:
    """Called before each use of the reference kernel: waits for the child, if one is
    compiling it, so that the kernel loads from the cache instead of being compiled twice."""
    if _child is not None:
        wait()


def wait(timeout: float | None = None) -> None:
    """Wait for the child compiling the reference kernel, if any (a no-op once it ended); one
    still running after ``timeout`` seconds (default :data:`WAIT_S`) is killed."""
    if _child is None or _child.returncode is not None:
        return
    try:
        _child.wait(WAIT_S if timeout is None else timeout)
    except subprocess.TimeoutExpired:
        _child.kill()
        _child.wait()


def child() -> subprocess.Popen | None:
    """The child process this process started, if any."""
    return _child
