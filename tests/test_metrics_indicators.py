"""Indicators of Section 3.2 on synthetic signals with known values."""
from __future__ import annotations

import math

import numpy as np
import pytest

from slungload import load_scenario
from slungload.control.reference import make_reference
from slungload.metrics.indicators import (
    FINISHED_KEY, RAD2DEG, compute_indicators, error_norm, first_entry_time, load_factor,
    maneuver_time, mission_end_time, settling_time, swing_angle, swing_rate, trapezoid,
)
from slungload.model.geometry import trim_for
from slungload.scenario.spec import G0
from slungload.sim.result import EndReason, ResultBuilder

TC1 = load_scenario("tc1")
TRIM = trim_for(TC1)
REF_POINT = np.array([0.0, 0.0, -11.3895])
FS = 200.0  # recording rate [Hz]


def _abs_sin_integral(U):
    """∫_0^U |sin u| du = 2k + 1 - cos(U - kπ), k = floor(U/π)."""
    k = math.floor(U / math.pi)
    return 2 * k + 1 - math.cos(U - k * math.pi)


def _swung_formation(theta, theta_dot):
    """Vehicles at their trim slots about REF_POINT, load rotated by θ about r_1 - r_2.

    The load swings rigidly about the line through the two vehicles (cable lengths kept), so
    the swing angle of Section 3.2 is θ itself, positive about r_1 - r_2.
    """
    r1, r2 = REF_POINT + TRIM.d_bar
    mid = 0.5 * (r1 + r2)
    b = (r1 - r2) / np.linalg.norm(r1 - r2)
    down = REF_POINT + TRIM.load_offset - mid
    side = np.cross(b, down)
    theta = np.asarray(theta)[..., None]
    theta_dot = np.asarray(theta_dot)[..., None]
    r_load = mid + down * np.cos(theta) + side * np.sin(theta)
    v_load = theta_dot * (-down * np.sin(theta) + side * np.cos(theta))
    return np.array([r1, r2]), r_load, v_load


def _result(t, r_vehicles, v_vehicles, r_load, v_load, r_ref, v_ref, scenario=TC1,
            shaft_power=None, waypoint_index=None, extras=None):
    b = ResultBuilder(scenario)
    for k in range(t.size):
        row = dict(t=t[k], r_vehicles=r_vehicles[k], v_vehicles=v_vehicles[k], r_load=r_load[k],
                   v_load=v_load[k], a_load=np.zeros(3), r_ref=r_ref[k], v_ref=v_ref[k],
                   a_ref=np.zeros(3), tension=np.zeros(2), thrust_cmd=np.zeros((2, 3)),
                   thrust=np.zeros((2, 3)),
                   waypoint_index=0 if waypoint_index is None else waypoint_index[k])
        if shaft_power is not None:
            row["shaft_power"] = shaft_power[k]
        for name, arr in (extras or {}).items():
            row[name] = arr[k]
        b.append(**row)
    return b.build(EndReason.TIME_UP)


# --------------------------------------------------------------------------- swing angle
def test_swing_angle_zero_at_trim_and_sign_about_r1_minus_r2():
    r_veh = REF_POINT + TRIM.d_bar
    r_load = REF_POINT + TRIM.load_offset
    assert swing_angle(r_veh, r_load) == pytest.approx(0.0, abs=1e-15)
    # TC1 vehicles: r_1 - r_2 points west (-y); a right-handed turn about west carries a load
    # hanging below them towards the south (-x): that is a positive swing
    assert swing_angle(r_veh, r_load + [-1.0, 0.0, 0.0]) > 0
    assert swing_angle(r_veh, r_load + [1.0, 0.0, 0.0]) < 0
    # swapping the vehicles reverses r_1 - r_2 and with it the sign
    assert swing_angle(r_veh[::-1], r_load + [-1.0, 0.0, 0.0]) < 0
    theta = np.linspace(-1.2, 1.2, 25)
    veh, load, _ = _swung_formation(theta, np.zeros_like(theta))
    np.testing.assert_allclose(swing_angle(np.broadcast_to(veh, (25, 2, 3)), load), theta, atol=1e-12)


def test_swing_angle_invariant_under_yaw_and_translation():
    rng = np.random.default_rng(3)
    theta = 0.3
    veh, load, _ = _swung_formation(theta, 0.0)
    for _ in range(5):
        psi = rng.uniform(-math.pi, math.pi)
        Rz = np.array([[math.cos(psi), -math.sin(psi), 0], [math.sin(psi), math.cos(psi), 0], [0, 0, 1]])
        shift = rng.normal(size=3) * 10
        assert swing_angle(veh @ Rz.T + shift, load @ Rz.T + shift) == pytest.approx(theta, abs=1e-12)


def test_swing_rate_analytic_matches_finite_difference():
    # smooth, unrelated motions of all three bodies about the trim geometry
    rng = np.random.default_rng(7)
    amp = rng.normal(scale=3.0, size=(3, 3))
    freq = rng.uniform(0.3, 2.0, size=(3, 3))
    phase = rng.uniform(0, 2 * math.pi, size=(3, 3))
    base = np.vstack([REF_POINT + TRIM.d_bar, REF_POINT + TRIM.load_offset])

    def bodies(t):
        arg = freq[None] * t[:, None, None] + phase[None]
        return base[None] + amp[None] * np.sin(arg), amp[None] * freq[None] * np.cos(arg)

    t = np.linspace(0.0, 10.0, 2001)
    h = 1e-5
    r, v = bodies(t)
    zeta_dot = swing_rate(r[:, :2], v[:, :2], r[:, 2], v[:, 2])
    rp, _ = bodies(t + h)
    rm, _ = bodies(t - h)
    fd = (swing_angle(rp[:, :2], rp[:, 2]) - swing_angle(rm[:, :2], rm[:, 2])) / (2 * h)
    assert np.max(np.abs(zeta_dot)) > 0.1  # the test motion swings the load (|ζ| up to ~15 deg)
    np.testing.assert_allclose(zeta_dot, fd, rtol=0, atol=1e-8)  # FD error ~h² ζ‴ + roundoff ~1e-10


# --------------------------------------------------------------------------- maneuver time
def test_settling_time_dip_below_then_rise():
    t = np.arange(0.0, 10.0, 0.5)
    err = np.where(t < 2.0, 1.0, 0.1)
    err[(t >= 3.0) & (t < 5.0)] = 0.3  # back above between 3 and 5 s
    assert settling_time(t, err, 0.25) == 5.0
    assert first_entry_time(t, err, 0.25) == 2.0
    err[-1] = 0.25  # not strictly below at the end: never settled
    assert math.isnan(settling_time(t, err, 0.25))
    assert settling_time(t, np.zeros_like(t), 0.25) == 0.0
    err = np.full_like(t, 0.1)
    err[4] = np.nan  # a NaN sample counts as above
    assert settling_time(t, err, 0.25) == t[5]


def test_error_norm_zero_at_trim_and_hand_value():
    n = 3
    t = np.arange(n) / FS
    r_veh = np.broadcast_to(REF_POINT + TRIM.d_bar, (n, 2, 3)).copy()
    r_load = np.broadcast_to(REF_POINT + TRIM.load_offset, (n, 3)).copy()
    zeros = np.zeros((n, 3))
    res = _result(t, r_veh, np.zeros((n, 2, 3)), r_load, zeros, np.broadcast_to(REF_POINT, (n, 3)), zeros)
    np.testing.assert_allclose(error_norm(res), 0.0, atol=1e-12)  # Lemma 1: trim CoG = P_r
    # move vehicle 2 by 0.3 m east: δ_2 = -0.3 e_y, ρ = -(m/M) 0.3 e_y
    r_veh[:, 1, 1] += 0.3
    res = _result(t, r_veh, np.zeros((n, 2, 3)), r_load, zeros, np.broadcast_to(REF_POINT, (n, 3)), zeros)
    m, M = TC1.vehicle.mass, TC1.total_mass
    np.testing.assert_allclose(error_norm(res), 0.3 * math.sqrt(1 + (m / M) ** 2), rtol=1e-12)


# --------------------------------------------------------------------------- integrals
def test_indicators_on_a_sinusoidal_swing():
    A, w = math.radians(2.0), math.pi / 2  # 2 deg swing, 4 s period: peaks fall on samples
    t = np.arange(0.0, 40.0 + 0.5 / FS, 1 / FS)
    veh, r_load, v_load = _swung_formation(A * np.sin(w * t), A * w * np.cos(w * t))
    n = t.size
    r_veh = np.broadcast_to(veh, (n, 2, 3))
    v_ref = np.zeros((n, 3))
    v_ref[:, 0] = 2.0 * np.exp(-t / 3.0)  # a decaying error that ends the maneuver ...
    v_ref[t >= 12.0] = 0.0  # ... and the reference comes to rest at t = 12 s, after the error settled
    power = np.zeros((n, 2, 8))
    power[:, 0, :] = 1000.0 + 10.0 * t[:, None]  # Agent 1: 8 kW plus a ramp [W]
    power[:, 1, :] = 5e6  # Agent 2 is not counted
    res = _result(t, r_veh, np.zeros((n, 2, 3)), r_load, v_load, np.broadcast_to(REF_POINT, (n, 3)),
                  v_ref, shaft_power=power)
    ind = compute_indicators(res)
    t_m = ind["t_m"]
    # the error alone settles at ~8.8 s (t_m_tracking); t_m waits for the reference to arrive
    assert ind["t_m_tracking"] == settling_time(t, error_norm(res)) and 5.0 < ind["t_m_tracking"] < 12.0
    assert t_m == pytest.approx(12.0, abs=1e-9)
    deg = RAD2DEG
    assert ind["I_zeta"] == pytest.approx(A * deg / w * _abs_sin_integral(w * t_m), rel=1e-5)
    i_dot = A * deg * (_abs_sin_integral(w * t_m + math.pi / 2) - 1.0)  # ∫|Aω cos ωt| dt
    assert ind["I_zetadot"] == pytest.approx(i_dot, rel=1e-5)
    assert ind["zeta_av"] == pytest.approx(ind["I_zeta"] / t_m, rel=1e-12)
    assert ind["zetadot_av"] == pytest.approx(ind["I_zetadot"] / t_m, rel=1e-12)
    assert ind["zeta_max"] == pytest.approx(2.0, rel=1e-12)
    assert ind["zetadot_max"] == pytest.approx(2.0 * w, rel=1e-12)
    h = np.linalg.norm(TRIM.load_offset - TRIM.d_bar.mean(axis=0))
    assert ind["E_kin_max"] == pytest.approx(0.5 * TC1.payload.mass * (h * A * w) ** 2, rel=1e-12)
    # trapezoid is exact for the linear power: 8 (1000 t + 5 t²) J
    assert ind["E_prop"] == pytest.approx(8 * (1000.0 * t_m + 5.0 * t_m**2) / 3600.0, rel=1e-12)


def test_trapezoid_and_never_settled():
    t = np.linspace(0.0, 2.0, 201)
    assert trapezoid(t, 3.0 * t + 1.0) == pytest.approx(8.0, rel=1e-14)
    assert trapezoid(t, 3.0 * t + 1.0, t_end=1.0) == pytest.approx(2.5, rel=1e-14)
    assert math.isnan(trapezoid(t, t, t_end=float("nan")))
    n = t.size
    r_veh = np.broadcast_to(REF_POINT + TRIM.d_bar, (n, 2, 3))
    r_load = np.broadcast_to(REF_POINT + TRIM.load_offset, (n, 3))
    far = np.broadcast_to(REF_POINT + [5.0, 0.0, 0.0], (n, 3))
    res = _result(t, r_veh, np.zeros((n, 2, 3)), r_load, np.zeros((n, 3)), far, np.zeros((n, 3)))
    ind = compute_indicators(res)
    assert math.isnan(ind["t_m"]) and math.isnan(ind["I_zeta"]) and math.isnan(ind["zeta_av"])
    assert math.isnan(ind["E_prop"])  # no rotor data (point-mass plant)
    assert ind["zeta_max"] == pytest.approx(0.0, abs=1e-12)
    empty = ResultBuilder(TC1).build(EndReason.DIVERGED)  # failed before recording anything
    assert all(math.isnan(v) for v in compute_indicators(empty).values())


def test_load_factor():
    a = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, G0], [G0, 0.0, 0.0], [0.0, 0.0, -G0]])
    np.testing.assert_allclose(load_factor(a), [[0, 0, 1], [0, 0, 0], [-1, 0, 1], [0, 0, 2]], atol=1e-15)


# --------------------------------------------------------------------------- missions
def test_mission_t_m_from_the_generator_and_from_the_record():
    wps = [[0.0, 0.0, -11.39], [6.0, 0.0, -11.39], [6.0, 4.0, -11.39]]
    sc = load_scenario("tc2").replace(**{"reference.kind": "px4", "reference.waypoints": wps})
    d_bar = trim_for(sc).d_bar
    ref = make_reference(sc.reference, REF_POINT, d_bar, sc.px4)
    dt_c, lag = 0.01, 0.7
    r_veh = np.array(wps[0]) + d_bar
    rows = {k: [] for k in ("t", "r", "v", "rl", "rr", "vr", "wp", "fin")}
    s = None
    for k in range(int(45.0 * FS) + 1):
        t = k / FS
        if k % 2 == 0:  # the reference runs at 100 Hz, the record at 200 Hz (zero-order hold)
            s = ref.sample(t, r_veh, r_veh.mean(axis=0), dt_c)
        v_veh = (s.r + d_bar - r_veh) / lag
        for key, val in zip(rows, (t, r_veh.copy(), v_veh, s.r + TRIM.load_offset, s.r, s.v,
                                   s.waypoint_index, float(s.finished))):
            rows[key].append(val)
        r_veh = r_veh + v_veh / FS
    arr = {k: np.array(v) for k, v in rows.items()}
    n = arr["t"].size
    kwargs = dict(scenario=sc, waypoint_index=arr["wp"].astype(int))
    rec = _result(arr["t"], arr["r"], arr["v"], arr["rl"], np.zeros((n, 3)), arr["rr"], arr["vr"],
                  extras={FINISHED_KEY: arr["fin"]}, **kwargs)
    assert len(ref.reached_times) == 3
    assert maneuver_time(rec) == pytest.approx(ref.reached_times[-1], abs=1e-12)
    bare = _result(arr["t"], arr["r"], arr["v"], arr["rl"], np.zeros((n, 3)), arr["rr"], arr["vr"], **kwargs)
    assert abs(mission_end_time(bare) - ref.reached_times[-1]) <= 1 / FS + 1e-12
    assert compute_indicators(rec)["t_m"] == maneuver_time(rec)


def test_t_m_waits_for_the_reference_to_arrive():
    """A formation that tracks a moving reference perfectly has zero error all along; its
    maneuver still ends only when the reference has arrived (quintic: at t_start + duration)."""
    from slungload.control.reference import minimum_jerk
    from slungload.metrics.indicators import reference_arrival_time
    from slungload.model.geometry import trim_for

    t = np.arange(0.0, 30.0 + 0.5 / FS, 1 / FS)
    n = t.size
    tau = np.clip((t - 5.0) / 10.0, 0.0, 1.0)
    s = np.array([minimum_jerk(x)[0] for x in tau])
    r_ref = REF_POINT + np.outer(15.0 * s, [1.0, 0.0, 0.0])
    v_ref = np.zeros((n, 3))
    v_ref[1:-1, 0] = (r_ref[2:, 0] - r_ref[:-2, 0]) * FS / 2  # exact enough; ends at rest
    v_ref[tau >= 1.0] = 0.0
    tr = trim_for(TC1)
    r_veh = r_ref[:, None, :] + tr.d_bar[None, :, :]
    v_veh = np.repeat(v_ref[:, None, :], 2, axis=1)
    r_load = r_veh[:, 0, :] + tr.c_bar[0]
    res = _result(t, r_veh, v_veh, r_load, v_ref, r_ref, v_ref)
    assert reference_arrival_time(res) == pytest.approx(15.0, abs=1 / FS)
    ind = compute_indicators(res)
    assert ind["t_m_tracking"] == 0.0  # the error-only reading says "done at once"
    assert ind["t_m"] == pytest.approx(15.0, abs=1 / FS)
