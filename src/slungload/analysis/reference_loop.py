"""The linearised closed loop a reference is planned for (``reference.kind = "closed-loop-optimal"``,
control/clplan.py, which derives (CL1) and (CL2)): here, because it is built from the plant's
linearisation and the swing metric, which control/ does not import."""
from __future__ import annotations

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

    @property
    def n_e(self) -> int:
        return int(self.A.shape[0])

    @property
    def key(self) -> tuple:
        return (self.name, self.A.tobytes(), self.B_ref.tobytes(), self.zeta_grad.tobytes())


def linear_loop(sc: Scenario, name: str = "ctc") -> LinearLoop:
    """The linearised closed loop ``name`` of the scenario (module docstring)."""
    if name not in CLOSED_LOOPS:
        raise ScenarioError("reference.closed_loop", name, f"expected one of {', '.join(CLOSED_LOOPS)}")
    if sc.n_vehicles != 2:
        raise ScenarioError("reference.kind", "closed-loop-optimal",
                            f"the CTC's linearised loop is written for two vehicles, the scenario has {sc.n_vehicles}")
    from slungload.analysis.closed_loop import closed_loop, closed_loop_jacobian
    from slungload.metrics.indicators import MANEUVER_THRESHOLD, swing_angle
    from slungload.model import pointmass as pm

    cl = closed_loop(sc)
    A = closed_loop_jacobian(cl)
    S_p, S_v = np.zeros((18, 3)), np.zeros((18, 3))
    for s in (0, 6, 12):
        S_p[s:s + 3], S_v[s + 3:s + 6] = np.eye(3), np.eye(3)
    B_v = -A @ S_v
    for s in (0, 6, 12):
        B_v[s:s + 3] = 0.0
    grad = np.zeros(18)
    step = 1e-6 * max(1.0, float(np.max(np.abs(cl.x_trim))))
    for i in (0, 1, 2, 6, 7, 8, 12, 13, 14):
        hi, lo = cl.x_trim.copy(), cl.x_trim.copy()
        hi[i] += step
        lo[i] -= step
        zh = swing_angle(*(lambda q: (q[0], q[2]))(pm.unpack_state(hi)))
        zl = swing_angle(*(lambda q: (q[0], q[2]))(pm.unpack_state(lo)))
        grad[i] = (float(zh) - float(zl)) / (2.0 * step)
    d = cl.design
    wts = (d.m / d.M, d.m / d.M, d.ml / d.M)
    V = np.r_[3:6, 9:12]
    if name == "ctc":
        return LinearLoop(A, B_v - S_p, A[V], B_v[V], grad, wts, MANEUVER_THRESHOLD, name)
    # "ctc-lag": the vehicles' acceleration a_f follows the CTC's command through the flight
    # stack's first-order lag τ (analysis.linear.default_actuator_lag): with A_p the plant alone
    # and K_c = (A - A_p)[v̇ rows] the law's share,
    #   ė = A_p e + P a_f - S_p v_r,   τ ȧ_f = K_c (e - S_v v_r) - a_f   (P: a_f into the v̇ rows)
    from slungload.analysis.linear import default_actuator_lag, plant_linearisation

    tau = default_actuator_lag(sc)
    A_p = plant_linearisation(sc).A
    K_c = A[V] - A_p[V]
    P = np.zeros((18, 6))
    P[V, np.arange(6)] = 1.0
    A_l = np.block([[A_p, P], [K_c / tau, -np.eye(6) / tau]])
    B_l = np.vstack([-S_p, -(K_c @ S_v) / tau])
    acc_e = np.hstack([A_p[V], np.eye(6)])
    return LinearLoop(A_l, B_l, acc_e, np.zeros((6, 3)), grad, wts, MANEUVER_THRESHOLD, name)
