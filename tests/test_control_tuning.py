"""Gain tuning on the coupled closed loop: linearisations, spectra, tune() and its CLI."""
import dataclasses
import json

import numpy as np
import pytest

from slungload import load_scenario
from slungload.analysis import closed_loop as analysis
from slungload.analysis import cli as tcli
from slungload.analysis import evaluation as ev
from slungload.analysis import linear as lin
from slungload.analysis import placement as pl
from slungload.analysis import tune as tn
from slungload.scenario.spec import ScenarioError

SC = load_scenario("tc1")
SMALL = tn.TuneSettings(maxiter=2, popsize=3, polish=False)
# the poles of the shipped SDC gains across the plane (spec.ImprovedGains): swing, CoG, integral
SHIPPED_POLES = ((1.7014676400800952, 0.7160959135718039), (0.7444506909091391, 0.7695208892003488),
                 0.5445559426666893)


@pytest.fixture(scope="module")
def ctx():
    return ev.Context.of(SC)


def test_ctc_blocks_two_ways_agree(ctx):
    """Analytic CTC blocks (from analysis.closed_loop_jacobian) vs central differences of the
    compiled kernel (α solved at every perturbation): 1e-8 of the largest gain."""
    a = lin.ctc_blocks_analytic(SC, None, ctx.plant)
    b = lin.controller_blocks(SC, "ctc")
    assert np.max(np.abs(a.D - b.D)) < 1e-8 * np.max(np.abs(b.D))


def test_continuous_ctc_loop_is_the_analysis_jacobian(ctx):
    A = lin.continuous_loop(ctx.plant, lin.controller_blocks(SC, "ctc"))
    A_ref = analysis.closed_loop_jacobian(analysis.closed_loop(SC))
    assert np.max(np.abs(A - A_ref)) < 1e-6 * np.max(np.abs(A_ref))


def test_sampled_loop_without_delay_or_lag_tends_to_the_continuous_one(ctx):
    """ZOH at a small period: ln(eig Φ)/T -> eig A for the SDC's slow modes (|λ| < 3)."""
    ctrl = lin.controller_blocks(SC, "sdc", SC.sdc)
    ev_c = np.linalg.eigvals(lin.continuous_loop(ctx.plant, ctrl))
    sl = lin.sampled_loop(ctx.plant, ctrl, 1e-4, np.zeros((2, 3), int), 0.0)
    ev_s = np.log(np.linalg.eigvals(sl.Phi).astype(complex)) / 1e-4
    for lam in ev_c[np.abs(ev_c) < 3]:
        assert np.min(np.abs(ev_s - lam)) < 1e-3 * max(1.0, abs(lam))


def test_link_delays_follow_the_link_mode():
    d = lin.link_delays(SC)  # peers, the load on board: only the other vehicle is late
    np.testing.assert_array_equal(d, [[0, 4, 0], [4, 0, 0]])
    for mode in ("peers", "exchange"):  # the load over the link: it is late too
        d = lin.link_delays(load_scenario("tc1", **{"link.mode": mode, "sensors.payload_source": "link"}))
        np.testing.assert_array_equal(d, [[0, 4, 4], [4, 0, 4]])
    for source in ("onboard", "link"):
        u = lin.link_delays(load_scenario("tc1", **{"link.mode": "uniform", "sensors.payload_source": source}))
        np.testing.assert_array_equal(u, [[4, 4, 4], [4, 4, 4]])
    with pytest.raises(ScenarioError) as exc:
        lin.link_delays(load_scenario("tc1", **{"link.delay": 0.015}))
    assert exc.value.field == "link.delay"


def test_ctc_delay_instability_does_not_depend_on_its_gains():
    """The cancellation term (31) has no gain in it: no CTC gain set survives the 0.04 s delay
    on the load's state (sent over the link) in the sampled loop, while every one of them is
    stable with no delay and no lag."""
    rng = np.random.default_rng(0)
    sc_link = load_scenario("tc1", **{"sensors.payload_source": "link"})
    ctx = ev.Context.of(sc_link)
    ctx0 = ev.Context.of(sc_link, actuator_lag=0.0, delay=0.0)
    assert tn.default_loop(ctx, "ctc") == "continuous" and tn.default_loop(ctx, "sdc") == "sampled"
    for _ in range(4):
        x = rng.uniform(np.log(0.05), np.log(5.0), 8)
        g = tn._ctc_from(SC, x)
        assert ev.evaluate(ctx, "ctc", g, with_tilt=False).summary_sampled["max_real"] > 1.0
        if ev.evaluate(ctx0, "ctc", g, with_tilt=False).summary_continuous["max_real"] < 0:
            assert ev.evaluate(ctx0, "ctc", g, with_tilt=False).summary_sampled["max_real"] < 0


def test_paper_ctc_is_stable_on_the_sampled_loop_under_the_shipped_reading(ctx):
    """Load sensed on board (the shipped reading): the paper gains' sampled loop is stable, if
    barely (the CoG's near-zero poles), so the CTC is tuned on the sampled loop by default."""
    rep = ev.evaluate(ctx, "ctc", SC.gains, with_tilt=False)
    assert rep.summary_sampled["max_real"] < 0
    assert rep.summary_sampled["swing_damping"] < 0.05  # the barely damped swing mode
    assert tn.default_loop(ctx, "ctc") == "sampled"


@pytest.fixture(scope="module")
def small_tune():
    return tn.tune(SC, "sdc", SMALL)


def test_tuned_gains_give_the_reported_spectrum(small_tune, ctx):
    """Re-linearising with the returned gains reproduces the reported spectra and summary."""
    again = ev.evaluate(ctx, "sdc", small_tune.gains)
    for reported, fresh in ((small_tune.tuned.continuous, again.continuous),
                            (small_tune.tuned.sampled, again.sampled)):
        a = np.sort_complex(np.array([m.eigenvalue for m in reported]))
        b = np.sort_complex(np.array([m.eigenvalue for m in fresh]))
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    assert again.summary_sampled == small_tune.tuned.summary_sampled
    # and the gains are the pole placement of the reported poles
    p = small_tune.parameters
    g = pl.place_sdc_gains(SC, (p["swing_omega"], p["swing_zeta"]), (p["cog_omega"], p["cog_zeta"]),
                           p["integral_rate"])
    np.testing.assert_allclose(g.k_p, small_tune.gains.k_p, rtol=1e-12)


def test_tune_is_deterministic(small_tune):
    again = tn.tune(SC, "sdc", SMALL)
    assert again.parameters == small_tune.parameters
    assert again.to_dict()["tuned"]["summary_sampled"] == small_tune.to_dict()["tuned"]["summary_sampled"]


def test_tune_reports_the_paper_ctc_beside(small_tune):
    d = small_tune.to_dict()
    assert d["paper_ctc"]["controller"] == "ctc"
    assert d["paper_ctc"]["summary_continuous"]["swing_damping"] < 0.05  # the paper gains' swing
    from slungload.cli import dumps

    json.loads(dumps(d), parse_constant=lambda token: pytest.fail(f"non-strict JSON: {token}"))


def test_shipped_sdc_gains_come_from_their_stated_poles():
    """spec.ImprovedGains' defaults are place_sdc_gains of the poles in its comment (4 digits)."""
    g = pl.place_sdc_gains(SC, *SHIPPED_POLES)
    np.testing.assert_allclose(SC.sdc.k_p, g.k_p, rtol=1e-3)
    np.testing.assert_allclose(SC.sdc.k_d, g.k_d, rtol=1e-3)
    np.testing.assert_allclose(SC.sdc.k_i, g.k_i, rtol=1e-3)
    assert SC.sdc.k_swing == pytest.approx(g.k_swing, rel=1e-3)
    assert SC.sdc.k_swing_p == pytest.approx(g.k_swing_p, rel=1e-3)


@pytest.mark.parametrize("kw,field", [({"min_damping": 1.5}, "tune.min_damping"),
                                      ({"cog_time_constant": -1.0}, "tune.cog_time_constant"),
                                      ({"min_stiffness": -0.5}, "tune.min_stiffness"),
                                      ({"maxiter": 0}, "tune.maxiter"),
                                      ({"loop": "discrete"}, "tune.loop"),
                                      ({"objective": "fast"}, "tune.objective"),
                                      ({"min_swing_damping": 1.5}, "tune.min_swing_damping")])
def test_bad_settings_are_refused(kw, field):
    with pytest.raises(ScenarioError) as exc:
        tn.TuneSettings(**kw)
    assert exc.value.field == field


def test_unknown_controller_is_refused():
    with pytest.raises(ScenarioError) as exc:
        tn.tune(SC, "vc", SMALL)
    assert exc.value.field == "controller"


def test_slow_force_compliance_of_the_coupled_loop():
    """slow_force_stiffness's derivation on the 24-state continuous loop (shipped SDC gains): a
    force F along n split over the two vehicles moves their midpoint by x_p/d = β s (s² + g/h)/p₅(s)
    (d = F/M, p₅ the placed poles' polynomial) to 1e-5, and by ω/k_i (1e-3) well below the poles."""
    from slungload.control.improved import formation_frame
    from slungload.model.geometry import trim_for
    from slungload.scenario.spec import G0

    plant = lin.plant_linearisation(SC)
    A = lin.continuous_loop(plant, lin.controller_blocks(SC, "sdc", SC.sdc))
    F, h = formation_frame(trim_for(SC))
    n = F[:, 0]
    m, M = SC.vehicle.mass, SC.total_mass
    B = np.zeros(A.shape[0])
    B[:18] = plant.B @ np.concatenate([n, n]) * (M / 2)  # d = F/M = 1 m/s^2, F/2 on each vehicle
    C = np.zeros(A.shape[0])
    C[0:3] = C[6:9] = n / 2  # the vehicles' midpoint along n
    (ws, zs), (wc, zc), sig = SHIPPED_POLES
    p5 = np.polymul(np.polymul([1, 2 * zs * ws, ws * ws], [1, 2 * zc * wc, wc * wc]), [1, sig])
    for w in (0.003, 0.07, 0.3, 1.0):
        s = 1j * w
        G = C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B)
        model = (M / (2 * m)) * s * (s * s + G0 / h) / np.polyval(p5, s)
        assert abs(G / model - 1) < 1e-5
    G = C @ np.linalg.solve(0.003j * np.eye(A.shape[0]) - A, B)
    assert abs(abs(G) / (0.003 / SC.sdc.k_i[0]) - 1) < 1e-3
    # PX4's equivalent gains themselves are exactly as stiff as PX4
    kp, _, ki = pl.px4_equivalent_gains(SC)["b"]
    g = dataclasses.replace(SC.sdc, k_p=[kp, 2.4, 6.88], k_i=[ki, 0.72, 3.2])
    assert pl.slow_force_stiffness(SC, g) == pytest.approx(1.0, rel=1e-12)


def test_px4_equivalent_gains():
    """PX4's P + PI cascade as slot gains: k_d = K_v, k_p = K_v K_p + I, k_i = I K_p."""
    eq = pl.px4_equivalent_gains(SC)
    assert eq["b"] == pytest.approx((1.8 * 0.95 + 0.4, 1.8, 0.4 * 0.95))
    assert eq["z"] == pytest.approx((4.0 * 1.0 + 2.0, 4.0, 2.0))


def test_cli_tune_json(capsys, tmp_path):
    """The cheapest tune through the CLI: strict JSON on stdout, and --write's fragment loads back."""
    import argparse

    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command")
    tcli.add_tune_parser(sub)
    frag = tmp_path / "tuned.toml"
    args = ap.parse_args(["tune", "tc1", "--controller", "sdc", "--maxiter", "1", "--popsize", "2",
                          "--no-polish", "--json", "--write", str(frag)])
    assert args.func(args) == 0

    def refuse(token):
        raise ValueError(token)

    out = json.loads(capsys.readouterr().out, parse_constant=refuse)  # strict: no NaN/Infinity tokens
    assert out["scenario"] == "tc1" and out["controller"] == "sdc"
    assert {"k_p", "k_swing"} <= set(out["tuned"]["gains"])
    back = load_scenario("tc1", **tn.fragment_settings(frag.read_text())).sdc
    for f in tn.TUNED_FIELDS["sdc"]:
        np.testing.assert_array_equal(np.asarray(getattr(back, f)), np.asarray(out["tuned"]["gains"][f]))


def test_released_swing_settle_on_the_sampled_loop(ctx):
    """swing_settle_time: its linearised swing angle reads the released state as the design swing,
    the response decays on the stable loop, and a tighter threshold never settles sooner."""
    import math

    tau_own, tau_load = ctx.prediction(SC.sdc)
    ctrl = lin.controller_blocks(SC, "sdc", SC.sdc, tau_own=tau_own, tau_load=tau_load)
    sl = lin.sampled_loop(ctx.plant, ctrl, ctx.dt, ctx.delays, ctx.actuator_lag)
    cl = ctx.plant.cl
    g = ev._swing_gradient(cl)
    from slungload.model import pointmass as pm

    x = ev.released_swing_state(cl, 18)
    rv, _, rl, _ = pm.unpack_state(cl.x_trim)
    rv_s, _, rl_s, _ = pm.unpack_state(cl.x_trim + x)
    assert np.allclose(rv_s, rv) and np.linalg.norm(rl_s - rl) > 0  # only the load is moved
    assert abs(g @ x) == pytest.approx(math.radians(ev.DESIGN_SWING_DEG), rel=1e-3)
    loose = ev.swing_settle_time(sl, cl, fraction=0.2)
    tight = ev.swing_settle_time(sl, cl, fraction=0.05)
    assert 0.0 < loose <= tight < ev.TILT_HORIZON_S
