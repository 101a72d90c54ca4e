"""The genetic algorithm (SPEC §9): a DEAP toolbox with bounded operators, an elite, and
checkpoints that make an interrupted run resumable bit for bit.

- ``creator`` classes are made once, here, at import (guarded), so that checkpoints and worker
  processes can unpickle individuals.
- :func:`build_toolbox` is the one factory of the toolbox. Its operators are small pure
  functions that draw from a *local* ``random.Random`` (DEAP's own operators use the global
  ``random`` module; these are ports of them that take the generator as an argument), so no
  random state leaks between runs in one process.
- No gene ever leaves its bounds: the initial population is uniform inside them (drawn from a
  local ``numpy.random.Generator``), SBX and polynomial mutation are bounded by construction,
  and blend crossover and Gaussian mutation are clipped.
- One generation: tournament selection of ``population - elite`` parents, crossover of pairs with
  probability ``cx_prob``, mutation with probability ``mut_prob``, evaluation of the changed
  individuals as ONE batch, then the ``elite`` best-ever individuals (the hall of fame) join the
  offspring unchanged.
- A checkpoint after every generation holds the population, the generation, the hall of fame,
  the logbook, every evaluation so far and both RNG states, written atomically.
"""

from __future__ import annotations

import pickle
import random
import time
from dataclasses import dataclass
from functools import partial
from operator import attrgetter
from pathlib import Path

import numpy as np
from deap import base, creator, tools

from twmr_core.metrics import M_DIVERGED

from .config import Experiment, GASettings
from .storage import atomic_path

# Created once per process; DEAP's creator is global, so guard against re-creation on reload.
if not hasattr(creator, "TwmrFitnessMin"):
    creator.create("TwmrFitnessMin", base.Fitness, weights=(-1.0,))
if not hasattr(creator, "TwmrIndividual"):
    creator.create("TwmrIndividual", list, fitness=creator.TwmrFitnessMin)

CHECKPOINT_VERSION = 1
# n_penalized: individuals of the population whose fitness holds at least one divergence penalty
LOG_FIELDS = ("gen", "nevals", "min", "median", "mean", "std", "max", "best", "n_penalized")


# --------------------------------------------------------------------------------------------
# Operators (ports of DEAP's, with the generator passed in)
# --------------------------------------------------------------------------------------------


def cx_sbx_bounded(ind1, ind2, eta: float, low, up, rng: random.Random):
    """Bounded simulated binary crossover (Deb), in place; DEAP's cxSimulatedBinaryBounded.

    Each gene is crossed with probability 1/2; children stay in [low, up].
    """
    for i, (xl, xu) in enumerate(zip(low, up, strict=True)):
        if rng.random() <= 0.5 and abs(ind1[i] - ind2[i]) > 1e-14:
            x1, x2 = min(ind1[i], ind2[i]), max(ind1[i], ind2[i])
            rand = rng.random()

            def spread(beta, rand=rand):
                alpha = 2.0 - beta ** -(eta + 1)
                if rand <= 1.0 / alpha:
                    return (rand * alpha) ** (1.0 / (eta + 1))
                return (1.0 / (2.0 - rand * alpha)) ** (1.0 / (eta + 1))

            c1 = 0.5 * (x1 + x2 - spread(1.0 + 2.0 * (x1 - xl) / (x2 - x1)) * (x2 - x1))
            c2 = 0.5 * (x1 + x2 + spread(1.0 + 2.0 * (xu - x2) / (x2 - x1)) * (x2 - x1))
            c1, c2 = min(max(c1, xl), xu), min(max(c2, xl), xu)
            if rng.random() <= 0.5:
                ind1[i], ind2[i] = c2, c1
            else:
                ind1[i], ind2[i] = c1, c2
    return ind1, ind2


def cx_blend_bounded(ind1, ind2, alpha: float, low, up, rng: random.Random):
    """BLX-alpha crossover (DEAP's cxBlend), in place, clipped to [low, up]."""
    for i, (xl, xu) in enumerate(zip(low, up, strict=True)):
        x1, x2 = ind1[i], ind2[i]
        gamma = (1.0 + 2.0 * alpha) * rng.random() - alpha
        ind1[i] = min(max((1.0 - gamma) * x1 + gamma * x2, xl), xu)
        ind2[i] = min(max(gamma * x1 + (1.0 - gamma) * x2, xl), xu)
    return ind1, ind2


def mut_polynomial_bounded(ind, eta: float, low, up, indpb: float, rng: random.Random):
    """Bounded polynomial mutation (Deb), in place; DEAP's mutPolynomialBounded.

    A gene with lo = hi is fixed and never changes.
    """
    mut_pow = 1.0 / (eta + 1.0)
    for i, (xl, xu) in enumerate(zip(low, up, strict=True)):
        if rng.random() <= indpb:
            rand = rng.random()
            if xu <= xl:
                continue
            x = ind[i]
            if rand < 0.5:
                xy = 1.0 - (x - xl) / (xu - xl)
                val = 2.0 * rand + (1.0 - 2.0 * rand) * xy ** (eta + 1)
                delta_q = val ** mut_pow - 1.0
            else:
                xy = 1.0 - (xu - x) / (xu - xl)
                val = 2.0 * (1.0 - rand) + 2.0 * (rand - 0.5) * xy ** (eta + 1)
                delta_q = 1.0 - val ** mut_pow
            ind[i] = min(max(x + delta_q * (xu - xl), xl), xu)
    return (ind,)


def mut_gaussian_bounded(ind, sigma: float, low, up, indpb: float, rng: random.Random):
    """Gaussian mutation with step ``sigma`` times the gene's range, clipped to [low, up]."""
    for i, (xl, xu) in enumerate(zip(low, up, strict=True)):
        if rng.random() <= indpb:
            ind[i] = min(max(ind[i] + rng.gauss(0.0, sigma * (xu - xl)), xl), xu)
    return (ind,)


def sel_tournament(individuals, k: int, tournsize: int, rng: random.Random):
    """``k`` tournaments of ``tournsize`` individuals drawn with replacement; DEAP's
    selTournament. Returns references (clone before changing them)."""
    return [max((rng.choice(individuals) for _ in range(tournsize)), key=attrgetter("fitness"))
            for _ in range(k)]


def var_and(population, toolbox, cx_prob: float, mut_prob: float, rng: random.Random):
    """Clone, cross consecutive pairs with ``cx_prob``, mutate each with ``mut_prob``
    (DEAP's varAnd); a changed child loses its fitness."""
    off = [toolbox.clone(ind) for ind in population]
    for i in range(1, len(off), 2):
        if rng.random() < cx_prob:
            off[i - 1], off[i] = toolbox.mate(off[i - 1], off[i])
            del off[i - 1].fitness.values, off[i].fitness.values
    for i in range(len(off)):
        if rng.random() < mut_prob:
            (off[i],) = toolbox.mutate(off[i])
            del off[i].fitness.values
    return off


def init_population(n: int, low, up, rng: np.random.Generator) -> list:
    """``n`` individuals uniform in [low, up] (one ``rng.uniform`` call, row-major)."""
    x = rng.uniform(np.asarray(low, float), np.asarray(up, float), size=(n, len(low)))
    return [creator.TwmrIndividual(row) for row in x.tolist()]


def seed_rngs(seed: int) -> tuple:
    """A local ``random.Random`` (operators) and ``numpy.random.Generator`` (initial
    population), both derived from one seed through a ``SeedSequence``."""
    np_seq, py_seq = np.random.SeedSequence(seed).spawn(2)
    py_rng = random.Random(int(py_seq.generate_state(1, np.uint64)[0]))
    return py_rng, np.random.default_rng(np_seq)


def build_toolbox(ga: GASettings, bounds, py_rng: random.Random,
                  np_rng: np.random.Generator) -> base.Toolbox:
    """The GA's toolbox: ``population(n)``, ``mate``, ``mutate``, ``select``, ``clone`` and
    ``vary(population)``, every random choice drawn from ``py_rng`` / ``np_rng``.

    Parameters
    ----------
    ga : GASettings
    bounds : ndarray, shape (n_genes, 2) — lo, hi of each gene
    py_rng : random.Random — drives selection, crossover and mutation
    np_rng : numpy.random.Generator — draws the initial population
    """
    bounds = np.asarray(bounds, dtype=float)
    low, up = bounds[:, 0].tolist(), bounds[:, 1].tolist()
    tb = base.Toolbox()
    tb.register("population", init_population, low=low, up=up, rng=np_rng)
    if ga.crossover == "sbx":
        tb.register("mate", cx_sbx_bounded, eta=ga.cx_eta, low=low, up=up, rng=py_rng)
    else:
        tb.register("mate", cx_blend_bounded, alpha=ga.cx_alpha, low=low, up=up, rng=py_rng)
    if ga.mutation == "polynomial":
        tb.register("mutate", mut_polynomial_bounded, eta=ga.mut_eta, low=low, up=up,
                    indpb=ga.mut_indpb, rng=py_rng)
    else:
        tb.register("mutate", mut_gaussian_bounded, sigma=ga.mut_sigma, low=low, up=up,
                    indpb=ga.mut_indpb, rng=py_rng)
    tb.register("select", sel_tournament, tournsize=ga.tournsize, rng=py_rng)
    tb.register("vary", partial(var_and, toolbox=tb, cx_prob=ga.cx_prob, mut_prob=ga.mut_prob,
                                rng=py_rng))
    return tb


# --------------------------------------------------------------------------------------------
# Fitness
# --------------------------------------------------------------------------------------------


class ExperimentFitness:
    """Fitness of a gene matrix: the experiment's aggregate of a batch evaluator's metrics.

    Parameters
    ----------
    exp : Experiment
    evaluator : callable — genes (n, n_genes) -> metrics (n, n_scenarios, N_METRICS), e.g. a
        :class:`pipeline.parallel.BatchEvaluator` on ``exp.fitness_scenarios()``

    Calling it returns (fitness (n,), diverged (n,) bool: any scenario diverged).
    """

    def __init__(self, exp: Experiment, evaluator):
        self.exp, self.evaluator = exp, evaluator

    def __call__(self, genes):
        m = self.evaluator(genes)
        return self.exp.aggregate(m), (m[..., M_DIVERGED] != 0).any(axis=1)


# --------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------


@dataclass
class GAResult:
    """The state of one GA run (also what a checkpoint holds).

    Attributes
    ----------
    controller : str; seed : int; run_key : str — the config hash the run was made with
    gen : int — last completed generation (0 = the initial population)
    population : list of individuals (genes, with fitness)
    hof : deap.tools.HallOfFame — best-ever individuals, best first
    logbook : deap.tools.Logbook — one record per generation (LOG_FIELDS)
    eval_gen, eval_genes, eval_fitness, eval_diverged : lists, one entry per generation —
        every evaluated individual: generation (int), genes (n, n_genes), fitness (n,),
        diverged (n,)
    py_state, np_state : the generators' states after generation ``gen``
    wall_s : float — wall time of the GA loop so far [s] (summed over resumed sessions)
    finished : bool — all generations done
    """

    controller: str
    seed: int
    run_key: str
    gen: int
    population: list
    hof: tools.HallOfFame
    logbook: tools.Logbook
    eval_gen: list
    eval_genes: list
    eval_fitness: list
    eval_diverged: list
    py_state: tuple
    np_state: dict
    wall_s: float
    finished: bool

    @property
    def best_genes(self) -> np.ndarray:
        return np.array(self.hof[0], dtype=float)

    @property
    def best_fitness(self) -> float:
        return float(self.hof[0].fitness.values[0])

    @property
    def n_evaluations(self) -> int:
        return int(sum(len(f) for f in self.eval_fitness))

    def evaluations(self) -> tuple:
        """All evaluations: gen (N,), genes (N, n_genes), fitness (N,), diverged (N,)."""
        gen = np.concatenate([np.full(len(f), g) for g, f in zip(self.eval_gen,
                                                                  self.eval_fitness,
                                                                  strict=True)])
        return (gen, np.concatenate(self.eval_genes), np.concatenate(self.eval_fitness),
                np.concatenate(self.eval_diverged))

    def to_state(self) -> dict:
        d = dict(self.__dict__)
        d["version"] = CHECKPOINT_VERSION
        return d

    @classmethod
    def from_state(cls, d: dict) -> GAResult:
        d = dict(d)
        if d.pop("version", None) != CHECKPOINT_VERSION:
            raise ValueError("checkpoint was written by another version of twmr")
        return cls(**d)


def save_checkpoint(result: GAResult, path: str | Path) -> None:
    """Pickle the run's state to ``path`` atomically (temporary file, fsync, rename)."""
    data = pickle.dumps(result.to_state(), protocol=pickle.HIGHEST_PROTOCOL)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)


def load_checkpoint(path: str | Path) -> GAResult:
    try:
        with open(path, "rb") as fh:
            return GAResult.from_state(pickle.load(fh))
    except (pickle.UnpicklingError, EOFError, AttributeError, TypeError, KeyError) as exc:
        raise ValueError(f"{path}: not a readable twmr checkpoint ({exc})") from None


def _record(logbook, gen: int, nevals: int, population, hof, penalty: float):
    f = np.array([ind.fitness.values[0] for ind in population])
    logbook.record(gen=gen, nevals=nevals, min=float(f.min()), median=float(np.median(f)),
                   mean=float(f.mean()), std=float(f.std()), max=float(f.max()),
                   best=float(hof[0].fitness.values[0]), n_penalized=int((f >= penalty).sum()))


def _evaluate(fitness, individuals) -> tuple:
    genes = np.array(individuals, dtype=float).reshape(len(individuals), -1)
    if genes.shape[0] == 0:
        return genes, np.zeros(0), np.zeros(0, dtype=bool)
    fit, div = fitness(genes)
    fit = np.asarray(fit, dtype=float)
    for ind, f in zip(individuals, fit, strict=True):
        ind.fitness.values = (float(f),)
    return genes, fit, np.asarray(div, dtype=bool)


def run_ga(exp: Experiment, controller: str, seed: int, fitness, *, run_key: str = "",
           checkpoint: str | Path | None = None, resume: bool = False,
           stop_after: int | None = None, progress=None) -> GAResult:
    """Run (or resume) one GA run of ``exp`` for ``controller`` and ``seed``.

    Parameters
    ----------
    exp : Experiment — its ``ga`` settings and ``bounds`` are used
    controller : str
    seed : int — seeds both generators (:func:`seed_rngs`)
    fitness : callable — genes (n, n_genes) -> (fitness (n,), diverged (n,)), e.g.
        :class:`ExperimentFitness`; called once per generation with every changed individual
    run_key : str — identifies the config; a checkpoint made with another key is refused
    checkpoint : path, optional — written after every generation
    resume : bool — continue from ``checkpoint`` if it exists
    stop_after : int, optional — stop after this generation (an interruption, for tests)
    progress : tqdm-like, optional — ``update(1)`` and ``set_postfix_str`` after each generation

    Returns
    -------
    GAResult — ``finished`` is False only when ``stop_after`` stopped it early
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

    def snapshot(res: GAResult):
        res.py_state, res.np_state = py_rng.getstate(), np_rng.bit_generator.state
        res.wall_s = wall0 + (time.perf_counter() - t_start)
        if checkpoint is not None:
            save_checkpoint(res, checkpoint)

    if state is None:
        wall0 = 0.0
        pop = tb.population(ga.population)
        genes, fit, div = _evaluate(fitness, pop)
        hof = tools.HallOfFame(max(1, ga.elite))
        hof.update(pop)
        logbook = tools.Logbook()
        logbook.header = LOG_FIELDS
        _record(logbook, 0, len(pop), pop, hof, exp.options.penalty)
        state = GAResult(controller, seed, run_key, 0, pop, hof, logbook, [0], [genes], [fit],
                         [div], (), {}, 0.0, False)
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
        genes, fit, div = _evaluate(fitness, invalid)
        state.population = elite + offspring
        state.hof.update(offspring)
        _record(state.logbook, gen, len(invalid), state.population, state.hof,
                exp.options.penalty)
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
