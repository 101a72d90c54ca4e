"""Parallel evaluation of a generation: one batch, split across workers with joblib.

The GA hands a whole generation (a gene matrix) to :class:`BatchEvaluator`, which evaluates it
on one of three backends:

- ``threading`` (default): ``n_jobs`` threads in this process, kept open for the whole GA run.
  The Numba kernels release the GIL, so the batch is split without pickling: the fast kernel's
  (scenario, block of 32 individuals) work items, or the plain kernel's rows. This is the
  fastest on one machine (``make bench``: a 30-individual generation in about half the time of
  two loky processes, which must split rows and pay for pickling);
- ``loky``: worker processes (joblib), reused across generations; the rows are split into
  ``n_jobs`` contiguous chunks, each evaluated by :func:`evaluate_chunk` (a top-level, picklable
  function around ``twmr_core.evaluate_batch``);
- ``dask``: the same chunks through joblib's Dask backend on a running ``dask.distributed``
  scheduler (``scheduler`` is its address, e.g. ``tcp://10.0.0.5:8786``), to scale out.

Each row's result depends only on that row, so every backend and every ``n_jobs`` gives the
same numbers, bit for bit. ``n_jobs = 1`` evaluates in this process without joblib.
"""

from __future__ import annotations

import numpy as np

from twmr_core import ControllerOptions, PackedScenarios, RobotParams, evaluate_batch

BACKENDS = ("threading", "loky", "dask")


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


def split_rows(n: int, parts: int) -> list:
    """Contiguous index ranges (start, stop) that cover 0 .. n - 1 in at most ``parts`` pieces."""
    parts = max(1, min(parts, n))
    edges = np.linspace(0, n, parts + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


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
    """

    def __init__(self, controller: str, packed: PackedScenarios, nominal: RobotParams,
                 options: ControllerOptions, n_jobs: int = 2, backend: str = "threading",
                 scheduler: str | None = None):
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
        if not isinstance(n_jobs, int) or n_jobs < 1:
            raise ValueError(f"n_jobs must be an integer >= 1, got {n_jobs!r}")
        if backend == "dask" and not scheduler:
            raise ValueError("backend 'dask' needs a scheduler address (--scheduler ADDRESS)")
        self.controller, self.packed = controller, packed
        self.nominal, self.options = nominal, options
        self.n_jobs, self.backend, self.scheduler = n_jobs, backend, scheduler
        self._parallel = None
        self._client = None
        self._config = None
        self._pool = None

    def __enter__(self) -> BatchEvaluator:
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()

    def open(self):
        if (self._parallel is not None or self._pool is not None
                or (self.n_jobs == 1 and self.backend != "dask")):
            return
        if self.backend == "threading":
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(self.n_jobs, thread_name_prefix="twmr-eval")
            return
        import joblib

        if self.backend == "dask":
            from dask.distributed import Client

            try:
                self._client = Client(self.scheduler, timeout="10s", set_as_default=False)
            except OSError as exc:
                raise ValueError(f"cannot reach the Dask scheduler at {self.scheduler}: "
                                 f"{exc}") from None
            # joblib's dask backend uses the client it is given; scatter nothing (the packed
            # scenarios travel with each task, a few MB at most).
            self._config = joblib.parallel_config(backend="dask", client=self._client,
                                                  scatter=None)
            self._config.__enter__()
            self._parallel = joblib.Parallel(n_jobs=self.n_jobs)
        else:
            self._parallel = joblib.Parallel(n_jobs=self.n_jobs, backend=self.backend)
        self._parallel.__enter__()

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._parallel is not None:
            self._parallel.__exit__(None, None, None)
            self._parallel = None
        if self._config is not None:
            self._config.__exit__(None, None, None)
            self._config = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __call__(self, genes) -> np.ndarray:
        """Metrics of every row of ``genes`` (shape (n, n_genes)) on every scenario.

        Returns
        -------
        ndarray, shape (n, n_scenarios, N_METRICS)
        """
        genes = np.ascontiguousarray(np.atleast_2d(np.asarray(genes, dtype=float)))
        args = (self.packed, self.nominal, self.options)
        if self._parallel is None and self._pool is None:
            if self.n_jobs > 1 or self.backend == "dask":
                self.open()
            else:
                return evaluate_chunk(self.controller, genes, *args)
        if self._pool is not None:
            return evaluate_batch(self.controller, genes, *args, n_threads=self.n_jobs,
                                  executor=self._pool)
        from joblib import delayed

        chunks = split_rows(genes.shape[0], self.n_jobs)
        parts = self._parallel(delayed(evaluate_chunk)(self.controller, genes[a:b], *args)
                               for a, b in chunks)
        return np.concatenate(parts, axis=0)
