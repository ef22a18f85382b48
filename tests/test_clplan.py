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


@pytest.mark.parametrize("key, value", [("reference.closed_loop", "sdc"), ("reference.closed_loop", 3), ("reference.zeta_margin_deg", -0.1),
                                        ("reference.zeta_margin_deg", 2.0)])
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
