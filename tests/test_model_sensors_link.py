"""Sensors (model/sensors.py) and the inter-agent link (model/link.py)."""
import numpy as np
import pytest

import slungload
from slungload.model.link import DelayedLink, FormationExchange
from slungload.model.rigidbody import euler_to_quat, quat_to_euler
from slungload.model.sensors import VehicleSensors
from slungload.scenario.spec import LinkParams, SensorParams


@pytest.fixture(scope="module")
def tc1():
    return slungload.load_scenario("tc1")


def test_sensor_is_30_cm_above_the_cg(tc1):
    # WL 0.15 m with the CG at WL -0.15 m: 0.30 m up, i.e. -0.30 m along z_b (FRD)
    assert np.allclose(tc1.vehicle.sensor_b, [0.0, 0.0, -0.30])


def test_noise_statistics(tc1):
    # 20 000 samples: sample std within 3 % (about 4 standard errors), mean within 4 standard errors
    sens = VehicleSensors(tc1.sensors, tc1.vehicle.sensor_b)
    sens.reset(np.random.default_rng(11))
    euler = np.array([0.1, -0.05, 0.3])
    q = euler_to_quat(*euler)
    w = np.array([0.02, -0.01, 0.05])
    n = 20_000
    de, dw = np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):
        m = sens.measure(k * 0.01, np.zeros(3), np.zeros(3), q, w)
        de[k] = quat_to_euler(m.q) - euler
        dw[k] = m.omega_b - w
    for d, sigma in ((de, np.deg2rad(0.5)), (dw, np.deg2rad(0.1))):
        assert np.allclose(d.std(axis=0), sigma, rtol=0.03)
        assert np.all(np.abs(d.mean(axis=0)) < 4 * sigma / np.sqrt(n))
    # independent channels
    assert abs(np.corrcoef(de[:, 0], dw[:, 0])[0, 1]) < 0.03


def test_sensor_lever_arm(tc1):
    # rolled 30 deg and pitching at 1 rad/s: p_s = p + R r_s, v_s = v + R (w x r_s)
    sens = VehicleSensors(SensorParams(enabled=False), tc1.vehicle.sensor_b)
    sens.reset(np.random.default_rng(0))
    q = euler_to_quat(np.deg2rad(30), 0.0, 0.0)
    p, v, w = np.array([1.0, 2.0, -15.0]), np.array([0.5, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    m = sens.measure(0.0, p, v, q, w, a=np.zeros(3), omega_dot_b=np.zeros(3))
    # by hand: r_s = (0, 0, -0.3); roll 30: R r_s = (0, 0.3 sin30, -0.3 cos30) = (0, 0.15, -0.2598)
    assert np.allclose(m.p, p + [0.0, 0.15, -0.3 * np.cos(np.pi / 6)], atol=1e-15)
    # w x r_s = (0,1,0) x (0,0,-0.3) = (-0.3, 0, 0); R leaves x alone
    assert np.allclose(m.v, v + [-0.3, 0.0, 0.0], atol=1e-15)
    # centripetal: w x (w x r_s) = (0,1,0) x (-0.3,0,0) = (0,0,0.3) body -> R: (0, -0.15, 0.2598)
    assert np.allclose(m.a, [0.0, -0.15, 0.3 * np.cos(np.pi / 6)], atol=1e-15)
    assert np.allclose(m.q, q) and np.allclose(m.omega_b, w)  # noise off
    corrected = VehicleSensors(SensorParams(enabled=False, lever_arm_correction=True), tc1.vehicle.sensor_b)
    corrected.reset(np.random.default_rng(0))
    mc = corrected.measure(0.0, p, v, q, w)
    assert np.array_equal(mc.p, p) and np.array_equal(mc.v, v)


def test_sensor_draws_are_reproducible(tc1):
    a, b = VehicleSensors.for_scenario(tc1), VehicleSensors.for_scenario(tc1)
    a.reset(np.random.default_rng(5))
    b.reset(np.random.default_rng(5))
    q = euler_to_quat(0.2, 0.1, -0.3)
    for k in range(10):
        ma = a.measure(k, np.zeros(3), np.zeros(3), q, np.zeros(3))
        mb = b.measure(k, np.zeros(3), np.zeros(3), q, np.zeros(3))
        assert np.array_equal(ma.q, mb.q) and np.array_equal(ma.omega_b, mb.omega_b)


def test_bad_sensor_flag_is_refused():
    from slungload.scenario.spec import ScenarioError

    with pytest.raises(ScenarioError, match="lever_arm_correction"):
        SensorParams(lever_arm_correction="yes")


def test_link_delivers_exactly_one_delay_late():
    link = DelayedLink(0.04)
    link.reset(np.random.default_rng(0))
    dt = 0.01
    got = []
    for k in range(100):
        t = k * dt  # k * 0.01 is not exact in binary: the tolerance keeps 4-step delivery
        link.send(t, k)
        got.append(link.receive(t))
    assert got[:4] == [None] * 4
    assert got[4:] == list(range(96))  # value sent at step k arrives at step k + 4, i.e. 0.04 s
    assert link.age(99 * dt) == pytest.approx(0.04)


def test_link_holds_the_last_value_on_loss():
    link = DelayedLink(0.04, loss_probability=0.3)
    link.reset(np.random.default_rng(123))
    dt, n = 0.01, 2000
    got = []
    for k in range(n):
        link.send(k * dt, k)
        got.append(link.receive(k * dt))
    # replay the loss draws: packet k is lost iff the k-th uniform is below 0.3
    lost = np.random.default_rng(123).random(n) < 0.3
    held = None
    for k in range(n):
        j = k - 4
        if j >= 0 and not lost[j]:
            held = j
        assert got[k] == held
    assert link.lost == lost.sum()
    assert 0.25 < lost.mean() < 0.35


def test_link_is_deterministic_with_a_seed():
    def run(seed):
        link = DelayedLink(0.04, loss_probability=0.2)
        link.reset(np.random.default_rng(seed))
        out = []
        for k in range(300):
            link.send(k * 0.01, k)
            out.append(link.receive(k * 0.01))
        return out

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_formation_exchange_views():
    ex = FormationExchange(2, LinkParams(delay=0.04, loss_probability=0.0))
    ex.reset(np.random.default_rng(0))
    dt = 0.01
    for k in range(10):
        t = k * dt
        rv = np.array([[t, 0.0, 0.0], [0.0, t, 0.0]])
        vv = np.full((2, 3), float(k))
        views = ex.views(t, rv, vv, np.array([0.0, 0.0, t]), np.zeros(3))
    t_old = 5 * dt  # what was sent 0.04 s before t = 0.09
    v1, v2 = views
    assert np.array_equal(v1.r_vehicles[0], [0.09, 0.0, 0.0])  # own state fresh
    assert np.allclose(v1.r_vehicles[1], [0.0, t_old, 0.0])  # the other's, delayed
    assert np.allclose(v2.r_vehicles[0], [t_old, 0.0, 0.0])
    assert np.array_equal(v2.r_vehicles[1], [0.0, 0.09, 0.0])
    assert np.allclose(v1.r_load, [0.0, 0.0, t_old]) and np.allclose(v2.r_load, [0.0, 0.0, t_old])
    assert v1.v_vehicles[1][0] == 5.0 and v1.v_vehicles[0][0] == 9.0
