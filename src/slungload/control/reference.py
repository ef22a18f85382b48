"""Reference-point trajectories P_r(t): step, minimum-jerk, PX4 jerk-limited, waypoint missions.

The reference point P_r is what the formation's CoG tracks; vehicle i's desired position is
r_r + d̄_i (Section 3.3.2). Kinds (``ReferenceSpec.kind``):

- ``'step'``: Section 3.3.1 literally: r_r = r(0) for t < t_start, r(0) + offset afterwards;
  v_r = a_r = 0 at every instant (the jump is not differentiated).
- ``'quintic'``: minimum-jerk point-to-point move of fixed ``duration``; r, v, a continuous.
- ``'px4'``: a time-optimal, rest-to-rest, jerk-limited S-curve along the straight segment,
  the profile PX4's auto mode flies between two stops: speed <= MPC_XY_CRUISE, acceleration
  <= MPC_ACC_HOR, jerk <= MPC_JERK_AUTO.

- ``'sdc-governor'``, ``'swing-limited'``, ``'swing-optimal'``, ``'closed-loop-optimal'``: shaped references (slungload.control.shaping),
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

One implementation, two callers. Planning runs once, in Python: every segment the run can fly
(the S-curve's phase knots, a shaped kind's table) becomes one SEG_* row before the flight.
Evaluation and the waypoint/hold state machine are the compiled kernels
:func:`segment_evaluate` and :func:`reference_sample`, on the arrays a :class:`Reference` owns
(``consts`` RC_*, ``segments`` SEG_* rows, ``waypoints``, ``state`` RS_*, ``out`` RO_*):
:meth:`Reference.sample` calls them, and the compiled loop (sim/fast_loops.py) calls them on
the same object's :attr:`Reference.arrays`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from slungload.control.interfaces import ReferenceSample
from slungload.layout import offsets
from slungload.scenario.spec import PX4Params, ReferenceSpec, ScenarioError

# Sample times are multiples of the controller period computed in floating point; a hold of
# exactly waypoint_hold seconds must not be missed by one sample because 15.0 - 10.0 came out
# as 4.999999999. The tolerance is this fraction of the controller period.
HOLD_TOLERANCE_FRACTION = 1e-6

# --------------------------------------------------------------------------- layouts
# S-curve profile (SCurve.packed): distance, duration, then for each of the first four phases
# its start time (knot), the position, speed and acceleration there, and its jerk
SCV_DISTANCE, SCV_DURATION, SCV_KNOTS, SCV_S0, SCV_V0, SCV_A0, SCV_JERKS, SCV_SIZE = offsets(
    ("distance", 1), ("duration", 1), ("knots", 4), ("s0", 4), ("v0", 4), ("a0", 4), ("jerks", 4))
# one segment (Segment.row): kind (KIND_*), rest positions before and after, duration (t_end - t0),
# the S-curve's direction and profile, the table's spacing and number of rows; a tabulated
# segment's rows (TR_* each) follow at SEG_SIZE
SEG_KIND, SEG_P0, SEG_P1, SEG_DURATION, SEG_DIR, SEG_CURVE, SEG_H, SEG_N, SEG_SIZE = offsets(
    ("kind", 1), ("p0", 3), ("p1", 3), ("duration", 1), ("direction", 3), ("curve", SCV_SIZE), ("h", 1), ("n", 1))
TR_R, TR_V, TR_A, TR_SIZE = offsets(("r", 3), ("v", 3), ("a", 3))  # one table row
KIND_STEP, KIND_QUINTIC, KIND_SCURVE, KIND_TABLE = range(4)
# reference constants (Reference.consts): mission (1) or single move (0), t_start, waypoint
# radius, hold, what the rule tracks (TARGET_*), Agent 1's slot offset d̄_1
RC_MISSION, RC_T_START, RC_RADIUS, RC_HOLD, RC_TARGET, RC_SLOT, RC_SIZE = offsets(
    ("mission", 1), ("t_start", 1), ("radius", 1), ("hold", 1), ("target", 1), ("slot", 3))
TARGET_AGENT1, TARGET_COG = 0, 1
# reference state (Reference.state): active waypoint (= active segment row), finished, start of
# the current stay inside the radius (NaN: outside), last sample time, active segment's t0 and
# t_end; the time each waypoint was reached follows at RS_SIZE (one slot per waypoint)
RS_INDEX, RS_FINISHED, RS_T_IN, RS_T_LAST, RS_T0, RS_T_END, RS_SIZE = offsets(
    ("index", 1), ("finished", 1), ("t_in", 1), ("t_last", 1), ("t0", 1), ("t_end", 1))
# one sample (Reference.out): r, v, a of P_r, active waypoint, finished
RO_R, RO_V, RO_A, RO_INDEX, RO_FINISHED, RO_SIZE = offsets(
    ("r", 3), ("v", 3), ("a", 3), ("index", 1), ("finished", 1))


# --------------------------------------------------------------------------- 1-D profiles
@njit(cache=True, inline="always")
def _minimum_jerk(tau):
    """s and its first three derivatives at τ (clamped to [0, 1]); see :func:`minimum_jerk`."""
    x = min(max(tau, 0.0), 1.0)
    s = x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x)
    ds = 30.0 * x ** 2 * (1.0 - x) ** 2
    d2s = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    d3s = 60.0 * (1.0 - 6.0 * x + 6.0 * x * x) if 0.0 < tau < 1.0 else 0.0
    return s, ds, d2s, d3s


@njit(cache=True)
def _minimum_jerk_many(tau, out):
    for i in range(tau.size):
        out[0, i], out[1, i], out[2, i], out[3, i] = _minimum_jerk(tau[i])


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
    tau = np.asarray(tau, dtype=float)
    out = np.empty((4, tau.size))
    _minimum_jerk_many(np.ascontiguousarray(tau.reshape(-1)), out)
    return tuple(o.reshape(tau.shape) for o in out)


@njit(cache=True, inline="always")
def _scurve(p, o, tau):
    """Position, speed, acceleration and jerk at τ after the start of the S-curve packed at
    p[o:o + SCV_SIZE]. The second half is the mirror image of the first (s(τ) = D - s(T - τ)),
    so the profile ends exactly on the target at rest."""
    T = p[o + SCV_DURATION]
    mirrored = tau > 0.5 * T
    x = min(max(T - tau if mirrored else tau, 0.0), 0.5 * T)
    k = 0  # the phase x is in: the last knot <= x
    for m in range(4):
        if p[o + SCV_KNOTS + m] <= x:
            k = m
    dt = x - p[o + SCV_KNOTS + k]
    s0, v0, a0, jk = p[o + SCV_S0 + k], p[o + SCV_V0 + k], p[o + SCV_A0 + k], p[o + SCV_JERKS + k]
    pos = s0 + v0 * dt + a0 * dt ** 2 / 2 + jk * dt ** 3 / 6
    vel = v0 + a0 * dt + jk * dt ** 2 / 2
    acc = a0 + jk * dt
    if mirrored:
        pos = p[o + SCV_DISTANCE] - pos
        acc = -acc  # the jerk of the mirrored a(T - τ) keeps jk's sign
    if tau >= T:
        pos = p[o + SCV_DISTANCE]
    elif tau <= 0.0:
        pos = 0.0
    if not (0.0 < tau < T):
        return pos, 0.0, 0.0, 0.0
    return pos, vel, acc, jk


@njit(cache=True)
def _scurve_many(p, tau, out):
    for i in range(tau.size):
        out[0, i], out[1, i], out[2, i], out[3, i] = _scurve(p, 0, tau[i])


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

    ``packed`` (SCV_*) is the profile the compiled evaluation reads.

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
        packed = np.zeros(SCV_SIZE)
        packed[SCV_DISTANCE], packed[SCV_DURATION] = D, self.duration
        packed[SCV_JERKS:SCV_JERKS + 4] = (j, 0.0, -j, 0.0)
        knot, s0, v0, a0 = 0.0, 0.0, 0.0, 0.0
        for k in range(4):
            packed[SCV_KNOTS + k], packed[SCV_S0 + k], packed[SCV_V0 + k], packed[SCV_A0 + k] = knot, s0, v0, a0
            dt, jk = durations[k], packed[SCV_JERKS + k]
            s0, v0, a0 = (s0 + v0 * dt + a0 * dt**2 / 2 + jk * dt**3 / 6, v0 + a0 * dt + jk * dt**2 / 2,
                          a0 + jk * dt)
            knot += dt
        object.__setattr__(self, "packed", packed)

    def evaluate(self, tau):
        """Position, speed, acceleration and jerk at time τ after the start.

        Parameters
        ----------
        tau : float or ndarray  [s]

        Returns
        -------
        s, v, a, j : ndarray, same shape as tau  [m], [m/s], [m/s^2], [m/s^3]
        """
        tau = np.asarray(tau, dtype=float)
        out = np.empty((4, tau.size))
        _scurve_many(self.packed, np.ascontiguousarray(tau.reshape(-1)), out)
        return tuple(o.reshape(tau.shape) for o in out)


def _acceleration_phase(v_peak: float, a_max: float, j_max: float) -> tuple[float, float]:
    """Jerk and constant-acceleration durations of the fastest rest -> v_peak transition."""
    if v_peak * j_max >= a_max * a_max:
        t_j = a_max / j_max
        return t_j, v_peak / a_max - t_j
    return math.sqrt(v_peak / j_max), 0.0


def hermite5(tau, h, y0, d0, dd0, y1, d1, dd1):
    """Quintic Hermite interpolant on one table interval and its first two derivatives.

    The unique quintic y(τ) on τ in [0, 1] (time t = t_k + τ h) with y, ẏ, ÿ equal to
    (y0, d0, dd0) at τ = 0 and (y1, d1, dd1) at τ = 1. Between samples of r, v, a it gives
    r, ṙ, r̈ with ṙ, r̈ the exact derivatives of r (C² across samples) and, at τ = 0 or 1, the
    sample itself. Plain arithmetic, so it takes scalars or arrays; :func:`segment_evaluate`
    runs this very function, compiled.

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


_hermite5 = njit(cache=True, inline="always")(hermite5)


# --------------------------------------------------------------------------- segment kernel
@njit(cache=True, inline="always")
def _rest(row, at, out):
    """out: at rest on the position stored at row[at:at + 3]."""
    for k in range(3):
        out[RO_R + k] = row[at + k]
        out[RO_V + k] = 0.0
        out[RO_A + k] = 0.0


@njit(cache=True, inline="always")
def segment_evaluate(row, t0, t_end, t, out):
    """r, v, a of P_r at t on the segment ``row`` (SEG_*) started at t0, into out (RO_R, RO_V, RO_A).

    Step: p0 before t0, p1 from t0 on, v = a = 0. Quintic: p0 + (p1 - p0) s((t - t0)/T).
    S-curve: p0 + u s(t - t0), exactly p1 from t_end on. Tabulated: the quintic Hermite between
    the samples at t0 + k h, at rest on p0 before t0 and on p1 from the last sample on.
    """
    kind = int(row[SEG_KIND])
    if kind == KIND_STEP:
        _rest(row, SEG_P1 if t >= t0 else SEG_P0, out)
        return
    if kind == KIND_QUINTIC:
        T = row[SEG_DURATION]
        s, ds, d2s, _ = _minimum_jerk((t - t0) / T)
        for k in range(3):
            d = row[SEG_P1 + k] - row[SEG_P0 + k]
            out[RO_R + k] = row[SEG_P0 + k] + d * s
            out[RO_V + k] = d * (ds / T)
            out[RO_A + k] = d * (d2s / T ** 2)
        return
    if t >= t_end:  # land exactly on the target, not p0 + u |p1 - p0|
        _rest(row, SEG_P1, out)
        return
    if kind == KIND_TABLE:
        if t < t0:
            _rest(row, SEG_P0, out)
            return
        h = row[SEG_H]
        x = (t - t0) / h
        j = min(max(int(math.floor(x)), 0), int(row[SEG_N]) - 2)
        tau = x - j
        a = SEG_SIZE + TR_SIZE * j
        b = a + TR_SIZE
        for k in range(3):
            out[RO_R + k], out[RO_V + k], out[RO_A + k] = _hermite5(
                tau, h, row[a + TR_R + k], row[a + TR_V + k], row[a + TR_A + k],
                row[b + TR_R + k], row[b + TR_V + k], row[b + TR_A + k])
        return
    pos, vel, acc, _ = _scurve(row, SEG_CURVE, t - t0)  # KIND_SCURVE
    for k in range(3):
        u = row[SEG_DIR + k]
        out[RO_R + k] = row[SEG_P0 + k] + u * pos
        out[RO_V + k] = u * vel
        out[RO_A + k] = u * acc


# --------------------------------------------------------------------------- 3-D segments
class Segment:
    """A move of P_r from p0 to p1 starting at t0, planned into one SEG_* ``row``; at rest on p1
    from ``t_end`` = t0 + duration on. :meth:`evaluate` runs the compiled :func:`segment_evaluate`."""

    def __init__(self, p0, p1, t0: float, kind: int, duration: float, extra: int = 0):
        self.p0 = np.array(p0, dtype=float)
        self.p1 = np.array(p1, dtype=float)
        self.t0 = float(t0)
        self.duration = float(duration)
        self.t_end = self.t0 + self.duration
        self.row = np.zeros(SEG_SIZE + extra)
        self.row[SEG_KIND], self.row[SEG_DURATION] = kind, self.duration
        self.row[SEG_P0:SEG_P0 + 3], self.row[SEG_P1:SEG_P1 + 3] = self.p0, self.p1

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """r, v, a of P_r at t  [m], [m/s], [m/s^2]."""
        out = np.empty(RO_SIZE)
        segment_evaluate(self.row, self.t0, self.t_end, float(t), out)
        return out[RO_R:RO_R + 3], out[RO_V:RO_V + 3], out[RO_A:RO_A + 3]


class StepSegment(Segment):
    """r_r = p0 before t0 and p1 from t0 on (Section 3.3.1's step); v_r = a_r = 0."""

    def __init__(self, p0, p1, t0):
        super().__init__(p0, p1, t0, KIND_STEP, 0.0)


class QuinticSegment(Segment):
    """Minimum-jerk move of fixed duration T: r = p0 + (p1 - p0) s((t - t0)/T)."""

    def __init__(self, p0, p1, t0, duration: float):
        super().__init__(p0, p1, t0, KIND_QUINTIC, duration)


class SCurveSegment(Segment):
    """:class:`SCurve` along the unit vector from p0 to p1."""

    def __init__(self, p0, p1, t0, v_max: float, a_max: float, j_max: float):
        d = np.asarray(p1, dtype=float) - np.asarray(p0, dtype=float)
        length = float(np.linalg.norm(d))
        self.direction = d / length if length > 0 else np.zeros(3)
        self.profile = SCurve(length, v_max, a_max, j_max)
        super().__init__(p0, p1, t0, KIND_SCURVE, self.profile.duration)
        self.row[SEG_DIR:SEG_DIR + 3] = self.direction
        self.row[SEG_CURVE:SEG_CURVE + SCV_SIZE] = self.profile.packed


class TabulatedSegment(Segment):
    """A move sampled on a uniform grid: (r, v, a) at t0 + k h, k = 0 .. n-1, interpolated
    by :func:`hermite5` between samples; at rest on p0 before t0 and on p1 from the last sample on.

    The one generic kind the shaped references (slungload.control.shaping) produce, once per
    segment before the flight.

    Parameters
    ----------
    p0, p1 : (3,)  [m]  rest positions before and after; the table should start on p0 and end on p1
    t0 : float  [s]  start
    h : float  [s]  sample spacing, > 0
    table : ndarray, shape (n, 9)  rows [r (3), v (3), a (3)] (TR_*), n >= 2
    """

    def __init__(self, p0, p1, t0, h: float, table):
        table = np.asarray(table, dtype=float)
        if table.ndim != 2 or table.shape[1] != TR_SIZE or table.shape[0] < 2 or not np.all(np.isfinite(table)):
            raise ValueError(f"table of shape {table.shape}: expected finite rows [r, v, a] (n >= 2, 9)")
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"h = {h!r}: expected a positive sample spacing [s]")
        n = table.shape[0]
        self.h = float(h)
        super().__init__(p0, p1, t0, KIND_TABLE, self.h * (n - 1), extra=TR_SIZE * n)
        self.row[SEG_H], self.row[SEG_N] = self.h, n
        self.row[SEG_SIZE:] = table.reshape(-1)
        self.table = self.row[SEG_SIZE:].reshape(n, TR_SIZE)
        self.table.setflags(write=False)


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
@njit(cache=True, inline="always")
def hold_update(t_in, t, inside, hold, dt):
    """One sample of :class:`HoldRule`: (start of the current stay or NaN, True once it lasted ``hold``)."""
    if not inside:
        return math.nan, False
    if math.isnan(t_in):
        t_in = t
    return t_in, t - t_in >= hold - HOLD_TOLERANCE_FRACTION * dt


class HoldRule:
    """'Within the radius for at least ``hold`` seconds' (Section 3.3.2), sample by sample.

    The hold starts at the first sample found inside and is complete at the first sample t
    with t - t_in >= hold while every sample since t_in was inside; one sample outside
    restarts it. Elapsed time is measured between sample times, so at 100 Hz a waypoint
    entered at t_in = 10.00 s is reached at exactly 15.00 s. The rule is the compiled
    :func:`hold_update` that :func:`reference_sample` applies too.
    """

    def __init__(self, hold: float):
        self.hold = float(hold)
        self._t_in = math.nan

    def reset(self) -> None:
        self._t_in = math.nan

    @property
    def t_in(self) -> float | None:
        """Time the current uninterrupted stay began, or None when outside [s]."""
        return None if math.isnan(self._t_in) else self._t_in

    def update(self, t: float, inside: bool, dt: float) -> bool:
        """Record one sample; True once the stay has lasted ``hold`` seconds.

        Parameters
        ----------
        t : float  sample time [s]
        inside : bool  the tracked point is within the radius at t
        dt : float  sample period [s]; sets the floating-point tolerance on the elapsed time
        """
        self._t_in, held = hold_update(self._t_in, float(t), bool(inside), self.hold, float(dt))
        return held


@njit(cache=True)
def reference_sample(t, r_vehicles, r_cog, dt, consts, segments, waypoints, state, out):
    """:meth:`Reference.sample` on its arrays: the waypoint rule, then the active segment at t.

    r_vehicles : (nv, 3) [m]  vehicle positions (Agent 1 = row 0); r_cog : (3,) [m]
    consts : RC_*; segments : SEG_* rows (row 0 the first segment, row k >= 1 the move from
    waypoint k - 1 to k); waypoints : (nw, 3); state : RS_* (+ nw reached times), updated in
    place; out : RO_*, written.
    """
    state[RS_T_LAST] = t
    if consts[RC_MISSION] != 0.0 and state[RS_FINISHED] == 0.0 and t >= consts[RC_T_START]:
        i = int(state[RS_INDEX])
        e2 = 0.0
        for k in range(3):
            if consts[RC_TARGET] == TARGET_AGENT1:  # Agent 1 against its slot WP_i + d̄_1
                e = waypoints[i, k] + consts[RC_SLOT + k] - r_vehicles[0, k]
            else:
                e = waypoints[i, k] - r_cog[k]
            e2 += e * e
        state[RS_T_IN], held = hold_update(state[RS_T_IN], t, math.sqrt(e2) < consts[RC_RADIUS],
                                           consts[RC_HOLD], dt)
        if held and t >= state[RS_T_END]:  # reached, and the segment there has ended
            state[RS_SIZE + i] = t
            state[RS_T_IN] = math.nan
            if i == waypoints.shape[0] - 1:
                state[RS_FINISHED] = 1.0
            else:
                state[RS_INDEX] = i + 1
                state[RS_T0] = t
                state[RS_T_END] = t + segments[i + 1, SEG_DURATION]
    segment_evaluate(segments[int(state[RS_INDEX])], state[RS_T0], state[RS_T_END], t, out)
    out[RO_INDEX] = state[RS_INDEX]
    out[RO_FINISHED] = state[RS_FINISHED]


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

    Every segment is planned here, once (a shaped kind's tables too); each starts when the
    rule switches to it. The arrays (:attr:`arrays`) are what :func:`reference_sample` runs on,
    from :meth:`sample` or from the compiled loop.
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
        self.waypoints = np.ascontiguousarray(np.array(spec.waypoints, dtype=float).reshape(-1, 3))
        if spec.kind in SHAPED_KINDS and shaper is None:
            raise ScenarioError("reference.kind", spec.kind,
                                "a shaped reference needs its scenario: build it with make_reference(..., scenario=sc)")
        self.shaper = shaper  # tabulates the shaped kinds' segments (control.shaping.Shaper)
        self.consts = np.zeros(RC_SIZE)
        self.consts[RC_MISSION] = 1.0 if self.mission else 0.0
        self.consts[RC_T_START], self.consts[RC_RADIUS] = spec.t_start, spec.waypoint_radius
        self.consts[RC_HOLD] = spec.waypoint_hold
        self.consts[RC_TARGET] = TARGET_AGENT1 if spec.waypoint_target == "agent1" else TARGET_COG
        self.consts[RC_SLOT:RC_SLOT + 3] = d_bar[0]
        if self.mission:  # at rest on waypoint 0, then the move from waypoint k - 1 to k
            wps = self.waypoints
            first = StepSegment(wps[0], wps[0], -math.inf)
            planned = [first] + [self._make_segment(a, b, 0.0) for a, b in zip(wps[:-1], wps[1:])]
        else:
            first = self._make_segment(self.cog0, self.cog0 + self.spec.offset, self.spec.t_start)
            planned = [first]
        self._t0, self._t_end = first.t0, first.t_end
        self.segments = np.zeros((len(planned), max(s.row.size for s in planned)))
        for k, s in enumerate(planned):  # a tabulated row is longer: the others are zero-padded
            self.segments[k, :s.row.size] = s.row
        self.state = np.zeros(RS_SIZE + self.waypoints.shape[0])
        self.out = np.zeros(RO_SIZE)
        self.reset()

    @property
    def mission(self) -> bool:
        """True for a waypoint mission, False for a single move by ``offset``."""
        return self.waypoints.shape[0] > 0

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(consts, segments, waypoints, state, out): :func:`reference_sample`'s arrays, shared
        with the compiled loop (it advances this object's state)."""
        return self.consts, self.segments, self.waypoints, self.state, self.out

    @property
    def reached_times(self) -> list[float]:
        """Time each waypoint reached so far was reached [s]."""
        n = int(self.state[RS_INDEX] + self.state[RS_FINISHED]) if self.mission else 0
        return [float(t) for t in self.state[RS_SIZE:RS_SIZE + n]]

    def reset(self) -> None:
        """Back to the initial state: waypoint 0 (or the single move), no hold in progress."""
        self.state[:] = 0.0
        self.state[RS_T_IN], self.state[RS_T_LAST] = math.nan, -math.inf
        self.state[RS_T0], self.state[RS_T_END] = self._t0, self._t_end
        self.out[:] = 0.0

    def _make_segment(self, p0, p1, t0) -> Segment:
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
        t = float(t)
        if t < self.state[RS_T_LAST]:
            raise ValueError(f"t = {t!r}: reference samples must come in time order "
                             f"(last was {float(self.state[RS_T_LAST])!r})")
        r_vehicles = np.ascontiguousarray(r_vehicles, dtype=float)
        r_cog = np.ascontiguousarray(r_cog, dtype=float)
        if r_vehicles.ndim != 2 or r_vehicles.shape[0] < 1 or r_vehicles.shape[1] != 3 or r_cog.shape != (3,):
            raise ValueError(f"r_vehicles of shape {r_vehicles.shape}, r_cog of shape {r_cog.shape}: "
                             "expected (nv, 3) and (3,) [m]")
        reference_sample(t, r_vehicles, r_cog, float(dt), *self.arrays)
        o = self.out
        return ReferenceSample(r=o[RO_R:RO_R + 3].copy(), v=o[RO_V:RO_V + 3].copy(), a=o[RO_A:RO_A + 3].copy(),
                               waypoint_index=int(o[RO_INDEX]), finished=bool(o[RO_FINISHED]))


def base_segment(kind: str, p0, p1, t0: float, duration: float, px4: PX4Params) -> Segment:
    """The closed-form segment of a 'step', 'quintic' or 'px4' move from p0 to p1 at t0."""
    if kind == "step":
        return StepSegment(p0, p1, t0)
    if kind == "quintic":
        return QuinticSegment(p0, p1, t0, duration)
    if kind == "px4":
        return SCurveSegment(p0, p1, t0, *px4_segment_limits(p0, p1, px4))
    raise ValueError(f"kind = {kind!r}: not a closed-form profile (step, quintic, px4)")


# reference kinds tabulated once per segment by slungload.control.shaping before the flight
SHAPED_KINDS = ("sdc-governor", "swing-limited", "swing-optimal", "closed-loop-optimal")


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
