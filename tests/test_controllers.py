"""Control-law pieces: the fuzzy system of Table 4.1, the adaptation law's sign, the sliding
surface guard and the jit-versus-py_func agreement of each helper."""

import math

import numpy as np
import pytest
from conftest import CHECK_Q0

from twmr_core import RobotParams, Scenario, simulate
from twmr_core.controllers import (
    computed_torque,
    fuzzy_weights,
    inverse_computed_torque,
    sliding_surface,
    triangle,
    wrap_angle,
)
from twmr_core.params import TABLE_4_1

GRID = np.linspace(-1.0, 1.0, 2001)


def _phi(x, i, fn=fuzzy_weights):
    phi = np.zeros(7)
    fn(x, TABLE_4_1[i], phi)
    return phi


@pytest.mark.parametrize("i", [0, 1])
def test_weights_sum_to_one_everywhere(i):
    for x in np.concatenate([GRID, [-1e6, 1e6, 0.0]]):
        phi = _phi(x, i)
        assert phi.sum() == pytest.approx(1.0, abs=1e-14)
        assert np.all(phi >= 0)


@pytest.mark.parametrize("i", [0, 1])
def test_weights_match_table_4_1_directly(i):
    """Against np.interp of each triangle's three points, a separate evaluation of Table 4.1."""
    tab = TABLE_4_1[i]
    for x in GRID:
        mu = []
        for a, b, c in tab:
            if np.isinf(a):
                mu.append(float(np.interp(x, [b, c], [1.0, 0.0])))
            elif np.isinf(c):
                mu.append(float(np.interp(x, [a, b], [0.0, 1.0])))
            else:
                mu.append(float(np.interp(x, [a, b, c], [0.0, 1.0, 0.0])))
        mu = np.array(mu)
        np.testing.assert_allclose(_phi(x, i), mu / mu.sum(), atol=1e-14)


def test_shoulders_saturate():
    for i, peak in ((0, 0.3), (1, 0.5)):
        for x in (peak, peak + 0.01, 10.0, 1e9):
            assert _phi(x, i)[6] == 1.0 and _phi(-x, i)[0] == 1.0
    assert triangle(0.1, -0.1, 0.0, 0.1) == 0.0 and triangle(0.0, -0.1, 0.0, 0.1) == 1.0


def test_adaptation_moves_beta_to_reduce_sigma(check_run):
    """(4.36): beta_j grows with sigma* phi_j, so f_hat changes with the sign of sigma*; the law
    subtracts f_hat, which pushes v_c, omega_c against sigma*."""
    log = check_run.to_pandas()
    for i in (1, 2):
        beta = log[[f"beta{i}_{j}" for j in range(1, 8)]].to_numpy()
        sig = log[f"sigma{i}"].to_numpy()
        dbeta = np.diff(beta, axis=0)
        phis = np.array([_phi(x, i - 1) for x in sig[:-1]])
        df_hat = (dbeta * phis).sum(axis=1)               # change of f_hat at fixed sigma*
        moving = np.abs(sig[:-1]) > 1e-9
        assert np.all(np.sign(df_hat[moving]) == np.sign(sig[:-1][moving]))
        np.testing.assert_allclose(dbeta, 1e-3 * sig[:-1, None] * phis, rtol=1e-9, atol=1e-15)


def test_adaptation_off_gives_zero_beta():
    from twmr_core import ControllerOptions

    res = simulate("afsmc", None, Scenario("eight", CHECK_Q0, T=0.5),
                   options=ControllerOptions(gamma1=0.0, gamma2=0.0))
    assert np.all(res.to_pandas().filter(like="beta").to_numpy() == 0.0)


def test_guard_fires_on_the_singular_surface():
    # den = lambda2 x_e + lambda3 = 0 at x_e = -lambda3 / lambda2
    out = sliding_surface(1.5, 6.0, 1.0, -1.0 / 6.0, 0.2, 0.1, 1.0, 0.1, 1e-6)
    assert out[4] == 1.0 and np.all(np.isfinite(out))
    assert sliding_surface(1.5, 6.0, 1.0, 0.3, 0.2, 0.1, 1.0, 0.1, 1e-6)[4] == 0.0


def test_computed_torque_inverts():
    for args in [(0.3, -1.2, 0.5, 0.7), (5.0, 2.0, -1.0, 3.0)]:
        tr, tl = computed_torque(*args, 120.0, 15.0656, 0.1, 0.135, 0.33)
        back = inverse_computed_torque(tr, tl, args[2], args[3], 120.0, 15.0656, 0.1, 0.135, 0.33)
        np.testing.assert_allclose(back, args[:2], rtol=1e-12)


def test_wrap_angle():
    for a in (0.0, 1.0, -3.0, 3.2, -3.2, 7 * math.pi, -7 * math.pi, math.pi, -math.pi, 1e3):
        w = wrap_angle(a)
        assert -math.pi < w <= math.pi
        assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert wrap_angle(0.25) == 0.25           # exact inside (-pi, pi)
    assert wrap_angle(-math.pi) == math.pi


def test_helpers_jit_equal_py_func():
    rng = np.random.default_rng(1)
    for _ in range(200):
        x = rng.normal(scale=0.5)
        np.testing.assert_array_equal(_phi(x, 1), _phi(x, 1, fuzzy_weights.py_func))
        args = tuple(rng.normal(size=8)) + (1e-6,)
        assert sliding_surface(*args) == pytest.approx(sliding_surface.py_func(*args), rel=1e-14)
        a = rng.normal(scale=10)
        assert wrap_angle(a) == pytest.approx(wrap_angle.py_func(a), abs=1e-15)


def test_afsmc_law_subtracts_the_fuzzy_compensation(check_run):
    """v_c = v_eq - f_hat_1 - K1 sigma*_1 and omega_c = omega_eq - f_hat_2 - K2 sigma*_2 (4.31),
    rebuilt from the logged errors, sigma* and beta-hat: with the sign of (4.36) this is what
    makes the adaptation act against sigma*."""
    log = check_run.to_pandas()
    gains = check_run.params["gains"]
    k = (gains[3], gains[4])
    for row in log.iloc[::97].itertuples():
        ss1, ss2, v_eq, w_eq, _ = sliding_surface(gains[0], gains[1], gains[2], row.x_e, row.y_e,
                                                  row.e_theta, row.v_ref, row.omega_ref, 1e-6)
        assert (ss1, ss2) == pytest.approx((row.sigma1, row.sigma2), rel=1e-12, abs=1e-15)
        f1 = sum(getattr(row, f"beta1_{j + 1}") * p for j, p in enumerate(_phi(ss1, 0)))
        f2 = sum(getattr(row, f"beta2_{j + 1}") * p for j, p in enumerate(_phi(ss2, 1)))
        assert row.v_c == pytest.approx(v_eq - f1 - k[0] * ss1, rel=1e-12, abs=1e-12)
        assert row.omega_c == pytest.approx(w_eq - f2 - k[1] * ss2, rel=1e-12, abs=1e-12)


def lyapunov_rate(res, gains, d):
    """V = |sigma|^2 / 2 along a logged run and its rate dV/dt from the kinematics.

    With sigma = (lambda1 x_e, lambda2 y_e + lambda3 theta_e), the robot-frame error rates of
    the plant (3.34) (whose point (x, y) lies d behind the centre of mass) are
    x_e' = omega y_e - v + v_r cos theta_e, y_e' = -omega x_e + v_r sin theta_e - d omega,
    theta_e' = omega_r - omega. So sigma' = A + B (v, omega) - (0, lambda2 d omega) with
    B = [[-lambda1, lambda1 y_e], [0, -den]], B u_eq = -A, and sigma* = B^T sigma (4.10)-(4.28):

        dV/dt = sigma*_1 (v - v_eq) + sigma*_2 (omega - omega_eq) - lambda2 d omega sigma_2.

    dV/dt < 0 is the reaching condition (the law makes sigma* . (u_c - u_eq) < 0; the velocity
    loop and the d term decide whether it holds for the actual (v, omega)).
    """
    df = res.to_pandas()
    lam1, lam2, lam3 = gains[:3]
    out = np.array([sliding_surface(lam1, lam2, lam3, r.x_e, r.y_e, r.e_theta, r.v_ref,
                                    r.omega_ref, 1e-6)[:4] for r in df.itertuples()])
    ss1, ss2, v_eq, w_eq = out.T
    np.testing.assert_array_equal(ss1, df.sigma1)  # the kernel logs the same sigma*
    np.testing.assert_array_equal(ss2, df.sigma2)
    sig1 = lam1 * df.x_e.to_numpy()
    sig2 = lam2 * df.y_e.to_numpy() + lam3 * df.e_theta.to_numpy()
    w = df.omega.to_numpy()
    rate = ss1 * (df.v.to_numpy() - v_eq) + ss2 * (w - w_eq) - lam2 * d * w * sig2
    return 0.5 * (sig1**2 + sig2**2), rate


@pytest.mark.parametrize("controller,q0,traj", [("smc", (0.0, 0.0, 0.0), "line"),
                                                ("smc", (0.0, 0.0, 0.0), "eight"),
                                                ("afsmc", (1.0, 2.0, math.pi / 2), "eight"),
                                                ("afsmc", (2.0, 1.0, math.pi / 2), "line")])
def test_sigma_decreases_where_the_reaching_condition_holds(controller, q0, traj):
    from twmr_core.params import THESIS_GAINS

    gains = THESIS_GAINS[controller]
    res = simulate(controller, gains, Scenario(traj, q0))
    assert not res.diverged
    V, rate = lyapunov_rate(res, gains, RobotParams().d)
    dV = np.diff(V)
    # theta_e wraps by 2 pi where it crosses +-pi: V jumps there
    smooth = np.abs(np.diff(res.column("e_theta"))) < math.pi
    reaching = (rate[:-1] < 0) & (rate[1:] < 0) & smooth  # over the whole step
    leaving = (rate[:-1] > 0) & (rate[1:] > 0) & smooth
    assert reaching.mean() > 0.5 and leaving.sum() > 100  # both happen along the run
    assert np.all(dV[reaching] < 0)
    assert np.all(dV[leaving] > 0)
    assert V[-1] < 1e-2 * V[0]  # sigma reaches (near) zero
