"""Wind disturbances (model/wind.py): Dryden turbulence statistics, gust shape, the WindField."""
import math

import numpy as np
import pytest

from slungload.model import wind
from slungload.scenario.spec import WindParams


@pytest.mark.parametrize("h, L", [(0.001, 3.0), (0.025, 15.0), (0.29, 3.0), (0.31, 3.0), (5.0, 2.0), (1.0, 93.6)])
def test_exact_discretisation_matches_van_loan(h, L):
    # closed form (with the small-step series) against scipy's matrix exponential
    p11, p21, p22, l11, l21, l22 = wind.transverse_step_matrices(h, L)
    Phi, Qd = wind.transverse_step_matrices_reference(h, L)
    Lc = np.linalg.cholesky(Qd)
    assert np.allclose([p11, p21, p22], [Phi[0, 0], Phi[1, 0], Phi[1, 1]], rtol=1e-12, atol=0)
    # Phi[0, 1] is zero analytically. expm (scaling and squaring) is accurate to a few tens of
    # ulps of the order-one entries of the squared intermediates, whatever the final entry
    # (scipy 1.17.1 gives 2.4e-15 = 11 ulps for h = 5 s, L = 2 m): not to the last bit
    assert abs(Phi[0, 1]) <= 64 * np.finfo(float).eps
    assert np.allclose([l11, l21, l22], [Lc[0, 0], Lc[1, 0], Lc[1, 1]], rtol=1e-9, atol=0)


def test_low_altitude_scales():
    # MIL-F-8785C at 15 m (49.2 ft), moderate (W20 = 30 kt): sigma_w = 0.1 W20
    s_uv, s_w, L_uv, L_w = wind.dryden_scales(15.0, "moderate")
    h = 15.0 / 0.3048
    assert s_w == pytest.approx(3.0 * 1852 / 3600, rel=1e-12)
    assert s_uv == pytest.approx(s_w / (0.177 + 0.000823 * h) ** 0.4, rel=1e-12)
    assert L_w == pytest.approx(15.0, rel=1e-12)
    assert L_uv == pytest.approx(h / (0.177 + 0.000823 * h) ** 1.2 * 0.3048, rel=1e-12)
    # at 1000 ft the base is 1: isotropic, L_u = L_w = h
    s_uv, s_w, L_uv, L_w = wind.dryden_scales(1000 * 0.3048, "severe")
    assert s_uv == pytest.approx(s_w) and L_uv == pytest.approx(L_w) == pytest.approx(304.8)
    # clipped below 10 ft
    assert wind.dryden_scales(0.5, "light") == wind.dryden_scales(10 * 0.3048, "light")


def _autocorr(y, lag):
    y = y - y.mean()
    return float(np.dot(y[:-lag], y[lag:]) / np.dot(y, y))


def test_dryden_variance_and_correlation_lengths():
    # 10^6 steps of h = 0.5 m (500 km): ~2e4 L_u and 1.7e5 L_w, so sampling errors are ~1 %
    rng = np.random.default_rng(42)
    h, L_u, L_w = 0.5, 23.0, 3.0
    state = wind.stationary_state(L_w, L_u, rng)
    y = wind.dryden_sequence(1_000_000, h, L_u, L_u, L_w, rng.standard_normal((1_000_000, 5)), state)
    assert np.allclose(y.var(axis=0), 1.0, atol=0.05)  # unit-sigma outputs
    assert np.allclose(y.mean(axis=0), 0.0, atol=0.05)
    # u: rho(xi) = exp(-xi/L): the e-folding distance is L_u
    lag = int(round(L_u / h))
    assert -lag * h / math.log(_autocorr(y[:, 0], lag)) == pytest.approx(L_u, rel=0.05)
    # v, w: rho(xi) = (1 - xi/(2L)) exp(-xi/L) (integral scale L/2)
    for col, L in ((1, L_u), (2, L_w)):
        for xi in (0.5 * L, L, 2.0 * L):
            lag = int(round(xi / h))
            x = lag * h
            assert _autocorr(y[:, col], lag) == pytest.approx((1 - x / (2 * L)) * math.exp(-x / L), abs=0.03)


def test_transverse_filter_has_a_zero_crossing_correlation():
    # the v/w correlation changes sign at xi = 2L (a first-order filter's never does): shape check
    rng = np.random.default_rng(3)
    L = 2.0
    y = wind.dryden_sequence(400_000, 0.25, 10.0, 10.0, L, rng.standard_normal((400_000, 5)),
                             wind.stationary_state(L, 10.0, rng))
    assert _autocorr(y[:, 2], int(3 * L / 0.25)) < -0.02  # expected (1 - 1.5) e^-3 = -0.025


def _field(**kw):
    return wind.WindField(WindParams(**kw))


def test_wind_field_is_seeded_and_uses_the_kernel():
    f1 = _field(kind="dryden", turbulence="severe")
    f2 = _field(kind="dryden", turbulence="severe")
    f1.reset(np.random.default_rng(9))
    f2.reset(np.random.default_rng(9))
    pos = np.array([[0.0, -5.0, -1.0], [0.0, 5.0, -1.0], [0.0, 0.0, 8.0]])  # mean height 10 ft -> clipped
    vel = np.tile([20.0, 0.0, 0.0], (3, 1))
    dt = 0.05
    w1 = np.array([f1.sample(k * dt, pos, vel, dt) for k in range(200)])
    w2 = np.array([f2.sample(k * dt, pos, vel, dt) for k in range(200)])
    assert np.array_equal(w1, w2)
    assert np.array_equal(w1[:, 0], w1[:, 2])  # one realisation for every body
    # the same draws through the kernel directly (first sample stationary, then h = V dt)
    rng = np.random.default_rng(9)
    s_uv, s_w, L_uv, L_w = wind.dryden_scales(1.0 / 3.0, "severe")
    state = wind.stationary_state(L_w, L_uv, rng)
    seq = wind.dryden_sequence(199, 20.0 * dt, L_uv, L_uv, L_w, rng.standard_normal((199, 5)), state)
    assert np.allclose(w1[1:, 0], seq * [s_uv, s_uv, s_w], rtol=1e-12, atol=1e-14)


def test_airspeed_floor_near_hover():
    # at rest the filters advance by floor * dt, exactly as at 5 m/s
    fa, fb = _field(kind="dryden", airspeed_floor=5.0), _field(kind="dryden", airspeed_floor=5.0)
    fa.reset(np.random.default_rng(1))
    fb.reset(np.random.default_rng(1))
    pos = np.array([[0.0, 0.0, -15.0]])
    wa = [fa.sample(k * 0.01, pos, np.zeros((1, 3)), 0.01) for k in range(50)]
    wb = [fb.sample(k * 0.01, pos, [[3.0, 0.0, 4.0]], 0.01) for k in range(50)]  # |v| = 5 m/s
    assert np.allclose(wa, wb, rtol=0, atol=0)


def test_turbulence_axes_follow_the_mean_wind():
    f = _field(kind="dryden+constant", mean_ned=[0.0, 6.0, 0.0])
    f.reset(np.random.default_rng(2))
    pos, vel = np.array([[0.0, 0.0, -20.0]]), np.zeros((1, 3))
    for k in range(5):
        w = f.sample(k * 0.005, pos, vel, 0.005)[0]
        u, v, wz = f.last_turbulence
        assert np.allclose(w - [0.0, 6.0, 0.0], [-v, u, wz], atol=1e-14)  # u east, v south(right of east), w down


def test_constant_wind():
    f = _field(kind="constant", mean_ned=[1.0, -2.0, 0.5])
    f.reset(np.random.default_rng(0))
    w = f.sample(3.0, np.zeros((3, 3)), np.zeros((3, 3)), 0.005)
    assert np.array_equal(w, np.tile([1.0, -2.0, 0.5], (3, 1)))
    assert np.array_equal(_field().sample(0.0, np.zeros((2, 3)), np.zeros((2, 3)), 0.005), np.zeros((2, 3)))


@pytest.mark.parametrize("shape", ["bump", "ramp"])
def test_gust_shape(shape):
    # bodies at rest: penetration at the 5 m/s floor, x = 5 (t - 10)
    Vm, d = np.array([0.0, 4.0, -1.0]), 20.0
    f = _field(kind="gust", gust_amplitude_ned=Vm, gust_length=d, gust_start=10.0, gust_shape=shape)
    f.reset(np.random.default_rng(0))
    dt = 0.005
    t = np.arange(0, 4001) * dt
    w = np.array([f.sample(tk, np.zeros((1, 3)), np.zeros((1, 3)), dt)[0] for tk in t])
    x = 5.0 * (t - 10.0)
    s = 0.5 * (1 - np.cos(np.pi * x / d))
    if shape == "bump":
        expected = np.where((x >= 0) & (x <= 2 * d), s, 0.0)
    else:
        expected = np.where(x < 0, 0.0, np.where(x <= d, s, 1.0))
    assert np.allclose(w, expected[:, None] * Vm, atol=1e-9)
    peak = np.argmax(w[:, 1])
    assert w[peak, 1] == pytest.approx(4.0, abs=1e-9)
    assert t[peak] == pytest.approx(14.0, abs=dt)  # x = d_m


def test_bad_gust_shape_is_refused():
    from slungload.scenario.spec import ScenarioError

    with pytest.raises(ScenarioError, match="gust_shape"):
        WindParams(kind="gust", gust_shape="sine")
