"""The Cooperative Transportation Controller (31)-(38): algebra, α, and what Appendix B relies on."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from slungload import load_scenario
from slungload.control.ctc import (CTCDesign, alpha_is_physical, CooperativeTransportController, alpha_residual_kernel,
                                   alpha_tolerance, ctc_step_kernel, ctc_thrust_kernel,
                                   ctc_thrust_reference, error_variables, solve_alpha_lm,
                                   solve_alpha_newton)
from slungload.control.interfaces import FormationView, ReferenceSample
from slungload.model import pointmass as pm
from slungload.scenario.spec import G0

SC = load_scenario("tc1", model="pointmass")
D = CTCDesign.from_scenario(SC)
C = D.consts
TOL = alpha_tolerance(C)
vec3 = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array)


def test_newton_handles_a_15m_reference_jump_from_a_cold_start():
    """TC1's step: ρ jumps to 15 m; the paper's LM from zero and our Newton find the same α."""
    rho, sigma = np.array([15.0, 0, 0]), np.zeros(3)
    a, ok, it, _ = solve_alpha_newton(rho, sigma, -rho, C, TOL, 100)
    a_lm, ok_lm, _, _ = solve_alpha_lm(rho, sigma, C, TOL)
    assert ok and ok_lm and it < 25
    np.testing.assert_allclose(a, a_lm, atol=1e-6)


def test_lm_from_zero_can_find_a_compressed_cable_root():
    """Regression guard: (38) has spurious roots; the paper's LM from α = 0 reaches one for a 3 m
    vertical CoG error (load level with the vehicles, cables compressed). It must be reported as a
    failed solve; Newton from α = -ρ (trim cable geometry) finds the physical root."""
    rho, sigma = np.array([0.0, 0.0, 3.0]), np.zeros(3)
    a_lm, ok_lm, _, nr_lm = solve_alpha_lm(rho, sigma, C, TOL)
    assert nr_lm <= TOL and not alpha_is_physical(a_lm, rho, C) and not ok_lm
    a, ok, _, _ = solve_alpha_newton(rho, sigma, -rho, C, TOL, 100)
    assert ok and alpha_is_physical(a, rho, C)
    assert abs(a[2] + 3.0) < 1e-2


def test_alpha_of_zero_is_zero():
    a, ok, it, nr = solve_alpha_newton(np.zeros(3), np.zeros(3), np.zeros(3), C, TOL, 50)
    assert ok and it == 0 and np.linalg.norm(a) < 1e-9  # trim rounding only
    a2, ok2, _, _ = solve_alpha_lm(np.zeros(3), np.zeros(3), C, TOL)
    assert ok2 and np.linalg.norm(a2) < 1e-9


@settings(max_examples=60, deadline=None)
@given(vec3, vec3, st.floats(0.1, 5.0))
def test_alpha_solves_38_and_lm_agrees_with_newton(rho, sigma, scale):
    rho, sigma = rho * scale, sigma * scale / 5
    a, ok, _, nr = solve_alpha_newton(rho, sigma, -rho, C, TOL, 100)
    assert ok and nr <= TOL
    assert np.linalg.norm(alpha_residual_kernel(a, rho, sigma, C)) <= TOL
    assert alpha_is_physical(a, rho, C)
    a_lm, ok_lm, _, _ = solve_alpha_lm(rho, sigma, C, TOL)
    if not ok_lm:  # LM from zero found a spurious (compressed-cable) root: see the test below
        assert not alpha_is_physical(a_lm, rho, C) or np.linalg.norm(alpha_residual_kernel(a_lm, rho, sigma, C)) > TOL
        return
    # both meet |r| <= 1 mN; across the soft out-of-plane direction (∂r/∂α_x ~ M (T_1+T_2)/(m_l L̄)
    # ~ 270 N/m) that leaves α uncertain by ~4 µm, i.e. m K_δ Δα ~ 1e-4 N of thrust
    np.testing.assert_allclose(a, a_lm, atol=1e-5)
    # warm start from a nearby solution converges to the same α
    a_w, ok_w, _, _ = solve_alpha_newton(rho, sigma, a + 1e-3, C, TOL, 100)
    assert ok_w
    np.testing.assert_allclose(a_w, a, atol=1e-9)


def _random_state(rng, spread=1.0):
    """A random state with both cables taut (the design model's bilateral Hooke cable and the
    plant's unilateral one agree only then)."""
    tr = D.trim
    r_r = np.array([3.0, -2.0, -12.0])
    while True:
        rv = r_r + tr.d_bar + spread * rng.normal(size=(2, 3)) * 0.3
        rl = 0.5 * (rv[0] + tr.c_bar[0] + rv[1] + tr.c_bar[1]) + rng.normal(size=3) * 0.05
        if all(np.linalg.norm(rl - r) > D.L for r in rv):
            break
    vv = spread * rng.normal(size=(2, 3))
    vl = spread * rng.normal(size=3)
    v_r = spread * rng.normal(size=3) * 0.5
    return rv, vv, rl, vl, r_r, v_r


def test_kernel_equals_readable_reference():
    rng = np.random.default_rng(7)
    for _ in range(50):
        rv, vv, rl, vl, r_r, v_r = _random_state(rng)
        rho, sigma, delta, eps = error_variables(rv, vv, rl, vl, r_r, v_r, D.trim.d_bar, D.m, D.ml)
        a, ok, _, _ = solve_alpha_newton(rho, sigma, -rho, C, TOL, 100)
        assert ok
        for i in range(2):
            np.testing.assert_allclose(ctc_thrust_kernel(i, delta, eps, rho, a, C),
                                       ctc_thrust_reference(D, i, delta, eps, rho, a), rtol=1e-12, atol=1e-9)


def test_cable_force_deviation_is_cancelled():
    """With the undamped Hooke cable of the design model, (31) leaves m v̇_i = m K_z (z_i + R α):
    dε_i/dt = -K_δ(δ_i + α) - K_ε ε_i (Appendix B)."""
    p = pm.pack_pointmass(SC, damping=False, drag=False)
    rng = np.random.default_rng(3)
    for _ in range(30):
        rv, vv, rl, vl, r_r, v_r = _random_state(rng)
        u, a, ok, _, _ = ctc_step_kernel(rv, vv, rl, vl, r_r, v_r, np.zeros(3), C, TOL, 100)
        assert ok
        rho, sigma, delta, eps = error_variables(rv, vv, rl, vl, r_r, v_r, D.trim.d_bar, D.m, D.ml)
        xd = pm.rhs(0.0, pm.pack_state(rv, vv, rl, vl), u, p)
        for i, sl in enumerate(pm.vehicle_slices(i)[1] for i in range(2)):
            expected = D.k_delta * (delta[i] + a) + D.k_eps * eps[i]
            np.testing.assert_allclose(xd[sl], expected, atol=1e-8 * G0)


def _cancellation(i, rv, vv, rl, vl, r_r, v_r):
    """λ_i ν_i + μ_i Σ d̄_i of (31)-(37) for vehicle i: u_i - ū_i - m K_z (z_i + R α) at α = 0,
    from the kernel (31) and, independently, from the readable transcription."""
    rho, sigma, delta, eps = error_variables(rv, vv, rl, vl, r_r, v_r, D.trim.d_bar, D.m, D.ml)
    zero = np.zeros(3)
    kz = D.m * (D.k_delta * delta[i] + D.k_eps * eps[i])
    kern = ctc_thrust_kernel(i, delta, eps, rho, zero, C) - D.trim.u_bar[i] - kz
    ref = ctc_thrust_reference(D, i, delta, eps, rho, zero) - D.trim.u_bar[i] - kz
    np.testing.assert_allclose(kern, ref, rtol=1e-12, atol=1e-9)
    # it is f̄_li - f_li, the cable force's deviation from trim (design-model Hooke cable)
    c = rl - rv[i]
    f = D.K * (np.linalg.norm(c) - D.L) * c / np.linalg.norm(c)
    cb = D.trim.c_bar[i]
    fbar = D.K * (np.linalg.norm(cb) - D.L) * cb / np.linalg.norm(cb)
    np.testing.assert_allclose(kern, fbar - f, rtol=1e-9, atol=1e-7)
    return kern, rho


def test_cable_force_cancellation_needs_only_the_own_and_the_load_state():
    """ν_i = M ρ - (m + m_l) δ_i - m δ_j: the other vehicle's position enters M ρ as -m r_j and
    -m δ_j as +m r_j, and cancels, so λ_i ν_i + μ_i Σ d̄_i depends on r_i, r_l (and r_r) only.
    With the load's state sensed on board and the own state fresh (link.mode = 'peers') the
    cancellation sees no delay at all (issue 12); the peer enters u_i only through α (ρ, σ)."""
    rng = np.random.default_rng(12)
    for _ in range(30):
        rv, vv, rl, vl, r_r, v_r = _random_state(rng)
        for i in range(2):
            j = 1 - i
            base, rho = _cancellation(i, rv, vv, rl, vl, r_r, v_r)
            scale = np.linalg.norm(base) + D.K * D.L
            for _ in range(5):
                rv2, vv2 = rv.copy(), vv.copy()
                dr = rng.normal(size=3) * 2.0
                rv2[j] += dr  # the peer, anywhere near (metres) ...
                vv2[j] += rng.normal(size=3) * 2.0  # ... at any velocity
                moved, rho2 = _cancellation(i, rv2, vv2, rl, vl, r_r, v_r)
                assert np.max(np.abs(moved - base)) <= 1e-12 * scale
                np.testing.assert_allclose(rho2 - rho, -D.m / D.M * dr, atol=1e-12)  # while ρ (so α) saw it
            rl2 = rl + rng.normal(size=3) * 0.05  # the load, by contrast, does move it
            assert np.max(np.abs(_cancellation(i, rv, vv, rl2, vl, r_r, v_r)[0] - base)) > 1e-3 * D.K * 0.05


def test_slow_manifold_gives_cog_acceleration_Kx_x():
    """On δ_i = -α, ε_i = 0 the CoG accelerates as K_x x, i.e. dσ/dt = -K_x x (A17)."""
    p = pm.pack_pointmass(SC, damping=False, drag=False)
    rng = np.random.default_rng(11)
    for _ in range(20):
        rho, sigma = rng.normal(size=3) * 2, rng.normal(size=3) * 0.5
        r_r, v_r = np.array([1.0, 2.0, -10.0]), rng.normal(size=3) * 0.3
        a, ok, _, _ = solve_alpha_newton(rho, sigma, -rho, C, TOL, 100)
        assert ok
        rv = r_r + D.trim.d_bar + a  # δ_i = -α
        vv = np.stack([v_r, v_r])  # ε_i = 0
        r = r_r - rho
        v = v_r - sigma
        rl = (D.M * r - D.m * rv.sum(0)) / D.ml
        vl = (D.M * v - D.m * vv.sum(0)) / D.ml
        u, a2, ok2, _, _ = ctc_step_kernel(rv, vv, rl, vl, r_r, v_r, a + rho, C, TOL, 100)
        assert ok2
        xd = pm.rhs(0.0, pm.pack_state(rv, vv, rl, vl), u, p)
        acc_cog = (D.m * (xd[3:6] + xd[9:12]) + D.ml * xd[15:18]) / D.M
        # to the α tolerance (1e-6 m_l g over M)
        np.testing.assert_allclose(acc_cog, D.k_rho * rho + D.k_sigma * sigma, atol=1e-5)


def test_trim_is_an_equilibrium_of_plant_and_controller():
    tr = D.trim
    r_r = np.array([0.0, 0.0, -11.3895])
    rv = r_r + tr.d_bar
    rl = rv[0] + tr.c_bar[0]
    p = pm.pack_pointmass(SC, damping=True, drag=True, rho=1.2)
    x = pm.pack_state(rv, np.zeros((2, 3)), rl, np.zeros(3))
    np.testing.assert_allclose(pm.rhs(0.0, x, np.array(tr.u_bar), p), 0.0, atol=1e-9)  # writable: the loops' type
    u, a, ok, _, _ = ctc_step_kernel(rv, np.zeros((2, 3)), rl, np.zeros(3), r_r, np.zeros(3), np.zeros(3), C, TOL, 50)
    assert ok and np.linalg.norm(a) < 1e-9
    np.testing.assert_allclose(u, tr.u_bar, atol=1e-6)


def test_controller_object_views_and_solvers_agree():
    rng = np.random.default_rng(5)
    rv, vv, rl, vl, r_r, v_r = _random_state(rng)
    view = FormationView(0.0, rv, vv, rl, vl)
    ref = ReferenceSample(r_r, v_r, np.zeros(3))
    newton = CooperativeTransportController(SC, solver="newton").update(0.0, [view, view], ref)
    lm = CooperativeTransportController(SC, solver="lm").update(0.0, [view, view], ref)
    for a, b in zip(newton, lm):
        np.testing.assert_allclose(a.force, b.force, rtol=1e-6, atol=1e-4)


def test_bad_solver_name_refused():
    with pytest.raises(ValueError, match="solver"):
        CooperativeTransportController(SC, solver="bisection")


def test_predicted_warm_start_changes_iterations_not_the_answer():
    """The controller starts Newton from 2 w_k - w_(k-1) (w = ρ + α) once two solves exist. Along
    a smooth flight this mostly meets the tolerance at once (fewer iterations), and α stays the
    root of (38): within the tolerance of the solve from the unpredicted start."""
    from slungload.control.ctc import ctc_view_kernel, predicted_warm_start

    out = np.empty(3)
    predicted_warm_start(np.array([1.0, 2.0, 3.0]), np.array([0.5, 2.5, 3.0]), 1, out)
    assert np.array_equal(out, [1.0, 2.0, 3.0])  # one solve so far: the last w
    predicted_warm_start(np.array([1.0, 2.0, 3.0]), np.array([0.5, 2.5, 3.0]), 2, out)
    assert np.array_equal(out, [1.5, 1.5, 3.0])
    ctrl = CooperativeTransportController(SC)
    rng = np.random.default_rng(2)
    rv0, vv, rl0, vl, r_r0, v_r = _random_state(rng, spread=0.3)
    w, w_prev, its, its_plain = np.zeros(3), np.zeros(3), 0, 0
    for k in range(60):
        s = 0.02 * k  # the formation and the reference drift smoothly
        rv, rl, r_r = rv0 + [s, 0.3 * s * s, 0.0], rl0 + [s, 0.3 * s * s, 0.01 * s], r_r0 + [1.1 * s, 0.0, 0.0]
        view = FormationView(0.0, rv, vv, rl, vl)
        sp = ctrl.update(0.01 * k, [view, view], ReferenceSample(r_r, v_r, np.zeros(3)))
        u, a, w_new, x, ok, it, nr = ctc_view_kernel(rv, vv, rl, vl, r_r, v_r, w, w_prev, k, C, TOL, 50)
        u_plain, a_plain, ok_plain, it_plain, _ = ctc_step_kernel(rv, vv, rl, vl, r_r, v_r, w, C, TOL, 50)
        assert ok and ok_plain and nr <= TOL
        assert np.array_equal(sp[0].force, u[0]) and np.array_equal(ctrl.alpha[0], a)  # the object runs this kernel
        np.testing.assert_allclose(a, a_plain, atol=1e-8)  # both the polished root (|r| <= 1 mN)
        np.testing.assert_allclose(u, u_plain, atol=1e-5)
        assert np.array_equal(x[:3], error_variables(rv, vv, rl, vl, r_r, v_r, D.trim.d_bar, D.m, D.ml)[0])
        w_prev, w = w, w_new
        its, its_plain = its + it, its_plain + it_plain
    assert its < its_plain


def test_a_compressed_cable_root_is_reported_as_such_not_as_non_convergence():
    """The LM from α = 0 reaches (38)'s spurious root for ρ = [0, 0, 3] m (the test above): the
    controller refuses it, and the error says the solve converged to an unphysical root (a run
    once ended 'did not converge: |r| = 1e-10 N', which read as a solver fault)."""
    from slungload.control.ctc import AlphaSolveError

    tr = D.trim
    r_r = np.array([0.0, 0.0, -11.3895])
    rv = r_r + tr.d_bar
    rl = rv[0] + tr.c_bar[0]
    view = FormationView(0.0, rv, np.zeros((2, 3)), rl, np.zeros(3))
    ref = ReferenceSample(r_r + np.array([0.0, 0.0, 3.0]), np.zeros(3), np.zeros(3))
    with pytest.raises(AlphaSolveError) as exc:
        CooperativeTransportController(SC, solver="lm").update(0.0, [view, view], ref)
    assert exc.value.unphysical and exc.value.residual_norm <= TOL
    assert "compressed" in str(exc.value) and "did not converge" not in str(exc.value)
    np.testing.assert_allclose(exc.value.x[:3], [0.0, 0.0, 3.0], atol=1e-9)  # ρ, as solved
    far = AlphaSolveError(10 * TOL, 50, np.zeros(6), TOL)
    assert not far.unphysical and "did not converge" in str(far)
