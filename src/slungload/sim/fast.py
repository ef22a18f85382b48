"""The compiled engine: the runs of sim/hifi_loop.py and sim/pointmass_loop.py, 10-40x faster.

``slungload.sim.run`` dispatches here on ``sim.engine``: 'fast' (this engine, or a
ScenarioError naming what it does not support), 'reference' (the readable Python loops),
'auto' (the default: this engine where :func:`unsupported_reason` is None, else the reference).

What it covers: the hi-fi plant (BEMT or quadratic rotors) and the point-mass plant; the CTC
(Newton α), the SDC and the SDC-DOB (the compiled ``improved.sdc_update_into`` its object calls) and, in the
hi-fi plant, the VC; step, quintic and px4 references and waypoint missions; sensor noise and the lever arm; the
link in every mode ('peers' = 'exchange', 'uniform') with delay and loss, the load's state over
the link or on board (with its noise); every wind (none, constant, Dryden turbulence with or
without a mean, the 1-cosine gust: ``model.wind.wind_sample_into``, the kernel
``WindField.sample`` calls); the tabulated (shaped) references. Everything else (any controller
object passed in, the LM α solver, ``stop_at_maneuver_end``) flies the reference loop.

Same draws, same order. The reference loop draws its randomness inside the loop; here each
chunk of steps is pre-drawn in Python by the SAME objects on the same ``np.random.Generator``
streams (spawned from ``SeedSequence(sim.seed)`` as the reference does) in the order the
reference draws them: 12 standard normals per vehicle per plant step
(``VehicleSensors.noise``, each vehicle its own stream), with turbulence 5 standard normals per
plant step (``WindField.noise``, the wind's stream), one uniform per link channel per
controller step (``FormationLink.loss_draws``) and, with the load's state sensed on board with
noise, 6 standard normals per vehicle per controller step (``model.sensors.load_noise``, each
vehicle's load sensor its own stream). A Generator gives the same numbers in one batch as in
single draws, so both engines see identical noise and identical packet losses. The sensors and
the link are one compiled code (model/sensors.py, model/link.py) that both loops call.

Same numbers, to a stated tolerance. Both engines evaluate the same compiled physics in the
same order (the compiled twins repeat the Python blocks' operations). The one deliberate
difference: the hi-fi RK4 takes its first stage from the diagnostics evaluation at the same
point (see fast_loops), where the reference solves the rotor inflow a second time; that
leaves last-bit differences (observed
<= 1e-13 m, 1e-10 N over seconds of flight; the point-mass runs are identical to the bit).
tests/test_sim_fast.py holds every recorded signal within 1e-6 (1 + max |reference|) of the
reference on tc1/tc2, all three controllers, noise, delay and loss, every link mode, the load
on board (with and without its noise) or over the link; same seed, same engine: identical
arrays, bit for bit. Over a full 150 s mission the SBUS whole counts
turn the last-bit differences into occasional one-count differences: positions then agree
to mm and the indicators to ~1e-4 (docs/performance.md).

Compile cost: the kernels are cached on disk (numba ``cache=True``, in a directory keyed by the
kernel sources, see slungload/kernel_cache.py); the first run after an install or a kernel edit
compiles them (about a minute, once). docs/performance.md has the figures.
"""
from __future__ import annotations

import math
import time

import numpy as np

from slungload.control import registry
from slungload.control.ctc import CTCDesign, alpha_tolerance
from slungload.control.flightstack import shared_arrays
from slungload.control.improved import SwingDampingController
from slungload.control.reference import make_reference
from slungload.control.vc import VelocityController
from slungload.model import hifi
from slungload.model.link import FormationLink
from slungload.model.sensors import load_noise, loads_noisy, make_payload_sensors
from slungload.scenario.spec import LinkParams, Scenario, ScenarioError
from slungload.sim import fast_loops as fl
from slungload.sim.onboard import idle_arrays
from slungload.sim.result import EndReason, Result, bad_thrust_message, empty_signals, ground_end

CTC_MAXIT = 50  # CooperativeTransportController's default maxit
HIFI_CHUNK_S = 1.0  # [s] of flight per kernel call with a progress callback (noise drawn per chunk)
HIFI_CHUNK_QUIET_S = 10.0  # [s] without one
POINTMASS_CHUNK_S = 1e9  # the point-mass run is one call (its only draws are the link's)


# --------------------------------------------------------------------------- support
def unsupported_reason(sc: Scenario, controller=None, rotor_model=None, progress=None) -> str | None:
    """Why ``sc`` (with these ``run`` arguments) needs the reference loop, or None if it does not."""
    if controller is not None:
        return "a controller object was passed in (the compiled loop flies the scenario's CTC, VC or SDC)"
    if sc.sim.stop_at_maneuver_end:
        return "sim.stop_at_maneuver_end"
    if sc.model == "pointmass":
        if rotor_model is not None or progress is not None:
            return "rotor_model/progress are hi-fi arguments"
        if sc.controller not in ("ctc", "sdc", "sdc-dob"):
            return f"controller = {sc.controller!r} in the point-mass plant"
    elif sc.controller not in ("ctc", "vc", "sdc", "sdc-dob"):
        return f"controller = {sc.controller!r}"
    if sc.controller == "ctc" and sc.sim.alpha_solver != "newton":
        return f"sim.alpha_solver = {sc.sim.alpha_solver!r} (the compiled loop solves (38) by Newton)"
    return None


def run_fast(sc: Scenario, controller=None, rotor_model=None, progress=None) -> Result:
    """Fly ``sc`` with the compiled loop; ScenarioError naming the feature if it is not supported."""
    reason = unsupported_reason(sc, controller, rotor_model, progress)
    if reason is not None:
        raise ScenarioError("sim.engine", "fast", f"the compiled loop does not support {reason}")
    if sc.model == "pointmass":
        return run_pointmass_fast(sc)
    return run_hifi_fast(sc, rotor_model=rotor_model, progress=progress)


# --------------------------------------------------------------------------- packing
def _loop_constants(sc: Scenario, coop: int, load_noisy: bool, tol: float, n_steps: int, ctrl_every: int,
                    inner_every: int) -> np.ndarray:
    lp = np.zeros(fl.LP_SIZE)
    lp[fl.LP_DT], lp[fl.LP_CTRL_DT], lp[fl.LP_N_STEPS] = sc.sim.dt, sc.sim.controller_dt, n_steps
    lp[fl.LP_CTRL_EVERY], lp[fl.LP_INNER_EVERY], lp[fl.LP_RECORD_EVERY] = ctrl_every, inner_every, sc.sim.record_every
    lp[fl.LP_M], lp[fl.LP_ML], lp[fl.LP_MTOT] = sc.vehicle.mass, sc.payload.mass, sc.total_mass
    lp[fl.LP_COOP] = coop
    lp[fl.LP_SBUS_MIN], lp[fl.LP_SBUS_MAX], lp[fl.LP_OMEGA_MAX] = sc.motor.sbus_min, sc.motor.sbus_max, sc.motor.omega_max
    lp[fl.LP_ALPHA_TOL], lp[fl.LP_ALPHA_MAXIT] = tol, CTC_MAXIT
    lp[fl.LP_LOAD_NOISE] = 1.0 if load_noisy else 0.0
    return lp


def _sdc_state(sc: Scenario, trim, link: LinkParams, nv: int) -> tuple:
    """The SDC state tuple ``fast_loops._sdc_update`` advances, read off a freshly reset
    SwingDampingController built as the reference loop builds it (its registered factory;
    ``link``: the link its views carry, which sets the prediction horizons). Zeros of the same
    types when the scenario flies another controller (the loops never read them then; one type,
    one compilation)."""
    if sc.controller not in ("sdc", "sdc-dob"):
        return (np.zeros(1), np.zeros(10), np.zeros((nv, 3)), np.zeros(2), np.zeros((3, 3)), np.zeros((4, nv, 3)),
                np.full(1, math.nan), np.zeros(15), np.zeros((nv, 11)))
    ctrl = registry.make(sc, trim=trim, link=link)
    assert isinstance(ctrl, SwingDampingController)
    ctrl.reset()
    return (np.array(ctrl.design.consts, dtype=float), ctrl.gov.copy(), ctrl.iota.copy(),
            np.array([ctrl.tau_own, ctrl.tau_load], dtype=float), np.zeros((3, 3)), np.zeros((4, nv, 3)),
            np.full(1, math.nan), ctrl.ref_s.copy(), ctrl.obs.copy())  # t_prev NaN: reset() leaves no previous update


def _coop_state(sc: Scenario, trim, nv: int, link: LinkParams):
    """(CTC consts, CTC warm start (w, w_prev, n_solved), CTC alpha, VC consts, thrust_cmd, SDC state)
    and the CTC's α tolerance. Each law's arrays are its own object's (CTCDesign, VelocityController,
    SwingDampingController), built as the reference loop builds them; zeros of the same types for
    the laws the scenario does not fly (the loops never read them; one type, one compilation)."""
    if sc.controller == "ctc":
        c_ctc = CTCDesign.from_scenario(sc).consts
        tol = alpha_tolerance(c_ctc)
    else:
        c_ctc, tol = np.zeros(1), 0.0
    c_vc = VelocityController(sc).consts if sc.controller == "vc" else np.zeros(1)
    warm = (np.zeros((nv, 3)), np.zeros((nv, 3)), np.zeros(nv, dtype=np.int64))  # w, w_prev, n_solved
    # copies: the VC's consts are read-only, the placeholders writable, and numba types a read-only
    # array apart (a second hifi_chunk compile, ~30 s cold); the loops never write either
    coop = (np.array(c_ctc, dtype=float), warm, np.zeros((nv, 3)),
            np.array(c_vc, dtype=float), np.array(trim.u_bar, dtype=float), _sdc_state(sc, trim, link, nv))
    return coop, tol


_COOP_KIND = {"ctc": fl.COOP_CTC, "vc": fl.COOP_VC, "sdc": fl.COOP_SDC, "sdc-dob": fl.COOP_SDC}


def _ctrl_steps(k0: int, k1: int, every: int) -> int:
    """How many k in [k0, k1) are multiples of ``every``."""
    return (k1 - 1) // every - (k0 - 1) // every if k1 > k0 else 0


def _records(n: int, nv: int, nr: int | None):
    """Record arrays (rec_n first) in the order the loop kernels unpack them.

    Uninitialised (np.empty): the loops write every array of a row before counting it in
    rec_n, and :func:`_build_result` keeps rows [0, rec_n) only, so no unwritten value can
    reach a Result. Zero-filling them was a 7 MB memset per 80 s point-mass run (~0.5-1 ms
    of a ~16 ms run).
    """
    e = np.empty
    arrs = [np.zeros(1, dtype=np.int64), e(n), e((n, nv, 3)), e((n, nv, 3)), e((n, 3)),
            e((n, 3)), e((n, 3)), e((n, 3)), e((n, 3)), e((n, 3)), e((n, nv)),
            e((n, nv, 3)), e((n, nv, 3)), e(n)]
    if nr is None:
        return tuple(arrs + [e((n, nv, 3)), e(n)])
    return tuple(arrs + [e((n, nv, 4)), e((n, nv, 3)), e((n, nv, nr)), e((n, nv, nr)),
                         e((n, nv, 3)), e(n), e((n, 3))])


_REQUIRED = ("t", "r_vehicles", "v_vehicles", "r_load", "v_load", "a_load", "r_ref", "v_ref", "a_ref", "tension",
             "thrust_cmd", "thrust", "waypoint_index")


def _build_result(sc, rec, hifi_plant: bool, reason: EndReason, message: str, wall0: float) -> Result:
    """The Result ResultBuilder would build from the same rows (same keys, dtypes, extras)."""
    n = int(rec[0][0])
    if n == 0:  # nothing recorded: what ResultBuilder.build gives for no rows
        data = empty_signals(sc)
        return Result(scenario=sc, end_reason=reason, message=message, extras={},
                      wall_time=time.perf_counter() - wall0, **data)
    # a run that flew to the end filled its arrays: they become the Result's without a copy
    # (copying 16 record arrays cost ~10 % of a point-mass run); an early end keeps the rows
    cols = [a if a.shape[0] == n else a[:n].copy() for a in rec[1:]]
    data = dict(zip(_REQUIRED, cols[:13]))
    data["waypoint_index"] = data["waypoint_index"].astype(int)
    if hifi_plant:
        data.update(quat=cols[13], omega_b=cols[14], rotor_speed=cols[15], shaft_power=cols[16])
        extras = {"alpha": cols[17], "ref_finished": cols[18], "wind": cols[19]}
    else:
        extras = {"alpha": cols[13], "ref_finished": cols[14]}
    return Result(scenario=sc, end_reason=reason, message=message, extras=extras,
                  wall_time=time.perf_counter() - wall0, **data)


def _end(status: int, info: np.ndarray, alpha_tol: float) -> tuple[EndReason, str]:
    """End reason and message, worded as the reference loops word them."""
    t = info[fl.IN_T]
    if status in (fl.ST_TIME_UP, fl.ST_RUNNING):
        return EndReason.TIME_UP, ""
    if status in (fl.ST_INFLOW_DIAG, fl.ST_INFLOW_STEP):
        return EndReason.SOLVER_FAILED, f"t = {t:.3f} s: {int(info[fl.IN_COUNT])} rotor inflow solve(s) failed"
    if status == fl.ST_ALPHA:
        from slungload.control.ctc import AlphaSolveError

        exc = AlphaSolveError(float(info[fl.IN_RESIDUAL]), int(info[fl.IN_COUNT]), info[fl.IN_VEC:fl.IN_VEC + 6].copy(),
                              alpha_tol)
        return EndReason.SOLVER_FAILED, f"t = {t:.3f} s: {exc}"
    if status == fl.ST_DIVERGED:
        return EndReason.DIVERGED, f"t = {t:.3f} s: state is not finite"
    if status == fl.ST_CRASHED:
        return ground_end(t, float(info[fl.IN_RESIDUAL]))
    if status == fl.ST_BAD_THRUST:  # the controller's output blew up: a typed end, the log kept
        return EndReason.DIVERGED, bad_thrust_message(t, info[fl.IN_VEC:fl.IN_VEC + 3])
    raise RuntimeError(f"compiled loop returned unknown status {status}")


# --------------------------------------------------------------------------- hi-fi
def run_hifi_fast(sc: Scenario, rotor_model: str | None = None, progress=None) -> Result:
    """Compiled twin of :func:`slungload.sim.hifi_loop.run_hifi` (same arguments but ``controller``)."""
    wall0 = time.perf_counter()
    reason = unsupported_reason(sc, None, rotor_model, progress)
    if reason is not None:
        raise ScenarioError("sim.engine", "fast", f"the compiled loop does not support {reason}")
    from slungload.sim.hifi_loop import hifi_setup

    su = hifi_setup(sc, rotor_model)  # the blocks, state and rates run_hifi starts from
    trim, params, nr, x, nv = su.trim, su.params, su.nr, su.x, sc.n_vehicles
    sensors, link, load_sensors, onboard, wind = su.sensors, su.link, su.load_sensors, su.onboard, su.wind
    st = hifi.unpack(x, nv, nr)
    ref = su.reference.arrays  # its kernel's arrays
    coop, tol = _coop_state(sc, trim, nv, sc.link)  # run_hifi's SDC sees the scenario's link
    est = onboard.arrays if onboard is not None else idle_arrays(nv)
    stack_arrays = shared_arrays(su.stacks)  # the stacks' own constants and state, one row each
    dt, ctrl_every, inner_every, n_steps = su.dt, su.ctrl_every, su.inner_every, su.n_steps
    lp = _loop_constants(sc, _COOP_KIND[sc.controller], loads_noisy(load_sensors), tol, n_steps, ctrl_every,
                         inner_every)
    omega_sat = np.ascontiguousarray(st.rotor_speed, dtype=float).copy()
    sensor_consts = np.stack([s.consts for s in sensors])
    rec = _records(n_steps // sc.sim.record_every + 1, nv, nr)
    info = np.zeros(fl.IN_SIZE)
    chunk = max(1, int(round((HIFI_CHUNK_S if progress is not None else HIFI_CHUNK_QUIET_S) / dt)))
    k, status = 0, fl.ST_RUNNING
    while status == fl.ST_RUNNING:
        k1 = min(k + chunk, n_steps + 1)
        eta = np.ascontiguousarray(np.stack([s.noise(k1 - k) for s in sensors], axis=1))
        n_ctrl = _ctrl_steps(k, k1, ctrl_every)  # the link's and load sensors' draws of [k, k1)
        u_loss = link.loss_draws(n_ctrl)
        eta_load = load_noise(load_sensors, n_ctrl, nv)
        eta_wind = wind.noise(k1 - k)  # the wind's normals of [k, k1), its own stream
        status, k = fl.hifi_chunk(k, k1, lp, x, params, omega_sat, (wind.consts, wind.state), eta_wind, sensor_consts,
                                  eta, eta_load,
                                  (link.consts, link.state), u_loss, ref, coop, stack_arrays, rec, info, est)
        if progress is not None and status == fl.ST_RUNNING:
            progress(k * dt)
    end_reason, message = _end(status, info, tol)
    res = _build_result(sc, rec, True, end_reason, message, wall0)
    if onboard is not None:
        onboard.attach(res)
    return res


# --------------------------------------------------------------------------- point mass
def run_pointmass_fast(sc: Scenario) -> Result:
    """Compiled twin of :func:`slungload.sim.pointmass_loop.run_pointmass` with the scenario's CTC or SDC."""
    wall0 = time.perf_counter()
    reason = unsupported_reason(sc)
    if reason is not None:
        raise ScenarioError("sim.engine", "fast", f"the compiled loop does not support {reason}")
    from slungload.sim.pointmass_loop import initial_conditions

    trim, p, x, cog0, link_params = initial_conditions(sc)
    nv = sc.n_vehicles
    ref = make_reference(sc.reference, cog0, trim.d_bar, sc.px4, scenario=sc).arrays  # its kernel's arrays
    link = FormationLink(nv, link_params, sc.sensors.payload_source, sc.sim.controller_dt)
    link.reset(np.random.default_rng(np.random.SeedSequence(sc.sim.seed)))  # the link's stream, as run_pointmass
    load_sensors = make_payload_sensors(sc, np.random.SeedSequence(sc.sim.seed).spawn(nv))  # as run_pointmass
    coop, tol = _coop_state(sc, trim, nv, link_params)  # run_pointmass's SDC predicts over the link it sees
    dt = sc.sim.dt
    ratio = int(round(sc.sim.controller_dt / dt))
    n_steps = int(round(sc.sim.t_final / dt))
    lp = _loop_constants(sc, _COOP_KIND[sc.controller], loads_noisy(load_sensors), tol, n_steps, ratio, 1)
    u = np.array(trim.u_bar, dtype=float)
    rec = _records(n_steps // sc.sim.record_every + 1, nv, None)
    info = np.zeros(fl.IN_SIZE)
    chunk = max(1, int(min(POINTMASS_CHUNK_S / dt, n_steps + 1)))
    k, status = 0, fl.ST_RUNNING
    while status == fl.ST_RUNNING:
        k1 = min(k + chunk, n_steps + 1)
        n_ctrl = _ctrl_steps(k, k1, ratio)
        u_loss = link.loss_draws(n_ctrl)
        eta_load = load_noise(load_sensors, n_ctrl, nv)
        status, k = fl.pointmass_chunk(k, k1, lp, x, p, u, eta_load, (link.consts, link.state), u_loss, ref, coop,
                                       rec, info)
    end_reason, message = _end(status, info, tol)
    return _build_result(sc, rec, False, end_reason, message, wall0)
