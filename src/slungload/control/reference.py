"""Reference-point trajectories P_r(t): step, minimum-jerk, PX4 jerk-limited, waypoint missions.

The reference point P_r is what the formation's CoG tracks; vehicle i's desired position is
r_r + d̄_i (Section 3.3.2). Kinds (``ReferenceSpec.kind``):

- ``'step'``: Section 3.3.1 literally: r_r = r(0) for t < t_start, r(0) + offset afterwards;
  v_r = a_r = 0 at every instant (the jump is not differentiated).
- ``'quintic'``: minimum-jerk point-to-point move of fixed ``duration``; r, v, a continuous.
- ``'px4'``: a time-optimal, rest-to-rest, jerk-limited S-curve along the straight segment,
  the profile PX4's auto mode flies between two stops: speed <= MPC_XY_CRUISE, acceleration
  <= MPC_ACC_HOR, jerk <= MPC_JERK_AUTO.

- ``'sdc-governor'``, ``'swing-limited'``: shaped references (slungload.control.shaping),
  computed once per segment before the flight and flown as a :class:`TabulatedSegment` (r, v, a
  sampled at the controller period, quintic Hermite between samples), the one generic kind
  both engines interpolate. Any controller flies them; none changes its reference.

With ``ReferenceSpec.waypoints`` non-empty the reference is a mission (Section 3.3.2, Table 4):
it starts on waypoint 0 and, each time the active waypoint is reached, flies the chosen
profile (step: a jump) from it to the next one. A waypoint is reached when the tracked point
(Agent 1 by default, see :class:`HoldRule` and :class:`Reference`) has stayed within
``waypoint_radius`` of its slot for ``waypoint_hold`` contiguous seconds. After the last one,
``ReferenceSample.finished`` is True and the reference rests on it.

All vectors NED [SI]. Every profile is evaluated in closed form: v_r and a_r are the exact
time derivatives of r_r, never finite differences.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slungload.control.interfaces import ReferenceSample
from slungload.scenario.spec import PX4Params, ReferenceSpec, ScenarioError

# Sample times are multiples of the controller period computed in floating point; a hold of
# exactly waypoint_hold seconds must not be missed by one sample because 15.0 - 10.0 came out
# as 4.999999999. The tolerance is this fraction of the controller period.
_HOLD_TOLERANCE_FRACTION = 1e-6


# --------------------------------------------------------------------------- 1-D profiles
def minimum_jerk(tau):
    """Normalised minimum-jerk (quintic) move s(τ) from 0 to 1 over τ in [0, 1].

    s = 10τ³ - 15τ⁴ + 6τ⁵ has s, s', s'' = 0 at τ = 0 and s = 1, s' = s'' = 0 at τ = 1.
    τ outside [0, 1] is clamped (rest before and after).

    Parameters
    ----------
    tau : float or ndarray  [-]

    Returns
    -------
    s, ds, d2s, d3s : ndarray, same shape as tau
        The position and its first three derivatives with respect to τ.
    """
    x = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    inside = (np.asarray(tau) > 0.0) & (np.asarray(tau) < 1.0)
    s = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
    ds = 30.0 * x**2 * (1.0 - x) ** 2
    d2s = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    d3s = np.where(inside, 60.0 * (1.0 - 6.0 * x + 6.0 * x * x), 0.0)
    return s, ds, d2s, d3s


@dataclass(frozen=True)
class SCurve:
    """Time-optimal rest-to-rest jerk-limited profile covering ``distance`` on a line.

    Seven phases with jerk +j, 0, -j, 0, -j, 0, +j and durations t_j, t_a, t_j, t_v, t_j,
    t_a, t_j: acceleration ramps to its peak, holds, ramps down to reach the peak speed,
    cruises, and the mirror image brings it to rest on the target. Whichever of the three
    limits binds decides the phase lengths:

    - speed reaches v_max when 2 d_acc(v_max) <= distance, d_acc(V) = V (2 t_j + t_a) / 2
      being the distance to accelerate from rest to V; then t_v = (distance - 2 d_acc)/v_max;
    - otherwise the peak speed V < v_max solves 2 d_acc(V) = distance, t_v = 0, either with
      the acceleration limit reached (V >= a²/j: V²/a + V a/j = distance) or not
      (t_j = (distance / (2 j))^(1/3), V = j t_j²).

    Parameters
    ----------
    distance : float  [m], >= 0
    v_max, a_max, j_max : float  [m/s], [m/s^2], [m/s^3], > 0
    """

    distance: float
    v_max: float
    a_max: float
    j_max: float

    def __post_init__(self):
        for name in ("v_max", "a_max", "j_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SCurve.{name} = {value!r}: must be a positive finite number")
        if not (math.isfinite(self.distance) and self.distance >= 0):
            raise ValueError(f"SCurve.distance = {self.distance!r}: must be a non-negative finite number")
        D, v, a, j = self.distance, self.v_max, self.a_max, self.j_max
        t_j, t_a = _acceleration_phase(v, a, j)
        if D >= v * (2.0 * t_j + t_a):
            v_peak = v
            t_v = (D - v * (2.0 * t_j + t_a)) / v
        else:
            t_v = 0.0
            v_peak = 0.5 * a * (-a / j + math.sqrt((a / j) ** 2 + 4.0 * D / a))
            if v_peak * j < a * a:  # the acceleration limit is never reached
                t_j = (D / (2.0 * j)) ** (1.0 / 3.0)
                v_peak = j * t_j * t_j
            t_j, t_a = _acceleration_phase(v_peak, a, j)
        object.__setattr__(self, "t_j", t_j)  # jerk phase [s]
        object.__setattr__(self, "t_a", t_a)  # constant-acceleration phase [s]
        object.__setattr__(self, "t_v", t_v)  # cruise phase [s]
        object.__setattr__(self, "v_peak", v_peak)  # [m/s]
        object.__setattr__(self, "a_peak", j * t_j)  # [m/s^2]
        durations = np.array([t_j, t_a, t_j, t_v, t_j, t_a, t_j])
        object.__setattr__(self, "duration", float(durations.sum()))  # [s]
        # Start state of each of the first four phases, integrated exactly (cubic in time).
        jerks = np.array([j, 0.0, -j, 0.0])
        knots, states = [0.0], [(0.0, 0.0, 0.0)]
        for k in range(3):
            s0, v0, a0 = states[-1]
            dt, jk = durations[k], jerks[k]
            states.append((s0 + v0 * dt + a0 * dt**2 / 2 + jk * dt**3 / 6,
                           v0 + a0 * dt + jk * dt**2 / 2,
                           a0 + jk * dt))
            knots.append(knots[-1] + dt)
        object.__setattr__(self, "_knots", np.array(knots))
        object.__setattr__(self, "_states", np.array(states))
        object.__setattr__(self, "_jerks", jerks)

    def evaluate(self, tau):
        """Position, speed, acceleration and jerk at time τ after the start.

        The second half is the mirror image of the first (s(τ) = D - s(T - τ)), so the
        profile ends exactly on the target at rest.

        Parameters
        ----------
        tau : float or ndarray  [s]

        Returns
        -------
        s, v, a, j : ndarray, same shape as tau  [m], [m/s], [m/s^2], [m/s^3]
        """
        tau = np.asarray(tau, dtype=float)
        T = self.duration
        mirrored = tau > 0.5 * T
        x = np.clip(np.where(mirrored, T - tau, tau), 0.0, 0.5 * T)
        k = np.clip(np.searchsorted(self._knots, x, side="right") - 1, 0, 3)
        dt = x - self._knots[k]
        s0, v0, a0 = (self._states[k, i] for i in range(3))
        jk = self._jerks[k]
        s = s0 + v0 * dt + a0 * dt**2 / 2 + jk * dt**3 / 6
        v = v0 + a0 * dt + jk * dt**2 / 2
        a = a0 + jk * dt
        s = np.where(mirrored, self.distance - s, s)
        a = np.where(mirrored, -a, a)
        active = (tau > 0.0) & (tau < T)
        jerk = np.where(active, jk, 0.0)  # d/dτ of the mirrored a(T - τ) keeps jk's sign
        s = np.where(tau >= T, self.distance, np.where(tau <= 0.0, 0.0, s))
        v = np.where(active, v, 0.0)
        a = np.where(active, a, 0.0)
        return s, v, a, jerk


def _acceleration_phase(v_peak: float, a_max: float, j_max: float) -> tuple[float, float]:
    """Jerk and constant-acceleration durations of the fastest rest -> v_peak transition."""
    if v_peak * j_max >= a_max * a_max:
        t_j = a_max / j_max
        return t_j, v_peak / a_max - t_j
    return math.sqrt(v_peak / j_max), 0.0


# --------------------------------------------------------------------------- 3-D segments
class _Segment:
    """A move of P_r from p0 to p1 starting at t0. ``t_end`` is when it is at rest on p1."""

    def __init__(self, p0: np.ndarray, p1: np.ndarray, t0: float):
        self.p0 = np.array(p0, dtype=float)
        self.p1 = np.array(p1, dtype=float)
        self.t0 = float(t0)
        self.t_end = self.t0

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError


class StepSegment(_Segment):
    """r_r = p0 before t0 and p1 from t0 on (Section 3.3.1's step); v_r = a_r = 0."""

    def evaluate(self, t):
        r = self.p1.copy() if t >= self.t0 else self.p0.copy()
        return r, np.zeros(3), np.zeros(3)


class QuinticSegment(_Segment):
    """Minimum-jerk move of fixed duration T: r = p0 + (p1 - p0) s((t - t0)/T)."""

    def __init__(self, p0, p1, t0, duration: float):
        super().__init__(p0, p1, t0)
        self.duration = float(duration)
        self.t_end = self.t0 + self.duration

    def evaluate(self, t):
        s, ds, d2s, _ = minimum_jerk((t - self.t0) / self.duration)
        d = self.p1 - self.p0
        return self.p0 + d * s, d * (ds / self.duration), d * (d2s / self.duration**2)


class SCurveSegment(_Segment):
    """:class:`SCurve` along the unit vector from p0 to p1."""

    def __init__(self, p0, p1, t0, v_max: float, a_max: float, j_max: float):
        super().__init__(p0, p1, t0)
        d = self.p1 - self.p0
        length = float(np.linalg.norm(d))
        self.direction = d / length if length > 0 else np.zeros(3)
        self.profile = SCurve(length, v_max, a_max, j_max)
        self.t_end = self.t0 + self.profile.duration

    def evaluate(self, t):
        s, v, a, _ = self.profile.evaluate(t - self.t0)
        u = self.direction
        if t >= self.t_end:  # land exactly on the target, not p0 + u |p1 - p0|
            return self.p1.copy(), np.zeros(3), np.zeros(3)
        return self.p0 + u * float(s), u * float(v), u * float(a)


def hermite5(tau, h, y0, d0, dd0, y1, d1, dd1):
    """Quintic Hermite interpolant on one table interval and its first two derivatives.

    The unique quintic y(τ) on τ in [0, 1] (time t = t_k + τ h) with y, ẏ, ÿ equal to
    (y0, d0, dd0) at τ = 0 and (y1, d1, dd1) at τ = 1. Between samples of r, v, a it gives
    r, ṙ, r̈ with ṙ, r̈ the exact derivatives of r (C² across samples) and, at τ = 0 or 1, the
    sample itself.

    Returns
    -------
    y, dy/dt, d²y/dt²
    """
    t2 = tau * tau
    t3 = t2 * tau
    t4 = t3 * tau
    t5 = t4 * tau
    h0 = 1.0 - 10.0 * t3 + 15.0 * t4 - 6.0 * t5
    h1 = tau - 6.0 * t3 + 8.0 * t4 - 3.0 * t5
    h2 = 0.5 * (t2 - 3.0 * t3 + 3.0 * t4 - t5)
    h3 = 0.5 * (t3 - 2.0 * t4 + t5)
    h4 = -4.0 * t3 + 7.0 * t4 - 3.0 * t5
    h5 = 10.0 * t3 - 15.0 * t4 + 6.0 * t5
    # first derivatives with respect to τ
    g0 = -30.0 * t2 + 60.0 * t3 - 30.0 * t4
    g1 = 1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t4
    g2 = 0.5 * (2.0 * tau - 9.0 * t2 + 12.0 * t3 - 5.0 * t4)
    g3 = 0.5 * (3.0 * t2 - 8.0 * t3 + 5.0 * t4)
    g4 = -12.0 * t2 + 28.0 * t3 - 15.0 * t4
    g5 = 30.0 * t2 - 60.0 * t3 + 30.0 * t4
    # second derivatives with respect to τ
    k0 = -60.0 * tau + 180.0 * t2 - 120.0 * t3
    k1 = -36.0 * tau + 96.0 * t2 - 60.0 * t3
    k2 = 0.5 * (2.0 - 18.0 * tau + 36.0 * t2 - 20.0 * t3)
    k3 = 0.5 * (6.0 * tau - 24.0 * t2 + 20.0 * t3)
    k4 = -24.0 * tau + 84.0 * t2 - 60.0 * t3
    k5 = 60.0 * tau - 180.0 * t2 + 120.0 * t3
    hd0, hd1, hdd0, hdd1 = h * d0, h * d1, h * h * dd0, h * h * dd1
    y = h0 * y0 + h1 * hd0 + h2 * hdd0 + h3 * hdd1 + h4 * hd1 + h5 * y1
    dy = (g0 * y0 + g1 * hd0 + g2 * hdd0 + g3 * hdd1 + g4 * hd1 + g5 * y1) / h
    ddy = (k0 * y0 + k1 * hd0 + k2 * hdd0 + k3 * hdd1 + k4 * hd1 + k5 * y1) / (h * h)
    return y, dy, ddy


class TabulatedSegment(_Segment):
    """A move sampled on a uniform grid: (r, v, a) at t0 + k h, k = 0 .. n-1, interpolated
    by :func:`hermite5` between samples; at rest on p0 before t0 and on p1 from the last sample on.

    The one generic kind the shaped references (slungload.control.shaping) produce, once per
    segment before the flight; the compiled engine interpolates the same table the same way
    (``fast_blocks.segment_evaluate``, ``SEG_TABLE``).

    Parameters
    ----------
    p0, p1 : (3,)  [m]  rest positions before and after; the table should start on p0 and end on p1
    t0 : float  [s]  start
    h : float  [s]  sample spacing, > 0
    table : ndarray, shape (n, 9)  rows [r (3), v (3), a (3)], n >= 2
    """

    def __init__(self, p0, p1, t0, h: float, table):
        super().__init__(p0, p1, t0)
        table = np.ascontiguousarray(table, dtype=float)
        if table.ndim != 2 or table.shape[1] != 9 or table.shape[0] < 2 or not np.all(np.isfinite(table)):
            raise ValueError(f"table of shape {table.shape}: expected finite rows [r, v, a] (n >= 2, 9)")
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"h = {h!r}: expected a positive sample spacing [s]")
        self.h = float(h)
        self.table = table
        self.table.setflags(write=False)
        self.duration = self.h * (table.shape[0] - 1)
        self.t_end = self.t0 + self.duration

    def evaluate(self, t):
        if t < self.t0:
            return self.p0.copy(), np.zeros(3), np.zeros(3)
        if t >= self.t_end:
            return self.p1.copy(), np.zeros(3), np.zeros(3)
        x = (t - self.t0) / self.h
        n = self.table.shape[0]
        k = min(max(int(math.floor(x)), 0), n - 2)
        tau = x - k
        a, b = self.table[k], self.table[k + 1]
        r, v, acc = hermite5(tau, self.h, a[0:3], a[3:6], a[6:9], b[0:3], b[3:6], b[6:9])
        return r, v, acc


def px4_segment_limits(p0, p1, px4: PX4Params) -> tuple[float, float, float]:
    """Speed, acceleration and jerk limits along the straight segment p0 -> p1.

    The horizontal limits MPC_XY_CRUISE and MPC_ACC_HOR bound the horizontal components, the
    vertical ones (MPC_Z_VEL_MAX_UP/DN, MPC_ACC_UP_MAX/DOWN_MAX, NED: up is dz < 0) the
    vertical component; the limit along the segment is the largest that respects both.
    For a level segment (every move of the paper) this is MPC_XY_CRUISE and MPC_ACC_HOR.
    The jerk limit is MPC_JERK_AUTO whatever the direction.

    Returns
    -------
    v_max, a_max, j_max : float  [m/s], [m/s^2], [m/s^3]
    """
    d = np.asarray(p1, dtype=float) - np.asarray(p0, dtype=float)
    length = float(np.linalg.norm(d))
    for name in ("MPC_XY_CRUISE", "MPC_ACC_HOR", "MPC_JERK_AUTO"):
        if not getattr(px4, name) > 0:
            raise ScenarioError(f"px4.{name}", getattr(px4, name),
                                "must be positive for reference.kind = 'px4'")
    if length == 0.0:
        return px4.MPC_XY_CRUISE, px4.MPC_ACC_HOR, px4.MPC_JERK_AUTO
    h = math.hypot(d[0], d[1]) / length  # horizontal share of the unit direction
    z = abs(d[2]) / length
    up = d[2] < 0
    v_z = px4.MPC_Z_VEL_MAX_UP if up else px4.MPC_Z_VEL_MAX_DN
    a_z = px4.MPC_ACC_UP_MAX if up else px4.MPC_ACC_DOWN_MAX
    v_max = min(px4.MPC_XY_CRUISE / h if h > 0 else math.inf, v_z / z if z > 0 else math.inf)
    a_max = min(px4.MPC_ACC_HOR / h if h > 0 else math.inf, a_z / z if z > 0 else math.inf)
    if not (v_max > 0 and a_max > 0):
        raise ScenarioError("px4", {"v_max": v_max, "a_max": a_max},
                            "vertical limits must be positive for a climbing or descending segment")
    return v_max, a_max, px4.MPC_JERK_AUTO


# --------------------------------------------------------------------------- waypoint rule
class HoldRule:
    """'Within the radius for at least ``hold`` seconds' (Section 3.3.2), sample by sample.

    The hold starts at the first sample found inside and is complete at the first sample t
    with t - t_in >= hold while every sample since t_in was inside; one sample outside
    restarts it. Elapsed time is measured between sample times, so at 100 Hz a waypoint
    entered at t_in = 10.00 s is reached at exactly 15.00 s.
    """

    def __init__(self, hold: float):
        self.hold = float(hold)
        self._t_in: float | None = None

    def reset(self) -> None:
        self._t_in = None

    @property
    def t_in(self) -> float | None:
        """Time the current uninterrupted stay began, or None when outside [s]."""
        return self._t_in

    def update(self, t: float, inside: bool, dt: float) -> bool:
        """Record one sample; True once the stay has lasted ``hold`` seconds.

        Parameters
        ----------
        t : float  sample time [s]
        inside : bool  the tracked point is within the radius at t
        dt : float  sample period [s]; sets the floating-point tolerance on the elapsed time
        """
        if not inside:
            self._t_in = None
            return False
        if self._t_in is None:
            self._t_in = float(t)
        return t - self._t_in >= self.hold - _HOLD_TOLERANCE_FRACTION * dt


# --------------------------------------------------------------------------- reference
class Reference:
    """Stateful reference generator; call :meth:`sample` once per controller step, in order.

    Build it with :func:`make_reference`.

    A waypoint mission tracks, by default, Agent 1 against its slot WP_i + d̄_1: the paper
    writes ε_P = |WP_i - r_1|, but WP_i is a position of the reference point (Table 4's
    z = -11.39 m is the CoG height of Test Case 1, where Agent 1 flies 3.61 m higher and 5 m
    to the side), so Agent 1 could never come within 0.5 m of WP_i itself; its desired
    position r_r + d̄_1 is what the rule can mean. ``waypoint_target = 'cog'`` compares the
    CoG with WP_i instead. The hold of waypoint 0 may begin at ``t_start``.

    The switch to the next segment waits, in addition, until the current segment has ended
    (the reference at rest on the waypoint), so that every segment starts from rest and r, v,
    a stay continuous. In the paper's missions this never binds (a 5 s hold within 0.5 m is
    only possible once the reference has arrived).
    """

    def __init__(self, spec: ReferenceSpec, cog0, d_bar, px4: PX4Params, shaper=None):
        cog0 = np.array(cog0, dtype=float)
        d_bar = np.array(d_bar, dtype=float)
        if cog0.shape != (3,) or not np.all(np.isfinite(cog0)):
            raise ValueError(f"cog0 = {cog0.tolist()!r}: expected 3 finite numbers [m]")
        if d_bar.ndim != 2 or d_bar.shape[1] != 3 or d_bar.shape[0] < 1 or not np.all(np.isfinite(d_bar)):
            raise ValueError(f"d_bar = {d_bar.tolist()!r}: expected finite offsets of shape (nv, 3) [m]")
        self.spec = spec
        self.px4 = px4
        self.cog0 = cog0
        self.d_bar = d_bar
        self.waypoints = np.array(spec.waypoints, dtype=float).reshape(-1, 3)
        if spec.kind in SHAPED_KINDS and shaper is None:
            raise ScenarioError("reference.kind", spec.kind,
                                "a shaped reference needs its scenario: build it with make_reference(..., scenario=sc)")
        self.shaper = shaper  # tabulates the shaped kinds' segments (control.shaping.Shaper)
        if self.mission and (spec.kind == "px4" or (spec.kind == "sdc-governor" and spec.base == "px4")):
            for p0, p1 in zip(self.waypoints[:-1], self.waypoints[1:]):
                px4_segment_limits(p0, p1, px4)  # refuse bad limits now, not mid-flight
        self._hold = HoldRule(spec.waypoint_hold)
        self.reset()

    @property
    def mission(self) -> bool:
        """True for a waypoint mission, False for a single move by ``offset``."""
        return self.waypoints.shape[0] > 0

    def reset(self) -> None:
        """Back to the initial state: waypoint 0 (or the single move), no hold in progress."""
        self._hold.reset()
        self._index = 0
        self._finished = False
        self._t_last = -math.inf
        self.reached_times: list[float] = []  # time each waypoint was reached [s]
        if self.mission:
            p = self.waypoints[0]
            self._segment = StepSegment(p, p, -math.inf)
        else:
            self._segment = self._make_segment(self.cog0, self.cog0 + self.spec.offset, self.spec.t_start)

    def _make_segment(self, p0, p1, t0) -> _Segment:
        kind = self.spec.kind
        if kind in SHAPED_KINDS:
            h, table = self.shaper.tabulate(p0, p1)
            return TabulatedSegment(p0, p1, t0, h, table)
        return base_segment(kind, p0, p1, t0, self.spec.duration, self.px4)

    def sample(self, t: float, r_vehicles, r_cog, dt: float) -> ReferenceSample:
        """Reference at time t, after applying the waypoint rule to this step's positions.

        Parameters
        ----------
        t : float  [s], non-decreasing from call to call
        r_vehicles : ndarray, shape (nv, 3)  [m]  vehicle positions (Agent 1 first)
        r_cog : ndarray, shape (3,)  [m]  formation CoG
        dt : float  [s]  controller period (tolerance of the hold timer)

        Returns
        -------
        ReferenceSample
            r, v, a of P_r; the active waypoint's index; ``finished`` once the last
            waypoint has been reached.
        """
        if t < self._t_last:
            raise ValueError(f"t = {t!r}: reference samples must come in time order "
                             f"(last was {self._t_last!r})")
        self._t_last = t
        if self.mission and not self._finished and t >= self.spec.t_start:
            self._apply_waypoint_rule(t, np.asarray(r_vehicles, dtype=float),
                                      np.asarray(r_cog, dtype=float), dt)
        r, v, a = self._segment.evaluate(t)
        return ReferenceSample(r=r, v=v, a=a, waypoint_index=self._index, finished=self._finished)

    def _apply_waypoint_rule(self, t, r_vehicles, r_cog, dt):
        wp = self.waypoints[self._index]
        if self.spec.waypoint_target == "agent1":
            error = np.linalg.norm(wp + self.d_bar[0] - r_vehicles[0])
        else:
            error = np.linalg.norm(wp - r_cog)
        held = self._hold.update(t, bool(error < self.spec.waypoint_radius), dt)
        if not held or t < self._segment.t_end:
            return
        self.reached_times.append(float(t))
        self._hold.reset()
        if self._index == self.waypoints.shape[0] - 1:
            self._finished = True
            return
        self._index += 1
        self._segment = self._make_segment(wp, self.waypoints[self._index], t)


def base_segment(kind: str, p0, p1, t0: float, duration: float, px4: PX4Params) -> _Segment:
    """The closed-form segment of a 'step', 'quintic' or 'px4' move from p0 to p1 at t0."""
    if kind == "step":
        return StepSegment(p0, p1, t0)
    if kind == "quintic":
        return QuinticSegment(p0, p1, t0, duration)
    if kind == "px4":
        return SCurveSegment(p0, p1, t0, *px4_segment_limits(p0, p1, px4))
    raise ValueError(f"kind = {kind!r}: not a closed-form profile (step, quintic, px4)")


# reference kinds tabulated once per segment by slungload.control.shaping before the flight
SHAPED_KINDS = ("sdc-governor", "swing-limited")


def make_reference(spec: ReferenceSpec, cog0, d_bar, px4: PX4Params, scenario=None) -> Reference:
    """Reference generator for a scenario.

    Parameters
    ----------
    spec : ReferenceSpec
    cog0 : ndarray, shape (3,)  [m]  formation CoG at t = 0 (start of a single move)
    d_bar : ndarray, shape (nv, 3)  [m]  Lemma 1 offsets d̄_i (Agent 1's slot for waypoints)
    px4 : PX4Params  limits of the 'px4' profile
    scenario : Scenario, optional  needed by the shaped kinds (``SHAPED_KINDS``): the trim's
        cable plane and pendulum depth, the governor's budgets, the controller period

    Returns
    -------
    Reference
    """
    shaper = None
    if spec.kind in SHAPED_KINDS and scenario is not None:
        from slungload.control.shaping import Shaper

        shaper = Shaper.for_scenario(scenario, spec, px4)
    return Reference(spec, cog0, d_bar, px4, shaper)
