"""The coupled high-fidelity plant (model/hifi.py)."""
import numpy as np
import pytest
from numba import njit

import slungload
from slungload.model import hifi
from slungload.model.atmosphere import isa_density
from slungload.model.geometry import trim_for
from slungload.model.rigidbody import euler_to_quat, quat_to_rotmat
from slungload.model.rotor import quadratic_forces
from slungload.scenario.spec import G0, ScenarioError
from slungload.sim.integrators import rk4_step, rk4_step_flagged

NV, NR = 2, 8


@pytest.fixture(scope="module")
def tc1():
    return slungload.load_scenario("tc1")


def no_wind():
    return np.zeros((NV + 1, 3))


def perturbed_state(sc, P, seed):
    """The trim state with random velocities, rates, attitude and rotor-speed changes."""
    rng = np.random.default_rng(seed)
    s = hifi.unpack(hifi.initial_state(sc, trim_for(sc), P))
    q = np.stack([euler_to_quat(*(rng.uniform(-0.3, 0.3, 3))) for _ in range(NV)])
    return hifi.pack(s.p + rng.normal(0, 0.05, (NV, 3)), rng.normal(0, 2.0, (NV, 3)), q,
                     rng.normal(0, 0.5, (NV, 3)), s.rotor_speed * rng.uniform(0.8, 1.2, (NV, NR)),
                     s.p_load + rng.normal(0, 0.02, 3), rng.normal(0, 2.0, 3))


@pytest.mark.parametrize("rotor_model", ["quadratic", "bemt"])
def test_kernel_equals_reference(tc1, rotor_model):
    # hook off the CG and wind on every body, so every term of the kernel is exercised
    sc = tc1.replace(**{"vehicle.hook": [0.05, -0.03, -0.45]})
    P = hifi.pack_hifi(sc, rotor_model=rotor_model)
    rng = np.random.default_rng(7)
    for seed in range(5):
        x = perturbed_state(sc, P, seed)
        u = (rng.uniform(150, 300, (NV, NR)), rng.normal(0, 3.0, (NV + 1, 3)))
        got, ref = hifi.rhs(0.0, x, u, P), hifi.rhs_reference(0.0, x, u, P)
        # BEMT: the kernel warm-starts the inflow solve, the reference does not; both stop at 1e-11 m/s
        assert np.allclose(got, ref, rtol=1e-9, atol=1e-9), np.abs(got - ref).max()


def test_quadratic_rotor_loads_match_control_model(tc1):
    P = hifi.pack_hifi(tc1, rotor_model="quadratic")
    x = perturbed_state(tc1, P, 1)
    d = hifi.diagnostics(0.0, x, (np.zeros((NV, NR)), no_wind()), P)
    s = hifi.unpack(x)
    for i in range(NV):
        rho = isa_density(-s.p[i, 2])  # density at each vehicle's own altitude
        T, Q = quadratic_forces(s.rotor_speed[i], tc1.rotor_layout.upper, tc1.rotor, rho)
        assert np.allclose(d.rotor_thrust[i], T, rtol=1e-13)
        assert np.allclose(d.rotor_torque[i], Q, rtol=1e-13)
        assert np.allclose(d.shaft_power[i], Q * s.rotor_speed[i], rtol=1e-13)
        R = quat_to_rotmat(s.q[i])
        assert np.allclose(d.thrust_ned[i], -T.sum() * R[:, 2], rtol=1e-13)


@pytest.mark.parametrize("rotor_model", ["quadratic", "bemt"])
def test_initial_state_is_an_equilibrium(tc1, rotor_model):
    # trim attitude + hover rotor speeds + load at its static position: nothing accelerates
    P = hifi.pack_hifi(tc1, rotor_model=rotor_model)
    x0 = hifi.initial_state(tc1, trim_for(tc1), P)
    s = hifi.unpack(x0)
    d = hifi.diagnostics(0.0, x0, (s.rotor_speed, no_wind()), P)
    assert np.abs(d.x_dot).max() < 1e-9
    assert d.n_fail == 0
    assert np.allclose(d.thrust_ned, trim_for(tc1).u_bar, rtol=1e-9)
    assert np.allclose(d.tension, trim_for(tc1).tension, rtol=1e-4)  # trim: Lemma 1 geometry


def test_rotor_moment_signs(tc1):
    # more thrust on rotor 1 (front right, upper, CCW): roll left (p_dot < 0), pitch up
    # (q_dot > 0) and, from its extra reaction torque, yaw right (r_dot > 0, clockwise from above)
    P = hifi.pack_hifi(tc1, rotor_model="quadratic")
    x0 = hifi.initial_state(tc1, trim_for(tc1), P)
    s = hifi.unpack(x0)
    cmd = s.rotor_speed.copy()
    x = x0.copy()
    x[hifi.vehicle_offset(0) + hifi.IDX_ROTOR] *= 1.1  # rotor 1 of vehicle 1, spin +1
    wd = hifi.rhs(0.0, x, (cmd, no_wind()), P)[hifi.vehicle_offset(0) + hifi.IDX_W:][:3]
    J = tc1.vehicle.J
    M = J @ wd  # at zero rates
    r1 = tc1.rotor_layout.positions_b(tc1.vehicle.cg)[0]
    dT = tc1.rotor.kT_up * isa_density(15.0) / tc1.rotor.rho_ref * (1.1**2 - 1) * s.rotor_speed[0, 0] ** 2
    dQ = dT * tc1.rotor.kQ / tc1.rotor.kT_up
    assert r1[0] > 0 and r1[1] > 0 and tc1.rotor_layout.spin[0] == 1
    assert np.allclose(M, [-r1[1] * dT, r1[0] * dT, +dQ], rtol=1e-9)


def test_rotor_inflow_sees_rotation(tc1):
    # pure yaw rate: the hubs move edgewise at |omega x r|, so the BEMT thrust changes
    P = hifi.pack_hifi(tc1, rotor_model="bemt")
    x0 = hifi.initial_state(tc1, trim_for(tc1), P)
    s = hifi.unpack(x0)
    u = (s.rotor_speed, no_wind())
    x = x0.copy()
    x[hifi.vehicle_offset(0) + hifi.IDX_W + 2] = 3.0  # 3 rad/s * 0.976 m = 2.9 m/s edgewise
    T_still = hifi.diagnostics(0.0, x0, u, P).rotor_thrust[0]
    T_spin = hifi.diagnostics(0.0, x, u, P).rotor_thrust[0]
    assert np.all(T_spin > T_still + 0.1)  # edgewise flow adds the V_xy^2 terms of the blade element


@njit(cache=True)
def _three_body(t, x, u, p):
    """Design model (3), (5), (8): point vehicles with constant thrust u (2, 3), Hooke cables."""
    m, ml, K, L = p
    xd = np.empty(18)
    rl, vl = x[12:15], x[15:18]
    f_load = np.zeros(3)
    for i in range(2):
        r, v = x[6 * i:6 * i + 3], x[6 * i + 3:6 * i + 6]
        c = rl - r
        n = np.sqrt(c @ c)
        f_l = K * (n - L) * c / n if n > L else np.zeros(3)  # (8)
        xd[6 * i:6 * i + 3] = v
        xd[6 * i + 3:6 * i + 6] = (f_l + u[i]) / m  # (3)
        xd[6 * i + 5] += G0
        f_load -= f_l
    xd[12:15] = vl
    xd[15:18] = f_load / ml  # (5)
    xd[17] += G0
    return xd


def test_rigid_plant_reduces_to_point_masses(tc1):
    # hooks at the CG (Table 1), no drag, no cable damping, rotor speeds held at their
    # commands (no motor transient), constant density (gamma = 1): each rigid body then feels
    # no moment, keeps its attitude, and its thrust is a constant vector; the translational
    # motion must be the design model's three-body motion.
    sc = tc1.replace(**{"drag": False, "cable.damping": 0.0, "atmosphere.use_isa": False,
                        "atmosphere.rho_const": tc1.rotor.rho_ref})
    P = hifi.pack_hifi(sc, rotor_model="quadratic")
    s = hifi.unpack(hifi.initial_state(sc, trim_for(sc), P))
    v0 = np.array([[0.5, 0.2, -0.3], [-0.2, 0.4, 0.1]])
    vl0 = np.array([0.3, -0.2, 0.0])
    x = hifi.pack(s.p, v0, s.q, s.omega_b, s.rotor_speed, s.p_load, vl0)
    u_h = (s.rotor_speed, no_wind())
    thrust = hifi.diagnostics(0.0, x, u_h, P).thrust_ned
    y = np.concatenate([s.p[0], v0[0], s.p[1], v0[1], s.p_load, vl0])
    pm = (sc.vehicle.mass, sc.payload.mass, sc.cable.stiffness, sc.cable.length)
    dt = sc.sim.dt
    swing = 0.0
    for k in range(2000):  # 10 s
        x, n_fail = hifi.step(k * dt, x, u_h, P, dt)
        y = rk4_step(_three_body, k * dt, y, thrust, pm, dt)
        assert n_fail == 0
        swing = max(swing, np.linalg.norm(x[hifi.load_offset(NV):][:3] - s.p_load))
    st = hifi.unpack(x)
    assert swing > 0.05  # the formation really moved
    assert np.allclose(st.p[0], y[0:3], atol=1e-8)
    assert np.allclose(st.p[1], y[6:9], atol=1e-8)
    assert np.allclose(st.p_load, y[12:15], atol=1e-8)
    assert np.allclose(st.v_load, y[15:18], atol=1e-8)
    assert np.allclose(st.q, s.q, atol=1e-10)  # attitude held: no moments


def test_undriven_undamped_system_conserves_energy(tc1):
    # rotors stopped, no drag, C = 0, hooks 0.4 m off the CG so the cables also spin the
    # bodies: kinetic + rotational + gravitational + elastic energy is constant. The vehicles
    # are thrown up and the cables snap taut and slack again; each taut/slack switch is a kink
    # RK4 integrates at first order, so the step is 0.5 ms here (error 5e-4 J; 0.19 J at 5 ms).
    # A wrong-signed hook torque would change the energy by ~1e2 J per second.
    sc = tc1.replace(**{"drag": False, "cable.damping": 0.0, "vehicle.hook": [0.1, -0.05, -0.55]})
    P = hifi.pack_hifi(sc, rotor_model="quadratic")
    s = hifi.unpack(hifi.initial_state(sc, trim_for(sc), P))
    p_load = s.p_load + np.array([0.0, 0.0, 0.45])  # hooks 0.4 m lower: cables taut by ~5 cm
    x = hifi.pack(s.p, [[0.0, 0.3, -1.0], [0.2, -0.3, -1.5]], s.q, [[0.3, -0.2, 0.5], [-0.4, 0.1, 0.2]],
                  np.zeros((NV, NR)), p_load, [0.5, 0.0, 0.0])
    u = (np.zeros((NV, NR)), no_wind())
    E0 = hifi.energy(x, P)
    dt = 0.0005
    dE, T_max = 0.0, 0.0
    for k in range(6000):  # 3 s
        x, _ = hifi.step(k * dt, x, u, P, dt)
        if k % 10 == 0:
            dE = max(dE, abs(hifi.energy(x, P) - E0))
            T_max = max(T_max, hifi.diagnostics(0.0, x, u, P).tension.max())
    assert T_max > 3e3  # the cables worked
    assert dE < 5e-3  # [J], against ~1e2 J exchanged between kinetic, rotational and elastic


def test_slack_cables_leave_load_in_free_fall(tc1):
    P = hifi.pack_hifi(tc1.replace(drag=False), rotor_model="quadratic")
    s = hifi.unpack(hifi.initial_state(tc1, trim_for(tc1), P))
    x = hifi.pack(s.p, s.v, s.q, s.omega_b, s.rotor_speed, s.p_load - [0.0, 0.0, 2.0], [1.0, 0.0, -3.0])
    d = hifi.diagnostics(0.0, x, (s.rotor_speed, no_wind()), P)
    assert np.all(d.tension == 0.0)
    assert np.array_equal(d.load_acceleration, [0.0, 0.0, G0])
    # the vehicles lose the cable pull: their acceleration is the thrust alone
    for i in range(NV):
        o = hifi.vehicle_offset(i)
        assert np.allclose(d.x_dot[o + 3:o + 6], d.thrust_ned[i] / tc1.vehicle.mass + [0, 0, G0], atol=1e-12)


def test_step_is_rk4_of_rhs_with_unit_quaternions(tc1):
    P = hifi.pack_hifi(tc1, rotor_model="quadratic")
    x = perturbed_state(tc1, P, 3)
    u = (np.full((NV, NR), 230.0), no_wind())
    x1, n = hifi.step(0.0, x, u, P, 0.005)
    x_ref, n_ref = rk4_step_flagged(hifi.rhs_flagged, 0.0, x, u, P, 0.005)
    for i in range(NV):
        o = hifi.vehicle_offset(i) + hifi.IDX_Q
        assert abs(np.linalg.norm(x1[o:o + 4]) - 1.0) < 1e-15
        x_ref[o:o + 4] /= np.linalg.norm(x_ref[o:o + 4])
    assert np.allclose(x1, x_ref, rtol=0, atol=1e-13)
    assert n == n_ref == 0


def test_motor_lag(tc1):
    P = hifi.pack_hifi(tc1, rotor_model="quadratic")
    x = hifi.initial_state(tc1, trim_for(tc1), P)
    s = hifi.unpack(x)
    cmd = s.rotor_speed + 20.0
    xd = hifi.rhs(0.0, x, (cmd, no_wind()), P)
    o = hifi.vehicle_offset(1) + hifi.IDX_ROTOR
    assert np.allclose(xd[o:o + NR], 20.0 / tc1.motor.tau, rtol=1e-12)


def test_failure_is_reported(tc1):
    P = hifi.pack_hifi(tc1, rotor_model="bemt")
    x = hifi.initial_state(tc1, trim_for(tc1), P)
    x[hifi.vehicle_offset(1) + hifi.IDX_ROTOR + 3] = np.nan
    u = (hifi.unpack(x).rotor_speed, no_wind())
    x1, n_fail = hifi.step(0.0, x, u, P, 0.005)
    assert n_fail > 0
    assert not np.all(np.isfinite(x1))
    assert hifi.diagnostics(0.0, x, u, P).n_fail > 0


def test_bad_rotor_model_is_refused(tc1):
    with pytest.raises(ScenarioError, match="rotor_model"):
        hifi.pack_hifi(tc1, rotor_model="momentum")


def test_parameter_array_round_trip(tc1):
    d = hifi.describe(hifi.pack_hifi(tc1))
    assert np.array_equal(d["J"], tc1.vehicle.J)
    assert np.array_equal(d["r_rotor_b"], tc1.rotor_layout.positions_b(tc1.vehicle.cg))
    assert list(d["partner"]) == [4, 5, 6, 7, 0, 1, 2, 3]
    assert d["r_cp_b"] == pytest.approx([0.0, 0.0, -0.025])


def test_warm_start_memory_keeps_runs_repeatable(tc1):
    # the BEMT inflow warm start lives in params: fresh (or reset) params repeat a run bit for
    # bit; reused params differ only at the inflow solver's tolerance
    def fly(P):
        x = perturbed_state(tc1, P, 4)
        u = (np.full((NV, NR), 240.0), np.full((NV + 1, 3), 1.0))
        for k in range(100):
            x, n_fail = hifi.step(k * 0.005, x, u, P, 0.005)
            assert n_fail == 0
        return x

    P = hifi.pack_hifi(tc1, rotor_model="bemt")
    a = fly(P)
    b = fly(P)  # memory left over from the first run
    hifi.reset_warm_start(P)
    c = fly(P)
    assert np.array_equal(a, fly(hifi.pack_hifi(tc1, rotor_model="bemt")))
    assert np.array_equal(a, c)
    assert np.allclose(a, b, rtol=0, atol=1e-8)
