"""A hostile trial of the writers: a broken commit point, writes aimed into a snapshot, seeds
and draws past their range, two writers on one folder, a robot with d = 0, tables that
disagree, killed reports, and warnings, each refused or repaired in one line with nothing
lost (README, "Reliability"). The slow tier kills tune, robustness and report with SIGKILL
at random times and compares with an uninterrupted run."""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import test_reliability
from test_reliability import _copy, _one_line
from test_tune import TINY, _assert_tables_equal, _read, _tune

from pipeline import cli
from pipeline.errors import UserError
from pipeline.tables import TABLES
from pipeline.tableset import (
    TableSetError,
    TableWriter,
    remove_old_snapshots,
    repair_current,
    validate,
)

ROOT = Path(__file__).resolve().parent.parent


tiny = test_reliability.tiny  # the tiny tuned experiment both suites attack, tuned once per module


def _refused(capsys, argv) -> str:
    """The one line a command that exits 2 prints."""
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    return _one_line(capsys.readouterr().err)


def _snapshots(folder):
    return sorted(p.name for p in (folder / ".snapshots").iterdir())


def _tree(folder):
    """Every path under ``folder`` with its size (links as their target)."""
    return {str(p.relative_to(folder)): (os.readlink(p) if p.is_symlink() else
                                         p.stat().st_size if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


# --------------------------------------------------------------------------------------------
# A broken commit point: .current a plain folder, dangling, missing
# --------------------------------------------------------------------------------------------


def _plain_current(folder):
    target = folder / os.readlink(folder / ".current")
    (folder / ".current").unlink()
    shutil.copytree(target, folder / ".current")


def test_a_plain_folder_as_current_is_named_and_resume_repairs_it(tiny, tmp_path, capsys):
    cfg, folder = _copy(tiny, tmp_path)
    snaps = _snapshots(folder)
    _plain_current(folder)
    for extra in ((), ("--n-jobs", "1")):  # a fresh tune: refused, nothing deleted
        with pytest.raises(SystemExit) as exc:
            _tune(cfg, folder.parent, *extra)
        assert exc.value.code == 2
        line = _one_line(capsys.readouterr().err)
        assert f"{folder / '.current'}: a plain folder, not the link to a snapshot" in line
        assert "--resume" in line and "Errno" not in line
        assert _snapshots(folder) == snaps
        assert not list(folder.glob(".*.link.tmp"))
    line = _refused(capsys, ["robustness", "--results", str(folder), "--draws", "1"])
    assert f"{folder / '.current'}: a plain folder" in line
    # --resume repairs it (the plain folder kept as a snapshot) and ends as the uninterrupted run
    assert _tune(cfg, folder.parent, "--resume", "--n-jobs", "1") == 0
    assert f"{folder / '.current'} was a plain folder" in capsys.readouterr().err
    assert (folder / ".current").is_symlink()
    _assert_tables_equal(tiny[2], _read(folder.parent))
    with pytest.raises(SystemExit) as exc:  # a fresh tune over finished results: refused
        _tune(cfg, folder.parent, "--n-jobs", "1")
    assert exc.value.code == 2 and "already holds" in capsys.readouterr().err
    assert _tune(cfg, folder.parent, "--force", "--n-jobs", "1") == 0
    _assert_tables_equal(tiny[2], _read(folder.parent))


@pytest.mark.parametrize("how", ["deleted", "dangling"])
def test_a_deleted_or_dangling_current_is_named_and_resume_repairs_it(tiny, tmp_path, capsys,
                                                                      how):
    cfg, folder = _copy(tiny, tmp_path)
    snaps = _snapshots(folder)
    (folder / ".current").unlink()
    if how == "dangling":
        os.symlink(".snapshots/000099", folder / ".current")
    line = _refused(capsys, ["robustness", "--results", str(folder), "--draws", "1"])
    assert f"{folder / '.current'}: " in line and "no such file" not in line
    report = _refused(capsys, ["report", "--results", str(folder.parent), "--out",
                               str(tmp_path / "rep"), "--no-tune"])
    assert report.endswith(line.split("error: ", 1)[1])  # named, not skipped
    assert ("missing" if how == "deleted" else "000099, which is gone") in line
    assert f"snapshots {', '.join(snaps)} are in" in line and "--resume" in line
    with pytest.raises(SystemExit):  # a fresh tune neither runs nor deletes a snapshot
        _tune(cfg, folder.parent, "--n-jobs", "1")
    assert ".current" in _one_line(capsys.readouterr().err)
    assert _snapshots(folder) == snaps
    assert _tune(cfg, folder.parent, "--resume", "--n-jobs", "1") == 0
    assert f"it now points at .snapshots/{snaps[-1]}" in capsys.readouterr().err
    _assert_tables_equal(tiny[2], _read(folder.parent))


def test_no_snapshot_is_deleted_while_the_current_one_is_unknown(tmp_path):
    folder = tmp_path / "exp"
    w = TableWriter(folder, TABLES)
    w.commit("a", _frames("a", 2), {"config": None})
    w.commit("b", _frames("b", 2), {"config": None})
    (folder / ".snapshots" / "000009").mkdir()        # as a killed commit leaves it
    (folder / ".current").unlink()
    assert remove_old_snapshots(folder) == 0
    assert _snapshots(folder) == ["000001", "000002", "000009"]
    os.symlink(".snapshots/000002", folder / ".current")
    assert remove_old_snapshots(folder) == 1       # the killed commit's, once it is known
    assert _snapshots(folder) == ["000001", "000002"]


def _frames(run_id, n):
    return {t: pd.DataFrame({"run_id": [run_id] * n, "x": [float(i) for i in range(n)]})
            for t in TABLES}


class Kill(BaseException):
    """A crash of the repair (not an Exception: nothing may catch it)."""


def test_a_repair_killed_at_any_step_is_finished_by_the_next(tmp_path, monkeypatch):
    """Kill the repair of a plain-folder .current at its k-th file-system step: the next
    repair ends on a valid link, and the set holds the runs it held, each time."""
    def case(k):
        folder = tmp_path / f"k{k}"
        w = TableWriter(folder, TABLES)
        w.commit("a", _frames("a", 2), {"config": None})
        w.commit("b", _frames("b", 1), {"config": None})
        _plain_current(folder)
        return folder

    n, total = [0], None
    real = {name: getattr(os, name) for name in ("replace", "symlink", "unlink", "mkdir")}

    def counting(name, kill_at):
        def step(*a, **kw):
            n[0] += 1
            if n[0] == kill_at:
                raise Kill(n[0])
            return real[name](*a, **kw)
        return step

    for k in range(1, 100):
        folder = case(k)
        n[0] = 0
        with monkeypatch.context() as m:
            for name in real:
                m.setattr(os, name, counting(name, k))
            try:
                repair_current(folder, TABLES)
                total = n[0]
            except Kill:
                pass
        assert repair_current(folder, TABLES) is None or (folder / ".current").is_symlink()
        validate(folder, TABLES)
        got = pd.read_parquet(folder / "runs.parquet")
        assert list(dict.fromkeys(got.run_id)) == ["a", "b"]
        if total is not None:
            break
    assert total is not None and total >= 3


def test_a_failed_link_switch_leaves_no_temporary(tmp_path, monkeypatch):
    folder = tmp_path / "exp"
    w = TableWriter(folder, TABLES)
    w.commit("a", _frames("a", 1), {"config": None})
    real = os.replace

    def refuse(src, dst):
        if Path(dst).name == ".current":
            raise IsADirectoryError(21, "Is a directory")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OSError):
        w.commit("b", _frames("b", 1), {"config": None})
    assert not list(folder.glob(".*.link.tmp"))


# --------------------------------------------------------------------------------------------
# Never write into a snapshot
# --------------------------------------------------------------------------------------------


def test_robustness_inside_a_snapshot_is_refused_and_current_means_the_folder(tiny, tmp_path,
                                                                             capsys):
    cfg, folder = _copy(tiny, tmp_path)
    snaps = folder / ".snapshots"
    before = _tree(snaps)
    for snap in _snapshots(folder):
        line = _refused(capsys, ["robustness", "--results", str(snaps / snap), "--draws", "1"])
        assert f"give --results {folder}" in line and "snapshot" in line
    line = _refused(capsys, ["robustness", "--results", str(folder), "--draws", "1", "--out",
                             str(snaps / _snapshots(folder)[-1] / "r.parquet")])
    assert "--out" in line and "inside the table set" in line
    with pytest.raises(SystemExit):
        _tune(cfg, snaps / _snapshots(folder)[-1])
    assert "inside the table set" in _one_line(capsys.readouterr().err)
    with pytest.raises(SystemExit):
        cli.main(["report", "--results", str(folder.parent), "--out", str(snaps / "rep"),
                  "--no-tune"])
    assert "inside the table set" in _one_line(capsys.readouterr().err)
    assert _tree(snaps) == before
    # a path through .current names the current set: the study goes into the experiment folder
    assert cli.main(["robustness", "--results", str(folder / ".current"), "--draws", "1",
                     "--n-jobs", "1", "--no-progress"]) == 0
    assert (folder / "robustness.parquet").is_file()
    assert _tree(snaps) == before


# --------------------------------------------------------------------------------------------
# Every resource bounded before work starts
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [10 ** 23, 2 ** 63])
def test_a_seed_out_of_range_is_refused_before_any_run(tmp_path, capsys, seed):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    with pytest.raises(SystemExit) as exc:
        _tune(cfg, tmp_path / "r", "--seeds", str(seed))
    assert exc.value.code == 2
    assert "--seeds: seeds[0] must be an integer" in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "r").exists()
    cfg.write_text(TINY.replace("seeds = [1, 2]", f"seeds = [1, {seed}]"))
    with pytest.raises(SystemExit):
        _tune(cfg, tmp_path / "r")
    assert "seeds[1] must be an integer" in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "r").exists()


def test_the_largest_seed_is_accepted():
    from pipeline.config import experiment_from_dict

    exp = experiment_from_dict({"name": "t", "seeds": [2 ** 63 - 1]}, "t.toml")
    assert exp.seeds == (2 ** 63 - 1,)


def test_a_huge_seed_range_is_refused_before_it_is_expanded(tmp_path, capsys):
    from pipeline.cli.compare_tuners import parse_seeds

    with pytest.raises(UserError, match=r"'1\.\.100000000000' is 100,000,000,000 seeds, more "
                                        r"than the 10,000"):
        parse_seeds(["1..100000000000"])
    assert parse_seeds(["1..3,7"]) == [1, 2, 3, 7]
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    line = _refused(capsys, ["compare-tuners", "--config", str(cfg), "--out",
                             str(tmp_path / "t"), "--seeds", "5", "1..100000000000"])
    assert "100,000,000,000 seeds" in line
    line = _refused(capsys, ["compare-tuners", "--config", str(cfg), "--out",
                             str(tmp_path / "t"), "--seeds", str(2 ** 64)])
    assert "seeds[0] must be an integer <= 9223372036854775807" in line
    assert not (tmp_path / "t").exists()


def test_robustness_estimates_its_memory_before_drawing(tiny, tmp_path, capsys, monkeypatch):
    from pipeline import resources, robustness

    _, folder = _copy(tiny, tmp_path)
    monkeypatch.setattr(robustness, "study", lambda *a, **kw: pytest.fail("the study ran"))
    line = _refused(capsys, ["robustness", "--results", str(folder), "--draws", "10000000"])
    assert ("--draws 10000000 (320,000,000 rows: 4 runs x 4 conditions x 10000000 draws x 2 "
            "scenarios) needs about") in line and "lower --draws" in line
    monkeypatch.setattr(resources, "available_memory", lambda: 2.0 ** 20)
    line = _refused(capsys, ["robustness", "--results", str(folder), "--draws", "50",
                             "--runs", "best"])
    assert "(800 rows: 2 runs x 4 conditions x 50 draws x 2 scenarios)" in line
    assert not (folder / "robustness.parquet").exists()
    line = _refused(capsys, ["robustness", "--results", str(folder), "--seed", str(2 ** 63)])
    assert "--seed: a seed must be an integer in 0 .. 9223372036854775807" in line


def test_robustness_says_what_it_starts_before_the_first_tenth(tiny, tmp_path, capsys):
    _, folder = _copy(tiny, tmp_path)
    assert cli.main(["robustness", "--results", str(folder), "--draws", "1", "--n-jobs",
                     "1"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("twmr robustness: 4 runs x 4 conditions x 1 draws x 2 scenarios "
                             "= 32 rows, into ")
    assert " tasks done " in err[1]


# --------------------------------------------------------------------------------------------
# One writer at a time
# --------------------------------------------------------------------------------------------

_HOLD = """
import sys, time
from pipeline import writer
lock = writer.replacing if sys.argv[3] == "replacing" else writer.writing
with lock(sys.argv[1], "compare-tuners"):
    print("locked", flush=True)
    time.sleep(float(sys.argv[2]))
"""


def _holder(folder, seconds, how="writing"):
    p = subprocess.Popen([sys.executable, "-c", _HOLD, str(folder), str(seconds), how],
                         stdout=subprocess.PIPE, text=True, cwd=ROOT)
    assert p.stdout.readline().strip() == "locked"
    return p


def test_a_second_compare_tuners_into_one_folder_is_refused(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "tuners"
    p = _holder(out, 60)
    try:
        line = _refused(capsys, ["compare-tuners", "--config", str(cfg), "--out", str(out),
                                 "--seeds", "3", "--algorithms", "jade"])
        assert f"{out} is in use by twmr compare-tuners (pid {p.pid}" in line
        assert "--wait" in line
        assert sorted(x.name for x in out.iterdir()) == [".lock", ".lock.json"]
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    (out / ".tuners.png.abc.tmp").mkdir()  # what a killed figure write leaves
    assert cli.main(["compare-tuners", "--config", str(cfg), "--out", str(out), "--seeds", "3",
                     "--algorithms", "ga", "--n-jobs", "1"]) == 0
    assert not (out / ".tuners.png.abc.tmp").exists()
    err = capsys.readouterr().err.splitlines()  # its start, then a line per tenth of its runs
    assert err[0] == "twmr compare-tuners: 2 runs (ga x afsmc, smc x 1 seeds) of 18 evaluations"
    assert [x.split()[2] for x in err[1:]] == ["1/2", "2/2"]
    assert set(pd.read_parquet(out / "tuners.parquet").algorithm) == {"ga"}
    assert (out / "tuners.png").stat().st_size > 0


def test_compare_tuners_into_a_file_is_one_line(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    (tmp_path / "f").write_text("mine")
    line = _refused(capsys, ["compare-tuners", "--config", str(cfg), "--out",
                             str(tmp_path / "f"), "--seeds", "1"])
    assert f"--out {tmp_path / 'f'}: a file, not a folder" in line and "Errno" not in line
    assert (tmp_path / "f").read_text() == "mine"


def test_a_second_report_into_one_folder_is_refused(tiny, tmp_path, capsys):
    out = tmp_path / "rep"
    p = _holder(out, 60, "replacing")
    try:
        with pytest.raises(SystemExit) as exc:
            cli.main(["report", "--results", str(tiny[1].parent), "--out", str(out),
                      "--no-tune"])
        assert exc.value.code == 2
        line = _one_line(capsys.readouterr().err.split("reporting tiny only")[-1])
        assert f"{out} is in use by twmr compare-tuners (pid {p.pid}" in line
        assert not out.exists()
    finally:
        p.kill()
        p.wait()


# --------------------------------------------------------------------------------------------
# Tables that disagree with one another, or with the checkpoints
# --------------------------------------------------------------------------------------------


def _drop_part(folder, table, rid):
    """Delete one run's part of ``table`` together with its manifest entry."""
    snap = folder / os.readlink(folder / ".current")
    manifest = json.loads((snap / "manifest.json").read_text())
    entry = manifest["tables"][table]
    rec = next(p for p in entry["parts"] if p["run_id"] == rid)
    entry["parts"].remove(rec)
    entry["rows"] -= rec["rows"]
    (snap / f"{table}.parquet" / rec["file"]).unlink()
    (snap / "manifest.json").unlink()  # the manifest is a hard link of no other snapshot
    (snap / "manifest.json").write_text(json.dumps(manifest))


def test_a_part_deleted_with_its_manifest_entry_is_named(tiny, tmp_path, capsys):
    cfg, folder = _copy(tiny, tmp_path)
    _drop_part(folder, "runs", "smc-s2")
    line = _refused(capsys, ["robustness", "--results", str(folder), "--draws", "1"])
    assert f"{folder / 'runs.parquet'}: lacks the run smc-s2, unlike generations.parquet" in line
    assert not (folder / "robustness.parquet").exists()
    assert _tune(cfg, folder.parent, "--resume", "--n-jobs", "1") == 0
    _assert_tables_equal(tiny[2], _read(folder.parent))


def test_a_run_missing_from_every_table_is_named_with_its_checkpoint(tiny, tmp_path):
    _, folder = _copy(tiny, tmp_path)
    for t in TABLES:
        _drop_part(folder, t, "afsmc-s2")
    with pytest.raises(TableSetError, match=r"holds the run smc-s1 but not afsmc-s2, which "
                                            r"comes before it \(its checkpoint .*afsmc-s2.pkl"):
        validate(folder, TABLES)


def test_a_run_without_its_checkpoint_is_named(tiny, tmp_path, capsys):
    cfg, folder = _copy(tiny, tmp_path)
    (folder / "checkpoints" / "smc-s1.pkl").unlink()
    line = _refused(capsys, ["robustness", "--results", str(folder), "--draws", "1"])
    assert f"{folder / 'checkpoints' / 'smc-s1.pkl'}: missing, though the tables" in line
    assert _tune(cfg, folder.parent, "--resume", "--n-jobs", "1") == 0
    _assert_tables_equal(tiny[2], _read(folder.parent))


# --------------------------------------------------------------------------------------------
# Leftovers, wrong extensions, warnings, d = 0
# --------------------------------------------------------------------------------------------

_KILLED_REPORT = """
import os, sys
from pipeline import cli
from pipeline.report import build
real = build._write
def killed(results, out, log, main, *rest):
    (out / "partial.md").write_text("a killed report's staging")
    os._exit(9)
build._write = killed
cli.main(sys.argv[1:])
"""


def test_a_killed_reports_staging_is_cleared_by_the_next(tiny, tmp_path):
    out = tmp_path / "kp_1"
    out.mkdir()
    (out / "README.md").write_text("# twmr report: an old one\n")
    argv = ["report", "--results", str(tiny[1].parent), "--out", str(out), "--no-tune"]
    left = []
    for _ in range(2):  # the second killed run clears the first one's staging, leaves its own
        r = subprocess.run([sys.executable, "-c", _KILLED_REPORT, *argv], cwd=ROOT,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 9, r.stderr
        left.append(list(tmp_path.glob(".kp_1.tmp-*")))
        assert len(left[-1]) == 1 and (left[-1][0] / "partial.md").exists()
    assert left[0] != left[1]
    assert (out / "README.md").read_text() == "# twmr report: an old one\n"
    (tmp_path / ".kp_1.old-abcd1234").mkdir()  # a kill inside the swap
    from pipeline.report.build import build_report
    from pipeline.report_data import Simulations

    build_report(tiny[1].parent, out, log=lambda s: None, sims=Simulations(None))
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".kp_1")] == []
    assert "an old one" not in (out / "README.md").read_text()


def test_a_report_over_its_results_is_refused(tiny, tmp_path, capsys):
    _, folder = _copy(tiny, tmp_path)
    for out in (folder, tmp_path):  # an experiment folder, a folder holding the results
        line = _refused(capsys, ["report", "--results", str(folder.parent), "--out", str(out)])
        assert f"--out {out}: holds tune results" in line and "would delete" in line
    validate(folder, TABLES)


def test_robustness_out_with_another_extension_is_refused(tiny, tmp_path, capsys):
    _, folder = _copy(tiny, tmp_path)
    line = _refused(capsys, ["robustness", "--results", str(folder), "--draws", "1", "--out",
                             str(tmp_path / "x.csv")])
    assert "written as Parquet, not .csv" in line
    assert not (tmp_path / "x.csv").exists()


def test_numpy_overflow_is_one_line_of_the_command(tiny, tmp_path, capsys):
    _, folder = _copy(tiny, tmp_path)
    stress = tmp_path / "noise.toml"
    stress.write_text("[noise]\nstd = [1e308, 0, 0, 0, 0]\n")
    assert cli.main(["robustness", "--results", str(folder), "--draws", "1", "--n-jobs", "1",
                     "--no-progress", "--stress", str(stress)]) == 0
    err = capsys.readouterr().err
    assert "RuntimeWarning" not in err and "disturbances.py" not in err
    assert _one_line(err) == ("twmr robustness: warning: measurement noise std 1e+308, 0, 0, "
                              "0, 0 overflows float64: some samples are infinite, and the "
                              "runs diverge")


def test_the_notes_of_a_robot_with_d_0():
    from pipeline.report.results import Setup
    from pipeline.report.sections.notes import section_notes
    from pipeline.report_data import Simulations
    from twmr_core import THESIS_GAINS

    setup = Setup.from_config({"name": "d0", "robot": {"nominal": {"d": 0.0}},
                               "scenarios": [{"trajectory": "line", "q0": [2.0, 1.0, 1.5708],
                                              "T": 0.2}]})
    sims = Simulations(None)
    part = section_notes(setup, sims.simulate_set("afsmc", THESIS_GAINS["afsmc"], setup), [],
                         sims)
    assert "the robot's own d is 0: both forms are the same" in part.text
    assert list(part.tables["notes_d"]["d [m]"]) == [0.0]


# --------------------------------------------------------------------------------------------
# The slow tier: SIGKILL at random times, then the uninterrupted result
# --------------------------------------------------------------------------------------------


def _killed_until_done(argv, rng, lo=0.5, hi=6.0, tries=12):
    """Run ``twmr argv`` and SIGKILL it after a random delay, again and again, until a run
    ends by itself (the last try is never killed); returns how many were killed."""
    killed = 0
    for i in range(tries):
        p = subprocess.Popen([sys.executable, "-m", "pipeline.cli", *argv], cwd=ROOT,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            _, err = p.communicate(timeout=None if i == tries - 1 else rng.uniform(lo, hi))
            assert p.returncode == 0, err
            return killed
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGKILL)
            p.communicate()
            killed += 1
    raise AssertionError("unreachable")


@pytest.mark.slow
def test_tune_killed_at_random_times_resumes_to_the_uninterrupted_tables(tiny, tmp_path):
    cfg, _, ref = tiny
    rng = random.Random(23)
    out = tmp_path / "results"
    for _ in range(3):
        shutil.rmtree(out, ignore_errors=True)
        _killed_until_done(["tune", "--config", str(cfg), "--out", str(out), "--resume",
                            "--n-jobs", "1", "--no-progress"], rng)
        _assert_tables_equal(ref, _read(out))
        assert len(list((out / "tiny" / ".snapshots").iterdir())) <= 2
        assert not list((out / "tiny").glob(".*.tmp"))


@pytest.mark.slow
def test_robustness_killed_at_random_times_ends_with_the_uninterrupted_table(tiny, tmp_path):
    _, folder = _copy(tiny, tmp_path)
    argv = ["robustness", "--results", str(folder), "--draws", "6", "--n-jobs", "1",
            "--no-progress"]
    assert cli.main(argv) == 0
    ref = pd.read_parquet(folder / "robustness.parquet")
    rng = random.Random(5)
    for _ in range(3):
        (folder / "robustness.parquet").unlink()
        _killed_until_done(argv, rng, hi=8.0)
        pd.testing.assert_frame_equal(pd.read_parquet(folder / "robustness.parquet"), ref,
                                      check_exact=True)
        assert not list(folder.glob(".*.tmp"))
        validate(folder, TABLES)


@pytest.mark.slow
def test_report_killed_at_random_times_leaves_the_old_or_the_new_report(tiny, tmp_path):
    out = tmp_path / "rep"
    argv = ["report", "--results", str(tiny[1].parent), "--out", str(out), "--no-tune"]
    assert cli.main(argv) == 0
    ref = {p.name: p.read_bytes() for p in sorted((out / "tables").glob("*.csv"))}
    rng = random.Random(9)
    for _ in range(2):
        shutil.rmtree(out / "tables")
        (out / "README.md").write_text("# twmr report: an old one\n")
        killed = _killed_until_done(argv, rng, lo=1.0, hi=20.0)
        assert {p.name: p.read_bytes() for p in sorted((out / "tables").glob("*.csv"))} == ref
        assert "an old one" not in (out / "README.md").read_text()
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".rep.")
                    and p.name != ".rep.lock.json"], killed  # a killed holder's record stays
