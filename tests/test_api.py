"""The library API (pipeline.api): minimize gives what twmr tune gives, a Checkpoint callback
resumes bit for bit, the registry refuses what an algorithm cannot do, and the example runs."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline import api
from pipeline.config import ConfigError, experiment_from_dict
from pipeline.errors import UserError
from pipeline.study.algorithms import ALGORITHMS
from pipeline.study.state import load_checkpoint
from pipeline.tune import tune_experiment
from twmr_core.params import DEFAULT_GAINS, GENE_NAMES

ROOT = Path(__file__).resolve().parent.parent
LINE = {"trajectory": "line", "q0": [2.0, 1.0, 1.5707963267948966], "T": 0.5}
EIGHT = {"trajectory": "eight", "q0": [1.0, 2.0, 1.5707963267948966], "T": 0.4}


def _cfg(algorithm="ga", constraints=None, **fitness):
    d = {"name": "api", "controllers": ["afsmc"], "seeds": [3], "scenarios": [LINE, EIGHT],
         "ga": {"population": 6, "generations": 2, "algorithm": algorithm}}
    if constraints or fitness:
        d["fitness"] = {"constraints": list(constraints or []), **fitness}
    return experiment_from_dict(d, "api.toml")


CONSTRAINED = ["final_e_pos <= 0.05"]


@pytest.mark.parametrize("algorithm, constraints", [
    ("ga", []), ("nsga2", CONSTRAINED), ("cmaes", []), ("jade", [])])
def test_minimize_gives_the_tune_runs_best(tmp_path, algorithm, constraints):
    exp = _cfg(algorithm, constraints)
    tuned = tune_experiment(exp, tmp_path, n_jobs=1, progress=False)
    row = tuned.tables["runs"].iloc[0]
    with api.Problem.from_experiment(exp, "afsmc") as problem:
        res = api.minimize(problem, seed=3)
    assert res.state.algorithm == algorithm and res.finished
    assert res.f == row["best_fitness"]
    assert res.x.tolist() == [row[g] for g in GENE_NAMES["afsmc"]]
    ev = tuned.tables["evaluations"]
    np.testing.assert_array_equal(res.X, ev[list(GENE_NAMES["afsmc"])].to_numpy())
    np.testing.assert_array_equal(res.F[:, 0], ev["fitness"].to_numpy())
    np.testing.assert_array_equal(res.CV, ev["violation"].to_numpy())
    if constraints:  # the constraint reaches the algorithm: some candidate violates it
        assert (res.CV > 0).any()


def test_an_algorithm_object_equal_to_the_experiments_runs_the_same(tmp_path):
    exp = _cfg()
    with api.Problem.from_experiment(exp, "afsmc") as problem:
        a = api.minimize(problem, api.GA(population=6, generations=2), seed=3)
        b = api.minimize(problem, "ga", seed=3)
        c = api.minimize(problem, api.GA(population=6, generations=2, mut_prob=0.9), seed=3)
    assert a.x.tolist() == b.x.tolist() and a.state.run_key == b.state.run_key
    assert c.state.run_key != a.state.run_key  # other settings: another checkpoint identity
    assert not np.array_equal(a.X, c.X)


@pytest.mark.parametrize("algorithm, constraints, generations", [
    ("ga", [], 3), ("nsga2", CONSTRAINED, 3), ("jade", [], 10)])  # JADE: 2 batches of 30
def test_checkpoint_callback_resumes_bit_for_bit(tmp_path, algorithm, constraints, generations):
    exp = _cfg(algorithm, constraints).with_overrides(
        ga={"population": 6, "generations": generations, "algorithm": algorithm})
    ck = tmp_path / "run.pkl"
    with api.Problem.from_experiment(exp, "afsmc") as problem:
        full = api.minimize(problem, seed=5)
        part = api.minimize(problem, seed=5, stop_after=0,
                            callbacks=[api.Checkpoint(ck)])
        assert ck.exists() and not part.finished
        history = api.History()
        resumed = api.minimize(problem, seed=5, callbacks=[api.Checkpoint(ck, resume=True),
                                                           history])
    assert resumed.finished and part.state.gen == 0
    for a, b in zip(full.state.evaluations(), resumed.state.evaluations(), strict=True):
        np.testing.assert_array_equal(a, b)
    assert list(full.state.logbook) == list(resumed.state.logbook)
    assert full.x.tolist() == resumed.x.tolist() and full.f == resumed.f
    assert [r["gen"] for r in history.records] == list(range(1, resumed.state.gen + 1))


def test_a_run_left_by_an_exception_has_its_last_generation_checkpointed(tmp_path,
                                                                        monkeypatch):
    import time

    import pipeline.study.state as state_mod

    write = state_mod._write_bytes
    monkeypatch.setattr(state_mod, "_write_bytes",  # a slow disk: the write is still under way
                        lambda data, path: (time.sleep(0.05), write(data, path)))

    class Stop(api.Callback):  # a batch cancelled after generation 1, say
        def on_generation(self, runner, state):
            if state.gen == 1:
                raise KeyboardInterrupt

    ck = tmp_path / "run.pkl"
    with api.Problem.from_experiment(_cfg(), "afsmc") as problem:
        with pytest.raises(KeyboardInterrupt):
            api.minimize(problem, seed=5, callbacks=[api.Checkpoint(ck), Stop()])
        assert load_checkpoint(ck).gen == 1
        assert [p.name for p in tmp_path.iterdir()] == ["run.pkl"]  # no temporary left
        full = api.minimize(problem, seed=5)
        resumed = api.minimize(problem, seed=5, callbacks=[api.Checkpoint(ck, resume=True)])
    assert full.x.tolist() == resumed.x.tolist() and full.f == resumed.f


def test_an_exit_error_does_not_hide_the_runs_own_and_every_exit_runs():
    exits = []

    class FailsAtExit(api.Callback):  # a checkpoint's last flush on a full disk, say
        def on_exit(self):
            exits.append("fails")
            raise OSError("No space left on device")

    class Counts(api.Callback):
        def on_exit(self):
            exits.append("counts")

    class Stop(api.Callback):
        def on_generation(self, runner, state):
            raise KeyboardInterrupt

    with api.Problem.from_experiment(_cfg(), "afsmc") as problem:
        with pytest.raises(KeyboardInterrupt) as err:
            api.minimize(problem, seed=5, callbacks=[FailsAtExit(), Counts(), Stop()])
        assert "OSError: No space left on device" in err.value.__notes__[0]
        assert exits == ["fails", "counts"]
        with pytest.raises(OSError, match="No space"):  # a run that ends well: the exit's error
            api.minimize(problem, seed=5, stop_after=0, callbacks=[FailsAtExit(), Counts()])
    assert exits == ["fails", "counts"] * 2


def test_a_checkpoint_of_another_run_is_refused(tmp_path):
    exp = _cfg()
    ck = tmp_path / "run.pkl"
    with api.Problem.from_experiment(exp, "afsmc") as problem:
        api.minimize(problem, seed=5, stop_after=0, callbacks=[api.Checkpoint(ck)])
        with pytest.raises(UserError, match="belongs to another run"):
            api.minimize(problem, seed=6, callbacks=[api.Checkpoint(ck, resume=True)])
        with pytest.raises(UserError, match="belongs to another run"):
            api.minimize(problem, api.GA(population=6, generations=2, elite=1), seed=5,
                         callbacks=[api.Checkpoint(ck, resume=True)])


def test_nothing_is_written_without_a_checkpoint(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with api.Problem.from_experiment(_cfg(), "afsmc") as problem:
        api.minimize(problem, seed=1)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("algorithm, patch, words", [
    ("cmaes", {"constraints": CONSTRAINED}, "fitness.constraints need ga.algorithm = "),
    ("jade", {"objectives": ["itae", "max_abs_tau"]}, "fitness.objectives lists 2 metrics"),
])
def test_capability_refusal_is_the_registrys_one_line(algorithm, patch, words):
    exp = experiment_from_dict({"fitness": patch, "ga": {"algorithm": "nsga2"}})
    problem = api.Problem.from_experiment(exp, "afsmc")
    with pytest.raises(UserError) as err:
        api.minimize(problem, algorithm)
    msg = str(err.value)
    assert words in msg and "\n" not in msg and repr(algorithm) in msg
    # the config asks the same registry entry: one line naming the key
    with pytest.raises(ConfigError) as cfg_err:
        experiment_from_dict({"fitness": patch, "ga": {"algorithm": algorithm}}, "x.toml")
    assert str(cfg_err.value) == f"x.toml: {msg}"


def test_the_registry_decides_not_the_name(monkeypatch):
    """Declaring constraints for CMA-ES lets the config and minimize accept them."""
    from dataclasses import replace

    d = {"fitness": {"constraints": list(CONSTRAINED)}, "ga": {"algorithm": "cmaes"},
         "scenarios": [LINE], "controllers": ["afsmc"]}
    with pytest.raises(ConfigError, match="fitness.constraints need"):
        experiment_from_dict(d)
    monkeypatch.setitem(ALGORITHMS, "cmaes", replace(ALGORITHMS["cmaes"], constraints=True))
    exp = experiment_from_dict(d)
    assert exp.fitness.constraints and exp.ga.algorithm == "cmaes"
    with api.Problem.from_experiment(exp, "afsmc") as problem:
        res = api.minimize(problem, budget=8, seed=1)
    assert res.n_evaluations == 8 and res.CV.shape == (8,)


def test_budget_in_evaluations():
    with api.Problem.from_experiment(_cfg(), "afsmc") as problem:
        jade = api.minimize(problem, api.JADE(evaluations=900), budget=10, seed=1)
        ga = api.minimize(problem, api.GA(population=6, generations=30), budget=18, seed=1)
    assert jade.n_evaluations == 10
    assert ga.state.gen == 3  # 18 // 6 generations after the first
    with pytest.raises(UserError, match="budget must be >= 1"):
        api.minimize(problem, budget=0)


def test_result_frames_have_every_evaluation():
    exp = _cfg("nsga2", objectives=["itae", "max_abs_tau"])
    with api.Problem.from_experiment(exp, "afsmc") as problem:
        res = api.minimize(problem, seed=2)
    frames = res.to_pandas()
    ev = frames["evaluations"]
    assert res.X.shape == (len(ev), 11) and res.F.shape == (len(ev), 2)
    assert list(ev.columns) == ["gen", *GENE_NAMES["afsmc"], "obj_itae", "obj_max_abs_tau",
                                "violation", "diverged"]
    assert frames["generations"]["gen"].tolist() == [0, 1, 2]
    chosen = frames["chosen"].iloc[0]
    assert chosen["fitness"] == res.f and chosen["algorithm"] == "nsga2"
    # the chosen candidate is one of the evaluations
    assert (np.abs(res.X - res.x).max(axis=1) == 0).any()


def test_the_example_gives_dataframes_in_one_call(monkeypatch):
    monkeypatch.chdir(ROOT)
    spec = importlib.util.spec_from_file_location("tune_in_memory",
                                                  ROOT / "examples" / "tune_in_memory.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    frames = mod.main()
    assert set(frames) == {"evaluations", "generations", "chosen"}
    assert all(isinstance(f, pd.DataFrame) for f in frames.values())
    assert frames["generations"]["gen"].tolist() == [0, 1, 2]
    assert len(frames["evaluations"]) == frames["generations"]["nevals"].sum()


def test_every_run_of_an_experiment_in_one_call(monkeypatch):
    monkeypatch.chdir(ROOT)
    spec = importlib.util.spec_from_file_location("tune_in_memory",
                                                  ROOT / "examples" / "tune_in_memory.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    frames = mod.every_run()
    chosen = frames["chosen"]
    assert chosen.run_id.tolist() == ["afsmc-s1", "afsmc-s2", "smc-s1", "smc-s2"]
    assert list(chosen.columns[:3]) == ["run_id", "controller", "seed"]
    # the first run is the single-run example's
    one = mod.main()["chosen"].iloc[0]
    assert chosen.iloc[0]["fitness"] == one["fitness"]


def test_resampled_draws_are_passed_not_swapped():
    exp = experiment_from_dict({"fitness": {"robust": "mean", "draws": 2,
                                            "resample": "generation"},
                                "scenarios": [LINE], "controllers": ["afsmc"]})
    problem = api.Problem.from_experiment(exp, "afsmc")
    evaluator = problem.fitness.evaluator
    before = evaluator.packed
    genes = np.asarray(DEFAULT_GAINS["afsmc"], dtype=float)[None, :]
    g0, g1 = problem.batch(1, 0), problem.batch(1, 1)
    assert problem.resamples and not g0.resamples
    assert g0(genes)[0][0] != g1(genes)[0][0]  # other plants, another fitness
    assert evaluator.packed is before  # the problem's evaluator is left as it was
    assert problem.batch(1, 0)(genes)[0][0] == g0(genes)[0][0]


class _RandomSearch:
    """A toy ask/tell core: uniform points, its generator's state as its whole state."""

    def __init__(self, n, seed, settings, state):
        self.n, self.rng = n, np.random.default_rng(seed)
        if state is not None:
            self.rng.bit_generator.state = state["rng"]
        self.state = {"rng": self.rng.bit_generator.state}

    def ask(self, k):
        return self.rng.uniform(0.0, 1.0, (min(int(k), 4), self.n))

    def tell(self, fitness):
        self.state = {"rng": self.rng.bit_generator.state}


def test_a_new_algorithm_is_one_class_and_one_entry(tmp_path, monkeypatch):
    """Registered with its capabilities, a new core gets resume, checkpoints and the result
    from the shared loop."""
    from pipeline.study.algorithms import AlgorithmSpec
    from pipeline.study.algorithms.driver import AskTell

    monkeypatch.setitem(ALGORITHMS, "random", AlgorithmSpec("random", "driver", "AskTell"))
    algo = AskTell("random", 12, core_class=_RandomSearch)
    ck = tmp_path / "random.pkl"
    with api.Problem.from_experiment(_cfg(), "afsmc") as problem:
        full = api.minimize(problem, algo, seed=2)
        api.minimize(problem, algo, seed=2, stop_after=0, callbacks=[api.Checkpoint(ck)])
        resumed = api.minimize(problem, algo, seed=2, callbacks=[api.Checkpoint(ck, True)])
        with pytest.raises(UserError, match="fitness.objectives lists 2 metrics"):
            api.minimize(api.Problem.from_experiment(
                _cfg("nsga2", objectives=["itae", "max_abs_tau"]), "afsmc"), algo)
    assert full.n_evaluations == 12 and full.state.gen == 2  # three batches of 4
    np.testing.assert_array_equal(full.X, resumed.X)
    assert full.f == resumed.f == full.F[:, 0].min()
