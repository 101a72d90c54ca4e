"""Parallel evaluation of a generation: one batch, split across threads, processes or a cluster.

The GA hands a whole generation (a gene matrix) to :class:`BatchEvaluator`, which evaluates it
on one of three backends:

- ``threading`` (default): ``n_jobs`` threads in this process, kept open for the whole GA run.
  The Numba kernels release the GIL, so the batch is split without pickling: the fast kernel's
  (scenario, block of 32 individuals) work items, or the plain kernel's rows. This is the
  fastest on one machine (``make bench``: a 30-individual generation in about half the time of
  two loky processes, which must split rows and pay for pickling);
- ``loky``: worker processes (a loky pool of joblib's), reused across generations; the
  rows are split into ``n_jobs`` contiguous chunks, each evaluated by :func:`evaluate_rows` (a
  top-level, picklable function around ``twmr_core.evaluate_batch``);
- ``dask``: the same chunks submitted to a running ``dask.distributed`` scheduler
  (``scheduler`` is its address, e.g. ``tcp://10.0.0.5:8786``), to scale out.

Every backend splits with the one splitter of the kernels, ``twmr_core``'s
``split_over_threads``, given the backend's executor.

Each row's result depends only on that row, so every backend and every ``n_jobs`` gives the
same numbers, bit for bit. ``n_jobs = 1`` evaluates in this process (on Dask: in one task).
"""

from __future__ import annotations

from functools import partial

import numpy as np

from twmr_core import (
    ControllerOptions,
    PackedScenarios,
    RobotParams,
    evaluate_batch,
    split_over_threads,
)

from .backends import check_execution, open_pool


def evaluate_chunk(controller: str, genes: np.ndarray, packed: PackedScenarios,
                   nominal: RobotParams, options: ControllerOptions) -> np.ndarray:
    """Metrics of a block of individuals: ``evaluate_batch`` on packed scenarios.

    Parameters
    ----------
    controller : {'afsmc', 'smc', 'kanayama'}
    genes : ndarray, shape (n, n_genes)
    packed : PackedScenarios — from ``twmr_core.pack_scenarios`` (built once per run)
    nominal : RobotParams — the controller's model
    options : ControllerOptions

    Returns
    -------
    ndarray, shape (n, n_scenarios, N_METRICS)
    """
    return evaluate_batch(controller, genes, packed, nominal, options)


def evaluate_rows(controller: str, genes: np.ndarray, packed: PackedScenarios,
                  nominal: RobotParams, options: ControllerOptions, lo: int, hi: int
                  ) -> np.ndarray:
    """:func:`evaluate_chunk` of rows ``lo .. hi - 1`` of ``genes`` (a task of the splitter)."""
    return evaluate_chunk(controller, genes[lo:hi], packed, nominal, options)


class _DaskExecutor:
    """``submit`` of a dask.distributed client, each task a fresh one (``pure=False``: no
    hashing of the arguments; the results are deterministic anyway)."""

    def __init__(self, client):
        self.client = client

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)


class BatchEvaluator:
    """Evaluate gene matrices on a fixed scenario set, in parallel.

    Use it as a context manager so that the worker pool (or the Dask client) is opened once
    for a whole GA run and closed at the end.

    Parameters
    ----------
    controller : str
    packed : PackedScenarios
    nominal : RobotParams
    options : ControllerOptions
    n_jobs : int — number of chunks and workers (>= 1)
    backend : {'threading', 'loky', 'dask'}
    scheduler : str, optional — Dask scheduler address (required for backend 'dask')
    threads : callable, optional (threading) — ``threads()`` is how many of the ``n_jobs``
        threads one call may use now (a run beside others: one; the last run of a batch:
        the workers the others left, :meth:`pipeline.runpool.RunPool.share`); by default all
    """

    def __init__(self, controller: str, packed: PackedScenarios, nominal: RobotParams,
                 options: ControllerOptions, n_jobs: int = 2, backend: str = "threading",
                 scheduler: str | None = None, threads=None):
        check_execution(n_jobs, backend, scheduler)
        self.controller, self.packed = controller, packed
        self.nominal, self.options = nominal, options
        self.n_jobs, self.backend, self.scheduler = n_jobs, backend, scheduler
        self.threads = threads
        self._executor = None
        self._client = None

    def __enter__(self) -> BatchEvaluator:
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()

    def open(self):
        if self._executor is not None or (self.n_jobs == 1 and self.backend != "dask"):
            return
        self._executor, self._client = open_pool(self.backend, self.n_jobs, self.scheduler,
                                                 "twmr-eval")
        if self._client is not None:
            self._executor = _DaskExecutor(self._client)

    def close(self):
        if self._client is None and self._executor is not None:
            self._executor.shutdown(wait=True)
        self._executor = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __call__(self, genes, packed: PackedScenarios | None = None) -> np.ndarray:
        """Metrics of every row of ``genes`` (shape (n, n_genes)) on every scenario of
        ``packed`` (default: the evaluator's own scenarios).

        Returns
        -------
        ndarray, shape (n, n_scenarios, N_METRICS)
        """
        genes = np.ascontiguousarray(np.atleast_2d(np.asarray(genes, dtype=float)))
        args = (self.packed if packed is None else packed, self.nominal, self.options)
        self.open()
        if self.backend == "threading":
            # the fast kernel's (scenario, block) items are split, not the rows
            n = self.n_jobs if self.threads is None else max(1, min(self.n_jobs, self.threads()))
            return evaluate_batch(self.controller, genes, *args, n_threads=n,
                                  executor=self._executor)
        task = partial(evaluate_rows, self.controller, genes, *args)
        n = genes.shape[0]
        if n == 0:
            return task(0, 0)
        if self.backend == "dask" and self.n_jobs == 1:
            # the splitter runs a single piece in this process; the cluster is asked for here
            return self._executor.submit(task, 0, n).result()
        parts = split_over_threads(task, n, self.n_jobs, self._executor)
        return np.concatenate(parts, axis=0)
