"""The closed-loop-optimal reference (control/clplan.py): the LP's plan meets its bounds on the
linear model, the linear prediction carries to the nonlinear point-mass flight, the duration
falls with the bound, bad keys are refused. Small grids keep each LP well under a second."""
import math

import numpy as np
import pytest

from slungload import load_scenario
from slungload.control import clplan
from slungload.control.shaping import Shaper
from slungload.metrics.indicators import MANEUVER_THRESHOLD, compute_indicators
from slungload.scenario.spec import ScenarioError
from slungload.sim import run

GRID, TAIL = 60, 40  # a coarse grid: the tests check the LP, not the shipped resolution
OVER = {"reference.kind": "closed-loop-optimal", "reference.lead_acc_max": "authority"}


@pytest.fixture(scope="module")
def tc1():
    sc = load_scenario("tc1", **OVER, **{"reference.zeta_max_deg": 2.0})
    return sc, Shaper.for_scenario(sc)


def _plan(shaper, zeta, margin=0.0, grid=GRID, tail=TAIL):
    p_max = shaper.lead_acc_max
    return clplan.closed_loop_segment(shaper.loop, np.zeros(3), np.array([15.0, 0.0, 0.0]), shaper.frame[:, 0],
                                      zeta, margin, shaper.px4, p_max, n_grid=grid, tail=tail)


def test_the_plan_meets_every_bound_on_the_linear_model(tc1):
    sc, sh = tc1
    plan = _plan(sh, 2.0, margin=0.05)
    dt = plan.duration / GRID
    z = clplan.response(sh.loop, plan.u, plan.n, plan.crackles, dt, tail=TAIL)
    C = clplan._outputs(sh.loop, plan.u, plan.n)
    ne = sh.loop.n_e
    rtol = 1e-6  # the interior-point solver's feasibility tolerance, relative to each bound
    zeta = z @ C["zeta"][0]
    assert np.max(np.abs(zeta)) <= math.radians(1.95) * (1 + rtol)
    assert np.max(np.abs(zeta)) >= math.radians(1.95) * (1 - 1e-3)  # time-optimal: the bound is reached
    assert np.max(np.abs(z @ C["acc_n"].T)) <= sh.lead_acc_max * (1 + rtol)
    assert np.max(np.abs(z @ C["acc_u"].T)) <= sh.lead_acc_max * (1 + rtol)
    assert np.max(np.abs(z[:, ne + 1])) <= sc.px4.MPC_XY_CRUISE * (1 + rtol)
    # the reference at rest on the target at T, the predicted |[x; z]| within its share from T on
    assert z[GRID, ne] == pytest.approx(15.0, rel=1e-6)
    assert np.max(np.abs(z[GRID, ne + 1:ne + 5] * (plan.duration ** np.arange(1, 5)) / 15.0)) < 1e-6
    rest = np.linalg.norm(z[GRID:] @ C["rest"].T, axis=1)
    assert np.max(rest) <= clplan.CL_REST_SHARE * MANEUVER_THRESHOLD * (1 + rtol)
    # the table the loops fly is the plan: r = p0 + u s, v = u ṡ at the grid points
    t = np.arange(GRID + 1) * dt
    r, v, _ = plan.reference(t)
    assert np.allclose(r[:, 0], z[:GRID + 1, ne], atol=1e-9 * 15.0)
    assert np.allclose(v[:, 0], z[:GRID + 1, ne + 1], atol=1e-9 * 15.0)
    assert np.max(np.abs(z[:GRID + 1, ne + 2])) <= sh.lead_acc_max * (1 + rtol)  # the reference's own acceleration


def test_the_lagged_loop_tends_to_the_ctcs_as_the_lag_vanishes(tc1, monkeypatch):
    """'ctc-lag' (the flight stack's first-order lag between the CTC's command and the vehicles'
    acceleration, built from the plant alone and the law's share) is the CTC's loop at τ → 0: the
    two predict the same flight of one plan to O(τ)."""
    import slungload.analysis.linear as lin

    sc, sh = tc1
    plan = _plan(sh, 2.0)
    dt = plan.duration / GRID
    swing = {}
    for tau in (1e-3, 1e-4):
        monkeypatch.setattr(lin, "default_actuator_lag", lambda _sc, tau=tau: tau)
        lag = clplan.linear_loop(sc, "ctc-lag")
        z = clplan.response(lag, plan.u, plan.n, plan.crackles, dt, tail=TAIL)
        swing[tau] = z @ clplan._outputs(lag, plan.u, plan.n)["zeta"][0]
    z0 = clplan.response(sh.loop, plan.u, plan.n, plan.crackles, dt, tail=TAIL)
    ref = z0 @ clplan._outputs(sh.loop, plan.u, plan.n)["zeta"][0]
    err = [np.max(np.abs(swing[tau] - ref)) for tau in (1e-3, 1e-4)]
    assert err[1] < 0.2 * err[0]  # first order in τ
    assert err[1] < 1e-3 * np.max(np.abs(ref))


def test_the_duration_falls_as_the_bound_grows(tc1):
    _, sh = tc1
    t_small, t_large = _plan(sh, 1.7).duration, _plan(sh, 2.0).duration
    assert t_large < t_small
    # neither beats the pendulum's bang-bang bound 2 sqrt(D/(g tan ζ)) by more than the linearisation allows
    from slungload.control.shaping import swing_bound_time
    assert t_large > 0.95 * swing_bound_time(15.0, 2.0)


def test_the_linear_prediction_carries_to_the_point_mass_flight(monkeypatch):
    """The plan's bound on the linear swing holds for the nonlinear point-mass CTC flight (no drag)
    to the linearisation's error, and the flight is over (t_m) when the reference arrives."""
    monkeypatch.setattr(clplan, "CL_GRID", GRID)
    monkeypatch.setattr(clplan, "CL_TAIL", TAIL)
    sc = load_scenario("tc1", **OVER, **{"model": "pointmass", "drag": False, "reference.zeta_max_deg": 2.0,
                                         "sim.t_final": 24.0})
    sh = Shaper.for_scenario(sc)
    plan = sh.plan(np.zeros(3), np.array([15.0, 0.0, 0.0]))
    sub = 10  # the linear prediction between the grid points too
    z = clplan.response(sh.loop, plan.u, plan.n, np.repeat(plan.crackles, sub), plan.duration / GRID / sub,
                        tail=10 * sub * TAIL)
    predicted = math.degrees(np.max(np.abs(z @ clplan._outputs(sh.loop, plan.u, plan.n)["zeta"][0])))
    ind = compute_indicators(run(sc))
    # 1 % (the sampled law, the peers' link delay, the nonlinear pendulum), where the swing-optimal
    # plan's overshoot of its pendulum plan is 5.8 %
    assert ind["zeta_max"] == pytest.approx(predicted, rel=0.01)
    assert ind["t_m"] <= sc.reference.t_start + plan.duration + 2 * sc.sim.controller_dt


@pytest.mark.parametrize("key, value", [("reference.closed_loop", "vc"), ("reference.closed_loop", 3), ("reference.zeta_margin_deg", -0.1),
                                        ("reference.zeta_margin_deg", 2.0), ("reference.rest_share", 0.0),
                                        ("reference.rest_share", 1.5), ("reference.plan_drag", "yes"),
                                        ("reference.rest_swing_deg", -0.1)])
def test_bad_keys_are_refused_by_name(key, value):
    with pytest.raises(ScenarioError, match=key.split(".")[1]):
        load_scenario("tc1", **OVER, **{key: value})


def test_frontier_points_are_valid_scenarios_and_the_sdc_leads_once():
    from slungload.report import frontier as FR

    for value in FR.SWEEP["closed-loop-optimal"] + FR.REPRODUCE_SWEEP["closed-loop-optimal"]:
        over = FR.overrides_for("closed-loop-optimal", value, "sdc")
        assert over["sdc.lead"] == 0.0 and over["reference.kind"] == "closed-loop-optimal"
        assert "sdc.lead" not in FR.overrides_for("closed-loop-optimal", value, "ctc")
        assert f"{value[0]:g} deg" in FR.reference_label("closed-loop-optimal", value)
        load_scenario("tc1", **over)


def test_the_stack_model_is_the_attitude_loops_response():
    """"ctc-stack"'s tilt channel e^{-d s}/(τ s + 1) is fitted to the stack's own discrete attitude
    model (flightstack.attitude_axis_model) over the band the plans excite; the fit holds there to
    about 1 % and its Padé realisation to the exact channel to 1e-3."""
    from slungload.analysis import reference_loop as RL
    from slungload.control.flightstack import PX4FlightStack, attitude_axis_model, frequency_response

    sc = load_scenario("tc1")
    model = RL.stack_model(sc)
    hold = 0.5 * sc.sim.controller_dt
    assert 0.0 < model.tilt.tau < 0.2 and hold < model.tilt.delay < 0.2
    assert model.thrust == RL.StackChannel(sc.motor.tau, hold)
    f = np.linspace(*RL.STACK_FIT_BAND_HZ, 40)
    s = 2j * np.pi * f
    exact = np.exp(-s * model.tilt.delay) / (1.0 + s * model.tilt.tau)
    for axis in (0, 1):
        Ad, Bd, Cd, Dd, dt = attitude_axis_model(PX4FlightStack(sc, 0), axis)
        H = frequency_response(Ad, Bd, Cd[:1], Dd[:1], dt, f)[:, 0] * np.exp(-s * hold)
        assert np.max(np.abs(exact - H)) < 0.015
    A, b, c = model.tilt.state_space()
    realised = np.array([c @ np.linalg.solve(si * np.eye(A.shape[0]) - A, b) for si in s])
    assert np.max(np.abs(realised - exact)) < 1e-3


def test_the_stack_loop_with_pure_lags_is_the_lagged_loop(tc1, monkeypatch):
    """The loops through the stack (per-vehicle channels in the trim thrust's frame, "ctc-lag"
    with every channel one first-order lag) against (CL2) written out in world axes (one lag on
    every command component, clplan's docstring): two constructions of the same loop, they predict
    the same flight of a plan."""
    from dataclasses import replace

    import slungload.analysis.linear as lin
    from slungload.analysis import reference_loop as RL
    from slungload.analysis.closed_loop import closed_loop, closed_loop_jacobian

    sc, sh = tc1
    plan = _plan(sh, 2.0)
    dt = plan.duration / GRID
    tau = 0.07
    monkeypatch.setattr(lin, "default_actuator_lag", lambda _sc: tau)
    lag = clplan.linear_loop(sc, "ctc-lag")
    # (CL2): ė = A_p e + P a_f - S_p u ṡ,   τ ȧ_f = K_c (e - S_v u ṡ) - a_f
    A = closed_loop_jacobian(closed_loop(sc))
    A_p = lin.plant_linearisation(sc).A
    S_p, S_v, V = RL._selectors()
    K_c = A[V] - A_p[V]
    P = np.zeros((18, 6))
    P[V, np.arange(6)] = 1.0
    cl2 = replace(lag, A=np.block([[A_p, P], [K_c / tau, -np.eye(6) / tau]]),
                  B_ref=np.vstack([-S_p, -(K_c @ S_v) / tau]), acc_e=np.hstack([A_p[V], np.eye(6)]),
                  cmd=(np.hstack([K_c, np.zeros((6, 6))]), lag.cmd[1]))
    swing = []
    for loop in (lag, cl2):
        z = clplan.response(loop, plan.u, plan.n, plan.crackles, dt, tail=TAIL)
        swing.append(z @ clplan._outputs(loop, plan.u, plan.n)["zeta"][0])
    assert np.max(np.abs(swing[0] - swing[1])) < 1e-9 * np.max(np.abs(swing[0]))


def test_the_rest_share_trades_the_plans_length(tc1):
    """The plan's predicted |[x; z]| after arrival is held to reference.rest_share of the t_m
    threshold: the whole threshold allows a plan no longer than 0.8 of it."""
    _, sh = tc1
    p_max = sh.lead_acc_max
    T = [clplan.closed_loop_segment(sh.loop, np.zeros(3), np.array([15.0, 0.0, 0.0]), sh.frame[:, 0], 2.0, 0.0,
                                    sh.px4, p_max, n_grid=GRID, tail=TAIL, rest_share=share).duration
         for share in (0.8, 1.0)]
    assert T[1] <= T[0] * (1 + 1e-3)


def test_the_sdcs_linear_loop_carries_to_its_point_mass_flight(monkeypatch):
    """"sdc": the SDC's loop with the reference read as the law reads it (position, velocity,
    acceleration, jerk, snap). Its plan's predicted swing holds for the SDC's nonlinear point-mass
    flight (no drag) to 6 %: the law's jerk and snap are backward differences over its periods
    (the linear loop takes them exact), which overshoots where the plan's swing turns (5 % at
    TC1's 2°). A wrong reference term (the lead's sign, the feed-forward) misses by tens of %."""
    monkeypatch.setattr(clplan, "CL_GRID", GRID)
    monkeypatch.setattr(clplan, "CL_TAIL", TAIL)
    sc = load_scenario("tc1", **OVER, **{"controller": "sdc", "model": "pointmass", "drag": False,
                                         "reference.closed_loop": "sdc", "reference.zeta_max_deg": 2.0,
                                         "sim.t_final": 24.0})
    sh = Shaper.for_scenario(sc)
    assert sh.loop.B_hi is not None and np.max(np.real(np.linalg.eigvals(sh.loop.A))) < 0
    plan = sh.plan(np.zeros(3), np.array([15.0, 0.0, 0.0]))
    sub = 10
    z = clplan.response(sh.loop, plan.u, plan.n, np.repeat(plan.crackles, sub), plan.duration / GRID / sub,
                        tail=10 * sub * TAIL)
    predicted = math.degrees(np.max(np.abs(z @ clplan._outputs(sh.loop, plan.u, plan.n)["zeta"][0])))
    ind = compute_indicators(run(sc))
    assert ind["zeta_max"] == pytest.approx(predicted, rel=0.06)


def test_planning_the_drag_predicts_the_point_mass_flight_with_drag(monkeypatch):
    """reference.plan_drag: the plant's drag on the predicted flight enters the LP as an exogenous
    input (a fixed point over the plan). The point-mass CTC with its drag (the same model) flies
    the drag plan to the swing predicted with the drag (between the grid points included) within
    1 %, where the drag-free prediction of the drag-free plan misses its flight by more than 1.5 %
    (the load's drag holds it back while it speeds up)."""
    monkeypatch.setattr(clplan, "CL_GRID", GRID)
    monkeypatch.setattr(clplan, "CL_TAIL", TAIL)
    sub = 5
    miss = {}
    for drag in (False, True):
        sc = load_scenario("tc1", **OVER, **{"model": "pointmass", "drag": True, "reference.zeta_max_deg": 2.0,
                                             "reference.plan_drag": drag, "sim.t_final": 24.0})
        sh = Shaper.for_scenario(sc)
        plan = sh.plan(np.zeros(3), np.array([15.0, 0.0, 0.0]))
        z = clplan.response(sh.loop, plan.u, plan.n, np.repeat(plan.crackles, sub), plan.duration / GRID / sub,
                            tail=sub * TAIL)
        zeta = z @ clplan._outputs(sh.loop, plan.u, plan.n)["zeta"][0]
        if drag:
            acc = sh.loop.drag_acc(z[:-1, np.r_[3:6, 9:12, 15:18]])
            zeta = zeta + clplan.drag_offsets(sh.loop, plan.u, plan.n, plan.duration, acc, sub * GRID,
                                              sub * TAIL)[:, 0]
        flown = compute_indicators(run(sc))["zeta_max"]
        miss[drag] = flown / math.degrees(np.max(np.abs(zeta))) - 1.0
    assert abs(miss[True]) < 0.003  # 0.08 % here
    assert abs(miss[True]) < 0.5 * abs(miss[False])  # the drag-free plan's drag-free prediction: 0.6 %


def test_the_drag_offsets_are_the_loops_response_to_the_drag(tc1):
    """drag_offsets against a direct simulation of the same loop: a constant push on the load
    across the plane, held, swings it by the static angle the loop settles to (the offsets'
    last grid points) and both agree at every grid point."""
    from scipy.linalg import expm

    sc, sh = tc1
    loop, u, n = sh.loop, np.array([1.0, 0.0, 0.0]), sh.frame[:, 0]
    T, K = 14.0, GRID + TAIL
    acc = np.zeros((K, 9))
    acc[:, 6:9] = 0.05 * n  # on the load
    off = clplan.drag_offsets(loop, u, n, T, acc, GRID, TAIL)
    h = T / GRID
    Az, _ = clplan._augmented(loop, u)
    P = np.zeros(Az.shape[0])
    P[15:18] = 0.05 * n
    fine = 50
    E = expm(Az * h / fine)
    z = np.zeros(Az.shape[0])
    zeta = [0.0]
    for _ in range(K):
        for _ in range(fine):  # midpoint quadrature of the held input over each sub-step
            z = E @ (z + 0.5 * h / fine * P) + 0.5 * h / fine * P
        zeta.append(loop.zeta_grad @ z[:18])
    assert np.allclose(off[:, 0], zeta, rtol=0, atol=1e-4 * np.max(np.abs(zeta)))


def test_a_plan_through_the_stack_bounds_the_command_and_its_rate():
    """"sdc-stack": the SDC reads the reference's snap, so without a bound on the command before
    the flight stack the time-optimal plan alternates it at the authority (the stack, slower
    than its linear model above 2 Hz, cannot follow). The LP bounds the command like the
    vehicles' acceleration and, with reference.jerk_max, its rate (crackle term included): both
    hold on the linear model, between the grid points to the interpolation error."""
    sc = load_scenario("tc1", **OVER, **{"controller": "sdc", "reference.closed_loop": "sdc-stack",
                                         "reference.zeta_max_deg": 2.0, "reference.jerk_max": 40.0})
    sh = Shaper.for_scenario(sc)
    assert sh.loop.cmd is not None
    plan = clplan.closed_loop_segment(sh.loop, np.zeros(3), np.array([15.0, 0.0, 0.0]), sh.frame[:, 0], 2.0, 0.0,
                                      sh.px4, sh.lead_acc_max, jerk_max=40.0, n_grid=GRID, tail=TAIL)
    sub = 8
    dt = plan.duration / GRID / sub
    z = clplan.response(sh.loop, plan.u, plan.n, np.repeat(plan.crackles, sub), dt, tail=sub * TAIL)
    C = clplan._outputs(sh.loop, plan.u, plan.n)
    cmd = z @ C["cmd"].T
    assert np.max(np.abs(cmd[:, :2])) <= sh.lead_acc_max * 1.01  # across the plane (interpolation: 1 %)
    rate = np.diff(cmd, axis=0) / dt
    assert np.max(np.abs(rate)) <= 40.0 * 1.1  # at the grid points exact; between them 7 % on this coarse grid
    assert np.max(np.abs(rate)) >= 0.5 * 40.0  # the bound is what limits the plan (without jerk_max: 69 m/s^3 here)


def test_the_rest_swing_bound_leaves_no_residual_swing(tc1):
    """reference.rest_swing_deg bounds the predicted swing from the arrival on: the CTC's swing
    mode is barely damped, so what a plan leaves swinging is still there when a mission's next
    segment starts (TC2). Without the bound TC1's 2° plan leaves ~0.2° swinging."""
    _, sh = tc1
    res = {}
    for rs in (0.0, 0.05):
        plan = clplan.closed_loop_segment(sh.loop, np.zeros(3), np.array([15.0, 0.0, 0.0]), sh.frame[:, 0], 2.0, 0.0,
                                          sh.px4, sh.lead_acc_max, n_grid=GRID, tail=TAIL, rest_swing_deg=rs)
        z = clplan.response(sh.loop, plan.u, plan.n, plan.crackles, plan.duration / GRID, tail=TAIL)
        zeta = np.degrees(z @ clplan._outputs(sh.loop, plan.u, plan.n)["zeta"][0])
        res[rs] = (np.max(np.abs(zeta[GRID:])), plan.duration)
    assert res[0.05][0] <= 0.05 * (1 + 1e-6)
    assert res[0.0][0] > 0.1
    assert res[0.05][1] >= res[0.0][1]  # it costs time, never saves it
