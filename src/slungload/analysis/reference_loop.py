"""The linearised closed loop a reference is planned for (``reference.kind = "closed-loop-optimal"``,
control/clplan.py, which derives (CL1) and (CL2)): here, because it is built from the plant's
linearisation and the swing metric, which control/ does not import.

``reference.closed_loop``: "ctc" (the design model with the CTC), "ctc-lag" (plus one
first-order lag on the command), "ctc-stack" (plus the flight stack as :func:`stack_model`
gives it: the attitude loop's lag and dead time across the thrust, the motors along it), "sdc"
(the SDC with its reference feed-forward, no flight stack), "sdc-stack" (the SDC through the
stack). Every loop carries the plant's drag model for ``reference.plan_drag``
(:meth:`LinearLoop.drag_acc`); the loops with a stack carry the law's command before it
(``LinearLoop.cmd``), which the plan bounds."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slungload.scenario.spec import CLOSED_LOOPS, Scenario, ScenarioError


@dataclass(frozen=True)
class LinearLoop:
    """A controller's closed loop linearised about the trim, as the planner needs it, in the error
    coordinates e (n_e: the 18 of (CL1), then any states the loop adds):

        ė = A e + B_ref v_r,   the vehicles' accelerations [v̇_1; v̇_2] = acc_e e + acc_v v_r.

    zeta_grad : (18,)  ∂ζ/∂X of the swing angle at the trim [rad per m] (velocity entries 0)
    weights : (3,)  the CoG's weights m/M, m/M, m_l/M
    threshold : float  the t_m criterion's threshold on |[x; z]| (metrics.indicators.MANEUVER_THRESHOLD)
    name : str  reference.closed_loop
    """

    A: np.ndarray  # (n_e, n_e)
    B_ref: np.ndarray  # (n_e, 3)
    acc_e: np.ndarray  # (6, n_e)
    acc_v: np.ndarray  # (6, 3)
    zeta_grad: np.ndarray
    weights: tuple
    threshold: float
    name: str
    B_hi: np.ndarray | None = None  # (n_e, 3, 3): ė's terms in u s̈, u s⃛, u s⁗ (a law that reads the reference's
    acc_hi: np.ndarray | None = None  # (6, 3, 3)   acceleration, jerk and snap, the SDC's feed-forward and lead)
    drag: tuple | None = None  # (x_trim (18,), point-mass parameters with drag, without): the plant's own drag
    # loops with a flight stack: the law's acceleration command before it, (cmd_e (6, n_e), cmd_chain
    # (6, 3, 4): per u ṡ .. u s⁗); the plan bounds it as it bounds the vehicles' acceleration
    cmd: tuple | None = None

    def drag_acc(self, v: np.ndarray) -> np.ndarray:
        """The plant's aerodynamic drag [m/s^2] on [v_1, v_2, v_l] (K, 9) at the body velocities
        v (K, 9) (model.pointmass.rhs with and without drag, ISA density at the initial
        altitude, still air), the rest of the state at the trim."""
        from slungload.model import pointmass as pm

        x0, p_on, p_off = self.drag
        u0 = np.zeros((2, 3))
        rows = np.r_[3:6, 9:12, 15:18]
        out = np.empty_like(v)
        for k in range(v.shape[0]):
            x = x0.copy()
            x[rows] = v[k]
            out[k] = (pm.rhs(0.0, x, u0, p_on) - pm.rhs(0.0, x, u0, p_off))[rows]
        return out

    @property
    def n_e(self) -> int:
        return int(self.A.shape[0])

    @property
    def key(self) -> tuple:
        hi = b"" if self.B_hi is None else self.B_hi.tobytes()
        cmd = b"" if self.cmd is None else self.cmd[0].tobytes() + self.cmd[1].tobytes()
        drag = b"" if self.drag is None else b"".join(np.asarray(x, float).tobytes() for x in self.drag)
        return (self.name, self.A.tobytes(), self.B_ref.tobytes(), self.zeta_grad.tobytes(), hi, cmd, drag,
                self.acc_e.tobytes(), self.acc_v.tobytes(), self.weights, self.threshold)


def linear_loop(sc: Scenario, name: str = "ctc") -> LinearLoop:
    """The linearised closed loop ``name`` of the scenario (module docstring), with the plant's
    drag model attached (:meth:`LinearLoop.drag_acc`, for ``reference.plan_drag``)."""
    import dataclasses

    from slungload.analysis.closed_loop import closed_loop
    from slungload.model import pointmass as pm

    loop = _linear_loop(sc, name)
    p_on = pm.pack_pointmass(sc, damping=True, drag=True)
    p_off = pm.pack_pointmass(sc, damping=True, drag=False)
    return dataclasses.replace(loop, drag=(closed_loop(sc).x_trim.copy(), p_on, p_off))


def _linear_loop(sc: Scenario, name: str) -> LinearLoop:
    if name not in CLOSED_LOOPS:
        raise ScenarioError("reference.closed_loop", name, f"expected one of {', '.join(CLOSED_LOOPS)}")
    if sc.n_vehicles != 2:
        raise ScenarioError("reference.kind", "closed-loop-optimal",
                            f"the linearised loops are written for two vehicles, the scenario has {sc.n_vehicles}")
    if name in ("sdc", "sdc-stack"):
        return _sdc_loop(sc, stack=name == "sdc-stack")
    from slungload.analysis.closed_loop import closed_loop, closed_loop_jacobian
    from slungload.metrics.indicators import MANEUVER_THRESHOLD

    cl = closed_loop(sc)
    A = closed_loop_jacobian(cl)
    S_p, S_v, V = _selectors()
    B_v = -A @ S_v
    for s in (0, 6, 12):
        B_v[s:s + 3] = 0.0
    grad = _swing_gradient(cl)
    d = cl.design
    wts = (d.m / d.M, d.m / d.M, d.ml / d.M)
    if name == "ctc":
        return LinearLoop(A, B_v - S_p, A[V], B_v[V], grad, wts, MANEUVER_THRESHOLD, name)
    A_p = _plant_A(sc)
    if name == "ctc-stack":
        model = stack_model(sc)
    else:  # "ctc-lag": one first-order lag τ on every component of the command (CL2)
        from slungload.analysis.linear import default_actuator_lag

        lag = StackChannel(float(default_actuator_lag(sc)), 0.0)
        model = StackModel(lag, lag)
    return _through_stack(sc, cl, A, A_p, [-(A[V] - A_p[V]) @ S_v, None, None, None], S_p, grad, wts,
                          MANEUVER_THRESHOLD, name, model=model)


PADE_ORDER = 3  # the Padé order of the flight stack's dead time in "ctc-stack" (|error| < 1e-3 below 2 Hz on TC1, tests)
STACK_FIT_BAND_HZ = (0.05, 2.0)  # where the attitude loop's response is fitted by a lag and a dead time [Hz]


@dataclass(frozen=True)
class StackChannel:
    """One channel of the flight stack as "ctc-stack" models it: e^{-d s} / (τ s + 1)."""

    tau: float  # [s]
    delay: float  # [s]

    def state_space(self, order: int = PADE_ORDER) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) of the lag times the order-``order`` Padé approximant of the dead time."""
        from scipy.signal import tf2ss

        if not self.tau > 0:  # the lag makes the channel strictly proper (no feed-through)
            raise ValueError(f"flight-stack channel {self}: needs tau > 0")
        den = np.array([self.tau, 1.0])
        num = np.array([1.0])
        if self.delay > 0 and order > 0:
            c = [math.factorial(2 * order - k) * math.factorial(order)
                 / (math.factorial(2 * order) * math.factorial(k) * math.factorial(order - k)) for k in range(order + 1)]
            pn = np.array([(-self.delay) ** k * c[k] for k in range(order + 1)][::-1])  # e^{-ds} ≈ P(-ds)/P(ds)
            pd = np.array([self.delay ** k * c[k] for k in range(order + 1)][::-1])
            num, den = np.polymul(num, pn), np.polymul(den, pd)
        A, B, C, D = tf2ss(num, den)
        return np.asarray(A, float), np.asarray(B, float).reshape(-1), np.asarray(C, float).reshape(-1)


@dataclass(frozen=True)
class StackModel:
    """The flight stack between the CTC's force command and the force the vehicle applies, per
    vehicle in the frame of its trim thrust: across it (two axes) the tilt follows the attitude
    set-point through the attitude and rate loops, along it the magnitude follows the motors.

    tilt : the lag and dead time fitted to the attitude loop's response (flightstack.attitude_axis_model,
        the stack's own discrete model) over STACK_FIT_BAND_HZ, plus half a controller period (the
        command is held over one)
    thrust : the motors' lag motor.tau, plus the same half period
    """

    tilt: StackChannel
    thrust: StackChannel


def stack_model(sc: Scenario) -> StackModel:
    """:class:`StackModel` of the scenario's flight stack (vehicle 0's; the vehicles are alike)."""
    from scipy.optimize import least_squares

    from slungload.control.flightstack import PX4FlightStack, attitude_axis_model, frequency_response

    stack = PX4FlightStack(sc, 0)
    f = np.linspace(*STACK_FIT_BAND_HZ, 60)
    fits = []
    for axis in (0, 1):
        Ad, Bd, Cd, Dd, dt = attitude_axis_model(stack, axis)
        H = frequency_response(Ad, Bd, Cd[:1], Dd[:1], dt, f)[:, 0]
        s = 2j * np.pi * f

        def resid(x):
            m = np.exp(-s * x[1]) / (1.0 + s * x[0]) - H
            return np.r_[m.real, m.imag]

        fits.append(least_squares(resid, [0.04, 0.04], bounds=([1e-4, 0.0], [1.0, 1.0])).x)
    tau, delay = np.mean(fits, axis=0)
    hold = 0.5 * sc.sim.controller_dt
    return StackModel(StackChannel(float(tau), float(delay) + hold), StackChannel(float(sc.motor.tau), hold))


def _plant_A(sc: Scenario) -> np.ndarray:
    from slungload.analysis.linear import plant_linearisation

    return plant_linearisation(sc).A


def _swing_gradient(cl) -> np.ndarray:
    from slungload.metrics.indicators import swing_angle
    from slungload.model import pointmass as pm

    grad = np.zeros(18)
    step = 1e-6 * max(1.0, float(np.max(np.abs(cl.x_trim))))
    for i in (0, 1, 2, 6, 7, 8, 12, 13, 14):
        hi, lo = cl.x_trim.copy(), cl.x_trim.copy()
        hi[i] += step
        lo[i] -= step
        zh = swing_angle(*(lambda q: (q[0], q[2]))(pm.unpack_state(hi)))
        zl = swing_angle(*(lambda q: (q[0], q[2]))(pm.unpack_state(lo)))
        grad[i] = (float(zh) - float(zl)) / (2.0 * step)
    return grad


def _selectors() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    S_p, S_v = np.zeros((18, 3)), np.zeros((18, 3))
    for s in (0, 6, 12):
        S_p[s:s + 3], S_v[s + 3:s + 6] = np.eye(3), np.eye(3)
    return S_p, S_v, np.r_[3:6, 9:12]


def _sdc_loop(sc: Scenario, stack: bool = False) -> LinearLoop:
    """"sdc": the SDC (control/improved.py) on the design-model plant, linearised
    about the trim (analysis.linear.controller_blocks: its feedback and integrals, state
    [x (18), ι_1, ι_2]), with the reference read as the law reads it: its position, velocity,
    acceleration, jerk and snap (ref_s), by central differences of the same kernel (it is affine
    in ref_s). In the error coordinates e = X_dev - S_p u s the position terms cancel
    (translation invariance) and

        ė = A e + Σ_{m=1..4} B_m u s^(m) - S_p u ṡ

    (B_m: the law's command and its integrals' rates per unit reference derivative m).
    "sdc-stack" passes the command through :class:`StackModel` as "ctc-stack" does (the integrals
    read the slot error, not the command, so their rows stay)."""
    from slungload.analysis.closed_loop import closed_loop
    from slungload.analysis.linear import continuous_loop, controller_blocks, plant_linearisation
    from slungload.control.improved import SDCDesign, sdc_force_kernel
    from slungload.metrics.indicators import MANEUVER_THRESHOLD
    from slungload.model import pointmass as pm

    cl = closed_loop(sc)
    plant = plant_linearisation(sc)
    ctrl = controller_blocks(sc, "sdc")
    A = continuous_loop(plant, ctrl)
    n_e, nc = A.shape[0], ctrl.n_c
    design = SDCDesign.from_scenario(sc)
    c = design.consts
    rv, vv, rl, vl = pm.unpack_state(cl.x_trim)
    ref0 = np.concatenate([cl.r_ref, np.zeros(12)])
    B = [np.zeros((n_e, 3)) for _ in range(4)]
    h = 1e-3
    for i in range(2):
        def law(ref):
            u, d = sdc_force_kernel(i, np.ascontiguousarray(rv[i]), np.ascontiguousarray(vv[i]),
                                    np.ascontiguousarray(rl), np.ascontiguousarray(vl), ref, np.zeros(3), c)
            return u, d
        for m in range(1, 5):
            for k in range(3):
                hi, lo = ref0.copy(), ref0.copy()
                hi[3 * m + k] += h
                lo[3 * m + k] -= h
                (uh, dh), (ul, dl) = law(hi), law(lo)
                du, dd = (uh - ul) / (2 * h), (dh - dl) / (2 * h)
                B[m - 1][:18, k] += plant.B[:, 3 * i:3 * i + 3] @ du
                B[m - 1][18 + nc * i:18 + nc * (i + 1), k] += design.K_i @ dd  # ι̇_i = K_i δ_i
    S_p, S_v, V = _selectors()
    grad = _swing_gradient(cl)
    d = cl.design
    wts = (d.m / d.M, d.m / d.M, d.ml / d.M)
    if stack:  # the command through the flight stack; the integrals read the slot error, not the command
        return _through_stack(sc, cl, A, plant.A, [b[V] for b in B], S_p, grad, wts, MANEUVER_THRESHOLD,
                              "sdc-stack", [b[18:] for b in B])
    B_ref = B[0].copy()
    B_ref[:18] -= S_p
    return LinearLoop(A, B_ref, A[V], B[0][V], grad, wts, MANEUVER_THRESHOLD, "sdc",
                      np.stack(B[1:], axis=2), np.stack([b[V] for b in B[1:]], axis=2))


def _through_stack(sc, cl, A, A_p, K_ref, S_p, grad, wts, threshold, name, own_ref=None,
                   model: StackModel | None = None) -> LinearLoop:
    """A loop whose command reaches the plant through :class:`StackModel`'s channels, per vehicle
    in its trim thrust's frame R_i = [n_1, n_2, n_t] (n_t along ū_i). With A the loop without the
    stack (state e: x (18) then the law's own states), A_p the plant alone, c = K_c e + Σ_m K_m u s^(m)
    the command's acceleration (K_c = (A - A_p)[v̇ rows]):

        ẋ = A_p x + P a_f (- S_p u ṡ),   a_f,i = R_i [y_i1, y_i2, y_i3],
        ẋ_ij = A_j x_ij + b_j (R_i^T c_i)_j,   y_ij = c_j^T x_ij

    (j = 1, 2 the tilt channel, j = 3 the thrust channel); the law's own states (none for the CTC)
    keep their rows of A (and their reference terms ``own_ref``[m], (n_e - 18, 3) each). K_m (None: 0)
    for m = 1..4, the reference's ṡ, s̈, s⃛, s⁗. ``model``: the stack (default :func:`stack_model`'s)."""
    n_e = A.shape[0]
    S_p3 = np.zeros((n_e, 3))
    S_p3[:18] = S_p
    _, _, V = _selectors()
    model = stack_model(sc) if model is None else model
    A_pe = np.zeros((n_e, n_e))
    A_pe[:18, :18] = A_p
    K_c = A[V] - A_pe[V]  # (6, n_e): the law's acceleration command per unit e
    A_own = A.copy()
    A_own[:18] = A_pe[:18]  # the plant rows without the law; the law's own states keep theirs
    u_bar = np.asarray(cl.design.trim.u_bar, float)
    chans = [model.tilt.state_space(), model.tilt.state_space(), model.thrust.state_space()]
    n_g = 2 * sum(a.shape[0] for a, _, _ in chans)
    Bg = np.zeros((n_g, 6))  # from the command c (6) into the channel states
    Cg = np.zeros((6, n_g))  # from the channel states to a_f (6)
    Ag = np.zeros((n_g, n_g))
    k = 0
    for i in range(2):
        nt = u_bar[i] / np.linalg.norm(u_bar[i])
        n1 = np.cross(nt, [0.0, 1.0, 0.0])
        if np.linalg.norm(n1) < 1e-6:
            n1 = np.cross(nt, [1.0, 0.0, 0.0])
        n1 /= np.linalg.norm(n1)
        R = np.column_stack([n1, np.cross(nt, n1), nt])
        for j, (a, b, c) in enumerate(chans):
            sl = slice(k, k + a.shape[0])
            Ag[sl, sl] = a
            Bg[sl, 3 * i:3 * i + 3] = np.outer(b, R[:, j])
            Cg[3 * i:3 * i + 3, sl] = np.outer(R[:, j], c)
            k += a.shape[0]
    P = np.zeros((n_e, 6))
    P[V, np.arange(6)] = 1.0
    A_l = np.block([[A_own, P @ Cg], [Bg @ K_c, Ag]])
    Bm = []
    for m, K in enumerate(K_ref):
        top = np.zeros((n_e, 3))
        if own_ref is not None:
            top[18:] = own_ref[m]
        if m == 0:
            top -= S_p3
        bot = np.zeros((n_g, 3)) if K is None else Bg @ K
        Bm.append(np.vstack([top, bot]))
    acc_e = np.hstack([A_pe[V], Cg])
    hi = np.stack(Bm[1:], axis=2)
    cmd_chain = np.zeros((6, 3, 4))
    for m, K in enumerate(K_ref):
        if K is not None:
            cmd_chain[:, :, m] = K
    return LinearLoop(A_l, Bm[0], acc_e, np.zeros((6, 3)), grad, wts, threshold, name,
                      None if not np.any(hi) else hi, None,
                      cmd=(np.hstack([K_c, np.zeros((6, n_g))]), cmd_chain))
