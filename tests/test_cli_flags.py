"""Errors of the command line name where the bad value came from: a flag (not the experiment
file it overrides), or the --config path the user gave (which must exist)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline import bench, cli
from pipeline.config import load_experiment

THESIS = Path(__file__).parent.parent / "experiments" / "thesis.toml"


def _error(argv, capsys) -> str:
    """The one-line error of ``twmr argv`` (exit status 2)."""
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    return err


@pytest.mark.parametrize("command", ["tune", "compare-tuners"])
@pytest.mark.parametrize("flag, values, says", [
    ("--seeds", ["-1"], "--seeds: seeds[0] must be an integer >= 0, got -1"),
    ("--seeds", ["3", "3"], "--seeds: seeds lists 3 twice"),
    ("--controllers", ["foo"], "--controllers: controllers[0] must be one of "),
])
def test_a_bad_flag_value_is_blamed_on_the_flag_not_the_file(command, flag, values, says,
                                                             tmp_path, capsys):
    out = tmp_path / "out"
    err = _error([command, "--config", str(THESIS), "--out", str(out), flag, *values], capsys)
    assert f"twmr {command}: error: {says}" in err
    assert "thesis.toml" not in err
    assert not out.exists()


def test_a_bad_value_in_the_file_still_names_the_file(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('name = "bad"\nseeds = [-2]\n')
    err = _error(["tune", "--config", str(cfg), "--out", str(tmp_path / "out")], capsys)
    assert f"{cfg}: seeds[0] must be an integer >= 0, got -2" in err


def test_bench_with_a_missing_config_fails_naming_it(tmp_path, capsys):
    missing = tmp_path / "thesis_typo.toml"
    out = tmp_path / "bench"
    err = _error(["bench", "--config", str(missing), "--out", str(out), "--quick"], capsys)
    assert f"twmr bench: error: {missing}: no such experiment file" in err
    assert not out.exists()


def test_bench_without_config_uses_the_thesis_file_or_the_defaults(tmp_path, monkeypatch):
    monkeypatch.chdir(THESIS.parent.parent)
    assert bench._experiment(None) == load_experiment(THESIS)
    monkeypatch.chdir(tmp_path)  # outside the repository: no experiments/thesis.toml
    exp = bench._experiment(None)
    assert exp.source == "<dict>" and exp != load_experiment(THESIS)
    assert bench._experiment(str(THESIS)) == load_experiment(THESIS)
