"""The state of one tuning run, whatever the algorithm: its result, and what its checkpoint holds.

The individuals of a population are DEAP ``creator`` classes, made once, here, at import
(guarded, since ``creator`` is global), so that a checkpoint or a worker process can unpickle
them wherever it is loaded. Each carries its genes, its fitness and a ``diverged`` flag.

A checkpoint is the pickled :meth:`RunState.to_state` dict, rewritten atomically after every
generation, so that an interrupted run resumes bit for bit. ``algo_state`` carries what an
algorithm needs beyond the common fields (a CMA-ES mean and covariance, say); the thesis GA
needs nothing there.
"""

from __future__ import annotations

import copy
import pickle
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from deap import base, creator, tools

from ..errors import UserError
from ..storage import atomic_path
from ..tables import LOG_FIELDS
from .constraints import ConstrainedFitness
from .selection import chosen_candidate

if not hasattr(creator, "TwmrFitnessMin"):
    creator.create("TwmrFitnessMin", base.Fitness, weights=(-1.0,))
if not hasattr(creator, "TwmrIndividual"):
    creator.create("TwmrIndividual", list, fitness=creator.TwmrFitnessMin)
Individual = creator.TwmrIndividual
MAX_OBJECTIVES = 6


def constrained_individual(n_obj: int):
    """The DEAP individual class of ``n_obj`` minimised objectives under Deb's rules
    (:class:`pipeline.study.constraints.ConstrainedFitness`); made once per process under a
    fixed name, so that checkpoints unpickle anywhere."""
    if not 1 <= n_obj <= MAX_OBJECTIVES:
        raise ValueError(f"1 to {MAX_OBJECTIVES} objectives are supported, got {n_obj}")
    fit, ind = f"TwmrConstrainedFitness{n_obj}", f"TwmrConstrainedIndividual{n_obj}"
    if not hasattr(creator, fit):
        creator.create(fit, ConstrainedFitness, weights=(-1.0,) * n_obj)
        creator.create(ind, list, fitness=getattr(creator, fit))
    return getattr(creator, ind)


for _n in range(1, MAX_OBJECTIVES + 1):  # at import, for unpickling in any process
    constrained_individual(_n)


def clone_individual(ind):
    """A copy of the individual ``ind`` equal to ``copy.deepcopy(ind)``: the same class (made
    without ``__init__``, as deepcopy makes it), the same genes, and each attribute deep-copied
    (the fitness by its own ``__deepcopy__``).

    The genes are numbers (immutable), so the new list holds the same objects; deepcopy would
    spend most of a GA generation's own Python time reconstructing the list gene by gene.
    """
    cls = type(ind)
    new = cls.__new__(cls)
    new.extend(ind)
    new.__dict__.update({k: copy.deepcopy(v) for k, v in ind.__dict__.items()})
    return new


def individual_class(n_obj: int, constrained: bool):
    """:data:`Individual` for the thesis's one unconstrained objective (its checkpoints and
    bits stay), else :func:`constrained_individual`."""
    return Individual if n_obj == 1 and not constrained else constrained_individual(n_obj)

CHECKPOINT_VERSION = 1

__all__ = ["CHECKPOINT_VERSION", "LOG_FIELDS", "CheckpointWriter", "Individual", "RunState",
           "clone_individual", "constrained_individual", "evaluate_individuals",
           "individual_class", "load_checkpoint", "new_logbook", "record_generation",
           "save_checkpoint"]


def new_logbook() -> tools.Logbook:
    """An empty logbook whose records have the columns of :data:`LOG_FIELDS`."""
    logbook = tools.Logbook()
    logbook.header = LOG_FIELDS
    return logbook


def evaluate_individuals(fitness, individuals) -> tuple:
    """Evaluate ``individuals`` as one batch and set each one's fitness, violation (on a
    constrained individual) and ``diverged`` flag.

    Parameters
    ----------
    fitness : callable — genes (n, n_genes) -> (objectives (n,) or (n, n_obj), diverged (n,)
        bool[, violation (n,) >= 0]); without a violation every individual is feasible
    individuals : list of individuals

    Returns
    -------
    genes (n, n_genes), objectives (n,) or (n, n_obj) as returned, diverged (n,), violation
    (n,) — the entries of one generation in ``RunState.eval_*``
    """
    genes = np.array(individuals, dtype=float).reshape(len(individuals), -1)
    if genes.shape[0] == 0:
        return genes, np.zeros(0), np.zeros(0, dtype=bool), np.zeros(0)
    out = fitness(genes)
    fit, div = np.asarray(out[0], dtype=float), np.asarray(out[1], dtype=bool)
    viol = np.asarray(out[2], dtype=float) if len(out) > 2 else np.zeros(len(fit))
    rows = fit.reshape(len(fit), -1)
    for ind, f, d, c in zip(individuals, rows, div, viol, strict=True):
        ind.fitness.values = tuple(float(x) for x in f)
        if isinstance(ind.fitness, ConstrainedFitness):
            ind.fitness.violation = float(c)
        ind.diverged = bool(d)
    return genes, fit, div, viol


def record_generation(logbook, gen: int, nevals: int, population, hof, **extra) -> None:
    """Append generation ``gen``'s record (:data:`LOG_FIELDS`) to ``logbook``: the statistics
    of the first objective over ``population``, the best-ever (chosen) one, n_penalized, the
    number of its individuals whose ``diverged`` flag is set, and ``extra`` fields (NSGA-II's
    hypervolume)."""
    f = np.array([ind.fitness.values[0] for ind in population])
    n_div = sum(bool(ind.diverged) for ind in population)
    logbook.record(gen=gen, nevals=nevals, min=float(f.min()), median=float(np.median(f)),
                   mean=float(f.mean()), std=float(f.std()), max=float(f.max()),
                   best=float(hof[0].fitness.values[0]), n_penalized=int(n_div), **extra)


@dataclass
class RunState:
    """The state of one run (also what a checkpoint holds).

    Attributes
    ----------
    controller : str; seed : int; run_key : str — the config hash the run was made with
    gen : int — last completed generation (0 = the initial population)
    population : list of individuals (genes, with fitness and a ``diverged`` flag)
    hof : deap.tools.HallOfFame — best-ever individuals, best first
    logbook : deap.tools.Logbook — one record per generation (LOG_FIELDS)
    eval_gen, eval_genes, eval_fitness, eval_diverged : lists, one entry per generation —
        every evaluated individual: generation (int), genes (n, n_genes), fitness (n,),
        diverged (n,)
    py_state, np_state : the generators' states after generation ``gen``
    wall_s : float — wall time of the run so far [s] (summed over resumed sessions)
    finished : bool — all generations done
    algo_state : dict — algorithm-specific state for the checkpoint (default empty)
    eval_violation : list of (n,) arrays, one per generation — the total constraint violation
        of every evaluated individual (0: feasible; empty in a checkpoint made before it)
    algorithm : str — the name in :data:`pipeline.study.algorithms.ALGORITHMS` that made it
    chosen : int — the index (in :meth:`evaluations` order) of the run's chosen gains when the
        final pick (:mod:`pipeline.study.final_pick`) picked them; -1: the hall of fame's
        best. ``chosen_genes``, ``chosen_fitness``, ``chosen_violation`` and
        ``chosen_diverged`` describe the chosen candidate (:mod:`pipeline.study.selection`);
        ``best_*`` are aliases of the first three.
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
    algo_state: dict = field(default_factory=dict)
    algorithm: str = "ga"
    eval_violation: list = field(default_factory=list)
    chosen: int = -1

    @property
    def chosen_genes(self) -> np.ndarray:
        """The genes of the run's chosen candidate (:func:`pipeline.study.selection.
        chosen_candidate`: the final pick's, else the hall of fame's first)."""
        return chosen_candidate(self).genes

    @property
    def chosen_fitness(self) -> float:
        """The tuning fitness of the chosen candidate."""
        return chosen_candidate(self).fitness

    @property
    def chosen_violation(self) -> float:
        """The constraint violation of the chosen candidate (0: feasible)."""
        return chosen_candidate(self).violation

    @property
    def chosen_diverged(self) -> bool:
        """Whether some fitness scenario of the chosen candidate diverged."""
        return chosen_candidate(self).diverged

    # the names the algorithms' progress and older callers use
    best_genes, best_fitness, best_diverged = chosen_genes, chosen_fitness, chosen_diverged

    @property
    def n_evaluations(self) -> int:
        return int(sum(len(f) for f in self.eval_fitness))

    def evaluations(self) -> tuple:
        """All evaluations: gen (N,), genes (N, n_genes), fitness (N,) (the first objective of
        a multi-objective run), diverged (N,)."""
        gen = np.concatenate([np.full(len(f), g) for g, f in zip(self.eval_gen,
                                                                  self.eval_fitness,
                                                                  strict=True)])
        fit = np.concatenate(self.eval_fitness)
        return (gen, np.concatenate(self.eval_genes), fit if fit.ndim == 1 else fit[:, 0],
                np.concatenate(self.eval_diverged))

    def violations(self) -> np.ndarray:
        """The violation of every evaluation (N,), in the order of :meth:`evaluations`; 0
        where the run recorded none."""
        if len(self.eval_violation) != len(self.eval_fitness):
            return np.zeros(self.n_evaluations)
        return np.concatenate(self.eval_violation)

    def append_generation(self, gen: int, genes, fit, div, viol) -> None:
        """Record one generation's evaluations (the outputs of :func:`evaluate_individuals`)."""
        self.eval_gen.append(gen)
        self.eval_genes.append(genes)
        self.eval_fitness.append(fit)
        self.eval_diverged.append(div)
        self.eval_violation.append(viol)

    def to_state(self) -> dict:
        d = dict(self.__dict__)
        d["version"] = CHECKPOINT_VERSION
        return d

    @classmethod
    def from_state(cls, d: dict) -> RunState:
        d = dict(d)
        if d.pop("version", None) != CHECKPOINT_VERSION:
            raise UserError("checkpoint was written by another version of twmr")
        return cls(**d)


def save_checkpoint(state: RunState, path: str | Path) -> None:
    """Pickle the run's state to ``path`` atomically (temporary file, fsync, rename)."""
    write_checkpoint(state.to_state(), path)


def write_checkpoint(saved: dict, path: str | Path) -> None:
    """Write ``saved`` (a :meth:`RunState.to_state`, perhaps made in another process) as the
    checkpoint ``path``, atomically."""
    _write_bytes(pickle.dumps(saved, protocol=pickle.HIGHEST_PROTOCOL), path)


def _write_bytes(data: bytes, path: str | Path) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)


class CheckpointWriter:
    """Writes the newest checkpoint handed to it to ``path`` (atomically, as
    :func:`write_checkpoint`) in a thread of its own, so that the run goes on while the file is
    written, fsynced and renamed (several milliseconds a generation on a VM's disk, more when
    the runs side by side write at once).

    :meth:`put` pickles a generation's state at once (the run changes it next) and hands the
    bytes to the thread; a checkpoint still waiting when a newer one comes is dropped. The file
    is always one whole checkpoint of some generation, and a run resumed from any of them
    continues bit for bit. :meth:`flush` waits until the newest one is on disk and raises the
    error a write met, if any (also at the next :meth:`put`); :meth:`close` flushes and ends
    the thread. The thread is started at the first put and kept between generations (starting
    one per generation cost more than the write under load); it ends by itself after
    :data:`IDLE_S` without a put, and is a daemon: a writer that is never closed cannot hold
    the interpreter at exit (a write cut off there leaves the previous checkpoint whole).
    """

    IDLE_S = 2.0

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._cond = threading.Condition()
        self._pending: bytes | None = None
        self._busy = self._running = self._closing = False
        self._error: BaseException | None = None

    def put(self, saved: dict) -> None:
        """Write ``saved`` (a :meth:`RunState.to_state`) soon, unless a newer one comes first."""
        data = pickle.dumps(saved, protocol=pickle.HIGHEST_PROTOCOL)
        with self._cond:
            self._raise()
            self._pending, self._closing = data, False
            if self._running:
                self._cond.notify_all()
                return
            thread = threading.Thread(target=self._drain, daemon=True,
                                      name=f"twmr checkpoint {self.path.name}")
            try:
                thread.start()  # it waits for this lock before it reads any state
            except RuntimeError:  # no thread to be had: the checkpoint is written here
                self._pending = None
            else:
                self._running = True
                return
        _write_bytes(data, self.path)

    def flush(self) -> None:
        """Wait until the last checkpoint put is written; raise a write's error."""
        with self._cond:
            while self._pending is not None or self._busy:
                self._cond.wait()
            self._raise()

    def close(self) -> None:
        """:meth:`flush`, then end the thread."""
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        self.flush()

    def _raise(self) -> None:
        if self._error is not None:
            exc, self._error = self._error, None
            raise exc

    def _drain(self) -> None:
        while True:
            with self._cond:
                if self._pending is None and not self._closing:
                    self._cond.wait(self.IDLE_S)
                if self._pending is None:
                    self._running = False
                    return
                data, self._pending, self._busy = self._pending, None, True
            try:
                _write_bytes(data, self.path)
            except BaseException as exc:  # handed to the run's thread (a full disk, say)
                with self._cond:
                    self._error = self._error or exc
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()


def load_checkpoint(path: str | Path) -> RunState:
    """The :class:`RunState` pickled at ``path``.

    Raises
    ------
    UserError — if the file is not a checkpoint of this version of twmr
    """
    try:
        with open(path, "rb") as fh:
            return RunState.from_state(pickle.load(fh))
    except (pickle.UnpicklingError, EOFError, AttributeError, TypeError, KeyError) as exc:
        raise UserError(f"{path}: not a readable twmr checkpoint ({exc})") from None
