"""Shaped references (control/shaping.py), the tabulated segment both engines interpolate, the
swing bound and the Pareto fronts of report/frontier.py.

Physics checked: the planner's load trajectory is rest to rest with |ẍ| ≤ g tan ζ_max; the
reference point is the load's path plus the pendulum lead (h/g) ẍ across the cable plane; a
nonlinear pendulum hanging from a suspension point that flies the planned reference swings no
more than ζ_max (plus the small-angle model's error); the bound 2 sqrt(D/(g tan ζ)) is the
bang-bang move's duration. Mathematics: quintic Hermite interpolation is exact for quintics and
at its samples; the tabulated segment is C² across its samples.
"""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from slungload import load_scenario
from slungload.control.reference import TabulatedSegment, hermite5, make_reference
from slungload.control.shaping import Shaper, mission_bound_time, optimal_segment, plan_segment, swing_bound_time
from slungload.report.frontier import Point, best_under, pareto_front, scenario_geometry
from slungload.scenario.spec import G0, PX4Params, ReferenceSpec, ScenarioError

TC1 = load_scenario("tc1", **{"reference.kind": "swing-limited"})
SHAPER = Shaper.for_scenario(TC1)
N = SHAPER.frame[:, 0]
H = SHAPER.depth
MOVES = [((0.0, 0.0, -11.0), (15.0, 0.0, -11.0)),  # TC1: across the plane
         ((0.0, 0.0, -11.0), (1.0, 0.0, -11.0)),  # short: the jerk is lowered to keep the snap bound
         ((10.0, 0.0, -11.39), (20.0, -10.0, -11.39)),  # TC2's diagonal segment
         ((20.0, -10.0, -11.39), (20.0, 10.0, -11.39))]  # TC2: within the cable plane (no swing bound)


# --------------------------------------------------------------------------- the bound
def test_bound_is_the_bang_bang_move_and_15_m_at_2_deg_takes_13_2_s():
    """A T²/4 = D for the bang-bang move at A = g tan ζ (accelerate T/2, brake T/2)."""
    for d, z in ((15.0, 2.0), (10.0, 1.0), (3.0, 5.0)):
        T = swing_bound_time(d, z)
        assert G0 * math.tan(math.radians(z)) * T**2 / 4 == pytest.approx(d, rel=1e-12)
    assert round(swing_bound_time(15.0, 2.0), 1) == 13.2
    total, moves = mission_bound_time([[0, 0, 0], [15, 0, 0], [15, 7, 0]], N, 2.0, hold=5.0)
    assert moves[1] == 0.0  # within the plane: the swing bound costs nothing
    assert total == pytest.approx(moves[0] + 15.0)


# --------------------------------------------------------------------------- the planner
@pytest.mark.parametrize("p0, p1", MOVES)
@pytest.mark.parametrize("zeta", [1.0, 2.0, 3.5])
def test_planned_load_is_rest_to_rest_within_the_swing_bound(p0, p1, zeta):
    plan = plan_segment(p0, p1, N, H, zeta, TC1.px4)
    t = np.linspace(-0.5, plan.duration + 0.5, 6001)
    x = plan.load_path(t)
    A = G0 * math.tan(math.radians(zeta))
    across = abs(float(N @ plan.u))
    # |n·ẍ| ≤ g tan ζ_max, and every limit the plan states holds
    assert np.max(np.abs(x[2])) * across <= A * (1 + 1e-9)
    assert np.max(np.abs(x[1])) <= plan.speed * (1 + 1e-9)
    assert np.max(np.abs(x[2])) <= plan.accel * (1 + 1e-9)
    assert np.max(np.abs(x[3])) <= plan.jerk * (1 + 1e-9)
    assert np.max(np.abs(x[4])) <= plan.snap * (1 + 1e-9)
    # rest to rest: from 0 at rest to the segment's length at rest
    length = float(np.linalg.norm(np.subtract(p1, p0)))
    np.testing.assert_allclose(plan.load_path([0.0])[:, 0], 0.0, atol=1e-15)
    end = plan.load_path([plan.duration * (1 - 1e-12)])[:, 0]
    assert end[0] == pytest.approx(length, abs=1e-9 * length)
    np.testing.assert_allclose(end[1:], 0.0, atol=1e-8)
    # the states are each other's derivatives (the exact integration of the crackle)
    dt = t[1] - t[0]
    for k in range(4):  # x_k(t) = ∫ x_{k+1}: cumulative trapezoid, error O(dt) at the crackle's jumps
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (x[k + 1][1:] + x[k + 1][:-1]) * dt)])
        scale = 1.0 + np.max(np.abs(x[k]))
        assert np.max(np.abs(integral - x[k])) <= 1e-3 * scale, k


def test_plan_duration_is_near_the_bound():
    """The smooth plan costs the S-curve's jerk phases and two averaging windows over the bound."""
    p0, p1 = MOVES[0]
    for zeta in (1.0, 2.0, 3.0):
        plan = plan_segment(p0, p1, N, H, zeta, TC1.px4)
        T0 = swing_bound_time(15.0, zeta)
        assert T0 < plan.duration < T0 + 3.5 * plan.window


def test_reference_point_is_the_load_path_plus_the_pendulum_lead():
    for p0, p1 in MOVES:
        h, rows = SHAPER.tabulate(np.array(p0), np.array(p1))
        plan = SHAPER.plan(p0, p1)
        t = np.arange(rows.shape[0]) * h
        x = plan.load_path(t)
        inside = t < plan.duration
        lead = (H / G0) * float(N @ plan.u)
        load = np.asarray(p0) + np.outer(x[0], plan.u)
        expect = load + lead * np.outer(x[2], N)
        np.testing.assert_allclose(rows[inside, 0:3], expect[inside], atol=1e-9)
        np.testing.assert_allclose(rows[inside, 3:6], np.outer(x[1], plan.u)[inside] + lead * np.outer(x[3], N)[inside],
                                   atol=1e-9)
        np.testing.assert_allclose(rows[inside, 6:9], np.outer(x[2], plan.u)[inside] + lead * np.outer(x[4], N)[inside],
                                   atol=1e-9)
        np.testing.assert_array_equal(rows[-1], np.concatenate([p1, np.zeros(6)]))
    # without the lead the reference is the load's path
    sh = Shaper.for_scenario(load_scenario("tc1", **{"reference.kind": "swing-limited",
                                                     "reference.pendulum_lead": False}))
    h, rows = sh.tabulate(np.array(MOVES[0][0]), np.array(MOVES[0][1]))
    x = sh.plan(*MOVES[0]).load_path(np.arange(rows.shape[0]) * h)
    np.testing.assert_allclose(rows[:-1, 0], MOVES[0][0][0] + x[0][:-1], atol=1e-9)


def _pendulum_peak(p0, p1, zeta):
    """Peak swing [deg] of a rigid pendulum of length h across the plane, its pivot flying the
    planned reference point's motion along n: h θ̈ = -g sin θ - ẍ_p cos θ, from rest."""
    plan = dataclasses.replace(SHAPER, spec=ReferenceSpec(kind="swing-limited", zeta_max_deg=zeta)).plan(p0, p1)
    tg = np.linspace(0.0, plan.duration, 40001)
    _, _, a = plan.reference(tg)
    a_n = a @ N

    def rhs(t, y):
        ap = np.interp(t, tg, a_n, right=0.0)
        return [y[1], -(G0 * math.sin(y[0]) + ap * math.cos(y[0])) / H]

    sol = solve_ivp(rhs, (0.0, plan.duration + 20.0), [0.0, 0.0], max_step=0.004, rtol=1e-10, atol=1e-12)
    return math.degrees(np.max(np.abs(sol.y[0])))


@pytest.mark.parametrize("zeta", [1.0, 2.0, 4.0])
def test_pendulum_flown_on_the_plan_keeps_its_swing_within_the_bound(zeta):
    """The flat-output plan is exact for the linearised pendulum; the nonlinear one exceeds ζ_max
    by the small-angle error only (tan ζ vs ζ, the cos θ factor): well under 1 % of ζ_max. No
    residual swing after the move either (the peak covers 20 s after it)."""
    for p0, p1 in MOVES[:3]:
        peak = _pendulum_peak(p0, p1, zeta)
        assert peak <= zeta * 1.01 + 0.01
        assert peak >= 0.8 * zeta * (abs(float(N @ np.subtract(p1, p0))) > 5)  # it does use the budget


# --------------------------------------------------------------------------- the swing-optimal (LP) plan
def _bounds_of(plan, q):
    """A_u, P (the suspension points' acceleration bound) of a plan across the plane (N·u = 1)."""
    return plan.accel, min((1.0 + q) * plan.accel, TC1.px4.MPC_ACC_HOR)


@pytest.mark.parametrize("jerk_max", [0.0, 2.0])
def test_swing_optimal_plan_meets_its_bounds_and_is_rest_to_rest(jerk_max):
    """The LP's bounds hold at its grid points; between them to the interpolation error of the
    piecewise-constant crackle (a 60-step grid here: under 1 %). Rest to rest at both ends."""
    p0, p1, q = (0.0, 0.0, -11.0), (3.0, 0.0, -11.0), 3.0
    plan = optimal_segment(p0, p1, N, H, 2.0, TC1.px4, True, q, jerk_max, n_grid=60)
    A, P = _bounds_of(plan, q)
    t = np.linspace(0.0, plan.duration, 6001)
    x = plan.load_path(t)
    c = H / G0
    assert np.max(np.abs(x[2])) <= A * 1.01
    assert np.max(np.abs(x[1])) <= plan.speed
    assert np.max(np.abs(x[2] + c * x[4])) <= P * 1.01  # the suspension points' acceleration
    if jerk_max:
        tg = plan.breaks[:-1]
        ends = plan.load_path(tg)[3], plan.load_path(plan.breaks[1:])[3]
        for j in ends:  # x⃛ + c x⁽⁵⁾ at both ends of each step, where the LP bounds it
            assert np.max(np.abs(j + c * plan.crackles)) <= jerk_max * (1 + 1e-5)
    np.testing.assert_allclose(plan.load_path([0.0])[:, 0], 0.0, atol=1e-12)
    end = plan.load_path([plan.duration * (1 - 1e-12)])[:, 0]
    assert end[0] == pytest.approx(3.0, rel=1e-6)
    scale = [1.0, 1.0 / plan.duration, 1.0 / plan.duration**2, 1.0 / plan.duration**3, 1.0 / plan.duration**4]
    np.testing.assert_allclose(end[1:] / np.array(scale[1:]), 0.0, atol=1e-5 * 3.0)


def test_swing_optimal_duration_lies_between_the_bound_and_the_averaged_s_curve():
    """Same bounds: the bang-bang move is a lower bound, and the averaged S-curve (which meets
    them in continuous time) an upper one, up to the bisection's tolerance and the grid."""
    p0, p1 = (0.0, 0.0, -11.0), (3.0, 0.0, -11.0)
    for q in (1.0, 3.0):
        opt = optimal_segment(p0, p1, N, H, 2.0, TC1.px4, True, q, n_grid=60)
        old = plan_segment(p0, p1, N, H, 2.0, TC1.px4, True, q)
        assert swing_bound_time(3.0, 2.0) < opt.duration <= old.duration * (1 + 2e-3)


def test_swing_optimal_approaches_the_bang_bang_bound_as_the_lead_bound_grows():
    """With the suspension points free to accelerate by (1 + q) A (no MPC_ACC_HOR cap), the
    swing's reversal takes about 2 sqrt(2 (h/g) A / ((1 + q) A)): the gap to the bound shrinks
    with q, towards zero."""
    px4 = dataclasses.replace(TC1.px4, MPC_ACC_HOR=1e3)
    p0, p1 = (0.0, 0.0, -11.0), (1.5, 0.0, -11.0)
    T0 = swing_bound_time(1.5, 2.0)
    gaps = [optimal_segment(p0, p1, N, H, 2.0, px4, True, q, n_grid=80).duration - T0 for q in (1.0, 10.0, 100.0)]
    assert 0 < gaps[2] < gaps[1] < gaps[0]
    assert gaps[2] < 2.0 * 2.0 * math.sqrt(2.0 * H / G0 / 101.0)  # of the order of one reversal


def test_preview_reads_the_feed_forward_ahead_and_leaves_r_v():
    sc = load_scenario("tc1", **{"reference.kind": "swing-limited", "reference.preview": 0.2})
    sh, sh0 = Shaper.for_scenario(sc), SHAPER
    p0, p1 = np.array(MOVES[0][0]), np.array(MOVES[0][1])
    h, rows = sh.tabulate(p0, p1)
    _, rows0 = sh0.tabulate(p0, p1)
    np.testing.assert_array_equal(rows[:, 0:6], rows0[:, 0:6])
    plan = sh0.plan(p0, p1)
    np.testing.assert_allclose(rows[:, 6:9], plan.reference(np.arange(rows.shape[0]) * h + 0.2)[2], atol=1e-12)


def test_planner_refuses_a_bound_with_no_margin_for_the_lead():
    with pytest.raises(ScenarioError, match="zeta_max_deg"):
        plan_segment(*MOVES[0], N, H, 20.0, PX4Params(MPC_ACC_HOR=2.0))


# --------------------------------------------------------------------------- the governor table
def test_governed_step_stays_within_the_budgets_and_ends_on_the_target():
    sc = load_scenario("tc1", **{"reference.kind": "sdc-governor", "reference.base": "step"})
    sh = Shaper.for_scenario(sc)
    p0, p1 = np.array([0.0, 0.0, -11.0]), np.array([15.0, 0.0, -11.0])
    h, rows = sh.tabulate(p0, p1)
    g = sc.sdc
    along = rows[:, 6:9] @ sh.frame  # (n, b, z) components of a_s
    assert np.all(np.abs(along) <= np.asarray(g.acc_max) * (1 + 1e-6))
    assert np.all(np.abs(rows[:, 3:6] @ sh.frame) <= np.asarray(g.vel_max) + np.asarray(g.acc_max) * h)
    np.testing.assert_array_equal(rows[-1], np.concatenate([p1, np.zeros(6)]))
    np.testing.assert_allclose(rows[0, 0:3], p0)


# --------------------------------------------------------------------------- tabulated segment
def test_hermite_is_exact_for_quintics_and_at_its_samples():
    rng = np.random.default_rng(3)
    c = rng.normal(size=6)
    p = np.polynomial.Polynomial(c)
    dp, ddp = p.deriv(), p.deriv(2)
    t0, h = 0.7, 0.37
    for tau in np.linspace(0, 1, 11):
        y, dy, ddy = hermite5(tau, h, p(t0), dp(t0), ddp(t0), p(t0 + h), dp(t0 + h), ddp(t0 + h))
        t = t0 + tau * h
        assert y == pytest.approx(p(t), rel=1e-12, abs=1e-12)
        assert dy == pytest.approx(dp(t), rel=1e-10, abs=1e-10)
        assert ddy == pytest.approx(ddp(t), rel=1e-9, abs=1e-9)


def _table_segment():
    h, rows = SHAPER.tabulate(np.array(MOVES[2][0]), np.array(MOVES[2][1]))
    return TabulatedSegment(MOVES[2][0], MOVES[2][1], 3.0, h, rows)


def test_tabulated_segment_interpolates_its_samples_and_is_at_rest_outside():
    seg = _table_segment()
    for k in (0, 1, 17, 400, seg.table.shape[0] - 2):
        r, v, a = seg.evaluate(seg.t0 + k * seg.h)
        np.testing.assert_allclose(np.concatenate([r, v, a]), seg.table[k], rtol=1e-12, atol=1e-11)
    for t in (seg.t0 - 1.0, seg.t_end, seg.t_end + 5.0):
        r, v, a = seg.evaluate(t)
        np.testing.assert_array_equal(r, seg.p0 if t < seg.t0 else seg.p1)
        assert not np.any(v) and not np.any(a)
    # v and a are the derivatives of r between the samples
    ts = seg.t0 + np.linspace(0.05, seg.duration - 0.05, 500)
    e = 1e-5
    for t in ts[::25]:
        r_p, v_p, _ = seg.evaluate(t + e)
        r_m, v_m, _ = seg.evaluate(t - e)
        _, v, a = seg.evaluate(t)
        np.testing.assert_allclose((r_p - r_m) / (2 * e), v, atol=1e-6)
        np.testing.assert_allclose((v_p - v_m) / (2 * e), a, atol=1e-4)


def test_tabulated_segment_is_twice_continuously_differentiable_across_its_samples():
    """Left and right of every sample time (the end of one Hermite interval, the start of the
    next) r, v and a agree to the step times their next derivative, and equal the sample: each
    interval matches the table at both of its ends."""
    seg = _table_segment()
    e = 1e-7 * seg.h
    n = seg.table.shape[0]
    for k in range(1, n - 1, max(1, n // 40)):
        t = seg.t0 + k * seg.h
        left, right = (np.concatenate(seg.evaluate(t + s)) for s in (-e, e))
        scale = 1.0 + np.abs(seg.table).max()
        np.testing.assert_allclose(left, right, rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(0.5 * (left + right), seg.table[k], rtol=0, atol=1e-6 * scale)
    assert seg.t_end == seg.t0 + seg.h * (n - 1)


def test_shaped_kinds_need_their_scenario():
    with pytest.raises(ScenarioError, match="reference.kind"):
        make_reference(TC1.reference, np.zeros(3), np.zeros((2, 3)), TC1.px4)


# --------------------------------------------------------------------------- fronts
def test_pareto_front_on_synthetic_points():
    x = [10, 12, 11, 15, 9, 20, np.nan, 12]
    y = [5.0, 3.0, 6.0, 1.0, 9.0, 1.0, 0.0, 2.0]
    front = pareto_front(x, y)
    # (9,9) (10,5) (12,2) (15,1); (11,6) dominated by (10,5), (12,3) by (12,2), (20,1) by (15,1), NaN never
    assert front.tolist() == [4, 0, 7, 3]
    fx, fy = np.asarray(x)[front], np.asarray(y)[front]
    assert np.all(np.diff(fx) > 0) and np.all(np.diff(fy) < 0)
    for i in range(len(x)):  # every point off the front is dominated by one on it
        if i in front or not np.isfinite(x[i]):
            continue
        assert any(fx[k] <= x[i] and fy[k] <= y[i] and (fx[k] < x[i] or fy[k] < y[i]) for k in range(front.size))


def test_best_under_the_bound_and_the_scenarios_geometry():
    pts = [Point("vc", "quintic", 10, "a", "ok", 20.0, 1.9, 10.0), Point("vc", "quintic", 8, "b", "ok", 18.0, 2.1, 9.0),
           Point("vc", "px4", 1, "c", "failed", 15.0, 0.1, 1.0), Point("sdc", "px4", 1, "d", "ok", 19.0, 2.0, 8.0)]
    assert best_under(pts, "vc", 2.0).label == "a"
    assert best_under(pts, "sdc", 2.0).label == "d"
    assert best_under(pts, "ctc", 2.0) is None
    g1 = scenario_geometry(load_scenario("tc1"))
    assert g1.distances == (15.0,) and g1.hold_time == 5.0
    assert g1.t_m_floor(2.0) == pytest.approx(5.0 + swing_bound_time(15.0, 2.0))
    g2 = scenario_geometry(load_scenario("tc2"))
    assert g2.distances == (10.0, 10.0, 0.0, 10.0, 0.0) and g2.hold_time == 30.0


def test_frontier_json_has_the_issues_keys(capsys):
    """`slungload frontier tc1 --quick --json`: one entry per controller, the issue's keys only."""
    import json

    from slungload.cli import main

    assert main(["frontier", "tc1", "--quick", "--json", "--workers", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"zeta_max_deg", "bound_s", "best"}
    assert out["zeta_max_deg"] == 2.0 and out["bound_s"] == pytest.approx(swing_bound_time(15.0, 2.0))
    assert [b["controller"] for b in out["best"]] == ["vc", "ctc", "sdc", "sdc-dob"]
    for b in out["best"]:
        assert set(b) == {"controller", "reference", "t_m", "zeta_max", "I_zeta"}
        if b["t_m"] is not None:
            # never beats the physical floor (2 % for the 0.25 t_m criterion and the load's drag)
            assert b["zeta_max"] <= 2.0 and b["t_m"] >= 5.0 + 0.98 * out["bound_s"]


def test_reproduce_frontier_runs_and_section_from_synthetic_records(tmp_path):
    """reproduce's reduced grid: every controller on the same references in both cases, the
    global overrides under each family's own; its section's best row is best_under's pick, and
    both figures are written (no flights: synthetic records)."""
    from types import SimpleNamespace

    from slungload.report import frontier as FR

    items = FR.reproduce_items(overrides=(("sim.seed", 3), ("reference.kind", "step")))
    def per(case):  # the sweep's points less the families reproduce leaves out of the case
        return sum(len(v) for f, v in FR.REPRODUCE_SWEEP.items() if f not in FR.REPRODUCE_SKIP.get(case, ()))

    assert list(items) == ["tc1", "tc2"] and all(len(v) == per(c) * len(FR.CONTROLLERS) for c, v in items.items())
    assert not any(f == "closed-loop-optimal" for f, _v, _p in items["tc2"])
    assert any(f == "closed-loop-optimal" for f, _v, _p in items["tc1"])
    names = [p.name for its in items.values() for _f, _v, p in its]
    assert len(set(names)) == len(names)
    for _f, _v, p in items["tc1"]:
        over = dict(p.overrides)
        assert over["sim.seed"] == 3 and over["reference.kind"] != "step"  # the family's kind wins
    recs = [SimpleNamespace(status="ok", indicators={"t_m": 20.0 + 0.1 * k, "zeta_max": 1.5 + 0.05 * (k % 20),
                                                     "I_zeta": 25.0 - 0.1 * k})
            for k, _ in enumerate(items["tc1"] + items["tc2"])]
    rows, md, html, figs = FR.reproduce_section(items, recs, tmp_path)
    assert [(r["case"], r["controller"]) for r in rows] == [(c, k) for c in ("tc1", "tc2") for k in FR.CONTROLLERS]
    pts = FR.points_of(items["tc1"], recs[:len(items["tc1"])])
    for r in rows[:3]:
        b = best_under(pts, r["controller"], FR.REPRODUCE_ZETA_MAX)
        assert (r["t_m"], r["reference"]) == (b.t_m, b.label)
    assert all(f.exists() and f.stat().st_size > 0 for f in figs) and "swing-time frontier" in md


# --------------------------------------------------------------------------- the suspension points' bound
def test_authority_is_the_tilt_limit_with_the_load_share():
    """At a_auth the vehicle's thrust, trim plus m a_auth + (m_l/2) g tan ζ across the plane, is
    tilted exactly MPC_TILTMAX_AIR from the vertical (TC1: the tilt binds, not the thrust);
    "authority" plans with half of it, a number as given, "MPC_ACC_HOR" PX4's limit."""
    from slungload.control.shaping import AUTHORITY_SHARE, authority_acceleration, lead_acc_bound
    from slungload.model.geometry import trim_for

    trim = trim_for(TC1)
    a = authority_acceleration(TC1, trim, N, 2.0)
    m, ml = TC1.vehicle.mass, TC1.payload.mass
    for u in trim.u_bar:
        f = u + (m * a + 0.5 * ml * G0 * math.tan(math.radians(2.0))) * N
        assert math.degrees(math.atan2(np.linalg.norm(f[:2]), -f[2])) == pytest.approx(TC1.px4.MPC_TILTMAX_AIR, rel=1e-12)
    spec = dataclasses.replace(TC1.reference, lead_acc_max="authority")
    assert lead_acc_bound(TC1, spec) == pytest.approx(AUTHORITY_SHARE * a, rel=1e-12)
    assert lead_acc_bound(TC1, dataclasses.replace(spec, lead_acc_max=5.5)) == 5.5
    assert lead_acc_bound(TC1) == TC1.px4.MPC_ACC_HOR  # the default
    assert SHAPER.lead_acc_max == TC1.px4.MPC_ACC_HOR


def test_tabulated_plan_at_the_authority_bound_meets_every_bound():
    """Residuals on the tabulated reference of TC1's 15 m move at q = 30 (swing-limited: no LP):
    the reference point's acceleration across the plane stays within P_max and beyond
    MPC_ACC_HOR (the new bound is the one that acts), the load within g tan ζ, rest to rest."""
    sc = load_scenario("tc1", **{"reference.kind": "swing-limited", "reference.lead_acc_ratio": 30.0,
                                 "reference.lead_acc_max": "authority"})
    sh = Shaper.for_scenario(sc)
    p0, p1 = np.array(MOVES[0][0]), np.array(MOVES[0][1])
    h, rows = sh.tabulate(p0, p1)
    a_n = rows[:, 6:9] @ N
    assert TC1.px4.MPC_ACC_HOR < np.max(np.abs(a_n)) <= sh.lead_acc_max * (1 + 1e-9)
    plan = sh.plan(p0, p1)
    x = plan.load_path(np.arange(rows.shape[0]) * h)
    assert np.max(np.abs(x[2])) <= G0 * math.tan(math.radians(sc.reference.zeta_max_deg)) * (1 + 1e-9)
    assert np.max(np.abs(rows[:, 3:6])) <= sc.px4.MPC_XY_CRUISE
    np.testing.assert_allclose(rows[-1], np.concatenate([p1, np.zeros(6)]), atol=1e-12)
    np.testing.assert_allclose(rows[0], np.concatenate([p0, np.zeros(6)]), atol=1e-12)


def test_swing_optimal_duration_tends_to_the_bound_as_the_lead_bound_grows():
    """q large, so P = P_max: the time-optimal plan's excess over 2 sqrt(D/A) shrinks as P_max
    grows, within the order of one reversal 2 sqrt(2 c A / P_max)."""
    p0, p1 = (0.0, 0.0, -11.0), (1.5, 0.0, -11.0)
    T0 = swing_bound_time(1.5, 2.0)
    A = G0 * math.tan(math.radians(2.0))
    gaps = [optimal_segment(p0, p1, N, H, 2.0, TC1.px4, True, 1e3, n_grid=80, lead_acc_max=P).duration - T0
            for P in (3.0, 8.0, 100.0)]
    assert 0 < gaps[2] < gaps[1] < gaps[0]
    assert gaps[2] < 2.0 * 2.0 * math.sqrt(2.0 * H / G0 * A / 100.0)


@pytest.mark.parametrize("value, reason", [("x", "expected a number"), (-1.0, "positive"), (True, "number"),
                                           (0.0, "positive"), (1e3, "<= 100")])
def test_lead_acc_max_is_validated_by_name(value, reason):
    with pytest.raises(ScenarioError, match=f"reference.lead_acc_max.*{reason}"):
        load_scenario("tc1", **{"reference.lead_acc_max": value})


def test_authority_refused_when_the_trim_tilt_leaves_none():
    sc = load_scenario("tc1", **{"reference.kind": "swing-limited", "reference.lead_acc_max": "authority",
                                 "px4.MPC_TILTMAX_AIR": 10.0})  # the trim thrust is tilted 13.5°
    with pytest.raises(ScenarioError, match="reference.lead_acc_max.*authority"):
        Shaper.for_scenario(sc)


def test_frontier_point_at_the_authority_bound_names_its_key():
    from slungload.report import frontier as FR

    value = (1.85, 30.0, 0.0, "authority")
    assert value in FR.SWEEP["swing-optimal"] and value in FR.REPRODUCE_SWEEP["swing-optimal"]
    over = FR.overrides_for("swing-optimal", value, "sdc")
    assert over["reference.lead_acc_max"] == "authority" and over["reference.pendulum_lead"] is False
    assert "reference.lead_acc_max" not in FR.overrides_for("swing-optimal", (1.85, 8.0, 0.0), "ctc")
    assert "lead_acc_max=authority" in FR.reference_label("swing-optimal", value)
    load_scenario("tc1", **over)  # a valid scenario


def test_frontier_seeds_refly_each_best_on_other_seeds_only():
    """`frontier --seeds N`: each controller's best under the bound is flown again with sim.seed
    + 1 .. + N and nothing else changed; the spread counts the runs within the bound (a run that
    missed t_m counts as outside) and gives min / median / max over the usable ones."""
    from slungload.report.frontier import Point, frontier_plans, seed_plans, seed_spread

    items = frontier_plans("tc1", quick=True)
    fam, val, _ = items[0]
    pts = [Point(pl.variant, f, v, "x", "ok", 20.0 + k, 1.9, 10.0) for k, (f, v, pl) in enumerate(items)]
    plans = seed_plans(items, pts, 2.0, 3)
    assert len(plans) == 3 * len({p.variant for _, _, p in items})
    for f_, v_, plan in plans:
        assert (f_, v_) == (fam, val)  # the family and value of the best, as frontier_plans gives them
        src = next(pl for f, v, pl in items if pl.variant == plan.variant and f == fam and v == val)
        over = dict(plan.overrides)
        base = load_scenario("tc1").sim.seed  # the sweep's
        assert over.pop("sim.seed") in (base + 1, base + 2, base + 3)
        assert over == dict(src.overrides) and plan.tag.startswith(src.tag)
    best = [p for p in pts if p.family == fam and p.value == val and p.controller == "vc"]
    extra = [Point("vc", fam, val, "x", "ok", 21.0, 2.05, 11.0),
             Point("vc", fam, val, "x", "failed", math.nan, 0.5, math.nan),
             Point("vc", fam, val, "x", "ok", 19.0, 1.95, 9.0),
             Point("ctc", fam, val, "x", "ok", 18.0, 1.0, 9.0)]  # another controller's: not counted
    sp = seed_spread(best, extra, 2.0)["vc"]
    assert sp["n"] == 4 and sp["within"] == 2
    assert sp["zeta_max"] == {"min": 1.9, "median": 1.95, "max": 2.05}
    assert sp["t_m"]["min"] == 19.0 and sp["t_m"]["max"] == 21.0


def test_a_mission_frontier_flies_no_drag_plan():
    """The drag plan's fixed point re-plans every segment of a mission three times (minutes per
    TC2 plan): TC2's frontier leaves the plan_drag points out, TC1's flies them."""
    from slungload.report.frontier import frontier_plans

    def drag_points(case):
        return sum(dict(p.overrides).get("reference.plan_drag", False) for _f, _v, p in frontier_plans(case))

    assert drag_points("tc1") > 0 and drag_points("tc2") == 0
    assert len(frontier_plans("tc1")) - len(frontier_plans("tc2")) == drag_points("tc1")
