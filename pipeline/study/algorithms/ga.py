"""The thesis's genetic algorithm (SPEC §9), behind the contract of
:mod:`pipeline.study.algorithms`.

One generation: tournament selection of ``population - elite`` parents, crossover of pairs with
probability ``cx_prob``, mutation with probability ``mut_prob`` (the operators of
:mod:`.operators`), evaluation of the changed individuals as ONE batch, then the ``elite``
best-ever individuals (the hall of fame) join the offspring unchanged. A checkpoint after every
generation (written atomically in a thread of its own,
:class:`pipeline.study.state.CheckpointWriter`) holds the population, the generation, the hall
of fame, the logbook, every evaluation so far and both RNG states.

With ``fitness.resample = 'generation'`` each generation meets new draws
(:meth:`pipeline.study.problem.Problem.batch`): the elite is re-scored
with the children on them (those evaluations count), and the hall of fame is rebuilt from the
generation's population, so that no fitness on older draws is compared with a new one.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from deap import tools

from ...config import GASettings
from ..loop import legacy_callbacks, run_algorithm
from ..problem import Problem
from ..state import (
    RunState,
    evaluate_individuals,
    individual_class,
    new_logbook,
    record_generation,
)
from .operators import build_toolbox, seed_rngs

NAME = "ga"


@dataclass(frozen=True)
class GA:
    """The thesis's genetic algorithm with its settings (the ``[ga]`` section).

    Parameters
    ----------
    settings : GASettings — population, generations, operators and elite
    **overrides — :class:`pipeline.config.GASettings` fields to replace, e.g.
        ``GA(population=6, generations=2)``
    """

    settings: GASettings = field(default_factory=GASettings)
    name = NAME

    def __init__(self, settings: GASettings | None = None, **overrides):
        object.__setattr__(self, "settings",
                           replace(settings or GASettings(), algorithm=NAME, **overrides))

    @classmethod
    def from_experiment(cls, exp) -> GA:
        return cls(exp.ga)

    def with_budget(self, evaluations: int) -> GA:
        """This GA with ``evaluations // population`` generations (a nominal budget)."""
        return GA(self.settings, generations=int(evaluations) // self.settings.population)

    def start(self, problem: Problem, seed: int, state: RunState | None = None) -> _GARun:
        return _GARun(self.settings, problem, seed, state)


class _GARun:
    """One GA run (the runner of :mod:`pipeline.study.loop`)."""

    counts_first = False

    def __init__(self, ga: GASettings, problem: Problem, seed: int, state: RunState | None):
        self.ga, self.problem, self.seed = ga, problem, seed
        self.py_rng, self.np_rng = seed_rngs(seed)
        # Deb's rules in the tournament and the hall of fame when the experiment has constraints
        individual = individual_class(1, problem.constrained)
        self.tb = build_toolbox(ga, problem.bounds, self.py_rng, self.np_rng, individual)
        if state is not None:
            self.py_rng.setstate(state.py_state)
            self.np_rng.bit_generator.state = state.np_state

    def initial(self) -> RunState:
        ga, tb, seed = self.ga, self.tb, self.seed
        pop = tb.population(ga.population)
        genes, fit, div, viol = evaluate_individuals(self.problem.batch(seed, 0), pop)
        hof = tools.HallOfFame(max(1, ga.elite))
        hof.update(pop)
        logbook = new_logbook()
        record_generation(logbook, 0, len(pop), pop, hof)
        return RunState(self.problem.controller, seed, self.problem.run_key, 0, pop, hof,
                        logbook, [0], [genes], [fit], [div], (), {}, 0.0, False,
                        algorithm=NAME, eval_violation=[viol])

    def step(self, state: RunState) -> None:
        ga, tb = self.ga, self.tb
        gen = state.gen + 1
        gen_fitness, resample = self.problem.batch(self.seed, gen), self.problem.resamples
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

    def done(self, state: RunState) -> bool:
        return state.gen >= self.ga.generations

    def sync(self, state: RunState) -> None:
        state.py_state, state.np_state = self.py_rng.getstate(), self.np_rng.bit_generator.state

    def postfix(self, state: RunState) -> str:
        return f"best {state.best_fitness:.4g}"


def run(exp, controller: str, seed: int, fitness, *, run_key: str = "",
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
    return run_algorithm(GA.from_experiment(exp), Problem(exp, controller, fitness,
                                                          run_key=run_key), seed,
                         callbacks=legacy_callbacks(checkpoint, resume, progress),
                         stop_after=stop_after)
