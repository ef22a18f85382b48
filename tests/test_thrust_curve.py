"""The inner loop's thrust map (px4.thrust_map): the thrust stand, its curve, and Assumption 1.

Assumption 1 of the paper: the inner loop tracks the commanded force u_i "with sufficient
accuracy"; issue 12's bar is 0.2 % of the hover thrust in a steady hover with the paper's noise
(benchmarks/force_tracking.py measures it over 30 s; here a short deterministic run).
"""
import math

import numpy as np
import pytest

from slungload import load_scenario
from slungload.control.flightstack import PX4FlightStack, density_ratio_at
from slungload.control.interfaces import ThrustSetpoint, VehicleMeasurement
from slungload.control.thrust_curve import (disc_air_speeds, inflow_factor, inflow_omega, inflow_table,
                                            stand_curve, thrust_stand, wind_tunnel)
from slungload.model.geometry import trim_for
from slungload.scenario.spec import ScenarioError
from slungload.sim import EndReason, run


@pytest.fixture(scope="module")
def sc():
    return load_scenario("tc1")


@pytest.fixture(scope="module")
def gamma(sc):
    return density_ratio_at(sc, float(sc.initial.r_vehicles[0, 2]))


def test_the_curve_reproduces_the_stand_it_was_built_from(sc, gamma):
    """On and between the stand's speeds, and through the inversion the allocator uses: the BEMT
    pair at the speed the curve gives for an output u delivers u T_max,pair. In axial hover the
    BEMT thrust is exactly quadratic in Omega (lambda = v / Omega R does not depend on Omega), so
    the residual is the inflow solver's tolerance, not a fitting error."""
    c = stand_curve(sc, gamma)
    assert c.residual < 1e-9
    Tp = c.thrust_upper + c.thrust_lower
    assert np.max(np.abs(c.k_pair * c.omega**2 - Tp) / Tp) < 1e-9
    rng = np.random.default_rng(12)
    om = rng.uniform(c.omega[0], c.omega[-1], 25)  # between the stand's points
    Tu, Tl = thrust_stand(sc.rotor, gamma, om)
    assert np.max(np.abs(c.k_pair * om**2 - (Tu + Tl)) / (Tu + Tl)) < 1e-9
    t_max_pair = gamma * (sc.rotor.kT_up + sc.rotor.kT_down) * sc.motor.omega_max**2
    u = rng.uniform(0.05, c.kappa, 25)  # outputs the rotors can reach (kappa < 1)
    Tu, Tl = thrust_stand(sc.rotor, gamma, c.omega_of_output(u))
    np.testing.assert_allclose(Tu + Tl, u * t_max_pair, rtol=1e-9)
    np.testing.assert_allclose(c.output_of_omega(c.omega_of_output(u)), u, rtol=1e-14)
    assert np.all(c.omega_of_output(np.array([c.kappa * 1.001, 1.0])) == sc.motor.omega_max)  # beyond: full speed


def test_the_stand_shows_the_kt_map_short_by_the_coaxial_loss(sc, gamma):
    """tc1 at 15 m: the coaxial pair at the kT map's hover speed makes 1.56 % less than kT_up +
    kT_down; the isolated rotors would make ~21 % more (the wake takes it away)."""
    c = stand_curve(sc, gamma)
    assert c.kappa == pytest.approx(0.9844, abs=2e-4)
    assert c.kappa_upper < 1.0 < c.kappa_lower  # upper under kT_up, lower over kT_down
    iso = sc.rotor.__class__(**{**{f: getattr(sc.rotor, f) for f in sc.rotor.__dataclass_fields__},
                                "coax_lower_from_upper": 0.0, "coax_upper_from_lower": 0.0})
    Iu, Il = thrust_stand(iso, gamma, [233.4])
    assert Iu[0] == pytest.approx(Il[0], rel=1e-12)  # no wake: the same blade, the same thrust
    Tu, Tl = thrust_stand(sc.rotor, gamma, [233.4])
    assert Tu[0] + Tl[0] < Iu[0] + Il[0]  # the wake costs thrust


def test_kappa_does_not_depend_on_the_density(sc, gamma):
    """The inflow residual does not depend on rho, so T scales exactly with rho (rotor.py) and the
    pair over the (gamma-scaled) kT model is the same at any density."""
    a, b = stand_curve(sc, gamma), stand_curve(sc, 0.8 * gamma)
    assert a.kappa == pytest.approx(b.kappa, rel=1e-10)
    assert b.k_pair == pytest.approx(0.8 * a.k_pair, rel=1e-10)


def test_the_stand_on_quadratic_rotors_measures_kt_and_flies_as_kt(sc, gamma):
    """sim.rotor_model = 'quadratic': the plant's rotors are the kT model, the stand gives kappa = 1
    and the "stand" map commands the rotors exactly as "kt" does."""
    c = stand_curve(sc, gamma, "quadratic")
    assert c.kappa == 1.0 and c.residual < 1e-15
    stacks = [PX4FlightStack(sc.replace(**{"px4.thrust_map": tm}), 0, rotor_model="quadratic")
              for tm in ("kt", "stand")]
    _assert_same_commands(*stacks)


def _hover_meas(t, rng):
    q = np.r_[1.0, rng.normal(0, 0.01, 3)]
    return VehicleMeasurement(t=t, p=np.array([0.0, -5.0, -15.0]), v=rng.normal(0, 0.05, 3), q=q / np.linalg.norm(q),
                              omega_b=rng.normal(0, 0.05, 3), a=rng.normal(0, 0.1, 3))


def _assert_same_commands(a, b, telemetry_b=False):
    rng = np.random.default_rng(5)
    u = trim_for(load_scenario("tc1")).u_bar[0]
    for k in range(400):
        t = 0.005 * k
        m = _hover_meas(t, rng)
        if k % 2 == 0:
            sp = ThrustSetpoint(force=u + rng.normal(0, 20.0, 3))
            for s in (a, b):
                s.update_outer(t, m, sp)
        wa = a.update_inner(t, m).omega
        wb = b.update_inner(t, m, rotor_speed=rng.uniform(200, 260, 8) if telemetry_b else None).omega
        assert np.array_equal(wa, wb)


def test_kt_is_todays_map_exactly(sc):
    """px4.thrust_map = "kt" is the stack as it was: Omega_j = Omega_max sqrt(u_j) of the allocated
    outputs, the collective as the outer loop left it, and the rotor-speed telemetry ignored."""
    kt = sc.replace(**{"px4.thrust_map": "kt"})
    a, b = PX4FlightStack(kt, 0), PX4FlightStack(kt, 0)
    _assert_same_commands(a, b, telemetry_b=True)
    assert b.thrust_trim == 0.0 and b.thrust_curve is None
    rng = np.random.default_rng(1)
    m = _hover_meas(10.0, rng)
    cmd = b.update_inner(10.0, m, rotor_speed=np.full(8, 300.0)).omega
    assert np.array_equal(cmd, b.allocation.omega_max * np.sqrt(np.clip(b.outputs, 0.0, 1.0)))
    assert b.allocated[3] == pytest.approx(b.collective_thrust, abs=1e-12)  # no trim added


def test_thrust_map_is_validated():
    with pytest.raises(ScenarioError, match=r"px4\.thrust_map = 'bemt': must be one of"):
        load_scenario("tc1", **{"px4.thrust_map": "bemt"})
    with pytest.raises(ScenarioError, match=r"px4\.thrust_trim_tau"):
        load_scenario("tc1", **{"px4.thrust_trim_tau": -1.0})


def test_the_curve_is_measured_once(sc, gamma):
    assert stand_curve(sc, gamma) is stand_curve(load_scenario("tc1"), gamma)  # cached, not re-measured


def _along_error_pct(res, t0):
    """Mean delivered-minus-commanded thrust along u over t >= t0, % of |u_bar_i|, per vehicle."""
    m = res.t >= t0
    T, u = res.thrust[m], res.thrust_cmd[m]
    un = np.linalg.norm(u, axis=-1)
    along = np.einsum("nvk,nvk->nv", T, u) / un - un
    return 100 * along.mean(axis=0) / np.linalg.norm(trim_for(res.scenario).u_bar, axis=1)


def test_steady_hover_force_error_is_within_assumption_1():
    """tc1 hover, CTC, BEMT plant, the paper's sensor noise, no delay, seed 1 (deterministic):
    the default inner loop delivers the commanded force within 0.2 % of the hover thrust; the kT
    map is 1.5 % short and the curve alone 0.2-0.3 % (the noise part the rpm trim removes)."""
    over = {"reference.offset": [0.0, 0.0, 0.0], "link.delay": 0.0, "sim.t_final": 10.0}
    err = {}
    for tm in ("stand_inflow", "stand_rpm", "stand", "kt"):
        res = run(load_scenario("tc1", **{**over, "px4.thrust_map": tm}))
        assert res.end_reason is EndReason.TIME_UP
        err[tm] = _along_error_pct(res, 4.0)
    assert np.all(np.abs(err["stand_rpm"]) <= 0.2) and np.all(np.abs(err["stand_inflow"]) <= 0.2)
    assert np.all(err["kt"] < -1.0)
    assert np.all(err["stand"] < err["stand_rpm"]) and np.all(err["kt"] < err["stand"])


def test_the_rpm_trim_does_not_take_an_external_force_for_a_thrust_error(sc):
    """The trim compares the rotors with themselves (telemetry through the stand's curve against the
    thrust asked for), never with the accelerometer: an unbalanced pull on the vehicle (a cable
    pulling harder than the commanded force assumes) leaves it at zero on a plant whose rotors are
    the curve, where a hover-thrust estimator would absorb the pull into the "hover thrust"."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_control_flightstack import DT, LoneVehicle, measure

    s = sc.replace(**{"sensors.enabled": False})
    u = trim_for(s).u_bar[0]
    for extra in (0.0, 60.0):  # 60 N more downward pull than u balances
        f_ext = -u - np.array([0.0, 0.0, s.vehicle.mass * 9.80665 - extra])
        stack = PX4FlightStack(s, 0, rotor_model="quadratic")  # default stand_inflow; the plant is kT
        plant = LoneVehicle(s, stack.allocation.density_ratio, f_ext)
        x = plant.hover_state(s.initial.r_vehicles[0], np.array(_trim_q(s)), np.linalg.norm(u))
        for k in range(int(round(2.0 / DT))):
            t = k * DT
            m = measure(plant, x, t)
            if k % 2 == 0:
                stack.update_outer(t, m, ThrustSetpoint(force=u))
            x = plant.step(x, stack.update_inner(t, m, rotor_speed=x[13:21]).omega)
        # the SBUS-free test double delivers the curve exactly: nothing to trim, pull or no pull
        assert abs(stack.thrust_trim) < 1e-10, extra
        np.testing.assert_allclose(plant.thrust_ned(x), u, rtol=2e-3, atol=0.5)
    assert x[5] > 0.5  # the unbalanced pull did move the vehicle (down, NED)


def _trim_q(s):
    from slungload.model.rigidbody import euler_to_quat

    return euler_to_quat(*trim_for(s).euler[0])


# --------------------------------------------------------------------------- the inflow-aware map
def test_the_inflow_table_reproduces_the_wind_tunnel_on_and_between_its_points(sc, gamma):
    """On the grid: factor x the hover pair's thrust is the wind tunnel's BEMT pair thrust, at a speed
    other than the sweep's (T / Omega^2 depends on the advance ratios only: the BEMT equations are
    homogeneous of degree 2), to the inflow solver's tolerance. Between the points (random air
    speeds and rotor speeds in the flight envelope): the bilinear lookup in (lambda_c, mu^2) is
    within its interpolation error, (h^2 / 8) |f''| ~ 5e-5 of the thrust here, bounded by 3e-4."""
    tab = inflow_table(sc, gamma)
    R = sc.rotor.radius
    assert tab.factor[np.argmin(np.abs(tab.lam)), 0] == 1.0
    om = 250.0
    T0 = sum(a[0] for a in wind_tunnel(sc.rotor, gamma, om, 0.0, 0.0))
    rng = np.random.default_rng(3)
    idx = [(int(i), int(k)) for i, k in zip(rng.integers(0, tab.lam.size, 12), rng.integers(0, tab.mu.size, 12))]
    for i, k in idx:
        Tu, Tl = wind_tunnel(sc.rotor, gamma, om, tab.lam[i] * om * R, tab.mu[k] * om * R)
        assert Tu[0] + Tl[0] == pytest.approx(tab.factor[i, k] * T0, rel=1e-9)
        assert tab.lookup(tab.lam[i] * om * R, tab.mu[k] * om * R, om) == pytest.approx(tab.factor[i, k], rel=1e-12)
    om_r = rng.uniform(180.0, 300.0, 20)
    vz, ve = rng.uniform(-3.0, 3.0, 20), rng.uniform(0.0, 6.0, 20)
    for w, a, b in zip(om_r, vz, ve):
        Tu, Tl = wind_tunnel(sc.rotor, gamma, w, a, b)
        T0 = sum(x[0] for x in wind_tunnel(sc.rotor, gamma, w, 0.0, 0.0))
        assert tab.lookup(a, b, w) == pytest.approx((Tu[0] + Tl[0]) / T0, rel=3e-4)


def test_at_rest_the_inflow_map_is_the_hover_curve(sc, gamma):
    """factor(0, 0) = 1: with the navigation velocity zero the "stand_inflow" stack commands the
    rotors as "stand_rpm" does (to the bilinear weights' rounding) and trims the same."""
    tab = inflow_table(sc, gamma)
    for w in (150.0, 233.4, 330.0):
        assert inflow_factor(tab.packed(), 0.0, 0.0, w) == pytest.approx(1.0, abs=1e-14)
    a, b = (PX4FlightStack(sc.replace(**{"px4.thrust_map": tm}), 0) for tm in ("stand_rpm", "stand_inflow"))
    rng = np.random.default_rng(5)
    u = trim_for(sc).u_bar[0]
    for k in range(300):
        t = 0.005 * k
        q = np.r_[1.0, rng.normal(0, 0.01, 3)]
        m = VehicleMeasurement(t=t, p=np.zeros(3), v=np.zeros(3), q=q / np.linalg.norm(q),
                               omega_b=rng.normal(0, 0.05, 3), a=np.zeros(3))
        if k % 2 == 0:
            sp = ThrustSetpoint(force=u + rng.normal(0, 20.0, 3))
            a.update_outer(t, m, sp)
            b.update_outer(t, m, sp)
        speeds = rng.uniform(200, 260, 8)
        np.testing.assert_allclose(b.update_inner(t, m, rotor_speed=speeds).omega,
                                   a.update_inner(t, m, rotor_speed=speeds).omega, rtol=1e-13, atol=1e-5)
        # atol: a rotor at u ~ 1e-16 turns last bits into Omega_max sqrt(eps) ~ 1e-6 rad/s
        assert b.thrust_trim == pytest.approx(a.thrust_trim, rel=1e-10, abs=1e-15)


def test_on_quadratic_rotors_the_inflow_factor_is_one_everywhere(sc, gamma):
    tab = inflow_table(sc, gamma, "quadratic")
    assert np.all(tab.factor == 1.0)
    rng = np.random.default_rng(2)
    for a, b, w in zip(rng.uniform(-5, 5, 20), rng.uniform(0, 10, 20), rng.uniform(100, 330, 20)):
        assert inflow_factor(tab.packed(), a, b, w) == pytest.approx(1.0, abs=1e-15)


def test_the_inflow_inversion_delivers_the_output_on_the_wind_tunnel(sc, gamma):
    """Omega from inflow_omega, put on the wind tunnel at the same air speeds, makes the pair thrust
    the output asks for, u T_max,pair: to the table's interpolation error (<= 4e-5 at these points,
    bounded by 1e-4) and the fixed point's (1e-6), where the hover
    curve alone misses by the inflow factor (~0.5 % at 1.8 m/s edgewise)."""
    curve, pk = stand_curve(sc, gamma), inflow_table(sc, gamma).packed()
    om_max = sc.motor.omega_max
    t_max_pair = gamma * (sc.rotor.kT_up + sc.rotor.kT_down) * om_max**2
    for u, vz, ve in ((0.3, 0.0, 1.8), (0.35, -0.16, 0.0), (0.4, 1.0, 3.0), (0.25, -1.5, 4.0)):
        w = inflow_omega(pk, curve.kappa, om_max, u, vz, ve)
        Tu, Tl = wind_tunnel(sc.rotor, gamma, w, vz, ve)
        assert Tu[0] + Tl[0] == pytest.approx(u * t_max_pair, rel=1e-4)
        Tu, Tl = wind_tunnel(sc.rotor, gamma, float(curve.omega_of_output(np.array([u]))[0]), vz, ve)
        assert abs((Tu[0] + Tl[0]) / (u * t_max_pair) - 1.0) > 1e-3  # the hover stand alone misses


def test_disc_air_speeds_rotate_the_navigation_velocity_into_the_body(sc):
    """Level: V_z = climb rate, V_xy = ground speed; rolled 90 deg: a climb is edgewise."""
    from slungload.model.rigidbody import euler_to_quat

    vz, ve = disc_air_speeds(np.array([1.0, 0.0, 0.0, 0.0]), np.array([3.0, 4.0, -2.0]))
    assert vz == pytest.approx(2.0) and ve == pytest.approx(5.0)
    vz, ve = disc_air_speeds(np.asarray(euler_to_quat(math.pi / 2, 0.0, 0.0)), np.array([0.0, 0.0, -2.0]))
    assert vz == pytest.approx(0.0, abs=1e-12) and ve == pytest.approx(2.0)


def test_the_inflow_table_is_built_once(sc, gamma):
    assert inflow_table(sc, gamma) is inflow_table(load_scenario("tc1"), gamma)


def _move_error_pct(res, t0, t1, t_lp=1.0):
    """Max over [t0 + t_lp, t1] of the t_lp running mean of the along-u error, % of |u_bar_i|."""
    T, u = res.thrust, res.thrust_cmd
    un = np.linalg.norm(u, axis=-1)
    along = 100 * (np.einsum("nvk,nvk->nv", T, u) / un - un) / np.linalg.norm(trim_for(res.scenario).u_bar, axis=1)
    n = int(round(t_lp / np.median(np.diff(res.t))))
    c = np.cumsum(np.insert(along, 0, 0.0, axis=0), axis=0)
    lp, tl = (c[n:] - c[:-n]) / n, res.t[n - 1:]
    m = (tl >= t0 + t_lp) & (tl <= t1)
    return np.abs(lp[m]).max(axis=0)


def test_a_maneuvering_run_tracks_the_commanded_force():
    """tc1, CTC, the paper's quintic move (5-15 s, up to 1.9 m/s, tilted discs), the paper's noise and
    set-up: the inflow-aware map keeps the low-passed force error within issue 12's 0.2 % of the
    hover thrust through the move; the hover stand ("stand_rpm") does not (the moving discs make
    more thrust per Omega^2 than it knows)."""
    over = {"controller": "ctc", "reference.kind": "quintic", "sim.t_final": 15.0}
    err = {}
    for tm in ("stand_inflow", "stand_rpm"):
        res = run(load_scenario("tc1", **{**over, "px4.thrust_map": tm}))
        assert res.end_reason is EndReason.TIME_UP
        err[tm] = _move_error_pct(res, 5.0, 15.0)
    assert np.all(err["stand_inflow"] <= 0.2), err
    assert np.all(err["stand_rpm"] > 0.2), err
