"""controller = "ctc-cog" (control/ctc_cog.py): the CTC told the CoG path of the load's plan.

Physics checked: in the pendulum's quasi-static state under a constant acceleration across the
cable plane (vehicles on their slots about the suspension points' path, the load hanging back at
ζ = atan(a/g)) the CoG lies on the variant's CoG point r + (2m/M)(h/g) a n, so its slow loop
sees no error, where the paper's CTC given the suspension points' path sees ρ = (m_l/M)(h/g) a n;
at rest the variant is the CTC exactly; flown on the point mass it overshoots a swing-limited
plan less than the CTC on the same plan (with its lead in the reference).
"""
import math

import numpy as np
import pytest

from slungload import load_scenario
from slungload.control.ctc import CooperativeTransportController, error_variables
from slungload.control.ctc_cog import CoGPathCTC
from slungload.control.interfaces import FormationView, ReferenceSample
from slungload.metrics.indicators import compute_indicators
from slungload.scenario.spec import G0, ScenarioError
from slungload.sim import run

SC = load_scenario("tc1", **{"model": "pointmass", "controller": "ctc-cog", "reference.kind": "swing-limited",
                             "reference.pendulum_lead": False})


def _pendulum_state(ctrl, r, a, v):
    """Vehicles on the slots about r + (h/g) a n, the load hanging back at ζ = atan(a/g) about
    the line through them (its depth h kept), everything at velocity v."""
    d = ctrl.design
    n, c = ctrl.n, ctrl.c
    rv = r + c * a * n + d.trim.d_bar
    zeta = math.atan(a / G0)
    h = c * G0
    line = rv.mean(axis=0)
    rl = line - h * math.sin(zeta) * n + h * math.cos(zeta) * np.array([0.0, 0.0, 1.0])
    vv = np.tile(v, (2, 1))
    return rv, vv, rl, v.copy()


@pytest.mark.parametrize("a", [0.1, 0.35])
def test_cog_point_is_the_pendulums_cog_under_constant_acceleration(a):
    ctrl = CoGPathCTC(SC)
    r, v = np.array([3.0, 0.0, -11.0]), np.array([1.2, 0.0, 0.0])
    rv, vv, rl, vl = _pendulum_state(ctrl, r, a, v)
    d = ctrl.design
    (r_s, v_s), (r_c, v_c) = ctrl.points(ReferenceSample(r, v, a * ctrl.n))
    rho, sigma, _, _ = error_variables(rv, vv, rl, vl, r_c, v_c, d.trim.d_bar, d.m, d.ml)
    _, _, delta, eps = error_variables(rv, vv, rl, vl, r_s, v_s, d.trim.d_bar, d.m, d.ml)
    zeta = math.atan(a / G0)
    h = ctrl.c * G0
    # the small-angle lead h tan ζ against the pendulum's h sin ζ: third order in ζ (and the
    # load's rise h (1 - cos ζ), second order, vertically)
    assert abs(rho @ ctrl.n) <= (d.ml / d.M) * h * (math.tan(zeta) - math.sin(zeta)) * (1 + 1e-9) + 1e-12
    assert abs(rho[2]) <= (d.ml / d.M) * h * (1 - math.cos(zeta)) * (1 + 1e-9) + 1e-12
    np.testing.assert_allclose(delta, 0.0, atol=1e-12)
    np.testing.assert_allclose(sigma, 0.0, atol=1e-12)
    np.testing.assert_allclose(eps, 0.0, atol=1e-12)
    # the paper's CTC given the suspension points' path: its CoG error is the part of the lead
    # the CoG does not share
    rho_ctc = error_variables(rv, vv, rl, vl, r_s, v_s, d.trim.d_bar, d.m, d.ml)[0]
    assert rho_ctc @ ctrl.n == pytest.approx((d.ml / d.M) * ctrl.c * a, rel=2 * zeta**2)


def test_at_rest_it_is_the_ctc():
    sc = load_scenario("tc1", **{"model": "pointmass"})
    ctc, cog = CooperativeTransportController(sc), CoGPathCTC(SC)
    ctc.reset(), cog.reset()
    d = ctc.design
    r = np.array([0.0, 0.0, -11.3895])
    rv = r + d.trim.d_bar + np.array([[0.1, -0.05, 0.02], [0.03, 0.02, -0.04]])
    rl = r + d.trim.load_offset + np.array([0.05, 0.0, 0.01])
    views = [FormationView(0.0, rv, np.zeros((2, 3)), rl, np.zeros(3))] * 2
    ref = ReferenceSample(r, np.zeros(3), np.zeros(3))
    for _ in range(2):
        u0, u1 = ctc.update(0.0, views, ref), cog.update(0.0, views, ref)
        for s0, s1 in zip(u0, u1):
            np.testing.assert_array_equal(s0.force, s1.force)


def test_refuses_a_reference_that_leads_already():
    with pytest.raises(ScenarioError, match="reference.pendulum_lead"):
        CoGPathCTC(load_scenario("tc1", **{"model": "pointmass", "reference.kind": "swing-limited"}))


def test_flown_on_the_point_mass_it_overshoots_the_plan_less_than_the_ctc():
    """TC1's 15 m move at ζ_plan = 2°, q = 3 (swing-limited: no LP), 22 s (the plan ends at 19.9 s;
    the CTC peaks at 1.055 ζ_plan, the variant at 1.026; on moves of a few metres the CTC's lag
    keeps it below the plan, so the comparison is made on the move it was measured on)."""
    common = {"model": "pointmass", "reference.kind": "swing-limited", "reference.zeta_max_deg": 2.0,
              "reference.lead_acc_ratio": 3.0, "sim.t_final": 22.0}
    z_ctc = compute_indicators(run(load_scenario("tc1", **common)))["zeta_max"]
    res = run(load_scenario("tc1", **common, **{"controller": "ctc-cog", "reference.pendulum_lead": False}))
    z_cog = compute_indicators(res)["zeta_max"]
    assert z_cog < z_ctc
    assert z_cog <= 2.0 * 1.035


def test_the_ctcs_overshoot_is_its_linear_closed_loops():
    """The cause of the paper CTC's overshoot of a swing plan: the design model's closed loop
    linearised about the trim (analysis.closed_loop), driven by the plan's r_r, v_r (input
    matrices by translation invariance: shifting r_r is shifting every position back, shifting
    v_r every velocity, the kinematic rows aside), predicts the nonlinear point-mass flight's
    peak swing (no drag) to a fraction of the overshoot itself."""
    from scipy.signal import StateSpace, lsim

    from slungload.analysis.closed_loop import closed_loop, closed_loop_jacobian
    from slungload.control.shaping import Shaper

    over = {"model": "pointmass", "drag": False, "reference.kind": "swing-limited", "reference.zeta_max_deg": 2.0,
            "reference.lead_acc_ratio": 3.0, "sim.t_final": 22.0}
    sc = load_scenario("tc1", **over)
    flown = compute_indicators(run(sc))["zeta_max"]
    A = closed_loop_jacobian(closed_loop(sc))
    pos, vel = np.zeros((18, 3)), np.zeros((18, 3))
    for s in (0, 6, 12):
        pos[s:s + 3], vel[s + 3:s + 6] = np.eye(3), np.eye(3)
    b_v = -A @ vel
    for s in (0, 6, 12):
        b_v[s:s + 3] = 0.0
    B = np.column_stack([(-A @ pos)[:, 0], b_v[:, 0]])
    sh = Shaper.for_scenario(sc)
    plan = sh.plan(np.zeros(3), np.array([15.0, 0.0, 0.0]))
    t = np.arange(0.0, plan.duration + 5.0, 0.01)
    r, v, _ = plan.reference(t)
    C = np.zeros((1, 18))
    C[0, 0], C[0, 6], C[0, 12] = 0.5, 0.5, -1.0  # the vehicles' mean minus the load, along n = north
    _, y, _ = lsim(StateSpace(A, B, C, np.zeros((1, 2))), np.column_stack([r[:, 0], v[:, 0]]), t)
    predicted = math.degrees(math.atan(np.max(np.abs(y)) / sh.depth))
    assert flown > 2.0 * 1.03  # the overshoot being explained
    assert predicted == pytest.approx(flown, abs=0.1 * (flown - 2.0))
