"""Independent runs side by side: a batch's runs (controller x seed, or tuner x seed) on the
workers of one backend, their results taken back in the batch's order.

A generation of the thesis GA (30 individuals) is one SIMD block per scenario: too little work
to split over two cores, so the batch's runs are what is spread instead. :func:`split_jobs`
says how ``n_jobs`` workers are shared between runs side by side and the split of each run's
generations; :class:`RunPool` runs whole runs on

- ``threading``: threads of this process (the kernels release the GIL);
- ``loky``: worker processes (a loky pool of joblib's);
- ``dask``: the workers of a ``dask.distributed`` cluster, one task per run, so that a cluster
  pays its messaging once per run, not once per generation.

Every result comes back to the process that submitted it, which alone writes the tables (in
the batch's order): a worker only computes, and writes nothing but its own run's checkpoint
(atomically, by a :class:`pipeline.study.state.CheckpointWriter`) and the files it hands to the
writer (:func:`pipeline.tableset.encode_part`). Each run's numbers depend only on
its own settings and seed, so the tables are the same, bit for bit, whatever runs beside it.
"""

from __future__ import annotations

import threading

from .backends import check_execution, open_pool


class Cancelled(Exception):
    """Raised inside a run on a thread whose batch was interrupted (Ctrl-C, another run's
    error), after the generation it was evaluating (and its checkpoint) is done."""


def split_jobs(n_jobs: int, n_runs: int) -> tuple[int, int]:
    """(runs side by side, workers per run) for ``n_jobs`` workers and ``n_runs`` runs: the
    runs take the workers first (they are independent: nothing to wait for between
    generations), what is left splits each run's generations."""
    side = max(1, min(n_jobs, n_runs))
    return side, max(1, n_jobs // side)


class StopWhenSet:
    """A run callback (:class:`pipeline.study.loop.Callback`'s ``on_generation``) that raises
    :class:`Cancelled` once ``event`` is set: the batch stops at a generation boundary, with
    every checkpoint written."""

    def __init__(self, event: threading.Event):
        self.event = event

    def restore(self, identity):
        return None

    def on_start(self, runner, state, resumed):
        self._check()

    def on_generation(self, runner, state):
        self._check()

    def on_end(self, runner, state):
        pass

    def _check(self):
        if self.event.is_set():
            raise Cancelled


class RunPool:
    """Whole runs on ``n_workers`` workers of ``backend``; use it as a context manager.

    Parameters
    ----------
    n_workers : int >= 1 — runs at once
    backend : {'threading', 'loky', 'dask'}
    scheduler : str, optional — the Dask scheduler's address (backend 'dask')

    ``submit(fn, *args)`` returns a future (``result()``); :meth:`in_order` gives the results
    of a list of futures in that list's order, each as soon as it and those before it are done.
    On an exception there (a run's error, Ctrl-C), the runs not started are cancelled, the
    threads' runs stop after their current generation (:attr:`cancel`), and the pool is closed
    before the exception goes on.
    """

    def __init__(self, n_workers: int, backend: str = "threading", scheduler: str | None = None):
        check_execution(n_workers, backend, scheduler)
        self.n_workers, self.backend, self.scheduler = n_workers, backend, scheduler
        self.cancel = threading.Event()
        self._executor = self._client = None
        self._count = threading.Lock()
        self._queued = self._running = 0  # threading: runs waiting for a worker, and running

    def __enter__(self) -> RunPool:
        self._executor, self._client = open_pool(self.backend, self.n_workers, self.scheduler,
                                                 "twmr-run")
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.cancel.set()
        if self._executor is not None:
            if self.backend == "threading":
                self._executor.shutdown(wait=True, cancel_futures=exc_type is not None)
            else:  # loky's pool: the futures not started were cancelled by in_order
                self._executor.shutdown(wait=True)
            self._executor = None
        if self._client is not None:
            self._client.close()
            self._client = None

    @property
    def in_process(self) -> bool:
        """Whether the runs share this process (and so its objects: bars, events)."""
        return self.backend == "threading"

    def submit(self, fn, *args):
        if self._client is not None:
            return self._client.submit(fn, *args, pure=False)
        if self.in_process:
            with self._count:
                self._queued += 1
            return self._executor.submit(self._counted, fn, *args)
        return self._executor.submit(fn, *args)

    def _counted(self, fn, *args):
        with self._count:
            self._queued, self._running = self._queued - 1, self._running + 1
        try:
            return fn(*args)
        finally:
            with self._count:
                self._running -= 1

    def share(self, inner: int) -> int:
        """How many threads each running run may split its evaluations over now (threading):
        ``inner`` while runs wait for a worker; once none waits, the workers over the runs
        still running, so that the batch's last runs use the cores the others left."""
        with self._count:
            if self._queued or not self._running:
                return inner
            return max(inner, inner * self.n_workers // self._running)

    def in_order(self, futures: list):
        """Each future's result, in the order of ``futures``."""
        try:
            for fut in futures:
                yield fut.result()
        except BaseException:
            self.cancel.set()
            for fut in futures:
                fut.cancel()
            raise
