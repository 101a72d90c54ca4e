"""The fast SIMD batch kernel (kernels.fast) against the reference step loop (reference._run).

Only agreement is tested here, never speed (that is `twmr bench`).

Agreement is to rounding, not bit for bit: the fast kernel uses polynomial sine, cosine and
exponential, trigonometric identities, reciprocals and FMA, each within about an ulp. Where a
closed loop is well-conditioned that moves no metric by more than ~1e-11. Where it is chaotic (a
random gain vector often makes the discrete loop chaotic), a one-ulp change of anything moves
the metrics by far more than 1e-9 in the reference kernel itself, so no re-implementation could
match it there. The random-gain tests therefore first measure each run's conditioning with the
reference kernel alone (gains changed by one ulp) and require 1e-9 agreement on every run that
is well-conditioned.
"""

import math
import os

import numpy as np
import pytest
from conftest import random_gains

from twmr_core import THESIS_SCENARIOS, Scenario, evaluate_batch, pack_scenarios
from twmr_core.batch import run_fast
from twmr_core.disturbances import sinusoid, step
from twmr_core.kernels import blocks, fast, libm
from twmr_core.metrics import METRIC_NAMES
from twmr_core.params import DEFAULT_GAINS, G_LAM1, TABLE_4_1, ControllerOptions, RobotParams

RTOL = 1e-9
ATOL = 1e-12  # [m, rad, ...]: a physically negligible floor for metrics that converge to 0
IDX = {name: j for j, name in enumerate(METRIC_NAMES)}


def mismatch(a, b, rtol=RTOL, atol=ATOL):
    """Boolean array: where a and b differ by more than rtol (relative) + atol; NaN == NaN."""
    with np.errstate(invalid="ignore"):
        close = np.abs(a - b) <= atol + rtol * np.maximum(np.abs(a), np.abs(b))
    return ~(close | (np.isnan(a) & np.isnan(b)) | (a == b))


def assert_agree(fast_out, plain_out, rtol=RTOL):
    bad = mismatch(fast_out, plain_out, rtol)
    if bad.any():
        i, s, m = np.argwhere(bad)[0]
        raise AssertionError(f"{bad.sum()} metric values differ, first: individual {i}, "
                             f"scenario {s}, {METRIC_NAMES[m]}: fast {fast_out[i, s, m]!r} "
                             f"vs plain {plain_out[i, s, m]!r}")


def conditioned(controller, gains, scenarios, plain, **kw):
    """(n_ind, n_scen) mask of the runs whose reference metrics move by less than 1e-11 when
    every gain changes by one ulp."""
    nudged = evaluate_batch(controller, gains * (1.0 + 2.0**-52), scenarios, kernel="plain", **kw)
    return ~mismatch(plain, nudged, rtol=1e-11).any(axis=2)


@pytest.mark.parametrize("controller", ["afsmc", "smc", "kanayama"])
def test_default_gains_on_the_thesis_scenarios(controller):
    g = np.array([DEFAULT_GAINS[controller]])
    fast_out = evaluate_batch(controller, g, THESIS_SCENARIOS, kernel="fast")
    plain_out = evaluate_batch(controller, g, THESIS_SCENARIOS, kernel="plain")
    assert_agree(fast_out, plain_out)
    if controller == "smc":  # Table 5.1 diverges on both q0 = [., ., pi/2] cases (a finding)
        assert fast_out[0, :, IDX["diverged"]].tolist() == [0.0, 1.0, 0.0, 1.0]


def test_spec_check_value():
    sc = [Scenario("eight", (1.0, 2.0, math.pi / 2))]
    m = evaluate_batch("afsmc", [DEFAULT_GAINS["afsmc"]], sc, kernel="fast")[0, 0]
    assert m[IDX["n_samples"]] == 5001
    assert m[IDX["itae"]] == pytest.approx(3.85258152, rel=1e-6)
    assert m[IDX["rms_e_pos"]] == pytest.approx(0.70918380, rel=1e-6)
    assert m[IDX["rms_e_x"]] == pytest.approx(0.46091119, rel=1e-6)
    assert m[IDX["rms_e_theta"]] == pytest.approx(0.95339665, rel=1e-6)
    assert m[IDX["final_e_pos"]] == pytest.approx(0.01196182, rel=1e-6)


@pytest.mark.parametrize("controller,seed", [("afsmc", 1), ("smc", 2), ("kanayama", 3)])
def test_random_gains_in_the_ga_bounds(controller, seed):
    gains = random_gains(controller, 40, seed)
    plain = evaluate_batch(controller, gains, THESIS_SCENARIOS, kernel="plain")
    fast_out = evaluate_batch(controller, gains, THESIS_SCENARIOS, kernel="fast")
    good = conditioned(controller, gains, THESIS_SCENARIOS, plain)
    assert good.mean() > 0.5  # the filter keeps most runs ...
    assert_agree(fast_out[good][:, None], plain[good][:, None])
    diverged = plain[..., IDX["diverged"]] == 1.0
    if controller == "smc":  # ... and many diverging ones (random AFSMC ones are all chaotic)
        assert (good & diverged).sum() > 40
    # every run, chaotic or not, is a well-formed result
    fdiv = fast_out[..., IDX["diverged"]] == 1.0
    assert np.all(fast_out[fdiv][:, IDX["itae"]] == 1e12)
    assert np.all(np.isfinite(fast_out[~fdiv][:, IDX["itae"]]))
    n_samples = fast_out[..., IDX["n_samples"]]
    assert np.all((n_samples >= 1) & (n_samples <= 5001))
    assert np.all(fast_out[~fdiv][:, IDX["n_samples"]] == 5001)


@pytest.mark.parametrize("anti_windup", ["none", "clamp", "backcalc"])
def test_saturation_and_anti_windup(anti_windup):
    plant = RobotParams(saturation=True)
    opts = ControllerOptions(anti_windup=anti_windup)
    gains = np.vstack([DEFAULT_GAINS["afsmc"], random_gains("afsmc", 15, 4)])
    kw = {"nominal": plant, "options": opts}
    plain = evaluate_batch("afsmc", gains, THESIS_SCENARIOS, kernel="plain", **kw)
    fast_out = evaluate_batch("afsmc", gains, THESIS_SCENARIOS, kernel="fast", **kw)
    good = conditioned("afsmc", gains, THESIS_SCENARIOS, plain, **kw)
    # the limit is really active in the runs compared (with back-calculation, the thesis gains
    # chatter chaotically at the limit: 1 ulp moves the reference's ITAE by 3 %)
    assert (plain[..., IDX["saturated_samples"]][good] > 100).sum() >= 20
    assert_agree(fast_out[good][:, None], plain[good][:, None])


@pytest.mark.parametrize("controller,anti_windup", [("smc", "clamp"), ("smc", "backcalc"),
                                                    ("kanayama", "clamp"),
                                                    ("kanayama", "backcalc")])
def test_saturation_and_anti_windup_smc_and_kanayama(controller, anti_windup):
    plant = RobotParams(saturation=True)
    opts = ControllerOptions(anti_windup=anti_windup)
    gains = np.vstack([DEFAULT_GAINS[controller], random_gains(controller, 15, 5)])
    kw = {"nominal": plant, "options": opts}
    plain = evaluate_batch(controller, gains, THESIS_SCENARIOS, kernel="plain", **kw)
    fast_out = evaluate_batch(controller, gains, THESIS_SCENARIOS, kernel="fast", **kw)
    good = conditioned(controller, gains, THESIS_SCENARIOS, plain, **kw)
    # the torque limit and the anti-windup are really at work in the runs compared
    assert (plain[..., IDX["saturated_samples"]][good] > 100).sum() >= 10
    no_aw = evaluate_batch(controller, gains, THESIS_SCENARIOS, kernel="plain", nominal=plant)
    assert (no_aw[..., IDX["itae"]] != plain[..., IDX["itae"]]).sum() >= 10
    assert_agree(fast_out[good][:, None], plain[good][:, None])


def test_disturbance_plant_mismatch_and_other_horizons():
    n1, n2 = 2000, 1500
    d = step(n1, 1e-3, amplitude=(30.0, 2.0), t0=0.5) + sinusoid(n1, 1e-3, (10.0, 1.0), 0.7)
    scen = [Scenario("eight", (1.0, 2.0, math.pi / 2), T=2.0, disturbance=d),
            Scenario("line", (0.5, -0.5, 0.3), T=3.0, dt=2e-3, plant=RobotParams(m=140.0, I=17.0)),
            Scenario("circle", (0.0, 0.0, 0.0), T=1.5)]
    assert [sc.n for sc in scen] == [n1, n2, n2]
    gains = np.vstack([DEFAULT_GAINS["afsmc"], random_gains("afsmc", 10, 5)])
    plain = evaluate_batch("afsmc", gains, scen, kernel="plain")
    fast_out = evaluate_batch("afsmc", gains, scen, kernel="fast")
    good = conditioned("afsmc", gains, scen, plain)
    assert good[0].all()
    assert_agree(fast_out[good][:, None], plain[good][:, None])
    assert fast_out[0, :, IDX["n_samples"]].tolist() == [2001, 1501, 1501]


@pytest.mark.parametrize("controller", ["afsmc", "smc"])
def test_a_run_does_not_depend_on_how_many_run_beside_it(controller):
    """The step loops run over a block's lanes in use rounded up to whole vectors (8 to 32):
    every individual's metrics are the same bits in a batch of 1, 9, 17 or 25 as in a full
    block, on the torque-limited, clamped, disturbed and regularised path."""
    n = 500
    d = sinusoid(n, 1e-3, (30.0, 10.0), 2.0)
    sat = RobotParams(saturation=True, tau_max=20.45, m=130.0, d=0.05)
    scen = [Scenario("eight", (1.0, 2.0, math.pi / 2), T=0.5, plant=sat, disturbance=d)]
    opts = ControllerOptions(anti_windup="clamp", den_eps=0.3)
    g0 = np.asarray(DEFAULT_GAINS[controller], float)
    gains = np.abs(g0 * (1 + 0.2 * np.random.default_rng(4).standard_normal((32, g0.size))))
    full = evaluate_batch(controller, gains, scen, options=opts, kernel="fast")
    assert (full[:, 0, IDX["saturated_samples"]] > 0).sum() >= 8
    for k in (1, 9, 17, 25):
        part = evaluate_batch(controller, gains[:k], scen, options=opts, kernel="fast")
        assert np.array_equal(part.view(np.uint64), full[:k].view(np.uint64)), k


def test_custom_membership_table():
    mf = TABLE_4_1.copy()
    mf[0, 1:6] *= 1.7  # wider interior triangles for sigma*_1
    mf[1, 3] = [-0.1, 0.05, 0.2]  # an asymmetric zero triangle for sigma*_2
    opts = ControllerOptions(membership=mf)
    g = np.array([DEFAULT_GAINS["afsmc"]])
    assert_agree(evaluate_batch("afsmc", g, THESIS_SCENARIOS, options=opts, kernel="fast"),
                 evaluate_batch("afsmc", g, THESIS_SCENARIOS, options=opts, kernel="plain"))


def test_result_does_not_depend_on_the_batch_or_the_thread_split():
    gains = random_gains("afsmc", 70, 6)  # 3 blocks, the last one partial
    packed = pack_scenarios(THESIS_SCENARIOS)
    whole = evaluate_batch("afsmc", gains, packed, kernel="fast")
    alone = np.concatenate([evaluate_batch("afsmc", gains[i:i + 1], packed, kernel="fast")
                            for i in (0, 33, 69)])
    np.testing.assert_array_equal(alone, whole[[0, 33, 69]])
    opts = ControllerOptions()
    out = np.zeros_like(whole)
    run_fast(1, gains, opts.to_array(), opts.membership, RobotParams().to_array(), packed,
                   out, n_threads=3)
    np.testing.assert_array_equal(out, whole)


def test_out_of_range_lanes_fall_back_to_the_reference_kernel():
    # |theta| > TH_LIM from the start: every lane is redone with _run, bit for bit
    scen = [Scenario("line", (0.0, 0.0, 2.0 * libm.TH_LIM))]
    gains = random_gains("smc", 5, 7)
    opts = ControllerOptions()
    packed = pack_scenarios(scen)
    out = np.zeros((5, 1, len(METRIC_NAMES)))
    n_redo = run_fast(0, gains, opts.to_array(), opts.membership,
                            RobotParams().to_array(), packed, out)
    assert n_redo == 5
    np.testing.assert_array_equal(out, evaluate_batch("smc", gains, scen, kernel="plain"))


def test_flagged_runs_are_made_by_the_reference_kernel_scenario_by_scenario():
    """run_fast gets back from the fast kernel the runs it did not make and makes them with the
    reference kernel: here every lane of scenario 0 (|theta| > TH_LIM from the start) and, in
    both scenarios, individual 2, whose lambda1 = 1e-320 has no finite reciprocal. Those rows
    are the reference kernel's bit for bit; every other row is the fast kernel's own."""
    scen = [Scenario("line", (0.0, 0.0, 2.0 * libm.TH_LIM), T=0.5),
            Scenario("eight", (1.0, 2.0, 0.0), T=0.5)]
    gains = random_gains("smc", 5, 8)
    gains[2, G_LAM1] = 1e-320
    opts = ControllerOptions()
    out = np.full((5, 2, len(METRIC_NAMES)), -1.0)
    n_redo = run_fast(0, gains, opts.to_array(), opts.membership, RobotParams().to_array(),
                      pack_scenarios(scen), out)
    assert n_redo == 5 + 1
    plain = evaluate_batch("smc", gains, scen, kernel="plain")
    np.testing.assert_array_equal(out[:, 0], plain[:, 0])
    np.testing.assert_array_equal(out[2, 1], plain[2, 1])
    others = [0, 1, 3, 4]
    alone = evaluate_batch("smc", gains[others], scen[1:], kernel="fast")
    np.testing.assert_array_equal(out[others, 1], alone[:, 0])


def test_fast_spins_take_the_exact_stage_headings():
    """Two converging runs whose |omega| passes 785 rad/s: some RK4 steps rotate by more than
    D_LIM and are redone with _sincos of the stage headings."""
    from twmr_core import simulate

    gains = random_gains("afsmc", 40, 1)[[2, 33]]
    scen = [THESIS_SCENARIOS[3]]
    for g in gains:
        omega = simulate("afsmc", g, scen[0]).column("omega")
        assert np.abs(omega).max() * 1e-3 > libm.D_LIM  # the redo path is exercised
    plain = evaluate_batch("afsmc", gains, scen, kernel="plain")
    assert conditioned("afsmc", gains, scen, plain).all()
    assert_agree(evaluate_batch("afsmc", gains, scen, kernel="fast"), plain)


def test_auto_falls_back_where_fast_does_not_apply():
    g = [DEFAULT_GAINS["afsmc"]]
    motor = [Scenario("eight", (1.0, 2.0, math.pi / 2), T=0.5, plant=RobotParams(motor=True))]
    rng = np.random.default_rng(0)
    noisy = [Scenario("line", (0.0, 0.0, 0.0), T=0.5, noise=1e-3 * rng.standard_normal((501, 5)))]
    for scen in (motor, noisy):
        np.testing.assert_array_equal(evaluate_batch("afsmc", g, scen, kernel="auto"),
                                      evaluate_batch("afsmc", g, scen, kernel="plain"))
        with pytest.raises(ValueError, match="kernel='fast'"):
            evaluate_batch("afsmc", g, scen, kernel="fast")
    with pytest.raises(ValueError, match="kernel must be"):
        evaluate_batch("afsmc", g, THESIS_SCENARIOS, kernel="simd")


def test_elementary_functions_are_within_an_ulp_or_two():
    rng = np.random.default_rng(8)
    x = np.concatenate([rng.uniform(-10, 10, 20000), rng.uniform(-libm.TH_LIM, libm.TH_LIM, 2000)])
    c, s = np.array([libm._sincos(v) for v in x]).T
    # absolute error against the unit scale of sine and cosine
    assert np.max(np.abs(c - np.cos(x))) < 4e-16 and np.max(np.abs(s - np.sin(x))) < 4e-16
    d = rng.uniform(-libm.D_LIM, libm.D_LIM, 5000)
    assert np.max(np.abs(np.array([libm._kcos(v) for v in d]) - np.cos(d))) < 2.3e-16
    assert np.max(np.abs(np.array([libm._ksin(v) for v in d]) - np.sin(d))
                  / np.spacing(np.abs(np.sin(d)))) <= 2
    e = np.concatenate([rng.uniform(-700, 700, 20000), rng.uniform(-5, 5, 20000)])
    y = np.array([libm._exp(v) for v in e])
    assert np.max(np.abs(y - np.exp(e)) / np.spacing(np.exp(e))) <= 2
    assert libm._exp(-800.0) == 0.0 and libm._exp(720.0) == math.inf
    assert math.isnan(libm._exp(math.nan)) and libm._exp(0.0) == 1.0
    assert np.isfinite(libm._exp(709.7)) and libm._exp(-744.0) > 0.0


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as fh:
            return " avx2" in fh.read()
    except OSError:
        return False


@pytest.mark.skipif(not _has_avx2(), reason="the check reads x86 AVX2/AVX-512 registers")
def test_the_step_loops_are_vectorised():
    """The loops over a block's lanes must compile to packed SIMD code (a helper that stops
    being inlined silently turns them scalar and 3x slower). Checked on the assembly of fresh,
    uncached compilations; no timing."""
    import re

    from numba import njit

    B = fast.BLOCK
    m = np.zeros(fast.NW * B)
    gb = np.ones(fast.NG * B)
    fz = blocks._membership(TABLE_4_1)
    cp = blocks._consts(ControllerOptions().to_array(), RobotParams().to_array(),
                      RobotParams().to_array(), 1e-3)
    cp[fast.CP_NL] = B
    rs = (0.1, 0.2, 0.3, 1.0, 0.1, 0.9, 0.4)
    calls = [(fast._control, (m, m.copy(), gb, cp, 3, 0.003)),
             (fast._rk4, (m, m.copy(), cp, (0.0,) * 6)),
             (fast._law_afsmc, (m, m.copy(), gb, fz, cp, rs)),
             (fast._law_smc, (m, m.copy(), gb, fz, cp, rs))]
    for disp, args in calls:
        opts = {k: v for k, v in disp.targetoptions.items()  # with a wrapper, to call it here
                if k not in ("cache", "nopython", "no_cpython_wrapper", "no_cfunc_wrapper")}
        fresh = njit(**opts)(disp.py_func)
        fresh(*args)
        asm = "".join(fresh.inspect_asm().values())
        packed = len(re.findall(r"\bv(?:mul|add|sub|fmadd\d+)pd\s+%[yz]mm", asm))
        assert packed > 50, f"{disp.__name__}: {packed} packed double instructions"


@pytest.mark.slow
def test_bench_command_writes_its_table(tmp_path, capsys):
    """`twmr bench --quick` runs every section and writes one row per figure with provenance
    (a smoke test of the command; the figures themselves are not checked)."""
    import pandas as pd

    from pipeline.bench import SECTIONS
    from pipeline.cli import main
    from pipeline.storage import read_meta

    assert main(["bench", "--quick", "--repeats", "1", "--out", str(tmp_path)]) == 0
    df = pd.read_parquet(tmp_path / "bench.parquet")
    assert set(df["section"]) == set(SECTIONS)
    assert {"value", "unit", "baseline", "ratio", "target", "met"} <= set(df.columns)
    assert np.isfinite(df["value"]).all()
    meta = read_meta(tmp_path / "bench.parquet")
    assert meta["command"] == "twmr bench" and meta["quick"] is True
    assert "fastest 2-core split" in capsys.readouterr().out


def test_bench_rejects_bad_repeats(tmp_path):
    from pipeline.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["bench", "--repeats", "0", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert not (tmp_path / "bench.parquet").exists()


def test_bench_refuses_an_out_it_cannot_write_before_measuring(tmp_path, capsys, monkeypatch):
    from pipeline import bench
    from pipeline.cli import main

    monkeypatch.setattr(bench, "_experiment", lambda *a: pytest.fail("it measured first"))
    (tmp_path / "afile").write_text("x")
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--quick", "--out", str(tmp_path / "afile")])
    assert exc.value.code == 2 and "a file, not a folder" in capsys.readouterr().err
    assert (tmp_path / "afile").read_text() == "x"


def test_cold_and_cached_compiles_agree(tmp_path):
    """A process that compiles the fast kernel and one that loads it from Numba's cache give
    bit-identical results (FMA contraction once broke this: the first `make tune` on a fresh
    machine differed from every later one)."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from twmr_core import THESIS_SCENARIOS, Scenario, evaluate_batch\n"
        "rng = np.random.default_rng(0)\n"
        "lo = np.array([0.01] * 3 + [0.0] * 8)\n"
        "hi = np.array([10.0] * 5 + [100, 10, 10, 100, 10, 10])\n"
        "g = rng.uniform(lo, hi, (64, 11))\n"
        "scs = [Scenario(s.trajectory, s.q0, T=0.5) for s in THESIS_SCENARIOS]\n"
        "np.save(sys.argv[1], evaluate_batch('afsmc', g, scs, kernel='fast'))\n"
    )
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    outs = []
    for i in range(2):
        f = tmp_path / f"out{i}.npy"
        subprocess.run([sys.executable, "-c", code, str(f)], env=env, check=True, timeout=300)
        outs.append(np.load(f))
    assert any((tmp_path / "cache").rglob("*.nbi")), "the first process wrote no cache"
    np.testing.assert_array_equal(outs[0], outs[1])


def test_no_two_compiled_kernels_share_a_python_function():
    """Numba's on-disk cache keys an entry by the Python function and the signature, not by the
    compile flags: two compiled dispatchers of one function (libm._exp with and without FMA
    contraction, say) would load each other's machine code from the cache. A function may have
    other dispatchers only if they are IR-inlined (inline="always") or not cached."""
    from numba.core.registry import CPUDispatcher

    from twmr_core import controllers, metrics, model
    from twmr_core.kernels import reference

    compiled = {}
    for mod in (controllers, metrics, model, libm, fast, blocks, reference):
        for obj in vars(mod).values():
            if (isinstance(obj, CPUDispatcher) and obj.targetoptions.get("inline") != "always"
                    and type(obj._cache).__name__ != "NullCache"):
                compiled.setdefault(obj.py_func, set()).add(id(obj))
    assert len(compiled) > 20
    assert [f.__qualname__ for f, ids in compiled.items() if len(ids) > 1] == []


def test_smc_linear_term_and_initial_consequents_are_parameters():
    """SPEC: every default is a parameter; K of the SMC law and beta-hat(0) of AFSMC."""
    b0 = np.linspace(-0.2, 0.2, 14).reshape(2, 7)
    opts = ControllerOptions(beta0=b0, smc_k1=0.5, smc_k2=0.2)
    for c in ("afsmc", "smc"):
        g = np.array([DEFAULT_GAINS[c]])
        fast_out = evaluate_batch(c, g, THESIS_SCENARIOS, options=opts, kernel="fast")
        plain_out = evaluate_batch(c, g, THESIS_SCENARIOS, options=opts, kernel="plain")
        assert_agree(fast_out, plain_out)
        default = evaluate_batch(c, g, THESIS_SCENARIOS, kernel="plain")
        assert not np.allclose(plain_out[..., IDX["itae"]], default[..., IDX["itae"]])
    from twmr_core import simulate

    log = simulate("afsmc", None, THESIS_SCENARIOS[0], options=opts).to_pandas()
    first = log.iloc[0]
    np.testing.assert_array_equal([first[f"beta1_{j}"] for j in range(1, 8)], b0[0])
    np.testing.assert_array_equal([first[f"beta2_{j}"] for j in range(1, 8)], b0[1])
