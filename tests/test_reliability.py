"""Reliability promises (README, "Reliability"): the folder lock, the table set as one
transaction, validated reading and rebuilding, one-line errors for hostile input, progress
lines, and Dask with real worker processes."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from test_tune import TINY, _assert_tables_equal, _read, _tune

from pipeline import cli
from pipeline.errors import UserError
from pipeline.lock import experiment_lock
from pipeline.tables import TABLES
from pipeline.tableset import (
    STAGING,
    TableSetError,
    TableWriter,
    encode_parts,
    read_manifest,
    validate,
)

ROOT = Path(__file__).resolve().parent.parent

def _one_line(err: str) -> str:
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("rel")
    cfg = d / "tiny.toml"
    cfg.write_text(TINY)
    assert _tune(cfg, d / "results", "--n-jobs", "1") == 0
    return cfg, d / "results" / "tiny", _read(d / "results")


def _copy(tiny, tmp_path):
    """A copy of the tiny experiment's folder (symlinks kept), and its config."""
    cfg, folder, _ = tiny
    dst = tmp_path / "results" / "tiny"
    shutil.copytree(folder, dst, symlinks=True)
    return cfg, dst


# --------------------------------------------------------------------------------------------
# The lock
# --------------------------------------------------------------------------------------------

_HOLD = """
import sys, time
from pipeline.lock import experiment_lock
with experiment_lock(sys.argv[1], "tune"):
    print("locked", flush=True)
    time.sleep(float(sys.argv[2]))
"""


def _holder(folder, seconds):
    p = subprocess.Popen([sys.executable, "-c", _HOLD, str(folder), str(seconds)],
                         stdout=subprocess.PIPE, text=True, cwd=ROOT)
    assert p.stdout.readline().strip() == "locked"
    return p


def test_a_second_writer_is_refused_naming_the_holder_and_a_killed_one_blocks_nothing(
        tmp_path):
    folder = tmp_path / "exp"
    p = _holder(folder, 60)
    try:
        with pytest.raises(UserError) as exc, experiment_lock(folder, "robustness"):
            pass
        msg = str(exc.value)
        assert f"pid {p.pid} on {socket.gethostname()}" in msg and "twmr tune" in msg
        assert "since 20" in msg and "UTC" in msg and "--wait" in msg
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    # the kernel released the killed holder's lock; its stale record is overwritten
    with experiment_lock(folder, "robustness"):
        assert f'"pid": {os.getpid()}' in (folder / ".lock.json").read_text()


def test_wait_takes_the_lock_when_the_holder_ends(tmp_path, capsys):
    folder = tmp_path / "exp"
    p = _holder(folder, 1.5)
    t0 = time.perf_counter()
    with experiment_lock(folder, "tune", wait=True):
        # the holder had to leave its 1.5 s block first
        assert time.perf_counter() - t0 > 1.0
    assert f"waiting for twmr tune (pid {p.pid}" in capsys.readouterr().err
    p.wait()


def test_a_refused_tune_deletes_no_file_of_the_live_one(tiny, tmp_path, capsys):
    cfg, folder = _copy(tiny, tmp_path)
    live_tmp = folder / ".trajectories.parquet.abc123.tmp"
    live_tmp.write_bytes(b"being written")
    p = _holder(folder, 60)
    try:
        with pytest.raises(SystemExit) as exc:
            _tune(cfg, folder.parent, "--resume")
        assert exc.value.code == 2
        line = _one_line(capsys.readouterr().err)
        assert f"is in use by twmr tune (pid {p.pid}" in line
        assert live_tmp.exists()
        with pytest.raises(SystemExit):
            cli.main(["robustness", "--results", str(folder), "--draws", "1"])
        assert "is in use by" in _one_line(capsys.readouterr().err)
    finally:
        p.kill()
        p.wait()
    # once the holder is gone the next tune cleans up under the lock
    assert _tune(cfg, folder.parent, "--resume") == 0
    assert not live_tmp.exists()


# --------------------------------------------------------------------------------------------
# The table set is one transaction
# --------------------------------------------------------------------------------------------


class Kill(BaseException):
    """A crash of the writer (not an Exception: nothing may catch it)."""


def _frames(run_id, n):
    """Rows of one run for every table (n rows each, values that name the run)."""
    return {t: pd.DataFrame({"run_id": [run_id] * n, "x": np.arange(n, dtype=float)})
            for t in TABLES}


_STEPS = ("replace", "link", "symlink", "fsync", "mkdir", "unlink", "rename")


def _count_steps(monkeypatch, kill_at):
    """Make the k-th file-system step (or Parquet write) of the writer raise Kill."""
    n = [0]

    def wrap(fn):
        def step(*a, **kw):
            n[0] += 1
            if n[0] == kill_at:
                raise Kill(n[0])
            return fn(*a, **kw)
        return step

    for name in _STEPS:
        monkeypatch.setattr(os, name, wrap(getattr(os, name)))
    monkeypatch.setattr(pq, "write_table", wrap(pq.write_table))
    return n


def _check_consistent(folder, expected_sets):
    """Every table, read by pandas through the user-facing path, holds one of the expected
    sets of runs, the same one for every table, and agrees with the manifest."""
    manifest = validate(folder, TABLES)
    got = {t: pd.read_parquet(folder / f"{t}.parquet") for t in TABLES}
    runs = {t: tuple(dict.fromkeys(df["run_id"])) for t, df in got.items()}
    assert len(set(runs.values())) == 1, runs
    assert next(iter(runs.values())) in expected_sets
    for t, df in got.items():
        entry = manifest["tables"][t]
        assert len(df) == entry["rows"] == sum(p["rows"] for p in entry["parts"])
        assert [p["run_id"] for p in entry["parts"]] == list(dict.fromkeys(df["run_id"]))
    return next(iter(runs.values()))


def test_a_writer_killed_at_any_step_leaves_the_old_set_or_the_new_one(tmp_path,
                                                                         monkeypatch):
    folder = tmp_path / "exp"
    w = TableWriter(folder, TABLES)
    w.commit("a", _frames("a", 3), {"config": None})
    w.commit("b", _frames("b", 2), {"config": None})
    with monkeypatch.context() as m:  # how many steps one commit takes
        n = _count_steps(m, kill_at=0)
        w.commit("c", _frames("c", 1), {"config": None})
    total = n[0]
    assert total > 20
    outcomes = set()
    fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: None)  # durability is not what is tested here
    for k in range(1, total + 1):
        case = tmp_path / f"k{k}"
        w = TableWriter(case, TABLES)
        w.commit("a", _frames("a", 3), {"config": None})
        w.commit("b", _frames("b", 2), {"config": None})
        with monkeypatch.context() as m:
            m.setattr(os, "fsync", fsync)
            _count_steps(m, kill_at=k)
            with pytest.raises(Kill):
                w.commit("c", _frames("c", 1), {"config": None})
        outcomes.add(_check_consistent(case, {("a", "b"), ("a", "b", "c")}))
        # the next writer (under the lock) clears what the killed commit left and goes on
        w2 = TableWriter(case, TABLES)
        w2.commit("d", _frames("d", 1), {"config": None})
        assert _check_consistent(case, {("d",)}) == ("d",)
        assert len(list((case / ".snapshots").iterdir())) <= 2
    assert outcomes == {("a", "b"), ("a", "b", "c")}  # kills before and after the commit


def test_a_commit_writes_only_the_new_runs_rows(tmp_path, monkeypatch):
    """O(new rows) per commit: the earlier parts are hard links, never rewritten."""
    folder = tmp_path / "exp"
    w = TableWriter(folder, TABLES)
    w.commit("a", _frames("a", 5), {"config": None})
    first = (folder / "runs.parquet" / "0000-a.parquet").resolve()
    written = []
    real = pq.write_table
    monkeypatch.setattr(pq, "write_table", lambda t, p, **kw: (written.append(t.num_rows),
                                                                 real(t, p, **kw)))
    w.commit("b", _frames("b", 2), {"config": None})
    assert written == [2] * len(TABLES)
    again = (folder / "runs.parquet" / "0000-a.parquet").resolve()
    assert again != first and again.stat().st_ino == first.stat().st_ino


def test_parts_encoded_elsewhere_are_only_placed_by_the_commit(tmp_path, monkeypatch):
    """A worker's parts (staged files, or bytes from a cluster) give the set that DataFrames
    give; the commit itself then encodes nothing, and the staging folder is cleared of what
    a killed writer left and removed at the end."""
    ref = tmp_path / "ref"
    TableWriter(ref, TABLES).commit("a", _frames("a", 3), {"config": None})
    folder = tmp_path / "exp"
    w = TableWriter(folder, TABLES)
    (folder / STAGING).mkdir(parents=True)
    (folder / STAGING / "a.runs.parquet").write_bytes(b"left by a killed run")
    staging = w.staging()
    assert list(staging.iterdir()) == []
    staged = encode_parts(folder, "a", _frames("a", 3), {"config": None, "table": "x"},
                          staging)
    assert staged["runs"].path is not None and staged["runs"].data is None
    carried = encode_parts(folder, "b", _frames("b", 2), {"config": None})
    assert carried["runs"].path is None and len(carried["runs"].data) == carried["runs"].size
    monkeypatch.setattr(pq, "write_table", lambda *a, **kw: pytest.fail("encoded in commit"))
    w.commit("a", staged, {"config": None})
    w.commit("b", carried, {"config": None})
    assert not any(staging.iterdir())   # renamed into the snapshot, not copied
    monkeypatch.undo()
    got = read_manifest(folder)[1]["tables"]
    want = read_manifest(ref)[1]["tables"]
    for t in TABLES:
        assert got[t]["parts"][0]["sha256"] == want[t]["parts"][0]["sha256"]
        assert [p["run_id"] for p in got[t]["parts"]] == ["a", "b"]
    _check_consistent(folder, {("a", "b")})
    w.close()
    assert not (folder / STAGING).exists()


def test_a_tune_killed_mid_commit_keeps_a_consistent_set(tiny, tmp_path):
    """A real `twmr tune` process killed (os._exit, no clean-up) inside its second commit, just
    before the symlink that would switch the set."""
    cfg, _, ref = tiny
    script = (
        "import os, sys\n"
        "from pipeline import cli, tableset\n"
        "calls = [0]\n"
        "real = tableset._symlink\n"
        "def kill(target, path):\n"
        "    if path.name == '.current':\n"
        "        calls[0] += 1\n"
        "        if calls[0] == 2: os._exit(9)\n"
        "    real(target, path)\n"
        "tableset._symlink = kill\n"
        "cli.main(sys.argv[1:])\n")
    out = tmp_path / "results"
    r = subprocess.run([sys.executable, "-c", script, "tune", "--config", str(cfg), "--out",
                        str(out), "--no-progress", "--n-jobs", "1"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 9, r.stderr
    assert _check_consistent(out / "tiny", {("afsmc-s1",)}) == ("afsmc-s1",)
    assert _tune(cfg, out, "--resume", "--n-jobs", "1") == 0
    _assert_tables_equal(ref, _read(out))


# --------------------------------------------------------------------------------------------
# Validated reading, and --resume rebuilding a damaged set
# --------------------------------------------------------------------------------------------


def _part(folder, table):
    return sorted((folder / f"{table}.parquet").iterdir())[0]


def _truncate(path):
    data = path.read_bytes()
    path.unlink()  # the part is a hard link shared with the previous snapshot: break it
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize("table", ["evaluations", "trajectories"])
def test_report_names_a_truncated_table(tiny, tmp_path, capsys, table):
    cfg, folder = _copy(tiny, tmp_path)
    part = _part(folder, table)
    _truncate(part)
    with pytest.raises(SystemExit) as exc:
        cli.main(["report", "--results", str(folder.parent), "--out", str(tmp_path / "rep"),
                  "--no-tune"])
    assert exc.value.code == 2
    err = capsys.readouterr().err  # a note that results/thesis is not there, then the error
    line = _one_line(err.split("reporting tiny only")[-1])
    assert f"{folder / f'{table}.parquet' / part.name}" in line and "truncated" in line


def test_a_part_not_in_the_manifest_is_named(tiny, tmp_path):
    _, folder = _copy(tiny, tmp_path)
    shutil.copy(_part(folder, "metrics"), folder / "metrics.parquet" / "9999-smc-s9.parquet")
    with pytest.raises(TableSetError, match=r"9999-smc-s9.parquet: not in the manifest"):
        validate(folder, TABLES)


def test_robustness_names_a_truncated_runs_table(tiny, tmp_path, capsys):
    _, folder = _copy(tiny, tmp_path)
    _truncate(_part(folder, "runs"))
    with pytest.raises(SystemExit):
        cli.main(["robustness", "--results", str(folder), "--draws", "1"])
    line = _one_line(capsys.readouterr().err)
    assert "runs.parquet/0000-afsmc-s1.parquet" in line and "truncated" in line


def test_resume_rebuilds_a_damaged_set_from_the_checkpoints(tiny, tmp_path, capsys):
    cfg, folder = _copy(tiny, tmp_path)
    _truncate(_part(folder, "runs"))
    # without --resume the damaged set is refused in one line that says what to do
    with pytest.raises(SystemExit):
        _tune(cfg, folder.parent)
    line = _one_line(capsys.readouterr().err)
    assert "runs.parquet/0000-afsmc-s1.parquet" in line and "--resume" in line
    assert _tune(cfg, folder.parent, "--resume", "--n-jobs", "1") == 0
    assert "rebuilt from the checkpoints" in capsys.readouterr().err
    validate(folder, TABLES)
    _assert_tables_equal(tiny[2], _read(folder.parent))


def test_resume_without_checkpoints_says_it_starts_afresh(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY.replace('controllers = ["afsmc", "smc"]', 'controllers = ["afsmc"]')
                   .replace("seeds = [1, 2]", "seeds = [1]"))
    assert _tune(cfg, tmp_path / "r", "--resume", "--n-jobs", "1") == 0
    assert "--resume: no checkpoints in" in capsys.readouterr().err


def test_the_manifest_lists_rows_bytes_and_hashes(tiny):
    _, folder, ref = tiny
    root, manifest = read_manifest(folder)
    for t in TABLES:
        parts = manifest["tables"][t]["parts"]
        assert [p["run_id"] for p in parts] == ["afsmc-s1", "afsmc-s2", "smc-s1", "smc-s2"]
        assert sum(p["rows"] for p in parts) == len(ref[t])
        for p in parts:
            assert len(p["sha256"]) == 64
            assert (root / f"{t}.parquet" / p["file"]).stat().st_size == p["bytes"]


# --------------------------------------------------------------------------------------------
# One-line errors and warnings
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("text, message", [
    ("", "the file sets nothing; refusing to run the default experiment"),
    ("a = " + "[" * 200_000 + "]" * 200_000, "nested too deeply"),
    ('[bounds.afsmc]\nkp1 = [-1.7e308, 1.7e308]\n', "bounds.afsmc.kp1 = [-1.7e+308, 1.7e+308]: "
                                                   "its width hi - lo overflows"),
    ('[[scenarios]]\ntrajectory = "line"\nT = 1e9\n', "x.toml: scenarios[0] (T = 1e+09"),
    ("[ga]\npopulation = 1000000000\n", "needs about"),
])
def test_hostile_configs_are_one_line_errors(tmp_path, capsys, text, message):
    cfg = tmp_path / "x.toml"
    cfg.write_text(text)
    with pytest.raises(SystemExit) as exc:
        _tune(cfg, tmp_path / "r")
    assert exc.value.code == 2
    assert message in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "r").exists()


def test_memory_estimates_refuse_before_allocating(tmp_path, capsys, monkeypatch):
    from pipeline import resources

    monkeypatch.setattr(resources, "available_memory", lambda: 2.0 ** 30)
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--T", "20000"])
    line = _one_line(capsys.readouterr().err)
    assert "--T 20000 --dt 0.001 (20,000,001 logged samples) needs about 6.7" in line
    assert "more than the 1 GiB available" in line
    cfg = tmp_path / "x.toml"
    cfg.write_text("[ga]\npopulation = 1000000\n")
    with pytest.raises(SystemExit):
        _tune(cfg, tmp_path / "r")
    assert "ga.population = 1000000 x ga.generations = 30" in _one_line(
        capsys.readouterr().err)


def test_simulate_reads_negative_exponents_as_numbers(capsys):
    assert cli.main(["simulate", "--q0", "1e308", "-1e308", "0", "--T", "0.01"]) == 0
    assert '"diverged": true' in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (("--gains", "1", "1", "1", "1", "1", "-3", "1", "1", "1", "1", "1"),
     "warning: outside the tune bounds: kp1 = -3 (not in [0, 100])"),
    (("--anti-windup", "clamp"), "--anti-windup clamp has no effect without --tau-max"),
])
def test_simulate_warns_in_one_line(capsys, args, message):
    assert cli.main(["simulate", "--T", "0.01", *args]) == 0
    assert message in _one_line(capsys.readouterr().err)


def test_simulate_refuses_another_format(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--T", "0.01", "--out", str(tmp_path / "run.csv")])
    assert "written as Parquet, not .csv" in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "run.csv").exists()


def test_a_full_disk_names_the_users_file(tmp_path, capsys, monkeypatch):
    def full(table, where, **kw):
        raise OSError(28, "No space left on device", str(where))

    monkeypatch.setattr(pq, "write_table", full)
    out = tmp_path / "run.parquet"
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--T", "0.01", "--out", str(out)])
    line = _one_line(capsys.readouterr().err)
    assert f"No space left on device: '{out}'" in line and ".tmp" not in line
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_points_at_resume(tmp_path, capsys, monkeypatch):
    import pipeline.tune

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline.tune, "tune_experiment", interrupted)
    cfg = tmp_path / "x.toml"
    cfg.write_text('name = "x"\n')
    assert _tune(cfg, tmp_path / "r") == 130
    err = capsys.readouterr().err
    assert "the same command with --resume continues" in err and "interrupted" in err


def test_robustness_points_at_the_experiment_folders(tiny, capsys):
    _, folder, _ = tiny
    with pytest.raises(SystemExit):
        cli.main(["robustness", "--results", str(folder.parent), "--draws", "1"])
    line = _one_line(capsys.readouterr().err)
    assert f"holds no runs.parquet but experiment folders: {folder}" in line


# --------------------------------------------------------------------------------------------
# Progress when stderr is not a terminal
# --------------------------------------------------------------------------------------------


def test_tune_and_robustness_print_a_line_per_finished_run(tiny, tmp_path, capsys):
    cfg, folder = _copy(tiny, tmp_path)
    assert cli.main(["tune", "--config", str(cfg), "--out", str(folder.parent), "--resume",
                     "--n-jobs", "1"]) == 0
    err = capsys.readouterr().err
    for rid in ("afsmc-s1", "afsmc-s2", "smc-s1", "smc-s2"):
        assert f"twmr tune: {rid} finished: best " in err
    assert cli.main(["robustness", "--results", str(folder), "--draws", "2", "--n-jobs",
                     "1"]) == 0
    lines = [x for x in capsys.readouterr().err.splitlines() if "done: run fitness" in x]
    assert [x.split()[2] for x in lines] == ["afsmc-s1", "afsmc-s2", "smc-s1", "smc-s2"]


# --------------------------------------------------------------------------------------------
# Dask with real worker processes
# --------------------------------------------------------------------------------------------


def test_dask_worker_processes_give_the_threading_tables(tiny, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    cfg, _, ref = tiny
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        assert _tune(cfg, tmp_path, "--n-jobs", "2", "--backend", "dask", "--scheduler",
                     cluster.scheduler_address) == 0
    _assert_tables_equal(ref, _read(tmp_path))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_dask_scheduler_and_workers_started_from_the_command_line(tiny, tmp_path):
    """The README's cluster recipe, on 127.0.0.1: `dask scheduler`, two `dask worker`s."""
    cfg, _, ref = tiny
    dask = str(Path(sys.executable).with_name("dask"))
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [dask, "worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                 "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL))
        from dask.distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        r = subprocess.run([sys.executable, "-m", "pipeline.cli", "tune", "--config", str(cfg),
                            "--out", str(tmp_path), "--n-jobs", "2", "--backend", "dask",
                            "--scheduler", address, "--no-progress"], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
    _assert_tables_equal(ref, _read(tmp_path))


def test_a_full_disk_during_a_commit_names_the_folder_and_keeps_the_set(tiny, tmp_path,
                                                                        capsys, monkeypatch):
    cfg, folder = _copy(tiny, tmp_path)
    before = _read(folder.parent)

    def full(table, where, **kw):
        raise OSError(28, "No space left on device", str(where))

    monkeypatch.setattr(pq, "write_table", full)
    with pytest.raises(SystemExit):
        _tune(cfg, folder.parent, "--resume", "--n-jobs", "1")
    line = _one_line(capsys.readouterr().err)
    assert f"{folder}: cannot commit the tables of afsmc-s1: No space left on device" in line
    assert ".snapshots" not in line and ".tmp" not in line
    assert not (folder / STAGING).exists()  # the failed run's staged parts are gone too
    monkeypatch.undo()
    _assert_tables_equal(before, _read(folder.parent))
