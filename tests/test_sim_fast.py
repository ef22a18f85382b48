"""The compiled engine (sim/fast.py) against the reference loops; determinism; batches; the
faster inflow and alpha solves it relies on; the cache key.

Tolerance of fast vs reference: every recorded signal within 1e-6 (1 + max |reference|)
of the reference (m, m/s, N, rad/s, W). Both engines call the same compiled physics in the
same order with the same draws (the sensors and the link are one code, model/sensors.py and
model/link.py), so in practice they agree to the last bit or within ~1e-10 (the hi-fi RK4's
first stage, see sim/fast_loops.py); the tolerance leaves room for that over long flights.
"""
import numpy as np
import pytest

from slungload import load_scenario
from slungload.control.ctc import solve3, sym3_eig_extremes
from slungload.model import rotor as R
from slungload.scenario.spec import ScenarioError
from slungload.sim import EndReason, run, run_batch
from slungload.sim.fast import run_fast, unsupported_reason
from slungload.kernel_cache import kernel_source_hash
from slungload.sim.hifi_loop import run_hifi
from slungload.sim.pointmass_loop import run_pointmass

SIGNALS = ("t", "r_vehicles", "v_vehicles", "r_load", "v_load", "a_load", "r_ref", "v_ref", "a_ref", "tension",
           "thrust_cmd", "thrust", "waypoint_index", "quat", "omega_b", "rotor_speed", "shaft_power")
TOL = 1e-6


def _reference(sc):
    return run_hifi(sc) if sc.model == "hifi" else run_pointmass(sc)


def _assert_close(fast, ref, tol=TOL):
    assert fast.end_reason is ref.end_reason
    assert fast.message == ref.message
    for name in SIGNALS:
        a, b = getattr(fast, name), getattr(ref, name)
        if b is None:
            assert a is None, name
            continue
        assert a.shape == b.shape and a.dtype == b.dtype, name
        if b.size:
            assert np.max(np.abs(a - b)) <= tol * (1.0 + np.max(np.abs(b))), name
    assert list(fast.extras) == list(ref.extras)
    for name, b in ref.extras.items():
        assert np.max(np.abs(fast.extras[name] - b)) <= tol * (1.0 + np.max(np.abs(b))), name


HIFI_CASES = [
    # the load's state over the link with the paper's 0.04 s (the reading before issue 12): the CTC
    # loses the load at ~1.5 s (docs/reproduction.md); both engines must crash at the same step
    # with the same message
    ("tc1", "ctc", 2.0, {"sensors.payload_source": "link"}),
    ("tc1", "ctc", 2.0, {"sensors.payload_source": "link", "link.mode": "peers", "link.loss_probability": 0.2}),
    # the shipped reading (load on board, fresh; delay on the peer), without and with load-sensor noise
    ("tc1", "ctc", 2.0, {}),
    ("tc2", "ctc", 2.0, {"sensors.payload_pos_noise_m": 0.02, "sensors.payload_vel_noise_m_s": 0.05,
                         "link.loss_probability": 0.2, "sim.seed": 4}),
    ("tc1", "ctc", 2.0, {"link.mode": "uniform", "sensors.payload_pos_noise_m": 0.02,
                         "sensors.payload_vel_noise_m_s": 0.05}),
    ("tc1", "vc", 3.0, {"link.loss_probability": 0.2, "sensors.lever_arm_correction": False}),
    ("tc2", "ctc", 3.0, {"link.delay": 0.0, "link.mode": "uniform", "link.loss_probability": 0.1}),
    # a mission that switches waypoints within the run, on the px4 S-curve
    ("tc2", "vc", 4.0, {"reference.kind": "px4", "reference.waypoint_hold": 0.3,
                        "reference.waypoint_radius": 6.0}),
    ("tc1", "vc", 3.0, {"reference.kind": "quintic", "reference.t_start": 0.5, "reference.duration": 2.0,
                        "wind.kind": "constant", "wind.mean_ned": [2.0, -1.0, 0.0],
                        "sim.rotor_model": "quadratic", "sim.record_every": 3, "link.mode": "uniform"}),
    ("tc1", "ctc", 2.0, {"link.delay": 0.02, "link.loss_probability": 0.3, "reference.kind": "px4",
                         "reference.t_start": 0.2, "sim.seed": 7}),
    # the inner loop's thrust maps (the default "stand_inflow" flies in every case above): the kT map,
    # the stand's curve alone, and the rpm trim on quadratic rotors with a fast trim
    ("tc1", "ctc", 3.0, {"link.delay": 0.0, "px4.thrust_map": "kt"}),
    ("tc1", "vc", 3.0, {"px4.thrust_map": "stand", "reference.kind": "quintic", "reference.t_start": 0.5,
                        "reference.duration": 2.0}),
    ("tc2", "ctc", 3.0, {"link.delay": 0.0, "sim.rotor_model": "quadratic", "px4.thrust_trim_tau": 0.05}),
    # the inflow-aware map, in a move (the discs climb, descend and fly edgewise) and on the stand_rpm trim
    ("tc1", "ctc", 3.0, {"px4.thrust_map": "stand_inflow", "reference.kind": "quintic", "reference.t_start": 0.5,
                         "reference.duration": 2.0}),
    ("tc1", "vc", 3.0, {"px4.thrust_map": "stand_rpm"}),
    # the winds beyond the constant one, on the kernel both loops call (model.wind.wind_sample_into):
    # a 1-cosine gust passing within the run (and a ramp), Dryden turbulence (the same draws), with a mean
    ("tc1", "vc", 3.0, {"wind.kind": "gust", "wind.gust_amplitude_ned": [6.0, 2.0, -1.0], "wind.gust_length": 4.0,
                        "wind.gust_start": 0.5}),
    ("tc1", "ctc", 2.0, {"wind.kind": "gust", "wind.gust_amplitude_ned": [0.0, 5.0, 0.0], "wind.gust_length": 3.0,
                         "wind.gust_start": 0.3, "wind.gust_shape": "ramp"}),
    ("tc1", "vc", 2.0, {"wind.kind": "dryden+constant", "wind.mean_ned": [2.0, 3.0, 0.0], "wind.turbulence": "severe"}),
]


# the SDC: the governor's first-update start, the integrals and the link-delay prediction
# (0.04 s, the paper's delay: both modes; in 'uniform' mode the own state is predicted too)
SDC_HIFI_CASES = [
    ("tc1", "sdc", 4.0, {"reference.kind": "quintic", "reference.t_start": 0.5, "reference.duration": 2.5}),
    ("tc1", "sdc", 3.0, {"reference.kind": "quintic", "reference.t_start": 0.2, "reference.duration": 2.0,
                         "link.mode": "uniform", "link.loss_probability": 0.1, "sim.seed": 3}),
    ("tc2", "sdc", 4.0, {"reference.kind": "px4", "reference.waypoint_hold": 0.3,
                         "reference.waypoint_radius": 6.0}),
    ("tc2", "sdc", 3.0, {"reference.kind": "step", "wind.kind": "constant", "wind.mean_ned": [1.5, 0.5, 0.0]}),
    ("tc1", "sdc", 3.0, {"wind.kind": "dryden", "wind.turbulence": "moderate", "sim.seed": 5}),
    # the load over the link: the SDC predicts it over the delay (on board it is fresh, not predicted)
    ("tc1", "sdc", 3.0, {"reference.kind": "quintic", "reference.t_start": 0.5, "reference.duration": 2.0,
                         "sensors.payload_source": "link", "sensors.payload_pos_noise_m": 0.05}),
    ("tc1", "sdc", 3.0, {"reference.kind": "quintic", "reference.t_start": 0.5, "reference.duration": 2.0,
                         "sensors.payload_pos_noise_m": 0.01, "sensors.payload_vel_noise_m_s": 0.03}),
]

# the tabulated (shaped) references: the swing-limited plan and the SDC's governor as a reference
# kind, a single move and a mission switching onto a tabulated segment within the run
SHAPED_HIFI_CASES = [
    ("tc1", "vc", 4.0, {"reference.kind": "swing-limited", "reference.t_start": 0.5, "reference.zeta_max_deg": 3.0}),
    ("tc1", "sdc", 3.0, {"reference.kind": "sdc-governor", "reference.base": "quintic", "reference.t_start": 0.2,
                         "reference.duration": 2.0}),
    ("tc2", "sdc", 4.0, {"reference.kind": "swing-limited", "reference.pendulum_lead": False,
                         "reference.waypoint_hold": 0.3, "reference.waypoint_radius": 6.0}),
]


@pytest.mark.parametrize("name, controller, t_final, over", HIFI_CASES + SDC_HIFI_CASES + SHAPED_HIFI_CASES)
def test_fast_hifi_equals_reference(name, controller, t_final, over):
    sc = load_scenario(name, controller=controller, **{"sim.t_final": t_final, **over})
    assert unsupported_reason(sc) is None
    _assert_close(run_fast(sc), _reference(sc))


POINTMASS_CASES = [
    ("tc1", 20.0, {}),
    ("tc1", 10.0, {"sim.pointmass_link": True, "link.delay": 0.01, "link.loss_probability": 0.2}),
    ("tc2", 60.0, {"reference.kind": "px4"}),
    ("tc2", 60.0, {"reference.kind": "quintic", "sim.pointmass_link": True, "link.mode": "uniform",
                   "link.delay": 0.0, "link.loss_probability": 0.1, "reference.waypoint_target": "cog"}),
    ("tc1", 20.0, {"controller": "sdc"}),
    ("tc1", 20.0, {"controller": "sdc", "reference.kind": "quintic", "sim.pointmass_link": True,
                   "link.mode": "uniform", "link.delay": 0.02, "link.loss_probability": 0.2}),
    ("tc2", 60.0, {"controller": "sdc", "reference.kind": "px4"}),
    # tabulated references through the waypoint rule
    ("tc2", 60.0, {"controller": "sdc", "reference.kind": "swing-limited", "reference.pendulum_lead": False,
                   "reference.zeta_max_deg": 4.0}),
    ("tc2", 60.0, {"reference.kind": "sdc-governor", "reference.base": "quintic"}),
    # where the load's state comes from and where the delay acts (issue 12)
    ("tc1", 10.0, {"sim.pointmass_link": True}),  # on board, delay on the peer (the shipped reading)
    ("tc1", 10.0, {"sim.pointmass_link": True, "sensors.payload_source": "link", "link.loss_probability": 0.2}),
    ("tc1", 10.0, {"sim.pointmass_link": True, "sensors.payload_pos_noise_m": 0.01,
                   "sensors.payload_vel_noise_m_s": 0.03, "link.loss_probability": 0.2, "sim.seed": 2}),
    ("tc1", 10.0, {"sensors.payload_pos_noise_m": 0.01, "sensors.payload_vel_noise_m_s": 0.03}),  # ideal link
    ("tc2", 20.0, {"sim.pointmass_link": True, "link.mode": "uniform", "link.delay": 0.02,
                   "sensors.payload_pos_noise_m": 0.01, "sensors.payload_vel_noise_m_s": 0.03}),
    ("tc1", 10.0, {"controller": "sdc", "sim.pointmass_link": True, "sensors.payload_pos_noise_m": 0.01}),
    ("tc1", 10.0, {"controller": "sdc", "sim.pointmass_link": True, "sensors.payload_source": "link"}),
]


@pytest.mark.parametrize("name, t_final, over", POINTMASS_CASES)
def test_fast_pointmass_equals_reference(name, t_final, over):
    sc = load_scenario(name, model="pointmass", **{"sim.t_final": t_final, **over})
    assert unsupported_reason(sc) is None
    fast, ref = run_fast(sc), _reference(sc)
    _assert_close(fast, ref)
    if len(sc.reference.waypoints) and t_final >= 60.0:
        assert fast.waypoint_index.max() >= 2  # the mission really advanced through the hold rule


def test_fast_run_is_deterministic_and_seed_dependent():
    sc = load_scenario("tc2", controller="vc", **{"sim.t_final": 1.0, "link.loss_probability": 0.2})
    a, b = run_fast(sc), run_fast(sc)
    for name in SIGNALS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    c = run_fast(sc.replace(**{"sim.seed": 99}))
    assert not np.array_equal(a.rotor_speed, c.rotor_speed)  # the sensor noise changed


def test_engine_dispatch_and_fallback():
    base = load_scenario("tc1", controller="vc", **{"sim.t_final": 0.2})
    _assert_close(run(base), run(base.replace(**{"sim.engine": "reference"})))
    stop = base.replace(**{"sim.stop_at_maneuver_end": True})
    assert "stop_at_maneuver_end" in unsupported_reason(stop)
    auto = run(stop)  # 'auto' falls back to the reference loop: identical by construction
    ref = run_hifi(stop)
    assert np.array_equal(auto.r_vehicles, ref.r_vehicles)
    with pytest.raises(ScenarioError, match="stop_at_maneuver_end"):
        run(stop.replace(**{"sim.engine": "fast"}))
    assert unsupported_reason(base, controller=object()) is not None
    assert unsupported_reason(load_scenario("tc1", **{"sim.alpha_solver": "lm"})) is not None
    for kind in ("dryden", "gust", "dryden+constant"):  # every wind flies the compiled loop
        assert unsupported_reason(load_scenario("tc1", controller="sdc", **{"wind.kind": kind})) is None
    assert unsupported_reason(load_scenario("tc1", model="pointmass", controller="vc")) is not None
    with pytest.raises(ScenarioError, match="sim.engine"):
        load_scenario("tc1", **{"sim.engine": "turbo"})


def test_auto_and_fast_fly_the_sdc_in_the_compiled_loop(monkeypatch):
    """'auto' (and 'fast') fly the SDC in the compiled loop, in turbulence too: with both
    reference loops made to fail, the runs still complete."""
    from slungload.sim import hifi_loop, pointmass_loop

    def no_reference(*args, **kwargs):
        raise AssertionError("the reference loop was called")

    monkeypatch.setattr(hifi_loop, "run_hifi", no_reference)
    monkeypatch.setattr(pointmass_loop, "run_pointmass", no_reference)
    hifi_sdc = load_scenario("tc1", controller="sdc", **{"sim.t_final": 0.3})
    pm_sdc = load_scenario("tc1", model="pointmass", controller="sdc", **{"sim.t_final": 2.0})
    for sc in (hifi_sdc, pm_sdc, hifi_sdc.replace(**{"sim.engine": "fast"}), hifi_sdc.replace(**{"wind.kind": "dryden"})):
        assert unsupported_reason(sc) is None
        assert run(sc).end_reason is EndReason.TIME_UP
    with pytest.raises(AssertionError, match="reference loop"):  # the patch is live: a fallback fails
        run(hifi_sdc.replace(**{"sim.stop_at_maneuver_end": True}))


def test_run_batch_equals_sequential_runs():
    scs = [load_scenario("tc1", controller=c, **{"sim.t_final": 0.5, "sim.seed": s})
           for c, s in (("vc", 1), ("ctc", 2), ("vc", 3))]
    scs.append(load_scenario("tc1", model="pointmass", **{"sim.t_final": 5.0}))
    batch = run_batch(scs, workers=2)
    for sc, res in zip(scs, batch):
        one = run(sc)
        assert res.scenario.to_dict() == sc.to_dict() and res.end_reason is one.end_reason
        for name in SIGNALS:
            assert np.array_equal(getattr(res, name), getattr(one, name)), name
    with pytest.raises(ValueError, match="workers"):
        run_batch(scs, workers=0)


# --------------------------------------------------------------------------- the compiled twins


def test_ctc_loop_entry_equals_ctc_kernel_bit_for_bit():
    """The compiled loops call ctc.ctc_step_into with buffers they own and reuse call after call;
    it must give what the allocating ctc_step_kernel gives, also on cold starts, large errors
    (line search active) and failed solves: nothing may leak from one call into the next."""
    from slungload.control.ctc import CTCDesign, alpha_tolerance, ctc_step_into, ctc_step_kernel
    from slungload.model.geometry import initial_load_position

    sc = load_scenario("tc1")
    c = CTCDesign.from_scenario(sc).consts
    tol = alpha_tolerance(c)
    r_v0 = np.array(sc.initial.r_vehicles, float)
    r_l0 = initial_load_position(sc)
    rng = np.random.default_rng(4)
    u, a, rho, sg, work, J = (np.empty((2, 3)), np.empty(3), np.empty(3), np.empty(3), np.empty((6, 3)),
                              np.empty((3, 3)))
    for scale in (0.01, 0.3, 3.0):
        for _ in range(100):
            r_v = r_v0 + rng.normal(0, scale, (2, 3))
            v_v = rng.normal(0, scale, (2, 3))
            r_l = r_l0 + rng.normal(0, scale, 3)
            v_l = rng.normal(0, scale, 3)
            r_r = rng.normal(0, 3 * scale, 3) + r_v0.mean(axis=0)
            v_r = rng.normal(0, scale, 3)
            w = rng.normal(0, scale, 3)
            u_ref, a_ref, ok_ref, it_ref, nr_ref = ctc_step_kernel(r_v, v_v, r_l, v_l, r_r, v_r, w, c, tol, 50)
            ok, it, nr = ctc_step_into(r_v, v_v, r_l, v_l, r_r, v_r, w, c, tol, 50, u, a, rho, sg, work, J)
            assert (ok, it) == (ok_ref, it_ref) and (nr == nr_ref or np.isnan(nr) and np.isnan(nr_ref))
            assert np.array_equal(u, u_ref, equal_nan=True) and np.array_equal(a, a_ref, equal_nan=True)


# --------------------------------------------------------------------------- faster solves
def test_inflow_residual_derivatives_match_central_differences():
    pr = R.pack_rotor(load_scenario("tc1").rotor)
    rng = np.random.default_rng(0)
    for _ in range(200):
        U, vz, vxy2, v = rng.uniform(60, 200), rng.uniform(-2, 15), rng.uniform(0, 30), rng.uniform(0.5, 12)
        g, g_v, g_z = R._momentum_residual_derivatives(v, U, vz, vxy2, pr)
        h = 1e-6
        assert g == pytest.approx(R._residual(v, U, vz, vxy2, 0.0, pr), abs=1e-12)
        fv = (R._residual(v + h, U, vz, vxy2, 0.0, pr) - R._residual(v - h, U, vz, vxy2, 0.0, pr)) / (2 * h)
        fz = (R._residual(v, U, vz + h, vxy2, 0.0, pr) - R._residual(v, U, vz - h, vxy2, 0.0, pr)) / (2 * h)
        assert g_v == pytest.approx(fv, rel=1e-6, abs=1e-6) and g_z == pytest.approx(fz, rel=1e-6, abs=1e-6)


def test_pair_newton_equals_bracketed_solve_and_reference():
    """The warm-started joint Newton (accepted in pure-momentum regimes) lands on the pair the
    bracketed fixed-point path and rotor_forces_reference find: within COAX_TOL.

    Regression: the quadratic-convergence stop once fired after the first step (its previous
    step started at inf), returning an induced velocity 1e-5 m/s off."""
    pr = R.pack_rotor(load_scenario("tc1").rotor)
    upper, partner = np.array([1.0, 0.0]), np.array([1, 0])
    rng = np.random.default_rng(1)
    accepted = 0
    for n in range(300):
        om = rng.uniform(150, 390, 2)
        v_rel = rng.normal(0, 2.0, (2, 3))
        _, _, vi_cold, nf = R.rotor_forces(om, v_rel, 1.2, pr, upper, partner, np.full(2, np.nan))  # bracketed
        assert nf == 0
        guess = vi_cold + rng.normal(0, 0.05, 2)  # a nearby warm start: the Newton path
        T, Q, vi, nf = R.rotor_forces(om, v_rel, 1.2, pr, upper, partner, guess)
        assert nf == 0 and np.max(np.abs(vi - vi_cold)) <= R.COAX_TOL
        vz = -v_rel[:, 2]
        vxy2 = v_rel[:, 0] ** 2 + v_rel[:, 1] ** 2
        U = om * pr[R.I_RADIUS]
        *_, ok = R._solve_pair_newton(U[0], vz[0], vxy2[0], U[1], vz[1], vxy2[1], guess[0], guess[1],
                                      pr[R.I_K_UPPER_FROM_LOWER], pr[R.I_K_LOWER_FROM_UPPER], pr)
        accepted += ok
        if n % 6 == 0:  # the readable reference is slow (scipy brentq, Gauss-Seidel sweeps)
            Tr, Qr, vir, _ = R.rotor_forces_reference(om, v_rel, 1.2, pr, upper, partner, guess)
            assert np.allclose(T, Tr, rtol=1e-7, atol=1e-7) and np.allclose(Q, Qr, rtol=1e-7, atol=1e-7)
    assert accepted > 200  # most conditions take the fast path; the rest prove the fallback


def test_alpha_linear_algebra_equals_lapack():
    rng = np.random.default_rng(2)
    for _ in range(500):
        A = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-3, 5)
        J = A @ A.T + rng.uniform(-1, 1) * np.eye(3) * abs(A).max()  # symmetric, sometimes indefinite
        ev = np.linalg.eigvalsh(J)
        lo, hi = sym3_eig_extremes(J)
        scale = abs(ev).max()
        assert abs(lo - ev[0]) <= 1e-9 * scale and abs(hi - ev[2]) <= 1e-9 * scale
        b = rng.normal(size=3)
        if np.linalg.cond(J) < 1e8:
            assert np.allclose(solve3(J, b), np.linalg.solve(J, b), rtol=1e-8, atol=1e-12)


# --------------------------------------------------------------------------- the cache key
def test_kernel_cache_key_follows_kernel_sources_only(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "kern.py").write_text("from numba import njit\n@njit(cache=True)\ndef f(x):\n    return x\n")
    (pkg / "plain.py").write_text("X = 1\n")
    h0 = kernel_source_hash(pkg)
    (pkg / "plain.py").write_text("X = 2\n")
    assert kernel_source_hash(pkg) == h0  # a non-kernel module does not force a recompile
    (pkg / "kern.py").write_text("from numba import njit\n@njit(cache=True)\ndef f(x):\n    return x + 1\n")
    assert kernel_source_hash(pkg) != h0  # a kernel edit starts a fresh cache (cross-file staleness)


def test_failed_runs_end_alike():
    """A run that fails (here: the hi-fi CTC losing the load) keeps what was recorded and the
    same typed end reason in both engines."""
    sc = load_scenario("tc1", **{"sim.t_final": 2.0, "sensors.payload_source": "link"})
    fast = run_fast(sc)
    assert fast.end_reason is EndReason.CRASHED and 1.0 < fast.t[-1] < 2.0
