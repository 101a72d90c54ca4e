"""`twmr tune` end to end on a tiny experiment: the Parquet tables and their metadata, resume,
the Dask backend, and bad input (one message, exit 2, nothing written)."""

from __future__ import annotations

import pickle
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline import cli
from pipeline.config import experiment_from_dict, load_experiment
from pipeline.storage import describe, read_meta
from pipeline.study.algorithms import ALGORITHMS, AlgorithmSpec
from pipeline.study.shared import Shared
from pipeline.tables import (
    ALL_GENES,
    COLUMNS,
    EVALUATIONS_COLUMNS,
    GENERATIONS_COLUMNS,
    METRICS_COLUMNS,
    RUNS_COLUMNS,
    TABLES,
    TRAJECTORY_COLUMNS,
)
from pipeline.tableset import table_meta
from pipeline.tune import run_key, tune_experiment
from twmr_core import PUBLIC_COLUMNS
from twmr_core.params import GENE_NAMES

TINY = """
name = "tiny"
controllers = ["afsmc", "smc"]
seeds = [1, 2]
[[scenarios]]
trajectory = "line"
q0 = [2.0, 1.0, 1.5707963267948966]
T = 0.5
[[scenarios]]
trajectory = "eight"
q0 = [1.0, 2.0, 1.5707963267948966]
T = 0.4
[ga]
population = 6
generations = 3
"""


@pytest.fixture
def tiny_toml(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def _tune(config, out, *extra):
    return cli.main(["tune", "--config", str(config), "--out", str(out), "--no-progress",
                     *extra])


def _read(out):
    return {t: pd.read_parquet(Path(out) / "tiny" / f"{t}.parquet") for t in TABLES}


def _stable(tables):
    """The tables without the wall-clock column."""
    out = dict(tables)
    out["runs"] = tables["runs"].drop(columns=["wall_s"])
    return out


def _assert_tables_equal(a, b):
    for t in TABLES:
        pd.testing.assert_frame_equal(_stable(a)[t], _stable(b)[t], check_exact=True)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("tune")
    cfg = d / "tiny.toml"
    cfg.write_text(TINY)
    out = d / "results"
    assert _tune(cfg, out, "--n-jobs", "1") == 0
    return cfg, out, _read(out)


def test_tables_have_the_listed_schemas(tiny_run):
    cfg, out, t = tiny_run
    assert tuple(t["runs"].columns) == RUNS_COLUMNS
    assert tuple(t["generations"].columns) == GENERATIONS_COLUMNS
    assert tuple(t["evaluations"].columns) == EVALUATIONS_COLUMNS
    assert tuple(t["metrics"].columns) == METRICS_COLUMNS
    assert tuple(t["trajectories"].columns) == TRAJECTORY_COLUMNS
    # the columns a user reads, by name
    for col in ("run_id", "experiment", "controller", "seed", "config_hash", "best_fitness",
                "lambda1", "kd2", "n_evaluations", "wall_s", "finished", "crossover",
                "cx_prob", "mutation", "mut_prob", "elite"):
        assert col in t["runs"].columns
    assert set(t["trajectories"].columns) >= set(PUBLIC_COLUMNS)
    runs = t["runs"]
    assert (runs["algorithm"] == "ga").all()
    assert runs["seed"].dtype == np.int64 and runs["finished"].dtype == bool
    assert t["evaluations"]["diverged"].dtype == bool
    assert t["evaluations"]["gen"].dtype == np.int64


def test_tables_are_self_describing_with_exact_dtypes(tiny_run):
    cfg, out, t = tiny_run
    for name, df in t.items():
        cols = describe(Path(out) / "tiny" / f"{name}.parquet").set_index("column")
        assert (cols["description"] != "").all(), name
        for c in df.columns:
            dtype = COLUMNS[c].dtype
            if dtype != "str":
                assert str(df[c].dtype) == dtype, (name, c)
    met, gens, traj = t["metrics"], t["generations"], t["trajectories"]
    assert met["diverged"].dtype == bool and met["n_samples"].dtype == np.int64
    assert set(met["scenario_label"]) == {"line [2, 1, π/2]", "eight [1, 2, π/2]"}
    # every generation row names its run's controller
    runs = t["runs"].set_index("run_id")["controller"]
    assert (gens["controller"] == gens["run_id"].map(runs)).all()
    # unsaturated plant: the applied torque is the commanded one
    np.testing.assert_array_equal(traj["tau_r"], traj["tau_r_cmd"])
    np.testing.assert_array_equal(traj["tau_l"], traj["tau_l_cmd"])


def test_tables_are_consistent(tiny_run):
    cfg, out, t = tiny_run
    exp = load_experiment(cfg)
    runs, gens, ev, met, traj = (t[k] for k in TABLES)
    assert sorted(runs["run_id"]) == ["afsmc-s1", "afsmc-s2", "smc-s1", "smc-s2"]
    assert runs["finished"].all() and (runs["generations_done"] == 3).all()
    assert (runs["wall_s"] > 0).all()
    assert (runs["config_hash"] == exp.config_hash()).all()
    assert len(gens) == 4 * 4  # generations 0..3 per run
    assert len(met) == 4 * 2
    n_rows = {s.name: s.n + 1 for s in exp.scenarios}
    for rid, r in runs.set_index("run_id").iterrows():
        e = ev[ev["run_id"] == rid]
        assert len(e) == r["n_evaluations"]
        assert r["best_fitness"] == e["fitness"].min()
        names = GENE_NAMES[r["controller"]]
        best = e.loc[e["fitness"].idxmin(), list(names)].to_numpy(float)
        np.testing.assert_array_equal(best, r[list(names)].to_numpy(float))
        assert r[[g for g in ALL_GENES if g not in names]].isna().all()
        lo, hi = exp.bounds_array(r["controller"]).T
        x = e[list(names)].to_numpy(float)
        assert (x >= lo).all() and (x <= hi).all()
        assert gens[gens["run_id"] == rid]["nevals"].sum() == r["n_evaluations"]
        # the metrics table (logged simulate runs) reproduces the GA's fitness (batch kernel).
        # The GA's batch kernel is twmr_core.kernels.fast: it agrees with the logged reference
        # run to rounding, which a chaotic closed loop amplifies (smc-s1 here: ~2e-7; see test_fast)
        m = met[met["run_id"] == rid]
        if not m["diverged"].any():
            assert m["itae"].sum() == pytest.approx(r["best_fitness"], rel=1e-6)
            for sc, k in n_rows.items():
                assert (traj[(traj["run_id"] == rid) & (traj["scenario"] == sc)].shape[0]
                        == k)


def test_metadata_holds_config_and_provenance(tiny_run):
    cfg, out, t = tiny_run
    exp = load_experiment(cfg)
    for name in TABLES:
        meta = read_meta(Path(out) / "tiny" / f"{name}.parquet")
        assert meta["table"] == name
        # the stored config rebuilds the same experiment (non-finite floats are stored as text)
        again = experiment_from_dict(meta["config"], "meta")
        assert again == exp and again.config_hash() == exp.config_hash()
        assert meta["config_hash"] == exp.config_hash()
        assert meta["operators"] == exp.ga.as_dict()
        assert "git_commit" in meta and "numpy" in meta["versions"]
        assert "deap" in meta["versions"]
    # what the batch knows only once its runs are in: the manifest's, each commit's latest
    assert set(table_meta(Path(out) / "tiny")["reference_fitness"]) == {"afsmc", "smc"}


def test_summary_is_printed(tiny_run, tiny_toml, tmp_path, capsys):
    assert _tune(tiny_toml, tmp_path / "r", "--n-jobs", "1", "--controllers", "afsmc",
                 "--seeds", "2") == 0
    text = capsys.readouterr().out
    assert "median_best" in text and "thesis_gains" in text and "afsmc (seed 2):" in text
    runs = pd.read_parquet(tmp_path / "r" / "tiny" / "runs.parquet")
    assert runs["run_id"].tolist() == ["afsmc-s2"]
    # the same run as in the full batch: runs do not depend on the other seeds/controllers
    _, _, full = tiny_run
    want = full["runs"].set_index("run_id").loc["afsmc-s2", "best_fitness"]
    assert runs["best_fitness"].iloc[0] == want


def test_n_jobs_2_gives_the_same_tables(tiny_run, tmp_path):
    cfg, out, ref = tiny_run
    assert _tune(cfg, tmp_path, "--n-jobs", "2") == 0
    _assert_tables_equal(ref, _read(tmp_path))


def test_a_batch_draws_its_scenarios_and_scores_the_thesis_gains_once(tiny_run, tmp_path,
                                                                     monkeypatch):
    import pipeline.tune as tune_mod

    calls = Counter()

    def counting(name, real):
        def counted(*args, **kw):
            calls[name] += 1
            return real(*args, **kw)
        return counted

    for name in ("fitness_scenarios", "nominal_scenarios", "validation_scenarios",
                 "reference_fitness"):
        monkeypatch.setattr(tune_mod, name, counting(name, getattr(tune_mod, name)))
    cfg, out, ref = tiny_run
    tune_experiment(load_experiment(cfg), tmp_path, n_jobs=2, progress=False)  # 4 runs
    assert calls == {"fitness_scenarios": 1, "nominal_scenarios": 1, "validation_scenarios": 1,
                     "reference_fitness": 2}  # once per controller
    _assert_tables_equal(ref, _read(tmp_path))


def test_shared_values_are_made_once_and_not_pickled():
    shared, made = Shared(), []

    def make():
        made.append(1)
        return [1.0]

    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda _: shared.get("k", make), range(8)))
    assert made == [1] and all(g is got[0] for g in got)
    with pytest.raises(ZeroDivisionError):
        shared.get("bad", lambda: 1 / 0)
    assert shared.get("bad", lambda: 2) == 2  # a failed make stored nothing
    assert len(pickle.loads(pickle.dumps(shared))) == 0 < len(shared)


def test_the_library_call_gives_the_cli_tables(tiny_run, tmp_path):
    cfg, out, ref = tiny_run
    result = tune_experiment(load_experiment(cfg), tmp_path, n_jobs=1, progress=False)
    assert sorted(result.runs) == sorted(ref["runs"]["run_id"])
    _assert_tables_equal(ref, _read(tmp_path))
    _assert_tables_equal(ref, result.tables)


def test_tune_dispatches_through_the_algorithm_registry(tiny_run, tmp_path, monkeypatch):
    cfg, out, ref = tiny_run
    calls = []

    class Spy(AlgorithmSpec):
        def from_experiment(self, exp):
            calls.append(exp.ga.algorithm)
            return ALGORITHMS["ga"].from_experiment(exp)

    monkeypatch.setitem(ALGORITHMS, "spy", Spy("spy", "ga", "GA", constraints=True))
    assert _tune(cfg, tmp_path, "--n-jobs", "1", "--algorithm", "ga") == 0
    _assert_tables_equal(ref, _read(tmp_path))  # --algorithm ga: today's tables, same hash
    exp = load_experiment(cfg)
    spied = exp.with_overrides(ga={**exp.to_dict()["ga"], "algorithm": "spy"})
    spied_tables = tune_experiment(spied, tmp_path / "spy", n_jobs=1, progress=False).tables
    assert calls == ["spy"]  # the registry's entry built the algorithm, once for the batch
    # ... and the GA it built ran every run: the same evaluations as the GA's own
    pd.testing.assert_frame_equal(spied_tables["evaluations"], ref["evaluations"])


def test_unknown_algorithm_is_one_line_naming_the_allowed_ones(tiny_toml, tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        _tune(tiny_toml, tmp_path / "out", "--algorithm", "simplex")
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "simplex" in err and all(a in err for a in ALGORITHMS) and "\n" not in err
    assert not (tmp_path / "out").exists()


def test_resume_after_interruption_gives_the_uninterrupted_tables(tiny_run, tmp_path):
    cfg, out, ref = tiny_run
    assert _tune(cfg, tmp_path, "--n-jobs", "1", "--stop-after", "1") == 0
    part = _read(tmp_path)
    assert not part["runs"]["finished"].any()
    assert (part["runs"]["generations_done"] == 1).all()
    assert len(part["generations"]) == 4 * 2
    assert _tune(cfg, tmp_path, "--n-jobs", "1", "--resume") == 0
    _assert_tables_equal(ref, _read(tmp_path))


def test_resume_refuses_a_changed_config(tiny_run, tmp_path, capsys):
    cfg, out, ref = tiny_run
    assert _tune(cfg, tmp_path, "--n-jobs", "1", "--stop-after", "1", "--seeds", "1") == 0
    changed = tmp_path / "tiny.toml"
    changed.write_text(TINY.replace("population = 6", "population = 8"))
    with pytest.raises(SystemExit) as info:
        _tune(changed, tmp_path, "--n-jobs", "1", "--resume", "--seeds", "1")
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "another run or config" in err or "another configuration" in err


def test_a_different_config_does_not_silently_replace_results(tiny_run, tmp_path, capsys):
    """--seeds 1 into a folder of a two-seed batch is refused, unless --force."""
    cfg, out, ref = tiny_run
    assert _tune(cfg, tmp_path, "--n-jobs", "1") == 0
    with pytest.raises(SystemExit) as info:
        _tune(cfg, tmp_path, "--n-jobs", "1", "--seeds", "1")
    assert info.value.code == 2
    err = capsys.readouterr().err
    # the seeds alone: a config read back from the tables is compared in its stored form
    assert "another configuration" in err
    assert "which differs in: seeds ([1, 2] -> [1])) would" in err
    _assert_tables_equal(ref, _read(tmp_path))          # untouched
    assert _tune(cfg, tmp_path, "--n-jobs", "1", "--seeds", "1", "--force") == 0
    assert set(_read(tmp_path)["runs"]["seed"]) == {1}


def test_run_key_ignores_seed_list_only():
    exp = experiment_from_dict({"seeds": [1, 2]})
    assert run_key(exp) == run_key(exp.with_overrides(seeds=[5]))
    assert run_key(exp) != run_key(exp.with_overrides(ga={**exp.to_dict()["ga"],
                                                          "elite": 1}))


def test_dask_backend_gives_the_loky_tables(tiny_run, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    cfg, out, ref = tiny_run
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        assert _tune(cfg, tmp_path, "--backend", "dask", "--scheduler",
                     cluster.scheduler_address) == 0
    _assert_tables_equal(ref, _read(tmp_path))


def test_runs_side_by_side_on_processes_give_the_same_tables(tiny_run, tmp_path):
    cfg, out, ref = tiny_run
    assert _tune(cfg, tmp_path, "--n-jobs", "2", "--backend", "loky") == 0
    _assert_tables_equal(ref, _read(tmp_path))


def test_runs_side_by_side_resume_from_their_checkpoints(tiny_run, tmp_path):
    cfg, out, ref = tiny_run
    assert _tune(cfg, tmp_path, "--n-jobs", "2", "--stop-after", "1") == 0
    assert not _read(tmp_path)["runs"]["finished"].any()
    assert len(list((tmp_path / "tiny" / "checkpoints").glob("*.pkl"))) == 4
    assert _tune(cfg, tmp_path, "--n-jobs", "2", "--resume") == 0
    _assert_tables_equal(ref, _read(tmp_path))


def test_dask_runs_ship_their_checkpoints_to_the_committing_process(tiny_run, tmp_path):
    """On a cluster each run is one task; its checkpoint is written here, not by the worker,
    and a later --resume (on the cluster or on threads) continues from it."""
    distributed = pytest.importorskip("dask.distributed")
    cfg, out, ref = tiny_run
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        dask = ("--n-jobs", "2", "--backend", "dask", "--scheduler", cluster.scheduler_address)
        assert _tune(cfg, tmp_path, *dask, "--stop-after", "1") == 0
        ckpts = sorted(p.name for p in (tmp_path / "tiny" / "checkpoints").glob("*.pkl"))
        assert ckpts == sorted(f"{r}.pkl" for r in ref["runs"]["run_id"])
        assert _tune(cfg, tmp_path, *dask, "--resume", "--seeds", "1", "2") == 0
    _assert_tables_equal(ref, _read(tmp_path))
    assert _tune(cfg, tmp_path, "--n-jobs", "2", "--resume") == 0  # finished: nothing to run
    _assert_tables_equal(ref, _read(tmp_path))


def test_an_error_in_one_of_the_runs_side_by_side_is_one_line(tiny_run, tmp_path, capsys):
    cfg, out, ref = tiny_run
    assert _tune(cfg, tmp_path, "--n-jobs", "2", "--stop-after", "1") == 0
    changed = tmp_path / "changed.toml"
    changed.write_text(cfg.read_text().replace("population = 6", "population = 8"))
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        _tune(changed, tmp_path, "--n-jobs", "2", "--resume", "--force")
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "the checkpoint belongs to another run or config" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("edit, args, message", [
    ("population = 6", (), "ga.population must be an integer >= 2, got 1"),
    ("", ("--n-jobs", "0"), "--n-jobs must be an integer >= 1"),
    ("", ("--backend", "dask"), "--backend dask needs --scheduler"),
    ("", ("--scheduler", "tcp://x:1"), "--scheduler is only used with --backend dask"),
    ("", ("--seeds", "-3"), "seeds[0] must be an integer >= 0"),
    ("", ("--controllers", "pid"), "controllers[0] must be one of"),
    ("[ga]", (), "unknown key ga.bogus"),
])
def test_bad_input_one_message_exit_2_nothing_written(tmp_path, capsys, edit, args, message):
    text = TINY
    if edit == "population = 6":
        text = TINY.replace(edit, "population = 1")
    elif edit == "[ga]":
        text = TINY.replace(edit, "[ga]\nbogus = 1")
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as info:
        _tune(cfg, out, *args)
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and err.count("\n") == 0
    assert not out.exists()


def test_missing_config_file(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        _tune(tmp_path / "nope.toml", tmp_path / "out")
    assert info.value.code == 2
    assert "nope.toml: no such experiment file" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_cli_defaults_match_the_makefile():
    parser = cli.build_parser(available={"tune"})
    args = parser.parse_args(["tune", "--config", "experiments/thesis.toml"])
    assert (args.n_jobs, args.backend, args.out, args.resume) == (2, "threading", "results", False)


def test_all_gene_columns_cover_every_controller():
    for names in GENE_NAMES.values():
        assert set(names) <= set(ALL_GENES)


def test_a_logged_tune_prints_every_tenth_of_its_generations(tiny_toml, tmp_path, capsys):
    # stderr is not a terminal under capsys: the plain lines a log sees
    text = tiny_toml.read_text().replace("generations = 3", "generations = 10")
    cfg = tmp_path / "tenths.toml"
    cfg.write_text(text.replace('controllers = ["afsmc", "smc"]', 'controllers = ["afsmc"]')
                   .replace("seeds = [1, 2]", "seeds = [1]"))
    assert cli.main(["tune", "--config", str(cfg), "--out", str(tmp_path / "r"),
                     "--n-jobs", "1"]) == 0
    err = capsys.readouterr().err.splitlines()
    tenths = [line for line in err if "% of the generations" in line]
    assert [line.split(" %")[0] for line in tenths] == [f"twmr tune: {p}" for p in
                                                        range(10, 100, 10)]
    assert err[0].startswith("twmr tune: 1 runs") and "finished" in err[-1]


def test_tuning_again_over_this_configs_results_is_refused_and_keeps_them(tmp_path, capsys):
    """Tuning from the start commits each new run over the set: a stop half-way would leave
    fewer runs than the folder held. So it asks for --resume or --force, and counts the runs
    still to finish against the configuration's."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    assert _tune(cfg, tmp_path, "--stop-after", "0", "--n-jobs", "1") == 0
    before = _stable(_read(tmp_path))
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        _tune(cfg, tmp_path, "--n-jobs", "1")
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "already holds this configuration's results (0 of 4 runs finished)" in err
    assert "--resume" in err and "--force" in err and len(err.strip().splitlines()) == 1
    after = _stable(_read(tmp_path))
    assert all(before[t].equals(after[t]) for t in before)
    assert _tune(cfg, tmp_path, "--resume", "--n-jobs", "1", "--seeds", "1..2") == 0
