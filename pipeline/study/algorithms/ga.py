"""The thesis's genetic algorithm (SPEC §9), behind the contract of
:mod:`pipeline.study.algorithms`.

One generation: tournament selection of ``population - elite`` parents, crossover of pairs with
probability ``cx_prob``, mutation with probability ``mut_prob`` (the operators of
:mod:`.operators`), evaluation of the changed individuals as ONE batch, then the ``elite``
best-ever individuals (the hall of fame) join the offspring unchanged. A checkpoint after every
generation (:func:`pipeline.study.state.save_checkpoint`) holds the population, the generation,
the hall of fame, the logbook, every evaluation so far and both RNG states.

With ``fitness.resample = 'generation'`` each generation meets new draws
(:meth:`pipeline.study.objective.ExperimentFitness.for_generation`): the elite is re-scored
with the children on them (those evaluations count), and the hall of fame is rebuilt from the
generation's population, so that no fitness on older draws is compared with a new one.
"""

from __future__ import annotations

from pathlib import Path

from deap import tools

from ...config import Experiment
from ..state import (
    RunState,
    evaluate_individuals,
    generation_fitness,
    individual_class,
    load_checkpoint,
    new_logbook,
    record_generation,
    save_checkpoint,
)
from .checkpoint import Snapshot, resume_state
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
    fitness : callable — genes (n, n_genes) -> (fitness (n,), diverged (n,) bool[, violation
        (n,)]), e.g.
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
    # Deb's rules in the tournament and the hall of fame when the experiment has constraints
    individual = individual_class(1, bool(exp.fitness.constraints))
    tb = build_toolbox(ga, exp.bounds_array(controller), py_rng, np_rng, individual)
    state = resume_state(checkpoint, resume, load_checkpoint, (controller, seed, run_key),
                         lambda st: (st.controller, st.seed, st.run_key), py_rng, np_rng,
                         progress)
    if state is not None and state.finished:
        return state
    snapshot = Snapshot(checkpoint, save_checkpoint, py_rng, np_rng,
                        0.0 if state is None else state.wall_s)

    if state is None:
        pop = tb.population(ga.population)
        genes, fit, div, viol = evaluate_individuals(generation_fitness(fitness, seed, 0)[0], pop)
        hof = tools.HallOfFame(max(1, ga.elite))
        hof.update(pop)
        logbook = new_logbook()
        record_generation(logbook, 0, len(pop), pop, hof)
        state = RunState(controller, seed, run_key, 0, pop, hof, logbook, [0], [genes], [fit],
                         [div], (), {}, 0.0, False, algorithm=NAME, eval_violation=[viol])
        state.finished = ga.generations == 0
        snapshot(state)
        if progress is not None:
            progress.set_postfix_str(f"best {state.best_fitness:.4g}")

    while state.gen < ga.generations:
        if stop_after is not None and state.gen >= stop_after:
            return state
        gen = state.gen + 1
        gen_fitness, resample = generation_fitness(fitness, seed, gen)
        elite = [tb.clone(ind) for ind in state.hof[: ga.elite]]
        offspring = tb.vary(tb.select(state.population, len(state.population) - len(elite)))
        # resampled draws: the elite and every child are scored on this generation's draws
        scored = (elite + offspring if resample
                  else [ind for ind in offspring if not ind.fitness.valid])
        genes, fit, div, viol = evaluate_individuals(gen_fitness, scored)
        state.population = elite + offspring
        if resample:  # the hall of fame: this generation's best, all on one draw set
            state.hof.clear()
            state.hof.update(state.population)
        else:
            state.hof.update(offspring)
        record_generation(state.logbook, gen, len(scored), state.population, state.hof)
        state.append_generation(gen, genes, fit, div, viol)
        state.gen = gen
        state.finished = gen >= ga.generations
        snapshot(state)
        if progress is not None:
            progress.update(1)
            progress.set_postfix_str(f"best {state.best_fitness:.4g}")
    return state
