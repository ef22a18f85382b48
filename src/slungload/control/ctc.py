"""The Cooperative Transportation Controller (CTC), equations (31)-(38), signs as restored in
docs/design-model.md.

For vehicle i (j the other one), with the error variables (11)-(22)::

    ν_i = M ρ - (m + m_l) δ_i - m δ_j               so that  m_l c_i = -(ν_i + Σ d̄_i)
    λ_i = K (1/m_l - L/|ν_i + Σ d̄_i|)
    μ_i = K L (1/|Σ d̄_i| - 1/|ν_i + Σ d̄_i|)
    u_i = ū_i + λ_i ν_i + μ_i Σ d̄_i + m K_z (z_i + R α)                 (31)

λ_i ν_i + μ_i Σ d̄_i = f̄_li - f_li cancels the cable-force deviation from trim. α solves the
implicit equation (38), written as the residual

    r(α) = (K/m_l) Σ_i (1 - L m_l/|β_i|) β_i + m_l g - M K_x x = 0,   β_i = M(ρ + α) + Σ d̄_i.

Two solvers: Levenberg–Marquardt from α = 0 every step (the paper, MATLAB fsolve) and a
warm-started Newton iteration with the analytic Jacobian (compiled; the default), started from
the linear extrapolation of the view's last two solutions (:func:`predicted_warm_start`). A
test holds them equal. A solve that does not converge is reported through ``AlphaStatus``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit
from scipy.optimize import least_squares

from slungload.control.interfaces import FormationView, ReferenceSample, ThrustSetpoint
from slungload.model.geometry import Trim, trim_for
from slungload.scenario.spec import G0, Scenario, ScenarioError


class AlphaSolveError(RuntimeError):
    """The implicit equation (38) for α has no usable solution: the iteration did not converge,
    or (``residual_norm`` within ``tolerance``) it converged to a root with a model cable
    compressed, which is no physical configuration (:func:`alpha_is_physical`)."""

    def __init__(self, residual_norm: float, iterations: int, x, tolerance: float = float("nan")):
        self.residual_norm = residual_norm
        self.iterations = iterations
        self.x = np.asarray(x)
        self.unphysical = bool(residual_norm <= tolerance)  # converged, but not to a physical root
        at = f"at x = (ρ, σ) = {np.array2string(self.x, precision=4)}"
        if self.unphysical:
            msg = (f"alpha solve (38) converged (|r| = {residual_norm:.3e} N, {iterations} iterations) to a "
                   f"root with a model cable compressed, no physical configuration, {at}")
        else:
            msg = f"alpha solve (38) did not converge: |r| = {residual_norm:.3e} N after {iterations} iterations {at}"
        super().__init__(msg)


@dataclass(frozen=True)
class CTCDesign:
    """Constants of the control law, computed once from a scenario (Lemma 1 + gains).

    ``consts`` packs them for the compiled kernels; see :func:`pack_design` for the layout.
    """

    m: float  # vehicle mass [kg]
    ml: float  # load mass [kg]
    M: float  # 2m + m_l [kg]
    K: float  # cable stiffness [N/m]
    L: float  # nominal cable length [m]
    trim: Trim
    k_delta: np.ndarray  # (3,) [1/s^2], scaled by kz_scale
    k_eps: np.ndarray  # (3,) [1/s], scaled by kz_scale
    k_rho: np.ndarray  # (3,) [1/s^2]
    k_sigma: np.ndarray  # (3,) [1/s]
    consts: np.ndarray  # packed float64 vector for the kernels

    @classmethod
    def from_scenario(cls, sc: Scenario, gains=None) -> "CTCDesign":
        gains = gains if gains is not None else sc.gains
        if sc.n_vehicles != 2:  # (31)-(38) are written for two vehicles (the scenario refuses controller = "ctc")
            raise ScenarioError("initial.r_vehicles", sc.initial.r_vehicles.tolist(),
                                f"the CTC (31)-(38) is the paper's two-vehicle law; this formation has "
                                f"{sc.n_vehicles} vehicles")
        trim = trim_for(sc)
        m, ml = sc.vehicle.mass, sc.payload.mass
        M = 2 * m + ml
        kd = gains.kz_scale * np.asarray(gains.k_delta, float)
        ke = gains.kz_scale * np.asarray(gains.k_eps, float)
        kr = np.asarray(gains.k_rho, float)
        ks = np.asarray(gains.k_sigma, float)
        consts = pack_design(m, ml, sc.cable.stiffness, sc.cable.length, trim, kd, ke, kr, ks)
        return cls(m=m, ml=ml, M=M, K=sc.cable.stiffness, L=sc.cable.length, trim=trim,
                   k_delta=kd, k_eps=ke, k_rho=kr, k_sigma=ks, consts=consts)


# Packed layout of CTCDesign.consts
_C_M, _C_ML, _C_MT, _C_K, _C_L, _C_G = 0, 1, 2, 3, 4, 5
_C_DBAR = 6  # d̄_1, d̄_2 (6)
_C_SD = 12  # Σ d̄_1, Σ d̄_2 (6)
_C_UBAR = 18  # ū_1, ū_2 (6)
_C_KD, _C_KE, _C_KR, _C_KS = 24, 27, 30, 33
_C_SIZE = 36


def pack_design(m, ml, K, L, trim: Trim, kd, ke, kr, ks) -> np.ndarray:
    c = np.zeros(_C_SIZE)
    c[_C_M], c[_C_ML], c[_C_MT], c[_C_K], c[_C_L], c[_C_G] = m, ml, 2 * m + ml, K, L, G0
    c[_C_DBAR:_C_DBAR + 6] = trim.d_bar.reshape(-1)
    c[_C_SD:_C_SD + 6] = trim.Sigma_d.reshape(-1)
    c[_C_UBAR:_C_UBAR + 6] = trim.u_bar.reshape(-1)
    c[_C_KD:_C_KD + 3], c[_C_KE:_C_KE + 3] = kd, ke
    c[_C_KR:_C_KR + 3], c[_C_KS:_C_KS + 3] = kr, ks
    return c


# --------------------------------------------------------------------------- errors
def error_variables(r_vehicles, v_vehicles, r_load, v_load, r_ref, v_ref, d_bar, m, ml):
    """(ρ, σ, δ, ε) of (11)-(18): ρ = r_r - r, σ = v_r - ṙ, δ_i = r_r + d̄_i - r_i, ε_i = v_r - v_i.

    Returns rho (3,), sigma (3,), delta (2,3), eps (2,3).
    """
    r_vehicles = np.asarray(r_vehicles)
    v_vehicles = np.asarray(v_vehicles)
    M = m * r_vehicles.shape[0] + ml
    r = (m * r_vehicles.sum(axis=0) + ml * np.asarray(r_load)) / M  # (16)
    v = (m * v_vehicles.sum(axis=0) + ml * np.asarray(v_load)) / M
    rho = r_ref - r
    sigma = v_ref - v
    delta = r_ref + d_bar - r_vehicles
    eps = v_ref - v_vehicles
    return rho, sigma, delta, eps


# --------------------------------------------------------------------------- alpha (38)
@njit(cache=True)
def alpha_residual_kernel(alpha, rho, sigma, c):
    """Residual of (38) [N]: (K/m_l) Σ_i (1 - L m_l/|β_i|) β_i + m_l g - M K_x x."""
    out = np.empty(3)
    out[0], out[1], out[2] = _residual(alpha[0], alpha[1], alpha[2], rho, sigma, c)
    return out


@njit(cache=True)
def alpha_jacobian_kernel(alpha, rho, c):
    """∂r/∂α = (K M/m_l) Σ_i [I - (L m_l/|β_i|)(I - β̂_i β̂_iᵀ)]."""
    J = np.empty((3, 3))
    _jacobian_into(alpha, rho, c, J, np.empty(3))
    return J


@njit(cache=True)
def alpha_potential_kernel(alpha, rho, sigma, c):
    """Φ(α) with ∇Φ = r(α) of (38): Σ_i K(|β_i| - L m_l)²/(2 m_l M) + (m_l g e_z - M K_x x)·α.

    r is the gradient of this potential (the elastic energy of the two cables in β-units plus
    the work of the demanded force), so ∂r/∂α is symmetric and Newton can be globalised with a
    line search on Φ; a residual-norm merit function stalls here because the Jacobian is badly
    conditioned (axial stiffness K against a transverse one of order T/L).
    """
    return _potential(alpha[0], alpha[1], alpha[2], rho, sigma, c)


@njit(cache=True)
def sym3_eig_extremes(J):
    """Smallest and largest eigenvalue of a symmetric 3x3 matrix (Smith 1961, closed form).

    Replaces LAPACK's eigvalsh in the Newton iteration (a ~1 us call per iteration); tests
    hold it to numpy.linalg.eigvalsh.
    """
    p1 = J[0, 1] * J[0, 1] + J[0, 2] * J[0, 2] + J[1, 2] * J[1, 2]
    q = (J[0, 0] + J[1, 1] + J[2, 2]) / 3.0
    if p1 == 0.0:
        return min(J[0, 0], min(J[1, 1], J[2, 2])), max(J[0, 0], max(J[1, 1], J[2, 2]))
    a, b, d = J[0, 0] - q, J[1, 1] - q, J[2, 2] - q
    p = np.sqrt((a * a + b * b + d * d + 2.0 * p1) / 6.0)
    # r = det((J - q I) / p) / 2, clamped against rounding
    det = (a * (b * d - J[1, 2] * J[1, 2]) - J[0, 1] * (J[0, 1] * d - J[1, 2] * J[0, 2])
           + J[0, 2] * (J[0, 1] * J[1, 2] - b * J[0, 2]))
    r = min(max(det / (2.0 * p * p * p), -1.0), 1.0)
    phi = np.arccos(r) / 3.0
    e_max = q + 2.0 * p * np.cos(phi)
    e_min = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    return e_min, e_max


@njit(cache=True)
def solve3(J, rhs):
    """x with J x = rhs for a 3x3 J: Gaussian elimination with partial pivoting (no LAPACK call)."""
    A = J.copy()
    x = rhs.copy()
    solve3_inplace(A, x)
    return x


@njit(cache=True)
def solve3_inplace(A, x):
    """:func:`solve3` overwriting A (3, 3) with its elimination and x (3,) with the solution."""
    for col in range(3):
        piv = col
        for row in range(col + 1, 3):
            if abs(A[row, col]) > abs(A[piv, col]):
                piv = row
        if piv != col:
            for k in range(3):
                A[col, k], A[piv, k] = A[piv, k], A[col, k]
            x[col], x[piv] = x[piv], x[col]
        for row in range(col + 1, 3):
            f = A[row, col] / A[col, col]
            for k in range(col, 3):
                A[row, k] -= f * A[col, k]
            x[row] -= f * x[col]
    for row in range(2, -1, -1):
        acc = x[row]
        for k in range(row + 1, 3):
            acc -= A[row, k] * x[k]
        x[row] = acc / A[row, row]


# --------------------------------------------------------------------------- allocation-free core
# (38), its potential and Jacobian, the Newton iteration, (31) and the whole step on scalars and
# caller-owned buffers, inline="always": the compiled loops call ctc_step_into directly (no
# temporaries, no reference counting of array arguments); the public kernels above and below
# allocate their outputs and call the same code.


@njit(cache=True, inline="always")
def _residual(a0, a1, a2, rho, sigma, c):
    """alpha_residual_kernel (38) as a tuple."""
    ml, M, K, L, g = c[_C_ML], c[_C_MT], c[_C_K], c[_C_L], c[_C_G]
    r0 = -M * (c[_C_KR] * rho[0] + c[_C_KS] * sigma[0])
    r1 = -M * (c[_C_KR + 1] * rho[1] + c[_C_KS + 1] * sigma[1])
    r2 = -M * (c[_C_KR + 2] * rho[2] + c[_C_KS + 2] * sigma[2])
    r2 += ml * g
    for i in range(2):
        b0 = M * (rho[0] + a0) + c[_C_SD + 3 * i]
        b1 = M * (rho[1] + a1) + c[_C_SD + 3 * i + 1]
        b2 = M * (rho[2] + a2) + c[_C_SD + 3 * i + 2]
        nb = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        s = (K / ml) * (1.0 - L * ml / nb)
        r0 += s * b0
        r1 += s * b1
        r2 += s * b2
    return r0, r1, r2


@njit(cache=True, inline="always")
def _potential(a0, a1, a2, rho, sigma, c):
    """alpha_potential_kernel."""
    ml, M, K, L, g = c[_C_ML], c[_C_MT], c[_C_K], c[_C_L], c[_C_G]
    phi = 0.0
    phi -= M * (c[_C_KR] * rho[0] + c[_C_KS] * sigma[0]) * a0
    phi -= M * (c[_C_KR + 1] * rho[1] + c[_C_KS + 1] * sigma[1]) * a1
    phi -= M * (c[_C_KR + 2] * rho[2] + c[_C_KS + 2] * sigma[2]) * a2
    phi += ml * g * a2
    for i in range(2):
        b0 = M * (rho[0] + a0) + c[_C_SD + 3 * i]
        b1 = M * (rho[1] + a1) + c[_C_SD + 3 * i + 1]
        b2 = M * (rho[2] + a2) + c[_C_SD + 3 * i + 2]
        s = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2) - L * ml
        phi += K * s * s / (2.0 * ml * M)
    return phi


@njit(cache=True, inline="always")
def _jacobian_into(alpha, rho, c, J, b):
    """alpha_jacobian_kernel into J (3, 3); b (3,) scratch."""
    ml, M, K, L = c[_C_ML], c[_C_MT], c[_C_K], c[_C_L]
    for p in range(3):
        for q in range(3):
            J[p, q] = 0.0
    for i in range(2):
        for k in range(3):
            b[k] = M * (rho[k] + alpha[k]) + c[_C_SD + 3 * i + k]
        nb = np.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
        w = L * ml / nb
        for p in range(3):
            for q in range(3):
                dpq = 1.0 if p == q else 0.0
                J[p, q] += dpq - w * (dpq - b[p] * b[q] / (nb * nb))
    f = K * M / ml
    for p in range(3):
        for q in range(3):
            J[p, q] = J[p, q] * f


@njit(cache=True, inline="always")
def _solve_alpha_into(rho, sigma, alpha, c, tol, maxit, J, step, b):
    """solve_alpha_newton with alpha (3,) holding the start on entry and the answer on exit.

    Returns (converged, iterations, residual norm).
    """
    r0, r1, r2 = _residual(alpha[0], alpha[1], alpha[2], rho, sigma, c)
    nr = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    # Φ only steers the line search: not evaluated when the start already meets the tolerance
    phi = _potential(alpha[0], alpha[1], alpha[2], rho, sigma, c) if nr > tol else 0.0
    it = 0
    t0 = t1 = t2 = 0.0
    pt = phi
    while nr > tol and it < maxit:
        _jacobian_into(alpha, rho, c, J, b)
        ev_min, ev_max = sym3_eig_extremes(J)
        if ev_min <= 1e-12 * ev_max:
            shift = (1e-9 * ev_max - ev_min)
            for p in range(3):
                for q in range(3):
                    J[p, q] = J[p, q] + shift * (1.0 if p == q else 0.0)
        step[0], step[1], step[2] = -r0, -r1, -r2
        solve3_inplace(J, step)
        slope = r0 * step[0] + r1 * step[1] + r2 * step[2]  # < 0: a descent direction of Φ
        t = 1.0
        rt0 = rt1 = rt2 = nt = 0.0
        for _ in range(60):
            t0 = alpha[0] + t * step[0]
            t1 = alpha[1] + t * step[1]
            t2 = alpha[2] + t * step[2]
            pt = _potential(t0, t1, t2, rho, sigma, c)
            rt0, rt1, rt2 = _residual(t0, t1, t2, rho, sigma, c)
            nt = np.sqrt(rt0 * rt0 + rt1 * rt1 + rt2 * rt2)
            # Armijo on Φ; near the root Φ's decrease falls below its rounding (Φ ~ 1e4 J), so a
            # step that reduces |r| is accepted too
            if pt <= phi + 1e-4 * t * slope or nt <= (1.0 - 1e-4 * t) * nr:
                break
            t *= 0.5
        alpha[0], alpha[1], alpha[2] = t0, t1, t2
        phi = pt
        r0, r1, r2 = rt0, rt1, rt2
        nr = nt
        it += 1
    if nr <= tol:
        # one polishing step, always: quadratic convergence takes α to rounding, so the answer
        # does not depend on where (or whether) the iteration entered the tolerance ball (µm across
        # the soft direction)
        _jacobian_into(alpha, rho, c, J, b)
        step[0], step[1], step[2] = -r0, -r1, -r2
        solve3_inplace(J, step)
        t0 = alpha[0] + step[0]
        t1 = alpha[1] + step[1]
        t2 = alpha[2] + step[2]
        rt0, rt1, rt2 = _residual(t0, t1, t2, rho, sigma, c)
        nt = np.sqrt(rt0 * rt0 + rt1 * rt1 + rt2 * rt2)
        if nt <= nr:
            alpha[0], alpha[1], alpha[2] = t0, t1, t2
            nr = nt
    return nr <= tol, it, nr


@njit(cache=True, inline="always")
def ctc_step_into(r_v, v_v, r_l, v_l, r_r, v_r, alpha_warm, c, tol, maxit, u, alpha, rho, sigma, work, J):
    """ctc_step_kernel into u (2, 3), alpha (3,), rho (3,), sigma (3,); work (6, 3), J (3, 3) scratch.

    Returns (converged, iterations, residual) as ctc_step_kernel does.
    """
    m, ml, M = c[_C_M], c[_C_ML], c[_C_MT]
    delta = work[0:2]
    eps = work[2:4]
    for k in range(3):
        rk = (m * (r_v[0, k] + r_v[1, k]) + ml * r_l[k]) / M
        vk = (m * (v_v[0, k] + v_v[1, k]) + ml * v_l[k]) / M
        rho[k] = r_r[k] - rk
        sigma[k] = v_r[k] - vk
        for i in range(2):
            delta[i, k] = r_r[k] + c[_C_DBAR + 3 * i + k] - r_v[i, k]
            eps[i, k] = v_r[k] - v_v[i, k]
    for k in range(3):
        alpha[k] = alpha_warm[k] - rho[k]
    ok, it, nr = _solve_alpha_into(rho, sigma, alpha, c, tol, maxit, J, work[4], work[5])
    for i in range(2):  # physical root only: both model cables stretched (see alpha_is_physical)
        b0 = M * (rho[0] + alpha[0]) + c[_C_SD + 3 * i]
        b1 = M * (rho[1] + alpha[1]) + c[_C_SD + 3 * i + 1]
        b2 = M * (rho[2] + alpha[2]) + c[_C_SD + 3 * i + 2]
        if np.sqrt(b0 * b0 + b1 * b1 + b2 * b2) <= ml * c[_C_L]:
            ok = False
    for i in range(2):
        _thrust_into(i, delta, eps, rho, alpha, c, u[i])
    return ok, it, nr


@njit(cache=True, inline="always")
def _thrust_into(i, delta, eps, rho, alpha, c, out):
    """ctc_thrust_kernel (31) into out (3,)."""
    m, ml, M, K, L = c[_C_M], c[_C_ML], c[_C_MT], c[_C_K], c[_C_L]
    j = 1 - i
    nu0 = M * rho[0] - (m + ml) * delta[i, 0] - m * delta[j, 0]  # ν_i
    nu1 = M * rho[1] - (m + ml) * delta[i, 1] - m * delta[j, 1]
    nu2 = M * rho[2] - (m + ml) * delta[i, 2] - m * delta[j, 2]
    w0 = nu0 + c[_C_SD + 3 * i]  # ν_i + Σ d̄_i = -m_l c_i
    w1 = nu1 + c[_C_SD + 3 * i + 1]
    w2 = nu2 + c[_C_SD + 3 * i + 2]
    nw = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    s0, s1, s2 = c[_C_SD + 3 * i], c[_C_SD + 3 * i + 1], c[_C_SD + 3 * i + 2]
    nsd = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    lam = K * (1.0 / ml - L / nw)  # λ_i
    mu = K * L * (1.0 / nsd - 1.0 / nw)  # μ_i
    nu = (nu0, nu1, nu2)
    sd = (s0, s1, s2)
    for k in range(3):
        kz = c[_C_KD + k] * (delta[i, k] + alpha[k]) + c[_C_KE + k] * eps[i, k]  # K_z (z_i + R α)
        out[k] = c[_C_UBAR + 3 * i + k] + lam * nu[k] + mu * sd[k] + m * kz  # (31)


@njit(cache=True)
def solve_alpha_newton(rho, sigma, alpha0, c, tol, maxit):
    """Newton on (38) with the analytic Jacobian, globalised by an Armijo line search on the
    potential Φ (∇Φ = r). Where the Jacobian is not positive definite (a cable in
    compression) it is shifted until it is, so every step descends.

    Returns (alpha (3,), converged, iterations, residual norm [N]).
    """
    alpha = np.empty(3)
    alpha[:] = alpha0
    ok, it, nr = _solve_alpha_into(rho, sigma, alpha, c, tol, maxit, np.empty((3, 3)), np.empty(3), np.empty(3))
    return alpha, ok, it, nr


def solve_alpha_lm(rho, sigma, c, tol):
    """Levenberg–Marquardt from α = 0, finite-difference Jacobian (the paper's fsolve set-up).

    Returns (alpha, converged, iterations, residual norm).
    """
    # MINPACK's lmdif through least_squares (its own 2-point Jacobian with a sqrt(eps) step);
    # scipy's root(method='lm') with lmdif's default epsfcn stalls short of the root here.
    res = least_squares(lambda a: alpha_residual_kernel(np.asarray(a, float), rho, sigma, c), np.zeros(3),
                        method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=5000)
    a = np.asarray(res.x, float)
    nr = float(np.linalg.norm(alpha_residual_kernel(a, rho, sigma, c)))
    return a, bool(nr <= tol and alpha_is_physical(a, rho, c)), int(res.nfev), nr


def alpha_is_physical(alpha, rho, c) -> bool:
    """Both model cables stretched at the solution: |β_i| = m_l |c_i| > m_l L.

    (38) has spurious roots with a compressed (bilateral Hooke) cable; LM from α = 0 can land on
    one (e.g. ρ = [0, 0, 3] m in TC1: the load level with the vehicles). Such a root is reported
    as a failed solve, not used.
    """
    ml, M, L = c[_C_ML], c[_C_MT], c[_C_L]
    for i in range(2):
        b = M * (np.asarray(rho) + np.asarray(alpha)) + c[_C_SD + 3 * i:_C_SD + 3 * i + 3]
        if np.linalg.norm(b) <= ml * L:
            return False
    return True


def alpha_tolerance(c) -> float:
    """Absolute residual tolerance of (38) [N]: 1e-6 of the load weight (~1 mN in TC1).

    The Jacobian of (38) is ~K M/m_l ~ 3e5 N/m, so this pins α to ~3e-9 m; a tighter bound
    is below what a finite-difference Levenberg–Marquardt (the paper's fsolve) reaches.
    """
    return 1e-6 * c[_C_ML] * c[_C_G]


# --------------------------------------------------------------------------- control law (31)
@njit(cache=True)
def ctc_thrust_kernel(i, delta, eps, rho, alpha, c):
    """u_i of (31) for vehicle i (0 or 1), given δ (2,3), ε (2,3), ρ (3,), α (3,). Returns (3,) [N]."""
    u = np.empty(3)
    _thrust_into(i, delta, eps, rho, alpha, c, u)
    return u


@njit(cache=True)
def ctc_step_kernel(r_v, v_v, r_l, v_l, r_r, v_r, alpha_warm, c, tol, maxit):
    """Errors, α by Newton, and u for both vehicles from ONE view of the formation.

    ``alpha_warm`` is the warm start in the shifted variable w = ρ + α (α enters (38) only
    through β_i = M w + Σ d̄_i): the iteration starts from α = w_prev - ρ, so a jump of the
    reference (TC1's step) does not move the start away from the cables' trim geometry.
    Pass zeros for a cold start (α = -ρ, i.e. β_i = Σ d̄_i, the trim cable vectors).
    Returns (u (2,3), alpha (3,), converged, iterations, residual).
    """
    u, alpha, rho, sigma, ok, it, nr = _ctc_step(r_v, v_v, r_l, v_l, r_r, v_r, alpha_warm, c, tol, maxit)
    return u, alpha, ok, it, nr


@njit(cache=True)
def predicted_warm_start(w, w_prev, n_solved, out):
    """Newton start (in w = ρ + α) for the next solve of one view, into ``out`` (3,).

    After two solves, the linear extrapolation 2 w_k - w_(k-1): w moves smoothly at 100 Hz, so
    the prediction usually already meets the tolerance and the solve is the polishing step
    alone (TC2 point mass: 0 Newton iterations in 7 of 8 solves, against 1 in 15 of 16 from
    w_k). Before that, w_k itself (zeros before the first solve: the cold start). It moves
    where the iteration starts, not what it converges to (the root within the tolerance,
    polished).
    """
    for k in range(3):
        out[k] = 2.0 * w[k] - w_prev[k] if n_solved >= 2 else w[k]


@njit(cache=True)
def ctc_view_kernel(r_v, v_v, r_l, v_l, r_r, v_r, w, w_prev, n_solved, c, tol, maxit):
    """:func:`ctc_step_kernel` from the predicted warm start, with what the controller keeps.

    w, w_prev : (3,) the view's last two w = ρ + α; n_solved : solves of this view so far.
    Returns (u (2,3), alpha (3,), w_new = ρ + α (3,), x = (ρ, σ) (6,), converged, iterations,
    residual): one compiled call per view (the controller object's Python around it was
    most of its cost).
    """
    start = np.empty(3)
    predicted_warm_start(w, w_prev, n_solved, start)
    u, alpha, rho, sigma, ok, it, nr = _ctc_step(r_v, v_v, r_l, v_l, r_r, v_r, start, c, tol, maxit)
    w_new = np.empty(3)
    x = np.empty(6)
    for k in range(3):
        w_new[k] = rho[k] + alpha[k]
        x[k] = rho[k]
        x[3 + k] = sigma[k]
    return u, alpha, w_new, x, ok, it, nr


@njit(cache=True)
def _ctc_step(r_v, v_v, r_l, v_l, r_r, v_r, alpha_warm, c, tol, maxit):
    """:func:`ctc_step_kernel` also returning ρ and σ: (u, alpha, rho, sigma, ok, it, nr)."""
    u = np.empty((2, 3))
    alpha = np.empty(3)
    rho = np.empty(3)
    sigma = np.empty(3)
    ok, it, nr = ctc_step_into(r_v, v_v, r_l, v_l, r_r, v_r, alpha_warm, c, tol, maxit, u, alpha, rho, sigma,
                               np.empty((6, 3)), np.empty((3, 3)))
    return u, alpha, rho, sigma, ok, it, nr


def ctc_thrust_reference(design: CTCDesign, i: int, delta, eps, rho, alpha) -> np.ndarray:
    """Readable numpy transcription of (31)-(37) for vehicle i (tests hold the kernel equal to it)."""
    m, ml, M, K, L = design.m, design.ml, design.M, design.K, design.L
    j = 1 - i
    Sd = design.trim.Sigma_d[i]
    nu = M * rho - (m + ml) * delta[i] - m * delta[j]
    lam = K * (1 / ml - L / np.linalg.norm(nu + Sd))
    mu = K * L * (1 / np.linalg.norm(Sd) - 1 / np.linalg.norm(nu + Sd))
    Kz = np.hstack([np.diag(design.k_delta), np.diag(design.k_eps)])
    z_i = np.concatenate([delta[i], eps[i]])
    R = np.vstack([np.eye(3), np.zeros((3, 3))])
    return design.trim.u_bar[i] + lam * nu + mu * Sd + m * Kz @ (z_i + R @ alpha)


# --------------------------------------------------------------------------- controller object
@dataclass
class AlphaStatus:
    converged: bool = True
    iterations: int = 0
    residual: float = 0.0


class CooperativeTransportController:
    """The CTC as a 100 Hz cooperative layer: ``update(t, views, ref) -> [ThrustSetpoint] * 2``.

    Each vehicle computes its own u_i from its own view of the formation (its own state fresh,
    the other vehicle's and the load's as received over the link). α is solved per view.

    Parameters
    ----------
    scenario : Scenario
    solver : 'newton' (warm-started, compiled) or 'lm' (Levenberg–Marquardt from zero, as the paper)
    gains : CTCGains, optional  override the scenario's gains
    raise_on_failure : raise :class:`AlphaSolveError` when (38) does not converge
    """

    def __init__(self, scenario: Scenario, solver: str | None = None, gains=None,
                 raise_on_failure: bool = True, maxit: int = 50):
        self.scenario = scenario
        self.design = CTCDesign.from_scenario(scenario, gains)
        self.solver = solver or scenario.sim.alpha_solver
        if self.solver not in ("newton", "lm"):
            raise ValueError(f"solver = {self.solver!r}: must be 'newton' or 'lm'")
        self.raise_on_failure = raise_on_failure
        self.maxit = maxit
        self.tol = alpha_tolerance(self.design.consts)
        self.reset()

    def reset(self) -> None:
        self.alpha = np.zeros((2, 3))  # last α per vehicle view
        self.w = np.zeros((2, 3))  # last ρ + α per vehicle view (Newton warm start)
        self.w_prev = np.zeros((2, 3))  # the one before (the start extrapolates the two)
        self.n_solved = np.zeros(2, dtype=np.int64)  # Newton solves per view since reset
        self.status = AlphaStatus()

    def compute(self, view: FormationView, ref: ReferenceSample, i: int):
        """u_i [N] and α for vehicle i from one view."""
        c = self.design.consts
        r_v = np.ascontiguousarray(view.r_vehicles, dtype=float)
        v_v = np.ascontiguousarray(view.v_vehicles, dtype=float)
        r_l = np.ascontiguousarray(view.r_load, dtype=float)
        v_l = np.ascontiguousarray(view.v_load, dtype=float)
        r_r = np.ascontiguousarray(ref.r, dtype=float)
        v_r = np.ascontiguousarray(ref.v, dtype=float)
        if self.solver == "newton":
            u, alpha, w_new, x, ok, it, nr = ctc_view_kernel(r_v, v_v, r_l, v_l, r_r, v_r, self.w[i], self.w_prev[i],
                                                             self.n_solved[i], c, self.tol, self.maxit)
            ui = u[i]
            self.w_prev[i] = self.w[i]
            self.w[i] = w_new
            self.n_solved[i] += 1
        else:
            rho, sigma, delta, eps = error_variables(r_v, v_v, r_l, v_l, r_r, v_r,
                                                     self.design.trim.d_bar, self.design.m, self.design.ml)
            alpha, ok, it, nr = solve_alpha_lm(rho, sigma, c, self.tol)
            ui = ctc_thrust_kernel(i, delta, eps, rho, alpha, c)
            x = None
        self.status = AlphaStatus(bool(ok), int(it), float(nr))
        if not ok:
            if x is None:
                x = np.concatenate((rho, sigma))
            if self.raise_on_failure:
                raise AlphaSolveError(float(nr), int(it), x, self.tol)
        self.alpha[i] = alpha
        return ui, alpha

    def update(self, t: float, views: Sequence[FormationView], ref: ReferenceSample) -> list[ThrustSetpoint]:
        out = []
        for i, view in enumerate(views):
            ui, _ = self.compute(view, ref, i)
            out.append(ThrustSetpoint(force=ui, yaw=0.0))
        return out
