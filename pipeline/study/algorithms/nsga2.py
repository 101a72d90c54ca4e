"""NSGA-II (Deb et al. 2002) with constraint-domination, from DEAP's ``selNSGA2``.

One run minimises every objective the fitness returns, under Deb's rules
(:mod:`pipeline.study.constraints`): a feasible individual dominates an infeasible one, the
smaller violation dominates among infeasible ones, and Pareto dominance decides among feasible
ones. With one objective it is a constrained (mu + lambda) GA whose survivors are chosen by
Deb's rules, then by crowding.

One generation:

1. parents: ``population`` binary tournaments by the crowded comparison (constraint-domination,
   then the larger crowding distance, then a coin), drawn from the run's local generator;
2. variation: the GA's bounded crossover and mutation (``[ga]`` cx_prob, cx_eta, mut_prob,
   mut_indpb, mut_eta), so no gene leaves its bounds;
3. evaluation of the changed children as ONE batch;
4. survivors: ``selNSGA2(parents + children, population)``;
5. the archive (``deap.tools.ParetoFront`` under constraint-domination: every non-dominated
   individual seen so far) is updated, and its feasible members' hypervolume is recorded
   (``deap.benchmarks.tools.hypervolume``) against a reference point fixed for the whole run:
   the configured one, or else 1.1 x the worst objective of generation 0's non-diverged
   individuals (recorded in ``algo_state['ref_point']``).

With ``fitness.resample = 'generation'`` (:meth:`pipeline.study.problem.Problem.batch`) each
generation meets new draws; an old fitness is then not comparable with a
new one, so every parent is re-scored with the children on the generation's draws (those
evaluations count and are recorded), and the archive is replaced by the survivors' front: the
chosen individual is chosen among the last generation's survivors on its draws.

Everything random is drawn from the generators of :func:`seed_rngs`; the state after every
generation (the checkpoint of :func:`pipeline.study.loop.run_algorithm`) holds the whole of it,
so a resumed run ends with exactly the result of an uninterrupted one.

The fitness callable: ``fitness(genes (n, n_genes)) -> (objectives, diverged[, violation])``
with objectives of shape (n,) or (n, n_obj), diverged (n,) bool and violation (n,) >= 0 (0 for
all when it is not returned), as :class:`pipeline.study.objective.ExperimentFitness` gives;
``len(exp.fitness.objective_names)`` objectives. The chosen individual of a run
(``state.hof[0]``, ``state.best_genes``) follows
``choose``: 'knee' (the feasible front member nearest the ideal point in objectives scaled to
[0, 1] over the front) or 'first' (the feasible member with the best first objective).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from deap import tools

from ...config import GASettings, NSGA2Settings
from ..loop import legacy_callbacks, run_algorithm
from ..problem import Problem
from ..state import (
    RunState,
    clone_individual,
    constrained_individual,
    evaluate_individuals,
    new_logbook,
    record_generation,
)
from .operators import build_toolbox, seed_rngs

NAME = "nsga2"
CHOICES = ("knee", "first")
REF_MARGIN = 1.1


# --------------------------------------------------------------------------------------------
# Pieces
# --------------------------------------------------------------------------------------------

def sel_tournament_dcd(individuals, k: int, rng) -> list:
    """``k`` binary tournaments by the crowded comparison (constraint-domination, then the
    larger ``fitness.crowding_dist``, then a coin from ``rng``), over shuffled copies of the
    population as DEAP's selTournamentDCD does (without its size-multiple-of-4 limit).
    Returns references."""

    def pick(a, b):
        if a.fitness.dominates(b.fitness):
            return a
        if b.fitness.dominates(a.fitness):
            return b
        ca, cb = a.fitness.crowding_dist, b.fitness.crowding_dist
        if ca != cb:
            return a if ca > cb else b
        return a if rng.random() <= 0.5 else b

    chosen = []
    while len(chosen) < k:
        perm = list(individuals)
        rng.shuffle(perm)
        for i in range(0, len(perm) - 1, 2):
            chosen.append(pick(perm[i], perm[i + 1]))
    return chosen[:k]


def feasible_points(individuals) -> np.ndarray:
    """Objectives of the feasible ``individuals``, shape (n_feasible, n_obj)."""
    pts = [ind.fitness.values for ind in individuals if ind.fitness.feasible]
    n_obj = len(individuals[0].fitness.values) if individuals else 0
    return np.array(pts, dtype=float).reshape(len(pts), n_obj)


def front_hypervolume(individuals, ref_point) -> float:
    """Hypervolume (DEAP's routine) of the feasible ``individuals`` that dominate
    ``ref_point`` (every objective minimised); 0 when there are none."""
    ref = np.asarray(ref_point, dtype=float)
    inside = [ind for ind in individuals
              if ind.fitness.feasible and np.all(np.asarray(ind.fitness.values) < ref)]
    if not inside:
        return 0.0
    # imported here: it loads scipy.spatial, which no other run needs
    from deap.benchmarks.tools import hypervolume as deap_hypervolume

    return float(deap_hypervolume(inside, ref))


def initial_ref_point(objectives: np.ndarray, diverged: np.ndarray) -> tuple:
    """:data:`REF_MARGIN` x the worst objective over the non-diverged rows (all rows if every
    one diverged), per objective; a non-positive worst value w gives w + |w| / 10 + 1."""
    rows = objectives[~diverged] if np.any(~diverged) else objectives
    worst = rows.max(axis=0)
    ref = np.where(worst > 0, REF_MARGIN * worst, worst + np.abs(worst) * 0.1 + 1.0)
    return tuple(float(x) for x in ref)


def choose(individuals, rule: str = "knee"):
    """The chosen member of a front (see the module docstring); the least-violating one when
    none is feasible."""
    if rule not in CHOICES:
        raise ValueError(f"choose must be one of {', '.join(CHOICES)}, got {rule!r}")
    feas = [ind for ind in individuals if ind.fitness.feasible]
    if not feas:
        return min(individuals, key=lambda ind: ind.fitness.violation)
    pts = feasible_points(feas)
    if rule == "first":
        return feas[int(np.lexsort(pts.T[::-1])[0])]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    dist = np.sqrt((((pts - lo) / span) ** 2).sum(axis=1))
    return feas[int(np.argmin(dist))]


def ranks_and_crowding(individuals) -> tuple:
    """Non-domination rank (0 = first front) and crowding distance of each individual, under
    constraint-domination; shape (n,) each. The individuals are not changed."""
    clones = [clone_individual(ind) for ind in individuals]
    for i, c in enumerate(clones):
        c.fitness.position = i
    rank = np.zeros(len(clones), dtype=int)
    crowd = np.zeros(len(clones))
    for r, front in enumerate(tools.sortNondominated(clones, len(clones))):
        tools.emo.assignCrowdingDist(front)
        for c in front:
            rank[c.fitness.position] = r
            crowd[c.fitness.position] = c.fitness.crowding_dist
    return rank, crowd


def pareto_table(state: RunState, objective_names, gene_names, run_id: str = ""):
    """The final population as a table: run_id, controller, rank, the objectives (columns
    ``obj_<metric>``), violation, feasible, crowding and the genes (``gene_names``); rank 0
    rows first, then by the first objective.

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    pop = state.population
    rank, crowd = ranks_and_crowding(pop)
    obj = np.array([ind.fitness.values for ind in pop], dtype=float)
    if obj.shape[1] != len(objective_names):
        raise ValueError(f"{len(objective_names)} objective names for {obj.shape[1]} objectives")
    df = pd.DataFrame({"run_id": run_id, "controller": state.controller, "rank": rank})
    for j, name in enumerate(objective_names):
        df[f"obj_{name}"] = obj[:, j]
    df["violation"] = [ind.fitness.violation for ind in pop]
    df["feasible"] = df["violation"] <= 0
    df["crowding"] = crowd
    genes = np.array(pop, dtype=float)
    for j, name in enumerate(gene_names):
        df[name] = genes[:, j]
    return df.sort_values(["rank", f"obj_{objective_names[0]}"],
                          kind="stable").reset_index(drop=True)


# --------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NSGA2:
    """NSGA-II with its settings: the GA's population, generations and operators (``[ga]``)
    and its own (``[nsga2]``: the reference point, the choice rule).

    Parameters
    ----------
    ga : GASettings; settings : NSGA2Settings
    **overrides — :class:`pipeline.config.GASettings` fields to replace
    """

    ga: GASettings = field(default_factory=GASettings)
    settings: NSGA2Settings = field(default_factory=NSGA2Settings)
    name = NAME

    def __init__(self, ga: GASettings | None = None, settings: NSGA2Settings | None = None,
                 **overrides):
        object.__setattr__(self, "ga", replace(ga or GASettings(), algorithm=NAME, **overrides))
        object.__setattr__(self, "settings", settings or NSGA2Settings())

    @classmethod
    def from_experiment(cls, exp) -> NSGA2:
        return cls(exp.ga, exp.nsga2)

    def with_budget(self, evaluations: int) -> NSGA2:
        """This NSGA-II with ``evaluations // population`` generations (a nominal budget)."""
        return NSGA2(self.ga, self.settings, generations=int(evaluations) // self.ga.population)

    def start(self, problem: Problem, seed: int, state: RunState | None = None) -> _NSGA2Run:
        return _NSGA2Run(self, problem, seed, state)


class _NSGA2Run:
    """One NSGA-II run (the runner of :mod:`pipeline.study.loop`)."""

    counts_first = False

    def __init__(self, algo: NSGA2, problem: Problem, seed: int, state: RunState | None):
        self.ga, self.settings, self.problem, self.seed = algo.ga, algo.settings, problem, seed
        self.n_obj = problem.n_obj
        self.py_rng, self.np_rng = seed_rngs(seed)
        self.tb = build_toolbox(self.ga, problem.bounds, self.py_rng, self.np_rng,
                                constrained_individual(self.n_obj))
        if state is not None:
            self.py_rng.setstate(state.py_state)
            self.np_rng.bit_generator.state = state.np_state

    def _refresh(self, res: RunState, gen: int, nevals: int) -> None:
        algo = res.algo_state
        hv = front_hypervolume(algo["front"], algo["ref_point"])
        algo["hypervolume"].append(hv)
        res.hof.clear()
        res.hof.insert(choose(algo["front"], algo["choose"]))
        record_generation(res.logbook, gen, nevals, res.population, res.hof, hypervolume=hv)

    def initial(self) -> RunState:
        ga, n_obj, problem = self.ga, self.n_obj, self.problem
        pop = self.tb.population(ga.population)
        genes, obj, div, viol = evaluate_individuals(problem.batch(self.seed, 0), pop)
        obj = obj.reshape(len(pop), -1)
        if obj.shape[1] != n_obj:
            raise ValueError(f"the fitness returned {obj.shape[1]} objectives, the experiment "
                             f"names {n_obj}")
        pop = tools.selNSGA2(pop, len(pop))  # ranks them and sets their crowding distance
        ref = self.settings.ref_point or initial_ref_point(obj, div)
        if len(ref) != n_obj:
            raise ValueError(f"nsga2.ref_point has {len(ref)} values for {n_obj} objectives")
        archive = tools.ParetoFront()
        archive.update(pop)
        algo = {"ref_point": tuple(float(x) for x in ref), "choose": self.settings.choose,
                "front": archive, "hypervolume": []}
        state = RunState(problem.controller, self.seed, problem.run_key, 0, pop,
                         tools.HallOfFame(1), new_logbook(), [0], [genes], [obj], [div], (), {},
                         0.0, False, algo, NAME, [viol])
        self._refresh(state, 0, len(pop))
        return state

    def step(self, state: RunState) -> None:
        gen = state.gen + 1
        gen_fitness, resample = self.problem.batch(self.seed, gen), self.problem.resamples
        parents = sel_tournament_dcd(state.population, len(state.population), self.py_rng)
        offspring = self.tb.vary(parents)
        # resampled draws: the parents are re-scored with every child on this generation's
        # draws, so that the survivors are chosen on one draw set
        scored = (state.population + offspring if resample
                  else [ind for ind in offspring if not ind.fitness.valid])
        genes, obj, div, viol = evaluate_individuals(gen_fitness, scored)
        state.population = tools.selNSGA2(state.population + offspring, len(state.population))
        if resample:  # the archive: the survivors' front, all on this generation's draws
            state.algo_state["front"] = tools.ParetoFront()
            state.algo_state["front"].update(state.population)
        else:
            state.algo_state["front"].update(offspring)
        state.append_generation(gen, genes, obj.reshape(len(scored), self.n_obj), div, viol)
        state.gen = gen
        self._refresh(state, gen, len(scored))

    def done(self, state: RunState) -> bool:
        return state.gen >= self.ga.generations

    def sync(self, state: RunState) -> None:
        state.py_state, state.np_state = self.py_rng.getstate(), self.np_rng.bit_generator.state

    def postfix(self, state: RunState) -> str:
        algo = state.algo_state
        return f"hv {algo['hypervolume'][-1]:.4g}, front {len(algo['front'])}"


def run(exp, controller: str, seed: int, fitness, *, run_key: str = "",
        checkpoint: str | Path | None = None, resume: bool = False,
        stop_after: int | None = None, progress=None) -> RunState:
    """Run (or resume) one NSGA-II run of ``exp`` for ``controller`` and ``seed``.

    Parameters
    ----------
    exp : Experiment — its ``ga`` settings (population, generations, operators),
        ``bounds_array(controller)``, ``fitness.objective_names`` and ``nsga2`` settings
    controller : str
    seed : int — seeds both generators (:func:`.operators.seed_rngs`)
    fitness : callable — genes (n, n_genes) -> (objectives, diverged[, violation]); see the
        module docstring; called once per generation with every changed individual
    run_key, checkpoint, resume, stop_after, progress : as in the contract of
        :mod:`pipeline.study.algorithms` (and :func:`.ga.run`)

    Returns
    -------
    RunState — ``hof[0]`` is the chosen individual; ``algo_state`` holds ``ref_point``,
    ``choose``, ``front`` (the archive) and ``hypervolume`` (one value per generation);
    ``finished`` is False only when ``stop_after`` stopped it early
    """
    return run_algorithm(NSGA2.from_experiment(exp),
                         Problem(exp, controller, fitness, run_key=run_key), seed,
                         callbacks=legacy_callbacks(checkpoint, resume, progress),
                         stop_after=stop_after)


__all__ = ["NAME", "NSGA2", "choose", "front_hypervolume", "pareto_table", "ranks_and_crowding",
           "run", "sel_tournament_dcd"]
