"""One gain set on the linearised loops: spectra (continuous and sampled) and the tilt check.

:class:`Context` holds what every evaluation of one scenario shares (the plant linearisation,
the link delays, the actuator lag); :func:`evaluate` returns a :class:`LoopReport`. The tilt
check (:func:`tilt_peaks`): the extra thrust tilt each vehicle needs to recover from a 10°
swing and from a 1 m offset of the whole formation, from the sampled loop's linear response.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from slungload.analysis.closed_loop import ClosedLoop
from slungload.analysis.linear import (BODIES, LinearController, PlantLinearisation, SampledLoop, _body_slices,
                                       continuous_loop, controller_blocks, ctc_blocks_analytic,
                                       default_actuator_lag, link_delays, plant_linearisation, sampled_loop)
from slungload.analysis.modes import modes_to_dicts, spectrum, spectrum_summary
from slungload.model import pointmass as pm
from slungload.scenario.spec import Scenario


DESIGN_SWING_DEG = 10.0  # initial swing of the tilt check [deg]
DESIGN_OFFSET_M = 1.0  # initial formation offset of the tilt check [m]
TILT_HORIZON_S = 30.0  # length of the tilt-check responses [s]
TILT_SAMPLE_S = 0.01  # their sampling [s] (the fast vehicle modes peak within 0.1 s)
# settle measure: the released swing stays below this fraction of DESIGN_SWING_DEG (0.5° of 10°,
# the gust table's 0.5° threshold, report/disturbance.py)
SETTLE_FRACTION = 0.05


# --------------------------------------------------------------------------- tilt check
def released_swing_state(cl: ClosedLoop, n: int) -> np.ndarray:
    """The sampled loop's state (size n) with the load turned about the vehicles' line by
    DESIGN_SWING_DEG from the trim, to first order (a chord would also shorten the cables, which
    the linear model reads as a compression); every other state at the trim."""
    rv, _, rl, _ = pm.unpack_state(cl.x_trim)
    axis = rv[0] - rv[1]
    axis /= np.linalg.norm(axis)
    c = rl - rv[0]
    radial = c - (c @ axis) * axis
    x = np.zeros(n)
    x[12:15] = np.cross(axis, radial) * math.radians(DESIGN_SWING_DEG)
    return x


def tilt_peaks(sl: SampledLoop, cl: ClosedLoop, ctrl: LinearController, horizon: float = TILT_HORIZON_S) -> dict:
    """Peak extra thrust tilt [deg] after a 10° swing and after a 1 m offset of the formation.

    Linear response of the sampled loop; the extra tilt of vehicle i is the angle between ū_i
    and ū_i + Δu_i. The offset case moves every body by 1 m along x, y and z in turn (worst one).
    """
    n = sl.Phi.shape[0]
    trim = cl.design.trim
    cases = {"swing_10deg": [released_swing_state(cl, n)]}
    offs = []
    for k in range(3):
        x = np.zeros(n)
        for b in range(BODIES):
            x[_body_slices(b).start + k] = DESIGN_OFFSET_M
        offs.append(x)
    cases["offset_1m"] = offs
    every = max(1, int(round(TILT_SAMPLE_S / sl.dt)))
    steps = int(round(horizon / (every * sl.dt)))
    Phi_k = np.linalg.matrix_power(sl.Phi, every)
    u_bar = np.array(trim.u_bar)
    U = _command_map(sl, ctrl)
    names = [nm for nm, inits in cases.items() for _ in inits]
    X0 = np.column_stack([x for inits in cases.values() for x in inits])  # (n, n_cases)
    traj = np.empty((steps, 6, X0.shape[1]))  # u_c - ū at each sample
    X = X0
    for k in range(steps):
        traj[k] = U @ X
        X = Phi_k @ X
    out = {nm: 0.0 for nm in cases}
    for c, nm in enumerate(names):
        for i in range(2):
            u = u_bar[i] + traj[:, 3 * i:3 * i + 3, c]
            cosang = (u @ u_bar[i]) / (np.linalg.norm(u, axis=1) * np.linalg.norm(u_bar[i]))
            out[nm] = max(out[nm], float(np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0))).max()))
    return out


def _swing_gradient(cl: ClosedLoop) -> np.ndarray:
    """Row vector dζ/dX [rad per unit state] of the swing angle (metrics.indicators.swing_angle,
    the measure the reports use) at the trim, by central differences on the three positions."""
    from slungload.metrics.indicators import swing_angle

    x0 = np.array(cl.x_trim, dtype=float)
    grad = np.zeros(x0.size)
    h = 1e-6

    def zeta(x):
        rv, _, rl, _ = pm.unpack_state(x)
        return float(swing_angle(rv, rl))

    for b in range(BODIES):
        for k in range(3):
            i = _body_slices(b).start + k
            xp, xm = x0.copy(), x0.copy()
            xp[i] += h
            xm[i] -= h
            grad[i] = (zeta(xp) - zeta(xm)) / (2 * h)
    return grad


def swing_settle_time(sl: SampledLoop, cl: ClosedLoop, fraction: float = SETTLE_FRACTION,
                      horizon: float = TILT_HORIZON_S) -> float:
    """Time [s] until the swing released from DESIGN_SWING_DEG stays below ``fraction`` of it.

    The linear response of the sampled loop (delay, ZOH, actuator lag) from the tilt check's
    released-swing state; ζ is the reports' swing angle, linearised at the trim. ``horizon``
    when it has not settled by then (or the loop is unstable).
    """
    n = sl.Phi.shape[0]
    x = released_swing_state(cl, n)
    g = np.zeros(n)
    g[:18] = _swing_gradient(cl)
    every = max(1, int(round(TILT_SAMPLE_S / sl.dt)))
    steps = int(round(horizon / (every * sl.dt)))
    Phi_k = np.linalg.matrix_power(sl.Phi, every)
    z = np.empty(steps)
    for k in range(steps):
        z[k] = g @ x
        x = Phi_k @ x
    if not np.all(np.isfinite(z)):
        return float(horizon)
    above = np.flatnonzero(np.abs(z) >= fraction * abs(z[0]))
    if above.size == 0 or above[-1] == steps - 1:
        return float(horizon) if above.size else 0.0
    return float((above[-1] + 1) * every * sl.dt)


def _command_map(sl: SampledLoop, ctrl: LinearController) -> np.ndarray:
    n = sl.Phi.shape[0]
    nc = ctrl.n_c
    ic = 24 if sl.actuator_lag > 0 else 18
    U = np.zeros((6, n))
    for i in range(2):
        for b in range(BODIES):
            j = int(sl.delays[i, b])
            cols = _body_slices(b) if j == 0 else slice(sl.registers[(b, j)], sl.registers[(b, j)] + 6)
            U[3 * i:3 * i + 3, cols] += ctrl.D[i, b]
        U[3 * i:3 * i + 3, ic + nc * i:ic + nc * (i + 1)] += ctrl.C[i]
    return U


# --------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class LoopReport:
    """One gain set on the three models."""

    controller: str
    gains: object
    continuous: list  # list[Mode]
    sampled: list  # list[Mode], with delay and actuator lag
    summary_continuous: dict
    summary_sampled: dict
    tilt_deg: dict
    # the released 10° swing's settle time below 0.5° on the sampled loop [s] (swing_settle_time;
    # NaN where the tilt check was not run on the sampled loop)
    settle_s: float = float("nan")

    def to_dict(self) -> dict:
        return {"controller": self.controller, "gains": gains_to_dict(self.gains),
                "summary_continuous": self.summary_continuous, "summary_sampled": self.summary_sampled,
                "tilt_deg": self.tilt_deg, "settle_s": self.settle_s, "continuous": modes_to_dicts(self.continuous),
                "sampled": modes_to_dicts(self.sampled)}


def gains_to_dict(g) -> dict:
    return {f.name: (np.asarray(getattr(g, f.name)).tolist() if isinstance(getattr(g, f.name), np.ndarray)
                     else getattr(g, f.name)) for f in dataclasses.fields(g)}


@dataclass(frozen=True)
class Context:
    """What every evaluation of one scenario shares."""

    sc: Scenario
    plant: PlantLinearisation
    delays: np.ndarray
    actuator_lag: float
    dt: float

    @classmethod
    def of(cls, sc: Scenario, actuator_lag: float | None = None, delay: float | None = None) -> "Context":
        lag = default_actuator_lag(sc) if actuator_lag is None else float(actuator_lag)
        return cls(sc, plant_linearisation(sc), link_delays(sc, delay), lag, float(sc.sim.controller_dt))

    def prediction(self, gains) -> tuple[float, float]:
        """(tau_own, tau_load) the SDC predicts over in this context."""
        if not getattr(gains, "predict", False):
            return 0.0, 0.0
        d_load = self.delays[0, 2] * self.dt
        d_own = self.delays[0, 0] * self.dt
        return float(d_own), float(d_load)


def evaluate(ctx: Context, controller: str, gains, with_tilt: bool = True, tilt_loop: str = "sampled",
             sampled: bool = True, dob=None) -> LoopReport:
    """Spectra (continuous and sampled) and the tilt check for one gain set.

    ``tilt_loop``: the tilt check runs on the sampled loop ('sampled') or, for a loop that is
    only stable without delay and lag, on the law sampled at the controller rate alone
    ('continuous'). ``dob``: with controller 'sdc', sdc-dob's ObserverGains (its observers' states
    join the SDC's integrals, ``linear._observer_blocks``).
    """
    sc = ctx.sc
    if controller == "sdc":
        tau_own, tau_load = ctx.prediction(gains)
        ctrl_c = controller_blocks(sc, "sdc", gains, dob=dob)
        ctrl_s = controller_blocks(sc, "sdc", gains, tau_own=tau_own, tau_load=tau_load, dob=dob)
    else:
        ctrl_c = ctrl_s = ctc_blocks_analytic(sc, gains, ctx.plant)
    cl = ctx.plant.cl
    cont = spectrum(cl, continuous_loop(ctx.plant, ctrl_c))
    s_c = spectrum_summary(cont)
    if sampled or tilt_loop == "sampled":
        sl = sampled_loop(ctx.plant, ctrl_s, ctx.dt, ctx.delays, ctx.actuator_lag)
        samp = spectrum(cl, sl.Phi, ctx.dt)
        s_s = spectrum_summary(samp)
    else:  # not asked for (a tuner working on the continuous loop)
        samp, s_s = [], {}
    tilt = {}
    settle = float("nan")
    if with_tilt:
        if tilt_loop == "sampled" and s_s["max_real"] < 0:
            tilt = tilt_peaks(sl, cl, ctrl_s)
            settle = swing_settle_time(sl, cl)
        elif tilt_loop == "continuous" and s_c["max_real"] < 0:
            sl0 = sampled_loop(ctx.plant, ctrl_c, ctx.dt, np.zeros_like(ctx.delays), 0.0)
            if spectrum_summary(spectrum(cl, sl0.Phi, ctx.dt))["max_real"] < 0:
                tilt = tilt_peaks(sl0, cl, ctrl_c)
    return LoopReport(controller, gains, cont, samp, s_c, s_s, tilt, settle)
