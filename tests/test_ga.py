"""The GA: bounded operators, local random state, determinism across workers and backends,
checkpoint/resume bit for bit, and pickling."""

from __future__ import annotations

import copy
import multiprocessing
import random
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from deap import creator

from pipeline.config import experiment_from_dict
from pipeline.parallel import BatchEvaluator, evaluate_chunk
from pipeline.study.algorithms import ALGORITHMS, get_algorithm
from pipeline.study.algorithms.ga import run as run_ga
from pipeline.study.algorithms.operators import (
    build_toolbox,
    cx_blend_bounded,
    cx_sbx_bounded,
    mut_gaussian_bounded,
    mut_polynomial_bounded,
    seed_rngs,
    sel_tournament,
)
from pipeline.study.objective import ExperimentFitness, aggregate, fitness_scenarios
from pipeline.study.state import (
    CheckpointWriter,
    clone_individual,
    constrained_individual,
    load_checkpoint,
    save_checkpoint,
)
from twmr_core import evaluate_batch, pack_scenarios
from twmr_core.metrics import METRIC_NAMES

TINY = {"ga": {"population": 6, "generations": 3},
        "scenarios": [{"trajectory": "line", "q0": [2.0, 1.0, 1.5707963267948966], "T": 0.5},
                      {"trajectory": "eight", "q0": [1.0, 2.0, 1.5707963267948966], "T": 0.5}]}


@pytest.fixture(scope="module")
def tiny():
    exp = experiment_from_dict(TINY, "tiny.toml")
    return exp, pack_scenarios(fitness_scenarios(exp), exp.nominal)


def _run(exp, packed, controller="afsmc", seed=3, n_jobs=1, backend="loky", scheduler=None,
         **kw):
    with BatchEvaluator(controller, packed, exp.nominal, exp.options, n_jobs=n_jobs,
                        backend=backend, scheduler=scheduler) as ev:
        return run_ga(exp, controller, seed, ExperimentFitness(exp, ev), **kw)


def _same(a, b):
    """Bit-for-bit equal GA results (everything but the wall time)."""
    ga, gb = a.evaluations(), b.evaluations()
    for x, y in zip(ga, gb, strict=True):
        np.testing.assert_array_equal(x, y)
    assert list(a.logbook) == list(b.logbook)
    assert [list(i) for i in a.population] == [list(i) for i in b.population]
    assert [i.fitness.values for i in a.population] == [i.fitness.values for i in b.population]
    assert list(a.hof[0]) == list(b.hof[0]) and a.best_fitness == b.best_fitness
    assert a.py_state == b.py_state


# -- operators -------------------------------------------------------------------------------


BOUNDS = np.array([[0.01, 10.0], [0.0, 100.0], [2.0, 2.0], [-1.0, 1.0], [0.0, 1e-3]])


@pytest.mark.parametrize("crossover, mutation", [("sbx", "polynomial"), ("blend", "gaussian")])
def test_no_gene_ever_leaves_its_bounds(crossover, mutation):
    exp = experiment_from_dict({"ga": {"crossover": crossover, "mutation": mutation,
                                       "cx_alpha": 0.8, "mut_sigma": 0.9, "mut_indpb": 1.0,
                                       "mut_eta": 0.5, "cx_eta": 0.5}})
    py_rng, np_rng = seed_rngs(0)
    tb = build_toolbox(exp.ga, BOUNDS, py_rng, np_rng)
    lo, hi = BOUNDS[:, 0], BOUNDS[:, 1]
    pop = tb.population(40)
    for ind in pop:
        ind.fitness.values = (py_rng.random(),)
    x0 = np.array(pop)
    assert (x0 >= lo).all() and (x0 <= hi).all()
    assert x0[:, 1].std() > 10  # spread over the range, not collapsed
    moved = False
    for _ in range(50):
        off = tb.vary(tb.select(pop, len(pop)))
        for ind in off:
            ind.fitness.values = (py_rng.random(),)
        x = np.array(off)
        assert (x >= lo).all() and (x <= hi).all()
        assert (x[:, 2] == 2.0).all()  # lo = hi fixes a gene
        moved |= not np.array_equal(x, x0)
        pop = off
    assert moved


def test_operators_change_genes_and_draw_only_from_the_given_generator():
    low, up = [0.0] * 4, [1.0] * 4
    state = random.getstate()
    rng = random.Random(1)
    a, b = [0.1, 0.2, 0.3, 0.4], [0.9, 0.8, 0.7, 0.6]
    c1, c2 = cx_sbx_bounded(list(a), list(b), 2.0, low, up, rng)
    assert c1 != a or c2 != b
    c1, c2 = cx_blend_bounded(list(a), list(b), 0.5, low, up, rng)
    assert c1 != a
    (m,) = mut_polynomial_bounded(list(a), 5.0, low, up, 1.0, rng)
    assert m != a
    (g,) = mut_gaussian_bounded(list(a), 0.1, low, up, 1.0, rng)
    assert g != a
    assert random.getstate() == state  # the global generator was not touched


def test_sbx_matches_deap_given_the_same_random_stream():
    from deap import tools

    low, up = [0.0, -5.0, 1.0], [10.0, 5.0, 3.0]
    a, b = [1.0, 4.0, 2.5], [7.0, -3.0, 1.2]
    random.seed(11)
    want = tools.cxSimulatedBinaryBounded(list(a), list(b), 3.0, low, up)
    got = cx_sbx_bounded(list(a), list(b), 3.0, low, up, random.Random(11))
    assert [list(x) for x in got] == [list(x) for x in want]
    random.seed(12)
    want = tools.mutPolynomialBounded(list(a), 7.0, low, up, 0.7)
    got = mut_polynomial_bounded(list(a), 7.0, low, up, 0.7, random.Random(12))
    assert list(got[0]) == list(want[0])


def test_tournament_picks_the_fittest_of_each_draw():
    pop = [creator.TwmrIndividual([float(i)]) for i in range(10)]
    for i, ind in enumerate(pop):
        ind.fitness.values = (float(i),)  # minimised: 0 is the best
    rng = random.Random(5)
    assert sel_tournament(pop, 5, tournsize=10 ** 3, rng=rng) == [pop[0]] * 5
    sel = sel_tournament(pop, 200, tournsize=2, rng=rng)
    mean_rank = np.mean([ind[0] for ind in sel])
    assert mean_rank < 4.5  # selection pressure: better than uniform (4.5)


def _deep_state(ind):
    return (type(ind), list(ind), type(ind.fitness), dict(ind.fitness.__dict__),
            {k: v for k, v in ind.__dict__.items() if k != "fitness"})


@pytest.mark.parametrize("cls", [creator.TwmrIndividual, constrained_individual(2)])
def test_clone_is_the_deepcopy_and_shares_nothing_that_changes(cls):
    ind = cls([0.5, 2.0, np.float64(3.25)])
    ind.fitness.values = (1.5,) * len(cls().fitness.weights)
    ind.diverged = True
    if hasattr(ind.fitness, "violation"):
        ind.fitness.violation, ind.fitness.crowding_dist = 0.25, 7.0  # as selNSGA2 leaves it
    clone = clone_individual(ind)
    assert _deep_state(clone) == _deep_state(copy.deepcopy(ind)) != _deep_state(cls([0.5]))
    clone[0] = 9.0
    del clone.fitness.values
    clone.diverged = False
    assert list(ind) == [0.5, 2.0, 3.25] and ind.fitness.valid and ind.diverged


def test_the_checkpoint_writer_ends_with_the_newest_state_and_raises_a_write_error(
        tmp_path, monkeypatch):
    import pipeline.study.state as state_mod

    written, write = [], state_mod._write_bytes

    def slow_write(data, path):  # a slow disk: puts pile up while one is being written
        import pickle
        import time

        time.sleep(0.02)
        written.append(pickle.loads(data)["gen"])
        write(data, path)

    monkeypatch.setattr(state_mod, "_write_bytes", slow_write)
    writer = CheckpointWriter(tmp_path / "c.pkl")
    for gen in range(6):
        writer.put({"gen": gen})
    writer.flush()
    assert written[-1] == 5 and written == sorted(set(written))  # in order, the newest last
    import pickle

    assert pickle.loads((tmp_path / "c.pkl").read_bytes()) == {"gen": 5}
    (tmp_path / "file").write_text("")
    bad = CheckpointWriter(tmp_path / "file" / "c.pkl")  # its folder is a file
    bad.put({"gen": 0})
    with pytest.raises(OSError):
        bad.flush()
    bad.flush()  # raised once


def test_checkpoint_writer_without_a_thread_writes_in_the_callers(tmp_path, monkeypatch):
    """A process out of threads still gets every checkpoint, and flush does not hang."""
    import pickle
    import threading

    def no_thread(self):
        raise RuntimeError("can't start new thread")

    monkeypatch.setattr(threading.Thread, "start", no_thread)
    writer = CheckpointWriter(tmp_path / "c.pkl")
    for gen in range(3):
        writer.put({"gen": gen})
        assert pickle.loads((tmp_path / "c.pkl").read_bytes()) == {"gen": gen}
    writer.close()


@pytest.mark.parametrize("backend", ["loky", "threading"])
def test_evaluator_splits_any_batch_size_over_its_workers(tiny, backend):
    exp, packed = tiny
    genes = seed_rngs(0)[1].uniform(*exp.bounds_array("afsmc").T, size=(5, 11))
    want = evaluate_batch("afsmc", genes, packed, exp.nominal, exp.options)
    with BatchEvaluator("afsmc", packed, exp.nominal, exp.options, n_jobs=8,
                        backend=backend) as ev:
        for n in (1, 2, 5):  # fewer rows than workers, and more
            np.testing.assert_array_equal(ev(genes[:n]), want[:n])


def test_loky_evaluator_leaves_joblib_usable_in_the_same_process(tiny):
    # the robustness study runs joblib.Parallel(loky) in a process that may have tuned before
    from joblib import Parallel, delayed

    exp, packed = tiny
    with BatchEvaluator("afsmc", packed, exp.nominal, exp.options, n_jobs=2,
                        backend="loky") as ev:
        ev(np.tile(exp.bounds_array("afsmc").mean(axis=1), (3, 1)))
        assert Parallel(n_jobs=2, backend="loky")(delayed(abs)(i) for i in (-1, -2)) == [1, 2]
    assert Parallel(n_jobs=2, backend="loky")(delayed(abs)(i) for i in (-3, -4)) == [3, 4]


# -- the algorithm registry ------------------------------------------------------------------


def test_registry_names_the_ga_and_refuses_unknown_algorithms_in_one_line():
    assert "ga" in ALGORITHMS
    with pytest.raises(ValueError) as err:
        get_algorithm("simplex")
    msg = str(err.value)
    assert "\n" not in msg and "'simplex'" in msg
    assert all(name in msg for name in ALGORITHMS)


def test_registry_entry_runs_the_ga_bit_for_bit(tiny):
    exp, packed = tiny
    with BatchEvaluator("afsmc", packed, exp.nominal, exp.options, n_jobs=1) as ev:
        via_registry = get_algorithm("ga")(exp, "afsmc", 3, ExperimentFitness(exp, ev))
    assert via_registry.algorithm == "ga" and via_registry.algo_state == {}
    _same(_run(exp, packed), via_registry)


# -- runs --------------------------------------------------------------------------------------


def test_run_is_deterministic_across_n_jobs_and_backends(tiny):
    exp, packed = tiny
    ref = _run(exp, packed, n_jobs=1)
    assert ref.finished and ref.gen == 3
    assert ref.n_evaluations > exp.ga.population
    _same(ref, _run(exp, packed, n_jobs=2, backend="loky"))
    _same(ref, _run(exp, packed, n_jobs=2, backend="threading"))
    other = _run(exp, packed, seed=4)
    assert other.evaluations()[1].tolist() != ref.evaluations()[1].tolist()


def test_runs_leak_no_random_state(tiny):
    exp, packed = tiny
    random.seed(123)
    np.random.seed(123)  # noqa: NPY002 - the legacy global state is what must not change
    g_state, n_state = random.getstate(), np.random.get_state()[1].copy()  # noqa: NPY002
    a = _run(exp, packed)
    assert random.getstate() == g_state
    np.testing.assert_array_equal(np.random.get_state()[1], n_state)  # noqa: NPY002
    random.seed(999)  # a different global state must not change a run
    b = _run(exp, packed)
    _same(a, b)


def test_best_is_the_minimum_of_all_evaluations_and_elite_survives(tiny):
    exp, packed = tiny
    res = _run(exp, packed, seed=5)
    gen, genes, fit, div = res.evaluations()
    assert res.best_fitness == fit.min()
    np.testing.assert_array_equal(res.best_genes, genes[np.argmin(fit)])
    best = res.logbook.select("best")
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:], strict=False))  # elitism: monotone
    assert res.logbook.select("min")[-1] == res.best_fitness  # the elite is in the population
    # the fitness really is the summed ITAE of the batch evaluator
    m = evaluate_batch("afsmc", genes[:3], packed, exp.nominal, exp.options)
    np.testing.assert_array_equal(fit[:3], aggregate(exp, m))
    lo, hi = exp.bounds_array("afsmc").T
    assert (genes >= lo).all() and (genes <= hi).all()


def test_diverged_individuals_get_the_penalty_and_the_run_continues(tiny):
    exp, packed = tiny
    res = _run(exp, packed, controller="smc", seed=2)
    _, _, fit, div = res.evaluations()
    assert div.any()  # random SMC gains often blow up on these scenarios
    assert (fit[div] >= exp.options.penalty).all()
    assert (fit[~div] < exp.options.penalty).all()
    assert res.finished


def test_divergence_is_counted_by_the_kernels_flag_not_by_a_fitness_threshold():
    # With a small weight a diverged run's fitness lies far below the penalty, so a threshold
    # on the fitness would count none of them; the flag counts each.
    d = {**TINY, "fitness": {"weights": [1e-9, 1e-9]}}
    exp = experiment_from_dict(d, "light.toml")
    packed = pack_scenarios(fitness_scenarios(exp), exp.nominal)
    res = _run(exp, packed, controller="smc", seed=2)
    gen, _, fit, div = res.evaluations()
    assert div[gen == 0].any() and (fit[div] < exp.options.penalty).all()
    assert res.logbook.select("n_penalized")[0] == int(div[gen == 0].sum())
    assert [ind.diverged for ind in res.population] == [
        bool(d) for d in ExperimentFitness(exp, lambda g: evaluate_batch(
            "smc", g, packed, exp.nominal, exp.options))(np.array(res.population))[1]]


def test_resume_after_stop_is_bit_for_bit(tiny, tmp_path):
    exp, packed = tiny
    full = _run(exp, packed, seed=7)
    ck = tmp_path / "run.pkl"
    part = _run(exp, packed, seed=7, checkpoint=ck, stop_after=1, run_key="k")
    assert not part.finished and part.gen == 1
    saved = load_checkpoint(ck)
    assert saved.gen == 1 and len(saved.logbook) == 2
    resumed = _run(exp, packed, seed=7, checkpoint=ck, resume=True, run_key="k")
    assert resumed.finished
    _same(full, resumed)
    _same(full, load_checkpoint(ck))
    # resuming a finished run returns it without evaluating anything
    again = run_ga(exp, "afsmc", 7, fitness=None, checkpoint=ck, resume=True, run_key="k")
    _same(full, again)
    with pytest.raises(ValueError, match="another run or config"):
        run_ga(exp, "afsmc", 7, fitness=None, checkpoint=ck, resume=True, run_key="other")


def test_checkpoint_is_atomic_and_rejects_garbage(tiny, tmp_path):
    exp, packed = tiny
    res = _run(exp, packed, stop_after=1)
    ck = tmp_path / "c.pkl"
    save_checkpoint(res, ck)
    assert [p.name for p in tmp_path.iterdir()] == ["c.pkl"]  # no temporary left behind
    _same(res, load_checkpoint(ck))
    bad = tmp_path / "bad.pkl"
    bad.write_bytes(b"not a pickle")
    with pytest.raises(ValueError, match="not a readable twmr checkpoint"):
        load_checkpoint(bad)


def test_evaluate_function_and_individuals_pickle(tiny, tmp_path):
    exp, packed = tiny
    genes = np.array([[1.5, 6, 1, 0.1, 0.3, 48.12, 1.598, 9.177, 96.315, 0.019, 1.137],
                      [0.5, 2, 3, 0.4, 0.1, 20.0, 0.5, 2.0, 60.0, 0.1, 0.5]])
    here = evaluate_batch("afsmc", genes, packed, exp.nominal, exp.options)
    itae = here[..., METRIC_NAMES.index("itae")]
    assert np.isfinite(itae).all() and (itae > 0).all()  # real runs, not two NaN arrays
    # the task and its arguments go through pickle into a fresh interpreter, as a worker
    # of the process backends receives them, and come back with the same metrics
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=spawn) as pool:
        there = pool.submit(evaluate_chunk, "afsmc", genes, packed, exp.nominal,
                            exp.options).result()
    np.testing.assert_array_equal(there, here)
    # a checkpoint unpickles in a fresh interpreter (creator classes made at import)
    res = _run(exp, packed, stop_after=0)
    ck = tmp_path / "c.pkl"
    save_checkpoint(res, ck)
    code = ("import sys; from pipeline.study.state import load_checkpoint; "
            "r = load_checkpoint(sys.argv[1]); print(type(r.population[0]).__name__, "
            "repr(r.best_fitness))")
    out = subprocess.run([sys.executable, "-c", code, str(ck)], capture_output=True,
                         text=True, check=True).stdout.split()
    assert out == ["TwmrIndividual", repr(res.best_fitness)]


def test_dask_backend_matches_loky(tiny):
    distributed = pytest.importorskip("dask.distributed")
    exp, packed = tiny
    ref = _run(exp, packed, n_jobs=2, backend="loky")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        res = _run(exp, packed, n_jobs=2, backend="dask", scheduler=cluster.scheduler_address)
    _same(ref, res)


def test_evaluator_rejects_bad_settings(tiny):
    exp, packed = tiny
    with pytest.raises(ValueError, match="--backend must be one of threading, loky, dask"):
        BatchEvaluator("afsmc", packed, exp.nominal, exp.options, backend="mpi")
    with pytest.raises(ValueError, match="needs --scheduler"):
        BatchEvaluator("afsmc", packed, exp.nominal, exp.options, backend="dask")
    with pytest.raises(ValueError, match="n-jobs"):
        BatchEvaluator("afsmc", packed, exp.nominal, exp.options, n_jobs=0)
