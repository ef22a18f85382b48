"""Visco-elastic unilateral cable (model/cable.py)."""
import numpy as np
import pytest
from numba import njit

from slungload.model import cable
from slungload.model.rigidbody import euler_to_quat, quat_to_rotmat
from slungload.scenario.spec import G0
from slungload.sim.integrators import rk4_step


def test_kernel_equals_reference():
    rng = np.random.default_rng(0)
    for _ in range(200):
        p_top, p_load = rng.standard_normal(3), rng.standard_normal(3) * 3
        v_top, v_load = rng.standard_normal(3), rng.standard_normal(3)
        L = rng.uniform(0.5, 4.0)
        f, T = cable.cable_force(p_top, v_top, p_load, v_load, L, 1000.0, 50.0)
        f_ref, T_ref = cable.cable_force_reference(p_top, v_top, p_load, v_load, L, 1000.0, 50.0)
        assert T == pytest.approx(T_ref, rel=1e-13, abs=1e-10)
        assert np.allclose(f, f_ref, rtol=1e-13, atol=1e-10)


def test_slack_cable_carries_nothing():
    f, T = cable.cable_force(np.zeros(3), np.zeros(3), np.array([0.0, 3.0, 4.0]), np.array([0.0, 0.0, 50.0]),
                             5.0 + 1e-9, 1.3e5, 215.0)
    assert T == 0.0 and np.all(f == 0.0)


def test_cable_never_pushes():
    # taut by 1 mm (K dL = 130 N) but shortening at 1 m/s (C dL_dot = -215 N): no compression
    f, T = cable.cable_force(np.zeros(3), np.zeros(3), np.array([0.0, 0.0, 10.001]), np.array([0.0, 0.0, -1.0]),
                             10.0, 1.3e5, 215.0)
    assert T == 0.0 and np.all(f == 0.0)


def test_hooke_limit_and_direction():
    # C = 0: f = K dL c, c from top to load (design model (8))
    f, T = cable.cable_force(np.zeros(3), np.zeros(3), np.array([3.0, 0.0, 4.0]), np.array([7.0, 1.0, 0.0]),
                             4.9, 100.0, 0.0)
    assert T == pytest.approx(10.0, rel=1e-13)
    assert np.allclose(f, [6.0, 0.0, 8.0], rtol=1e-13)


def test_hook_offset_force_and_torque_by_hand():
    # body yawed 90 deg (body x = NED east), spinning at 1 rad/s about z_b, hook at r_h = (0.1, 0, 0.2):
    #   p_h = R r_h = (0, 0.1, 0.2); v_h = R (w x r_h) = R (0, 0.1, 0) = (-0.1, 0, 0)
    #   load at p_h + (3, 0, 4): |d| = 5, L = 4.5, dL = 0.5 -> K dL = 50 N (K = 100)
    #   v_load = (0, 0, 2): dL_dot = (0.6, 0, 0.8) . (0.1, 0, 2) = 1.66 -> C dL_dot = 8.3 N (C = 5)
    #   T = 58.3 N, f = T (0.6, 0, 0.8) = (34.98, 0, 46.64)
    #   f_b = R^T f = (0, -34.98, 46.64); M = r_h x f_b = (6.996, -4.664, -3.498)
    R = quat_to_rotmat(euler_to_quat(0.0, 0.0, np.pi / 2))
    r_h = np.array([0.1, 0.0, 0.2])
    p_load = np.array([3.0, 0.1, 4.2])
    f, M, T = cable.cable_loads_on_vehicle(np.zeros(3), np.zeros(3), R, np.array([0.0, 0.0, 1.0]), r_h,
                                           p_load, np.array([0.0, 0.0, 2.0]), 4.5, 100.0, 5.0)
    assert T == pytest.approx(58.3, rel=1e-12)
    assert np.allclose(f, [34.98, 0.0, 46.64], rtol=1e-12, atol=1e-12)
    assert np.allclose(M, [6.996, -4.664, -3.498], rtol=1e-12, atol=1e-12)


@njit(cache=True)
def _hanging_load(t, x, u, p):
    """Load on a cable from a fixed top at the origin: x = [r (3), v (3)], p = (L, K, C, m)."""
    L, K, C, m = p
    f_top, _ = cable.cable_force(np.zeros(3), np.zeros(3), x[:3], x[3:], L, K, C)
    xd = np.empty(6)
    xd[:3] = x[3:]
    xd[3:] = -f_top / m
    xd[5] += G0
    return xd


def test_slack_cable_load_falls_freely():
    # load 5 m below the top of a 10 m cable: slack until |r| reaches 10 m (t ~ 0.99 s)
    x = np.array([0.0, 0.0, 5.0, 1.0, 0.0, 0.0])
    dt = 0.005
    for k in range(180):  # 0.9 s
        x = rk4_step(_hanging_load, k * dt, x, None, (10.0, 1.3e5, 215.0, 100.0), dt)
    t = 180 * dt
    assert np.allclose(x[:3], [1.0 * t, 0.0, 5.0 + 0.5 * G0 * t * t], atol=1e-12)
    assert np.allclose(x[3:], [1.0, 0.0, G0 * t], atol=1e-12)


@njit  # not cached: it holds _hanging_load as a first-class function
def _swing(x, p, dt, n):
    xs = np.empty(n + 1)
    xs[0] = x[0]
    for k in range(n):
        x = rk4_step(_hanging_load, k * dt, x, None, p, dt)
        xs[k + 1] = x[0]
    return xs


def test_pendulum_period():
    # Table 1 cable and load, fixed top, 2 deg swing: T = 2 pi sqrt(L_eff/g)(1 + theta0^2/16),
    # L_eff = L + m g / K (static stretch, 7.5 mm)
    L, K, C, m = 10.0, 1.3e5, 215.0, 100.0
    L_eff = L + m * G0 / K
    th0 = np.deg2rad(2.0)
    x0 = np.array([L_eff * np.sin(th0), 0.0, L_eff * np.cos(th0), 0.0, 0.0, 0.0])
    dt, n = 0.005, 4000  # 20 s, about three periods
    xs = _swing(x0, (L, K, C, m), dt, n)
    # downward zero crossings of the swing coordinate, linearly interpolated
    k = np.where((xs[:-1] > 0) & (xs[1:] <= 0))[0]
    t_cross = (k + xs[k] / (xs[k] - xs[k + 1])) * dt
    period = np.diff(t_cross).mean()
    expected = 2 * np.pi * np.sqrt(L_eff / G0) * (1 + th0**2 / 16)
    assert len(t_cross) >= 3
    assert period == pytest.approx(expected, rel=2e-5)  # stretch ignored would be 3.8e-4 off
