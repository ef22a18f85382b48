"""BEMT rotor kernel: closed forms, residuals, compiled vs reference, and physical invariants."""
import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from slungload import load_scenario
from slungload.model import rotor as rm
from slungload.model.rotor import (
    pack_rotor,
    quadratic_forces,
    rotor_forces,
    rotor_forces_into,
    rotor_forces_reference,
)

ROTOR = load_scenario("tc1").rotor
PR = pack_rotor(ROTOR)
PR_NO_TIP = pack_rotor(dataclasses.replace(ROTOR, tip_loss=False))
UPPER = np.array([1, 1, 1, 1, 0, 0, 0, 0], dtype=float)
PARTNER = np.array([4, 5, 6, 7, 0, 1, 2, 3], dtype=np.int64)
RHO_REF = ROTOR.rho_ref
W_VEHICLE = 1176.8  # (70 + 100/2) kg x g0, per vehicle, Table 1 [N]
NAN8 = np.full(8, np.nan)
SIGMA_A = ROTOR.solidity * ROTOR.lift_slope
THETA75 = ROTOR.theta_root + 0.75 * ROTOR.theta_twist
K_LU, K_UL = ROTOR.coax_lower_from_upper, ROTOR.coax_upper_from_lower


def solve(omega, v_rel, rho=RHO_REF, pr=PR, upper=UPPER, partner=PARTNER, guess=None):
    """Kernel call returning (T, Q, vi, regime, n_fail)."""
    omega = np.asarray(omega, dtype=float)
    n = omega.size
    v_rel = np.broadcast_to(np.asarray(v_rel, dtype=float), (n, 3)).copy()
    guess = np.full(n, np.nan) if guess is None else np.asarray(guess, dtype=float)
    T, Q, vi = np.empty(n), np.empty(n), np.empty(n)
    regime = np.empty(n, dtype=np.int64)
    n_fail = rotor_forces_into(omega, v_rel, rho, pr, upper, partner, guess, T, Q, vi, regime)
    return T, Q, vi, regime, n_fail


ONE_UP = np.array([1.0])
ALONE = np.array([-1], dtype=np.int64)


def solve_one(omega, v_rel, pr=PR, rho=RHO_REF):
    T, Q, vi, regime, n_fail = solve([omega], [v_rel], rho=rho, pr=pr, upper=ONE_UP, partner=ALONE)
    assert n_fail == 0
    return T[0], Q[0], vi[0], regime[0]


# ----------------------------------------------------------------------------- closed forms
def closed_form_lambda(lam_c):
    """Uniform-inflow inflow ratio, linear twist, no tip loss (hifi-model.md)."""
    k = SIGMA_A / 16 - lam_c / 2
    return np.sqrt(k * k + SIGMA_A * THETA75 / 12) - k


@pytest.mark.parametrize("climb", [0.0, 2.0, 8.0])
def test_ct_matches_closed_form_without_tip_loss(climb):
    omega = 240.2
    U = omega * ROTOR.radius
    lam = closed_form_lambda(climb / U)
    ct_closed = SIGMA_A / 2 * (THETA75 / 3 - lam / 2)
    T, _, vi, regime = solve_one(omega, [0.0, 0.0, -climb], pr=PR_NO_TIP)  # climb: hub moves up (-z)
    ct = T / (RHO_REF * ROTOR.disc_area * U**2)
    assert regime == rm.NORMAL
    assert ct == pytest.approx(ct_closed, rel=1e-10)
    assert vi == pytest.approx((lam - climb / U) * U, rel=1e-10)


def _coax_hover_ct(tip_loss, sweeps=200):
    """Independent hover solution of one coaxial pair by fixed-point iteration (no root finder).

    Axial momentum C_T = 2 lambda_i (lambda_c + lambda_i), blade element with B, Prandtl B from
    C_T, lower rotor with lambda_c = k_lu lambda_i,upper, upper with k_ul lambda_i,lower.
    Non-dimensional, so independent of Omega when both rotors turn at the same speed.
    """
    nb = ROTOR.n_blades
    li = np.array([0.08, 0.08])  # induced inflow ratios (upper, lower)
    B = np.ones(2)
    ct = np.zeros(2)
    for _ in range(sweeps):
        lam_c = np.array([K_UL * li[1], K_LU * li[0]])
        for k in range(2):
            for _ in range(50):  # blade element + momentum at fixed lam_c, then B
                lam = lam_c[k] + li[k]
                ct[k] = SIGMA_A / 2 * (ROTOR.theta_root * B[k] ** 3 / 3 + ROTOR.theta_twist * B[k] ** 4 / 4
                                       - lam * B[k] ** 2 / 2)
                li[k] = -lam_c[k] / 2 + np.sqrt(lam_c[k] ** 2 / 4 + ct[k] / 2)
                B[k] = 1 - np.sqrt(2 * ct[k]) / nb if tip_loss else 1.0
            lam_c = np.array([K_UL * li[1], K_LU * li[0]])
    return ct, li


@pytest.mark.parametrize("tip_loss", [False, True])
def test_hover_speed_for_vehicle_weight_from_independent_solution(tip_loss):
    # Expected Omega from the independent fixed point: 4 (T_up + T_down) = W,
    # T = C_T rho A (Omega R)^2  =>  Omega = sqrt(W / (4 rho A R^2 (C_T,up + C_T,down))).
    ct, li = _coax_hover_ct(tip_loss)
    omega_hover = np.sqrt(W_VEHICLE / (4 * RHO_REF * ROTOR.disc_area * ROTOR.radius**2 * ct.sum()))
    pr = PR if tip_loss else PR_NO_TIP
    T, _, vi, regime, n_fail = solve(np.full(8, omega_hover), np.zeros(3), pr=pr)
    assert n_fail == 0
    assert T.sum() == pytest.approx(W_VEHICLE, rel=1e-9)
    np.testing.assert_allclose(vi[:4], li[0] * omega_hover * ROTOR.radius, rtol=1e-8)
    np.testing.assert_allclose(vi[4:], li[1] * omega_hover * ROTOR.radius, rtol=1e-8)
    if tip_loss:
        # hifi-model.md: the paper's kT_up + kT_down gives 240.2 rad/s; BEMT with tip loss and
        # 1.0 / 0.6 interference lands within 2 % (measured 242.0 rad/s).
        assert omega_hover == pytest.approx(240.18, rel=0.02)


def test_effective_kt_close_to_paper():
    # kT_eff = T / Omega^2 at rho_ref; hifi-model.md: within ~4 % of 2.90e-3 / 2.20e-3.
    omega = 240.2
    T, _, _, _, _ = solve(np.full(8, omega), np.zeros(3))
    assert T[0] / omega**2 == pytest.approx(ROTOR.kT_up, rel=0.05)
    assert T[4] / omega**2 == pytest.approx(ROTOR.kT_down, rel=0.05)
    assert T[0] > T[4]  # the upper rotor is the more efficient


# ----------------------------------------------------------------------------- residuals
def _blade_thrust_from_outside(T, vi, omega, vz, vxy, rho, tip_loss=True):
    """Blade-element thrust recomputed from the returned T (for B) and vi."""
    U = omega * ROTOR.radius
    ct = T / (rho * ROTOR.disc_area * U**2)
    B = 1 - np.sqrt(2 * abs(ct)) / ROTOR.n_blades if tip_loss else 1.0
    return rho * ROTOR.disc_area * SIGMA_A / 2 * (
        ROTOR.theta_root * (B**3 * U**2 / 3 + B * vxy**2 / 2)
        + ROTOR.theta_twist * (B**4 * U**2 / 4 + B**2 * vxy**2 / 4) - U * (vz + vi) * B**2 / 2)


@pytest.mark.parametrize("v_rel", [[0, 0, 0], [0, 0, -3], [3, 0, 1.5], [8, 3, 0], [15, 0, -2], [8, 5, 20]])
def test_inflow_equation_residual_at_solution(v_rel):
    omega, rho = 231.0, 1.2
    T, Q, vi, regime = solve_one(omega, v_rel, rho=rho)
    vz, vxy = -v_rel[2], np.hypot(v_rel[0], v_rel[1])
    assert regime in (rm.NORMAL, rm.WINDMILL_BRAKE)
    # Momentum (Glauert) and blade element give the same thrust at the root.
    T_momentum = 2 * rho * ROTOR.disc_area * vi * np.sqrt(vxy**2 + (vz + vi) ** 2)
    assert T_momentum == pytest.approx(T, rel=1e-10, abs=1e-9)
    assert _blade_thrust_from_outside(T, vi, omega, vz, vxy, rho) == pytest.approx(T, rel=1e-10)
    # Torque is the lumped power balance divided by Omega.
    U = omega * ROTOR.radius
    P = (ROTOR.induced_power_factor * vi + vz) * T + rho * ROTOR.disc_area * U**3 * ROTOR.solidity \
        * ROTOR.cd0 / 8 * (1 + 4.65 * (vxy / U) ** 2)
    assert Q * omega == pytest.approx(P, rel=1e-12)


@pytest.mark.parametrize("descent", [1.5, 8.0, 20.0, 30.0])
def test_vrs_residual_at_solution(descent):
    # Pure axial descent (w = 1): the solution lies on the empirical curve v = v_emp(v_h, V_z)
    # with v_h = sqrt(T / (2 rho A)) of the thrust the blade element gives at that v.
    T, _, vi, regime = solve_one(240.0, [0.0, 0.0, descent])
    assert regime == rm.VRS
    vh = np.sqrt(T / (2 * RHO_REF * ROTOR.disc_area))
    x = -descent / vh
    assert -2 < x < 0
    y = 1 + (rm.VRS_K1 + rm.VRS_K1_JOIN) * x + rm.VRS_K2 * x**2 + rm.VRS_K3 * x**3 + rm.VRS_K4 * x**4
    assert vi == pytest.approx(vh * y, rel=1e-10)


def test_coaxial_pair_is_consistent():
    # Each rotor of the pair must equal an isolated rotor whose axial inflow is raised by the
    # partner's induced velocity times its interference factor.
    omega = np.array([251.0, 0, 0, 0, 233.0, 0, 0, 0])
    v_rel = np.array([[2.0, -1.0, 0.7]] * 8)
    T, Q, vi, regime, n_fail = solve(omega, v_rel)
    assert n_fail == 0
    Tu, Qu, viu, _ = solve_one(251.0, [2.0, -1.0, 0.7 - K_UL * vi[4]])
    Tl, Ql, vil, _ = solve_one(233.0, [2.0, -1.0, 0.7 - K_LU * vi[0]])
    assert (Tu, viu) == pytest.approx((T[0], vi[0]), rel=1e-9)
    assert (Tl, vil) == pytest.approx((T[4], vi[4]), rel=1e-9)
    assert Qu == pytest.approx(Q[0], rel=1e-9) and Ql == pytest.approx(Q[4], rel=1e-9)
    # Rotors 2-4 and 6-8 are idle, so their partners run isolated.
    assert np.all(T[[1, 2, 3, 5, 6, 7]] == 0) and np.all(regime[[1, 2, 3]] == rm.IDLE)
    # Interference costs thrust: the isolated lower rotor lifts more than the coaxial one.
    T_iso, *_ = solve_one(233.0, [2.0, -1.0, 0.7])
    assert T_iso > T[4] * 1.15


# ----------------------------------------------------------------------------- compiled vs reference
_speed = st.floats(-60.0, 60.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    omega=st.lists(st.floats(0.0, 420.0), min_size=8, max_size=8),
    v_rel=st.lists(st.tuples(_speed, _speed, _speed), min_size=8, max_size=8),
    rho=st.floats(0.5, 1.4),
    guess=st.lists(st.one_of(st.just(np.nan), st.floats(-10.0, 40.0)), min_size=8, max_size=8),
)
def test_kernel_equals_reference(omega, v_rel, rho, guess):
    # Tolerance: the kernel stops each pair at |Phi(w) - w| <= 1e-9 m/s, the reference's
    # Gauss-Seidel at 1e-10 m/s; both Brent solves to 1e-11 m/s. So vi agrees to 1e-8 m/s and
    # T, Q to 1e-7 relative (plus 1e-7 absolute near zero).
    omega = np.array(omega)
    v_rel = np.array(v_rel)
    guess = np.array(guess)
    T, Q, vi, n_fail = rotor_forces(omega, v_rel, rho, PR, UPPER, PARTNER, guess)
    Tr, Qr, vir, n_fail_r = rotor_forces_reference(omega, v_rel, rho, PR, UPPER, PARTNER, guess)
    assert n_fail == 0 and n_fail_r == 0
    np.testing.assert_allclose(vi, vir, rtol=0, atol=1e-8)
    np.testing.assert_allclose(T, Tr, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(Q, Qr, rtol=1e-7, atol=1e-7)


def test_regression_coaxial_newton_slope_must_be_refreshed():
    # Regression: reusing the first Newton step's Phi'(w) for later steps of the coaxial pair
    # diverged when the pair changes regime during the solve (here the lower rotor descends
    # at 27 m/s, VRS / windmill brake, from a poor warm start). Phi' is refreshed every step.
    omega = np.array([247.98377985943145, 189.1546244444073])
    v_rel = np.array([[0.16279873987960036, -0.21414784231066467, 1.07799483902105],
                      [3.3078713765862373, 0.728458578350982, 26.864205850192477]])
    guess = np.array([14.311041388314052, -3.990059399947911])
    up, partner = np.array([1.0, 0.0]), np.array([1, 0], dtype=np.int64)
    T, Q, vi, n_fail = rotor_forces(omega, v_rel, 1.2, PR, up, partner, guess)
    Tr, Qr, vir, n_fail_r = rotor_forces_reference(omega, v_rel, 1.2, PR, up, partner, guess)
    assert n_fail == 0 and n_fail_r == 0
    np.testing.assert_allclose(vi, vir, atol=1e-8)


def test_warm_start_does_not_change_the_answer_and_is_deterministic():
    omega = np.full(8, 240.0) + np.arange(8)
    v_rel = np.tile([3.0, 1.0, 0.5], (8, 1))
    T0, Q0, vi0, _ = rotor_forces(omega, v_rel, RHO_REF, PR, UPPER, PARTNER, NAN8)
    for guess in (vi0, vi0 + 0.3, np.full(8, 10.0), np.full(8, -5.0)):
        T, Q, vi, n_fail = rotor_forces(omega, v_rel, RHO_REF, PR, UPPER, PARTNER, guess)
        assert n_fail == 0
        np.testing.assert_allclose(vi, vi0, atol=1e-8)
        np.testing.assert_allclose(T, T0, rtol=1e-9)
    again = rotor_forces(omega, v_rel, RHO_REF, PR, UPPER, PARTNER, NAN8)
    for a, b in zip(again[:3], (T0, Q0, vi0)):
        np.testing.assert_array_equal(a, b)


# ----------------------------------------------------------------------------- invariants
def test_density_scaling_is_exact():
    omega = np.array([240.0, 250.0, 230.0, 245.0, 238.0, 242.0, 236.0, 251.0])
    v_rel = np.tile([4.0, -2.0, 1.0], (8, 1))
    T1, Q1, vi1, n1 = rotor_forces(omega, v_rel, 1.0, PR, UPPER, PARTNER, NAN8)
    T2, Q2, vi2, n2 = rotor_forces(omega, v_rel, 1.2232, PR, UPPER, PARTNER, NAN8)
    assert n1 == n2 == 0
    np.testing.assert_array_equal(vi1, vi2)  # the inflow equation is free of rho
    np.testing.assert_allclose(T2 / T1, 1.2232, rtol=1e-14)
    np.testing.assert_allclose(Q2 / Q1, 1.2232, rtol=1e-14)


@pytest.mark.parametrize("v_rel", [[0, 0, 0], [0, 0, -3], [0, 0, 1.5], [10, 0, 0], [6, 6, 1]])
def test_thrust_increases_with_shaft_speed(v_rel):
    # From 40 rad/s up. Below, a climbing fixed-pitch rotor is past its zero-thrust advance
    # ratio and T ~ theta75 U^2/3 - U V_z/2 first dips negative: physical, not monotone.
    omegas = np.linspace(40.0, 420.0, 300)
    totals = [solve(np.full(8, w), v_rel)[0].sum() for w in omegas]
    assert np.all(np.diff(totals) > 0)
    uppers = [solve(np.full(8, w), v_rel)[0][0] for w in omegas[::10]]
    assert np.all(np.diff(uppers) > 0)


def test_zero_below_omega_min():
    omega = np.array([0.0, 5.0, ROTOR.omega_min * 0.999, ROTOR.omega_min, 0.0, 0.0, 0.0, 0.0])
    T, Q, vi, regime, n_fail = solve(omega, [30.0, 0.0, 5.0])
    assert n_fail == 0
    np.testing.assert_array_equal(T[[0, 1, 2, 4, 5, 6, 7]], 0.0)
    np.testing.assert_array_equal(Q[[0, 1, 2, 4, 5, 6, 7]], 0.0)
    np.testing.assert_array_equal(vi[[0, 1, 2, 4, 5, 6, 7]], 0.0)
    assert np.all(regime[[0, 1, 2]] == rm.IDLE)
    assert np.isfinite(T[3]) and np.isfinite(Q[3]) and regime[3] != rm.IDLE


@pytest.mark.parametrize("omega", [ROTOR.omega_min, 10.5, 60.0, 240.0, 420.0, 2000.0])
@pytest.mark.parametrize("v_rel", [[0, 0, 0], [100, 0, 0], [0, 80, 5], [0, 0, -60], [0, 0, 60],
                                   [3, 0, 30], [0.1, 0, 12], [40, 30, -40]])
def test_finite_everywhere(omega, v_rel):
    T, Q, vi, regime, n_fail = solve(np.full(8, omega), v_rel)
    assert n_fail == 0
    assert np.all(np.isfinite(T)) and np.all(np.isfinite(Q)) and np.all(np.isfinite(vi))
    assert np.all(regime >= rm.NORMAL)


def test_fast_climb_gives_negative_thrust_on_the_windmill_brake_branch():
    # Zero-thrust climb speed of this blade at 240 rad/s is ~ 0.17 Omega R ~ 21 m/s.
    T, Q, vi, regime = solve_one(240.0, [0.0, 0.0, -40.0])
    assert regime == rm.CLIMB_WINDMILL
    assert T < 0 and vi < 0
    assert 40.0 + 2 * vi > 0  # far wake still moves down: momentum theory valid
    T_momentum = 2 * RHO_REF * ROTOR.disc_area * vi * abs(40.0 + vi)
    assert T_momentum == pytest.approx(T, rel=1e-9)


def test_vortex_ring_state_flagged_and_continuous():
    # Pure axial descent: normal at hover, VRS for -2 < V_z/v_h < 0, windmill brake below.
    assert solve_one(240.0, [0, 0, 0])[3] == rm.NORMAL
    assert solve_one(240.0, [0, 0, 8.0])[3] == rm.VRS
    assert solve_one(240.0, [0, 0, 50.0])[3] == rm.WINDMILL_BRAKE
    # No jump anywhere between: the induced velocity moves by O(step) for a 5 mm/s step.
    descent = np.linspace(-3.0, 60.0, 6301)
    for vxy in (0.0, 1.0, 4.0):
        vi = np.array([solve_one(240.0, [vxy, 0.0, d])[2] for d in descent])
        assert np.max(np.abs(np.diff(vi))) < 0.05


def test_empirical_vrs_curve_joins_momentum_theory():
    f = rm._empirical_axial_inflow.py_func
    assert f(1.0, -1e-12) == pytest.approx(1.0, abs=1e-9)  # hover
    assert f(1.0, -2.0 + 1e-12) == pytest.approx(f(1.0, -2.0 - 1e-12), abs=1e-5)  # x = -2
    assert f(1.0, -2.0) == pytest.approx(1.0, abs=1e-12)
    assert f(1.0, -4.0) == pytest.approx(2.0 - np.sqrt(3.0))  # windmill brake: d/2 - sqrt(d^2/4 - 1)
    assert f(1.0, -1.4) > 1.9  # the VRS peak of the universal inflow curve


def test_partner_must_be_reciprocal_upper_lower():
    with pytest.raises(ValueError, match="partner"):
        rotor_forces(np.full(2, 200.0), np.zeros((2, 3)), 1.2, PR, np.array([1.0, 1.0]),
                     np.array([1, 0], dtype=np.int64), np.full(2, np.nan))


def test_non_finite_input_is_a_counted_failure():
    omega = np.full(8, 240.0)
    v_rel = np.zeros((8, 3))
    v_rel[2, 0] = np.nan
    T, Q, vi, regime, n_fail = solve(omega, v_rel)
    assert n_fail >= 1 and np.isnan(T[2]) and regime[2] == rm.FAILED


# ----------------------------------------------------------------------------- quadratic model
def test_quadratic_model_hover_figures():
    # hifi-model.md: 240.2 rad/s, 167.3 / 126.9 N, 13.9 kW at rho_ref.
    omega_hover = np.sqrt(W_VEHICLE / (4 * (ROTOR.kT_up + ROTOR.kT_down)))
    assert omega_hover == pytest.approx(240.2, abs=0.05)
    T, Q = quadratic_forces(np.full(8, omega_hover), UPPER, ROTOR, RHO_REF)
    assert T.sum() == pytest.approx(W_VEHICLE, rel=1e-12)
    assert T[0] == pytest.approx(167.3, abs=0.05) and T[4] == pytest.approx(126.9, abs=0.05)
    assert np.sum(Q * omega_hover) == pytest.approx(13.9e3, rel=0.01)
    T_sl, Q_sl = quadratic_forces(np.full(8, omega_hover), UPPER, ROTOR, 1.225)
    np.testing.assert_allclose(T_sl / T, 1.225 / RHO_REF, rtol=1e-14)
