"""Shaped references: the SDC's governor and the swing-limited planner, as reference generators.

Both are computed once per segment, before the flight (for a waypoint mission: each time a
segment starts, from rest on one waypoint to rest on the next), and handed to the loops as a
table of (r, v, a) of the reference point sampled at the controller period
(:class:`slungload.control.reference.TabulatedSegment`, the one generic tabulated kind both
engines interpolate). A controller flies them as it flies any reference; none of them changes
its reference.

``reference.kind = "sdc-governor"``
    The ``reference.base`` profile (step, quintic or px4) passed through the SDC's reference
    governor (:func:`slungload.control.improved.governor_step`, budgets ``sdc.acc_max``,
    ``vel_max``, ``jerk_max``, gains ``gov_k_p``, ``gov_k_v``) at the controller period. This is
    what ``controller = "sdc"`` flew before the reference layer was separated from the
    controllers: ``controller = "sdc"`` with ``reference.kind = "sdc-governor"``,
    ``reference.base = K`` reproduces the old SDC on reference K. The governor approaches its
    target along an exponential tail; once within ``GOVERNOR_FINISH`` of it, the segment is
    finished by a quintic from the governor's state to rest on the target over
    ``GOVERNOR_FINISH_TIME`` (so the segment ends, at rest, exactly on the waypoint).

``reference.kind = "swing-limited"``, ``reference.zeta_max_deg`` = ζ_max
    The load's own motion planned as the flat output across the cable plane. For a load on a
    pendulum of depth h below the line through its suspension points (linearised across the
    plane, n the normal of the trim cable plane)

        ẍ_l = (g/h) (x_p - x_l)   so   x_p = x_l + (h/g) ẍ_l,   ζ = atan(ẍ_l / g):

    the swing is set by the load's acceleration alone, and a load that hangs at most ζ_max from
    the vertical accelerates across the plane by at most A = g tan ζ_max (exact at a constant
    acceleration; the fastest rest-to-rest move over D then takes 2 sqrt(D/A),
    :func:`swing_bound_time`). The planner gives the load a snap-limited rest-to-rest profile
    along the segment (:func:`plan_segment`) with

    - acceleration across the plane ≤ A (along the segment A/|n·u|, u its direction), and the
      vehicles' own limits (MPC_ACC_HOR, MPC_XY_CRUISE, the vertical ones) on the whole;
    - snap ≤ S = q (g/h) A_u, q = ``reference.lead_acc_ratio``: the reference point's
      acceleration across the plane is n·u (ẍ_l + (h/g) x_l⁗), so the lead adds at most q A to
      it: the suspension points accelerate by at most (1 + q) A (and never beyond P_max =
      MPC_ACC_HOR or ``reference.lead_acc_max``, which caps S at (g/h)(P_max/|n·u| - A_u));
    - jerk J = A_u / t_j with t_j = sqrt(A_u / S) = sqrt(h / (g q)). With the default q = 1,
      t_j = sqrt(h/g) = 1/ω_p, the pendulum's own time scale: J = A ω_p and S = A ω_p², so the
      planned swing ζ = atan(ẍ/g) never turns faster than a free pendulum swinging at the bound
      (|ζ̇| ≤ ω_p ζ_max, |ζ̈| ≤ ω_p² ζ_max). A larger q is faster (the move costs about 3 t_j
      over the bound) and asks the vehicles for sharper accelerations. The profile is a time-optimal jerk-limited
      S-curve (:class:`~slungload.control.reference.SCurve`, jerk J, acceleration A_u, speed
      MPC_XY_CRUISE) averaged over a sliding window of width t_j (x_l(t) = (1/t_j) ∫ s over
      [t - t_j, t]), and averaged once more over t_j: averaging keeps the bounds on |ẋ|, |ẍ|,
      |x⃛|, |x⁗|; the first makes the jerk a trapezoid and the snap piecewise constant with
      |x⁗| ≤ J/t_j = S (checked; J is lowered if a short move would double it), the second makes
      the snap continuous (the crackle x⁽⁵⁾ piecewise constant), so that the reference point's
      acceleration, which carries (h/g) x⁗, is continuous too. The move takes the S-curve's
      duration plus 2 t_j, about 2 sqrt(D/A) + 3 t_j; the swing rate it asks is |ζ̇| ≈ J/g.

    The reference point is the load's planned path plus the pendulum lead (h/g) n (n·ẍ_l)
    (``reference.pendulum_lead = false``: the load's path itself, for a controller that adds the
    lead itself, as the SDC does with ``sdc.lead = 1``). In the cable plane and vertically the
    load follows the vehicles rigidly, so no lead is added there. Segments with no component
    across the plane fly the S-curve of the PX4 limits, averaged over t_j = MPC_ACC_HOR /
    MPC_JERK_AUTO.

``reference.kind = "swing-optimal"`` (same ``zeta_max_deg``, ``lead_acc_ratio``,
``pendulum_lead``; ``reference.jerk_max`` = J_p)
    The time-optimal plan under the same bounds, found as a linear programme
    (:func:`optimal_segment`). The S-curve above, averaged twice, spends about 3 t_j more than
    the bound; the bounds themselves cost much less. With c = h/g and x the load's path along u:

    - |ẍ| ≤ A_u (the swing bound, and MPC_ACC_HOR), |ẋ| ≤ MPC_XY_CRUISE;
    - the suspension points' acceleration across the plane |ẍ + c x⁗| ≤ P, P = min((1 + q) A_u,
      P_max/|n·u|), P_max = MPC_ACC_HOR unless ``reference.lead_acc_max`` says otherwise (below):
      the bound the averaged S-curve meets (its snap ≤ q (g/h) A_u);
    - when J_p > 0, their jerk |x⃛ + c x⁽⁵⁾| ≤ J_p/|n·u| (what the vehicles' tilt rate follows);
    - rest to rest: x, ẋ, ẍ, x⃛, x⁗ zero at the start, (D, 0, 0, 0, 0) at the end.

    The crackle x⁽⁵⁾ is piecewise constant on a grid of ``OPT_GRID`` equal steps of T/N (so the
    reference point's acceleration is continuous, as with the averaged S-curve); the state at
    each grid point is linear in it (exact integration, ``_advance``), so for a given T the
    bounds at the grid points are a linear feasibility problem (scipy's HiGHS, interior point: the
    dual simplex stalls near the feasibility boundary). T is bisected
    between the bang-bang bound 2 sqrt(D/A_u) (with the speed limit, D/v + v/A_u) and 1.2 times
    the averaged S-curve's duration, to ``OPT_REL_TOL``; at the shortest feasible T the plan
    with the least peak |x⁽⁵⁾| is kept. Between grid points the bounds hold to the interpolation
    error (checked in the tests). The plan takes about 2 sqrt(D/A) plus one transition of the
    swing (≈ 2 sqrt(2 c A / P) for the acceleration's reversal). Segments with no component
    across the plane fly the averaged S-curve of the PX4 limits, as in 'swing-limited'.

``reference.lead_acc_max`` = P_max (both swing planners): the suspension points' acceleration bound
    Above, the suspension points' acceleration across the plane is held to P_max =
    MPC_ACC_HOR = 3 m/s^2 (the default, ``"MPC_ACC_HOR"``). That is a limit of PX4's trajectory
    generator in auto modes, not of the vehicle (PX4's PositionControl applies none): the cooperative controller's a_sp = u_i/m reaches the vehicle as an offboard
    acceleration setpoint, limited only by MPC_TILTMAX_AIR and the thrust limits (MPC_THR_MAX,
    the vertical priority of MPC_THR_XY_MARG). The planner replaces the trajectory generator, so
    the physical bound is the vehicles' own authority with their load share
    (:func:`authority_acceleration`), evaluated at trim for a move across the plane:

    - vehicle i's trim thrust ū_i (Lemma 1) has a vertical part F_v (its weight and its share of
      the load's) and a horizontal part h_i (its cable's pull within the plane); at constant
      height the tilt limit allows a horizontal thrust R = F_v tan(MPC_TILTMAX_AIR), the thrust
      limit sqrt((MPC_THR_MAX T_full)^2 - F_v^2), T_full = Σ_j kT_j Ω_max^2; the smaller holds;
    - the force it can add along ±n is f = sqrt(R^2 - |h_i|^2 + (n·h_i)^2) - |n·h_i| (h_i ⊥ n for
      two vehicles: sqrt(R^2 - |h_i|^2));
    - of f, (m_l/N) g tan ζ_max pulls its share of the load across (the load at the swing bound);
      the rest accelerates the vehicle: a_auth = min_i (f - (m_l/N) g tan ζ_max)/m.

    ``"authority"`` plans with P_max = AUTHORITY_SHARE a_auth, AUTHORITY_SHARE = 1/2: the other
    half of the tilt is left to the feedback (slot and CoG loops, swing damping, gusts) and to
    what the plan does not model (vertical accelerations, drag, the vehicles' tilt dynamics).
    TC1 and TC2 (m = 70 kg, m_l = 100 kg, F_v = 1176.8 N, |h_i| = 282.9 N, 45°; T_full = 3264 N
    leaves the tilt binding): R = 1176.8 N, f = 1142.3 N, at ζ_max = 2° a_auth = 16.07 m/s^2,
    P_max = 8.04 m/s^2 (tri3 6.47, quad4 6.26). A number sets P_max in m/s^2 directly. P_max
    bounds (1 + q) A too, so it matters only for q ≳ P_max/A - 1 (q > 8 on TC1 at 2°).
    TC1 (15 m, h = 8.67 m) durations [s] (``Shaper.plan(...).duration``; bound 2√(D/(g tan ζ))):

    ======  ===  =====  ==================  ==================  ==================  ==================
    ζ_plan  q    bound  limited, MPC_ACC..  optimal, MPC_ACC..  limited, authority  optimal, authority
    ======  ===  =====  ==================  ==================  ==================  ==================
    1.75°   8    14.15  15.15               14.88               15.15               14.88
    1.9°    8    13.58  14.58               14.28               14.58               14.28
    2°      8    13.24  14.25               13.95               14.24               13.96
    2°      3    13.24  14.88               14.27               14.88               14.27
    2°      1    13.24  16.09               14.65               16.09               14.65
    1.75°   30   14.15  15.09               14.82               14.71               14.60
    1.85°   30   13.76  14.74               14.45               14.34               14.29
    1.9°    30   13.58  14.57               14.32               14.16               14.09
    2°      16   13.24  14.25               13.95               13.94               13.80
    2°      30   13.24  14.25               13.95               13.83               13.70
    ======  ===  =====  ==================  ==================  ==================  ==================

    At 2° the time-optimal plan's excess over the bound falls from 0.71 s (MPC_ACC_HOR) to 0.46 s
    (authority, q 30; q 60 the same): the swing's reversal ≈ 2 sqrt(2 c A / P_max) = 0.39 s plus
    the grid's T/N. So even at the vehicles' authority a 2° plan flown with no overshoot ends at
    t_m ≈ 5 + 13.70 = 18.70 s.

``reference.kind = "closed-loop-optimal"`` (``zeta_max_deg``, ``zeta_margin_deg``, ``closed_loop``,
``lead_acc_max``, ``jerk_max``, ``rest_share``, ``rest_swing_deg``, ``plan_drag``)
    Not the pendulum's plan but the reference point's, made for the controller's linearised closed
    loop (``"ctc"``: the design model with the CTC; ``"ctc-lag"``: with a first-order lag for the
    flight stack; ``"ctc-stack"``: with the stack's attitude loop and dead time; ``"sdc"``,
    ``"sdc-stack"``: the SDC's, without and with the stack), an LP over a quartic B-spline speed
    profile with the predicted swing, the vehicles' acceleration (and jerk), the speed and the
    predicted |[x; z]| after arrival bounded: :mod:`slungload.control.clplan` derives it. Tabulated as the kinds above (no pendulum lead:
    the plan's r is the reference point itself).

``reference.preview`` = τ (both swing planners)
    The tabulated acceleration, which every controller takes as its feed-forward, is the plan's
    a(t + τ) while r and v stay at t (a(t + τ) = 0 once the plan has ended). A flight stack that
    lags its acceleration command by about τ then produces the planned acceleration on time,
    where it would otherwise build the pendulum lead late and overshoot the planned swing at
    each change of acceleration. 0 (the default) is the plan itself.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slungload.control.reference import SCurve, base_segment, px4_segment_limits
from slungload.scenario.spec import G0, PX4Params, ReferenceSpec, Scenario, ScenarioError

GOVERNOR_FINISH = 1e-3  # [m], [m/s] the governor's tail is finished by a quintic once this close and slow
GOVERNOR_FINISH_TIME = 1.0  # [s]
GOVERNOR_MAX_TIME = 3600.0  # [s] a governed segment that has not arrived by then is refused
SNAP_TOLERANCE = 1e-9  # relative slack of the planner's snap check
OPT_GRID = 200  # grid steps of the swing-optimal plan (its crackle is constant on each)
OPT_TIME_LIMIT = 30.0  # [s] per LP; one that runs out is taken as infeasible
OPT_REL_TOL = 1e-3  # relative width of the bisection of the swing-optimal plan's duration
AUTHORITY_SHARE = 0.5  # reference.lead_acc_max = "authority": the plan may use half the vehicles' authority
_MIN_ACROSS = 1e-9  # |n·u| below which a segment is taken to lie in the cable plane


def swing_bound_time(distance: float, zeta_max_deg: float, g: float = G0) -> float:
    """2 sqrt(D / (g tan ζ_max)) [s]: the fastest rest-to-rest move of a load over D across the
    cable plane with its swing never above ζ_max (bang-bang acceleration ±g tan ζ_max)."""
    if not (distance >= 0 and math.isfinite(distance)):
        raise ValueError(f"distance = {distance!r}: expected a non-negative finite number [m]")
    if not 0 < zeta_max_deg < 90:
        raise ValueError(f"zeta_max_deg = {zeta_max_deg!r}: expected a bound in (0, 90) deg")
    return 2.0 * math.sqrt(distance / (g * math.tan(math.radians(zeta_max_deg))))


def mission_bound_time(points, frame_n, zeta_max_deg: float, hold: float = 0.0) -> tuple[float, list[float]]:
    """Waypoint-by-waypoint bound: Σ_k 2 sqrt(D_k / (g tan ζ_max)) + hold per waypoint [s].

    D_k = |n·(p_k - p_{k-1})| is segment k's distance across the cable plane (what the swing
    bound limits; a move within the plane costs nothing here). ``hold`` is added once per point
    (the waypoint rule's stay on each). Returns (total, per-segment move bounds).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    n = np.asarray(frame_n, dtype=float)
    moves = [swing_bound_time(abs(float(n @ (b - a))), zeta_max_deg) for a, b in zip(pts[:-1], pts[1:])]
    return float(sum(moves) + hold * pts.shape[0]), moves


# --------------------------------------------------------------------------- the vehicles' authority
def authority_acceleration(sc: Scenario, trim, n, zeta_max_deg: float, px4: PX4Params | None = None) -> float:
    """a_auth [m/s^2]: the largest acceleration across the cable plane (along ±n) every vehicle
    can give itself at trim while its share of the load hangs at ζ_max (module docstring,
    ``reference.lead_acc_max = "authority"``).

    Per vehicle i, with ū_i its trim thrust (Lemma 1: weight plus its cable's pull), F_v = |ū_i,z|,
    h_i its horizontal part, R the largest horizontal thrust at that vertical thrust,

        R = min(F_v tan(MPC_TILTMAX_AIR), sqrt((MPC_THR_MAX T_full)^2 - F_v^2)),

    T_full = Σ_j kT_j Ω_max^2 (the quadratic control model, as the scenario's lift check), the
    force f it can add along ±n solves |h_i ± f n| = R: f = sqrt(R^2 - |h_i|^2 + (n·h_i)^2) - |n·h_i|;
    from it the vehicle pulls its load share across, (m_l/N) g tan ζ_max, and accelerates itself:
    a_auth = min_i (f - (m_l/N) g tan ζ_max)/m.
    """
    px4 = px4 or sc.px4
    m, ml = sc.vehicle.mass, sc.payload.mass
    u_bar = np.atleast_2d(np.asarray(trim.u_bar, dtype=float))
    nv = u_bar.shape[0]
    n = np.asarray(n, dtype=float)
    n = np.array([n[0], n[1], 0.0]) / max(np.linalg.norm(n[:2]), 1e-12)
    n_up = float(np.sum(sc.rotor_layout.upper))
    t_full = (n_up * sc.rotor.kT_up + (len(sc.rotor_layout.upper) - n_up) * sc.rotor.kT_down) * sc.motor.omega_max ** 2
    t_max = px4.MPC_THR_MAX * t_full
    pull = (ml / nv) * G0 * math.tan(math.radians(zeta_max_deg))
    best = math.inf
    for u in u_bar:
        f_v, hor = abs(float(u[2])), np.array([u[0], u[1], 0.0])
        r = min(f_v * math.tan(math.radians(px4.MPC_TILTMAX_AIR)), math.sqrt(max(t_max**2 - f_v**2, 0.0)))
        nh = abs(float(n @ hor))
        f = math.sqrt(max(r**2 - float(hor @ hor) + nh**2, 0.0)) - nh
        best = min(best, (f - pull) / m)
    return best


def lead_acc_bound(sc: Scenario, spec: ReferenceSpec | None = None, px4: PX4Params | None = None, trim=None,
                   n=None) -> float:
    """``reference.lead_acc_max`` resolved [m/s^2]: a number as given, "MPC_ACC_HOR" PX4's
    trajectory-generator limit, "authority" AUTHORITY_SHARE times :func:`authority_acceleration`
    (refused when that leaves nothing: a ScenarioError naming the key)."""
    spec, px4 = spec or sc.reference, px4 or sc.px4
    v = spec.lead_acc_max
    if v == "MPC_ACC_HOR":
        return float(px4.MPC_ACC_HOR)
    if v != "authority":
        return float(v)
    if trim is None or n is None:
        from slungload.control.improved import formation_frame
        from slungload.model.geometry import trim_for

        trim = trim_for(sc)
        n = formation_frame(trim)[0][:, 0]
    a = authority_acceleration(sc, trim, n, spec.zeta_max_deg, px4)
    if not a > 0:
        raise ScenarioError("reference.lead_acc_max", v,
                            f"the vehicles have no acceleration authority across the cable plane left at trim "
                            f"(a_auth = {a:.3g} m/s^2 with px4.MPC_TILTMAX_AIR = {px4.MPC_TILTMAX_AIR:g} deg)")
    return AUTHORITY_SHARE * a


# --------------------------------------------------------------------------- the planner
@dataclass(frozen=True)
class SegmentPlan:
    """The load's planned rest-to-rest motion x(t) along a segment and its reference point.

    Attributes
    ----------
    p0, p1 : (3,)  [m]  start and end of the reference point (and of the load's path)
    u : (3,)  direction p1 - p0 (unit; zero for no move)
    n : (3,)  normal of the cable plane (the swing direction)
    lead : float  [s^2]  (h/g) n·u when the pendulum lead is on, else 0: r_r = p0 + u x + lead ẍ n
    accel, jerk, snap, speed : float  the profile's limits along the segment [m/s^2, m/s^3, m/s^4, m/s]
    window : float  [s]  the averaging width t_j (applied twice; 0 for a swing-optimal plan)
    curve : SCurve or None  the jerk-limited profile that is averaged (None: swing-optimal plan,
        whose ``snap`` is nan and ``jerk`` the reference point's jerk bound J_p/|n·u|, nan if none)
    duration : float  [s]  curve.duration + 2 window (swing-optimal: the bisected T)
    breaks : ndarray  times at which the crackle x⁽⁵⁾ changes [s]
    crackles : ndarray  the crackle on [breaks[k], breaks[k+1]) [m/s^5]
    """

    p0: np.ndarray
    p1: np.ndarray
    u: np.ndarray
    n: np.ndarray
    lead: float
    accel: float
    jerk: float
    snap: float
    speed: float
    window: float
    curve: SCurve
    duration: float
    breaks: np.ndarray
    crackles: np.ndarray

    def load_path(self, t) -> np.ndarray:
        """x, ẋ, ẍ, x⃛, x⁗ along the segment at times t (relative to its start), shape (5, N).

        Integrated exactly from rest over the piecewise-constant crackle (Taylor to fifth order
        on each piece); from the segment's end on, at rest at its length.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        order = np.argsort(t, kind="stable")
        out = np.zeros((5, t.size))
        state = np.zeros(5)  # x, ẋ, ẍ, x⃛, x⁗
        t_now = 0.0
        b = 0
        breaks, crackles = self.breaks, self.crackles
        for idx in order:
            target = min(max(t[idx], 0.0), self.duration)
            while t_now < target:
                while b + 1 < breaks.size and breaks[b + 1] <= t_now:
                    b += 1
                end = min(target, breaks[b + 1]) if b + 1 < breaks.size else target
                state = _advance(state, crackles[b] if b < crackles.size else 0.0, end - t_now)
                t_now = end
            out[:, idx] = state
            if t[idx] >= self.duration:
                out[:, idx] = 0.0
                out[0, idx] = self.distance
        return out

    @property
    def distance(self) -> float:
        """|p1 - p0| [m]: the length of the move along u."""
        return float(np.linalg.norm(self.p1 - self.p0))

    def reference(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """r, v, a of the reference point at times t (relative), each shape (N, 3)."""
        x = self.load_path(t)
        u, n, c = self.u, self.n, self.lead
        r = self.p0 + np.outer(x[0], u) + c * np.outer(x[2], n)
        v = np.outer(x[1], u) + c * np.outer(x[3], n)
        a = np.outer(x[2], u) + c * np.outer(x[4], n)
        done = np.atleast_1d(t) >= self.duration
        r[done], v[done], a[done] = self.p1, 0.0, 0.0
        return r, v, a


def _advance(state, crackle, dt):
    x, v, a, j, s = state
    return np.array([x + v * dt + a * dt**2 / 2 + j * dt**3 / 6 + s * dt**4 / 24 + crackle * dt**5 / 120,
                     v + a * dt + j * dt**2 / 2 + s * dt**3 / 6 + crackle * dt**4 / 24,
                     a + j * dt + s * dt**2 / 2 + crackle * dt**3 / 6,
                     j + s * dt + crackle * dt**2 / 2,
                     s + crackle * dt])


def _knots(curve: SCurve) -> np.ndarray:
    tj, ta, tv = curve.t_j, curve.t_a, curve.t_v
    return np.cumsum([0.0, tj, ta, tj, tv, tj, ta, tj])


def _averaged_snap_peak(curve: SCurve, window: float) -> float:
    """max |x⁗| of one window average of ``curve``: (j(t) - j(t - w))/w, piecewise constant."""
    k = _knots(curve)
    breaks = np.unique(np.concatenate([k, k + window]))
    mids = 0.5 * (breaks[:-1] + breaks[1:])
    return float(np.max(np.abs(curve.evaluate(mids)[3] - curve.evaluate(mids - window)[3]))) / window


def _twice_averaged_crackle(curve: SCurve, window: float) -> tuple[np.ndarray, np.ndarray]:
    """Breaks and piecewise-constant crackle of the twice window-averaged ``curve``:
    x⁽⁵⁾(t) = (j(t) - 2 j(t - w) + j(t - 2w))/w² with j the S-curve's piecewise-constant jerk."""
    k = _knots(curve)
    breaks = np.unique(np.concatenate([k, k + window, k + 2.0 * window]))
    mids = 0.5 * (breaks[:-1] + breaks[1:])
    j = [curve.evaluate(mids - q * window)[3] for q in range(3)]
    return breaks, (j[0] - 2.0 * j[1] + j[2]) / window**2


def _segment_frame(p0, p1, n):
    """(p0, p1, n, length [m], u the unit direction (zero for no move), |n·u|) of one segment."""
    p0 = np.array(p0, dtype=float)
    p1 = np.array(p1, dtype=float)
    n = np.asarray(n, dtype=float)
    d = p1 - p0
    length = float(np.linalg.norm(d))
    u = d / length if length > 0 else np.zeros(3)
    return p0, p1, n, length, u, abs(float(n @ u))


def plan_segment(p0, p1, n, depth: float, zeta_max_deg: float, px4: PX4Params,
                 pendulum_lead: bool = True, lead_acc_ratio: float = 1.0, g: float = G0,
                 lead_acc_max: float | None = None) -> SegmentPlan:
    """The swing-limited plan of one rest-to-rest segment (see the module docstring).

    Parameters
    ----------
    p0, p1 : (3,)  [m]  NED
    n : (3,)  unit normal of the cable plane
    depth : float  [m]  h, the load's depth below the line through the suspension points
    zeta_max_deg : float  bound on the swing [deg]
    px4 : PX4Params  the vehicles' limits (MPC_XY_CRUISE, MPC_ACC_HOR, MPC_JERK_AUTO, vertical)
    pendulum_lead : bool  the reference point leads the load by (h/g) ẍ across the plane
    lead_acc_ratio : float  q: the lead adds at most q A to the suspension points' acceleration
    lead_acc_max : float or None  [m/s^2]  P_max, bound on the suspension points' acceleration
        across the plane (``reference.lead_acc_max`` resolved, :func:`lead_acc_bound`); None:
        px4.MPC_ACC_HOR
    """
    p0, p1, n, length, u, across = _segment_frame(p0, p1, n)
    v_max, a_px4, j_px4 = px4_segment_limits(p0, p1, px4)
    A = g * math.tan(math.radians(zeta_max_deg))  # the load's acceleration bound across the plane
    p_max = px4.MPC_ACC_HOR if lead_acc_max is None else float(lead_acc_max)
    if across > _MIN_ACROSS:
        accel = min(a_px4, A / across)
        room = (g / depth) * (p_max / across - accel)
        snap = min(lead_acc_ratio * (g / depth) * accel, room)
        if not room > 0:
            what = "px4.MPC_ACC_HOR" if lead_acc_max is None else "reference.lead_acc_max"
            raise ScenarioError("reference.zeta_max_deg", zeta_max_deg,
                                f"the load's acceleration bound {accel * across:.3g} m/s^2 leaves no margin below "
                                f"{what} = {p_max:g} m/s^2 for the pendulum lead")
        window = math.sqrt(accel / snap)
        jerk = accel / window
    else:
        accel, jerk = a_px4, j_px4
        window = accel / jerk
        snap = 2.0 * jerk / window  # no lead in the plane: only the averaging's own bound
    if length == 0.0:
        curve = SCurve(0.0, v_max, accel, jerk)
        return SegmentPlan(p0, p1, u, n, 0.0, accel, jerk, snap, v_max, window, curve, 0.0,
                           np.zeros(1), np.zeros(0))
    for _ in range(60):  # a short move flips the jerk from +J to -J within the window: lower J
        curve = SCurve(length, v_max, accel, jerk)
        if _averaged_snap_peak(curve, window) <= snap * (1.0 + SNAP_TOLERANCE):
            break
        jerk /= math.sqrt(2.0)
    else:  # pragma: no cover - the loop halves the snap every two passes
        raise RuntimeError("plan_segment: no jerk keeps the snap within its bound")
    breaks, crackles = _twice_averaged_crackle(curve, window)
    lead = (depth / g) * float(n @ u) if pendulum_lead else 0.0
    return SegmentPlan(p0, p1, u, n, lead, accel, jerk, snap, v_max, window, curve,
                       curve.duration + 2.0 * window, breaks, crackles)


def _chain() -> tuple[np.ndarray, np.ndarray]:
    """Φ, Γ of the scaled chain y_i = x⁽ⁱ⁾ dt^i / D (i = 0..4) under a constant scaled crackle
    w = x⁽⁵⁾ dt⁵ / D over one step: y' = Φ y + Γ w (exact: Taylor to fifth order)."""
    phi = np.zeros((5, 5))
    for i in range(5):
        for k in range(i, 5):
            phi[i, k] = 1.0 / math.factorial(k - i)
    gamma = np.array([1.0 / math.factorial(5 - i) for i in range(5)])
    return phi, gamma


def rest_to_rest_time(length: float, accel: float, speed: float) -> float:
    """[s] the fastest rest-to-rest move over ``length`` [m] with |a| <= ``accel`` [m/s^2] and
    |v| <= ``speed`` [m/s]: bang-bang, with a cruise at ``speed`` when it is reached (the lower end
    of both time-optimal planners' bisection)."""
    if length * accel <= speed**2:
        return 2.0 * math.sqrt(length / accel)
    return length / speed + speed / accel


def shortest_feasible(lp, t_lo: float, t_hi: float) -> float:
    """The shortest duration T in (t_lo, t_hi] with ``lp(T)`` feasible (not None), bisected to
    :data:`OPT_REL_TOL`: ``lp(t_hi)`` must be feasible and ``lp(t_lo)`` not (both planners'
    searches, after each has bracketed the root its own way)."""
    while t_hi - t_lo > OPT_REL_TOL * t_hi:
        mid = 0.5 * (t_lo + t_hi)
        if lp(mid) is None:
            t_lo = mid
        else:
            t_hi = mid
    return t_hi


def _optimal_lp(T: float, D: float, accel: float, speed: float, lead_acc: float, lead_jerk: float,
                c: float, n_grid: int, smooth: bool):
    """The LP of :func:`optimal_segment` at duration T: the crackles [m/s^5] (n_grid,), or None
    when HiGHS finds no feasible plan.

    Variables (scaled by the step dt = T/N and the distance D, so that every one is of order 1
    or less): y_k (5 per grid point, k = 0..N), the crackles w_k (N) and, when ``smooth``,
    m ≥ |w_k| (objective m, the peak crackle; otherwise no objective: feasibility only).
    """
    from scipy import sparse
    from scipy.optimize import linprog

    N = n_grid
    dt = T / N
    phi, gamma = _chain()
    ns, nc = 5 * (N + 1), N
    nv = ns + nc + (1 if smooth else 0)
    S = lambda k, i: 5 * k + i  # noqa: E731  index of y_i at grid point k
    C = lambda k: ns + k  # noqa: E731
    # dynamics y_{k+1} - Φ y_k - Γ w_k = 0
    rows, cols, vals = [], [], []
    r = 0
    for k in range(N):
        for i in range(5):
            rows.append(r), cols.append(S(k + 1, i)), vals.append(1.0)
            for j in range(i, 5):
                rows.append(r), cols.append(S(k, j)), vals.append(-phi[i, j])
            rows.append(r), cols.append(C(k)), vals.append(-gamma[i])
            r += 1
    A_eq = sparse.csr_matrix((vals, (rows, cols)), shape=(r, nv))
    b_eq = np.zeros(r)
    # ±(ẍ + c x⁗) ≤ P at every grid point, ±(x⃛ + c x⁽⁵⁾) ≤ J at both ends of each step:
    # ẍ + c x⁗ = (D/dt²)(y_2 + e y_4), x⃛ + c x⁽⁵⁾ = (D/dt³)(y_3 + e w), each row divided by max(1, e)
    rows, cols, vals, b_ub = [], [], [], []
    r = 0
    e = c / dt**2
    sa, sb = (1.0, e) if e <= 1 else (1.0 / e, 1.0)
    for k in range(N + 1):
        for sgn in (1.0, -1.0):
            rows += [r, r]
            cols += [S(k, 2), S(k, 4)]
            vals += [sgn * sa, sgn * sb]
            b_ub.append(lead_acc * dt**2 / D / max(1.0, e))
            r += 1
    if lead_jerk > 0:
        for k in range(N):
            for end in (k, k + 1):
                for sgn in (1.0, -1.0):
                    rows += [r, r]
                    cols += [S(end, 3), C(k)]
                    vals += [sgn * sa, sgn * sb]
                    b_ub.append(lead_jerk * dt**3 / D / max(1.0, e))
                    r += 1
    if smooth:  # ±w_k - m ≤ 0
        for k in range(N):
            for sgn in (1.0, -1.0):
                rows += [r, r]
                cols += [C(k), ns + nc]
                vals += [sgn, -1.0]
                b_ub.append(0.0)
                r += 1
    A_ub = sparse.csr_matrix((vals, (rows, cols)), shape=(r, nv))
    lo = np.full(nv, -np.inf)
    hi = np.full(nv, np.inf)
    for k in range(N + 1):
        lo[S(k, 1)], hi[S(k, 1)] = -speed * dt / D, speed * dt / D
        lo[S(k, 2)], hi[S(k, 2)] = -accel * dt**2 / D, accel * dt**2 / D
    for k in (0, N):  # rest to rest
        for i in range(5):
            lo[S(k, i)] = hi[S(k, i)] = 1.0 if (k == N and i == 0) else 0.0
    if smooth:
        lo[ns + nc] = 0.0
    cost = np.zeros(nv)
    if smooth:
        cost[ns + nc] = 1.0
    res = linprog(cost, A_ub=A_ub, b_ub=np.asarray(b_ub), A_eq=A_eq, b_eq=b_eq,
                  bounds=np.column_stack([lo, hi]), method="highs-ipm", options={"time_limit": OPT_TIME_LIMIT})
    if res.status != 0:
        return None
    return np.asarray(res.x[ns:ns + nc], dtype=float) * D / dt**5




def optimal_segment(p0, p1, n, depth: float, zeta_max_deg: float, px4: PX4Params,
                    pendulum_lead: bool = True, lead_acc_ratio: float = 1.0, jerk_max: float = 0.0,
                    g: float = G0, n_grid: int = OPT_GRID, lead_acc_max: float | None = None) -> SegmentPlan:
    """The swing-optimal (time-optimal, LP) plan of one rest-to-rest segment (module docstring).

    Parameters as :func:`plan_segment`, and
    jerk_max : float  [m/s^3]  J_p, bound on the reference point's jerk across the plane (0: none)
    n_grid : int  grid steps of the piecewise-constant crackle
    """
    p_max = px4.MPC_ACC_HOR if lead_acc_max is None else float(lead_acc_max)
    key = (tuple(np.asarray(p0, float)), tuple(np.asarray(p1, float)), tuple(np.asarray(n, float)), float(depth),
           float(zeta_max_deg), px4, bool(pendulum_lead), float(lead_acc_ratio), float(jerk_max), float(g), int(n_grid),
           p_max)
    from slungload.control.plancache import memo

    return memo("swing-optimal", key, lambda: _optimal_segment(p0, p1, n, depth, zeta_max_deg, px4, pendulum_lead,
                                                               lead_acc_ratio, jerk_max, g, n_grid, p_max))


def _optimal_segment(p0, p1, n, depth, zeta_max_deg, px4, pendulum_lead, lead_acc_ratio, jerk_max, g, n_grid,
                     p_max):
    p0, p1, n, length, u, across = _segment_frame(p0, p1, n)
    if across <= _MIN_ACROSS or length == 0.0:  # in the plane (or no move): the averaged S-curve
        return plan_segment(p0, p1, n, depth, zeta_max_deg, px4, pendulum_lead, lead_acc_ratio, g, p_max)
    old = plan_segment(p0, p1, n, depth, zeta_max_deg, px4, pendulum_lead, lead_acc_ratio, g, p_max)
    accel, speed = old.accel, old.speed
    lead_acc = min((1.0 + lead_acc_ratio) * accel, p_max / across)
    lead_jerk = jerk_max / across if jerk_max > 0 else 0.0
    c = depth / g
    lp = lambda T, smooth=False: _optimal_lp(T, length, accel, speed, lead_acc, lead_jerk, c,  # noqa: E731
                                             n_grid, smooth)
    t_lo = rest_to_rest_time(length, accel, speed)
    t_hi = 1.2 * old.duration
    while lp(t_hi) is None:  # a jerk bound can make the averaged S-curve's duration too short
        t_lo, t_hi = t_hi, 2.0 * t_hi
        if t_hi > 1e4:
            raise ScenarioError("reference.jerk_max", jerk_max, "no swing-optimal plan within 10^4 s")
    t_hi = shortest_feasible(lp, t_lo, t_hi)
    crackles = lp(t_hi, smooth=True)
    if crackles is None:  # pragma: no cover - feasible without the objective, so with it
        raise RuntimeError("optimal_segment: the smoothing LP failed at a feasible duration")
    breaks = np.linspace(0.0, t_hi, n_grid + 1)
    lead = c * float(n @ u) if pendulum_lead else 0.0
    return SegmentPlan(p0, p1, u, n, lead, accel, lead_jerk if lead_jerk > 0 else math.nan, math.nan, speed,
                       0.0, None, float(t_hi), breaks, crackles)


# --------------------------------------------------------------------------- the governor
def governed_table(p0, p1, base: str, duration: float, px4: PX4Params, frame, gains, h: float) -> np.ndarray:
    """Rows [r_s, v_s, a_s] at k h of the ``base`` move p0 -> p1 (started at 0) through the
    SDC governor, from rest on p0 in sync, to rest on p1 (see the module docstring)."""
    from slungload.control.improved import governor_step

    seg = base_segment(base, p0, p1, 0.0, duration, px4)
    p1 = np.asarray(p1, dtype=float)
    state = np.zeros(10)
    state[0:3], state[9] = np.asarray(p0, dtype=float), 1.0
    acc, vel, jerk = (np.asarray(x, dtype=float) for x in (gains.acc_max, gains.vel_max, gains.jerk_max))
    rows = []
    n_max = int(GOVERNOR_MAX_TIME / h)
    for k in range(n_max):
        t = k * h
        r, v, a = seg.evaluate(t)
        out = governor_step(state, r, v, a, h, frame, acc, vel, jerk, gains.gov_k_p, gains.gov_k_v)
        rows.append(out[0:9].copy())
        if t >= seg.t_end and np.linalg.norm(out[0:3] - p1) < GOVERNOR_FINISH \
                and np.linalg.norm(out[3:6]) < GOVERNOR_FINISH:
            break
    else:
        raise ScenarioError("reference.kind", "sdc-governor",
                            f"the governor did not arrive within {GOVERNOR_MAX_TIME:g} s of the segment's start")
    # finish: the quintic with r, v, a from the governor's last sample to rest on p1
    from slungload.control.reference import hermite5

    last = rows[-1]
    m = max(2, int(round(GOVERNOR_FINISH_TIME / h)))
    T = m * h
    for q in range(1, m + 1):
        r, v, a = hermite5(q / m, T, last[0:3], last[3:6], last[6:9], p1, np.zeros(3), np.zeros(3))
        rows.append(np.concatenate([r, v, a]))
    table = np.array(rows)
    table[-1] = np.concatenate([p1, np.zeros(6)])
    return table


# --------------------------------------------------------------------------- the shaper
@dataclass(frozen=True)
class Shaper:
    """Tabulates a shaped kind's segments: ``tabulate(p0, p1) -> (h, rows [r, v, a])``.

    Built from the scenario (:meth:`for_scenario`): the sample spacing is the controller period,
    the cable plane's normal and the pendulum depth come from Lemma 1's trim, the governor's
    budgets from ``sc.sdc``.
    """

    spec: ReferenceSpec
    px4: PX4Params
    h: float  # [s] sample spacing
    frame: np.ndarray  # (3, 3) columns n, b, e_z
    depth: float  # [m] pendulum depth across the plane
    gains: object  # ImprovedGains (the governor's budgets)
    lead_acc_max: float | None = None  # [m/s^2] the suspension points' bound across the plane (None: MPC_ACC_HOR)
    loop: object = None  # 'closed-loop-optimal': the linearised closed loop it plans for (control.clplan.LinearLoop)

    @classmethod
    def for_scenario(cls, sc: Scenario, spec: ReferenceSpec | None = None, px4: PX4Params | None = None) -> "Shaper":
        from slungload.control.improved import formation_frame
        from slungload.model.geometry import trim_for

        trim = trim_for(sc)
        frame, depth = formation_frame(trim)
        spec, px4 = spec or sc.reference, px4 or sc.px4
        loop = None
        if spec.kind == "closed-loop-optimal":
            from slungload.control.clplan import linear_loop

            loop = linear_loop(sc, spec.closed_loop)
        return cls(spec=spec, px4=px4, h=float(sc.sim.controller_dt), frame=frame, depth=depth, gains=sc.sdc,
                   lead_acc_max=lead_acc_bound(sc, spec, px4, trim, frame[:, 0]), loop=loop)

    def plan(self, p0, p1) -> SegmentPlan:
        """The plan of p0 -> p1: kind 'swing-optimal' (LP), 'closed-loop-optimal' (LP on the
        closed loop, control/clplan.py), otherwise 'swing-limited'."""
        if self.spec.kind == "closed-loop-optimal":
            from slungload.control import clplan

            p_max = self.px4.MPC_ACC_HOR if self.lead_acc_max is None else self.lead_acc_max
            return clplan.closed_loop_segment(self.loop, p0, p1, self.frame[:, 0], self.spec.zeta_max_deg,
                                              self.spec.zeta_margin_deg, self.px4, p_max, self.spec.jerk_max,
                                              n_grid=clplan.CL_GRID,
                                              tail=clplan.CL_TAIL,
                                              rest_share=self.spec.rest_share,
                                              plan_drag=bool(self.spec.plan_drag),
                                              rest_swing_deg=float(self.spec.rest_swing_deg))
        if self.spec.kind == "swing-optimal":
            return optimal_segment(p0, p1, self.frame[:, 0], self.depth, self.spec.zeta_max_deg, self.px4,
                                   self.spec.pendulum_lead, self.spec.lead_acc_ratio, self.spec.jerk_max,
                                   lead_acc_max=self.lead_acc_max)
        return plan_segment(p0, p1, self.frame[:, 0], self.depth, self.spec.zeta_max_deg, self.px4,
                            self.spec.pendulum_lead, self.spec.lead_acc_ratio, lead_acc_max=self.lead_acc_max)

    def tabulate(self, p0, p1) -> tuple[float, np.ndarray]:
        if self.spec.kind in ("swing-limited", "swing-optimal", "closed-loop-optimal"):
            plan = self.plan(p0, p1)
            m = max(1, int(math.ceil(plan.duration / self.h - 1e-9)))
            t = np.arange(m + 1) * self.h
            r, v, a = plan.reference(t)
            if self.spec.preview > 0:  # the feed-forward read τ ahead (module docstring)
                a = plan.reference(t + self.spec.preview)[2]
            return self.h, np.hstack([r, v, a])
        if self.spec.kind == "sdc-governor":
            return self.h, governed_table(p0, p1, self.spec.base, self.spec.duration, self.px4, self.frame,
                                          self.gains, self.h)
        raise ValueError(f"reference.kind = {self.spec.kind!r} is not a shaped kind")
