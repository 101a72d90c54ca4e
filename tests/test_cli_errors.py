"""How `twmr` reports a failure: the user's error (a UserError, a bad experiment file, a missing
file) as one line with exit status 2; a bug in twmr (any other exception, a ValueError
included) with its traceback and exit status 1, never as the user's error."""

from __future__ import annotations

import argparse

import pytest

from pipeline import cli
from pipeline.config import ConfigError, experiment_from_dict
from pipeline.errors import UserError


def _main_raising(exc: BaseException, monkeypatch, capsys) -> tuple[int, str]:
    """Exit status and stderr of ``twmr simulate`` whose command raises ``exc``."""
    def run(args):
        raise exc

    real = cli.build_parser

    def parser(*a, **kw):
        p = real(*a, **kw)
        sub = next(x for x in p._actions if isinstance(x, argparse._SubParsersAction))
        sub.choices["simulate"].set_defaults(_run=run)
        return p

    monkeypatch.setattr(cli, "build_parser", parser)
    try:
        status = cli.main(["simulate"])
    except SystemExit as stop:
        status = stop.code
    return status, capsys.readouterr().err


@pytest.mark.parametrize("exc", [UserError("--T must be > 0, got -1"),
                                 ConfigError("x.toml: ga.population must be an integer >= 2"),
                                 FileNotFoundError(2, "No such file or directory", "x.toml")])
def test_a_user_error_is_one_line_with_status_2(exc, monkeypatch, capsys):
    status, err = _main_raising(exc, monkeypatch, capsys)
    assert status == 2
    assert err == f"twmr simulate: error: {exc}\n"


@pytest.mark.parametrize("exc", [ValueError("operands could not be broadcast together"),
                                 KeyError("rms_e_pos"), TypeError("unsupported operand")])
def test_an_internal_error_prints_its_traceback_and_exits_1(exc, monkeypatch, capsys):
    status, err = _main_raising(exc, monkeypatch, capsys)
    assert status == 1
    assert "Traceback (most recent call last)" in err and "in run" in err
    assert f"twmr simulate: internal error ({type(exc).__name__})" in err
    assert "twmr simulate: error:" not in err


def test_a_config_error_is_a_user_error():
    with pytest.raises(UserError, match="ga.population must be an integer >= 2, got 1"):
        experiment_from_dict({"ga": {"population": 1}}, "x.toml")


@pytest.mark.parametrize("argv, says", [
    (["simulate", "--T", "-1"], "twmr simulate: error: --T must be > 0, got -1"),
    (["simulate", "--T", "1e9", "--dt", "1e-3"], "twmr simulate: error: "),
    (["tune", "--config", "nope.toml"], "twmr tune: error: nope.toml: no such experiment file"),
    (["tune", "--config", "experiments/thesis.toml", "--n-jobs", "0"],
     "twmr tune: error: --n-jobs must be an integer >= 1, got 0"),
    (["tune", "--config", "experiments/thesis.toml", "--backend", "threading",
      "--scheduler", "tcp://x:1"], "twmr tune: error: --scheduler is only used with"),
])
def test_the_user_error_paths_still_raise_user_errors(argv, says, tmp_path, capsys,
                                                      monkeypatch):
    monkeypatch.chdir(cli.__file__.rsplit("/pipeline/", 1)[0])
    with pytest.raises(SystemExit) as stop:
        cli.main(argv + (["--out", str(tmp_path / "o")] if argv[0] == "tune" else []))
    err = capsys.readouterr().err
    assert stop.value.code == 2
    assert err.startswith(says) and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, status, out, err", [
    (["tune", "--help"], 0, "usage: twmr tune", ""),
    (["tune", "--config", "missing.toml"], 2, "", "missing.toml: no such experiment file"),
    (["tune", "--n-jobs"], 2, "", "expected one argument"),
])
def test_the_program_ends_with_its_status_output_flushed_and_atexit_run(argv, status, out, err,
                                                                       tmp_path):
    """`twmr` as a process (:func:`pipeline.cli.program`) skips the interpreter's teardown:
    its exit status, everything it printed (to a pipe: buffered) and the atexit handlers must
    survive that."""
    import subprocess
    import sys

    code = ("import atexit, sys\natexit.register(lambda: print('atexit ran'))\n"
            f"from pipeline.cli import program\nprogram({argv!r})\n"
            "print('not reached')")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path)
    assert done.returncode == status, done.stderr
    assert out in done.stdout and err in done.stderr
    assert done.stdout.rstrip().endswith("atexit ran") and "not reached" not in done.stdout


@pytest.mark.parametrize("name, says", [
    ("/data/out/.gains.json.lw7mnq6y.tmp", "cannot write in /data/out: Permission denied"),
    ("/data/out/..rep.lock.json.81s5jev_.tmp", "cannot write in /data/out: Permission denied"),
    ("/data/out/gains.json", "[Errno 13] Permission denied: '/data/out/gains.json'"),
])
def test_an_os_error_names_the_folder_not_a_staged_temporary(name, says):
    from pipeline.cli import _os_error_text

    assert _os_error_text(PermissionError(13, "Permission denied", name)) == says


def test_a_failed_rename_of_a_staged_temporary_names_its_destination():
    from pipeline.cli import _os_error_text

    exc = IsADirectoryError(21, "Is a directory", "/data/out/.g.json.ab12.tmp", None,
                            "/data/out/g.json")  # as os.replace raises it
    assert _os_error_text(exc) == "cannot write /data/out/g.json: Is a directory"


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_compare_tuners_refuses_a_target_that_is_not_finite(value, capsys):
    from pipeline.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["compare-tuners", "--config", "experiments/thesis.toml", "--target", value])
    assert exc.value.code == 2
    assert "give a finite objective" in capsys.readouterr().err
