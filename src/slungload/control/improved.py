"""The swing-damping cooperative controller (SDC): an improved cooperative layer beside the CTC.

Not in the paper. Derived in docs/improved-controller.md from what the closed-loop analysis of
the CTC (31)-(38) shows (docs/reproduction.md): in the coupled loop the CoG has almost no
position stiffness, the out-of-plane swing is nearly undamped, the cancellation of the stiff
cable force from link-delayed positions destabilises the loop, and there is no integral action.

Per vehicle i, from its own view (own state fresh, the load's state over the link), with the
formation frame F = [n, b, e_z] (n normal to the trim cable plane: the swing direction)::

    governor  (r_s, v_s, a_s) = acceleration/speed-limited copy of the reference (r_r, v_r, a_r)
    lead      ℓ = λ (h/g) (n·a_s)                 quasi-static lag of the load behind the pivot
    slot      δ_i = r_s + d̄_i + (m_l/M) ℓ n - r_i,   ε_i = v_s - v_i
    swing     s_i = n·(r_l - r_i - c̄_i) + ℓ,          ṡ_i = n·(v_l - v_i)
    integral  ι̇_i = K_i δ_i,  |ι_i| <= integral_limit
    a_i = a_s + K_p δ_i + K_d ε_i + ι_i + (k_s ṡ_i + k_q s_i) n
    u_i = ū_i + (M/2) a_i                                   (ThrustSetpoint, as the CTC's u_i)

K_p, K_d, K_i are diagonal in F (``sdc.k_p`` etc., scaled by ``gains.kz_scale``). ū_i and d̄_i,
c̄_i are Lemma 1's trim; h is the load's depth below the line through the vehicles; M/2 is the
mass each vehicle moves when the formation moves rigidly (its own and half the load's).

Why each term: the trim force is fed forward (never the cable force computed from positions);
the slot gains give the CoG real stiffness (the load follows the vehicles rigidly in the cable
plane); k_s moves the suspension points with the load's swing rate, the pivot acceleration
that damps a pendulum; k_q with K_p places the swing and CoG poles together (pole placement,
``slungload.control.tuning.place_sdc_gains``); the integral removes the thrust bias of the
real rotors; the lead keeps the CoG on the reference while the load trails at a/g; the
governor bounds the formation's acceleration, which bounds the swing angle the motion itself
demands (a load accelerating at a hangs at atan(a/g) from the vertical whatever the
controller does). The load's state arrives ``link.delay`` late; it is predicted forward with
its velocity.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit

from slungload.control.interfaces import FormationView, ReferenceSample, ThrustSetpoint
from slungload.model.geometry import Trim, trim_for
from slungload.scenario.spec import G0, ImprovedGains, LinkParams, Scenario

# Packed layout of SDCDesign.consts
_C_HALF_M = 0  # M/2 [kg]
_C_LEAD_R = 1  # λ (m_l/M)(h/g) [s^2]: slot shift per unit n·a_s
_C_LEAD_S = 2  # λ (h/g) [s^2]: swing offset per unit n·a_s
_C_KS, _C_KQ = 3, 4  # k_s [1/s], k_q [1/s^2]
_C_ILIM = 5  # integral limit [m/s^2]
_C_N = 6  # n (3)
_C_DBAR = 9  # d̄_1, d̄_2 (6)
_C_CBAR = 15  # c̄_1, c̄_2 (6)
_C_UBAR = 21  # ū_1, ū_2 (6)
_C_KP, _C_KD, _C_KI = 27, 36, 45  # 3x3 NED gain matrices, row-major (9 each)
_C_SIZE = 54


def formation_frame(trim: Trim) -> tuple[np.ndarray, float]:
    """F = [n, b, e_z] (columns) and the load's depth h below the vehicles' line at trim [m].

    n = ĉ̄_1 × ĉ̄_2 normalised (normal to the plane of the two cables), b = e_z × n (horizontal,
    in that plane), e_z = NED down.
    """
    n = np.cross(trim.c_bar[0], trim.c_bar[1])
    n /= np.linalg.norm(n)
    ez = np.array([0.0, 0.0, 1.0])
    b = np.cross(ez, n)
    b /= np.linalg.norm(b)
    axis = trim.d_bar[0] - trim.d_bar[1]
    axis /= np.linalg.norm(axis)
    c = trim.c_bar[0]
    h = float(np.linalg.norm(c - (c @ axis) * axis))
    return np.column_stack([n, b, ez]), h


@dataclass(frozen=True)
class SDCDesign:
    """Constants of the SDC law, computed once from the design scenario and gains."""

    m: float  # vehicle mass [kg]
    ml: float  # load mass [kg]
    M: float  # 2 m + m_l [kg]
    trim: Trim
    frame: np.ndarray  # (3, 3) columns n, b, e_z
    h: float  # load depth below the vehicles' line [m]
    gains: ImprovedGains
    kz_scale: float
    K_p: np.ndarray  # (3, 3) NED [1/s^2], kz_scale included
    K_d: np.ndarray  # (3, 3) [1/s]
    K_i: np.ndarray  # (3, 3) [1/s^3]
    consts: np.ndarray  # packed for the kernel

    @classmethod
    def from_scenario(cls, sc: Scenario, gains: ImprovedGains | None = None,
                      kz_scale: float | None = None) -> "SDCDesign":
        g = gains if gains is not None else sc.sdc
        s = sc.gains.kz_scale if kz_scale is None else float(kz_scale)
        trim = trim_for(sc)
        m, ml = sc.vehicle.mass, sc.payload.mass
        M = 2 * m + ml
        F, h = formation_frame(trim)
        Kp = s * F @ np.diag(g.k_p) @ F.T
        Kd = s * F @ np.diag(g.k_d) @ F.T
        Ki = s * F @ np.diag(g.k_i) @ F.T
        c = np.zeros(_C_SIZE)
        c[_C_HALF_M] = 0.5 * M
        c[_C_LEAD_R] = g.lead * (ml / M) * h / G0
        c[_C_LEAD_S] = g.lead * h / G0
        c[_C_KS], c[_C_KQ] = g.k_swing, g.k_swing_p
        c[_C_ILIM] = g.integral_limit
        c[_C_N:_C_N + 3] = F[:, 0]
        c[_C_DBAR:_C_DBAR + 6] = trim.d_bar.reshape(-1)
        c[_C_CBAR:_C_CBAR + 6] = trim.c_bar.reshape(-1)
        c[_C_UBAR:_C_UBAR + 6] = trim.u_bar.reshape(-1)
        c[_C_KP:_C_KP + 9] = Kp.reshape(-1)
        c[_C_KD:_C_KD + 9] = Kd.reshape(-1)
        c[_C_KI:_C_KI + 9] = Ki.reshape(-1)
        c.setflags(write=False)
        return cls(m=m, ml=ml, M=M, trim=trim, frame=F, h=h, gains=g, kz_scale=s,
                   K_p=Kp, K_d=Kd, K_i=Ki, consts=c)


# --------------------------------------------------------------------------- governor
BRAKING_FRACTION = 0.7  # the governor brakes at this fraction of acc_max: margin for its velocity lag


@njit(cache=True)
def governor_step(state, r_r, dt, acc_max, vel_max, k_p, k_v):
    """One step of the reference governor: (r_s, v_s, a_s) chases the reference position r_r.

    v_d = ê min(k_p |e|, sqrt(2 A_b |e|)),  e = r_r - r_s,  A_b = BRAKING_FRACTION acc_max
    (the braking curve of a constant deceleration A_b, linear near the target), |v_d| <= vel_max;
    a_s = k_v (v_d - v_s), |a_s| <= acc_max; then r_s, v_s advance by dt with a_s held.
    Only the reference's position is used: a reference faster than the budgets is flown at the
    budgets, and feeding its velocity or acceleration forward would make the governor overshoot
    when the reference brakes harder than acc_max (the quintic's end does). A reference slower
    than the budgets is followed with a lag of about v_r/k_p. Near the target the governor is
    linear, ë = -k_v (ė + k_p e): damping sqrt(k_v / (4 k_p)), 1 for k_v = 4 k_p.

    Parameters
    ----------
    state : ndarray, shape (9,)  [r_s, v_s, a_s], updated in place  [m, m/s, m/s^2]
    r_r : ndarray, shape (3,)  reference position [m]
    dt : float  [s]
    acc_max, vel_max : float  [m/s^2], [m/s]  (inf: no limit)
    k_p, k_v : float  [1/s]

    Returns
    -------
    ndarray, shape (9,)  the (r_s, v_s, a_s) to fly now (before the advance)
    """
    out = np.empty(9)
    e = np.empty(3)
    for k in range(3):
        e[k] = r_r[k] - state[k]
    ne = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    corr = k_p * ne
    if math.isfinite(acc_max):
        corr = min(corr, math.sqrt(2.0 * BRAKING_FRACTION * acc_max * ne))
    vd = np.empty(3)
    for k in range(3):
        vd[k] = corr * e[k] / ne if ne > 0.0 else 0.0
    nv = math.sqrt(vd[0] * vd[0] + vd[1] * vd[1] + vd[2] * vd[2])
    if nv > vel_max:
        for k in range(3):
            vd[k] *= vel_max / nv
    a = np.empty(3)
    for k in range(3):
        a[k] = k_v * (vd[k] - state[3 + k])
    na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    if na > acc_max:
        for k in range(3):
            a[k] *= acc_max / na
    for k in range(3):
        out[k] = state[k]
        out[3 + k] = state[3 + k]
        out[6 + k] = a[k]
        state[k] += state[3 + k] * dt + 0.5 * a[k] * dt * dt
        state[3 + k] += a[k] * dt
        state[6 + k] = a[k]
    return out


# --------------------------------------------------------------------------- control law
@njit(cache=True)
def sdc_force_kernel(i, r_i, v_i, r_l, v_l, ref_s, iota_i, c):
    """u_i [N] and the slot error δ_i [m] of the SDC law for vehicle i (0 or 1).

    ``ref_s`` (9,) is the governor's (r_s, v_s, a_s); ``iota_i`` (3,) the integral term
    [m/s^2]; r_l, v_l the (predicted) load state. See the module docstring for the law.
    """
    hm = c[_C_HALF_M]
    n0, n1, n2 = c[_C_N], c[_C_N + 1], c[_C_N + 2]
    na = n0 * ref_s[6] + n1 * ref_s[7] + n2 * ref_s[8]  # n·a_s
    s = c[_C_LEAD_S] * na  # + ℓ: the quasi-static lag is not a swing to damp
    sd = 0.0
    for k in range(3):
        s += c[_C_N + k] * (r_l[k] - r_i[k] - c[_C_CBAR + 3 * i + k])
        sd += c[_C_N + k] * (v_l[k] - v_i[k])
    delta = np.empty(3)
    eps = np.empty(3)
    for k in range(3):
        delta[k] = ref_s[k] + c[_C_DBAR + 3 * i + k] + c[_C_LEAD_R] * na * c[_C_N + k] - r_i[k]
        eps[k] = ref_s[3 + k] - v_i[k]
    sw = c[_C_KS] * sd + c[_C_KQ] * s
    u = np.empty(3)
    for p in range(3):
        a = ref_s[6 + p] + iota_i[p] + sw * c[_C_N + p]
        for q in range(3):
            a += c[_C_KP + 3 * p + q] * delta[q] + c[_C_KD + 3 * p + q] * eps[q]
        u[p] = c[_C_UBAR + 3 * i + p] + hm * a
    return u, delta


def sdc_force_reference(design: SDCDesign, i: int, r_i, v_i, r_l, v_l, ref_s, iota_i):
    """Readable numpy transcription of the SDC law (tests hold the kernel equal to it)."""
    g, trim = design.gains, design.trim
    n = design.frame[:, 0]
    r_s, v_s, a_s = ref_s[0:3], ref_s[3:6], ref_s[6:9]
    lead = g.lead * (design.h / G0) * (n @ a_s)  # ℓ: the load trails by ℓ at constant a_s
    delta = r_s + trim.d_bar[i] + (design.ml / design.M) * lead * n - r_i
    eps = v_s - v_i
    s = n @ (r_l - r_i - trim.c_bar[i]) + lead
    s_dot = n @ (v_l - v_i)
    a = a_s + design.K_p @ delta + design.K_d @ eps + iota_i + (g.k_swing * s_dot + g.k_swing_p * s) * n
    return trim.u_bar[i] + 0.5 * design.M * a, delta


@njit(cache=True)
def sdc_step_kernel(r_own, v_own, r_load, v_load, ref_s, iota, dt, tau_own, tau_load, c):
    """Both vehicles' u (2, 3) [N] from their views; advances the integrals ``iota`` in place.

    Row i of r_own, v_own is vehicle i's own state and of r_load, v_load the load's state in
    vehicle i's view; each is predicted forward by its delay (tau_own, tau_load [s]) with its
    velocity. The integral is forward Euler, clamped in norm to the integral limit.
    """
    u = np.empty((2, 3))
    ri = np.empty(3)
    rl = np.empty(3)
    lim = c[_C_ILIM]
    for i in range(2):
        for k in range(3):
            ri[k] = r_own[i, k] + tau_own * v_own[i, k]
            rl[k] = r_load[i, k] + tau_load * v_load[i, k]
        ui, delta = sdc_force_kernel(i, ri, v_own[i], rl, v_load[i], ref_s, iota[i], c)
        u[i] = ui
        nrm = 0.0
        for p in range(3):
            acc = 0.0
            for q in range(3):
                acc += c[_C_KI + 3 * p + q] * delta[q]
            iota[i, p] += dt * acc
            nrm += iota[i, p] * iota[i, p]
        nrm = math.sqrt(nrm)
        if nrm > lim:
            for p in range(3):
                iota[i, p] *= lim / nrm if nrm > 0.0 else 0.0
    return u


# --------------------------------------------------------------------------- controller object
class SwingDampingController:
    """The SDC as a 100 Hz cooperative layer: ``update(t, views, ref) -> [ThrustSetpoint] * 2``.

    Vehicle i uses its own state and the load's from its own view (the other vehicle's state is
    not needed). The governor depends on the reference only, so both vehicles run identical
    copies; it is run once.

    Parameters
    ----------
    scenario : Scenario  the design scenario (trim, masses, gains ``scenario.sdc``)
    gains : ImprovedGains, optional  override ``scenario.sdc``
    link : LinkParams, optional  what the views' delay is (default ``scenario.link``); with
        ``gains.predict`` the load's state (and in 'uniform' mode the own state too) is predicted
        forward by ``link.delay`` with its velocity
    kz_scale : float, optional  override ``scenario.gains.kz_scale``
    """

    def __init__(self, scenario: Scenario, gains: ImprovedGains | None = None,
                 link: LinkParams | None = None, kz_scale: float | None = None):
        self.scenario = scenario
        self.design = SDCDesign.from_scenario(scenario, gains, kz_scale)
        link = scenario.link if link is None else link
        g = self.design.gains
        self.tau_load = float(link.delay) if g.predict else 0.0
        self.tau_own = self.tau_load if link.mode == "uniform" else 0.0
        self.dt_nominal = float(scenario.sim.controller_dt)
        self.reset()

    def reset(self) -> None:
        self.iota = np.zeros((2, 3))  # integral terms [m/s^2]
        self.gov = np.zeros(9)  # governor state (r_s, v_s, a_s)
        self._t_prev = None
        self.ref_s = np.zeros(9)  # what was flown at the last update
        self.alpha = np.zeros((2, 3))  # recorded by the loops; the SDC has no α

    def update(self, t: float, views: Sequence[FormationView], ref: ReferenceSample) -> list[ThrustSetpoint]:
        g = self.design.gains
        r_r = np.ascontiguousarray(ref.r, dtype=float)
        if self._t_prev is None:
            dt = self.dt_nominal
            self.gov[0:3] = r_r  # start on the reference, at rest
        else:
            dt = float(t - self._t_prev)
            if not dt > 0.0:
                raise ValueError(f"t = {t!r} does not advance past the previous update at {self._t_prev!r}")
        self._t_prev = float(t)
        ref_s = governor_step(self.gov, r_r, dt, g.acc_max, g.vel_max, g.gov_k_p, g.gov_k_v)
        self.ref_s = ref_s
        r_own = np.array([v.r_vehicles[i] for i, v in enumerate(views[:2])], dtype=float)
        v_own = np.array([v.v_vehicles[i] for i, v in enumerate(views[:2])], dtype=float)
        r_load = np.array([v.r_load for v in views[:2]], dtype=float)
        v_load = np.array([v.v_load for v in views[:2]], dtype=float)
        u = sdc_step_kernel(r_own, v_own, r_load, v_load, ref_s, self.iota, dt, self.tau_own,
                            self.tau_load, self.design.consts)
        out = [ThrustSetpoint(force=u[i].copy(), yaw=0.0) for i in range(2)]
        return out
