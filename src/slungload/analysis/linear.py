"""The linear pieces of the coupled loop: plant, controller blocks, continuous and sampled loops.

The design-model plant (three point masses on visco-elastic cables, no drag) is linearised
about the trim by central differences (:func:`plant_linearisation`); each cooperative law the
same way, from the very kernels that are flown (:func:`controller_blocks`: u_i's central
differences with respect to every body's state in vehicle i's view, reference at rest; the CTC
also analytically, :func:`ctc_blocks_analytic`; a test holds the two equal). They are closed
in two forms:

- **continuous** (:func:`continuous_loop`): plant + continuous-time control law;
- **sampled** (:func:`sampled_loop`): what is flown: the law at ``sim.controller_dt`` with
  zero-order hold, the link delay (``link.delay``, a whole number of controller periods) on
  every state that travels over the link (``link.mode``, :func:`link_delays`), and a
  first-order lag standing for the flight stack between the thrust set-point and the thrust
  (:func:`default_actuator_lag`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from slungload.analysis.closed_loop import ClosedLoop, closed_loop, closed_loop_jacobian
from slungload.model import pointmass as pm
from slungload.scenario.spec import Scenario, ScenarioError


BODIES = 3  # vehicle 1, vehicle 2, load


# --------------------------------------------------------------------------- plant and controller
@dataclass(frozen=True)
class PlantLinearisation:
    """ẋ = A x + B u about the trim (x: (18,) point-mass layout, u: (6,) = [u_1, u_2] [N])."""

    cl: ClosedLoop
    A: np.ndarray  # (18, 18)
    B: np.ndarray  # (18, 6)
    u_trim: np.ndarray  # (2, 3) [N]


def plant_linearisation(sc: Scenario, h: float = 1e-6) -> PlantLinearisation:
    """Central differences of the point-mass plant (cable damping on, no drag) at the trim."""
    cl = closed_loop(sc)
    x0 = cl.x_trim
    u0 = np.array(cl.design.trim.u_bar, dtype=float)
    A = np.zeros((18, 18))
    B = np.zeros((18, 6))
    for k in range(18):
        e = np.zeros(18)
        e[k] = h
        A[:, k] = (pm.rhs(0.0, x0 + e, u0, cl.p) - pm.rhs(0.0, x0 - e, u0, cl.p)) / (2 * h)
    for k in range(6):
        du = np.zeros(6)
        du[k] = h
        B[:, k] = (pm.rhs(0.0, x0, u0 + du.reshape(2, 3), cl.p)
                   - pm.rhs(0.0, x0, u0 - du.reshape(2, 3), cl.p)) / (2 * h)
    return PlantLinearisation(cl, A, B, u0)


@dataclass(frozen=True)
class LinearController:
    """u_i = ū_i + Σ_b D[i, b] X_b(view) + C[i] ξ_i,
    ξ̇_i = Σ_b E[i, b] X_b(view) + G[i] ξ_i + H[i] (u_i - ū_i).

    X_b = [r_b, v_b] - trim (b = vehicle 1, vehicle 2, load) as vehicle i sees it; ξ_i are the
    controller's own states (the SDC's integrals, with sdc-dob's observers also their states z, z_l;
    none for the CTC). G, H (None: zero) are the observers' own dynamics and the command they read.
    """

    D: np.ndarray  # (2, 3, 3, 6)  [N/m, N s/m]
    E: np.ndarray  # (2, 3, n_c, 6)
    C: np.ndarray  # (2, 3, n_c)
    name: str
    G: np.ndarray | None = None  # (2, n_c, n_c)
    H: np.ndarray | None = None  # (2, n_c, 3)

    @property
    def n_c(self) -> int:
        return int(self.C.shape[2])


def _view_states(x: np.ndarray):
    """(r_v (2,3), v_v (2,3), r_l (3,), v_l (3,)) from an (18,) state."""
    rv, vv, rl, vl = pm.unpack_state(x)
    return np.ascontiguousarray(rv), np.ascontiguousarray(vv), rl, vl


def _body_slices(b: int) -> slice:
    return [slice(0, 6), slice(6, 12), slice(12, 18)][b]


def controller_blocks(sc: Scenario, controller: str, gains=None, h: float = 1e-6,
                      tau_own: float = 0.0, tau_load: float = 0.0, dob=None) -> LinearController:
    """Linearise a cooperative law about the trim by central differences of its kernel.

    controller : 'ctc' (gains: CTCGains) or 'sdc' (gains: ImprovedGains); the reference rests
    at the trim CoG. ``tau_own``, ``tau_load`` are the SDC's prediction horizons [s]. ``dob``:
    sdc-dob's ObserverGains (with 'sdc'), whose observers (linear already) are added by
    :func:`_observer_blocks`.
    """
    cl = closed_loop(sc)
    x0 = cl.x_trim
    r_ref = cl.r_ref
    if controller == "ctc":
        from slungload.control.ctc import CTCDesign, alpha_tolerance, ctc_step_kernel

        design = CTCDesign.from_scenario(sc, gains)
        c = design.consts
        tol = 1e-6 * alpha_tolerance(c)

        def law(i, x):
            rv, vv, rl, vl = _view_states(x)
            u, _, ok, _, nr = ctc_step_kernel(rv, vv, rl, vl, r_ref, np.zeros(3), np.zeros(3), c, tol, 100)
            if not ok and nr > alpha_tolerance(c):
                raise RuntimeError(f"alpha solve failed while linearising the CTC (|r| = {nr:.3e} N)")
            return u[i]

        n_c = 0
    elif controller == "sdc":
        from slungload.control.improved import SDCDesign, sdc_force_kernel

        design = SDCDesign.from_scenario(sc, gains)
        c = design.consts
        ref_s = np.concatenate([r_ref, np.zeros(12)])

        def law(i, x, iota=np.zeros(3)):
            rv, vv, rl, vl = _view_states(x)
            ri = np.ascontiguousarray(rv[i] + tau_own * vv[i])
            u, _ = sdc_force_kernel(i, ri, np.ascontiguousarray(vv[i]), rl + tau_load * vl, vl,
                                    ref_s, np.asarray(iota, float), c)
            return u

        n_c = 3
    else:
        raise ValueError(f"controller = {controller!r}: must be 'ctc' or 'sdc'")
    D = np.zeros((2, BODIES, 3, 6))
    E = np.zeros((2, BODIES, n_c, 6))
    C = np.zeros((2, 3, n_c))
    for i in range(2):
        for k in range(18):
            e = np.zeros(18)
            e[k] = h
            col = (law(i, x0 + e) - law(i, x0 - e)) / (2 * h)
            D[i, k // 6, :, k % 6] = col
        if controller == "sdc":
            # ξ_i = the integral term [m/s^2]: ξ̇_i = K_i δ_i, δ_i = r_r + d̄_i - r_i; u_i += (M/2) ξ_i
            E[i, i, :, 0:3] = -design.K_i
            C[i] = 0.5 * design.M * np.eye(3)
    if controller == "sdc" and dob is not None:
        return _observer_blocks(SDCDesign.from_scenario(sc, gains, dob=dob), D, E, C, tau_own, tau_load,
                                float(sc.sim.controller_dt))
    return LinearController(D, E, C, controller)


def _observer_blocks(design, D, E, C, tau_own: float, tau_load: float, dt: float) -> LinearController:
    """The SDC's blocks (D, E, C; ξ_i = ι_i) with sdc-dob's observers (control/improved.py
    ``_observe_load_into``, ``_observe_share_into``; two vehicles):
    ξ_i = [ι_i (3), z_i and f_i (the axes of F with λ_k > 0), z_l, ŵ_prev (if λ_l > 0)]; an axis
    without an observer has no state (its z stays 0 in the kernel); the slew limit of f is not
    active in the small-signal loop.

    With P_i X = F^T (m v_i + (m_l/2) v_l) (the share's momentum), ŵ = z + Λ P_i X,
    ŵ_l = z_l + λ_l m_l n·v_l, k_l = β h/(g m_l)::

        ℓ_w = -k_l ŵ_l,  ℓ̇_w = -k_l (ŵ_l - ŵ_prev)/dt       join the SDC's ℓ, ℓ̇ (u_i, and δ_i in ι̇_i)
        u_i -= F ŵ,   ż_i = -Λ (ŵ + f_i),   ḟ_i = (F^T (u_i - ū_i) - f_i)/τ
        ż_l = -λ_l (ŵ_l - m_l (g/h) n·(r_l + τ_l v_l - r_i - τ_i v_i)),   ŵ_prev' = (ŵ_l - ŵ_prev)/dt

    (the last: the kernel's register of the previous estimate, ŵ_prev ← ŵ_l each update, as
    forward Euler at the period dt).
    """
    from slungload.scenario.spec import G0

    c = design.consts
    F, n = design.frame, design.frame[:, 0]
    lam = np.asarray(design.dob.bandwidth, float)
    ll = float(design.dob.load_bandwidth) if design.swing else 0.0
    m, ml, M, h = design.m, design.ml, design.M, design.h
    hm = 0.5 * M
    assert np.isclose(c[0], hm)
    ax = [k for k in range(3) if lam[k] > 0.0]  # the observed axes of F
    na = len(ax)
    nl = 2 if ll > 0.0 else 0
    nc = 3 + 2 * na + nl
    za, fa, zl, zp = slice(3, 3 + na), slice(3 + na, 3 + 2 * na), 3 + 2 * na, 4 + 2 * na
    tau = float(design.dob.command_lag)
    Fa, La = F[:, ax], np.diag(lam[ax])
    k_l = float(design.dob.load_lead) * h / (G0 * ml)
    du_dl = hm * (design.K_p @ n + c[3] * n)  # ∂u_i/∂ℓ: K_p δ and k_q s
    du_dld = hm * (design.K_d @ n + c[2] * n)  # ∂u_i/∂ℓ̇: K_d ε and k_s ṡ
    nx = 18 + nc
    D2, E2 = np.zeros_like(D), np.zeros((2, BODIES, nc, 6))
    C2, G, H = np.zeros((2, 3, nc)), np.zeros((2, nc, nc)), np.zeros((2, nc, 3))
    for i in range(2):
        U = np.zeros((3, nx))  # u_i - ū_i over [X (18), ξ_i]
        Xi = np.zeros((nc, nx))  # ξ̇_i, less its H (u_i - ū_i) part
        for b in range(BODIES):
            U[:, 6 * b:6 * b + 6] = D[i, b]
            Xi[0:3, 6 * b:6 * b + 6] = E[i, b]
        U[:, 18:21] = C[i]
        if ll > 0.0:
            wl = np.zeros(nx)  # ŵ_l
            wl[15:18] = ll * ml * n
            wl[18 + zl] = 1.0
            lw = -k_l * wl
            lwd = -k_l * (wl - np.eye(nx)[18 + zp]) / dt
            U += np.outer(du_dl, lw) + np.outer(du_dld, lwd)
            Xi[0:3] += np.outer(design.K_i @ n, lw)  # δ_i carries ℓ_w n into the integral
            s0 = np.zeros(nx)
            s0[12:15], s0[15:18] = n, tau_load * n
            s0[6 * i:6 * i + 3], s0[6 * i + 3:6 * i + 6] = -n, -tau_own * n
            Xi[zl] = -ll * (wl - ml * G0 / h * s0)
            Xi[zp] = (wl - np.eye(nx)[18 + zp]) / dt
        if na:
            P = np.zeros((na, nx))  # the share's momentum along the observed axes
            P[:, 6 * i + 3:6 * i + 6] = m * Fa.T
            P[:, 15:18] += 0.5 * ml * Fa.T
            w = La @ P  # Λ P X
            w[:, 18 + 3:18 + 3 + na] += np.eye(na)  # ŵ = z + Λ P X
            U -= Fa @ w
            Xi[za] = -La @ w
            Xi[za, 18 + 3 + na:18 + 3 + 2 * na] -= La  # -Λ f
            Xi[fa, 18 + 3 + na:18 + 3 + 2 * na] -= np.eye(na) / tau
            H[i, fa] = Fa.T / tau
        for b in range(BODIES):
            D2[i, b] = U[:, 6 * b:6 * b + 6]
            E2[i, b] = Xi[:, 6 * b:6 * b + 6]
        C2[i] = U[:, 18:]
        G[i] = Xi[:, 18:]
    return LinearController(D2, E2, C2, "sdc", G, H)


def ctc_blocks_analytic(sc: Scenario, gains=None, plant: PlantLinearisation | None = None) -> LinearController:
    """The CTC's blocks from the analytic closed-loop Jacobian of ``analysis`` (no α solves).

    u enters only the vehicles' accelerations (1/m), so D_i = m (A_cl - A_plant)[v̇_i rows];
    a test holds this equal to :func:`controller_blocks` (central differences of the kernel).
    """
    plant = plant_linearisation(sc) if plant is None else plant
    A_cl = closed_loop_jacobian(closed_loop(sc, gains))
    m = sc.vehicle.mass
    D = np.zeros((2, BODIES, 3, 6))
    for i in range(2):
        rows = slice(6 * i + 3, 6 * i + 6)
        Di = m * (A_cl[rows] - plant.A[rows])
        for b in range(BODIES):
            D[i, b] = Di[:, _body_slices(b)]
    return LinearController(D, np.zeros((2, BODIES, 0, 6)), np.zeros((2, 3, 0)), "ctc")


# --------------------------------------------------------------------------- closed loops
def continuous_loop(plant: PlantLinearisation, ctrl: LinearController) -> np.ndarray:
    """State [x (18), ξ_1, ξ_2]: plant + continuous law, no delay, no actuator lag."""
    nc = ctrl.n_c
    n = 18 + 2 * nc
    A = np.zeros((n, n))
    A[:18, :18] = plant.A
    for i in range(2):
        Bi = plant.B[:, 3 * i:3 * i + 3]
        rows = slice(18 + nc * i, 18 + nc * (i + 1))
        Ui = np.zeros((3, n))  # u_i - ū_i as a row map
        for b in range(BODIES):
            A[:18, _body_slices(b)] += Bi @ ctrl.D[i, b]
            A[rows, _body_slices(b)] += ctrl.E[i, b]
            Ui[:, _body_slices(b)] += ctrl.D[i, b]
        A[:18, rows] += Bi @ ctrl.C[i]
        Ui[:, rows] += ctrl.C[i]
        if ctrl.G is not None:
            A[rows, rows] += ctrl.G[i]
            A[rows] += ctrl.H[i] @ Ui
    return A


def link_delays(sc: Scenario, delay: float | None = None) -> np.ndarray:
    """Delay in controller periods of body b in vehicle i's view, shape (2, 3).

    'peers' (= 'exchange'): own state fresh, the other vehicle's ``delay`` late, the load's
    ``delay`` late when it is sent over the link (``sensors.payload_source = "link"``), fresh
    when sensed or estimated on board; 'uniform': everything ``delay`` late.
    """
    d = sc.link.delay if delay is None else float(delay)
    steps = d / sc.sim.controller_dt
    k = int(round(steps))
    if abs(steps - k) > 1e-6:
        raise ScenarioError("link.delay", d, f"the sampled model needs a whole number of controller periods "
                                             f"({sc.sim.controller_dt} s)")
    out = np.full((2, BODIES), k, dtype=int)
    if sc.link.mode != "uniform":
        out[0, 0] = out[1, 1] = 0
        if sc.sensors.payload_source in ("onboard", "estimator"):  # fresh on board (issue 12, 16)
            out[:, 2] = 0
    return out


def default_actuator_lag(sc: Scenario) -> float:
    """Flight-stack stand-in [s]: the slower of the thrust direction and the thrust magnitude.

    The direction follows the roll/pitch loop, time constant 1/(2π f_-3dB) (the motor lag is
    inside that loop); the magnitude follows the motors' first-order lag ``motor.tau``.
    """
    from slungload.control.flightstack import PX4FlightStack, attitude_bandwidth

    stack = PX4FlightStack(sc, 0)
    f = min(attitude_bandwidth(stack, 0), attitude_bandwidth(stack, 1))
    return max(1.0 / (2 * math.pi * f), sc.motor.tau)


@dataclass(frozen=True)
class SampledLoop:
    """x_{k+1} = Φ x_k of the sampled loop; layout [x (18), u_a (6), ξ (2 n_c), delay registers]."""

    Phi: np.ndarray
    dt: float
    n_c: int
    delays: np.ndarray  # (2, 3) controller periods
    actuator_lag: float  # [s]
    registers: dict  # (body, lag j) -> first index of that 6-block


def sampled_loop(plant: PlantLinearisation, ctrl: LinearController, dt: float, delays: np.ndarray,
                 actuator_lag: float) -> SampledLoop:
    """The law at period dt (ZOH), per-view delays (whole periods) and a first-order actuator lag.

    Continuous part: ẋ = A x + B u_a, u̇_a = (u_c - u_a)/τ_a (τ_a = 0: u_a = u_c), discretised
    exactly with u_c held; the integral ξ advances by forward Euler as in the kernel.
    """
    nc = ctrl.n_c
    lag = float(actuator_lag)
    # registers hold X_b(k - j) for j = 1..(the largest delay of b), for every body a view sees late
    registers = {}
    idx = 24 + 2 * nc if lag > 0 else 18 + 2 * nc
    for b in range(BODIES):
        if np.any(delays[:, b] > 0):
            for j in range(1, int(np.max(delays[:, b])) + 1):
                registers[(b, j)] = idx
                idx += 6
    n = idx
    ic = 24 if lag > 0 else 18  # ξ block
    # continuous part, input u_c (6)
    if lag > 0:
        Ac = np.zeros((24, 24))
        Ac[:18, :18] = plant.A
        Ac[:18, 18:24] = plant.B
        Ac[18:24, 18:24] = -np.eye(6) / lag
        Bc = np.zeros((24, 6))
        Bc[18:24] = np.eye(6) / lag
    else:
        Ac, Bc = plant.A, plant.B
    nx = Ac.shape[0]
    Mx = expm(np.block([[Ac, Bc], [np.zeros((6, nx + 6))]]) * dt)
    Ad, Bd = Mx[:nx, :nx], Mx[:nx, nx:]
    # u_c,k as a row map over the full state
    U = np.zeros((6, n))
    Xi = np.zeros((2 * nc, n))  # ξ̇ as a row map

    def body_cols(b, j):
        return _body_slices(b) if j == 0 else slice(registers[(b, j)], registers[(b, j)] + 6)

    for i in range(2):
        for b in range(BODIES):
            cols = body_cols(b, int(delays[i, b]))
            U[3 * i:3 * i + 3, cols] += ctrl.D[i, b]
            Xi[nc * i:nc * (i + 1), cols] += ctrl.E[i, b]
        U[3 * i:3 * i + 3, ic + nc * i:ic + nc * (i + 1)] += ctrl.C[i]
    if ctrl.G is not None:  # the observers: ξ̇_i also from ξ_i and the command u_c,i (forward Euler, as the kernel)
        for i in range(2):
            Xi[nc * i:nc * (i + 1), ic + nc * i:ic + nc * (i + 1)] += ctrl.G[i]
            Xi[nc * i:nc * (i + 1)] += ctrl.H[i] @ U[3 * i:3 * i + 3]
    Phi = np.zeros((n, n))
    Phi[:nx, :nx] = Ad
    Phi[:nx] += Bd @ U
    Phi[ic:ic + 2 * nc] += dt * Xi
    Phi[ic:ic + 2 * nc, ic:ic + 2 * nc] += np.eye(2 * nc)
    for (b, j), k in registers.items():
        src = _body_slices(b) if j == 1 else slice(registers[(b, j - 1)], registers[(b, j - 1)] + 6)
        Phi[k:k + 6, src] = np.eye(6)
    return SampledLoop(Phi, float(dt), nc, np.array(delays), lag, registers)
