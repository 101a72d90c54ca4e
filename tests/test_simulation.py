"""Closed-loop simulator: SPEC §11 check value, an independent implementation, the thesis's four
scenarios, divergence handling, the batch evaluator and the jit/py_func agreement."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import reference_impl
from conftest import CHECK_Q0

from twmr_core import (
    METRIC_NAMES,
    N_LOG,
    THESIS_GAINS,
    THESIS_SCENARIOS,
    ControllerOptions,
    Path,
    RobotParams,
    Scenario,
    evaluate_batch,
    pack_scenarios,
    simulate,
)
from twmr_core.kernels.reference import _run
from twmr_core.metrics import metrics_from_series


def test_spec_check_value(check_run):
    m = check_run.metrics
    assert len(check_run.log) == 5001
    assert m["itae"] == pytest.approx(3.85258152, rel=1e-6)
    assert m["rms_e_pos"] == pytest.approx(0.70918380, rel=1e-6)
    assert m["rms_e_x"] == pytest.approx(0.46091119, rel=1e-6)
    assert m["rms_e_theta"] == pytest.approx(0.95339665, rel=1e-6)
    assert m["final_e_pos"] == pytest.approx(0.01196182, rel=1e-5)
    assert m["diverged"] == 0 and m["guard_count"] == 0


def test_independent_implementation_agrees(check_run):
    itae, series = reference_impl.run(THESIS_GAINS["afsmc"], CHECK_Q0)
    assert check_run.metrics["itae"] == pytest.approx(itae, rel=1e-9)
    np.testing.assert_allclose(check_run.column("e_pos"), series["e_pos"], rtol=1e-8, atol=1e-11)


def test_independent_implementation_agrees_smc_line():
    sc = Scenario("line", (0.0, 0.0, 0.0), T=2.0)
    res = simulate("smc", None, sc)
    itae, _ = reference_impl.run(THESIS_GAINS["smc"], sc.q0, T=2.0, ref=reference_impl.line_ref,
                                 controller="smc")
    assert res.metrics["itae"] == pytest.approx(itae, rel=1e-9)


@pytest.mark.parametrize("sc", THESIS_SCENARIOS, ids=lambda s: s.name)
def test_afsmc_thesis_gains_converge(sc):
    m = simulate("afsmc", None, sc).metrics
    assert not m["diverged"]
    assert m["final_e_pos"] < 0.02


def test_metrics_match_a_numpy_recomputation(check_run):
    again = metrics_from_series(check_run.to_pandas(), dt=1e-3)
    for key, val in again.items():
        assert check_run.metrics[key] == pytest.approx(val, rel=1e-9, abs=1e-12), key


def test_settling_and_peak_are_consistent(check_run):
    m = check_run.metrics
    e = check_run.column("e_pos")
    t = check_run.time
    assert m["peak_e_pos"] == pytest.approx(e.max())
    band = max(0.02 * e.max(), 1e-3)
    ts = m["settling_time"]
    assert np.all(e[t >= ts - 1e-12] <= band)
    assert e[np.searchsorted(t, ts) - 1] > band


def test_diverging_run_is_marked_and_does_not_raise():
    # SMC with its own Table 5.1 gains blows up from [2, 1, pi/2]: the exp reaching law
    sc = Scenario("line", (2.0, 1.0, math.pi / 2))
    res = simulate("smc", None, sc)
    assert res.metrics["diverged"] == 1.0
    assert res.metrics["itae"] == 1e12
    assert len(res.log) < sc.n + 1
    assert np.all(np.isfinite(res.states))


def test_unfiltered_derivative_diverges_filtered_converges():
    """SPEC §6: with Kd1 = 9.177 an unfiltered difference is unstable."""
    sc = Scenario("eight", CHECK_Q0, T=2.0)
    # N -> infinity turns the filter into the plain difference (e_k - e_{k-1}) / dt
    raw = simulate("afsmc", None, sc, options=ControllerOptions(n_filter=1e12))
    assert raw.metrics["diverged"] == 1.0
    assert simulate("afsmc", None, sc).metrics["diverged"] == 0.0


def test_batch_equals_logged_runs_and_penalises_divergence():
    rng = np.random.default_rng(0)
    gains = np.array([THESIS_GAINS["afsmc"], THESIS_GAINS["smc"]]
                     + [list(THESIS_GAINS["afsmc"][:5]) + list(rng.uniform(0, 10, 6))])
    scs = [Scenario(s.trajectory, s.q0, T=1.0) for s in THESIS_SCENARIOS]
    out = evaluate_batch("smc", gains, scs, kernel="plain")  # the reference loop
    assert out.shape == (3, 4, len(METRIC_NAMES))
    for i in range(3):
        for j, sc in enumerate(scs):
            m = simulate("smc", gains[i], sc).metrics
            for k, name in enumerate(METRIC_NAMES):
                assert out[i, j, k] == pytest.approx(m[name], rel=1e-12, nan_ok=True), name
    packed = pack_scenarios(scs)
    np.testing.assert_array_equal(evaluate_batch("smc", gains, packed, kernel="plain"), out)


def test_batch_mixed_horizons_pad_correctly():
    scs = [Scenario("eight", CHECK_Q0, T=0.5), Scenario("line", (0, 0, 0), T=1.0, dt=2e-3)]
    out = evaluate_batch("afsmc", [THESIS_GAINS["afsmc"]], scs)
    for j, sc in enumerate(scs):
        assert out[0, j, METRIC_NAMES.index("itae")] == pytest.approx(
            simulate("afsmc", None, sc).metrics["itae"], rel=1e-12)
        assert out[0, j, METRIC_NAMES.index("n_samples")] == sc.n + 1


def _short_args(n=40):
    sc = Scenario("eight", CHECK_Q0, T=n * 1e-3)
    nom = RobotParams()
    opts = ControllerOptions()
    return (1, np.array(THESIS_GAINS["afsmc"]), opts.to_array(), opts.membership, nom.to_array(),
            nom.to_array(), np.array(sc.q0), 1e-3, sc.n, sc.reference(), np.zeros((0, 2)),
            np.zeros((0, 5)), np.zeros((sc.n + 1, N_LOG)), np.empty(sc.n + 1), np.zeros(18))


def test_jit_equals_py_func():
    a, b = _short_args(), _short_args()
    _run(*a)
    _run.py_func(*b)
    np.testing.assert_allclose(a[12], b[12], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(a[14], b[14], rtol=1e-13, atol=1e-13)


def test_jit_equals_pure_python_without_numba():
    """The whole stack with NUMBA_DISABLE_JIT=1 (every helper in Python) gives the same run."""
    code = ("import json, math; from twmr_core import simulate, Scenario;"
            "r = simulate('afsmc', None, Scenario('eight', (1, 2, math.pi/2), T=0.05));"
            "print(json.dumps(r.log.tolist()))")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=120, check=True)
    pure = np.array(json.loads(out.stdout))
    jit = simulate("afsmc", None, Scenario("eight", CHECK_Q0, T=0.05)).log
    np.testing.assert_allclose(jit, pure, rtol=1e-12, atol=1e-12)


def test_user_path_and_circle():
    circ = Scenario("circle", (0.0, 0.0, 0.0), T=2.0)
    ref = circ.reference()
    np.testing.assert_allclose(ref[:, 4], 0.5, rtol=1e-12)   # omega_r = rate
    np.testing.assert_allclose(ref[:, 3], 1.0, rtol=1e-12)   # v_r = radius * rate

    def wave(t):
        return t, 1.0 + 0 * t, 0 * t, np.sin(t), np.cos(t), -np.sin(t)

    res = simulate("afsmc", None, Scenario(Path("wave", wave), (0.0, 0.0, 0.0), T=3.0))
    assert not res.diverged
    assert res.metrics["final_e_pos"] < 0.05
    with pytest.raises(ValueError, match="stops"):
        Scenario(Path("still", lambda t: (0 * t, 0 * t, 0 * t, 0 * t, 0 * t, 0 * t))).reference()


@pytest.mark.parametrize("kwargs, match", [
    (dict(T=0.0), "T must be"), (dict(dt=-1e-3), "dt must be"), (dict(T=float("nan")), "T must"),
    (dict(q0=(0, 0)), "q0"), (dict(trajectory="spiral"), "unknown trajectory"),
])
def test_scenario_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Scenario(**kwargs)


def test_gain_validation():
    with pytest.raises(ValueError, match="11 gains"):
        simulate("afsmc", [1, 2, 3])
    with pytest.raises(ValueError, match="finite"):
        simulate("afsmc", [float("nan")] * 11)
    with pytest.raises(ValueError, match="unknown controller"):
        simulate("pid")
    with pytest.raises(ValueError, match="m must be > 0"):
        RobotParams(m=-1.0)


def test_blown_up_command_behind_a_torque_limit_is_diverged():
    """With saturation the plant stays finite while SMC's exp reaching law explodes: still a
    diverged run, with the penalty, in both kernels."""
    sc = Scenario("eight", (0.0, 0.0, 0.0), plant=RobotParams(saturation=True))
    res = simulate("smc", None, sc)
    assert res.metrics["diverged"] == 1.0 and res.metrics["itae"] == 1e12
    assert np.all(np.abs(res.column("tau_r")) <= 20.45)
    for kernel in ("plain", "fast"):
        out = evaluate_batch("smc", [THESIS_GAINS["smc"]], [sc], kernel=kernel)[0, 0]
        assert out[METRIC_NAMES.index("diverged")] == 1.0
        assert out[METRIC_NAMES.index("n_samples")] == res.metrics["n_samples"]


@pytest.mark.parametrize("plant", [RobotParams(), RobotParams(motor=True)], ids=["fast", "motor"])
def test_thread_split_gives_identical_results(plant):
    """Both kernels split over threads (fast: work items, plain fallback: rows) bit for bit."""
    rng = np.random.default_rng(3)
    gains = np.column_stack([rng.uniform(0.5, 5, (40, 5)), rng.uniform(0, 50, (40, 6))])
    scs = [Scenario(s.trajectory, s.q0, T=0.3, plant=plant) for s in THESIS_SCENARIOS]
    one = evaluate_batch("afsmc", gains, scs)
    two = evaluate_batch("afsmc", gains, scs, n_threads=2)
    np.testing.assert_array_equal(one, two)
