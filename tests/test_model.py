"""Plant model: the open-loop behaviour of thesis §3.5, the no-slip constraint and RK4's order."""

import math

import numpy as np
import pytest
from conftest import CHECK_Q0

from twmr_core import RobotParams, Scenario, simulate
from twmr_core.model import dynamics, simulate_open_loop

D0 = RobotParams(d=0.0)


def test_opposite_torques_spin_in_place_with_d0():
    s = simulate_open_loop([2.0, -2.0], T=3.0, params=D0)
    assert np.max(np.abs(s[:, :2])) < 1e-12          # the axle midpoint does not move
    assert np.all(np.diff(s[:, 2]) > 0)              # heading grows monotonically
    assert s[-1, 4] == pytest.approx(0.33 * 4.0 / 0.135 / 15.0656 * 3.0, rel=1e-12)


def test_equal_torques_drive_a_straight_line():
    for params in (D0, RobotParams()):
        s = simulate_open_loop([1.5, 1.5], T=3.0, params=params, s0=[0.0, 0.0, 0.3])
        np.testing.assert_allclose(s[:, 2], 0.3, atol=1e-15)
        # on the line through the origin with heading 0.3, at v = a t^2 / 2
        np.testing.assert_allclose(s[:, 1], np.tan(0.3) * s[:, 0], atol=1e-12)
        a = 3.0 / 0.135 / 120.0
        assert s[-1, 3] == pytest.approx(a * 3.0, rel=1e-12)
        assert math.hypot(s[-1, 0], s[-1, 1]) == pytest.approx(a * 9.0 / 2, rel=1e-9)


def test_unequal_same_sign_torques_drive_an_arc():
    # with d = 0, v and omega both grow linearly, so the curvature omega / v is constant
    s = simulate_open_loop([2.0, 1.0], T=3.0, params=D0)
    v_dot = 3.0 / 0.135 / 120.0
    w_dot = 0.33 * 1.0 / 0.135 / 15.0656
    radius = v_dot / w_dot
    dist = np.hypot(s[:, 0], s[:, 1] - radius)       # centre (0, R): turning left from +x
    np.testing.assert_allclose(dist, radius, rtol=1e-9)
    assert s[-1, 2] > 0 and s[-1, 1] > 0
    # and the mirror image turns right
    m = simulate_open_loop([1.0, 2.0], T=3.0, params=D0)
    np.testing.assert_allclose(m[:, 1], -s[:, 1], atol=1e-12)


def test_no_lateral_slip_along_a_closed_loop_path():
    """(3.18): y' cos th - x' sin th - d th' = 0 at every state of a simulated path."""
    res = simulate("afsmc", None, Scenario("eight", CHECK_Q0, T=3.0))
    states = res.states
    resid = []
    for s, tr, tl in zip(states, res.column("tau_r"), res.column("tau_l"), strict=True):
        f = dynamics(0.0, s, [tr, tl])
        resid.append(f[1] * math.cos(s[2]) - f[0] * math.sin(s[2]) - 0.1 * f[2])
    assert np.max(np.abs(resid)) < 1e-12
    # also from the path itself, by central differences of the logged positions
    dt = 1e-3
    xd = (states[2:, 0] - states[:-2, 0]) / (2 * dt)
    yd = (states[2:, 1] - states[:-2, 1]) / (2 * dt)
    thd = (states[2:, 2] - states[:-2, 2]) / (2 * dt)
    th = states[1:-1, 2]
    fd = yd * np.cos(th) - xd * np.sin(th) - 0.1 * thd
    speed = np.hypot(xd, yd) + 0.1 * np.abs(thd)
    assert np.max(np.abs(fd) / (speed + 1e-3)) < 5e-3


def test_rk4_is_fourth_order():
    params = RobotParams(d=0.1)
    s0 = [0.0, 0.0, 0.0, 0.5, 0.8]
    u = [3.0, 1.0]
    exact = simulate_open_loop(u, T=2.0, dt=1e-4, params=params, s0=s0)[-1]
    e1 = np.linalg.norm(simulate_open_loop(u, T=2.0, dt=0.04, params=params, s0=s0)[-1] - exact)
    e2 = np.linalg.norm(simulate_open_loop(u, T=2.0, dt=0.02, params=params, s0=s0)[-1] - exact)
    assert 13.0 < e1 / e2 < 19.0


def test_dynamics_matches_3_88():
    p = RobotParams()
    s = [0.0, 0.0, 0.4, 1.2, -0.7]
    f = dynamics(0.0, s, [5.0, 2.0], p, disturbance=(3.0, 1.0))
    m, i, d, r, half = p.m, p.I, p.d, p.r, p.L
    assert m * f[3] - m * d * s[4] ** 2 == pytest.approx(7.0 / r - 3.0, rel=1e-12)
    assert i * f[4] + m * d * s[4] * s[3] == pytest.approx(half * 3.0 / r - 1.0, rel=1e-12)
    with pytest.raises(ValueError, match="5 or 7"):
        dynamics(0.0, [0.0, 0.0], [0.0, 0.0])
