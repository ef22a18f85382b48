"""``reference.kind = "closed-loop-optimal"``: the time-optimal rest-to-rest reference for a
controller's linearised closed loop (not in the paper).

The swing planners of :mod:`slungload.control.shaping` plan the load's motion as a free pendulum
and hand the controller the suspension points' path; the controller's own closed loop then adds
to the planned swing (the paper CTC by 5.8 % on TC1's 1.85° plan, docs/improved-controller.md)
and leaves a residual swing and tracking error that settle after the plan ends (t_m ≈ 0.4 s
after it). This planner plans the REFERENCE POINT r_r itself, for the closed loop it will be
flown in, so the bounds hold for the predicted flight, not for the pendulum.

What is linearised. ``reference.closed_loop = "ctc"``: the design-model plant (three point
masses on visco-elastic cables, no drag) with the continuous-time CTC (31)-(38) in the loop,
linearised about the trim (:func:`slungload.analysis.closed_loop.closed_loop_jacobian`, A, 18 x 18,
state X = [r_1, v_1, r_2, v_2, r_l, v_l]). The CTC reads the reference through ρ = r_r - r,
σ = v_r - ṙ, δ_i = r_r + d̄_i - r_i, ε_i = v_r - v_i (no acceleration feed-forward), so with
X_dev the deviation from the trim

    Ẋ_dev = A X_dev + B_r r_r + B_v v_r,   B_r = -A S_p,   B_v = -A S_v (position rows zeroed),

S_p (S_v) placing one vector in every position (velocity) block: moving the reference and every
position together is an equilibrium (translation invariance), and a common velocity changes
no relative velocity of the plant. The reference moves along the segment, r_r = p_0 + u s(t),
v_r = u ṡ. In the error coordinates e = X_dev - S_p u s (positions about the moving trim,
velocities absolute)

    ė = A e + (B_v - S_p) u ṡ                                                     (CL1)

driven by the reference's speed alone. ``reference.closed_loop = "ctc-lag"`` adds the flight
stack between the CTC's command and the vehicles' acceleration as a first-order lag τ
(:func:`slungload.analysis.linear.default_actuator_lag`, 0.05 s on TC1): with A_p the plant
alone (:func:`slungload.analysis.linear.plant_linearisation`) and K_c = (A - A_p)[v̇ rows] the
law's share, e gains the six applied accelerations a_f,

    ė = A_p e + P a_f - S_p u ṡ,   τ ȧ_f = K_c (e - S_v u ṡ) - a_f                (CL2)

(P places a_f in the v̇ rows; τ → 0 gives (CL1), a test checks it). On TC1 it predicts most of
what the hi-fi plant adds to the design model's swing on these plans (below).
``"ctc-stack"`` (analysis/reference_loop.py) replaces the lag by the flight stack as it is: per
vehicle, in the frame of its trim thrust, the tilt (two axes) follows the command through the
attitude and rate loops, e^{-d s}/(τ s + 1) fitted to the stack's own discrete attitude model
(τ 0.041 s, d 0.047 s plus half a controller period on TC1; d as an order-3 Padé approximant), the
thrust magnitude through the motors' lag. Measured on the hi-fi flights, the command-to-force
response along the move is a lag of 0.045 s after 0.05 s: the first-order 0.05 s lag of
"ctc-lag" has about half the stack's phase at the swing frequency. ``"sdc"``: the SDC's loop, with
the reference read as the SDC reads it (position to snap, ``LinearLoop.B_hi``); ``"sdc-stack"``
the same through the stack. In the loops with a stack ("ctc-lag", "ctc-stack", "sdc-stack") the
law's command before the stack (``LinearLoop.cmd``) is bounded like the vehicles' acceleration
and, with ``reference.jerk_max``, so is its rate (the rate the tilt set-point must follow; where
the law reads the snap the crackle enters it directly): the SDC's time-optimal plan otherwise
alternates its command at the authority at ~2.5 Hz, where the real stack (rate-limited, slower
than its fitted model above 2 Hz) does not follow (TC1 2°, no noise: 2.58° flown on a 2° plan;
2.056° with jerk_max 40, T 14.29 s). The CTC's plans do not reach the command bound (unchanged).
``reference.plan_drag``: the plant's drag (model.pointmass's, ISA density, still air) on the
predicted flight is an exogenous input of the loop (:func:`drag_offsets`, held over each grid
step), added to every bounded output; it is evaluated on the last plan's predicted body
velocities and carried to other durations T by the time scaling (drag ∝ 1/T² at the same grid
index), ``CL_DRAG_ITER`` passes after the drag-free plan, T bisected again about the last.
``reference.rest_share`` (default ``CL_REST_SHARE``) is the share of the t_m threshold the
predicted |[x; z]| may use from the arrival on. ``reference.rest_swing_deg`` (> 0) bounds the
predicted |ζ| from the arrival on: the t_m criterion does not contain the swing, and the CTC's
swing mode is barely damped, so a plan may leave ~0.2° swinging that the next segment of a
mission starts from (TC2: the diagonal segments overshot their 1.9° plans by 0.5° that way). s is a chain of five integrators (s, ṡ, s̈, s⃛, s⁗)
under a piecewise-constant crackle w = s⁽⁵⁾ on N = ``CL_GRID`` equal steps of T/N (the
reference's acceleration is then continuous, as with the swing-optimal plan, and a controller
that takes it as feed-forward sees no jump). z = [e; s, ..., s⁗] (23) is discretised exactly
(zero-order hold on w, matrix exponential): z_{k+1} = Φ z_k + Γ w_k, z_0 = 0, and every output
y_k = C z_k is linear in w: y_k = Σ_{j<k} C Φ^{k-1-j} Γ w_j (the Markov parameters, computed
once per T). The outputs, at every grid point k = 0..N + M (M = ``CL_TAIL`` steps after the
plan, w = 0 there):

- the swing ζ (:func:`slungload.metrics.indicators.swing_angle` linearised about the trim, by
  central differences of that one function): |ζ_k| ≤ ζ_max - ``reference.zeta_margin_deg``;
- every vehicle's acceleration (rows v̇_i of A e + B_v u ṡ): across the cable plane
  |n·v̇_i| ≤ P_max (``reference.lead_acc_max`` resolved, :func:`shaping.lead_acc_bound`), along
  the segment |u·v̇_i| ≤ P_max/|n·u| (the swing-optimal plan's bound on the suspension points;
  MPC_ACC_HOR's segment limit for a move in the plane);
- when ``reference.jerk_max`` = J > 0, every vehicle's jerk (the rows above times A_z: the rate
  its tilt must follow) |n·v⃛_i|, |u·v⃛_i| ≤ J;
- the reference's speed |ṡ_k| ≤ the segment's MPC_XY_CRUISE / vertical limit, and its
  acceleration |s̈_k| ≤ the vehicles' bound along the segment (without it the LP meets the
  bounds at the grid points with a reference that kicks between them: TC1 at 2°, a grid of 60,
  gave a linear swing of 2.72° between the grid points);
- terminal: the reference at rest on the target at T (s_N = D, ṡ_N..s⁗_N = 0), and the
  predicted t_m criterion |[x; z]| (ρ, σ, δ_i, ε_i, linear in e and ṡ) at most
  ``reference.rest_share`` (0.8) times its threshold 0.25 at k = N..N + M, as |each component| ≤ that over
  sqrt(n_a), n_a the components the move reaches (6 for TC1: the x-components). Not full rest:
  the CTC's slowest CoG mode (time constant 102 s on TC1) keeps ~0.06 m of ρ and δ_i after any
  plan of reasonable length, well within the criterion; with the tail covering more than one
  swing period the predicted |[x; z]| stays below the share afterwards (0.15 on TC1's 2° plan
  over 60 s). So t_m ≈ t_start + T.

The decision variables are not the crackles (their effect on s spans 10^11 from the first step
to the last, which the solver cannot resolve) but the coefficients of ṡ on the uniform quartic
B-splines inside [0, T] (:func:`_lp`): the same functions, rest to rest by construction. For a
given T this is an LP feasibility problem (HiGHS, interior point; rows scaled by their
bounds); T is bisected to ``shaping.OPT_REL_TOL`` between the swing bound 2 sqrt(D/(g tan ζ_b))
(across the plane) and a feasible duration, and at the shortest feasible T the plan with the
least peak |w| is kept. The plan is exact for the linear model at the grid points; between them
the bounds hold to the interpolation error (the tests check it on a fine grid). The swing
bound is linear (the small-angle ζ), so a margin in degrees covers what the linear model leaves
out (drag, the hi-fi vehicles' attitude and motor dynamics beyond the lag, the link delay, the
sampled controller). Measured on TC1 (15 m, ``lead_acc_max = "authority"``), the CTC's hi-fi
peak swing on the plan made for "ctc" at 2°: 2.27° (the point mass 2.05° with drag, 2.011°
without); for "ctc-lag" (predicted 2.004° in (CL2)): 2.097° at t_m 19.00 s, and at 1.9°
1.998° at t_m 19.32 s (docs/improved-controller.md).

A waypoint mission is planned per segment, from rest to rest (the closed loop is translation
invariant, so one A serves every segment; the waypoint rule's hold lets it come to rest).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slungload.analysis.reference_loop import LinearLoop, linear_loop  # noqa: F401  (the loop it plans for)
from slungload.scenario.spec import G0, PX4Params, ScenarioError

CL_GRID = 200  # grid steps of the closed-loop-optimal plan (its crackle is constant on each)
CL_TAIL = 100  # grid steps after the plan's end on which the predicted flight must stay at rest (> 1 swing period)
CL_TIME_LIMIT = 600.0  # [s] per LP (one takes 1-5 s on TC1); running out is an error, not infeasibility
CL_DRAG_ITER = 2  # reference.plan_drag: fixed-point passes after the drag-free plan
CL_REST_SHARE = 0.8  # reference.rest_share's default: the share of the t_m threshold the predicted |[x; z]| may use from T on


def _augmented(loop: LinearLoop, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A_z, b_z) of z = [e (n_e); s, ṡ, s̈, s⃛, s⁗] under the crackle w, (CL1)."""
    ne = loop.n_e
    Az = np.zeros((ne + 5, ne + 5))
    Az[:ne, :ne] = loop.A
    Az[:ne, ne + 1] = loop.B_ref @ u
    if loop.B_hi is not None:  # a law reading the reference's acceleration, jerk, snap
        for m in range(3):
            Az[:ne, ne + 2 + m] = loop.B_hi[:, :, m] @ u
    for i in range(4):
        Az[ne + i, ne + 1 + i] = 1.0
    bz = np.zeros(ne + 5)
    bz[ne + 4] = 1.0
    return Az, bz


def _outputs(loop: LinearLoop, u: np.ndarray, n: np.ndarray) -> dict:
    """Output rows C on z: 'zeta' (1), 'acc_n', 'acc_u' (2 each: the vehicles), 'speed' (1),
    'rest' (18: [x; z]), 'chain' (5), 'ref_acc' (1), 'jerk' (4: the acc rows' rates)."""
    ne = loop.n_e
    nz = ne + 5
    Az, _ = _augmented(loop, u)
    zeta = np.zeros((1, nz))
    zeta[0, :18] = loop.zeta_grad
    acc = np.zeros((6, nz))
    acc[:, :ne] = loop.acc_e
    acc[:, ne + 1] = loop.acc_v @ u
    if loop.acc_hi is not None:
        for m in range(3):
            acc[:, ne + 2 + m] = loop.acc_hi[:, :, m] @ u
    acc_n = np.vstack([n @ acc[0:3], n @ acc[3:6]])
    acc_u = np.vstack([u @ acc[0:3], u @ acc[3:6]])
    speed = np.zeros((1, nz))
    speed[0, ne + 1] = 1.0
    ref_acc = np.zeros((1, nz))
    ref_acc[0, ne + 2] = 1.0
    rest = np.zeros((18, nz))  # [ρ; σ; δ_1; ε_1; δ_2; ε_2], the t_m criterion's x and z, in e and ṡ
    wts = loop.weights
    for j, s in enumerate((0, 6, 12)):
        rest[0:3, s:s + 3] = -wts[j] * np.eye(3)  # ρ = r_r - r = -Σ w_j e_rj
        rest[3:6, s + 3:s + 6] = -wts[j] * np.eye(3)  # σ = v_r - ṙ
    rest[3:6, ne + 1] += u
    for i, s in enumerate((0, 6)):
        rest[6 + 6 * i:9 + 6 * i, s:s + 3] = -np.eye(3)  # δ_i = r_r + d̄_i - r_i = -e_ri
        rest[9 + 6 * i:12 + 6 * i, s + 3:s + 6] = -np.eye(3)  # ε_i = v_r - v_i
        rest[9 + 6 * i:12 + 6 * i, ne + 1] += u
    chain = np.zeros((5, nz))
    chain[:, ne:] = np.eye(5)
    jerk = np.vstack([acc_n, acc_u]) @ Az  # d/dt of the accelerations (no direct crackle term)
    out = {"zeta": zeta, "acc_n": acc_n, "acc_u": acc_u, "speed": speed, "rest": rest, "chain": chain,
           "ref_acc": ref_acc, "jerk": jerk}
    if loop.cmd is not None:  # the law's command before the flight stack, bounded like the acceleration
        cmd = np.zeros((6, nz))
        cmd[:, :ne] = loop.cmd[0]
        for m in range(4):
            cmd[:, ne + 1 + m] = loop.cmd[1][:, :, m] @ u
        out["cmd"] = np.vstack([n @ cmd[0:3], n @ cmd[3:6], u @ cmd[0:3], u @ cmd[3:6]])
        out["cmd_rate"] = out["cmd"] @ Az  # + the crackle's direct share, out["cmd"][:, ne + 4] w (in _lp)
    return out


def _discrete(Az: np.ndarray, bz: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Φ = e^{A dt}, Γ = ∫_0^dt e^{A τ} dτ b (zero-order hold), one matrix exponential; b (n,) or
    (n, m) (Γ of the same shape)."""
    from scipy.linalg import expm

    n = Az.shape[0]
    B = np.asarray(bz, float).reshape(n, -1)
    Mx = np.zeros((n + B.shape[1], n + B.shape[1]))
    Mx[:n, :n], Mx[:n, n:] = Az * dt, B * dt
    E = expm(Mx)
    return E[:n, :n], E[:n, n:].reshape(np.shape(bz))


def response(loop: LinearLoop, u, n, crackles, dt: float, tail: int = 0) -> np.ndarray:
    """z_k, k = 0..len(crackles) + tail, of (CL1) driven by the piecewise-constant crackle (w = 0
    after the plan), shape (K + 1, n_e + 5): the linear prediction of the flight at the grid points."""
    Az, bz = _augmented(loop, np.asarray(u, float))
    Phi, Gam = _discrete(Az, bz, dt)
    w = np.concatenate([np.asarray(crackles, float), np.zeros(tail)])
    z = np.zeros((w.size + 1, Phi.shape[0]))
    for k in range(w.size):
        z[k + 1] = Phi @ z[k] + Gam * w[k]
    return z


@dataclass(frozen=True)
class Bounds:
    """The bounds of one segment's LP (module docstring)."""

    zeta: float  # [rad] on the linear swing
    acc_n: float  # [m/s^2] vehicles' acceleration across the plane
    acc_u: float  # [m/s^2] along the segment
    speed: float  # [m/s] the reference's speed
    rest: float  # [mixed m, m/s] the predicted |[x; z]| from T on (as bounds on its active components)
    jerk: float = 0.0  # [m/s^3] the vehicles' jerk, across the plane and along the segment (0: none)
    rest_swing: float = 0.0  # [rad] the predicted |ζ| from T on (0: only the swing bound)


_BSPLINE = np.array([1.0, -4.0, 6.0, -4.0, 1.0])  # 4th derivative of the unit quartic B-spline on its 5 intervals


def drag_offsets(loop: LinearLoop, u, n, T: float, acc: np.ndarray, n_grid: int, tail: int) -> np.ndarray:
    """(K + 1, n_out) the outputs of _lp's rows driven by an exogenous acceleration acc (K, 9) on
    [v_1, v_2, v_l], held over each grid step of T/N (the drag; the reference at rest). The jerk
    rows leave out the drag's own rate (they bound the loop's response only)."""
    N, K = n_grid, n_grid + tail
    Az, _ = _augmented(loop, u)
    P = np.zeros((Az.shape[0], 9))  # the acceleration into the v rows
    P[np.r_[3:6, 9:12, 15:18], np.arange(9)] = 1.0
    Phi, Gd = _discrete(Az, P, T / N)
    C = _outputs(loop, u, n)
    rows = _rows(C)
    z = np.zeros(Az.shape[0])
    out = np.zeros((K + 1, rows.shape[0]))
    for k in range(K):
        z = Phi @ z + Gd @ acc[k]
        out[k + 1] = rows @ z
    # the vehicles' accelerations include the drag itself (v̇ = ... + a_d): the acc rows read ė
    accd = np.zeros((K + 1, rows.shape[0]))
    accd[:K, 1] = acc[:, 0:3] @ n
    accd[:K, 2] = acc[:, 3:6] @ n
    accd[:K, 3] = acc[:, 0:3] @ u
    accd[:K, 4] = acc[:, 3:6] @ u
    return out + accd


def _rows(C: dict) -> np.ndarray:
    """The LP's output rows: 0 ζ, 1-2 acc_n, 3-4 acc_u, 5 speed, 6-23 rest, 24 ref_acc, 25-28 jerk,
    29-32 the command across and along and 33-36 its rate (loops with a flight stack)."""
    extra = [C["cmd"], C["cmd_rate"]] if "cmd" in C else []
    return np.vstack([C["zeta"], C["acc_n"], C["acc_u"], C["speed"], C["rest"], C["ref_acc"], C["jerk"]] + extra)


def _lp(loop: LinearLoop, u, n, D: float, T: float, b: Bounds, n_grid: int, tail: int, smooth: bool,
        offset: np.ndarray | None = None):
    """Crackles [m/s^5] (n_grid,) of a feasible plan of duration T, or None (module docstring).

    Decision variables: the reference's speed ṡ = Σ_j c_j B_j(t), B_j the uniform quartic
    B-spline on the grid starting at step j (j = 0..N - 5, support 5 steps, ∫ B_j = dt). This is
    the same set of functions as a piecewise-constant crackle with s, ..., s⁗ zero at 0 and at
    T (B_j's 4th derivative is (1, -4, 6, -4, 1)/dt^4 on its 5 steps), with one equality left,
    Σ c_j dt = D; but c_j [m/s] are of the order of the speed, where the crackles themselves
    would span 10^11 from the first step to the last (the LP's conditioning).
    """
    from scipy.optimize import linprog

    N, K = n_grid, n_grid + tail
    nb = N - 4
    dt = T / N
    Az, bz = _augmented(loop, u)
    Phi, Gam = _discrete(Az, bz, dt)
    C = _outputs(loop, u, n)
    rows = _rows(C)
    # Markov parameters H_q = rows Φ^{q-1} Γ (response at step q to a unit crackle on step 0), then
    # the response to B_0: HB_q = Σ_i p_i H_{q-i} / dt^4
    H = np.zeros((K + 1, rows.shape[0]))
    g = Gam.copy()
    for q in range(1, K + 1):
        H[q] = rows @ g
        g = Phi @ g
    HB = np.zeros_like(H)
    for i, p in enumerate(_BSPLINE):
        HB[i:] += p * H[:K + 1 - i]
    HB /= dt**4
    # Y[k, o, j]: output o at step k per c_j; Toeplitz in k - j
    kk = np.arange(K + 1)[:, None] - np.arange(nb)[None, :]
    Y = np.where((kk >= 1)[:, :, None], HB[np.clip(kk, 0, K)], 0.0)  # (K+1, nb, n_out)
    Y = np.transpose(Y, (0, 2, 1))
    if "cmd" in C:  # the command's rate has a direct term in the crackle where the law reads the snap
        ne = loop.n_e
        for i, p in enumerate(_BSPLINE):  # crackle on step k per c_j: p_{k-j} / dt^4
            k = np.arange(nb) + i
            Y[k, 33:37, np.arange(nb)] += C["cmd"][:, ne + 4][None, :] * p / dt**4
    blocks, rhs = [], []

    def bound(sel, k_rows, limit):  # |y + offset| <= limit
        M = Y[k_rows][:, sel, :].reshape(-1, nb) / limit
        off = np.zeros(M.shape[0]) if offset is None else offset[k_rows][:, sel].reshape(-1) / limit
        blocks.extend([M, -M])
        rhs.extend([1.0 - off, 1.0 + off])

    all_k = np.arange(K + 1)
    bound([0], all_k, b.zeta)
    if b.rest_swing > 0:  # no residual swing from the arrival on (the next segment starts from it)
        bound([0], np.arange(N, K + 1), b.rest_swing)
    bound([1, 2], all_k, b.acc_n)
    bound([3, 4], all_k, b.acc_u)
    bound([5], np.arange(N + 1), b.speed)
    bound([24], np.arange(N + 1), b.acc_u)  # the reference point's own acceleration
    if b.jerk > 0:
        bound([25, 26, 27, 28], all_k, b.jerk)
    if "cmd" in C:
        bound([29, 30], all_k, b.acc_n)
        bound([31, 32], all_k, b.acc_u)
        if b.jerk > 0:  # the rate the tilt set-point must follow
            bound([33, 34, 35, 36], all_k, b.jerk)
    # |[x; z]| ≤ rest through |each component| ≤ rest/sqrt(n_a), n_a the components the move reaches
    mag = np.max(np.abs(Y[N:K + 1][:, 6:24, :]), axis=(0, 2))
    active = [6 + i for i in np.flatnonzero(mag > 1e-9 * max(float(np.max(mag)), 1e-300))]
    bound(active, np.arange(N, K + 1), b.rest / math.sqrt(max(len(active), 1)))
    A_ub = np.vstack(blocks)
    b_ub = np.concatenate(rhs)
    A_eq = np.full((1, nb), dt / D)  # s(T) = Σ c_j dt = D
    b_eq = np.array([1.0])
    if smooth:  # ±(peak-scaled crackle of step i) - m ≤ 0, minimise m
        W = np.zeros((N, nb))
        for i, p in enumerate(_BSPLINE):
            W[np.arange(nb) + i, np.arange(nb)] = p
        W *= T / D  # crackle · T^... : the crackle in units of D/(T dt^4), of order 1
        A_ub = np.vstack([np.hstack([A_ub, np.zeros((A_ub.shape[0], 1))]),
                          np.hstack([W, -np.ones((N, 1))]), np.hstack([-W, -np.ones((N, 1))])])
        b_ub = np.concatenate([b_ub, np.zeros(2 * N)])
        A_eq = np.hstack([A_eq, np.zeros((1, 1))])
    cost = np.zeros(nb + (1 if smooth else 0))
    if smooth:
        cost[-1] = 1.0
    bnds = [(None, None)] * nb + ([(0.0, None)] if smooth else [])
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bnds, method="highs-ipm",
                  options={"time_limit": CL_TIME_LIMIT})
    if res.status == 1:  # a time limit taken as infeasibility would make the plan depend on the load
        raise RuntimeError(f"closed-loop-optimal: an LP at T = {T:.4g} s ran out of its {CL_TIME_LIMIT:g} s "
                           f"({res.message})")
    if res.status != 0:  # infeasible (2), or numerical trouble at the boundary (4): taken as infeasible
        return None
    c = np.asarray(res.x[:nb], dtype=float)
    return np.convolve(c, _BSPLINE) / dt**4  # the crackle on each of the N steps [m/s^5]


def closed_loop_segment(loop: LinearLoop, p0, p1, n, zeta_max_deg: float, zeta_margin_deg: float, px4: PX4Params,
                        lead_acc_max: float, jerk_max: float = 0.0, g: float = G0, n_grid: int = CL_GRID,
                        tail: int = CL_TAIL, rest_share: float = CL_REST_SHARE, plan_drag: bool = False,
                        rest_swing_deg: float = 0.0):
    """The closed-loop-optimal plan of one rest-to-rest segment, a :class:`shaping.SegmentPlan`
    with no lead (its r is the reference point: p0 + u s(t))."""
    key = (loop.key, tuple(np.asarray(p0, float)), tuple(np.asarray(p1, float)), tuple(np.asarray(n, float)),
           float(zeta_max_deg), float(zeta_margin_deg), px4, float(lead_acc_max), float(jerk_max), float(g), int(n_grid),
           int(tail), float(rest_share), bool(plan_drag), float(rest_swing_deg))
    from slungload.control.plancache import memo

    return memo("closed-loop-optimal", key,
                lambda: _segment(loop, p0, p1, n, zeta_max_deg, zeta_margin_deg, px4, lead_acc_max, jerk_max, g,
                                 n_grid, tail, rest_share, plan_drag, rest_swing_deg))


def _with_drag(loop, u, n, length, b, n_grid, tail, T0, crackles0):
    """One pass of ``reference.plan_drag``: the plant's drag on the predicted flight of the plan
    (T0, crackles0) is the LP's exogenous input (:func:`drag_offsets`), carried to any other
    duration T by the plan's time scaling (velocities ∝ 1/T, the quadratic drag ∝ 1/T², at the same
    grid index); T is bisected again about T0. Returns (T, crackles)."""
    N, K = n_grid, n_grid + tail
    z = response(loop, u, n, crackles0, T0 / N, tail=tail)
    acc0 = loop.drag_acc(z[:K, np.r_[3:6, 9:12, 15:18]])

    def lp(T, smooth=False):
        off = drag_offsets(loop, u, n, T, acc0 * (T0 / T) ** 2, n_grid, tail)
        return _lp(loop, u, n, length, T, b, n_grid, tail, smooth, off)

    t_lo, t_hi = 0.97 * T0, 1.03 * T0
    while lp(t_hi) is None:
        t_lo, t_hi = t_hi, 1.1 * t_hi
        if t_hi > 10 * T0:
            raise RuntimeError(f"closed-loop-optimal: no plan with the drag within {t_hi:.4g} s")
    while lp(t_lo) is not None and t_lo > 1e-3:
        t_hi, t_lo = t_lo, 0.9 * t_lo
    return _shortest_plan(lp, t_lo, t_hi)


def _shortest_plan(lp, t_lo: float, t_hi: float):
    """(T, crackles): the shortest feasible duration in the bracket (shaping.shortest_feasible) and
    its plan with the least peak crackle, or any feasible one where the interior point stalls on
    that objective this close to the boundary."""
    from slungload.control.shaping import shortest_feasible

    T = shortest_feasible(lp, t_lo, t_hi)
    crackles = lp(T, smooth=True)
    return T, (lp(T) if crackles is None else crackles)


def _segment(loop, p0, p1, n, zeta_max_deg, zeta_margin_deg, px4, lead_acc_max, jerk_max, g, n_grid, tail,
             rest_share=CL_REST_SHARE, plan_drag=False, rest_swing_deg=0.0):
    from slungload.control.reference import px4_segment_limits
    from slungload.control.shaping import _MIN_ACROSS, SegmentPlan, _segment_frame, rest_to_rest_time

    p0, p1, n, length, u, across = _segment_frame(p0, p1, n)
    v_max, a_px4, _ = px4_segment_limits(p0, p1, px4)
    zeta_b = zeta_max_deg - zeta_margin_deg
    if not zeta_b > 0:
        raise ScenarioError("reference.zeta_margin_deg", zeta_margin_deg,
                            f"leaves no swing to plan with below reference.zeta_max_deg = {zeta_max_deg:g}")
    if length == 0.0:
        return SegmentPlan(p0, p1, u, n, 0.0, 0.0, math.nan, math.nan, v_max, 0.0, None, 0.0,
                           np.zeros(1), np.zeros(0))
    acc_u = lead_acc_max / across if across > _MIN_ACROSS else a_px4
    b = Bounds(zeta=math.radians(zeta_b), acc_n=float(lead_acc_max), acc_u=float(acc_u), speed=float(v_max),
               rest=float(rest_share) * loop.threshold, jerk=float(jerk_max),
               rest_swing=math.radians(rest_swing_deg))
    lp = lambda T, smooth=False: _lp(loop, u, n, length, T, b, n_grid, tail, smooth)  # noqa: E731
    a_load = g * math.tan(b.zeta) / across if across > _MIN_ACROSS else a_px4
    a_lo = min(a_load, acc_u)
    t_lo = rest_to_rest_time(length, a_lo, v_max)
    t_hi = 1.1 * t_lo  # the plans land within 10 % of the pendulum's bound (TC1 and TC2); widened if not
    while lp(t_hi) is None:
        t_lo, t_hi = t_hi, t_hi + 2.0 * (t_hi - t_lo)
        if t_hi > 1e4:
            raise ScenarioError("reference.zeta_max_deg", zeta_max_deg, "no closed-loop-optimal plan within 10^4 s")
    while lp(t_lo) is not None and t_lo > 1e-3:  # the bound is the pendulum's: not a proof for the loop
        t_hi, t_lo = t_lo, 0.5 * t_lo
    t_hi, crackles = _shortest_plan(lp, t_lo, t_hi)
    for _ in range(CL_DRAG_ITER if plan_drag else 0):  # the drag on the last plan's predicted flight, fixed
        t_hi, crackles = _with_drag(loop, u, n, length, b, n_grid, tail, t_hi, crackles)
    return SegmentPlan(p0, p1, u, n, 0.0, b.acc_u, math.nan, math.nan, v_max, 0.0, None, float(t_hi),
                       np.linspace(0.0, t_hi, n_grid + 1), crackles)
