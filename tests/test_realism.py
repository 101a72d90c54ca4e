"""Plant realism and robustness: seeded disturbances and noise, model mismatch, the Kanayama
baseline, and the Monte Carlo robustness table of ``twmr robustness`` (the actuator limits,
the DC motor and anti-windup are in test_actuators.py)."""

import math

import numpy as np
import pytest
from test_actuators import _on

from twmr_core import (
    DEFAULT_GAINS,
    THESIS_SCENARIOS,
    RobotParams,
    Scenario,
    evaluate_batch,
    simulate,
)
from twmr_core.disturbances import (
    DisturbanceSpec,
    band_limited,
    make_disturbance,
    measurement_noise,
    step,
)

# --------------------------------------------------------------------------------------------
# Disturbances, noise, model mismatch
# --------------------------------------------------------------------------------------------


def test_same_seed_same_disturbance_and_noise():
    n, dt = 2000, 1e-3

    def draw(seed):
        rng = np.random.default_rng(seed)
        return (band_limited(n, dt, rng, std=(30.0, 5.0), cutoff=2.0),
                measurement_noise(n, rng, std=(1e-3, 1e-3, 1e-3, 1e-2, 1e-2)),
                make_disturbance(DisturbanceSpec("random", std=(10.0, 1.0)), n, dt, rng))

    a, b, c = draw(11), draw(11), draw(12)
    for x, y, z in zip(a, b, c, strict=True):
        np.testing.assert_array_equal(x, y)
        assert not np.array_equal(x, z)
    assert a[0].shape == (2 * n + 1, 2) and a[1].shape == (n + 1, 5)


def test_band_limited_has_the_declared_std_and_bandwidth():
    n, dt = 400_000, 1e-3
    x = band_limited(n, dt, np.random.default_rng(3), std=(30.0, 5.0), cutoff=2.0)
    np.testing.assert_allclose(x.std(axis=0), [30.0, 5.0], rtol=0.15)
    # AR(1) on the half-step grid: lag-one correlation exp(-2 pi f_c dt / 2)
    r1 = np.corrcoef(x[:-1, 0], x[1:, 0])[0, 1]
    assert r1 == pytest.approx(math.exp(-2 * math.pi * 2.0 * dt / 2), abs=2e-3)


def test_band_limited_is_the_ar1_recursion_bit_for_bit():
    # the stored tuning draws depend on these exact doubles: the recursion written on array
    # rows, as the SPEC's filter reads, must give the same bits as the shipped one
    n, dt, cutoff, std = 300, 0.01, 2.0, np.array([30.0, 10.0])
    got = band_limited(n, dt, np.random.default_rng(7), std=tuple(std), cutoff=cutoff)
    w = np.random.default_rng(7).standard_normal((2 * n + 1, 2))
    a = np.exp(-2 * np.pi * cutoff * 0.5 * dt)
    want = np.empty_like(w)
    want[0] = w[0]
    for j in range(1, len(w)):
        want[j] = a * want[j - 1] + np.sqrt(1.0 - a * a) * w[j]
    assert got.tobytes() == (want * std[None, :]).tobytes()


def test_zero_disturbance_and_zero_noise_change_nothing():
    base = Scenario("eight", (1.0, 2.0, math.pi / 2), T=2.0)
    n = base.n
    quiet = Scenario("eight", (1.0, 2.0, math.pi / 2), T=2.0, disturbance=np.zeros((2 * n + 1, 2)),
                     noise=np.zeros((n + 1, 5)))
    a, b = simulate("afsmc", None, base), simulate("afsmc", None, quiet)
    np.testing.assert_array_equal(a.log, b.log)


def test_disturbance_and_noise_reach_the_plant_and_the_controller():
    base = Scenario("eight", (0.0, 0.0, 0.0), T=3.0)
    n = base.n
    rng = np.random.default_rng(5)
    pushed = Scenario("eight", (0.0, 0.0, 0.0), T=3.0,
                      disturbance=step(n, 1e-3, (200.0, 20.0), t0=1.0))
    noisy = Scenario("eight", (0.0, 0.0, 0.0), T=3.0,
                     noise=measurement_noise(n, rng, std=(0.01, 0.01, 0.01, 0.05, 0.05)))
    a = simulate("kanayama", None, base)
    b = simulate("kanayama", None, pushed)
    c = simulate("kanayama", None, noisy)
    k = int(1.0 / 1e-3)
    # identical up to the step; the RK4 step into t = 1 s sees it at its last stage
    np.testing.assert_array_equal(a.log[:k], b.log[:k])
    assert np.all(a.log[k + 1:, 4] != b.log[k + 1:, 4])
    assert c.metrics["chattering"] > 10 * a.metrics["chattering"]  # the law sees the noise
    # the metrics are of the true state: noise of 1 cm should not cost more than a few cm
    assert c.metrics["rms_e_pos"] < a.metrics["rms_e_pos"] + 0.03


def test_model_mismatch_changes_the_plant_only():
    sc = Scenario("eight", (1.0, 2.0, math.pi / 2), T=3.0)
    same = simulate("afsmc", None, _on(sc, RobotParams()))
    ref = simulate("afsmc", None, sc)
    np.testing.assert_array_equal(same.log, ref.log)
    heavy = simulate("afsmc", None, _on(sc, RobotParams(m=156.0, I=19.6, d=0.05)))
    assert not np.array_equal(heavy.log[1:, 1:6], ref.log[1:, 1:6])
    assert heavy.params["plant"]["m"] == 156.0 and heavy.params["nominal"]["m"] == 120.0
    # the batch evaluator sees the same plant (the reference kernel: this run is chaotic enough
    # that the fast kernel's rounding moves its ITAE by ~3e-7; see test_fast)
    met = evaluate_batch("afsmc", [DEFAULT_GAINS["afsmc"]],
                         [_on(sc, RobotParams(m=156.0, I=19.6, d=0.05))], kernel="plain")
    assert met[0, 0, 7] == pytest.approx(heavy.metrics["itae"], rel=1e-12)


# --------------------------------------------------------------------------------------------
# The Kanayama et al. (1990) baseline
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sc", THESIS_SCENARIOS, ids=lambda sc: sc.name)
def test_kanayama_converges_on_the_thesis_scenarios(sc):
    res = simulate("kanayama", DEFAULT_GAINS["kanayama"], sc)
    e = res.column("e_pos")
    assert not res.diverged
    assert res.metrics["final_e_pos"] < 0.02
    assert e[-500:].max() < 0.05       # and stays close over the last 0.5 s
    assert res.metrics["guard_count"] == 0


def test_kanayama_law_is_the_textbook_formula():
    gains = DEFAULT_GAINS["kanayama"]
    kx, ky, kth = gains[:3]
    df = simulate("kanayama", gains, Scenario("eight", (1.0, 2.0, math.pi / 2), T=1.0)).to_pandas()
    v_c = df.v_ref * np.cos(df.e_theta) + kx * df.x_e
    w_c = df.omega_ref + df.v_ref * (ky * df.y_e + kth * np.sin(df.e_theta))
    np.testing.assert_allclose(df.v_c, v_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(df.omega_c, w_c, rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Monte Carlo robustness (twmr robustness)
# --------------------------------------------------------------------------------------------

TINY = {
    "name": "tiny", "controllers": ["afsmc", "kanayama"], "seeds": [1, 2],
    "scenarios": [{"trajectory": "line", "q0": [0.5, -0.5, 0.0], "T": 1.0},
                  {"trajectory": "eight", "q0": [1.0, 2.0, math.pi / 2], "T": 1.0}],
    "uncertainty": {"m": [0.7, 1.3], "I": [0.7, 1.3], "d": [0.0, 0.1]},
}


def _results(tmp_path, config=TINY):
    """A results folder as `twmr tune` leaves it: runs.parquet with the config in its metadata
    (here the genes are the default gains and a 10 % variation, not a GA's)."""
    import pandas as pd

    from pipeline.config import experiment_from_dict
    from pipeline.storage import provenance, write_table
    from pipeline.tables import run_id
    from twmr_core import GENE_NAMES

    exp = experiment_from_dict(config)
    rows = []
    for c in exp.controllers:
        for s in exp.seeds:
            genes = np.asarray(DEFAULT_GAINS[c]) * (1.0 + 0.1 * (s - 1))
            rows.append({"run_id": run_id(c, s), "controller": c, "seed": s,
                         **dict(zip(GENE_NAMES[c], genes, strict=True))})
    folder = tmp_path / exp.name
    write_table(pd.DataFrame(rows), folder / "runs.parquet", provenance(exp.to_dict()))
    return folder


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from pipeline.robustness import load_runs, study

    exp, runs = load_runs(_results(tmp_path_factory.mktemp("rob")))
    return exp, runs, study(exp, runs, draws=3, seed=4, n_jobs=1, chunk=2)


def test_robustness_table_layout(tiny):
    exp, runs, tab = tiny
    assert len(tab) == len(runs) * 2 * 2 * 3 * len(exp.scenarios)
    assert not tab.duplicated(["run_id", "saturation", "disturbed", "draw", "scenario"]).any()
    np.testing.assert_array_equal(tab.success, (tab.final_e_pos < 0.05) & ~tab.diverged)
    assert tab.groupby("controller").is_best.sum().eq(len(exp.scenarios) * 12).all()
    # a draw's robot is the same under every condition and every run
    assert (tab.groupby("draw")[["m", "I", "d"]].nunique() == 1).all().all()
    assert tab.m.between(0.7 * 120, 1.3 * 120).all() and tab.d.between(0.0, 0.1).all()
    # the saturated conditions saturate, the ideal ones never do
    assert (tab.saturated_samples[~tab.saturation] == 0).all()
    assert (tab.saturated_samples[tab.saturation] > 0).mean() > 0.9
    # the registry's dtypes: flags bool, counts int64
    for c in ("diverged", "success", "is_best", "saturation", "disturbed"):
        assert tab[c].dtype == bool, c
    for c in ("saturated_samples", "guard_count", "n_samples", "draw", "seed"):
        assert tab[c].dtype == np.int64, c


def test_robustness_rows_match_a_direct_simulation(tiny):
    exp, runs, tab = tiny
    row = tab[(tab.controller == "kanayama") & (tab.run_id == "kanayama-s2") & tab.saturation
              & ~tab.disturbed & (tab.draw == 2) & (tab.scenario_index == 1)].iloc[0]
    genes = runs.set_index("run_id").loc["kanayama-s2", ["kx", "ky", "ktheta", "kp1", "ki1", "kd1",
                                                         "kp2", "ki2", "kd2"]].to_numpy(float)
    plant = RobotParams(m=row.m, I=row.I, d=row.d, saturation=True)
    sc = exp.scenarios[1]
    res = simulate("kanayama", genes, Scenario(sc.trajectory, sc.q0, T=sc.T, plant=plant),
                   nominal=exp.nominal, options=exp.options)
    assert row.itae == pytest.approx(res.metrics["itae"], rel=1e-12)
    assert row.max_abs_tau == pytest.approx(res.metrics["max_abs_tau"], rel=1e-12)


def test_runs_without_a_run_id_column_get_the_tune_run_id(tmp_path):
    import pandas as pd

    from pipeline.robustness import load_runs
    from pipeline.storage import read_meta, write_table
    from pipeline.tables import run_id

    folder = _results(tmp_path)
    runs = pd.read_parquet(folder / "runs.parquet")
    write_table(runs.drop(columns=["run_id"]), folder / "runs.parquet",
                read_meta(folder / "runs.parquet"))
    _, loaded = load_runs(folder)
    assert loaded.run_id.tolist() == [run_id(c, s) for c, s in zip(runs.controller, runs.seed,
                                                                   strict=True)]
    assert loaded.run_id.tolist() == runs.run_id.tolist()


def test_robustness_same_seed_same_table(tiny):
    from pipeline.robustness import study

    exp, runs, tab = tiny
    again = study(exp, runs, draws=3, seed=4, n_jobs=2, backend="threading", chunk=1)
    import pandas as pd

    pd.testing.assert_frame_equal(tab, again)
    other = study(exp, runs, draws=3, seed=5, n_jobs=1)
    assert not np.allclose(other.m, tab.m)
    # the first draws of a larger study are the same robots (pipeline.uncertainty draws every
    # plant before any signal, so only the undisturbed rows repeat exactly)
    more = study(exp, runs, draws=4, seed=4, n_jobs=1, only_best=True)
    first = more[(more.draw < 3) & ~more.disturbed].reset_index(drop=True)
    pd.testing.assert_frame_equal(first, tab[tab.is_best & ~tab.disturbed].reset_index(drop=True))


def test_robustness_on_dask_gives_the_same_table(tiny):
    """One Dask task per block of draws; the table does not depend on where they ran."""
    distributed = pytest.importorskip("dask.distributed")
    import pandas as pd

    from pipeline.robustness import study

    exp, runs, tab = tiny
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        on_dask = study(exp, runs, draws=3, seed=4, n_jobs=2, backend="dask", chunk=1,
                        scheduler=cluster.scheduler_address)
    pd.testing.assert_frame_equal(tab, on_dask)


def test_robustness_disturbed_condition_uses_the_study_disturbance(tiny):
    exp, runs, tab = tiny
    key = ["run_id", "saturation", "draw", "scenario_index"]
    quiet = tab[~tab.disturbed].set_index(key).sort_index()
    loud = tab[tab.disturbed].set_index(key).sort_index()
    assert (quiet.itae != loud.itae).mean() > 0.9
    # the disturbance costs tracking on average, not never
    assert (loud.rms_e_pos - quiet.rms_e_pos).median() != 0


def test_robustness_cli_writes_parquet_with_provenance(tmp_path, capsys):
    import pandas as pd

    from pipeline.cli import main
    from pipeline.storage import read_meta

    folder = _results(tmp_path)
    assert main(["robustness", "--results", str(folder), "--draws", "2", "--seed", "9",
                 "--n-jobs", "1", "--runs", "best"]) == 0
    tab = pd.read_parquet(folder / "robustness.parquet")
    assert len(tab) == 2 * 2 * 2 * 2 * 2 and tab.is_best.all()
    meta = read_meta(folder / "robustness.parquet")
    assert meta["robustness"]["seed"] == 9 and meta["robustness"]["draws"] == 2
    assert meta["config"]["name"] == "tiny"
    assert meta["robustness"]["disturbed_condition"]["disturbance"]["kind"] == "random"
    assert "success_rate" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "needle"), [
    (["--draws", "0"], "--draws"),
    (["--seed", "-1"], "--seed"),
    (["--success-tol", "nan"], "--success-tol"),
    (["--stress", "/nonexistent.toml"], "no such stress file"),
])
def test_robustness_bad_input_one_line_no_file(tmp_path, capsys, argv, needle):
    from pipeline.cli import main

    folder = _results(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(["robustness", "--results", str(folder), *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err
    assert not (folder / "robustness.parquet").exists()


def test_robustness_missing_results_folder(tmp_path, capsys):
    from pipeline.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["robustness", "--results", str(tmp_path / "nope")])
    assert exc.value.code == 2 and "no such results folder" in capsys.readouterr().err


def test_robustness_stress_file_replaces_the_uncertainty(tmp_path):
    from pipeline.robustness import apply_stress, load_runs

    exp, _ = load_runs(_results(tmp_path))
    f = tmp_path / "stress.toml"
    f.write_text('[uncertainty]\nm = [1.5, 1.6]\n[disturbance]\nkind = "step"\n'
                 'amplitude = [50.0, 5.0]\n')
    s = apply_stress(exp, f)
    assert s.uncertainty.m == (1.5, 1.6) and s.disturbance.kind == "step"
    assert s.scenarios == exp.scenarios and s.controllers == exp.controllers
    f.write_text("[ga]\npopulation = 3\n")
    from pipeline.errors import UserError

    with pytest.raises(UserError, match="unknown key ga"):
        apply_stress(exp, f)


# --------------------------------------------------------------------------------------------
# Robust fitness, end to end: twmr tune on a tiny config, then the numbers rebuilt by hand
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["mean", "worst"])
def test_robust_fitness_end_to_end(tmp_path, mode):
    import pandas as pd

    from pipeline.cli import main
    from pipeline.robustness import load_runs
    from twmr_core import GENE_NAMES

    cfg = tmp_path / "tinyrob.toml"
    cfg.write_text(f"""
name = "tinyrob"
controllers = ["kanayama"]
seeds = [3]
[[scenarios]]
trajectory = "line"
q0 = [0.5, -0.5, 0.0]
T = 0.5
[[scenarios]]
trajectory = "eight"
q0 = [0.0, 0.3, 0.0]
T = 0.5
[robot.plant]
saturation = true
[controller]
anti_windup = "clamp"
[ga]
population = 4
generations = 2
[fitness]
robust = "{mode}"
draws = 3
draw_seed = 7
[uncertainty]
m = [0.5, 1.5]
d = [0.0, 0.2]
""")
    assert main(["tune", "--config", str(cfg), "--out", str(tmp_path / "res"), "--n-jobs", "1",
                 "--no-progress"]) == 0
    exp, runs = load_runs(tmp_path / "res" / "tinyrob")
    assert exp.fitness.robust == mode and exp.plant.saturation
    genes = runs.loc[0, list(GENE_NAMES["kanayama"])].to_numpy(float)

    # rebuild the draws independently: one uniform (draws, 6) call, then scale the nominal
    rng = np.random.default_rng(7)
    u = exp.uncertainty
    lo, hi = np.array([u.m, u.I, u.d, u.r, u.L, u.disturbance]).T
    x = rng.uniform(lo, hi, size=(3, 6))
    per_draw = []
    for fm, fi, d, fr, fl, _ in x:
        plant = RobotParams(m=120 * fm, I=15.0656 * fi, d=d, r=0.135 * fr, L=0.33 * fl,
                            saturation=True)
        itae = [simulate("kanayama", genes, Scenario(s.trajectory, s.q0, T=s.T, plant=plant),
                         options=exp.options).metrics["itae"] for s in exp.scenarios]
        per_draw.append(sum(itae))
    expect = np.mean(per_draw) if mode == "mean" else np.max(per_draw)
    assert runs.loc[0, "best_fitness"] == pytest.approx(expect, rel=1e-12)
    # and it is a different number from the nominal plant's fitness
    nominal = sum(simulate("kanayama", genes, Scenario(s.trajectory, s.q0, T=s.T,
                                                         plant=exp.plant),
                           options=exp.options).metrics["itae"] for s in exp.scenarios)
    assert abs(nominal - expect) > 1e-6 * expect
    # twmr robustness scores the run with the same robust fitness
    from pipeline.robustness import nominal_fitness

    assert nominal_fitness(exp, "kanayama", genes[None, :])[0] == pytest.approx(expect, rel=1e-12)
    ev = pd.read_parquet(tmp_path / "res" / "tinyrob" / "evaluations.parquet")
    assert ev.fitness.min() == pytest.approx(runs.loc[0, "best_fitness"], rel=1e-12)


# --------------------------------------------------------------------------------------------
# The robustness section of the report
# --------------------------------------------------------------------------------------------


def test_robustness_section_writes_figures_tables_and_claims(tmp_path):
    from pipeline.cli import main
    from pipeline.report.markdown import Document
    from pipeline.report.sections.robustness import section_robustness

    folder = _results(tmp_path, {**TINY, "controllers": ["afsmc", "smc", "kanayama"]})
    assert main(["robustness", "--results", str(folder), "--draws", "3", "--n-jobs", "1"]) == 0
    out = tmp_path / "report"
    part = section_robustness(tmp_path, out)
    assert not (out / "tables").exists()  # the section writes no table: the build does
    Document(out).add(part)
    md = part.text
    assert "### Experiment `tiny`" in md
    for claim in ("*Robust to uncertainty*", "*Robust to disturbances*", "*Better than SMC*"):
        assert sum(line.startswith(f"- {claim}") for line in md.splitlines()) == 1
    pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert pngs == ["robustness_tiny_max_tau.png", "robustness_tiny_rms_e_pos.png",
                    "robustness_tiny_success.png"]
    for p in (out / "figures").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
        assert f"]({p.relative_to(out).as_posix()})" in md
    import pandas as pd

    summ = pd.read_csv(out / "tables" / "robustness_tiny_summary.csv")
    assert len(summ) == 3 * 4 and summ.success_rate.between(0, 1).all()
    # every Markdown table row has as many cells as the header (no stray '|')
    rows = [line for line in md.splitlines() if line.startswith("| ")]
    ncell = {len(line.replace("\\|", "").split("|")) for line in rows}
    assert len(ncell) == 1
    # the section names its figures: the report lists them without looking in the folder
    assert sorted(p.name for p in part.figures) == pngs
    empty = section_robustness(tmp_path / "empty", out)
    assert empty.text.startswith("No robustness results") and empty.figures == ()


def _fake_best(afsmc_ok, smc_ok, afsmc_err, smc_err, n=20):
    import pandas as pd

    rows = []
    for c, ok, err in (("afsmc", afsmc_ok, afsmc_err), ("smc", smc_ok, smc_err)):
        for sat in (False, True):
            for dist_on in (False, True):
                for k in range(n):
                    rows.append({"controller": c, "saturation": sat, "disturbed": dist_on,
                                 "draw": k, "scenario_index": 0, "success": k < ok * n,
                                 "diverged": False, "rms_e_pos": err * (1 + 0.01 * k)})
    return pd.DataFrame(rows)


def test_claim_verdicts_follow_the_stated_criteria():
    from pipeline.report.sections.robustness import claims

    good = claims(_fake_best(1.0, 0.5, 0.1, 0.2), 20.45)
    assert all("**supported**" in s and "not supported" not in s for s in good)
    bad = claims(_fake_best(0.5, 0.9, 0.3, 0.2), 20.45)
    assert all("**not supported**" in s for s in bad)
    assert "50.0 %" in bad[0]              # the rate, unrounded
    assert "it already misses the bar" in bad[1]
