"""The thesis's genetic algorithm (SPEC §9), behind the contract of
:mod:`pipeline.study.algorithms`.

One generation: tournament selection of ``population - elite`` parents, crossover of pairs with
probability ``cx_prob``, mutation with probability ``mut_prob`` (the operators of
:mod:`.operators`), evaluation of the changed individuals as ONE batch, then the ``elite``
best-ever individuals (the hall of fame) join the offspring unchanged. A checkpoint after every
generation (:func:`pipeline.study.state.save_checkpoint`) holds the population, the generation,
the hall of fame, the logbook, every evaluation so far and both RNG states.
"""

from __future__ import annotations

import time
from pathlib import Path

from deap import tools

from ...config import Experiment
from ..state import (
    RunState,
    evaluate_individuals,
    load_checkpoint,
    new_logbook,
    record_generation,
    save_checkpoint,
)
from .operators import build_toolbox, seed_rngs

NAME = "ga"


def run(exp: Experiment, controller: str, seed: int, fitness, *, run_key: str = "",
        checkpoint: str | Path | None = None, resume: bool = False,
        stop_after: int | None = None, progress=None) -> RunState:
    """Run (or resume) one GA run of ``exp`` for ``controller`` and ``seed``.

    Parameters
    ----------
    exp : Experiment — its ``ga`` settings and ``bounds`` are used
    controller : str
    seed : int — seeds both generators (:func:`.operators.seed_rngs`)
    fitness : callable — genes (n, n_genes) -> (fitness (n,), diverged (n,) bool), e.g.
        :class:`pipeline.study.objective.ExperimentFitness`; called once per generation with
        every changed individual
    run_key : str — identifies the config; a checkpoint made with another key is refused
    checkpoint : path, optional — written after every generation
    resume : bool — continue from ``checkpoint`` if it exists
    stop_after : int, optional — stop after this generation (an interruption, for tests)
    progress : tqdm-like, optional — ``update(1)`` and ``set_postfix_str`` after each generation

    Returns
    -------
    RunState — ``finished`` is False only when ``stop_after`` stopped it early
    """
    ga = exp.ga
    py_rng, np_rng = seed_rngs(seed)
    tb = build_toolbox(ga, exp.bounds_array(controller), py_rng, np_rng)
    t_start = time.perf_counter()

    state = None
    if resume and checkpoint is not None and Path(checkpoint).exists():
        state = load_checkpoint(checkpoint)
        if (state.controller, state.seed, state.run_key) != (controller, seed, run_key):
            raise ValueError(f"{checkpoint}: the checkpoint belongs to another run or config "
                             f"({state.controller}, seed {state.seed}, config {state.run_key}); "
                             f"run without --resume to start again")
        py_rng.setstate(state.py_state)
        np_rng.bit_generator.state = state.np_state
        if progress is not None:
            progress.update(state.gen)
        if state.finished:
            return state

    def snapshot(res: RunState):
        res.py_state, res.np_state = py_rng.getstate(), np_rng.bit_generator.state
        res.wall_s = wall0 + (time.perf_counter() - t_start)
        if checkpoint is not None:
            save_checkpoint(res, checkpoint)

    if state is None:
        wall0 = 0.0
        pop = tb.population(ga.population)
        genes, fit, div = evaluate_individuals(fitness, pop)
        hof = tools.HallOfFame(max(1, ga.elite))
        hof.update(pop)
        logbook = new_logbook()
        record_generation(logbook, 0, len(pop), pop, hof)
        state = RunState(controller, seed, run_key, 0, pop, hof, logbook, [0], [genes], [fit],
                         [div], (), {}, 0.0, False, algorithm=NAME)
        state.finished = ga.generations == 0
        snapshot(state)
        if progress is not None:
            progress.set_postfix_str(f"best {state.best_fitness:.4g}")
    else:
        wall0 = state.wall_s

    while state.gen < ga.generations:
        if stop_after is not None and state.gen >= stop_after:
            return state
        gen = state.gen + 1
        elite = [tb.clone(ind) for ind in state.hof[: ga.elite]]
        offspring = tb.vary(tb.select(state.population, len(state.population) - len(elite)))
        invalid = [ind for ind in offspring if not ind.fitness.valid]
        genes, fit, div = evaluate_individuals(fitness, invalid)
        state.population = elite + offspring
        state.hof.update(offspring)
        record_generation(state.logbook, gen, len(invalid), state.population, state.hof)
        state.eval_gen.append(gen)
        state.eval_genes.append(genes)
        state.eval_fitness.append(fit)
        state.eval_diverged.append(div)
        state.gen = gen
        state.finished = gen >= ga.generations
        snapshot(state)
        if progress is not None:
            progress.update(1)
            progress.set_postfix_str(f"best {state.best_fitness:.4g}")
    return state
