"""`twmr export` and `twmr simulate --gains-from`: the chosen gains written in every format,
read back bit for bit, and replayed to the tune's own metrics and trajectories bit for bit;
the ROS 2 parameter file's structure; bad input (one line, exit 2, nothing written)."""

from __future__ import annotations

import contextlib
import json
import math
import re
import shutil

import numpy as np
import pandas as pd
import pytest
import yaml
from test_tune import TINY

from pipeline import cli
from pipeline.config import load_experiment
from pipeline.export import export_document, read_document
from pipeline.lock import experiment_lock
from pipeline.replay import replay
from pipeline.tune import summary, tune_experiment
from twmr_core.params import GENE_NAMES

# the tiny experiment of test_tune, with a random disturbance, measurement noise, a torque limit
# and command limits: what a replay must reproduce, scenario by scenario
CONFIG = TINY + """
[robot.plant]
saturation = true
tau_max = 30.0
[controller]
anti_windup = "clamp"
den_eps = 0.01
cmd_v_max = 1.5
cmd_omega_max = 3.0
adapt_freeze = true
beta_min = -50.0
[disturbance]
kind = "random"
std = [20.0, 5.0]
cutoff = 2.0
[noise]
std = [0.001, 0.001, 0.001, 0.0, 0.0]
"""
FORMATS = {"json": ".json", "yaml": ".yaml", "ros2": ".yaml"}


def _run(argv, capsys):
    try:
        rc = cli.main(argv)
    except SystemExit as exc:
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    d = tmp_path_factory.mktemp("export")
    cfg = d / "tiny.toml"
    cfg.write_text(CONFIG)
    result = tune_experiment(load_experiment(cfg), d / "results", n_jobs=1, progress=False)
    folder = d / "results" / "tiny"
    tables = {t: pd.read_parquet(folder / f"{t}.parquet")
              for t in ("runs", "metrics", "trajectories")}
    return cfg, folder, tables, summary(result)


def _chosen(tables, controller):
    runs = tables["runs"]
    return runs[(runs.controller == controller) & runs.chosen].iloc[0]


def _bits(x) -> bytes:
    return np.float64(x).tobytes()


def _assert_metrics_equal(line: dict, row: pd.Series) -> None:
    """A replay's JSON metrics against a metrics.parquet row, bit for bit (NaN: null)."""
    for k, v in line.items():
        if k in ("scenario", "controller", "run_id"):
            assert v == row[k], k
        elif v is None:
            assert math.isnan(row[k]), k
        else:
            assert _bits(v) == _bits(row[k]), (k, v, row[k])


def _export(capsys, folder, fmt, out, *extra):
    rc, _, err = _run(["export", "--results", str(folder), "--format", fmt, "--out", str(out),
                       *extra], capsys)
    assert rc == 0, err
    return out


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_exported_gains_replay_to_the_tables_bit_for_bit(tuned, tmp_path, capsys, fmt):
    cfg, folder, tables, _ = tuned
    out = _export(capsys, folder, fmt, tmp_path / f"gains{FORMATS[fmt]}")
    doc = read_document(out)
    assert doc == export_document(folder)  # every value read back as written (inf included)
    for c in ("afsmc", "smc"):
        run = _chosen(tables, c)
        assert doc["controllers"][c]["run_id"] == run.run_id
        assert [_bits(doc["controllers"][c]["gains"][g]) for g in GENE_NAMES[c]] == [
            _bits(run[g]) for g in GENE_NAMES[c]]
        traj = tmp_path / f"{c}.parquet"
        rc, stdout, err = _run(["simulate", "--config", str(cfg), "--gains-from", str(out),
                                "--controller", c, "--out", str(traj)], capsys)
        assert rc == 0, err
        assert "warning" not in err  # the same experiment: the same options
        lines = [json.loads(x) for x in stdout.splitlines()]
        met = tables["metrics"][tables["metrics"].run_id == run.run_id].reset_index(drop=True)
        assert [x["scenario"] for x in lines] == list(met.scenario)
        for line, (_, row) in zip(lines, met.iterrows(), strict=True):
            _assert_metrics_equal(line, row)
        want = tables["trajectories"][tables["trajectories"].run_id == run.run_id]
        pd.testing.assert_frame_equal(pd.read_parquet(traj), want.reset_index(drop=True),
                                      check_exact=True)


def _replay_hint(path) -> str:
    """The header's replay command, its comment lines joined."""
    head = [x[1:].strip() for x in path.read_text().splitlines() if x.startswith("#")]
    text = " ".join(head)
    return text[text.index("Replay: ") + len("Replay: "):]


@pytest.mark.parametrize("controllers", [["afsmc"], ["afsmc", "smc"]])
def test_the_header_replay_command_runs_as_written(tuned, tmp_path, capsys, controllers):
    cfg, folder, _, _ = tuned
    out = _export(capsys, folder, "yaml", tmp_path / "gains.yaml", "--controller", *controllers)
    hint = _replay_hint(out)
    argv = hint.replace("EXPERIMENT.toml", str(cfg)).replace("THIS_FILE", str(out)).split()
    assert argv[:2] == ["twmr", "simulate"]
    if len(controllers) > 1:  # a choice to make: the hint lists it, one of them runs
        assert argv[-1] == "{afsmc,smc}"
        argv[-1] = "smc"
    rc, stdout, err = _run([*argv[1:], "--scenario", "0"], capsys)
    assert rc == 0, err
    assert json.loads(stdout.splitlines()[0])["controller"] == controllers[-1]


def test_a_results_folder_replays_one_scenario_on_its_own_experiment(tuned, capsys):
    _, folder, tables, _ = tuned
    run = _chosen(tables, "smc")
    rc, stdout, err = _run(["simulate", "--gains-from", str(folder), "--controller", "smc",
                            "--scenario", "1"], capsys)
    assert rc == 0, err
    (line,) = [json.loads(x) for x in stdout.splitlines()]
    met = tables["metrics"]
    row = met[met.run_id == run.run_id].iloc[1]  # the second scenario, its own random signals
    _assert_metrics_equal(line, row)


def test_a_robot_override_replays_on_the_changed_robot(tuned, tmp_path, capsys):
    cfg, folder, tables, _ = tuned
    out = _export(capsys, folder, "yaml", tmp_path / "g.yaml", "--controller", "afsmc")
    rc, stdout, err = _run(["simulate", "--config", str(cfg), "--gains-from", str(out),
                            "--robot-L", "0.25", "--scenario", "0"], capsys)
    assert rc == 0, err
    (line,) = [json.loads(x) for x in stdout.splitlines()]
    exp = load_experiment(cfg)
    robot = exp.to_dict()["robot"]
    robot["nominal"]["L"] = robot["plant"]["L"] = 0.25
    gains = read_document(out)["controllers"]["afsmc"]["gains"]
    _, (sim,) = replay(exp.with_overrides(robot=robot), "afsmc",
                       [gains[g] for g in GENE_NAMES["afsmc"]], 0)
    assert _bits(line["itae"]) == _bits(sim.metrics["itae"])
    row = tables["metrics"][tables["metrics"].run_id == _chosen(tables, "afsmc").run_id].iloc[0]
    assert line["itae"] != row["itae"]  # the robot did change


def test_a_replay_under_other_controller_options_says_which(tuned, tmp_path, capsys):
    _, folder, _, _ = tuned
    out = _export(capsys, folder, "json", tmp_path / "g.json", "--controller", "smc")
    other = tmp_path / "other.toml"
    other.write_text(CONFIG.replace("den_eps = 0.01", "den_eps = 0.02"))
    rc, stdout, err = _run(["simulate", "--config", str(other), "--gains-from", str(out),
                            "--scenario", "0"], capsys)
    assert rc == 0 and len(stdout.splitlines()) == 1
    (warning,) = err.strip().splitlines()
    assert "den_eps = 0.02 (tuned with 0.01)" in warning and "alpha" not in warning


def _leaves(tree, path=""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, f"{path}.{k}" if path else k)
    else:
        yield path, tree


def test_the_ros2_file_is_a_parameter_file(tuned, tmp_path, capsys):
    _, folder, _, _ = tuned
    out = _export(capsys, folder, "ros2", tmp_path / "p.yaml", "--node", "/robot/tracker")
    text = out.read_text()
    tree = yaml.safe_load(text)
    assert list(tree) == ["/robot/tracker"] and list(tree["/robot/tracker"]) == [
        "ros__parameters"]
    params = dict(_leaves(tree["/robot/tracker"]["ros__parameters"]))
    for name, value in params.items():
        assert re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*", name), name
        assert value is not None, name
        if isinstance(value, list):  # ROS 2 arrays: flat, non-empty, of one type
            assert value and all(type(v) is float for v in value), name
    assert isinstance(params["controllers.afsmc.gains.lambda1"], float)
    assert params["controller_options.den_eps"] == 0.01
    assert params["controller_options.cmd_v_max"] == 1.5
    assert params["plant.tau_max"] == 30.0 and params["plant.saturation"] is True
    assert params["controller_options.adapt_freeze"] is True
    assert params["controller_options.beta_min"] == -50.0
    assert "controller_options.beta_max" not in params  # off: +inf, left out as the config does
    assert params["controller_options.membership.sigma1.a"][0] == -math.inf
    assert "-.inf" in text  # the spelling the ROS 2 parser reads as a double
    assert re.search(r'config_hash: "[0-9a-f]{12}"', text)  # quoted: never read as a number


def test_the_json_file_is_strict_json(tuned, tmp_path, capsys):
    _, folder, _, _ = tuned
    out = _export(capsys, folder, "json", tmp_path / "g.json")

    def refuse(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    raw = json.loads(out.read_text(), parse_constant=refuse)
    assert raw["controller_options"]["membership"]["sigma2"]["c"][-1] == "inf"


def test_printed_without_out(tuned, capsys):
    _, folder, tables, _ = tuned
    rc, stdout, _ = _run(["export", "--results", str(folder), "--format", "yaml",
                          "--controller", "smc"], capsys)
    assert rc == 0
    doc = yaml.safe_load(stdout)
    assert list(doc["controllers"]) == ["smc"]
    assert doc["controllers"]["smc"]["seed"] == int(_chosen(tables, "smc").seed)


def test_the_tune_summary_prints_the_chosen_gains_at_full_precision(tuned):
    _, _, tables, text = tuned
    for c in ("afsmc", "smc"):
        line = next(x for x in text.splitlines() if x.startswith(f"  {c} (seed"))
        printed = dict(kv.split("=") for kv in line.split(": ", 1)[1].split(", "))
        run = _chosen(tables, c)
        assert [_bits(float(printed[g])) for g in GENE_NAMES[c]] == [
            _bits(run[g]) for g in GENE_NAMES[c]]


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def unfinished(tmp_path_factory):
    d = tmp_path_factory.mktemp("stopped")
    cfg = d / "tiny.toml"
    cfg.write_text(CONFIG)
    tune_experiment(load_experiment(cfg), d / "results", n_jobs=1, progress=False,
                    stop_after=0)
    return d / "results" / "tiny"


def _one_line_refusal(capsys, argv, out_dir, needle):
    before = sorted(p.name for p in out_dir.iterdir())
    rc, stdout, err = _run(argv, capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and needle in lines[0], err
    assert "Traceback" not in err and stdout == ""
    assert sorted(p.name for p in out_dir.iterdir()) == before  # nothing written


@pytest.mark.parametrize("case, needle", [
    ("missing", "no such results folder"),
    ("empty", "no such file"),
    ("controller", "holds no run of 'kanayama'"),
    ("unfinished", "unfinished run"),
    ("suffix", "writes .yaml or .yml"),
    ("node", "a node name is for --format ros2"),
    ("bad_node", "ROS 2 node name"),
    ("into_results", "inside the results folder"),
])
def test_export_refuses_bad_input(tuned, unfinished, tmp_path, capsys, case, needle):
    _, folder, _, _ = tuned
    results, fmt, extra, out = folder, "ros2", [], tmp_path / "p.yaml"
    if case == "missing":
        results = tmp_path / "nowhere"
    elif case == "empty":
        results = tmp_path / "empty"
        results.mkdir()
    elif case == "controller":
        extra = ["--controller", "kanayama"]
    elif case == "unfinished":
        results = unfinished
    elif case == "suffix":
        out = tmp_path / "p.json"
    elif case == "node":
        fmt, extra, out = "json", ["--node", "tracker"], tmp_path / "p.json"
    elif case == "bad_node":
        extra = ["--node", "9 lives"]
    elif case == "into_results":  # its manifest.json (a link the tune owns) or any new file
        results = tmp_path / "results" / "tiny"
        shutil.copytree(folder, results, symlinks=True)
        fmt, out = "json", results / "manifest.json"
    _one_line_refusal(capsys, ["export", "--results", str(results), "--format", fmt,
                               "--out", str(out), *extra], tmp_path, needle)
    if case == "into_results":
        assert out.is_symlink()


def test_export_refuses_a_folder_a_tune_is_writing(tuned, tmp_path, capsys):
    _, folder, _, _ = tuned
    copy = tmp_path / "results" / "tiny"
    shutil.copytree(folder, copy, symlinks=True)
    with experiment_lock(copy, "tune"):
        _one_line_refusal(capsys, ["export", "--results", str(copy), "--format", "json",
                                   "--out", str(tmp_path / "g.json")], tmp_path,
                          "is being written by twmr tune")
    for holder in ("robustness", None):  # a study adds a table; no writer at all
        with experiment_lock(copy, holder) if holder else contextlib.nullcontext():
            rc, _, err = _run(["export", "--results", str(copy), "--format", "json",
                               "--out", str(tmp_path / "g.json")], capsys)
        assert rc == 0, err


@pytest.mark.parametrize("case, needle", [
    ("no_config", "need --config"),
    ("not_export", "not a twmr export"),
    ("two", "give --controller"),
    ("absent", "holds the gains of afsmc only"),
    ("both", "--gains and --gains-from"),
    ("scenario_flag", "--trajectory: with --config"),
    ("scenario", "has no such scenario"),
    ("bad_gain", "is not a number"),
])
def test_replay_refuses_bad_input(tuned, tmp_path, capsys, case, needle):
    cfg, folder, _, _ = tuned
    both = _export(capsys, folder, "yaml", tmp_path / "both.yaml")
    one = _export(capsys, folder, "json", tmp_path / "one.json", "--controller", "afsmc")
    argv = ["simulate", "--config", str(cfg), "--gains-from", str(both), "--controller", "smc"]
    if case == "no_config":
        argv = ["simulate", "--gains-from", str(one)]
    elif case == "not_export":
        other = tmp_path / "other.yaml"
        other.write_text("a: 1\n")
        argv[4] = str(other)
    elif case == "two":
        argv = argv[:5]
    elif case == "absent":
        argv[4] = str(one)
    elif case == "both":
        argv += ["--gains"] + ["1"] * 11
    elif case == "scenario_flag":
        argv += ["--trajectory", "line"]
    elif case == "scenario":
        argv += ["--scenario", "7"]
    elif case == "bad_gain":
        doc = json.loads(one.read_text())
        doc["controllers"]["afsmc"]["gains"]["kp1"] = "fast"
        one.write_text(json.dumps(doc))
        argv = ["simulate", "--config", str(cfg), "--gains-from", str(one)]
    out = tmp_path / "run.parquet"
    _one_line_refusal(capsys, argv + ["--out", str(out)], tmp_path, needle)
