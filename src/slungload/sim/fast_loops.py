"""Compiled multi-rate loops: the hi-fi plant and the point-mass plant, one chunk of steps per call.

Each kernel runs plant steps ``k0 <= k < k1`` of the loop that ``sim/hifi_loop.py`` (resp.
``sim/pointmass_loop.py``) writes in Python, in the same order, on the same compiled physics:

- hi-fi: ``hifi._diagnostics_kernel`` at (t, x), then stages 2-4 of ``hifi.step``
  (:func:`hifi.step_from_k1`) with the first stage taken from those diagnostics (only the motor
  rows, which depend on the new command, are recomputed) instead of a second evaluation at the
  same point. The reference solves the rotor inflow there again, from the diagnostics' own
  solution; the two differ in the last bits (~1e-14 m on positions over seconds of flight);
- point mass: ``pointmass.rhs_into`` / ``pointmass.rk4_into``, the allocation-free kernels that
  ``pointmass.rhs`` / ``rk4_step`` themselves wrap;
- CTC: :func:`slungload.control.ctc.ctc_step_into`, the allocation-free core that
  ``ctc.ctc_step_kernel`` itself calls; the sensors, the link, the reference and the flight
  stacks: the kernels of :mod:`slungload.model.sensors`, :mod:`slungload.model.link`,
  :mod:`slungload.control.reference` and :mod:`slungload.control.flightstack` their objects call;
- SDC: ``improved.sdc_update_into`` itself, the allocation-free kernel
  ``SwingDampingController.update`` calls (:func:`_sdc_update` keeps the object's state
  handling around it); VC: ``vc.vc_setpoint_into``, the kernel ``VelocityController.update``
  calls, on the controller's own ``consts``.

The small kernels called in every step (point-mass rhs and RK4, the CTC solve and its
pieces, the ideal link) are compiled ``inline="always"``: numba increments and decrements the
reference count of every array argument of a call it does not inline (atomic operations,
calls), which cost more than the arithmetic of the point-mass right-hand side (0.46 -> 0.31 us
per RK4 step). Inlining changes no operation, so no result. The larger blocks (link rings,
``_ctc_update``, the flight stack) stay calls: inlining them into both loops doubled the cold
compile.

Every state array is updated in place, so the caller (``sim/fast.py``) can call a kernel chunk
after chunk (pre-drawing each chunk's noise, reporting progress) and then build the
:class:`~slungload.sim.result.Result` from the record arrays.

Returns ``(status, k)``: ``ST_RUNNING`` when the chunk is done, otherwise why the run ended
at step k; failure details (times, counts, the CTC errors) go to ``info`` (``IN_*``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from slungload.model import hifi
from slungload.model import pointmass as pm
from slungload.model.propulsion import motor_derivative, saturated_speed_command
from slungload.control.reference import RO_A, RO_FINISHED, RO_INDEX, RO_R, RO_V, reference_sample
from slungload.model.wind import wind_sample_into
from slungload.model.link import ideal_link_views, link_is_ideal, link_views, same_view
from slungload.model.sensors import M_A, M_P, M_Q, M_SIZE, M_V, M_W, load_inputs_into, measure_into
from slungload.control.flightstack import SC_THRUST_FULL, SP_POSITION, SP_THRUST, SS_THR_SP, stack_inner, stack_outer
from slungload.control.ctc import ctc_step_into, predicted_warm_start
from slungload.control.improved import sdc_update_into
from slungload.control.vc import vc_setpoint_into
from slungload.sim.onboard import FL_ON, onboard_estimate_into

ST_RUNNING, ST_TIME_UP, ST_INFLOW_DIAG, ST_ALPHA, ST_INFLOW_STEP, ST_DIVERGED, ST_CRASHED, ST_BAD_THRUST = range(8)
# info: time of the event, a count (failed inflow solves, alpha iterations), alpha residual,
# the vehicle, then rho (3), sigma (3) of a failed alpha solve or the offending thrust force (3)
IN_T, IN_COUNT, IN_RESIDUAL, IN_VEHICLE, IN_VEC, IN_SIZE = 0, 1, 2, 3, 4, 10
# loop constants (float array)
LP_DT, LP_CTRL_DT, LP_N_STEPS, LP_CTRL_EVERY, LP_INNER_EVERY, LP_RECORD_EVERY = 0, 1, 2, 3, 4, 5
LP_M, LP_ML, LP_MTOT, LP_COOP, LP_SBUS_MIN, LP_SBUS_MAX, LP_OMEGA_MAX = 6, 7, 8, 9, 10, 11, 12
LP_ALPHA_TOL, LP_ALPHA_MAXIT = 13, 14
LP_LOAD_NOISE, LP_SIZE = 15, 16  # 1: the load sensed on board with noise (eta_load added), 0: its state as it is
COOP_CTC, COOP_VC, COOP_SDC = 0, 1, 2
# the set-point kinds as numpy int64, not Python ints: numba types a Python int global as a literal
# and compiles stack_outer once per literal value; as int64 it is the reference loop's own compile
_SP_THRUST, _SP_POSITION = np.int64(SP_THRUST), np.int64(SP_POSITION)
REUSE_DIAGNOSTICS_AS_K1 = True  # False: hifi.step as the reference calls it (bit-identical, ~20 % slower)


# error_model="numpy" on the loop kernels (and what is inlined into them): a float division by
# zero gives inf/nan, as numpy does in the reference loops, instead of a checked division that
# raises ZeroDivisionError; finite results are the same bits. The checks cost ~25 % of a
# point-mass step (16 -> 12 ms per 80 s run, measured back to back); a non-finite state ends
# the run as DIVERGED with its log kept.
@njit(cache=True, error_model="numpy")
def _ctc_update(t, view_r, view_v, view_rl, view_vl, ro, c, tol, maxit, warm, ctc_alpha, u_out, info, scratch):
    """CooperativeTransportController.update: each vehicle's u_i from its own view (Newton α).

    Each view is one ``ctc_step_kernel`` (its allocation-free twin) from the controller's
    predicted warm start (``ctc.predicted_warm_start``); a vehicle that sees exactly what
    vehicle 0 sees, from the same start, reuses vehicle 0's solve (the same result to the last
    bit). warm = (w, w_prev, n_solved) as the controller keeps them, updated in place.
    Returns False (info filled as AlphaSolveError needs it) when a solve fails.
    scratch : (16, 3) work array (no allocation per call).
    """
    ctc_w, ctc_w_prev, n_solved = warm
    nv = view_r.shape[0]
    u = scratch[0:2]
    alpha = scratch[2]
    rho = scratch[3]
    sigma = scratch[4]
    start_0 = scratch[5]
    work = scratch[6:12]
    J = scratch[12:15]
    start_i = scratch[15]
    ok, it, nr = False, 0, 0.0
    for i in range(nv):
        start = start_0 if i == 0 else start_i
        predicted_warm_start(ctc_w[i], ctc_w_prev[i], n_solved[i], start)
        if i == 0 or not (same_view(view_r, view_v, view_rl, view_vl, i, 0) and start_i[0] == start_0[0]
                          and start_i[1] == start_0[1] and start_i[2] == start_0[2]):
            # one call site: ctc_step_into is inlined once
            ok, it, nr = ctc_step_into(view_r[i], view_v[i], view_rl[i], view_vl[i], ro[RO_R:RO_R + 3],
                                       ro[RO_V:RO_V + 3], start, c, tol, maxit, u, alpha, rho, sigma, work, J)
        for k in range(3):
            ctc_w_prev[i, k] = ctc_w[i, k]
            ctc_w[i, k] = rho[k] + alpha[k]  # the controller's w = rho + alpha
        n_solved[i] += 1
        if not ok:
            info[IN_T] = t
            info[IN_COUNT] = it
            info[IN_RESIDUAL] = nr
            info[IN_VEHICLE] = i
            for k in range(3):
                info[IN_VEC + k] = rho[k]
                info[IN_VEC + 3 + k] = sigma[k]
            return False
        for k in range(3):
            ctc_alpha[i, k] = alpha[k]
            u_out[i, k] = u[i, k]
    return True


@njit(cache=True, error_model="numpy")
def _sdc_update(t, view_r, view_v, view_rl, view_vl, ro, dt_nominal, sdc, u_out):
    """SwingDampingController.update: every vehicle's u_i from its own view, by the same
    compiled ``sdc_update_into`` the object calls (allocation-free, inlined), with the object's
    state handling.

    sdc = (consts, gov (10,), iota (N, 3), taus (2,), ref (3, 3), views (4, N, 3), t_prev (1,),
    ref_s (15,), obs (N, 11)), the object's attributes (``design.consts``, ``gov``, ``iota``, ``_taus``,
    ``_ref``, ``_views``, ``_t_prev`` with NaN for None, ``ref_s``, ``obs``); gov, iota, t_prev,
    ref_s, obs advance in place (the SDC and the SDC-DOB: its consts switch the observer on).
    """
    c, gov, iota, taus, ref, views, t_prev, ref_s, obs = sdc
    for k in range(3):
        ref[0, k] = ro[RO_R + k]
        ref[1, k] = ro[RO_V + k]
        ref[2, k] = ro[RO_A + k]
    if math.isnan(t_prev[0]):  # the first update: as the object's (j_s = 0)
        dt = dt_nominal
        for k in range(3):
            gov[k] = ref[0, k]
            gov[3 + k] = 0.0
            gov[6 + k] = ref[2, k]
        gov[9] = 1.0
    else:
        dt = t - t_prev[0]  # the loops' t only advances, so the object's dt > 0 check never fires
    t_prev[0] = t
    for i in range(view_r.shape[0]):  # own state from the own view, the load's as that view carries it
        for k in range(3):
            views[0, i, k] = view_r[i, i, k]
            views[1, i, k] = view_v[i, i, k]
            views[2, i, k] = view_rl[i, k]
            views[3, i, k] = view_vl[i, k]
    sdc_update_into(gov, ref, dt, views, iota, obs, taus, c, u_out, ref_s)


@njit(cache=True, error_model="numpy")
def hifi_chunk(k0, k1, lp, x, params, omega_sat, wind_field, eta_wind, sensors, eta, eta_load,
               link, u_loss, ref, coop, stacks, rec, info, est):
    """Plant steps k0 <= k < k1 of ``run_hifi`` (CTC, VC or SDC).

    lp : loop constants (LP_*); x : plant state; params : ``hifi.pack_hifi`` (its inflow warm
    start is updated as the reference's); omega_sat : (nv, nr) held rotor-speed command;
    wind_field = (consts, state) of a ``model.wind.WindField`` (state updated in place), sampled
    at every step by ``wind.wind_sample_into``; eta_wind : (k1 - k0, N_WIND_DRAWS) its normals
    (``WindField.noise``); sensors : (nv, VS_SIZE) each vehicle's ``VehicleSensors.consts``;
    eta : (k1 - k0, nv, N_DRAWS) scaled sensor noise of this chunk (``VehicleSensors.noise``);
    eta_load : (controller steps in the chunk, nv, 6) scaled on-board load-sensor noise (read
    only when lp[LP_LOAD_NOISE]; otherwise one row of zeros, ``model.sensors.load_noise``);
    link = (consts, state) of a ``model.link.FormationLink``; u_loss : (controller steps in the
    chunk, channels) its uniforms (``FormationLink.loss_draws``);
    ref = Reference.arrays; coop = (ctc consts, (w, w_prev, n_solved), ctc_alpha, VC consts,
    thrust_cmd, the SDC state as :func:`_sdc_update` takes it): the loop reads the parts of the law
    lp[LP_COOP] names (COOP_*) only;
    stacks = (consts (nv, nc), state (nv, ns)): the flight stacks' own arrays
    (``flightstack.shared_arrays``), updated in place;
    rec = record arrays and rec_n (1,) the number of rows written;
    est = the on-board load estimation's arrays (``sim.onboard``; flags off: not run).
    """
    lk_consts, lk_state = link
    rc, segs, waypoints, rs, ro = ref
    c_ctc, ctc_warm, ctc_alpha, c_vc, thrust_cmd, sdc = coop
    stc, sts = stacks
    (rec_n, r_t, r_rv, r_vv, r_rl, r_vl, r_al, r_rr, r_vr, r_ar, r_ten, r_ucmd, r_thr, r_wp, r_q, r_w, r_om, r_pw,
     r_alpha, r_fin, r_wind) = rec
    dt = lp[LP_DT]
    ctrl_dt = lp[LP_CTRL_DT]
    n_steps = int(lp[LP_N_STEPS])
    ctrl_every = int(lp[LP_CTRL_EVERY])
    inner_every = int(lp[LP_INNER_EVERY])
    record_every = int(lp[LP_RECORD_EVERY])
    m, ml, M = lp[LP_M], lp[LP_ML], lp[LP_MTOT]
    coop_kind = int(lp[LP_COOP])
    ideal_link = link_is_ideal(lk_consts)
    load_noise = lp[LP_LOAD_NOISE] > 0.5
    nv, nr = int(params[hifi.P_NV]), int(params[hifi.P_NR])
    ns = 13 + nr
    lo = nv * ns
    tau = params[hifi.P_TAU]
    meas = np.empty((nv, M_SIZE))
    mp = np.empty((nv, 3))
    mv = np.empty((nv, 3))
    pv = np.empty((nv, 3))
    cog = np.empty(3)
    view_r = np.empty((nv, nv, 3))
    view_v = np.empty((nv, nv, 3))
    view_rl = np.empty((nv, 3))
    view_vl = np.empty((nv, 3))
    load_r = np.empty((nv, 3))
    load_v = np.empty((nv, 3))
    u_ctc = np.empty((nv, 3))
    sp = np.empty(10)
    cmd = np.empty((nv, nr))
    scratch = np.empty((16, 3))
    wc, ws = wind_field
    wind = np.empty((nv + 1, 3))
    bp = np.empty((nv + 1, 3))
    bv = np.empty((nv + 1, 3))
    i_ctrl = 0
    for k in range(k0, k1):
        t = k * dt
        for b in range(nv + 1):  # wind at every body (ZOH over the step), as run_hifi samples it
            o = b * ns if b < nv else lo
            for j in range(3):
                bp[b, j] = x[o + j]
                bv[b, j] = x[o + 3 + j]
        wind_sample_into(t, bp, bv, dt, wc, ws, eta_wind[k - k0], wind)
        xd, n_fail, diag = hifi._diagnostics_kernel(t, x, (omega_sat, wind), params)
        if n_fail > 0:
            info[IN_T] = t
            info[IN_COUNT] = n_fail
            return ST_INFLOW_DIAG, k
        for i in range(nv):
            o = i * ns
            measure_into(sensors[i], x[o:o + 3], x[o + 3:o + 6], x[o + 6:o + 10], x[o + 10:o + 13], xd[o + 3:o + 6],
                         xd[o + 10:o + 13], eta[k - k0, i], meas[i])
        if k % ctrl_every == 0:
            for j in range(3):
                s = 0.0
                for i in range(nv):
                    pv[i, j] = x[i * ns + j]
                    mp[i, j] = meas[i, M_P + j]
                    mv[i, j] = meas[i, M_V + j]
                    s += x[i * ns + j]
                cog[j] = (m * s + ml * x[lo + j]) / M  # (16)
            reference_sample(t, pv, cog, ctrl_dt, rc, segs, waypoints, rs, ro)
            load_inputs_into(x[lo:lo + 3], x[lo + 3:lo + 6], load_noise, eta_load[i_ctrl if load_noise else 0],
                             load_r, load_v)
            if est[0][FL_ON] > 0.5:  # payload_source "estimator": each vehicle's own estimate (sim/onboard.py)
                onboard_estimate_into(t, x, meas, nr, est, load_r, load_v)
            if ideal_link:
                ideal_link_views(mp, mv, load_r, load_v, view_r, view_v, view_rl, view_vl)
            else:
                link_views(t, lk_consts, lk_state, u_loss[i_ctrl], mp, mv, load_r, load_v,
                           view_r, view_v, view_rl, view_vl)
            i_ctrl += 1
            if coop_kind != COOP_VC:  # CTC or SDC: ThrustSetpoint(u_i, yaw 0) to each stack
                if coop_kind == COOP_CTC:
                    if not _ctc_update(t, view_r, view_v, view_rl, view_vl, ro, c_ctc, lp[LP_ALPHA_TOL],
                                       int(lp[LP_ALPHA_MAXIT]), ctc_warm, ctc_alpha, u_ctc, info, scratch):
                        return ST_ALPHA, k
                else:
                    _sdc_update(t, view_r, view_v, view_rl, view_vl, ro, ctrl_dt, sdc, u_ctc)
                for i in range(nv):
                    for j in range(3):
                        sp[j] = u_ctc[i, j]
                    sp[3] = 0.0
                    if not stack_outer(t, meas[i, M_P:M_P + 3], meas[i, M_V:M_V + 3], meas[i, M_A:M_A + 3], _SP_THRUST,
                                       sp, stc[i], sts[i]):
                        info[IN_T] = t
                        info[IN_VEHICLE] = i
                        for j in range(3):
                            info[IN_VEC + j] = sp[j]
                        return ST_BAD_THRUST, k
                    for j in range(3):
                        thrust_cmd[i, j] = u_ctc[i, j]
            else:
                for i in range(nv):  # VelocityController: slot r_r + d_bar_i, feed-forward v_r (a_r)
                    vc_setpoint_into(i, ro[RO_R:RO_R + 3], ro[RO_V:RO_V + 3], ro[RO_A:RO_A + 3], c_vc, sp)
                    stack_outer(t, meas[i, M_P:M_P + 3], meas[i, M_V:M_V + 3], meas[i, M_A:M_A + 3], _SP_POSITION, sp,
                                stc[i], sts[i])
                    for j in range(3):  # thrust_force_setpoint
                        thrust_cmd[i, j] = sts[i, SS_THR_SP + j] * stc[i, SC_THRUST_FULL]
        if k % inner_every == 0:
            for i in range(nv):
                o = i * ns  # the ESCs report the shaft speeds (telemetry)
                stack_inner(t, meas[i, M_Q:M_Q + 4], meas[i, M_W:M_W + 3], meas[i, M_V:M_V + 3],
                            x[o + 13:o + 13 + nr], stc[i], sts[i], cmd[i])
            omega_sat[:, :] = saturated_speed_command(cmd, lp[LP_SBUS_MIN], lp[LP_SBUS_MAX], lp[LP_OMEGA_MAX])
        if k % record_every == 0:
            n = rec_n[0]
            r_t[n] = t
            for i in range(nv):
                o = i * ns
                for j in range(3):
                    r_rv[n, i, j] = x[o + j]
                    r_vv[n, i, j] = x[o + 3 + j]
                    r_w[n, i, j] = x[o + 10 + j]
                    r_ucmd[n, i, j] = thrust_cmd[i, j]
                    r_thr[n, i, j] = diag[i, 4 * nr + j]
                    r_alpha[n, i, j] = ctc_alpha[i, j] if coop_kind == COOP_CTC else 0.0
                for j in range(4):
                    r_q[n, i, j] = x[o + 6 + j]
                for j in range(nr):
                    r_om[n, i, j] = x[o + 13 + j]
                    r_pw[n, i, j] = diag[i, nr + j] * x[o + 13 + j]  # shaft power Q Omega
                r_ten[n, i] = diag[i, 4 * nr + 3]
            for j in range(3):
                r_rl[n, j] = x[lo + j]
                r_vl[n, j] = x[lo + 3 + j]
                r_al[n, j] = xd[lo + 3 + j]
                r_rr[n, j] = ro[RO_R + j]
                r_vr[n, j] = ro[RO_V + j]
                r_ar[n, j] = ro[RO_A + j]
                r_wind[n, j] = wind[nv, j]
            r_wp[n] = ro[RO_INDEX]
            r_fin[n] = ro[RO_FINISHED]
            rec_n[0] = n + 1
        if k == n_steps:
            return ST_TIME_UP, k
        # RK4 whose first stage is the diagnostics' evaluation at (t, x): only the motor rows
        # depend on the command, which changed since; the reference (hifi.step) solves the
        # inflow at this point a second time, from this solution (a last-bit difference)
        if REUSE_DIAGNOSTICS_AS_K1:
            stage1 = xd.copy()
            for i in range(nv):
                for j in range(nr):
                    o = i * ns + 13 + j
                    stage1[o] = motor_derivative(x[o], omega_sat[i, j], tau)
            x_new, n_fail = hifi.step_from_k1(t, x, stage1, (omega_sat, wind), params, dt)
        else:
            x_new, n_fail = hifi.step(t, x, (omega_sat, wind), params, dt)
        x[:] = x_new
        if n_fail > 0:
            info[IN_T] = t
            info[IN_COUNT] = n_fail
            return ST_INFLOW_STEP, k
        for j in range(x.shape[0]):
            if not math.isfinite(x[j]):
                info[IN_T] = t + dt
                return ST_DIVERGED, k
        zmax = x[lo + 2]
        for i in range(nv):
            zmax = max(zmax, x[i * ns + 2])
        if zmax >= 0.0:
            info[IN_T] = t + dt
            info[IN_RESIDUAL] = zmax
            return ST_CRASHED, k
    return ST_RUNNING, k1


@njit(cache=True, error_model="numpy")
def pointmass_chunk(k0, k1, lp, x, p, u, eta_load, link, u_loss, ref, coop, rec, info):
    """Plant steps k0 <= k < k1 of ``run_pointmass`` with the CTC or the SDC (lp[LP_COOP]; true
    states through the link).

    Arguments as :func:`hifi_chunk`; p : ``pointmass.pack_pointmass``; u : (N, 3) held thrust
    forces; rec without the attitude, rotor and wind signals.
    """
    load_noise = lp[LP_LOAD_NOISE] > 0.5
    lk_consts, lk_state = link
    rc, segs, waypoints, rs, ro = ref
    c_ctc, ctc_warm, ctc_alpha, c_vc, thrust_cmd, sdc = coop
    rec_n, r_t, r_rv, r_vv, r_rl, r_vl, r_al, r_rr, r_vr, r_ar, r_ten, r_ucmd, r_thr, r_wp, r_alpha, r_fin = rec
    dt = lp[LP_DT]
    ctrl_dt = lp[LP_CTRL_DT]
    n_steps = int(lp[LP_N_STEPS])
    ratio = int(lp[LP_CTRL_EVERY])
    record_every = int(lp[LP_RECORD_EVERY])
    m, ml, M = lp[LP_M], lp[LP_ML], lp[LP_MTOT]
    coop_kind = int(lp[LP_COOP])
    ideal_link = link_is_ideal(lk_consts)
    nv = int(p[pm.P_NV])
    lo = 6 * nv
    nx = x.shape[0]
    rv = np.empty((nv, 3))
    vv = np.empty((nv, 3))
    cog = np.empty(3)
    view_r = np.empty((nv, nv, 3))
    view_v = np.empty((nv, nv, 3))
    view_rl = np.empty((nv, 3))
    view_vl = np.empty((nv, 3))
    load_r = np.empty((nv, 3))
    load_v = np.empty((nv, 3))
    xd = np.empty(nx)
    ten = np.empty(nv)
    ten_stage = np.empty(nv)
    work = np.empty((4, nx))
    scratch = np.empty((16, 3))
    i_ctrl = 0
    for k in range(k0, k1):
        t = k * dt
        for i in range(nv):
            for j in range(3):
                rv[i, j] = x[6 * i + j]
                vv[i, j] = x[6 * i + 3 + j]
        if k % ratio == 0:
            for j in range(3):
                s = 0.0
                for i in range(nv):
                    s += rv[i, j]
                cog[j] = (m * s + ml * x[lo + j]) / M  # (16)
            reference_sample(t, rv, cog, ctrl_dt, rc, segs, waypoints, rs, ro)
            load_inputs_into(x[lo:lo + 3], x[lo + 3:lo + 6], load_noise, eta_load[i_ctrl if load_noise else 0], load_r,
                             load_v)
            if ideal_link:
                ideal_link_views(rv, vv, load_r, load_v, view_r, view_v, view_rl, view_vl)
            else:
                link_views(t, lk_consts, lk_state, u_loss[i_ctrl], rv, vv, load_r, load_v,
                           view_r, view_v, view_rl, view_vl)
            i_ctrl += 1
            if coop_kind == COOP_SDC:
                _sdc_update(t, view_r, view_v, view_rl, view_vl, ro, ctrl_dt, sdc, u)
            elif not _ctc_update(t, view_r, view_v, view_rl, view_vl, ro, c_ctc, lp[LP_ALPHA_TOL],
                                 int(lp[LP_ALPHA_MAXIT]), ctc_warm, ctc_alpha, u, info, scratch):
                return ST_ALPHA, k
        pm.rhs_into(x, u, p, xd, ten)  # the record's load acceleration and tensions, RK4's k1
        if k % record_every == 0:
            n = rec_n[0]
            r_t[n] = t
            for i in range(nv):
                for j in range(3):
                    r_rv[n, i, j] = rv[i, j]
                    r_vv[n, i, j] = vv[i, j]
                    r_ucmd[n, i, j] = u[i, j]
                    r_thr[n, i, j] = u[i, j]
                    r_alpha[n, i, j] = ctc_alpha[i, j]
                r_ten[n, i] = ten[i]
            for j in range(3):
                r_rl[n, j] = x[lo + j]
                r_vl[n, j] = x[lo + 3 + j]
                r_al[n, j] = xd[lo + 3 + j]
                r_rr[n, j] = ro[RO_R + j]
                r_vr[n, j] = ro[RO_V + j]
                r_ar[n, j] = ro[RO_A + j]
            r_wp[n] = ro[RO_INDEX]
            r_fin[n] = ro[RO_FINISHED]
            rec_n[0] = n + 1
        if k == n_steps:
            return ST_TIME_UP, k
        pm.rk4_into(x, xd, u, p, dt, work, ten_stage)
        for j in range(nx):
            if not math.isfinite(x[j]):
                info[IN_T] = t + dt
                return ST_DIVERGED, k
    return ST_RUNNING, k1
