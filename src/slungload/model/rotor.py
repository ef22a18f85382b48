"""Rotor aerodynamics: blade-element momentum theory (BEMT) and the paper's quadratic model.

Section 3.1 of the paper describes the rotors by "classical Blade Element Momentum Theory"
with the induced-velocity equation solved at every step by a bracketing (Dekker) root
finder, and keeps only T = kT Omega^2, Q = kQ Omega^2 for control. This module has both:

* :func:`rotor_forces` - the plant model, numba-compiled, n rotors per call;
* :func:`rotor_forces_reference` - the same equations in plain numpy/scipy, readable, held
  equal to the kernel by tests/test_model_rotor.py;
* :func:`quadratic_forces` - the control model T = gamma kT Omega^2, Q = gamma kQ Omega^2.

Model (docs/model.md, "Rotors and propulsion", has the derivation and the regime map).
Per rotor, with U = Omega R, V_z the axial air speed through the disc (positive when air
flows down through it, i.e. in climb), V_xy the edgewise speed and v the induced velocity:

* Blade element, linear twist theta(r) = theta0 + theta_t r, uniform inflow, azimuth
  averaged, lift integrated to the tip-loss radius B (dimensional, so finite as U -> 0):
    T/(rho A) = (sigma a/2) [theta0 (B^3 U^2/3 + B V_xy^2/2) + theta_t (B^4 U^2/4 + B^2 V_xy^2/4)
                             - U (V_z + v) B^2/2]
  B = 1 - sqrt(2 |C_T|)/N_b (Prandtl's approximation) with C_T taken from the momentum side,
  C_T = 2 v V_m / U^2, which equals the blade-element C_T at the solution, so no inner
  iteration is needed and B is self-consistent at the root.
* Momentum (Glauert), multiplied through so there is no division: T = 2 rho A v V_m with
  V_m = sqrt(V_xy^2 + (V_z + v)^2). The residual g(v) = 2 v V_m - T/(rho A) does not depend
  on rho, so v does not either and T, Q scale exactly with rho.
* Torque from the lumped power balance, P = Q Omega = kappa T v + T V_z + profile power:
    Q = (kappa v + V_z) T / Omega + rho A R (sigma Cd0 / 8)(U^2 + 4.65 V_xy^2).
* Coaxial interference (Leishman & Ananthan): the lower rotor sees
  coax_lower_from_upper x (upper's v) as extra axial inflow V_z, the upper sees
  coax_upper_from_lower x (lower's v). The kernel solves each pair as one scalar fixed
  point in the lower rotor's v (Newton steps, see :func:`rotor_forces_into`), every step a
  full bracketed solve of both rotors, to COAX_TOL; the reference uses plain Gauss-Seidel
  sweeps to a tighter tolerance. Both converge to the same consistent pair. With a warm
  start the kernel first tries a joint Newton solve of the pair (:func:`_solve_pair_newton`,
  steps to INFLOW_XTOL, accepted only inside a pure-momentum regime bracket), ~4x cheaper;
  it falls back to the bracketed path otherwise (VRS blend, windmill branches, first call).
* Below omega_min, T = Q = v = 0.

Root bracket and regimes. The outer bracket is [-(|V| + 200), |V| + 200] m/s
(hifi-model.md). Inside it the bracket is narrowed to an interval where the residual is
increasing, so that Brent's method returns the physical root and no other (the Glauert
equation has up to three roots in steep descent):

* V_z >= 0, g(0) <= 0 (hover, climb): [0, hi].                                   -> NORMAL
* V_z >= 0, g(0) > 0 (climb faster than the zero-thrust speed): negative thrust, modelled
  by the windmill-brake branch of momentum theory on [-V_z/2, 0].           -> CLIMB_WINDMILL
* V_z < 0 with 8 V_xy^2 >= V_z^2 (descent with edgewise speed): v V_m is increasing in v
  for every v, so g has one root on [lo, hi].                    -> NORMAL or WINDMILL_BRAKE
* V_z < 0 with 8 V_xy^2 < V_z^2 (steep, nearly axial descent): momentum theory is invalid in
  the vortex-ring state (-2 < V_z/v_h < 0) and its roots jump between branches, which made
  coaxial pairs fail to converge. Corrected: the residual is blended,
      F(v) = (1 - w) (v - T/(2 rho A V_m)) + w (v - v_emp(v_h, V_z)),  w = 1 - 8 V_xy^2 / V_z^2,
  where v_h = sqrt(T/(2 rho A)) and v_emp is the empirical axial induced-velocity curve
  (Leishman's quartic fit in VRS, joined to the windmill-brake branch at V_z/v_h = -2; see
  :func:`_empirical_axial_inflow`). w = 0 on the boundary, so the induced velocity is
  continuous there; F is solved on [0, hi]. Flagged VRS when -2 < V_z/v_h < 0,
  WINDMILL_BRAKE below.                                                 -> VRS / WINDMILL_BRAKE
A warm start narrows the bracket to [guess - delta, guess + delta], widened x8 until it holds
the root; every solve is a bracketed Brent solve to INFLOW_XTOL.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from slungload.scenario.spec import RotorParams

# --------------------------------------------------------------------------- packed layout
I_RADIUS = 0  # R [m]
I_AREA = 1  # A = pi R^2 [m^2]
I_SIGMA = 2  # solidity N_b c / (pi R) [-]
I_LIFT_SLOPE = 3  # a [1/rad]
I_THETA0 = 4  # root pitch [rad]
I_THETA_T = 5  # total linear twist [rad]
I_N_BLADES = 6  # N_b [-]
I_TIP_LOSS = 7  # 1.0 with Prandtl tip loss, 0.0 without
I_CD0 = 8  # profile drag coefficient [-]
I_KAPPA = 9  # induced power factor [-]
I_K_LOWER_FROM_UPPER = 10  # fraction of upper v_i seen by a lower rotor [-]
I_K_UPPER_FROM_LOWER = 11  # fraction of lower v_i seen by an upper rotor [-]
I_OMEGA_MIN = 12  # [rad/s]
N_PACKED = 13

# --------------------------------------------------------------------------- regimes
IDLE = 0  # Omega below omega_min: T = Q = 0
NORMAL = 1  # normal working state (hover, climb, descent with edgewise speed)
CLIMB_WINDMILL = 2  # fast climb, negative thrust (windmill-brake branch)
VRS = 3  # vortex-ring state: momentum invalid, empirical inflow curve used, flagged
WINDMILL_BRAKE = 4  # fast descent, far wake going up
FAILED = -1  # no bracket / no convergence / non-finite input

# --------------------------------------------------------------------------- numerics
INFLOW_XTOL = 1e-11  # absolute tolerance of each induced-velocity solve [m/s]
INFLOW_RTOL = 4.0 * np.finfo(float).eps  # relative tolerance (scipy's minimum) [-]
BRENT_MAXITER = 100
BRACKET_MARGIN = 200.0  # outer bracket half-width beyond |V| [m/s], hifi-model.md
WARM_START_WIDTH = 1e-3  # warm-start half-width: delta = WARM_START_WIDTH (1 + |guess|) [m/s]
COAX_TOL = 1e-9  # coaxial pair converged when |Phi(w) - w| <= this [m/s]; reference: 1/10 of it
COAX_MAX_SWEEPS = 50  # Newton iterations per coaxial pair in the kernel
PAIR_NEWTON_MAXIT = 8  # joint Newton iterations per coaxial pair before the bracketed fallback
REFERENCE_MAX_SWEEPS = 1000  # Gauss-Seidel sweeps in the reference (it contracts slowly near folds)
TIP_LOSS_B_MIN = 0.5  # floor on B, reached only at C_T >= 0.5 (far outside any trim) [-]
TIP_LOSS_BLEND = 0.05  # sqrt(2 C_T) below which B uses its tangent line (C_T < 0.00125) [-]
VRS_K1, VRS_K2, VRS_K3, VRS_K4 = -1.125, -1.372, -1.718, -0.655  # Leishman's VRS fit [-]
VRS_K1_JOIN = 0.013  # shifts k1 so the fit gives v/vh = 1 at V_z/v_h = -2 (1.026 unshifted) [-]
PROFILE_MU_FACTOR = 4.65  # profile power growth with advance ratio, (1 + 4.65 mu^2)
_EPS = np.finfo(float).eps


def pack_rotor(rotor: RotorParams) -> np.ndarray:
    """Float64 parameter vector of one rotor type for the numba kernels (layout I_* above)."""
    pr = np.zeros(N_PACKED)
    pr[I_RADIUS] = rotor.radius
    pr[I_AREA] = rotor.disc_area
    pr[I_SIGMA] = rotor.solidity
    pr[I_LIFT_SLOPE] = rotor.lift_slope
    pr[I_THETA0] = rotor.theta_root
    pr[I_THETA_T] = rotor.theta_twist
    pr[I_N_BLADES] = rotor.n_blades
    pr[I_TIP_LOSS] = 1.0 if rotor.tip_loss else 0.0
    pr[I_CD0] = rotor.cd0
    pr[I_KAPPA] = rotor.induced_power_factor
    pr[I_K_LOWER_FROM_UPPER] = rotor.coax_lower_from_upper
    pr[I_K_UPPER_FROM_LOWER] = rotor.coax_upper_from_lower
    pr[I_OMEGA_MIN] = rotor.omega_min
    return pr  # writable, as the slice of hifi's params the plant passes: one numba type for the rotor kernels


# =========================================================================== numba kernel
@njit(cache=True, inline="always")
def _tip_loss_factor(ct, n_blades):
    """Prandtl tip-loss radius B = 1 - sqrt(2 |C_T|)/N_b, with a C1 tangent-line blend below
    sqrt(2 |C_T|) = TIP_LOSS_BLEND.

    The bare square root has infinite slope at C_T = 0, which makes the inflow equation
    multi-valued near zero thrust (a lower rotor deep in the upper wake, fast climb); the
    tangent line (s0 + 2|C_T|/s0)/2 keeps dB/dC_T finite there. Hover (C_T ~ 0.014) is untouched.
    """
    y = 2.0 * abs(ct)
    s0 = TIP_LOSS_BLEND
    s = math.sqrt(y) if y >= s0 * s0 else 0.5 * (s0 + y / s0)
    return max(1.0 - s / n_blades, TIP_LOSS_B_MIN)


@njit(cache=True, inline="always")
def _blade_thrust(v, U, vz, vxy2, pr):
    """Blade-element thrust per unit rho A, T/(rho A) [m^2/s^2], at induced velocity v."""
    vm = math.sqrt(vxy2 + (vz + v) * (vz + v))
    B = 1.0
    if pr[I_TIP_LOSS] > 0.5:
        ct = 2.0 * v * vm / (U * U)  # momentum C_T; equals the blade C_T at the root
        B = _tip_loss_factor(ct, pr[I_N_BLADES])
    B2 = B * B
    th0 = pr[I_THETA0]
    tht = pr[I_THETA_T]
    bracket = (th0 * (B2 * B * U * U / 3.0 + B * vxy2 / 2.0)
               + tht * (B2 * B2 * U * U / 4.0 + B2 * vxy2 / 4.0)
               - U * (vz + v) * B2 / 2.0)
    return 0.5 * pr[I_SIGMA] * pr[I_LIFT_SLOPE] * bracket


@njit(cache=True, inline="always")
def _empirical_axial_inflow(vh, vz):
    """Induced velocity [m/s] in axial descent from the empirical universal inflow curve.

    vh = sqrt(T/(2 rho A)) [m/s] is the hover induced velocity at the current thrust, vz < 0.
    For -2 <= x = vz/vh <= 0 (vortex-ring state): Leishman's quartic fit (Principles of
    Helicopter Aerodynamics, 2nd ed., Sec. 2.14) v/vh = kappa + k1 x + k2 x^2 + k3 x^3 + k4 x^4
    with kappa = 1 (the induced power factor is applied to the torque, not here) and k1 raised
    by VRS_K1_JOIN so the curve meets the windmill-brake branch exactly at x = -2. Below
    x = -2: windmill-brake momentum theory, v = d/2 - sqrt(d^2/4 - vh^2), d = -vz.
    """
    d = -vz
    if d >= 2.0 * vh:
        return 0.5 * d - math.sqrt(max(0.25 * d * d - vh * vh, 0.0))
    x = vz / vh
    y = 1.0 + x * (VRS_K1 + VRS_K1_JOIN + x * (VRS_K2 + x * (VRS_K3 + x * VRS_K4)))
    return vh * y


@njit(cache=True, inline="always")
def _residual(v, U, vz, vxy2, w, pr):
    """Inflow residual, increasing through the physical root.

    w = 0: Glauert momentum, per unit rho A, g(v) = 2 v V_m - T(v)/(rho A) [m^2/s^2].
    w > 0 (steep descent): F(v) = (1 - w)(v - T/(2 rho A V_m)) + w (v - v_emp) [m/s].
    """
    vm = math.sqrt(vxy2 + (vz + v) * (vz + v))
    t = _blade_thrust(v, U, vz, vxy2, pr)
    if w <= 0.0:
        return 2.0 * v * vm - t
    f = w * (v - _empirical_axial_inflow(math.sqrt(0.5 * abs(t)), vz))
    if w < 1.0:
        f += (1.0 - w) * (v - 0.5 * t / vm)  # vm > 0 here: w < 1 means V_xy > 0
    return f


@njit(cache=True)
def _brent(a, b, fa, fb, U, vz, vxy2, w, pr):
    """Root of _residual in [a, b] (fa fb <= 0) by Brent's method (Brent 1973, ch. 4).

    Inverse quadratic / secant steps inside a bracket that always holds the root, with a
    bisection whenever the interpolated step is not safely inside. Returns (x, converged).
    """
    c = a
    fc = fa
    d = b - a
    e = d
    for _ in range(BRENT_MAXITER):
        if (fb > 0.0) == (fc > 0.0):
            # b and c on the same side: restore the bracket with the previous point a.
            c = a
            fc = fa
            d = b - a
            e = d
        if abs(fc) < abs(fb):
            a = b
            b = c
            c = a
            fa = fb
            fb = fc
            fc = fa
        tol = 2.0 * _EPS * abs(b) + 0.5 * (INFLOW_XTOL + INFLOW_RTOL * abs(b))
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b, True
        if abs(e) < tol or abs(fa) <= abs(fb):
            d = m
            e = m
        else:
            s = fb / fa
            if a == c:
                p = 2.0 * m * s  # secant
                q = 1.0 - s
            else:
                q = fa / fc  # inverse quadratic interpolation
                r = fb / fc
                p = s * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0.0:
                q = -q
            else:
                p = -p
            if 2.0 * p < 3.0 * m * q - abs(tol * q) and p < abs(0.5 * e * q):
                e = d
                d = p / q
            else:
                d = m
                e = m
        a = b
        fa = fb
        if abs(d) > tol:
            b += d
        elif m > 0.0:
            b += tol
        else:
            b -= tol
        fb = _residual(b, U, vz, vxy2, w, pr)
    return b, False


@njit(cache=True)
def _regime_bracket(U, vz, vxy2, pr):
    """Residual blend w and bracket [a, b], F(a) <= 0 <= F(b), holding the physical root.

    Returns (a, b, fa, fb, w, regime, ok); the case analysis is in the module docstring.
    """
    vabs = math.sqrt(vxy2 + vz * vz)
    lo = -(vabs + BRACKET_MARGIN)
    hi = vabs + BRACKET_MARGIN
    w = 0.0
    if vz >= 0.0:
        g0 = _residual(0.0, U, vz, vxy2, w, pr)
        if g0 <= 0.0:
            # g(hi) > 0 always here (2 hi^2 dwarfs the thrust); evaluated only if Brent needs it.
            a, fa, b, fb, regime = 0.0, g0, hi, math.inf, NORMAL
        else:
            # Thrust < 0 at v = 0: windmill-brake branch, g increasing on [-V_z/2, 0].
            a = max(-0.5 * vz, lo)
            fa = _residual(a, U, vz, vxy2, w, pr)
            if fa > 0.0:
                a, fa = lo, _residual(lo, U, vz, vxy2, w, pr)
            b, fb, regime = 0.0, g0, CLIMB_WINDMILL
    elif 8.0 * vxy2 >= vz * vz:
        # Edgewise speed removes the fold: v V_m is increasing in v for every v.
        a, fa = lo, _residual(lo, U, vz, vxy2, w, pr)
        b, fb = hi, _residual(hi, U, vz, vxy2, w, pr)
        regime = NORMAL
    else:
        # Steep descent: blend toward the empirical axial curve (VRS correction).
        w = 1.0 - 8.0 * vxy2 / (vz * vz)
        f0 = _residual(0.0, U, vz, vxy2, w, pr)
        if f0 <= 0.0:
            a, fa, b, fb = 0.0, f0, hi, _residual(hi, U, vz, vxy2, w, pr)
        else:
            a, fa, b, fb = lo, _residual(lo, U, vz, vxy2, w, pr), 0.0, f0  # negative pitch
        regime = VRS
    ok = fa <= 0.0 <= fb
    return a, b, fa, fb, w, regime, ok


@njit(cache=True, inline="always")
def _known(f, x, U, vz, vxy2, w, pr):
    """f, or the residual at x when f is the not-yet-evaluated marker +inf."""
    return _residual(x, U, vz, vxy2, w, pr) if f == math.inf else f


@njit(cache=True)
def _hover_guess(U, vz, pr):
    """Closed-form uniform-inflow induced velocity (no tip loss, axial flow) [m/s]."""
    sa = pr[I_SIGMA] * pr[I_LIFT_SLOPE]
    theta75 = pr[I_THETA0] + 0.75 * pr[I_THETA_T]
    lam_c = vz / U
    k = sa / 16.0 - 0.5 * lam_c
    lam = math.sqrt(k * k + sa * theta75 / 12.0) - k
    return (lam - lam_c) * U


@njit(cache=True)
def _classify(v, U, vz, vxy2, regime, pr):
    """Final regime code of a solved rotor."""
    if regime == NORMAL and vz < 0.0 and v < -0.5 * vz:
        return WINDMILL_BRAKE  # far-wake velocity V_z + 2 v < 0: momentum valid again
    if regime == VRS:
        vh = math.sqrt(0.5 * abs(_blade_thrust(v, U, vz, vxy2, pr)))
        if -vz >= 2.0 * vh:
            return WINDMILL_BRAKE
    return regime


@njit(cache=True)
def _solve_inflow(U, vz, vxy2, guess, pr):
    """Induced velocity [m/s] of one rotor by a bracketed Brent solve. Returns (v, regime, ok)."""
    a, b, fa, fb, w, regime, ok = _regime_bracket(U, vz, vxy2, pr)
    if not ok:
        return math.nan, FAILED, False
    if fa == 0.0:
        return a, regime, True
    if fb == 0.0:
        return b, regime, True
    if not math.isfinite(guess):
        guess = _hover_guess(U, vz, pr)
    if a < guess < b:
        # Warm start: a small bracket around the guess, widened x8 until it holds the root.
        # g(a) <= 0 <= g(b), so this ends with a valid bracket inside the regime bracket.
        delta = WARM_START_WIDTH * (1.0 + abs(guess))
        lo = max(a, guess - delta)
        hi = min(b, guess + delta)
        flo = _residual(lo, U, vz, vxy2, w, pr)
        fhi = _known(fb, b, U, vz, vxy2, w, pr) if hi == b else _residual(hi, U, vz, vxy2, w, pr)
        while flo > 0.0 and lo > a:
            hi, fhi = lo, flo
            delta *= 8.0
            lo = max(a, guess - delta)
            flo = fa if lo == a else _residual(lo, U, vz, vxy2, w, pr)
        while fhi < 0.0 and hi < b:
            lo, flo = hi, fhi
            delta *= 8.0
            hi = min(b, guess + delta)
            fhi = _known(fb, b, U, vz, vxy2, w, pr) if hi == b else _residual(hi, U, vz, vxy2, w, pr)
        a, fa, b, fb = lo, flo, hi, fhi
        if not fa <= 0.0 <= fb:
            return math.nan, FAILED, False  # the regime bracket did not hold a sign change
        if fa == 0.0:
            return a, regime, True
        if fb == 0.0:
            return b, regime, True
    fb = _known(fb, b, U, vz, vxy2, w, pr)
    if not fb >= 0.0:
        return math.nan, FAILED, False
    v, conv = _brent(a, b, fa, fb, U, vz, vxy2, w, pr)
    if not conv:
        return v, FAILED, False
    return v, _classify(v, U, vz, vxy2, regime, pr), True


@njit(cache=True)
def _inflow_sensitivity(v, U, vz, vxy2, pr):
    """dv/dV_z at a solved root (implicit function theorem, central differences).

    The blend weight w is frozen at its value for vz; its own V_z dependence only matters for
    the speed of the coaxial Newton iteration, not for its fixed point.
    """
    w = 0.0
    if vz < 0.0 and 8.0 * vxy2 < vz * vz:
        w = 1.0 - 8.0 * vxy2 / (vz * vz)
    h = 1e-6 * (1.0 + abs(v))
    dg_dv = (_residual(v + h, U, vz, vxy2, w, pr) - _residual(v - h, U, vz, vxy2, w, pr)) / (2.0 * h)
    hz = 1e-6 * (1.0 + abs(vz))
    dg_dvz = (_residual(v, U, vz + hz, vxy2, w, pr) - _residual(v, U, vz - hz, vxy2, w, pr)) / (2.0 * hz)
    return -dg_dvz / dg_dv


@njit(cache=True, inline="always")
def _momentum_residual_derivatives(v, U, vz, vxy2, pr):
    """Glauert residual g(v) = 2 v V_m - T/(rho A) (w = 0) and its partials dg/dv, dg/dV_z.

    Analytic, through the tip-loss radius B(C_T(v, V_z)) (tests hold them to central
    differences of :func:`_residual`). Used by the coaxial-pair Newton solve.
    """
    s_ = vz + v
    vm = math.sqrt(vxy2 + s_ * s_)
    dvm = s_ / vm  # dV_m/dv = dV_m/dV_z
    B = 1.0
    dB_dct = 0.0
    if pr[I_TIP_LOSS] > 0.5:
        ct = 2.0 * v * vm / (U * U)
        y = 2.0 * abs(ct)
        s0 = TIP_LOSS_BLEND
        if y >= s0 * s0:
            sq = math.sqrt(y)
            ds_dy = 0.5 / sq
        else:
            sq = 0.5 * (s0 + y / s0)
            ds_dy = 0.5 / s0
        nb = pr[I_N_BLADES]
        B = 1.0 - sq / nb
        if B > TIP_LOSS_B_MIN:
            dB_dct = -ds_dy * (2.0 if ct >= 0.0 else -2.0) / nb
        else:
            B = TIP_LOSS_B_MIN
    B2 = B * B
    th0 = pr[I_THETA0]
    tht = pr[I_THETA_T]
    k = 0.5 * pr[I_SIGMA] * pr[I_LIFT_SLOPE]
    t = k * (th0 * (B2 * B * U * U / 3.0 + B * vxy2 / 2.0) + tht * (B2 * B2 * U * U / 4.0 + B2 * vxy2 / 4.0)
             - U * s_ * B2 / 2.0)
    dt_dB = k * (th0 * (B2 * U * U + vxy2 / 2.0) + tht * (B2 * B * U * U + B * vxy2 / 2.0) - U * s_ * B)
    dt_ds = -0.5 * k * U * B2  # explicit dependence of the blade thrust on V_z + v
    dct_dv = 2.0 * (vm + v * dvm) / (U * U)
    dct_dvz = 2.0 * v * dvm / (U * U)
    g = 2.0 * v * vm - t
    g_v = 2.0 * vm + 2.0 * v * dvm - dt_ds - dt_dB * dB_dct * dct_dv
    g_z = 2.0 * v * dvm - dt_ds - dt_dB * dB_dct * dct_dvz
    return g, g_v, g_z


@njit(cache=True, inline="always")
def _in_momentum_regime(v, U, vz, vxy2, pr):
    """True when v is the root Brent would return in a pure-momentum (w = 0) regime bracket.

    The two regimes of :func:`_regime_bracket` whose residual is the Glauert one and holds a
    single root: hover/climb with g(0) <= 0 (bracket [0, hi]) and descent with edgewise
    speed (8 V_xy^2 >= V_z^2, bracket [lo, hi]). Anything else goes to the bracketed path.
    """
    hi = math.sqrt(vxy2 + vz * vz) + BRACKET_MARGIN
    if vz >= 0.0:
        return 0.0 <= v <= hi and _residual(0.0, U, vz, vxy2, 0.0, pr) <= 0.0
    if 8.0 * vxy2 >= vz * vz:
        return -hi <= v <= hi
    return False


@njit(cache=True)
def _solve_pair_newton(U_u, vz_u0, vxy2_u, U_l, vz_l0, vxy2_l, gu, gl, k_ul, k_lu, pr):
    """Coaxial pair by Newton on both inflow equations at once, from the warm start (gu, gl).

    Unknowns (v_u, v_l); equations g_u(v_u; V_zu + k_ul v_l) = 0, g_l(v_l; V_zl + k_lu v_u) = 0
    with the analytic 2x2 Jacobian. From the previous RK stage's solution it converges in 2-3
    iterations, against ~4 bracketed solves per pair for the Brent/fixed-point path. It stops
    when both steps are <= INFLOW_XTOL, or when the last two steps show quadratic convergence
    that puts the remaining error below INFLOW_XTOL / 10. The roots are accepted only if both
    lie in a pure-momentum regime bracket (:func:`_in_momentum_regime`), i.e. they are the
    roots the bracketed path returns; else ok = False and the caller falls back to it.

    Returns (v_u, v_l, V_z seen by the upper, V_z seen by the lower, ok).
    """
    vu = gu
    vl = gl
    prev = math.inf  # the previous Newton step [m/s]
    for _ in range(PAIR_NEWTON_MAXIT):
        vz_u = vz_u0 + k_ul * vl
        vz_l = vz_l0 + k_lu * vu
        f1, a11, z1 = _momentum_residual_derivatives(vu, U_u, vz_u, vxy2_u, pr)
        f2, a22, z2 = _momentum_residual_derivatives(vl, U_l, vz_l, vxy2_l, pr)
        a12 = z1 * k_ul
        a21 = z2 * k_lu
        det = a11 * a22 - a12 * a21
        if not (a11 > 0.0 and a22 > 0.0 and det > 0.0):
            break  # not on an increasing branch: let the bracketed path decide
        du = (a12 * f2 - a22 * f1) / det
        dl = (a21 * f1 - a11 * f2) / det
        vu += du
        vl += dl
        step = max(abs(du), abs(dl))
        # converged: the step is below tolerance, or quadratic convergence (next error ~ C step^2
        # with C ~ step / prev^2 measured from the last two steps) puts the error far below it
        if step <= INFLOW_XTOL or (prev < math.inf and step < 1e-2 * prev
                                   and step * step * step <= 0.1 * INFLOW_XTOL * prev * prev):
            vz_u = vz_u0 + k_ul * vl
            vz_l = vz_l0 + k_lu * vu
            ok = (math.isfinite(vu) and math.isfinite(vl) and _in_momentum_regime(vu, U_u, vz_u, vxy2_u, pr)
                  and _in_momentum_regime(vl, U_l, vz_l, vxy2_l, pr))
            return vu, vl, vz_u, vz_l, ok
        prev = step
    return math.nan, math.nan, vz_u0, vz_l0, False


@njit(cache=True)
def _rotor_loads(v, omega, vz, vxy2, rho, pr):
    """Thrust [N] and torque [N m] of one rotor at its solved induced velocity v."""
    R = pr[I_RADIUS]
    U = omega * R
    area = pr[I_AREA]
    t = _blade_thrust(v, U, vz, vxy2, pr)
    T = rho * area * t
    # P = kappa T v + T V_z + profile power; Q = P / Omega.
    profile = rho * area * R * pr[I_SIGMA] * pr[I_CD0] / 8.0 * (U * U + PROFILE_MU_FACTOR * vxy2)
    Q = (pr[I_KAPPA] * v + vz) * T / omega + profile
    return T, Q


@njit(cache=True)
def _store(i, v, regime, omega, vz, vxy2, rho, pr, T_out, Q_out, vi_out, regime_out):
    """Write rotor i's solution (or NaNs for a failed solve); returns 1 on failure, else 0."""
    if regime == FAILED:
        T_out[i] = math.nan
        Q_out[i] = math.nan
        vi_out[i] = math.nan
        regime_out[i] = FAILED
        return 1
    T, Q = _rotor_loads(v, omega, vz, vxy2, rho, pr)
    T_out[i] = T
    Q_out[i] = Q
    vi_out[i] = v
    regime_out[i] = regime
    return 0


@njit(cache=True)
def rotor_forces_into(omega, v_rel_b, rho, pr, upper, partner, vi_guess, T_out, Q_out, vi_out, regime_out):
    """In-place :func:`rotor_forces`; also writes each rotor's regime code. Returns n_fail.

    Parameters as :func:`rotor_forces`; T_out, Q_out, vi_out (float64) and regime_out (int64)
    of shape (n,). vi_out may be the same array as vi_guess.

    Coaxial pairs are solved jointly: with w the lower rotor's induced velocity seen by the
    upper one, the pair is the scalar fixed point w = Phi(w) (solve the upper rotor with
    V_z + k_ul w, then the lower one with V_z + k_lu v_upper). Newton steps on Phi(w) - w
    with Phi' = k_ul k_lu (dv_u/dV_z)(dv_l/dV_z) from the implicit function theorem stop when
    |Phi(w) - w| <= COAX_TOL; plain Gauss-Seidel would contract only by ~0.27 per sweep.
    """
    n = omega.shape[0]
    omega_min = pr[I_OMEGA_MIN]
    R = pr[I_RADIUS]
    k_ul = pr[I_K_UPPER_FROM_LOWER]
    k_lu = pr[I_K_LOWER_FROM_UPPER]
    n_fail = 0
    # Pass 1: classify every rotor (bad input, idle, active) before any pair is solved.
    for i in range(n):
        j = partner[i]
        if j >= 0:
            if j >= n or partner[j] != i or (upper[i] > 0.5) == (upper[j] > 0.5):
                raise ValueError("partner: each coaxial pair must be one upper and one lower rotor "
                                 "naming each other")
        ok = math.isfinite(omega[i]) and math.isfinite(rho) and rho > 0.0
        for k in range(3):
            ok = ok and math.isfinite(v_rel_b[i, k])
        if not ok:
            regime_out[i] = FAILED
        elif omega[i] < omega_min:
            regime_out[i] = IDLE
        else:
            regime_out[i] = NORMAL
    # Pass 2: solve.
    for i in range(n):
        j = partner[i]
        active_i = regime_out[i] != IDLE and regime_out[i] != FAILED
        if regime_out[i] == FAILED:
            T_out[i] = math.nan
            Q_out[i] = math.nan
            vi_out[i] = math.nan
            n_fail += 1
            continue
        if regime_out[i] == IDLE:
            T_out[i] = 0.0
            Q_out[i] = 0.0
            vi_out[i] = 0.0
            continue
        vz_i = -v_rel_b[i, 2]  # air flowing down through the disc (climb) is positive
        vxy2_i = v_rel_b[i, 0] * v_rel_b[i, 0] + v_rel_b[i, 1] * v_rel_b[i, 1]
        U_i = omega[i] * R
        partner_active = j >= 0 and regime_out[j] != IDLE and regime_out[j] != FAILED
        if not partner_active:
            # Isolated rotor, or the partner is stopped: no interference.
            v, regime, ok = _solve_inflow(U_i, vz_i, vxy2_i, vi_guess[i], pr)
            n_fail += _store(i, v, regime, omega[i], vz_i, vxy2_i, rho, pr, T_out, Q_out, vi_out, regime_out)
            continue
        if not upper[i] > 0.5 or not active_i:
            continue  # the lower rotor of an active pair is solved with its upper rotor
        vz_j = -v_rel_b[j, 2]
        vxy2_j = v_rel_b[j, 0] * v_rel_b[j, 0] + v_rel_b[j, 1] * v_rel_b[j, 1]
        U_j = omega[j] * R
        gu = vi_guess[i]
        gl = vi_guess[j]
        if math.isfinite(gu) and math.isfinite(gl):  # warm start: joint Newton, bracketed fallback
            vu, vl, vz_u, vz_l, ok = _solve_pair_newton(U_i, vz_i, vxy2_i, U_j, vz_j, vxy2_j, gu, gl, k_ul, k_lu, pr)
            if ok:
                reg_u = _classify(vu, U_i, vz_u, vxy2_i, NORMAL, pr)
                reg_l = _classify(vl, U_j, vz_l, vxy2_j, NORMAL, pr)
                n_fail += _store(i, vu, reg_u, omega[i], vz_u, vxy2_i, rho, pr, T_out, Q_out, vi_out, regime_out)
                n_fail += _store(j, vl, reg_l, omega[j], vz_l, vxy2_j, rho, pr, T_out, Q_out, vi_out, regime_out)
                continue
        w = gl if math.isfinite(gl) else _hover_guess(U_j, vz_j, pr)
        vu = math.nan
        vl = math.nan
        reg_u = FAILED
        reg_l = FAILED
        vz_u = vz_i
        vz_l = vz_j
        for _ in range(COAX_MAX_SWEEPS):
            vz_u = vz_i + k_ul * w
            vu, reg_u, ok_u = _solve_inflow(U_i, vz_u, vxy2_i, gu, pr)
            if not ok_u:
                break
            vz_l = vz_j + k_lu * vu
            vl, reg_l, ok_l = _solve_inflow(U_j, vz_l, vxy2_j, gl, pr)
            if not ok_l:
                break
            gu = vu
            gl = vl
            h = vl - w
            if abs(h) <= COAX_TOL:
                break
            dphi = k_ul * k_lu * _inflow_sensitivity(vu, U_i, vz_u, vxy2_i, pr) \
                * _inflow_sensitivity(vl, U_j, vz_l, vxy2_j, pr)
            if not (abs(dphi) < 0.9):
                dphi = 0.0  # near a fold: fall back to a Gauss-Seidel step
            w = w + h / (1.0 - dphi)
        else:
            reg_u = FAILED  # no convergence of the pair
        if reg_u == FAILED or reg_l == FAILED:
            reg_u = FAILED
            reg_l = FAILED
        n_fail += _store(i, vu, reg_u, omega[i], vz_u, vxy2_i, rho, pr, T_out, Q_out, vi_out, regime_out)
        n_fail += _store(j, vl, reg_l, omega[j], vz_l, vxy2_j, rho, pr, T_out, Q_out, vi_out, regime_out)
    return n_fail


@njit(cache=True)
def rotor_forces(omega, v_rel_b, rho, pr, upper, partner, vi_guess):
    """BEMT thrust and torque of n rotors with coaxial interference.

    Parameters
    ----------
    omega : ndarray, shape (n,)  [rad/s]  shaft speeds, >= 0
    v_rel_b : ndarray, shape (n, 3)  [m/s]  velocity of each hub relative to the air, body FRD
        (hub velocity minus wind); the shaft is along -z_b
    rho : float  [kg/m^3]  air density
    pr : ndarray, shape (N_PACKED,)  from :func:`pack_rotor`
    upper : ndarray, shape (n,)  1.0 for an upper rotor, 0.0 for a lower one
    partner : ndarray, shape (n,), int64  index of the coaxial partner, -1 for none
    vi_guess : ndarray, shape (n,)  [m/s]  warm start (previous solution); NaN for none

    Returns
    -------
    T : ndarray, shape (n,)  [N]  thrust along -z_b (positive up)
    Q : ndarray, shape (n,)  [N m]  aerodynamic torque opposing the rotation (the caller applies
        the spin sign); negative only when the air drives the rotor (windmill states)
    vi : ndarray, shape (n,)  [m/s]  induced velocity (positive down through the disc)
    n_fail : int  number of rotors whose solve failed (their T, Q, vi are NaN)
    """
    n = omega.shape[0]
    T = np.empty(n)
    Q = np.empty(n)
    vi = np.empty(n)
    regime = np.empty(n, dtype=np.int64)
    n_fail = rotor_forces_into(omega, v_rel_b, rho, pr, upper, partner, vi_guess, T, Q, vi, regime)
    return T, Q, vi, n_fail


# =========================================================================== reference
def rotor_forces_reference(omega, v_rel_b, rho, pr, upper, partner, vi_guess):
    """Readable numpy/scipy version of :func:`rotor_forces` (same signature and returns).

    Same equations and regime rules; scipy.optimize.brentq on the regime bracket (no warm
    start), coaxial pairs by Gauss-Seidel sweeps (upper rotors, then lower rotors) from
    vi_guess until no v changes by more than COAX_TOL / 10. Slow; for tests.
    """
    from scipy.optimize import brentq

    omega = np.asarray(omega, dtype=float)
    v_rel_b = np.asarray(v_rel_b, dtype=float).reshape(-1, 3)
    upper = np.asarray(upper, dtype=float) > 0.5
    partner = np.asarray(partner, dtype=np.int64)
    R, area, sigma, a_lift = pr[I_RADIUS], pr[I_AREA], pr[I_SIGMA], pr[I_LIFT_SLOPE]
    theta0, theta_t, n_blades = pr[I_THETA0], pr[I_THETA_T], pr[I_N_BLADES]
    tip_loss, cd0, kappa = pr[I_TIP_LOSS] > 0.5, pr[I_CD0], pr[I_KAPPA]
    n = omega.size

    def blade_thrust(v, U, vz, vxy2):  # T / (rho A)
        B = 1.0
        if tip_loss:
            y = 4.0 * abs(v) * np.sqrt(vxy2 + (vz + v) ** 2) / U**2  # 2 |C_T| from momentum
            s0 = TIP_LOSS_BLEND
            s = np.sqrt(y) if y >= s0**2 else (s0 + y / s0) / 2  # C1 blend near zero thrust
            B = max(1.0 - s / n_blades, TIP_LOSS_B_MIN)
        return 0.5 * sigma * a_lift * (theta0 * (B**3 * U**2 / 3 + B * vxy2 / 2)
                                       + theta_t * (B**4 * U**2 / 4 + B**2 * vxy2 / 4)
                                       - U * (vz + v) * B**2 / 2)

    def empirical_axial_inflow(vh, vz):  # universal inflow curve, axial descent
        d = -vz
        if d >= 2 * vh:
            return d / 2 - np.sqrt(max(d**2 / 4 - vh**2, 0.0))  # windmill-brake state
        x = vz / vh
        return vh * (1 + (VRS_K1 + VRS_K1_JOIN) * x + VRS_K2 * x**2 + VRS_K3 * x**3 + VRS_K4 * x**4)

    def residual(v, U, vz, vxy2, w):
        t = blade_thrust(v, U, vz, vxy2)
        v_mass = np.sqrt(vxy2 + (vz + v) ** 2)
        if w == 0:
            return 2.0 * v * v_mass - t  # Glauert
        f = w * (v - empirical_axial_inflow(np.sqrt(abs(t) / 2), vz))
        return f + ((1 - w) * (v - t / (2 * v_mass)) if w < 1 else 0.0)

    def bracket(U, vz, vxy2):  # (a, b, w) by the regime rules of the module docstring
        speed = np.sqrt(vxy2 + vz**2)
        lo, hi = -(speed + BRACKET_MARGIN), speed + BRACKET_MARGIN
        if vz >= 0:
            g = lambda v: residual(v, U, vz, vxy2, 0.0)  # noqa: E731
            if g(0.0) <= 0:
                return 0.0, hi, 0.0  # hover and climb
            a = max(-vz / 2, lo)
            return (a if g(a) <= 0 else lo), 0.0, 0.0  # fast climb, negative thrust
        if 8 * vxy2 >= vz**2:
            return lo, hi, 0.0  # descent with edgewise speed: one root
        w = 1 - 8 * vxy2 / vz**2  # steep descent: blend toward the empirical curve
        if residual(0.0, U, vz, vxy2, w) <= 0:
            return 0.0, hi, w
        return lo, 0.0, w

    T = np.zeros(n)
    Q = np.zeros(n)
    vi = np.where(np.isfinite(vi_guess), vi_guess, 0.0).astype(float)
    bad = ~(np.isfinite(omega) & np.all(np.isfinite(v_rel_b), axis=1) & np.isfinite(rho))
    active = ~bad & (omega >= pr[I_OMEGA_MIN])
    vi[~active] = 0.0
    order = [i for i in range(n) if upper[i] or partner[i] < 0] + \
            [i for i in range(n) if not upper[i] and partner[i] >= 0]
    paired = partner >= 0
    n_fail = int(np.sum(bad))
    for _ in range(REFERENCE_MAX_SWEEPS):
        change = 0.0
        for i in order:
            if not active[i]:
                continue
            j = partner[i]
            k = pr[I_K_UPPER_FROM_LOWER] if upper[i] else pr[I_K_LOWER_FROM_UPPER]
            vz = -v_rel_b[i, 2] + (k * vi[j] if j >= 0 else 0.0)
            vxy2 = v_rel_b[i, 0] ** 2 + v_rel_b[i, 1] ** 2
            U = omega[i] * R
            a, b, w = bracket(U, vz, vxy2)
            v = brentq(residual, a, b, args=(U, vz, vxy2, w),
                       xtol=INFLOW_XTOL, rtol=INFLOW_RTOL, maxiter=BRENT_MAXITER)
            change = max(change, abs(v - vi[i]))
            vi[i] = v
            T[i] = rho * area * blade_thrust(v, U, vz, vxy2)
            Q[i] = (kappa * v + vz) * T[i] / omega[i] + \
                rho * area * R * sigma * cd0 / 8 * (U**2 + PROFILE_MU_FACTOR * vxy2)
        if not np.any(paired & active) or change <= COAX_TOL / 10:
            break
    else:
        n_fail += int(np.sum(active & paired))
    T[bad] = Q[bad] = vi[bad] = np.nan
    return T, Q, vi, n_fail


# =========================================================================== control model
def quadratic_forces(omega, upper, rotor: RotorParams, rho):
    """The paper's control model (Section 3.1): T = gamma kT Omega^2, Q = gamma kQ Omega^2.

    Parameters
    ----------
    omega : ndarray, shape (n,)  [rad/s]
    upper : ndarray, shape (n,)  1 for upper rotors (kT_up), 0 for lower ones (kT_down)
    rotor : RotorParams
    rho : float  [kg/m^3]  air density; gamma = rho / rho_ref

    Returns
    -------
    T : ndarray, shape (n,)  [N]
    Q : ndarray, shape (n,)  [N m]
    """
    omega = np.asarray(omega, dtype=float)
    gamma = rho / rotor.rho_ref
    kT = np.where(np.asarray(upper) > 0.5, rotor.kT_up, rotor.kT_down)
    w2 = omega * omega
    return gamma * kT * w2, gamma * rotor.kQ * w2


def regime_name(code: int) -> str:
    """Human-readable name of a regime code written by :func:`rotor_forces_into`."""
    return {IDLE: "idle", NORMAL: "normal", CLIMB_WINDMILL: "climb-windmill", VRS: "vortex-ring",
            WINDMILL_BRAKE: "windmill-brake", FAILED: "failed"}[int(code)]
