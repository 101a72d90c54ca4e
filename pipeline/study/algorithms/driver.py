"""The run loop every ask/tell algorithm shares: budget, evaluation in batches, logbook,
checkpoints after every generation and bit-identical resume.

An algorithm core is any object with ``ask(k) -> U`` (at most ``k`` points of [0, 1]^n, shape
(m, n)), ``tell(fitness)`` (the fitness of the points of the last ``ask``) and ``state`` (plain,
picklable data from which ``make_core(n, seed, state)`` rebuilds it exactly). A core may set
``zero_decades`` (default 0): the genes with lower bound 0 are then mapped from [0, 1] on that
log-like scale (:func:`pipeline.study.algorithms.bounds.zero_warp`). One generation is
one ``ask``, ONE batch through the fitness, one ``tell``. One evaluation is one gene vector
through the fitness; the budget is ``ga.population * ga.generations`` evaluations and is never
exceeded. Every random draw is the core's, from the seed, so the result does not depend on how
the fitness splits its batch (n_jobs, backend).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from deap import tools

from ...config import Experiment
from ..state import (
    Individual,
    RunState,
    evaluate_individuals,
    load_checkpoint,
    new_logbook,
    record_generation,
    save_checkpoint,
)
from .bounds import to_genes
from .checkpoint import resume_state


def core_generator(seed: int, state: dict | None = None) -> np.random.Generator:
    """A core's one generator: from ``seed`` (through a ``SeedSequence``), or continuing
    ``state["rng"]`` (its ``bit_generator.state``) when a core is rebuilt from a checkpoint."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    if state is not None:
        rng.bit_generator.state = state["rng"]
    return rng


def budget(exp: Experiment) -> int:
    """Evaluations one run may spend: ``ga.population * ga.generations`` (900 for the thesis)."""
    return exp.ga.population * exp.ga.generations


def run_ask_tell(exp: Experiment, controller: str, seed: int, fitness, algorithm: str,
                 make_core, *, run_key: str = "", checkpoint: str | Path | None = None,
                 resume: bool = False, stop_after: int | None = None,
                 progress=None) -> RunState:
    """Run (or resume) one run of an ask/tell algorithm.

    Parameters
    ----------
    exp : Experiment — its bounds and budget (:func:`budget`) are used
    controller : str
    seed : int
    fitness : callable — the contract's fitness (:mod:`pipeline.study.algorithms`): genes
        (n, n_genes) -> (fitness (n,), diverged (n,) bool, violation (n,)), called once per
        generation with the whole generation (the violation is recorded, not optimised)
    algorithm : str — the algorithm's name, stored in the state and checked on resume
    make_core : callable — (n_genes, seed, state or None) -> core (module docstring)
    run_key, checkpoint, resume, stop_after, progress : as
        :func:`pipeline.study.algorithms.ga.run`
        (``stop_after`` counts generations from 0, the first batch)

    Returns
    -------
    RunState — ``population`` is the last generation, ``hof`` the best-ever individuals,
    ``algo_state`` the core's state; ``finished`` is False only when ``stop_after`` stopped it
    """
    bounds = exp.bounds_array(controller)
    n_max = budget(exp)
    t_start = time.perf_counter()
    state = resume_state(checkpoint, resume, load_checkpoint,
                         (algorithm, controller, seed, run_key),
                         lambda st: (st.algorithm, st.controller, st.seed, st.run_key),
                         None, None)  # the core's generator is in algo_state
    if state is not None:
        # built first, also for a finished run: the core checks that its state is one it made
        core = make_core(len(bounds), seed, state.algo_state)
        if progress is not None:  # generation 0 is the first batch: gen + 1 are done
            progress.update(state.gen + 1)
        if state.finished:
            return state
        wall0 = state.wall_s
    else:
        core = make_core(len(bounds), seed, None)
        hof = tools.HallOfFame(max(1, exp.ga.elite))
        state = RunState(controller, seed, run_key, -1, [], hof, new_logbook(), [], [], [], [],
                         (), {}, 0.0, False, algo_state=core.state, algorithm=algorithm)
        wall0 = 0.0

    while state.n_evaluations < n_max:
        if stop_after is not None and state.gen >= stop_after:
            return state
        u = core.ask(n_max - state.n_evaluations)
        pop = [Individual(row) for row in
               to_genes(u, bounds, getattr(core, "zero_decades", 0.0)).tolist()]
        genes, fit, div, viol = evaluate_individuals(fitness, pop)
        core.tell(fit)
        state.gen += 1
        state.population = pop
        state.hof.update(pop)
        record_generation(state.logbook, state.gen, len(pop), pop, state.hof)
        state.append_generation(state.gen, genes, fit, div, viol)
        state.algo_state = core.state
        state.finished = state.n_evaluations >= n_max
        state.wall_s = wall0 + (time.perf_counter() - t_start)
        if checkpoint is not None:
            save_checkpoint(state, checkpoint)
        if progress is not None:
            progress.update(1)
            progress.set_postfix_str(f"best {state.best_fitness:.4g}")
    return state


def ask_tell_runner(algorithm: str, core_class, default_settings):
    """The contract's ``run`` function for a core class ``core_class(n, seed, settings,
    state)``: :func:`run_ask_tell` with the core built from ``settings`` (keyword, default
    ``default_settings``)."""

    def run(exp: Experiment, controller: str, seed: int, fitness, *, run_key: str = "",
            checkpoint: str | Path | None = None, resume: bool = False,
            stop_after: int | None = None, progress=None,
            settings=default_settings) -> RunState:
        def make_core(n, seed, state):
            return core_class(n, seed, settings, state)

        return run_ask_tell(exp, controller, seed, fitness, algorithm, make_core,
                            run_key=run_key, checkpoint=checkpoint, resume=resume,
                            stop_after=stop_after, progress=progress)

    run.__doc__ = (f"One {algorithm} run of ``exp`` for ``controller`` and ``seed`` within the "
                   "experiment's budget; the arguments and the result are those of "
                   ":func:`pipeline.study.algorithms.driver.run_ask_tell`, plus ``settings`` "
                   f"(default {default_settings!r}).")
    return run
