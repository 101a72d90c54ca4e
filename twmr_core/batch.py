"""Dispatch: one logged run (``simulate``) and batches (``evaluate_batch``) onto the kernels.

The data path is Scenario -> ``pack_scenarios`` (the kernels' padded arrays, built once per
scenario set) -> a kernel (:mod:`twmr_core.kernels.fast` where it applies, else the reference
``kernels.reference._run``), split over threads by ``split_over_threads`` -> metrics (or, for
``simulate``, a :class:`~twmr_core.results.SimResult`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import compile_ahead
from .kernels import blocks, fast
from .kernels.reference import _batch, _run
from .metrics import METRIC_NAMES, N_METRICS
from .params import (
    DEFAULT_GAINS,
    ControllerOptions,
    RobotParams,
    controller_code,
    gains_to_kernel,
)
from .results import N_LOG, SimResult
from .scenario import Scenario


def _kernel_inputs(controller, options, nominal):
    options = options or ControllerOptions()
    nominal = nominal or RobotParams()
    return controller_code(controller), options, nominal


def simulate(controller: str = "afsmc", gains=None, scenario: Scenario | None = None,
             nominal: RobotParams | None = None,
             options: ControllerOptions | None = None) -> SimResult:
    """Run one logged closed-loop simulation.

    Parameters
    ----------
    controller : {'afsmc', 'smc', 'kanayama'}
    gains : array_like, optional — the controller's genes (11, or 9 for kanayama); defaults to
        the thesis's Table 5.2 (afsmc) or 5.1 (smc)
    scenario : Scenario, optional — default: the eight from [1, 2, pi/2], T = 5 s
    nominal : RobotParams, optional — the controller's model (Table 3.1); the plant is
        ``scenario.plant`` or, if None, the same parameters
    options : ControllerOptions, optional

    Returns
    -------
    SimResult
    """
    code, options, nominal = _kernel_inputs(controller, options, nominal)
    scenario = scenario or Scenario("eight", (1.0, 2.0, math.pi / 2))
    genes = DEFAULT_GAINS[controller] if gains is None else gains
    g = gains_to_kernel(controller, genes)
    if g.ndim != 1:
        raise ValueError("simulate takes one gain vector; use evaluate_batch for a matrix")
    plant = scenario.plant or nominal
    n = scenario.n
    log = np.zeros((n + 1, N_LOG))
    met = np.zeros(N_METRICS)
    compile_ahead.before_reference()
    n_done = _run(code, g, options.to_array(), options.membership, nominal.to_array(),
                  plant.to_array(), np.array(scenario.q0), float(scenario.dt), n,
                  scenario.reference(), _dist(scenario), _noise(scenario), log,
                  np.empty(n + 1), met)
    metrics = dict(zip(METRIC_NAMES, met.tolist(), strict=True))
    params = {"controller": controller, "gains": np.asarray(genes, float).tolist(),
              "scenario": scenario.describe(), "nominal": nominal.as_dict(),
              "plant": plant.as_dict(), "options": options.as_dict()}
    return SimResult(log[:n_done], metrics, params)


def _dist(sc: Scenario) -> np.ndarray:
    return np.zeros((0, 2)) if sc.disturbance is None else sc.disturbance


def _noise(sc: Scenario) -> np.ndarray:
    return np.zeros((0, 5)) if sc.noise is None else sc.noise


@dataclass(frozen=True)
class PackedScenarios:
    """A scenario set in the kernel's padded-array layout (built once, shared by all batches)."""

    plants: np.ndarray
    q0s: np.ndarray
    dts: np.ndarray
    ns: np.ndarray
    refs: np.ndarray
    dists: np.ndarray
    noises: np.ndarray

    @property
    def n_scenarios(self) -> int:
        return self.ns.shape[0]


def pack_scenarios(scenarios: Sequence[Scenario], nominal: RobotParams | None = None
                   ) -> PackedScenarios:
    """Sample each scenario's reference once and pad everything into arrays for ``_batch``."""
    nominal = nominal or RobotParams()
    scenarios = list(scenarios)
    if not scenarios:
        raise ValueError("the scenario set is empty")
    ns = np.array([sc.n for sc in scenarios], dtype=np.int64)
    nmax = int(ns.max())
    refs = np.zeros((len(scenarios), nmax + 1, 7))
    any_dist = any(sc.disturbance is not None for sc in scenarios)
    any_noise = any(sc.noise is not None for sc in scenarios)
    dists = np.zeros((len(scenarios), (2 * nmax + 1) if any_dist else 0, 2))
    noises = np.zeros((len(scenarios), (nmax + 1) if any_noise else 0, 5))
    for s, sc in enumerate(scenarios):
        refs[s, : sc.n + 1] = sc.reference()
        if sc.disturbance is not None:
            dists[s, : 2 * sc.n + 1] = sc.disturbance
        if sc.noise is not None:
            noises[s, : sc.n + 1] = sc.noise
    plants = np.stack([(sc.plant or nominal).to_array() for sc in scenarios])
    q0s = np.array([sc.q0 for sc in scenarios])
    dts = np.array([sc.dt for sc in scenarios])
    return PackedScenarios(plants, q0s, dts, ns, refs, dists, noises)


def split_over_threads(task, n_items: int, n_threads: int = 1, executor=None) -> list:
    """Run ``task(lo, hi)`` over contiguous pieces of ``range(n_items)`` on up to ``n_threads``
    threads (the kernels release the GIL) and return the results in order.

    ``executor`` is a thread pool to reuse; by default one is made for the call. With one
    thread the task runs in the calling thread.
    """
    n_threads = max(1, min(int(n_threads), n_items))
    if n_threads == 1:
        return [task(0, n_items)]
    edges = np.linspace(0, n_items, n_threads + 1).round().astype(int)
    pieces = [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    if executor is None:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(n_threads) as pool:
            return [f.result() for f in [pool.submit(task, a, b) for a, b in pieces]]
    return [f.result() for f in [executor.submit(task, a, b) for a, b in pieces]]


def evaluate_batch(controller: str, gains, scenarios: Sequence[Scenario] | PackedScenarios,
                   nominal: RobotParams | None = None,
                   options: ControllerOptions | None = None, kernel: str = "auto",
                   n_threads: int = 1, executor=None) -> np.ndarray:
    """Metrics of every individual on every scenario, with no time series stored.

    Parameters
    ----------
    controller : {'afsmc', 'smc', 'kanayama'}
    gains : array_like, shape (n_individuals, n_genes)
    scenarios : sequence of Scenario, or the PackedScenarios of ``pack_scenarios``
    nominal, options : as in :func:`simulate`
    kernel : {'auto', 'fast', 'plain'}
        'plain' runs the reference kernel ``_run`` per individual and scenario. 'fast' runs the
        SIMD kernel of :mod:`twmr_core.kernels.fast` (faster, ``twmr bench`` says by how much;
        it agrees with 'plain' to rounding, and covers everything but the DC motor model and
        measurement noise). 'auto'
        takes 'fast' where it applies and 'plain' otherwise.
    n_threads : int
        Split the work over this many threads (the kernels release the GIL): the fast kernel's
        (scenario, block of 32 individuals) items, or the plain kernel's rows. The result does
        not depend on it, bit for bit.
    executor : concurrent.futures.Executor, optional
        A thread pool to run on (keep one open across GA generations); by default one is made
        for the call when ``n_threads > 1``.

    Returns
    -------
    ndarray, shape (n_individuals, n_scenarios, N_METRICS) — columns in ``METRIC_NAMES`` order.
    A diverged run has ``diverged = 1`` and the penalty ITAE; it never raises.
    """
    if kernel not in ("auto", "fast", "plain"):
        raise ValueError(f"kernel must be 'auto', 'fast' or 'plain', got {kernel!r}")
    code, options, nominal = _kernel_inputs(controller, options, nominal)
    g = gains_to_kernel(controller, np.atleast_2d(np.asarray(gains, dtype=float)))
    packed = scenarios if isinstance(scenarios, PackedScenarios) else pack_scenarios(
        scenarios, nominal)
    out = np.zeros((g.shape[0], packed.n_scenarios, N_METRICS))
    if kernel != "plain":
        if fast.supports(packed.plants, packed.noises, options.membership):
            run_fast(code, g, options.to_array(), options.membership, nominal.to_array(),
                     packed, out, n_threads=n_threads, executor=executor)
            return out
        if kernel == "fast":
            raise ValueError("kernel='fast' does not cover the DC motor model, measurement "
                             "noise or a degenerate membership triangle; use 'auto' or 'plain'")
    args = (options.to_array(), options.membership, nominal.to_array(), packed.plants,
            packed.q0s, packed.dts, packed.ns, packed.refs, packed.dists, packed.noises)
    compile_ahead.before_reference()
    split_over_threads(lambda a, b: _batch(code, g[a:b], *args, out[a:b]), g.shape[0],
                       n_threads, executor)
    return out


def run_fast(code: int, gains: np.ndarray, copt: np.ndarray, membership: np.ndarray,
              nom: np.ndarray, packed, out: np.ndarray, n_threads: int = 1,
              executor=None) -> int:
    """Fill ``out`` (n_ind, n_scen, N_METRICS) with the fast kernel; return the number of runs
    that fell back to the reference kernel.

    Parameters
    ----------
    code : int — controller code; gains : float64[n_ind, 11] in the kernel layout
    copt, membership, nom : the kernel arrays of ControllerOptions and the nominal RobotParams
    packed : PackedScenarios (must satisfy :func:`supports`)
    n_threads : int — split the (scenario, block) work items over this many threads (the
        kernel releases the GIL); 1 runs in the calling thread
    executor : concurrent.futures.Executor, optional — a thread pool to use (keep one open
        across generations: starting a pool costs about a millisecond); by default a pool is
        made for this call
    """
    gains = np.ascontiguousarray(gains, dtype=float)
    redo = np.zeros((gains.shape[0], packed.n_scenarios), dtype=np.bool_)
    args = (code, gains, copt, membership, nom, packed.plants, packed.q0s, packed.dts, packed.ns,
            packed.refs, packed.dists, out, redo)
    n_items = blocks.n_work_items(gains.shape[0], packed.n_scenarios)
    compile_ahead.before_fast()
    n_redo = sum(int(r) for r in split_over_threads(
        lambda lo, hi: blocks._fast_batch(*args, lo, hi), n_items, n_threads, executor))
    if n_redo:
        _redo_with_reference(code, gains, copt, membership, nom, packed, out, redo)
    return n_redo


def _redo_with_reference(code, gains, copt, membership, nom, packed, out, redo):
    """Make the runs flagged in ``redo`` (n_ind, n_scen) with the reference batch kernel, one
    call per scenario, with the argument types of every other ``_batch`` call (C-contiguous
    slices), so that no second specialisation of it is compiled."""
    compile_ahead.before_reference()
    for s in range(packed.n_scenarios):
        idx = np.flatnonzero(redo[:, s])
        if idx.size == 0:
            continue
        one = slice(s, s + 1)
        part = np.zeros((idx.size, 1, N_METRICS))
        _batch(code, gains[idx], copt, membership, nom, packed.plants[one], packed.q0s[one],
               packed.dts[one], packed.ns[one], packed.refs[one], packed.dists[one],
               packed.noises[one], part)
        out[idx, s] = part[:, 0]
