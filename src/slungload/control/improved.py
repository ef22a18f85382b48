"""The swing-damping cooperative controller (SDC): an improved cooperative layer beside the CTC.

Not in the paper. Derived in docs/improved-controller.md from what the closed-loop analysis of
the CTC (31)-(38) shows (docs/reproduction.md): in the coupled loop the CoG has almost no
position stiffness, the out-of-plane swing is nearly undamped, the cancellation of the stiff
cable force from link-delayed positions destabilises the loop, and there is no integral action.

Per vehicle i, from its own view (own state fresh, the load's state on board or over the link), with the
formation frame F = [n, b, e_z] (n normal to the trim cable plane: the swing direction)::

    reference (r_s, v_s, a_s): the reference sample as given (any kind; the SDC never reshapes it),
              j_s, p_s: its jerk and snap over the last controller periods (backward differences)
    lead      ℓ = λ (h/g) n·a_s,  ℓ̇ = λ (h/g) n·j_s,  ℓ̈ = λ (h/g) n·p_s    the load trails its suspension by ℓ
    slot      δ_i = r_s + d̄_i + ℓ n - r_i,   ε_i = v_s + ℓ̇ n - v_i
    swing     s_i = n·(r_l - r_i - c̄_i) + ℓ,  ṡ_i = n·(v_l - v_i) + ℓ̇
    integral  ι̇_i = K_i δ_i,   |ι_i| <= integral_limit
    a_i = a_s + ℓ̈ n + K_p δ_i + K_d ε_i + ι_i + (k_s ṡ_i + k_q s_i) n
    u_i = ū_i + (M/N) a_i                                   (ThrustSetpoint, as the CTC's u_i)

K_p, K_d, K_i are diagonal in F (``sdc.k_p`` etc., scaled by ``gains.kz_scale``). ū_i, d̄_i, c̄_i
are the formation's trim (Lemma 1 for two vehicles); h is the load's depth below the line
through the vehicles; M/N is the mass each vehicle moves when the formation moves rigidly (its
own and its share of the load's).

N vehicles. The law is per vehicle (vehicle i needs only its own state and the load's), so it
holds for any N once n is read as what it is: the direction in which the load moves relative
to the vehicles without stretching a cable (to first order: ĉ_j·n = 0 for every cable j), the
swing. For two vehicles, and for any slots on one line through the load, that is the normal of
the cables' plane, as above. Slots that span the plane (a triangle, a square, ...) leave no such
direction: the cables hold the load against the vehicles in every direction, as the cable plane
does for two vehicles along b. So there the swing terms (k_s, k_q, the lead) are absent and
every horizontal axis takes the in-plane gains (b's): F = [north, east, down], K_p, K_d, K_i
diag(k_b, k_b, k_z). For two vehicles nothing changes (tests/test_control_improved.py).

Why each term: the trim force is fed forward, never the stiff cable force computed from
(delayed) positions; the slot gains give the CoG real position stiffness (in the cable plane the
load follows the vehicles rigidly), across the plane as stiff as PX4's own loops against a slow
force such as turbulence's (``analysis.placement.slow_force_stiffness``); k_s moves the suspension points
with the load's swing rate, the pivot acceleration that damps a pendulum (at a fixed CoG the
swing-rate gain is k_s + (m_l/M) k_d along n, because the slot's velocity term moves the
suspension with the swing too, so k_s itself may be negative when that term is stiff); k_q with
K_p places the swing and CoG poles together (exact pole placement,
``slungload.analysis.placement.place_sdc_gains``); the integral removes the thrust bias of the real
rotors and, with K_p, a slow force (turbulence); the lead places the suspension points where the
pendulum needs them for the load to follow the reference (the load is the flat output:
x_p = x_l + (h/g) ẍ_l along n; ℓ̈ completes its feed-forward, the acceleration the suspension
points need to build the lead, without which the slot loop lags it). How fast the reference
accelerates across the cable plane is the reference's business, not the controller's: a load
accelerating at a hangs at atan(a/g) from the vertical whatever the controller does. The
reference governor below (which this law once applied to every reference it was given) is a
reference generator now, ``reference.kind = "sdc-governor"`` (control/shaping.py), that any
controller can fly. When the load's state arrives ``link.delay`` late (it is sent
over the link, ``sensors.payload_source = "link"``, or the whole view is late, ``link.mode =
"uniform"``) it is predicted forward with its velocity; sensed on board in 'peers' mode it is
fresh and used as it is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit

from slungload.control.interfaces import FormationView, ReferenceSample, ThrustSetpoint
from slungload.model.geometry import trim_for
from slungload.scenario.spec import G0, ImprovedGains, LinkParams, Scenario

BRAKING_FRACTION = 0.7  # the governor brakes at this fraction of acc_max: margin for its lags
RESYNC_DISTANCE = 0.05  # [m] a governor that fell behind follows the reference exactly again once
#                         this close to it, with the reference inside the budgets

# Packed layout of SDCDesign.consts: a header, then one block per vehicle
_C_SHARE = 0  # M/N [kg]: the mass each vehicle moves when the formation moves rigidly
_C_LEAD = 1  # λ h/g [s^2]
_C_KS, _C_KQ = 2, 3  # k_s [1/s], k_q [1/s^2]
_C_ILIM = 4  # integral limit [m/s^2]
_C_N = 5  # n (3)
_C_KP, _C_KD, _C_KI = 8, 17, 26  # 3x3 NED gain matrices, row-major (9 each)
_C_FRAME = 35  # F, row-major (9)
_C_ACC, _C_VEL, _C_JERK = 44, 47, 50  # governor budgets along n, b, e_z (3 each)
_C_GKP, _C_GKV = 53, 54  # governor gains [1/s]
_C_NV = 55  # N
# sdc-dob's disturbance observers (_observe_load_into, _observe_share_into); every bandwidth 0: none (the SDC)
_C_DOB = 56  # the share observer's bandwidths λ along n, b, e_z [rad/s] (3)
_C_DOB_M, _C_DOB_ML = 59, 60  # m [kg] and m_l/N [kg]: the masses of a vehicle's share of the momentum
_C_LOB, _C_LFF = 61, 62  # the load observer's bandwidth λ_l [rad/s] and the fraction β of its lead [-]
_C_LOAD_M, _C_GH = 63, 64  # m_l [kg] and g/h [1/s^2] (the pendulum's restoring pull per metre and kg)
_C_DOB_TAU = 65  # the flight stack's lag the share observer models [s]
_C_DOB_SLEW = 66  # the fastest change of the horizontal thrust it models, |ū_z| ω_max [N/s]
_C_HEAD = 67  # vehicle i's block starts at _C_HEAD + _V_SIZE i:
_V_DBAR, _V_CBAR, _V_UBAR, _V_SIZE = 0, 3, 6, 9  # d̄_i (3), c̄_i (3), ū_i (3)


def _vehicle(i: int) -> int:
    """Start of vehicle i's block in the consts."""
    return _C_HEAD + _V_SIZE * i


def swing_normal(trim) -> np.ndarray | None:
    """n: the direction the load moves relative to the vehicles without stretching a cable, or None.

    To first order those are the w with ĉ̄_j·w = 0 for every cable j. Two vehicles (or any
    slots on one line through the load): the line along n = ĉ̄_1 × ĉ̄_k normalised (k the cable
    least parallel to the first; k = 2 for two vehicles), normal to the cables' plane. Slots
    that span the plane: None (the cables hold the load in every direction).
    """
    c = np.asarray(trim.c_bar, dtype=float)
    cross = [np.cross(c[0], c[k]) for k in range(1, c.shape[0])]
    k = int(np.argmax([np.linalg.norm(x) for x in cross]))
    n = cross[k] / np.linalg.norm(cross[k])
    scale = np.linalg.norm(c, axis=1).max()
    if np.max(np.abs(c @ n)) > 1e-9 * scale:  # some cable leaves the plane: no swing direction
        return None
    return n


def formation_frame(trim) -> tuple[np.ndarray, float]:
    """F = [n, b, e_z] (columns) and the load's depth h below the vehicles at trim [m].

    With a swing direction (:func:`swing_normal`; two vehicles): n normal to the cables' plane,
    b = e_z × n (horizontal, in that plane), e_z = NED down, h the load's distance from the line
    through the vehicles. Without one (slots spanning the plane): F = [north, east, down] and h
    the load's mean depth below the vehicles.
    """
    ez = np.array([0.0, 0.0, 1.0])
    n = swing_normal(trim)
    if n is None:
        return np.eye(3), float(np.mean(np.asarray(trim.c_bar)[:, 2]))
    b = np.cross(ez, n)
    b /= np.linalg.norm(b)
    far = int(np.argmax(np.linalg.norm(trim.d_bar[1:, :2] - trim.d_bar[0, :2], axis=1))) + 1
    axis = trim.d_bar[0] - trim.d_bar[far]
    axis /= np.linalg.norm(axis)
    c = trim.c_bar[0]
    h = float(np.linalg.norm(c - (c @ axis) * axis))
    return np.column_stack([n, b, ez]), h


@dataclass(frozen=True)
class SDCDesign:
    """Constants of the SDC law, computed once from the design scenario and gains."""

    m: float  # vehicle mass [kg]
    ml: float  # load mass [kg]
    M: float  # N m + m_l [kg]
    trim: object  # geometry.trim_for(scenario)
    frame: np.ndarray  # (3, 3) columns n, b, e_z
    h: float  # load depth below the vehicles' line [m]
    gains: ImprovedGains
    kz_scale: float
    K_p: np.ndarray  # (3, 3) NED [1/s^2], kz_scale included
    K_d: np.ndarray  # (3, 3) [1/s]
    K_i: np.ndarray  # (3, 3) [1/s^3]
    consts: np.ndarray  # packed for the kernel
    swing: bool = True  # the formation has a swing direction n (see the module docstring)
    dob: object = None  # ObserverGains of sdc-dob's disturbance observers, None: none (the SDC)

    @property
    def n_vehicles(self) -> int:
        return int(self.consts[_C_NV])

    @classmethod
    def from_scenario(cls, sc: Scenario, gains: ImprovedGains | None = None,
                      kz_scale: float | None = None, dob=None) -> "SDCDesign":
        """``dob``: ObserverGains, sdc-dob's disturbance observers (``scenario.dob``); None: none, the SDC."""
        g = gains if gains is not None else sc.sdc
        s = sc.gains.kz_scale if kz_scale is None else float(kz_scale)
        trim = trim_for(sc)
        nv = sc.n_vehicles
        m, ml = sc.vehicle.mass, sc.payload.mass
        M = nv * m + ml
        swing = swing_normal(trim) is not None
        F, h = formation_frame(trim)
        # without a swing direction every horizontal axis is an in-plane (b) axis, no swing terms
        k_p, k_d, k_i = ((np.asarray(k) if swing else np.array([k[1], k[1], k[2]])) for k in (g.k_p, g.k_d, g.k_i))
        Kp = s * F @ np.diag(k_p) @ F.T
        Kd = s * F @ np.diag(k_d) @ F.T
        Ki = s * F @ np.diag(k_i) @ F.T
        c = np.zeros(_vehicle(nv))
        c[_C_SHARE] = M / nv
        c[_C_LEAD] = g.lead * h / G0 if swing else 0.0
        c[_C_KS], c[_C_KQ] = (g.k_swing, g.k_swing_p) if swing else (0.0, 0.0)
        c[_C_ILIM] = g.integral_limit
        c[_C_N:_C_N + 3] = F[:, 0]
        c[_C_KP:_C_KP + 9] = Kp.reshape(-1)
        c[_C_KD:_C_KD + 9] = Kd.reshape(-1)
        c[_C_KI:_C_KI + 9] = Ki.reshape(-1)
        c[_C_FRAME:_C_FRAME + 9] = F.reshape(-1)
        c[_C_ACC:_C_ACC + 3], c[_C_VEL:_C_VEL + 3], c[_C_JERK:_C_JERK + 3] = g.acc_max, g.vel_max, g.jerk_max
        c[_C_GKP], c[_C_GKV] = g.gov_k_p, g.gov_k_v
        c[_C_NV] = nv
        if dob is not None:
            c[_C_DOB:_C_DOB + 3] = dob.bandwidth
            if swing:  # the load observer needs the pendulum across the plane
                c[_C_LOB], c[_C_LFF] = dob.load_bandwidth, dob.load_lead
        c[_C_DOB_M], c[_C_DOB_ML] = m, ml / nv
        c[_C_LOAD_M], c[_C_GH] = ml, G0 / h
        c[_C_DOB_TAU] = dob.command_lag if dob is not None else 1.0
        c[_C_DOB_SLEW] = float(np.mean(np.abs(trim.u_bar[:, 2]))) * math.radians(
            min(sc.px4.MC_ROLLRATE_MAX, sc.px4.MC_PITCHRATE_MAX))
        for i in range(nv):
            o = _vehicle(i)
            c[o + _V_DBAR:o + _V_DBAR + 3] = trim.d_bar[i]
            c[o + _V_CBAR:o + _V_CBAR + 3] = trim.c_bar[i]
            c[o + _V_UBAR:o + _V_UBAR + 3] = trim.u_bar[i]
        c.setflags(write=False)
        return cls(m=m, ml=ml, M=M, trim=trim, frame=F, h=h, gains=g, kz_scale=s,
                   K_p=Kp, K_d=Kd, K_i=Ki, consts=c, swing=swing, dob=dob)


# --------------------------------------------------------------------------- governor
# The compiled pieces below are allocation-free (scalars, tuples and caller-provided arrays) and
# the small ones inline="always": numba's reference counting on a call with array arguments and
# a dozen small heap arrays per update cost more than the arithmetic of the law. The public
# kernels (governor_step, sdc_force_kernel, sdc_step_kernel, sdc_update_kernel) allocate their
# outputs and call the same pieces; every operation is the one of the array version it
# replaced, in the same order, so the results are the same bits (tests/test_control_improved.py
# holds them to an uncompiled copy of that version).
@njit(cache=True, inline="always")
def _budget_ratio(x0, x1, x2, c, o, scale):
    """max_k |x_k| / (c[o + k] scale): above 1 the vector breaks the box budget c[o:o+3] scale
    (an inf limit never binds; scale 1 leaves the limits' bits unchanged)."""
    s = 0.0
    s = max(s, abs(x0) / (c[o] * scale))
    s = max(s, abs(x1) / (c[o + 1] * scale))
    s = max(s, abs(x2) / (c[o + 2] * scale))
    return s


@njit(cache=True, inline="always")
def _in_frame(c, x0, x1, x2):
    """F^T x: the NED vector x along n, b, e_z (F row-major at c[_C_FRAME:])."""
    f = _C_FRAME
    return (0.0 + c[f] * x0 + c[f + 3] * x1 + c[f + 6] * x2,
            0.0 + c[f + 1] * x0 + c[f + 4] * x1 + c[f + 7] * x2,
            0.0 + c[f + 2] * x0 + c[f + 5] * x1 + c[f + 8] * x2)


@njit(cache=True, inline="always")
def _from_frame(c, k, y0, y1, y2):
    """Component k of F y: NED from the formation frame."""
    f = _C_FRAME + 3 * k
    return y0 * c[f] + y1 * c[f + 1] + y2 * c[f + 2]


@njit(cache=True, inline="always")
def _governor_into(state, ref, dt, c, out):
    """:func:`governor_step` with the frame, budgets and gains read from the packed constants
    ``c`` and the reference rows ref (3, 3) = r_r, v_r, a_r; writes (r_s, v_s, a_s, j_s) to
    ``out`` (12,)."""
    # everything in F
    e0, e1, e2 = _in_frame(c, ref[0, 0] - state[0], ref[0, 1] - state[1], ref[0, 2] - state[2])
    v0, v1, v2 = _in_frame(c, state[3], state[4], state[5])
    b0, b1, b2 = _in_frame(c, state[6], state[7], state[8])  # a_s of the last step
    vr0, vr1, vr2 = _in_frame(c, ref[1, 0], ref[1, 1], ref[1, 2])
    ar0, ar1, ar2 = _in_frame(c, ref[2, 0], ref[2, 1], ref[2, 2])
    ne = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    synced = state[9] > 0.5
    if not synced and ne < RESYNC_DISTANCE and _budget_ratio(vr0, vr1, vr2, c, _C_VEL, 1.0) <= 1.0 \
            and _budget_ratio(ar0, ar1, ar2, c, _C_ACC, 1.0) <= 1.0:
        synced = True
    if synced:
        vd0, vd1, vd2 = vr0, vr1, vr2
    else:
        vd0, vd1, vd2 = 0.0, 0.0, 0.0
    if ne > 0.0:
        u0, u1, u2 = e0 / ne, e1 / ne, e2 / ne
        corr = c[_C_GKP] * ne
        nb = _budget_ratio(u0, u1, u2, c, _C_ACC, 1.0)
        if nb > 0.0:
            corr = min(corr, math.sqrt(2.0 * BRAKING_FRACTION * ne / nb))
        vd0, vd1, vd2 = vd0 + corr * u0, vd1 + corr * u1, vd2 + corr * u2
    nv = _budget_ratio(vd0, vd1, vd2, c, _C_VEL, 1.0)
    if nv > 1.0:
        vd0, vd1, vd2 = vd0 / nv, vd1 / nv, vd2 / nv
    k_v = c[_C_GKV]
    a0, a1, a2 = k_v * (vd0 - v0), k_v * (vd1 - v1), k_v * (vd2 - v2)
    if synced:
        a0, a1, a2 = a0 + ar0, a1 + ar1, a2 + ar2
    na = _budget_ratio(a0, a1, a2, c, _C_ACC, 1.0)
    if na > 1.0:
        a0, a1, a2 = a0 / na, a1 / na, a2 / na
    da0, da1, da2 = a0 - b0, a1 - b1, a2 - b2
    nj = _budget_ratio(da0, da1, da2, c, _C_JERK, dt)
    if nj > 1.0:
        da0, da1, da2 = da0 / nj, da1 / nj, da2 / nj
    if na > 1.0 + 1e-9 or nv > 1.0 + 1e-9 or nj > 1.0 + 1e-9:
        synced = False  # it cannot follow: from now on it chases
    state[9] = 1.0 if synced else 0.0
    for k in range(3):
        acc = _from_frame(c, k, b0, b1, b2)
        dak = _from_frame(c, k, da0, da1, da2)
        acc += dak
        out[k] = state[k]
        out[3 + k] = state[3 + k]
        out[6 + k] = acc
        out[9 + k] = dak / dt
        state[k] += state[3 + k] * dt + 0.5 * acc * dt * dt
        state[3 + k] += acc * dt
        state[6 + k] = acc


@njit(cache=True)
def governor_step(state, r_r, v_r, a_r, dt, frame, acc_max, vel_max, jerk_max, k_p, k_v):
    """One step of the reference governor: (r_s, v_s, a_s) follows the reference within budgets.

    Budgets are boxes in the formation frame F (columns n, b, e_z): |a_k| <= acc_max_k,
    |v_k| <= vel_max_k, |ȧ_k| <= jerk_max_k, the tightest across the cable plane (n), where the
    load swings. A vector that breaks a box is scaled down whole (its direction is kept). With
    e = r_r - r_s and A the acceleration budget along ê (the largest multiple of ê in the box),

        v_d = [v_r] + ê min(k_p |e|, sqrt(2 A_b |e|)),   A_b = BRAKING_FRACTION A

    (a braking curve: the governor can stop on a reference that stops), scaled into the speed
    box; the wanted acceleration [a_r] + k_v (v_d - v_s) is scaled into the acceleration box and
    a_s moves towards it at most at the jerk budget; then r_s, v_s advance by dt.

    The bracketed feed-forward is on while the governor is *in sync*: a reference that starts
    on the governor and stays inside the budgets passes unchanged (e = 0, v_d = v_r, a_s = a_r).
    The first step that breaks a budget ends the sync, and the governor chases the reference's
    position without its velocity and acceleration (they say where the reference goes, not what
    a governor behind it can do: fed forward, the quintic's braking makes it brake early and
    overshoot) until it is within RESYNC_DISTANCE of a reference that is inside the budgets.
    Near the reference the error obeys ë = -k_v (ė + k_p e): damping sqrt(k_v / (4 k_p)).

    Parameters
    ----------
    state : ndarray, shape (10,)  [r_s, v_s, a_s (NED), in sync (1) or not (0)], updated in place
    r_r, v_r, a_r : ndarray, shape (3,)  reference sample, NED  [m, m/s, m/s^2]
    dt : float  [s]
    frame : ndarray, shape (3, 3)  F, columns n, b, e_z
    acc_max, vel_max, jerk_max : ndarray, shape (3,)  budgets along n, b, e_z (inf: none)
    k_p, k_v : float  [1/s]

    Returns
    -------
    ndarray, shape (12,)  (r_s, v_s, a_s, j_s) NED to fly now, j_s = ȧ_s  [m, m/s, m/s^2, m/s^3]
    """
    c = np.zeros(_C_HEAD)  # the arguments in the packed layout the compiled update reads (no vehicles)
    ref = np.empty((3, 3))
    for k in range(3):
        for p in range(3):
            c[_C_FRAME + 3 * k + p] = frame[k, p]
        c[_C_ACC + k], c[_C_VEL + k], c[_C_JERK + k] = acc_max[k], vel_max[k], jerk_max[k]
        ref[0, k], ref[1, k], ref[2, k] = r_r[k], v_r[k], a_r[k]
    c[_C_GKP], c[_C_GKV] = k_p, k_v
    out = np.empty(12)
    _governor_into(state, ref, dt, c, out)
    return out


# --------------------------------------------------------------------------- control law
@njit(cache=True, inline="always")
def _law_row(c, p, a, d0, d1, d2, e0, e1, e2):
    """a + (K_p δ)_p + (K_d ε)_p, summed term by term over q = 0, 1, 2."""
    kp, kd = _C_KP + 3 * p, _C_KD + 3 * p
    a += c[kp] * d0 + c[kd] * e0
    a += c[kp + 1] * d1 + c[kd + 1] * e1
    a += c[kp + 2] * d2 + c[kd + 2] * e2
    return a


@njit(cache=True, inline="always")
def _sdc_force(i, r_i, v_i, r_l, v_l, ref_s, iota_i, c, lead_w, lead_w_dot):
    """:func:`sdc_force_kernel` returning the tuple (u_i (3), δ_i (3)); the vectors r_i, v_i,
    r_l, v_l, iota_i may be arrays or 3-tuples. ``lead_w``, ``lead_w_dot`` [m, m/s]: sdc-dob's
    lead for the load's external force (:func:`_observe_load_into`), added to ℓ, ℓ̇ (0: the SDC)."""
    hm = c[_C_SHARE]
    na = 0.0
    nj = 0.0
    ns = 0.0
    for k in range(3):
        na += c[_C_N + k] * ref_s[6 + k]
        nj += c[_C_N + k] * ref_s[9 + k]
        ns += c[_C_N + k] * ref_s[12 + k]
    lead = c[_C_LEAD] * na + lead_w  # ℓ
    lead_dot = c[_C_LEAD] * nj + lead_w_dot  # ℓ̇
    lead_dd = c[_C_LEAD] * ns  # ℓ̈
    s = lead
    sd = lead_dot
    cb = _C_HEAD + _V_SIZE * i + _V_CBAR
    s += c[_C_N] * (r_l[0] - r_i[0] - c[cb])
    sd += c[_C_N] * (v_l[0] - v_i[0])
    s += c[_C_N + 1] * (r_l[1] - r_i[1] - c[cb + 1])
    sd += c[_C_N + 1] * (v_l[1] - v_i[1])
    s += c[_C_N + 2] * (r_l[2] - r_i[2] - c[cb + 2])
    sd += c[_C_N + 2] * (v_l[2] - v_i[2])
    db = _C_HEAD + _V_SIZE * i + _V_DBAR
    d0 = ref_s[0] + c[db] + lead * c[_C_N] - r_i[0]  # δ_i
    d1 = ref_s[1] + c[db + 1] + lead * c[_C_N + 1] - r_i[1]
    d2 = ref_s[2] + c[db + 2] + lead * c[_C_N + 2] - r_i[2]
    e0 = ref_s[3] + lead_dot * c[_C_N] - v_i[0]  # ε_i
    e1 = ref_s[4] + lead_dot * c[_C_N + 1] - v_i[1]
    e2 = ref_s[5] + lead_dot * c[_C_N + 2] - v_i[2]
    sw = c[_C_KS] * sd + c[_C_KQ] * s + lead_dd
    ub = _C_HEAD + _V_SIZE * i + _V_UBAR
    u0 = c[ub] + hm * _law_row(c, 0, ref_s[6] + iota_i[0] + sw * c[_C_N], d0, d1, d2, e0, e1, e2)
    u1 = c[ub + 1] + hm * _law_row(c, 1, ref_s[7] + iota_i[1] + sw * c[_C_N + 1], d0, d1, d2, e0, e1, e2)
    u2 = c[ub + 2] + hm * _law_row(c, 2, ref_s[8] + iota_i[2] + sw * c[_C_N + 2], d0, d1, d2, e0, e1, e2)
    return (u0, u1, u2), (d0, d1, d2)


@njit(cache=True)
def sdc_force_kernel(i, r_i, v_i, r_l, v_l, ref_s, iota_i, c):
    """u_i [N] and the slot error δ_i [m] of the SDC law for vehicle i (0 .. N-1).

    ``ref_s`` (15,) is the reference's (r_s, v_s, a_s, j_s, p_s); ``iota_i`` (3,) the integral term
    [m/s^2]; r_l, v_l the (predicted) load state. See the module docstring for the law.
    """
    u, delta = _sdc_force(i, r_i, v_i, r_l, v_l, ref_s, iota_i, c, 0.0, 0.0)
    return np.array(u), np.array(delta)


def sdc_force_reference(design: SDCDesign, i: int, r_i, v_i, r_l, v_l, ref_s, iota_i):
    """Readable numpy transcription of the SDC law (tests hold the kernel equal to it)."""
    g, trim = design.gains, design.trim
    n = design.frame[:, 0]
    on = 1.0 if design.swing else 0.0  # no swing direction: no swing terms (module docstring)
    r_s, v_s, a_s, j_s, p_s = ref_s[0:3], ref_s[3:6], ref_s[6:9], ref_s[9:12], ref_s[12:15]
    lead = on * g.lead * (design.h / G0) * (n @ a_s)  # ℓ: the load trails its suspension by ℓ
    lead_dot = on * g.lead * (design.h / G0) * (n @ j_s)
    lead_dd = on * g.lead * (design.h / G0) * (n @ p_s)
    delta = r_s + trim.d_bar[i] + lead * n - r_i
    eps = v_s + lead_dot * n - v_i
    s = n @ (r_l - r_i - trim.c_bar[i]) + lead
    s_dot = n @ (v_l - v_i) + lead_dot
    a = a_s + design.K_p @ delta + design.K_d @ eps + iota_i + on * (g.k_swing * s_dot + g.k_swing_p * s + lead_dd) * n
    return trim.u_bar[i] + (design.M / design.n_vehicles) * a, delta


@njit(cache=True, inline="always")
def _observe_load_into(i, r_i, r_l, v_l, dt, c, obs):
    """sdc-dob's load observer of vehicle i: its estimate's lead (ℓ_w, ℓ̇_w) [m, m/s]; advances it.

    Across the cable plane (n; formations with a swing direction only). The load's momentum
    along n, p_l = m_l n·v_l, changes as ṗ_l = -m_l (g/h) s_0 + w_l: the cables' restoring pull
    on a load displaced by s_0 = n·(r_l - r_i - c̄_i) across the plane (a pendulum of length h
    about the line through the vehicles, to first order) plus w_l, the external force on the
    load along n (its drag in a gust). The load is the flat output with that force too:
    x_p = x_l + (h/g) (ẍ_l - w_l/m_l), so the estimate joins the SDC's lead,

        ℓ_w = -β (h/g) ŵ_l/m_l,   ℓ̇_w its backward difference over the update,

    which moves the suspension upwind to where it holds the load against the force (β = 1), and
    the swing term regulates about that geometry instead of fighting it. The observer is the first-order one
    of :func:`_observe_share_into` with f = -m_l (g/h) s_0. obs[i, 6:8] = (z_l, ŵ_l [N]).
    """
    cb = _C_HEAD + _V_SIZE * i + _V_CBAR
    ll = c[_C_LOB]
    pl = 0.0
    s0 = 0.0
    for k in range(3):
        pl += c[_C_N + k] * v_l[k]
        s0 += c[_C_N + k] * (r_l[k] - r_i[k] - c[cb + k])
    pl *= c[_C_LOAD_M]  # m_l n·v_l
    if math.isnan(obs[i, 6]):  # the first update: a zero estimate
        obs[i, 6] = -ll * pl
        obs[i, 7] = 0.0
    wl = obs[i, 6] + ll * pl
    k_l = c[_C_LFF] / (c[_C_GH] * c[_C_LOAD_M])  # β h/(g m_l)
    lw = -k_l * wl
    lwd = -k_l * (wl - obs[i, 7]) / dt
    obs[i, 7] = wl
    obs[i, 6] -= dt * ll * (wl - c[_C_LOAD_M] * c[_C_GH] * s0)
    return lw, lwd


@njit(cache=True, inline="always")
def _observe_share_into(i, v_i, v_l, dt, c, obs, u):
    """sdc-dob's share observer of vehicle i: cancel its estimate in u[i], then advance it.

    Vehicle i's share of the formation's momentum, p_i = m v_i + (m_l/N) v_l, changes as
    ṗ_i = f + w_i: the thrust its flight stack delivers beyond the trim thrust, f, plus w_i, the
    external force on it and its share of the load's (the shares of the cable forces cancel, to
    first order along n, exactly in their sum over the vehicles). The stack delivers the command
    Δu = F^T (u_i - ū_i) (u_i as sent, after the cancellation u_i -= F ŵ) with a lag, modelled as
    first order, f' = (Δu - f)/τ (``dob.command_lag``; the linearised loop's flight-stack lag), so
    that the lag is not taken for a disturbance; across (n) and in (b) the plane no faster than
    the thrust vector can tilt, |f'| <= |ū_z| ω_max (ω_max the smaller of MC_ROLLRATE_MAX and
    MC_PITCHRATE_MAX): a command the stack cannot follow (the one-update spikes of a reference's
    snap, fed forward through the lead) is not taken for a disturbance either. The limit is
    not active in the small-signal (linearised) loop. Per axis k of F with bandwidth λ_k (off
    where λ_k = 0)::

        ŵ = z + λ p,   ż = -λ (ŵ + f)   =>   dŵ/dt = λ (w - ŵ)

    the estimate follows w as λ/(s + λ), and a constant force is estimated with an error falling
    by 1 - λ dt per update (forward Euler; f and z advance with the values at the update).
    obs[i, 0:6] = (z (in F), F ŵ (NED) [N]), obs[i, 8:11] = f (in F); obs[i, 0] NaN before the
    first update, which starts z at -λ p (ŵ = 0) and f at 0.
    """
    f = _C_FRAME
    ub = _C_HEAD + _V_SIZE * i + _V_UBAR
    m, ml = c[_C_DOB_M], c[_C_DOB_ML]
    p0, p1, p2 = _in_frame(c, m * v_i[0] + ml * v_l[0], m * v_i[1] + ml * v_l[1], m * v_i[2] + ml * v_l[2])
    l0, l1, l2 = c[_C_DOB], c[_C_DOB + 1], c[_C_DOB + 2]
    if math.isnan(obs[i, 0]):
        obs[i, 0], obs[i, 1], obs[i, 2] = -l0 * p0, -l1 * p1, -l2 * p2
        obs[i, 8], obs[i, 9], obs[i, 10] = 0.0, 0.0, 0.0
    w0, w1, w2 = obs[i, 0] + l0 * p0, obs[i, 1] + l1 * p1, obs[i, 2] + l2 * p2  # ŵ in F
    for k in range(3):
        wk = w0 * c[f + 3 * k] + w1 * c[f + 3 * k + 1] + w2 * c[f + 3 * k + 2]  # (F ŵ)_k
        u[i, k] -= wk
        obs[i, 3 + k] = wk
    d0, d1, d2 = _in_frame(c, u[i, 0] - c[ub], u[i, 1] - c[ub + 1], u[i, 2] - c[ub + 2])
    f0, f1, f2 = obs[i, 8], obs[i, 9], obs[i, 10]  # the delivered thrust, lagged
    obs[i, 0] -= dt * l0 * (w0 + f0)
    obs[i, 1] -= dt * l1 * (w1 + f1)
    obs[i, 2] -= dt * l2 * (w2 + f2)
    r = dt / c[_C_DOB_TAU]
    step = c[_C_DOB_SLEW] * dt  # the most the horizontal thrust can change in one update [N]
    obs[i, 8] = f0 + min(max(r * (d0 - f0), -step), step)
    obs[i, 9] = f1 + min(max(r * (d1 - f1), -step), step)
    obs[i, 10] = f2 + r * (d2 - f2)


@njit(cache=True, inline="always")
def _sdc_step_into(r_own, v_own, r_load, v_load, ref_s, iota, obs, dt, tau_own, tau_load, c, u):
    """:func:`sdc_step_kernel` writing u (N, 3) in place."""
    lim = c[_C_ILIM]
    observe = c[_C_DOB] > 0.0 or c[_C_DOB + 1] > 0.0 or c[_C_DOB + 2] > 0.0 or c[_C_LOB] > 0.0
    for i in range(u.shape[0]):
        ri = (r_own[i, 0] + tau_own * v_own[i, 0], r_own[i, 1] + tau_own * v_own[i, 1],
              r_own[i, 2] + tau_own * v_own[i, 2])
        rl = (r_load[i, 0] + tau_load * v_load[i, 0], r_load[i, 1] + tau_load * v_load[i, 1],
              r_load[i, 2] + tau_load * v_load[i, 2])
        vi = (v_own[i, 0], v_own[i, 1], v_own[i, 2])
        vl = (v_load[i, 0], v_load[i, 1], v_load[i, 2])
        iota_i = (iota[i, 0], iota[i, 1], iota[i, 2])  # read before this step advances it
        lw, lwd = 0.0, 0.0
        if observe:  # sdc-dob: the load's estimated external force joins the lead
            lw, lwd = _observe_load_into(i, ri, rl, vl, dt, c, obs)
        ui, di = _sdc_force(i, ri, vi, rl, vl, ref_s, iota_i, c, lw, lwd)
        d0, d1, d2 = di
        u[i, 0], u[i, 1], u[i, 2] = ui
        if observe:  # and the share's estimated external force is cancelled
            _observe_share_into(i, vi, vl, dt, c, obs, u)
        nrm = 0.0
        for p in range(3):
            ki = _C_KI + 3 * p
            acc = 0.0 + c[ki] * d0 + c[ki + 1] * d1 + c[ki + 2] * d2
            iota[i, p] += dt * acc
            nrm += iota[i, p] * iota[i, p]
        nrm = math.sqrt(nrm)
        if nrm > lim:
            for p in range(3):
                iota[i, p] = iota[i, p] * lim / nrm


@njit(cache=True)
def sdc_step_kernel(r_own, v_own, r_load, v_load, ref_s, iota, obs, dt, tau_own, tau_load, c):
    """Every vehicle's u (N, 3) [N] from its view; advances the integrals ``iota`` (N, 3) and the
    disturbance observers ``obs`` (N, 11) in place.

    Row i of r_own, v_own is vehicle i's own state and of r_load, v_load the load's state in
    vehicle i's view; each is predicted forward by its delay (tau_own, tau_load [s]) with its
    velocity. The integral is forward Euler, clamped in norm to the integral limit. With the
    observers on (consts of ``SDCDesign.from_scenario(..., dob=ObserverGains)``) their estimates act
    on u (:func:`_observe_load_into`, :func:`_observe_share_into`); off, ``obs`` is not read.
    """
    u = np.empty((r_own.shape[0], 3))
    _sdc_step_into(r_own, v_own, r_load, v_load, ref_s, iota, obs, dt, tau_own, tau_load, c, u)
    return u


@njit(cache=True, inline="always")
def _reference_into(state, ref, dt, out):
    """(r_s, v_s, a_s, j_s, p_s) of the reference rows ref (3, 3) = r_r, v_r, a_r into ``out``
    (15,): the sample itself, j_s = (a_r - a_prev)/dt and p_s = (j_s - j_prev)/dt, a_prev and
    j_prev kept in state[6:9] and state[3:6] (updated)."""
    for k in range(3):
        j = (ref[2, k] - state[6 + k]) / dt
        out[k] = ref[0, k]
        out[3 + k] = ref[1, k]
        out[6 + k] = ref[2, k]
        out[9 + k] = j
        out[12 + k] = (j - state[3 + k]) / dt
        state[6 + k] = ref[2, k]
        state[3 + k] = j


@njit(cache=True, inline="always")
def sdc_update_into(gov, ref, dt, views, iota, obs, taus, c, u, ref_s):
    """:func:`sdc_update_kernel` without allocation: writes u (N, 3) [N] and the reference as
    the law uses it, (r_s, v_s, a_s, j_s, p_s) ref_s (15,), into the caller's arrays."""
    _reference_into(gov, ref, dt, ref_s)
    _sdc_step_into(views[0], views[1], views[2], views[3], ref_s, iota, obs, dt, taus[0], taus[1], c, u)


@njit(cache=True)
def sdc_update_kernel(gov, ref, dt, views, iota, obs, taus, c):
    """One 100 Hz update: the reference's jerk over the period, then every vehicle's u (N, 3) [N].

    ref (3, 3): the reference's r, v, a; views (4, N, 3): per vehicle view, its own r and v and
    the load's r and v; taus (2,): the own and the load's prediction horizons [s]. ``gov`` (10,)
    keeps the last a_r in gov[6:9] (the rest is unused since the governor became a reference
    kind); it, ``iota`` and the observers ``obs`` (N, 11) advance in place. Returns (u, ref_s).
    :func:`sdc_update_into` is the same update into caller-provided arrays.
    """
    u = np.empty((views.shape[1], 3))
    ref_s = np.empty(15)
    sdc_update_into(gov, ref, dt, views, iota, obs, taus, c, u, ref_s)
    return u, ref_s


# --------------------------------------------------------------------------- controller object
class SwingDampingController:
    """The SDC as a 100 Hz cooperative layer: ``update(t, views, ref) -> [ThrustSetpoint] * N``.

    Vehicle i uses its own state and the load's from its own view (the other vehicle's state is
    not needed). It flies the reference it is given; to fly the governed reference it used to
    make for itself, name it: ``reference.kind = "sdc-governor"`` (control/shaping.py).

    Parameters
    ----------
    scenario : Scenario  the design scenario (trim, masses, gains ``scenario.sdc``)
    gains : ImprovedGains, optional  override ``scenario.sdc``
    link : LinkParams, optional  the delay the views carry (default ``scenario.link``); with
        ``gains.predict`` the load's state, when it is late (sent over the link,
        ``sensors.payload_source = "link"``, or 'uniform' mode), and in 'uniform' mode the own
        state too, are predicted forward by ``link.delay`` with their velocities
    kz_scale : float, optional  override ``scenario.gains.kz_scale``
    dob : ObserverGains, optional  sdc-dob's disturbance observers (``controller = "sdc-dob"``:
        ``scenario.dob``, :func:`_observe_load_into`, :func:`_observe_share_into`); None: none (the SDC)
    """

    def __init__(self, scenario: Scenario, gains: ImprovedGains | None = None,
                 link: LinkParams | None = None, kz_scale: float | None = None, dob=None):
        self.scenario = scenario
        self.design = SDCDesign.from_scenario(scenario, gains, kz_scale, dob)
        link = scenario.link if link is None else link
        g = self.design.gains
        tau = float(link.delay) if g.predict else 0.0
        uniform = link.mode == "uniform"
        self.tau_load = tau if (uniform or scenario.sensors.payload_source == "link") else 0.0
        self.tau_own = tau if uniform else 0.0
        self.dt_nominal = float(scenario.sim.controller_dt)
        self.reset()

    def reset(self) -> None:
        """Integrals to zero; the jerk estimate and the observers start from the first update."""
        nv = self.design.n_vehicles
        self.iota = np.zeros((nv, 3))  # integral terms [m/s^2]
        self.obs = np.zeros((nv, 11))  # observers: z (in F), F ŵ (NED) [N], z_l, ŵ_l [N], f (in F) [N]
        #                                (_observe_load_into, _observe_share_into)
        self.obs[:, 0] = self.obs[:, 6] = np.nan  # not started (the first update starts each at a zero estimate)
        self.gov = np.zeros(10)  # gov[6:9]: the last reference acceleration (the rest unused)
        self._t_prev = None
        self.ref_s = np.zeros(15)  # (r, v, a, j, p) the law used at the last update (written in place)
        self.alpha = np.zeros((nv, 3))  # recorded by the loops; the SDC has no α
        self._ref = np.zeros((3, 3))  # r_r, v_r, a_r
        self._views = np.zeros((4, nv, 3))  # per vehicle: own r, own v, load r, load v
        self._taus = np.array([self.tau_own, self.tau_load])

    def update(self, t: float, views: Sequence[FormationView], ref: ReferenceSample) -> list[ThrustSetpoint]:
        """Thrust set-points of every vehicle at time t [s]."""
        rb, vb = self._ref, self._views
        rb[0], rb[1], rb[2] = ref.r, ref.v, ref.a
        if self._t_prev is None:
            dt = self.dt_nominal
            self.gov[0:3], self.gov[3:6], self.gov[6:9], self.gov[9] = rb[0], 0.0, rb[2], 1.0  # j_s = p_s = 0 first
        else:
            dt = float(t - self._t_prev)
            if not dt > 0.0:
                raise ValueError(f"t = {t!r} does not advance past the previous update at {self._t_prev!r}")
        self._t_prev = float(t)
        nv = self._views.shape[1]
        for i in range(nv):
            view = views[i]
            vb[0, i], vb[1, i] = view.r_vehicles[i], view.v_vehicles[i]
            vb[2, i], vb[3, i] = view.r_load, view.v_load
        u = np.empty((nv, 3))  # fresh: the set-points keep its rows
        sdc_update_into(self.gov, rb, dt, vb, self.iota, self.obs, self._taus, self.design.consts, u, self.ref_s)
        return [ThrustSetpoint(force=u[i], yaw=0.0) for i in range(nv)]
