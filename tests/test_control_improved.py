"""The swing-damping cooperative controller (SDC): law, trim, governor, stability, determinism."""
import math

import numpy as np
import pytest

from slungload import load_scenario
from slungload.control import improved as imp
from slungload.analysis import evaluation as ev
from slungload.analysis import linear
from slungload.analysis import placement as pl
from slungload.control.improved import (BRAKING_FRACTION, SDCDesign, SwingDampingController,
                                        formation_frame, governor_step, sdc_force_kernel,
                                        sdc_force_reference, sdc_update_into, sdc_update_kernel)
from slungload.control.interfaces import FormationView, ReferenceSample
from slungload.model import pointmass as pm
from slungload.model.geometry import initial_load_position, trim_for
from slungload.scenario.spec import G0, ScenarioError
from slungload.sim import run

SC = load_scenario("tc1", model="pointmass", controller="sdc")
DESIGN = SDCDesign.from_scenario(SC)
TRIM = trim_for(SC)


def _rest_views(rv, rl):
    return [FormationView(0.0, np.array(rv, float), np.zeros((2, 3)), np.array(rl, float), np.zeros(3))] * 2


def test_formation_frame_of_tc1():
    """TC1's vehicles lie along y, so the swing direction n is ±x and h is the depth L̄ cos 30°."""
    F, h = formation_frame(TRIM)
    np.testing.assert_allclose(np.abs(F[:, 0]), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(F.T @ F, np.eye(3), atol=1e-12)
    assert h == pytest.approx(TRIM.L_bar * np.sqrt(1 - (5.0 / TRIM.L_bar) ** 2), rel=1e-12)


def test_kernel_equals_the_readable_law():
    """Compiled kernel vs numpy transcription on random states (tolerance 1e-9 relative)."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        i = int(rng.integers(2))
        r_i = TRIM.d_bar[i] + rng.normal(0, 1, 3)
        v_i, v_l = rng.normal(0, 1, 3), rng.normal(0, 1, 3)
        r_l = r_i + TRIM.c_bar[i] + rng.normal(0, 0.5, 3)
        ref_s = rng.normal(0, 1, 15)
        iota = rng.normal(0, 0.3, 3)
        u_k, d_k = sdc_force_kernel(i, r_i, v_i, r_l, v_l, ref_s, iota, DESIGN.consts)
        u_r, d_r = sdc_force_reference(DESIGN, i, r_i, v_i, r_l, v_l, ref_s, iota)
        np.testing.assert_allclose(u_k, u_r, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(d_k, d_r, rtol=1e-9, atol=1e-12)


def test_holds_the_trim_with_zero_derivative():
    """Vehicles on their slots, load at its equilibrium, reference at rest: u = ū, ẋ = 0."""
    r_ref = np.array([3.0, -2.0, -20.0])
    rv = r_ref + TRIM.d_bar
    rl = rv[0] + TRIM.c_bar[0]
    ctrl = SwingDampingController(SC)
    sps = ctrl.update(0.0, _rest_views(rv, rl), ReferenceSample(r_ref, np.zeros(3), np.zeros(3)))
    u = np.array([s.force for s in sps])
    np.testing.assert_allclose(u, TRIM.u_bar, atol=1e-9)
    p = pm.pack_pointmass(SC, damping=True, drag=False)
    xdot = pm.rhs(0.0, pm.pack_state(rv, np.zeros((2, 3)), rl, np.zeros(3)), u, p)
    assert np.max(np.abs(xdot)) < 1e-6  # m/s^2; the trim geometry is solved to ~1e-12 m
    assert np.all(ctrl.iota == 0.0)


@pytest.mark.parametrize("swing,cog,sigma,ks_sign", [((1.1, 0.75), (0.55, 0.85), 0.4, +1),
                                                     ((1.7, 0.72), (0.74, 0.77), 0.54, -1)])  # stiff CoG
def test_placed_poles_are_eigenvalues_of_the_continuous_loop(swing, cog, sigma, ks_sign):
    """place_sdc_gains is an exact pole placement of the out-of-plane subsystem, whatever the
    sign of the swing-rate gain k_s it needs."""
    g = pl.place_sdc_gains(SC, swing, cog, sigma)
    assert np.sign(g.k_swing) == ks_sign
    plant = linear.plant_linearisation(SC)
    A = linear.continuous_loop(plant, linear.controller_blocks(SC, "sdc", g))
    ev = np.linalg.eigvals(A)

    def pair(w, z):
        return complex(-z * w, w * np.sqrt(1 - z * z))

    for target in (pair(*swing), pair(*cog), complex(-sigma, 0.0)):
        assert np.min(np.abs(ev - target)) < 1e-6


@pytest.mark.parametrize("source", ["link", "onboard"])
def test_shipped_gains_stability_margin(source):
    """The shipped SDC gains on TC1, continuous and sampled (0.04 s delay, ZOH, actuator lag):
    every mode decays faster than 0.1 1/s, every CoG mode faster than 0.5 1/s, swing damping
    above 0.7 (placed: 0.716; the delay and lag raise it), the other oscillatory modes above 0.5
    (cable stretch excepted); and across the plane no softer than PX4 against a slow force.
    Both readings of the load's state: over the link (4 periods late, as the gains were tuned)
    and sensed on board (fresh)."""
    sc = SC.replace(**{"sensors.payload_source": source})
    ctx = ev.Context.of(sc)
    rep = ev.evaluate(ctx, "sdc", SC.sdc, with_tilt=False)
    for s in (rep.summary_continuous, rep.summary_sampled):
        assert s["max_real"] < -0.1
        assert s["cog_slowest_rate"] > 0.5
        assert s["swing_damping"] > 0.7
        assert s["other_damping"] > 0.5
    assert pl.slow_force_stiffness(SC, SC.sdc) >= 1.0


@pytest.mark.parametrize("source", ["link", "onboard"])
def test_sampled_linear_model_predicts_the_delayed_nonlinear_loop(source):
    """Regression guard of the sampled model: a 5 cm swing released in the point-mass loop with
    the 0.04 s link on (each vehicle sees the other 4 periods late, and the load too when it is
    sent over the link) follows the linear prediction to 1e-4 m over 8 s."""
    over = {"sim.pointmass_link": True, "reference.offset": [0.0, 0.0, 0.0], "initial.load_offset": [0.05, 0, 0],
            "sim.t_final": 8.0, "drag": False, "sensors.payload_source": source}
    sc = load_scenario("tc1", model="pointmass", controller="sdc", **over)
    res = run(sc)
    ctx = ev.Context.of(sc, actuator_lag=0.0)
    tau_own, tau_load = ctx.prediction(sc.sdc)
    blocks = linear.controller_blocks(sc, "sdc", sc.sdc, tau_own=tau_own, tau_load=tau_load)
    sl = linear.sampled_loop(ctx.plant, blocks, ctx.dt, ctx.delays, 0.0)
    m, ml, M = sc.vehicle.mass, sc.payload.mass, sc.total_mass
    rv_t, _, rl_t, _ = pm.unpack_state(ctx.plant.cl.x_trim)
    rl0 = initial_load_position(sc)
    # the run's reference is its initial CoG; express the run relative to the linearisation's
    cog0 = (m * sc.initial.r_vehicles.sum(0) + ml * rl0) / M
    cog_t = (m * rv_t.sum(0) + ml * rl_t) / M
    x = np.zeros(sl.Phi.shape[0])
    for b, pos in enumerate([sc.initial.r_vehicles[0], sc.initial.r_vehicles[1], rl0]):
        trim_pos = [rv_t[0], rv_t[1], rl_t][b]
        x[6 * b:6 * b + 3] = pos - cog0 - (trim_pos - cog_t)
    for (b, _j), k in sl.registers.items():  # the link is primed with the initial states
        x[k:k + 6] = x[6 * b:6 * b + 6]
    every = int(round(ctx.dt / sc.sim.dt))
    for k in range(int(round(8.0 / ctx.dt))):
        lin = x[12] + rl_t[0] - cog_t[0] + cog0[0]
        assert abs(res.r_load[every * k, 0] - lin) < 1e-4
        x = sl.Phi @ x


def test_the_ctc_sampled_loop_is_unstable_where_the_sdcs_is_not():
    """The finding the SDC answers: with the paper's 0.04 s delay the CTC's cancellation term
    destabilises the sampled loop (for its paper gains) when the load's state is sent over the
    link; the SDC's loop is stable."""
    ctx = ev.Context.of(SC.replace(**{"sensors.payload_source": "link"}))
    assert ev.evaluate(ctx, "ctc", SC.gains, with_tilt=False).summary_sampled["max_real"] > 1.0
    assert ev.evaluate(ctx, "sdc", SC.sdc, with_tilt=False).summary_sampled["max_real"] < 0.0


def _governor_run(r_of_t, v_of_t, a_of_t, T, g=SC.sdc, dt=0.01):
    F = DESIGN.frame
    st = np.zeros(10)
    st[0:3], st[3:6], st[9] = r_of_t(0.0), v_of_t(0.0), 1.0
    out = []
    for k in range(int(round(T / dt))):
        t = k * dt
        out.append(governor_step(st, r_of_t(t), v_of_t(t), a_of_t(t), dt, F, g.acc_max, g.vel_max, g.jerk_max,
                                 g.gov_k_p, g.gov_k_v))
    return np.array(out)


def test_governor_passes_a_reference_inside_its_budgets():
    """A slow minimum-jerk move (peak 0.14 m/s^2 across the plane, 0.14 m/s^3) is flown as given."""
    D, T = 5.0, 15.0

    def s(t):
        x = min(max(t / T, 0.0), 1.0)
        return D * (10 * x**3 - 15 * x**4 + 6 * x**5), D / T * 30 * x**2 * (1 - x)**2, \
            D / T**2 * 60 * x * (1 - x) * (1 - 2 * x)

    out = _governor_run(lambda t: np.array([s(t)[0], 0, -10.0]), lambda t: np.array([s(t)[1], 0, 0.0]),
                        lambda t: np.array([s(t)[2], 0, 0.0]), 20.0)
    ts = np.arange(out.shape[0]) * 0.01
    ref = np.array([s(t)[0] for t in ts])
    assert np.max(np.abs(out[:, 0] - ref)) < 1e-3


def test_governor_flies_a_step_inside_its_budgets_without_overshoot():
    """TC1's literal 15 m step: |a_n| <= acc_max, |ȧ_n| <= jerk_max, |v_n| <= vel_max (within
    one step's rounding), no overshoot, and it arrives."""
    g = SC.sdc
    tgt = np.array([15.0, 0.0, -10.0])
    out = _governor_run(lambda t: tgt if t > 0.5 else np.array([0, 0, -10.0]), lambda t: np.zeros(3),
                        lambda t: np.zeros(3), 40.0)
    a_n, v_n, j_n = out[:, 6], out[:, 3], out[:, 9]
    assert np.max(np.abs(a_n)) <= g.acc_max[0] * (1 + 1e-9)
    assert np.max(np.abs(j_n)) <= g.jerk_max[0] * (1 + 1e-6)
    assert np.max(np.abs(v_n)) <= g.vel_max[0] + g.acc_max[0] * 0.01
    assert np.max(out[:, 0]) <= 15.0 + 1e-6
    assert abs(out[-1, 0] - 15.0) < 1e-3
    # near the time-optimal move that accelerates at acc_max and brakes at BRAKING_FRACTION of it
    # (to rest: the last 5 cm would take another sqrt(2 0.05 / A_b) s)
    A, Ab = g.acc_max[0], BRAKING_FRACTION * g.acc_max[0]
    v_peak = np.sqrt(15.0 / (1 / (2 * A) + 1 / (2 * Ab)))
    t_ideal = v_peak / A + v_peak / Ab - np.sqrt(2 * 0.05 / Ab)
    t_arrive = np.argmax(np.abs(out[:, 0] - 15.0) < 0.05) * 0.01 - 0.5
    assert t_ideal - 0.5 < t_arrive < t_ideal + 3.0


def test_controller_is_deterministic_and_reset_restores_it():
    """Same scenario and seed, bit-identical run; the same object after reset() too (lossy link on)."""
    sc = load_scenario("tc1", model="pointmass", controller="sdc",
                       **{"sim.t_final": 8.0, "sim.pointmass_link": True, "link.loss_probability": 0.2,
                          "reference.kind": "quintic", "reference.t_start": 1.0})
    a, b = run(sc), run(sc)
    np.testing.assert_array_equal(a.r_load, b.r_load)
    np.testing.assert_array_equal(a.thrust_cmd, b.thrust_cmd)
    ctrl = SwingDampingController(sc, link=sc.link)
    c1 = run(sc, controller=ctrl)
    c2 = run(sc, controller=ctrl)  # the loop calls reset()
    np.testing.assert_array_equal(c1.thrust_cmd, c2.thrust_cmd)
    # a controller object flies the reference loop; run(sc) flies the compiled one, whose
    # quintic twin rounds the reference's x**3 differently (~1e-14 m), so: bits against the
    # reference engine, the stated fast-engine tolerance against the default run
    ref = run(sc.replace(**{"sim.engine": "reference"}))
    np.testing.assert_array_equal(c1.thrust_cmd, ref.thrust_cmd)
    np.testing.assert_allclose(a.thrust_cmd, ref.thrust_cmd, rtol=0,
                               atol=1e-6 * (1 + np.max(np.abs(ref.thrust_cmd))))


def test_lead_puts_the_load_on_the_reference_under_constant_acceleration():
    """With the lead, a steady acceleration a across the plane asks the vehicles ahead of their
    slots by (h/g) a and no swing correction: the law's output is then ū + (M/2) a."""
    a = 0.3
    ref_s = np.zeros(15)
    ref_s[6:9] = a * DESIGN.frame[:, 0]
    lead = DESIGN.h / G0 * a
    for i in range(2):
        r_i = TRIM.d_bar[i] + lead * DESIGN.frame[:, 0]
        r_l = TRIM.d_bar[i] + TRIM.c_bar[i]  # the load trails by the lead: hangs at atan(a/g)
        u, delta = sdc_force_kernel(i, r_i, np.zeros(3), r_l, np.zeros(3), ref_s, np.zeros(3), DESIGN.consts)
        np.testing.assert_allclose(delta, 0.0, atol=1e-12)
        np.testing.assert_allclose(u, TRIM.u_bar[i] + 0.5 * DESIGN.M * ref_s[6:9], atol=1e-9)


@pytest.mark.parametrize("field,value,reason", [
    ("k_p", [-0.1, 1.0, 1.0], "positive"),
    ("k_i", [0.1, -1.0, 1.0], "non-negative"),
    ("k_swing", float("nan"), "finite"),
    ("lead", 1.5, "<= 1"),
    ("acc_max", [0.3, 0.0, 1.0], "positive"),
    ("jerk_max", [0.1, 4.0, 2.0], "limit-cycles"),
    ("gov_k_v", 1.0, "overshoots"),
])
def test_bad_gains_are_refused_with_field_and_reason(field, value, reason):
    with pytest.raises(ScenarioError) as exc:
        load_scenario("tc1", **{f"sdc.{field}": value})
    assert exc.value.field == f"sdc.{field}"
    assert reason in exc.value.reason


def test_unreachable_poles_are_refused():
    """Poles that need a non-positive slot velocity gain (k_d = (c₂ - β k_i)/ω_f² <= 0: a fast
    integral under lightly damped pairs) are refused, naming the gain and the poles."""
    with pytest.raises(ScenarioError) as exc:
        pl.place_sdc_gains(SC, swing=(2.0, 0.1), cog=(2.0, 0.1), integral_rate=1.0)
    assert exc.value.field.endswith("k_d") and "not reachable" in exc.value.reason


def test_kz_scale_multiplies_the_slot_gains_only():
    sc = load_scenario("tc1", **{"gains.kz_scale": 1.2})
    d = SDCDesign.from_scenario(sc)
    np.testing.assert_allclose(d.K_p, 1.2 * DESIGN.K_p, rtol=1e-12)
    np.testing.assert_allclose(d.K_i, 1.2 * DESIGN.K_i, rtol=1e-12)
    assert d.consts[2] == DESIGN.consts[2] and d.consts[3] == DESIGN.consts[3]  # k_s, k_q unchanged


# ------------------------------------------------------------------ allocation-free kernel oracle
# The array version of the compiled update before it was made allocation-free (scalars, tuples,
# caller-provided arrays, inlined helpers), kept here uncompiled: plain Python floats and numpy
# perform the same IEEE operations as the compiled code did, so the new kernel must match it bit
# for bit. Regression guard for that rewrite (it kept every operation and its order).
def _old_budget_ratio(x, limits):
    s = 0.0
    for k in range(3):
        s = max(s, abs(x[k]) / limits[k])
    return s


def _old_governor_step(state, r_r, v_r, a_r, dt, frame, acc_max, vel_max, jerk_max, k_p, k_v):
    from slungload.control.improved import RESYNC_DISTANCE
    out = np.empty(12)
    e, v, a0, vr, ar = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    for p in range(3):
        for k in range(3):
            e[p] += frame[k, p] * (r_r[k] - state[k])
            v[p] += frame[k, p] * state[3 + k]
            a0[p] += frame[k, p] * state[6 + k]
            vr[p] += frame[k, p] * v_r[k]
            ar[p] += frame[k, p] * a_r[k]
    ne = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    synced = state[9] > 0.5
    if not synced and ne < RESYNC_DISTANCE and _old_budget_ratio(vr, vel_max) <= 1.0 \
            and _old_budget_ratio(ar, acc_max) <= 1.0:
        synced = True
    vd = vr.copy() if synced else np.zeros(3)
    if ne > 0.0:
        u = e / ne
        corr = k_p * ne
        nb = _old_budget_ratio(u, acc_max)
        if nb > 0.0:
            corr = min(corr, math.sqrt(2.0 * BRAKING_FRACTION * ne / nb))
        vd += corr * u
    nv = _old_budget_ratio(vd, vel_max)
    if nv > 1.0:
        vd /= nv
    a = k_v * (vd - v)
    if synced:
        a += ar
    na = _old_budget_ratio(a, acc_max)
    if na > 1.0:
        a /= na
    da = a - a0
    nj = _old_budget_ratio(da, jerk_max * dt)
    if nj > 1.0:
        da /= nj
    if na > 1.0 + 1e-9 or nv > 1.0 + 1e-9 or nj > 1.0 + 1e-9:
        synced = False
    state[9] = 1.0 if synced else 0.0
    for k in range(3):
        acc = a0[0] * frame[k, 0] + a0[1] * frame[k, 1] + a0[2] * frame[k, 2]
        dak = da[0] * frame[k, 0] + da[1] * frame[k, 1] + da[2] * frame[k, 2]
        acc += dak
        out[k], out[3 + k], out[6 + k], out[9 + k] = state[k], state[3 + k], acc, dak / dt
        state[k] += state[3 + k] * dt + 0.5 * acc * dt * dt
        state[3 + k] += acc * dt
        state[6 + k] = acc
    return out


def _old_force_kernel(i, r_i, v_i, r_l, v_l, ref_s, iota_i, c):
    # the packed layout of SDCDesign.consts (named since the layout grew a block per vehicle)
    N, LEAD, KP, KD = imp._C_N, imp._C_LEAD, imp._C_KP, imp._C_KD
    veh = imp._C_HEAD + imp._V_SIZE * i
    CBAR, DBAR, UBAR = veh + imp._V_CBAR, veh + imp._V_DBAR, veh + imp._V_UBAR  # vehicle i's
    na = nj = 0.0
    for k in range(3):
        na += c[N + k] * ref_s[6 + k]
        nj += c[N + k] * ref_s[9 + k]
    ns = sum(c[N + k] * ref_s[12 + k] for k in range(3))
    lead, lead_dot = c[LEAD] * na, c[LEAD] * nj
    s, sd = lead, lead_dot
    for k in range(3):
        s += c[N + k] * (r_l[k] - r_i[k] - c[CBAR + k])
        sd += c[N + k] * (v_l[k] - v_i[k])
    delta, eps = np.empty(3), np.empty(3)
    for k in range(3):
        delta[k] = ref_s[k] + c[DBAR + k] + lead * c[N + k] - r_i[k]
        eps[k] = ref_s[3 + k] + lead_dot * c[N + k] - v_i[k]
    sw = c[2] * sd + c[3] * s + c[LEAD] * ns
    u = np.empty(3)
    for p in range(3):
        a = ref_s[6 + p] + iota_i[p] + sw * c[N + p]
        for q in range(3):
            a += c[KP + 3 * p + q] * delta[q] + c[KD + 3 * p + q] * eps[q]
        u[p] = c[UBAR + p] + c[0] * a
    return u, delta


def _old_update_kernel(gov, ref, dt, views, iota, taus, c):
    # the reference as given, its jerk over the period (the governor is a reference kind now)
    j = (ref[2] - gov[6:9]) / dt
    ref_s = np.concatenate([ref[0], ref[1], ref[2], j, (j - gov[3:6]) / dt])
    gov[6:9], gov[3:6] = ref[2], j
    u = np.empty((2, 3))
    for i in range(2):
        ri = views[0, i] + taus[0] * views[1, i]
        rl = views[2, i] + taus[1] * views[3, i]
        u[i], delta = _old_force_kernel(i, ri, views[1, i], rl, views[3, i], ref_s, iota[i], c)
        nrm = 0.0
        for p in range(3):
            acc = 0.0
            for q in range(3):
                acc += c[imp._C_KI + 3 * p + q] * delta[q]
            iota[i, p] += dt * acc
            nrm += iota[i, p] * iota[i, p]
        nrm = math.sqrt(nrm)
        if nrm > c[4]:
            for p in range(3):
                iota[i, p] = iota[i, p] * c[4] / nrm
    return u, ref_s


def _recorded_updates():
    """(ref (3, 3), views (4, 2, 3)) per 100 Hz update from a short SDC flight of TC1's 15 m step
    (the governor saturates, chases and resyncs), each vehicle's view of itself and of the load
    perturbed by its own noise (the views differ, as over a link)."""
    sc = load_scenario("tc1", model="pointmass", controller="sdc", **{"sim.t_final": 12.0})
    res = run(sc)
    rng = np.random.default_rng(11)
    seq = []
    for k in range(res.t.size):
        ref = np.array([res.r_ref[k], res.v_ref[k], res.a_ref[k]])
        views = np.empty((4, 2, 3))
        for i in range(2):
            views[0, i], views[1, i] = res.r_vehicles[k, i], res.v_vehicles[k, i]
            views[2, i], views[3, i] = res.r_load[k], res.v_load[k]
        seq.append((ref, views + rng.normal(0.0, 0.02, views.shape)))
    return sc, seq


def test_allocation_free_update_equals_the_array_version_bit_for_bit():
    """sdc_update_into / sdc_update_kernel (compiled, allocation-free) against the uncompiled
    array version they replaced, over a recorded flight with the link's prediction horizons:
    u, the governor output, its state and the integrals identical to the bit at every update
    (array_equal: the rewrite kept each operation and its order). The public governor_step and
    sdc_force_kernel wrappers too."""
    sc, seq = _recorded_updates()
    d = SDCDesign.from_scenario(sc)
    c = d.consts
    taus = np.array([0.04, 0.04])
    dt = sc.sim.controller_dt
    g_old, g_new, g_into, g_pub, g_gov = (np.zeros(10) for _ in range(5))
    for g in (g_old, g_new, g_into, g_pub, g_gov):
        g[0:3], g[3:6], g[6:9], g[9] = seq[0][0][0], 0.0, seq[0][0][2], 1.0
    i_old, i_new, i_into = (np.zeros((2, 3)) for _ in range(3))
    u_into, rs_into = np.empty((2, 3)), np.empty(15)
    obs = np.full((2, 11), np.nan)  # the SDC's consts leave sdc-dob's observers off: never read nor written
    n_chasing = 0
    for ref, views in seq:
        u_o, rs_o = _old_update_kernel(g_old, ref, dt, views, i_old, taus, c)
        u_n, rs_n = sdc_update_kernel(g_new, ref, dt, views, i_new, obs, taus, c)
        sdc_update_into(g_into, ref, dt, views, i_into, obs, taus, c, u_into, rs_into)
        rs_p = governor_step(g_pub, ref[0], ref[1], ref[2], dt, d.frame, d.gains.acc_max, d.gains.vel_max,
                             d.gains.jerk_max, d.gains.gov_k_p, d.gains.gov_k_v)
        rs_g = _old_governor_step(g_gov, ref[0], ref[1], ref[2], dt, d.frame, d.gains.acc_max, d.gains.vel_max,
                                  d.gains.jerk_max, d.gains.gov_k_p, d.gains.gov_k_v)
        for u, rs, g, io in ((u_n, rs_n, g_new, i_new), (u_into, rs_into, g_into, i_into)):
            np.testing.assert_array_equal(u, u_o)
            np.testing.assert_array_equal(rs, rs_o)
            np.testing.assert_array_equal(g, g_old)
            np.testing.assert_array_equal(io, i_old)
        np.testing.assert_array_equal(rs_p, rs_g)  # the governor (now a reference generator) as well
        np.testing.assert_array_equal(g_pub, g_gov)
        n_chasing += g_gov[9] < 0.5
        for i in range(2):
            args = (i, views[0, i], views[1, i], views[2, i], views[3, i], rs_o, i_old[i], c)
            for new, old in zip(sdc_force_kernel(*args), _old_force_kernel(*args)):
                np.testing.assert_array_equal(new, old)
    assert n_chasing > 10  # the sequence exercised the governor's chase and its budgets
    assert np.max(np.abs(i_old)) > 0.0
    assert np.all(np.isnan(obs))
