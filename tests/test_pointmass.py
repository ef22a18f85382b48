"""The design-model plant (2)-(8): invariants and analytic solutions."""
import numpy as np

from slungload import load_scenario
from slungload.model import pointmass as pm
from slungload.model.geometry import trim_for
from slungload.scenario.spec import G0

SC = load_scenario("tc1", model="pointmass")


def _trim_state(sc, r_r=(0.0, 0.0, -11.0)):
    tr = trim_for(sc)
    rv = np.asarray(r_r) + tr.d_bar
    return tr, pm.pack_state(rv, np.zeros((2, 3)), rv[0] + tr.c_bar[0], np.zeros(3))


def test_energy_conserved_without_damping_drag_or_thrust():
    p = pm.pack_pointmass(SC, damping=False, drag=False)
    _, x = _trim_state(SC)
    x[15:18] = [0.8, 0.3, -0.2]  # kick the load
    x[3:6] = [0.0, -0.5, 0.1]
    u = np.zeros((2, 3))
    E0 = pm.energy(x, p)
    dt, Emax = 0.001, 0.0
    for k in range(3000):
        x = pm.rk4_step(k * dt, x, u, p, dt)
        Emax = max(Emax, abs(pm.energy(x, p) - E0))
    # RK4 error on the stiff cable mode (ω ~ 60 rad/s, ω dt = 0.06) is far below this bound
    assert Emax < 1e-6 * (100 * G0 * 10)


def test_momentum_changes_only_by_external_forces():
    """Cable forces are internal: P(t) - P(0) = (M g + Σ u_i) t, damping on."""
    p = pm.pack_pointmass(SC, damping=True, drag=False)
    tr, x = _trim_state(SC)
    x[15:18] = [1.0, -0.4, 0.3]
    u = tr.u_bar + np.array([[5.0, -3.0, 2.0], [-1.0, 4.0, 0.0]])
    P0 = pm.momentum(x, p)
    dt, n = 0.005, 2000
    for k in range(n):
        x = pm.rk4_step(k * dt, x, u, p, dt)
    M = 2 * p[pm.P_M] + p[pm.P_ML]
    np.testing.assert_allclose(pm.momentum(x, p) - P0, (np.array([0, 0, M * G0]) + u.sum(0)) * n * dt,
                               rtol=1e-9, atol=1e-6)


def test_out_of_plane_pendulum_period():
    """Vehicles held (very heavy, thrust = trim), load swinging out of the cable plane:
    ω² = g / c̄_z (restoring force (T_1 + T_2) x / L̄ with 2 T cos ξ = m_l g)."""
    sc = load_scenario("tc1", model="pointmass", **{"vehicle.mass": 1e9})
    p = pm.pack_pointmass(sc, damping=False, drag=False)
    tr, x = _trim_state(sc)
    x[12] += 0.05  # 5 cm out of plane
    dt, n = 0.002, 12000
    u = np.array(tr.u_bar)  # writable, as the loops pass it: no read-only compile of rk4_step
    xs, ts = [], []
    for k in range(n):
        x = pm.rk4_step(k * dt, x, u, p, dt)
        xs.append(x[12])
        ts.append((k + 1) * dt)
    xs = np.array(xs) - np.mean(xs)
    crossings = [ts[k] - xs[k] * dt / (xs[k + 1] - xs[k]) for k in range(len(xs) - 1)
                 if xs[k] > 0 >= xs[k + 1]]
    period = np.mean(np.diff(crossings))
    expected = 2 * np.pi * np.sqrt(tr.c_bar[0, 2] / G0)
    assert abs(period - expected) / expected < 1e-3


def test_unilateral_cable_does_not_push_and_load_falls_freely():
    p = pm.pack_pointmass(SC, damping=True, drag=False)
    rv = np.array([[0.0, -5.0, -20.0], [0.0, 5.0, -20.0]])
    rl = np.array([0.0, 0.0, -16.0])  # 4 m below the vehicles' line: both cables slack
    x = pm.pack_state(rv, np.zeros((2, 3)), rl, np.zeros(3))
    assert np.all(pm.tensions(x, p) == 0.0)
    dt = 0.005
    for k in range(100):  # 0.5 s: falls 1.23 m, still slack
        x = pm.rk4_step(k * dt, x, np.zeros((2, 3)), p, dt)
    np.testing.assert_allclose(x[14], -16.0 + 0.5 * G0 * 0.5**2, atol=1e-12)
    np.testing.assert_allclose(x[17], G0 * 0.5, atol=1e-12)
