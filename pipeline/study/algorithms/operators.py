"""The GA's variation and selection operators and the one factory of its toolbox.

The operators are small pure functions that draw from a *local* ``random.Random`` (DEAP's own
operators use the global ``random`` module; these are ports of them that take the generator as
an argument), so no random state leaks between runs in one process. No gene ever leaves its
bounds: the initial population is uniform inside them (drawn from a local
``numpy.random.Generator``), SBX and polynomial mutation are bounded by construction, and blend
crossover and Gaussian mutation are clipped.
"""

from __future__ import annotations

import random
from functools import partial
from operator import attrgetter

import numpy as np
from deap import base

from ...config import GASettings
from ..state import Individual, clone_individual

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


def init_population(n: int, low, up, rng: np.random.Generator, individual=Individual) -> list:
    """``n`` individuals of class ``individual`` uniform in [low, up] (one ``rng.uniform``
    call, row-major)."""
    x = rng.uniform(np.asarray(low, float), np.asarray(up, float), size=(n, len(low)))
    return [individual(row) for row in x.tolist()]


def seed_rngs(seed: int) -> tuple:
    """A local ``random.Random`` (operators) and ``numpy.random.Generator`` (initial
    population), both derived from one seed through a ``SeedSequence``."""
    np_seq, py_seq = np.random.SeedSequence(seed).spawn(2)
    py_rng = random.Random(int(py_seq.generate_state(1, np.uint64)[0]))
    return py_rng, np.random.default_rng(np_seq)


def build_toolbox(ga: GASettings, bounds, py_rng: random.Random,
                  np_rng: np.random.Generator, individual=Individual) -> base.Toolbox:
    """The GA's toolbox: ``population(n)``, ``mate``, ``mutate``, ``select``, ``clone`` and
    ``vary(population)``, every random choice drawn from ``py_rng`` / ``np_rng``.

    Parameters
    ----------
    ga : GASettings
    bounds : ndarray, shape (n_genes, 2) — lo, hi of each gene
    py_rng : random.Random — drives selection, crossover and mutation
    np_rng : numpy.random.Generator — draws the initial population
    individual : the DEAP individual class of the population (:func:`pipeline.study.state.
        individual_class`)
    """
    bounds = np.asarray(bounds, dtype=float)
    low, up = bounds[:, 0].tolist(), bounds[:, 1].tolist()
    tb = base.Toolbox()
    tb.register("population", init_population, low=low, up=up, rng=np_rng,
                individual=individual)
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
    tb.register("clone", clone_individual)  # what DEAP's deepcopy gives, without its cost
    tb.register("vary", partial(var_and, toolbox=tb, cx_prob=ga.cx_prob, mut_prob=ga.mut_prob,
                                rng=py_rng))
    return tb
