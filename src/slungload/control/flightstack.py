"""One vehicle's PX4-style cascade (Figure 3): set-point -> thrust vector -> attitude -> rates -> rotors.

``update_outer`` (100 Hz, ``sim.controller_dt``) runs PX4's PositionControl:

- :class:`~slungload.control.interfaces.PositionSetpoint` (VC): position P, velocity PID,
  acceleration -> thrust, vertical priority, anti-windup.
- :class:`~slungload.control.interfaces.ThrustSetpoint` (CTC): PX4's offboard
  acceleration-only path. PX4's ``_accelerationControl`` takes a *kinematic* acceleration a and
  produces the normalised thrust ``T = (T_h / g)(a - g e_z)``, i.e. it assumes that the hover
  thrust T_h balances gravity on an "effective mass" ``m_hat = T_h T_full / g`` (T_full: thrust
  with every rotor at full speed). The force set-point u [N] is therefore converted as
  ``a = u / m_hat + g e_z``, and projected with the coupled form (MPC_ACC_DECOUPLE = 0
  behaviour: body z along the full specific force), so that whenever no limit is active the
  thrust vector asked for is exactly u / T_full, whatever T_h is. (The decoupled form would
  scale u's horizontal part by u_z / (-m_hat g): a force set-point already fixes the
  direction, there is nothing to decouple.) This is the paper's a_sp = u_i / m with m read as
  the mass the hover-thrust estimate implies; with T_h = m g / T_full it is literally
  u_i / m. Tilt (MPC_TILTMAX_AIR), thrust (MPC_THR_MIN/MAX) and vertical-priority limits
  still apply.

Then ``thrustToAttitude`` gives the attitude set-point and the collective thrust.

``update_inner`` (``px4.rate_loop_hz``, 200 Hz: the plant step, zero-order hold) runs the
attitude controller (every ``rate_loop_hz / attitude_rate_hz`` calls), the body-rate PID on the
low-passed gyro with D on the low-passed gyro derivative, the yaw-torque low-pass, and the
allocation; it returns rotor-speed commands.

Hover thrust: PX4 estimates it online (mc_hover_thrust_estimator). With
``px4.hover_thrust_source = "trim"`` T_h is the vertical trim thrust of Lemma 1 (the vehicle
plus its share of the load, ``trim.u_bar``) over T_full at the initial altitude: the value a
converged estimator holds in the initial hover. With ``px4.velocity_integrator_init = "trim"``
the velocity integrator starts at the acceleration that produces the trim thrust (its
horizontal part balances the cable's pull), as after a converged hover. Both controllers use
the same flight stack, so the same treatment.

Thrust map (``px4.thrust_map``, Assumption 1: the inner loop delivers the commanded force).
The allocator's outputs are rotor thrusts in PX4's units, ``u_j = T_j / T_max,j``. ``"kt"``
turns them into speeds by the paper's control model, ``Omega_j = Omega_max sqrt(u_j)``; on the
BEMT plant that delivers 1.56 % too little thrust in hover. ``"stand"`` inverts the thrust
curve the plant's own coaxial pair gives on a simulated thrust stand
(:mod:`slungload.control.thrust_curve`), ``Omega_j = Omega_max sqrt(u_j / kappa)``.
``"stand_rpm"`` adds a collective trim closed on the rotor speeds the ESCs report
(ESC RPM telemetry; the plant's shaft speeds, noise-free): each call compares the thrust the
stand's curve gives at the reported speeds, ``kappa sum_j B_n[T, j] (Omega_j / Omega_max)^2``,
with the thrust asked for one motor lag earlier (the allocated collective through the motor's
own first-order lag), and integrates the difference into the collective with time constant
``px4.thrust_trim_tau``. It removes what a static map cannot: with the paper's sensor noise the
outputs jitter (~15 % of hover, mostly the roll/pitch rate loops), and ``sqrt`` of a jittering
output, smoothed by the motor lag and squared again by the rotor, averages ~0.3 % less thrust
than the mean output asks (Jensen's inequality). The trim sees only the rotors, never the
accelerometer, so it cannot take the cable's pull (or any other external force) for a thrust
error; PX4's hover-thrust estimator would (docs/flight-stack.md, "Thrust map"). Frozen while
the allocator cuts the collective (saturation), limited to ``THRUST_TRIM_LIMIT``; without
telemetry (``rotor_speed=None``) it holds its value. ``"stand_inflow"`` (default) is
``"stand_rpm"`` on an inflow-aware curve: the hover stand's ``kappa`` times the factor
``f(lambda_c, mu)`` a wind-tunnel sweep of the same pair gives (``thrust_curve.inflow_table``),
looked up at the discs' air speeds (the measured navigation velocity rotated into body axes:
still air, the vehicle does not know the wind) and at each rotor's own speed, in the inversion
``u_j = kappa f (Omega_j / Omega_max)^2`` and in the trim's delivered-thrust estimate alike (so
the trim does not undo it). In a move the moving, tilted discs make up to ~0.7 % more thrust per
Omega^2 than in hover; a hover stand cannot see that, the trim neither.

Air density: the thrust scale T_full = gamma sum_j kT_j Omega_max^2 needs gamma = rho / rho_ref;
by default the ISA value at the vehicle's initial altitude (an air-data estimate), constant
during the run (altitude changes by metres).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from slungload.control import px4
from slungload.control.allocation import YAW, Allocation
from slungload.control.interfaces import (PositionSetpoint, RotorCommand, ThrustSetpoint,
                                          VehicleMeasurement)
from slungload.scenario.spec import G0, CannotHoverError, Scenario, ScenarioError

_SAT_EPS = 1e-6  # normalised torque below which an axis counts as fully allocated
THRUST_TRIM_LIMIT = 0.02  # |trim| of "stand_rpm" [normalised thrust] (6 % of the tc1 hover thrust)
THRUST_MAPS = {"kt": 0, "stand": 1, "stand_rpm": 2, "stand_inflow": 3}  # px4.thrust_map -> the twin's SC_THRUST_MAP


def density_ratio_at(scenario: Scenario, z_ned: float) -> float:
    """gamma = rho / rho_ref at NED height z, from the scenario's atmosphere (ISA or constant)."""
    atm = scenario.atmosphere
    if not atm.use_isa:
        rho = atm.rho_const
    else:
        from slungload.model.atmosphere import isa_density

        rho = float(isa_density(atm.field_elevation - z_ned))
    return rho / scenario.rotor.rho_ref


class PX4FlightStack:
    """PX4 cascade of one vehicle, implementing :class:`~slungload.control.interfaces.FlightStack`.

    Parameters
    ----------
    scenario : Scenario
    vehicle_index : int  which vehicle (selects the trim thrust and initial altitude)
    density_ratio : float, optional  gamma = rho / rho_ref; default: ISA at the initial altitude
    trim_force : ndarray, shape (3,), optional  [N]  thrust force that holds the vehicle in the
        initial hover; default Lemma 1's ``u_bar[vehicle_index]``. Sets the hover thrust and the
        initial integrator (see the module docstring). A lone vehicle: ``(0, 0, -m g)``.
    rotor_model : str, optional  'bemt' or 'quadratic': the plant rotors the thrust stand measures
        (``px4.thrust_map`` "stand", "stand_rpm", "stand_inflow"); default ``sim.rotor_model``
    """

    def __init__(self, scenario: Scenario, vehicle_index: int = 0, *, density_ratio: float | None = None,
                 trim_force=None, rotor_model: str | None = None):
        nv = scenario.n_vehicles
        if not 0 <= vehicle_index < nv:
            raise ScenarioError("vehicle_index", vehicle_index, f"must lie in [0, {nv - 1}]")
        prm = scenario.px4
        self.params = prm
        self.vehicle_index = vehicle_index
        z0 = float(scenario.initial.r_vehicles[vehicle_index, 2])
        gamma = density_ratio_at(scenario, z0) if density_ratio is None else float(density_ratio)
        self.allocation = Allocation.from_scenario(scenario, gamma)
        self.thrust_map = prm.thrust_map
        if prm.thrust_map == "kt":
            self.thrust_curve = None
            self.kappa = 1.0
        else:
            from slungload.control.thrust_curve import stand_curve

            self.thrust_curve = stand_curve(scenario, gamma, rotor_model or scenario.sim.rotor_model)
            self.kappa = self.thrust_curve.kappa  # pair thrust on the stand / gamma (kT_up + kT_down) Omega^2
        self.inflow_table = None  # "stand_inflow": the wind-tunnel stand's factor f(lambda_c, mu)
        self._inflow = np.zeros(0)
        if prm.thrust_map == "stand_inflow":
            from slungload.control.thrust_curve import disc_air_speeds, inflow_factor, inflow_omega, inflow_table

            self._inflow_fns = (disc_air_speeds, inflow_factor, inflow_omega)
            self.inflow_table = inflow_table(scenario, gamma, rotor_model or scenario.sim.rotor_model)
            self._inflow = self.inflow_table.packed()
        self._alpha_motor = 1.0 - math.exp(-1.0 / (prm.rate_loop_hz * scenario.motor.tau))  # exact ZOH lag
        self._alpha_trim = 1.0 / (prm.rate_loop_hz * prm.thrust_trim_tau)
        if trim_force is None:
            from slungload.model.geometry import trim_for

            trim_force = trim_for(scenario).u_bar[vehicle_index]
        trim_force = np.asarray(trim_force, dtype=float).reshape(3)
        t_full = self.allocation.thrust_full
        if prm.hover_thrust_source == "trim":
            hover = -trim_force[2] / t_full
        else:
            hover = prm.MPC_THR_HOVER
        if not prm.MPC_THR_MIN < hover < prm.MPC_THR_MAX:
            raise CannotHoverError("px4.hover_thrust_source", prm.hover_thrust_source,
                                f"hover thrust {hover:.3f} is outside (MPC_THR_MIN, MPC_THR_MAX) = "
                                f"({prm.MPC_THR_MIN}, {prm.MPC_THR_MAX}): the vehicle cannot hover")
        self.hover_thrust = float(hover)  # T_h, normalised
        self.effective_mass = self.hover_thrust * t_full / G0  # m_hat [kg]
        self.trim_force = trim_force
        acc_trim = trim_force / self.effective_mass + np.array([0.0, 0.0, G0])  # a that gives u_bar
        self._int_init = acc_trim if prm.velocity_integrator_init == "trim" else np.zeros(3)
        self._int_init[2] = float(np.clip(self._int_init[2], -G0, G0))

        # gains, limits, rates
        self._kp_pos = np.array([prm.MPC_XY_P, prm.MPC_XY_P, prm.MPC_Z_P])
        self._kp_vel = np.array([prm.MPC_XY_VEL_P_ACC, prm.MPC_XY_VEL_P_ACC, prm.MPC_Z_VEL_P_ACC])
        self._ki_vel = np.array([prm.MPC_XY_VEL_I_ACC, prm.MPC_XY_VEL_I_ACC, prm.MPC_Z_VEL_I_ACC])
        self._kd_vel = np.array([prm.MPC_XY_VEL_D_ACC, prm.MPC_XY_VEL_D_ACC, prm.MPC_Z_VEL_D_ACC])
        self._tilt_max = math.radians(prm.MPC_TILTMAX_AIR)
        w = prm.MC_YAW_WEIGHT
        self._k_att = np.array([prm.MC_ROLL_P, prm.MC_PITCH_P, prm.MC_YAW_P / w if w > 1e-4 else prm.MC_YAW_P])
        self._rate_lim = np.radians([prm.MC_ROLLRATE_MAX, prm.MC_PITCHRATE_MAX, prm.MC_YAWRATE_MAX])
        self._kp_rate = np.array([prm.MC_ROLLRATE_P, prm.MC_PITCHRATE_P, prm.MC_YAWRATE_P])
        self._ki_rate = np.array([prm.MC_ROLLRATE_I, prm.MC_PITCHRATE_I, prm.MC_YAWRATE_I])
        self._kd_rate = np.array([prm.MC_ROLLRATE_D, prm.MC_PITCHRATE_D, prm.MC_YAWRATE_D])
        self._kff_rate = np.array([prm.MC_ROLLRATE_FF, prm.MC_PITCHRATE_FF, prm.MC_YAWRATE_FF])
        self._int_lim = np.array([prm.MC_RR_INT_LIM, prm.MC_PR_INT_LIM, prm.MC_YR_INT_LIM])
        self.dt_outer = float(scenario.sim.controller_dt)
        self.dt_inner = 1.0 / prm.rate_loop_hz
        self._att_every = int(round(prm.rate_loop_hz / prm.attitude_rate_hz))
        self._gyro_coef = px4.biquad_lowpass_coefficients(prm.rate_loop_hz, prm.IMU_GYRO_CUTOFF)
        self._dgyro_coef = px4.biquad_lowpass_coefficients(prm.rate_loop_hz, prm.IMU_DGYRO_CUTOFF)
        self._alpha_acc = px4.lowpass_alpha(self.dt_outer, prm.MPC_VELD_LP)
        self._alpha_yaw = px4.lowpass_alpha(self.dt_inner, prm.MC_YAW_TQ_CUTOFF)
        self.motor_tau = float(scenario.motor.tau)
        self.inertia = np.array(scenario.vehicle.J)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to the initial hover: trim set-point, trim integrators, filters re-seeded."""
        self._vel_int = self._int_init.copy()
        self._acc_f = None
        self._t_outer = None
        self.thrust_setpoint = self.trim_force / self.allocation.thrust_full  # normalised, NED
        self.acceleration_setpoint = self._int_init.copy()
        self.velocity_setpoint = np.zeros(3)
        self.attitude_setpoint, self.collective_thrust = px4.thrust_to_attitude(self.thrust_setpoint, 0.0)
        self._t_inner = None
        self._gyro_state = np.zeros((2, 3))
        self._dgyro_state = np.zeros((2, 3))
        self._omega_prev = np.zeros(3)
        self._rate_int = np.zeros(3)
        self._sat_pos = np.zeros(3, dtype=np.bool_)
        self._sat_neg = np.zeros(3, dtype=np.bool_)
        self._yaw_torque = 0.0
        self._n_inner = 0
        self.rate_setpoint = np.zeros(3)
        self.torque_setpoint = np.zeros(3)  # normalised, after the yaw low-pass
        self.outputs = np.full(self.allocation.mix.shape[0], self.collective_thrust)
        self.allocated = np.zeros(4)
        self.thrust_trim = 0.0  # "stand_rpm" collective trim [normalised thrust]
        self._thr_ref = math.nan  # thrust asked for, through the motor lag (NaN: no telemetry yet)
        self._thr_asked = math.nan  # allocated collective minus the trim, last call
        self._thr_cut = False  # the allocator cut the collective at the last call
        self.delivered_thrust = math.nan  # stand curve at the reported rotor speeds [normalised]

    @property
    def thrust_force_setpoint(self) -> np.ndarray:
        """Thrust-force vector the outer loop asks for [N], NED (normalised thrust x T_full)."""
        return self.thrust_setpoint * self.allocation.thrust_full

    # ------------------------------------------------------------------ outer loop
    def update_outer(self, t: float, meas: VehicleMeasurement, setpoint) -> None:
        """Position/velocity or acceleration path -> attitude set-point and collective thrust."""
        prm = self.params
        dt = self._step(t, self._t_outer, self.dt_outer)
        decouple = prm.MPC_ACC_DECOUPLE > 0.5
        if isinstance(setpoint, ThrustSetpoint):
            force = np.asarray(setpoint.force, dtype=float)
            if force.shape != (3,) or not np.all(np.isfinite(force)):
                raise ValueError(f"ThrustSetpoint.force = {force!r}: expected 3 finite numbers [N]")
            v_sp = np.full(3, np.nan)  # no position or velocity: PX4's acceleration-only path
            a_ff = force / self.effective_mass + np.array([0.0, 0.0, G0])  # specific thrust -> kinematic
            decouple = False  # the force fixes the direction (module docstring)
        elif isinstance(setpoint, PositionSetpoint):
            p_sp = np.asarray(setpoint.p, dtype=float)
            v_ff = np.asarray(setpoint.v_ff, dtype=float)
            a_ff = np.asarray(setpoint.a_ff, dtype=float)
            ok = np.isfinite(p_sp) | np.isfinite(v_ff) | np.isfinite(a_ff)
            if not np.all(ok):
                raise ValueError(f"PositionSetpoint leaves axis {int(np.argmin(ok))} with no position, "
                                 f"velocity or acceleration set (p={p_sp}, v_ff={v_ff}, a_ff={a_ff})")
            v_sp = px4.position_control(p_sp, np.asarray(meas.p, dtype=float), v_ff, self._kp_pos,
                                        prm.MPC_XY_VEL_MAX, prm.MPC_Z_VEL_MAX_UP, prm.MPC_Z_VEL_MAX_DN)
        else:
            raise TypeError(f"setpoint must be a ThrustSetpoint or a PositionSetpoint, got {type(setpoint).__name__}")
        self._t_outer = t
        a_meas = np.asarray(meas.a, dtype=float)
        if self._acc_f is None:
            self._acc_f = a_meas.copy()
        else:
            self._acc_f = self._acc_f + self._alpha_acc * (a_meas - self._acc_f)  # D-term input
        thr, acc_sp, self._vel_int = px4.velocity_control(
            v_sp, np.asarray(meas.v, dtype=float), self._acc_f, a_ff, self._vel_int, self._kp_vel,
            self._ki_vel, self._kd_vel, self.hover_thrust, self._tilt_max, prm.MPC_THR_MIN, prm.MPC_THR_MAX,
            prm.MPC_THR_XY_MARG, decouple, dt)
        self.velocity_setpoint = v_sp
        self.acceleration_setpoint = acc_sp
        self.thrust_setpoint = thr
        self.attitude_setpoint, self.collective_thrust = px4.thrust_to_attitude(thr, float(setpoint.yaw))

    def set_attitude_setpoint(self, q_d, collective_thrust: float) -> None:
        """Bypass the outer loop (PX4 attitude mode): attitude set-point + normalised thrust."""
        q_d = np.asarray(q_d, dtype=float)
        self.attitude_setpoint = q_d / np.linalg.norm(q_d)
        self.collective_thrust = float(collective_thrust)

    # ------------------------------------------------------------------ inner loop
    def update_inner(self, t: float, meas: VehicleMeasurement, rotor_speed=None) -> RotorCommand:
        """Attitude + rate control + allocation at ``rate_loop_hz`` -> rotor-speed commands.

        rotor_speed : ndarray, shape (n_rotors,), optional  [rad/s]  the shaft speeds the ESCs
            report now (telemetry), used by ``thrust_map = "stand_rpm"``; None: the trim holds.
        """
        prm = self.params
        dt = self._step(t, self._t_inner, self.dt_inner)
        omega = np.asarray(meas.omega_b, dtype=float)
        if self._t_inner is None:  # seed the filters with the first sample, as PX4 does
            px4.biquad_reset(self._gyro_coef, self._gyro_state, omega)
            px4.biquad_reset(self._dgyro_coef, self._dgyro_state, np.zeros(3))
            self._omega_prev = omega.copy()
        self._t_inner = t
        omega_f = px4.biquad_step(self._gyro_coef, self._gyro_state, omega)
        ang_acc = px4.biquad_step(self._dgyro_coef, self._dgyro_state, (omega - self._omega_prev) / dt)
        self._omega_prev = omega
        if self._n_inner % self._att_every == 0:
            self.rate_setpoint = px4.attitude_control(np.asarray(meas.q, dtype=float), self.attitude_setpoint,
                                                      self._k_att, prm.MC_YAW_WEIGHT, self._rate_lim, math.nan)
        self._n_inner += 1
        torque, self._rate_int = px4.rate_control(omega_f, self.rate_setpoint, ang_acc, self._rate_int,
                                                  self._kp_rate, self._ki_rate, self._kd_rate, self._kff_rate,
                                                  self._int_lim, self._sat_pos, self._sat_neg, dt)
        self._yaw_torque += self._alpha_yaw * (torque[2] - self._yaw_torque)
        torque[2] = self._yaw_torque
        inflow = self.thrust_map == "stand_inflow"
        if inflow:  # the discs' air speeds from the navigation solution (still air)
            v_ax, v_ed = self._inflow_fns[0](np.asarray(meas.q, dtype=float), np.asarray(meas.v, dtype=float))
        if (inflow or self.thrust_map == "stand_rpm") and rotor_speed is not None:
            self._update_thrust_trim(np.asarray(rotor_speed, dtype=float), v_ax if inflow else 0.0,
                                     v_ed if inflow else 0.0)
        control = np.array([torque[0], torque[1], torque[2], self.collective_thrust + self.thrust_trim])
        u, achieved = self.allocation.allocate(control)
        unallocated = control[:3] - achieved[:3]
        self._sat_pos = unallocated > _SAT_EPS  # the allocator's saturation flags, used next step
        self._sat_neg = unallocated < -_SAT_EPS
        self.torque_setpoint = torque
        self.outputs = u
        self.allocated = achieved
        self._thr_asked = achieved[3] - self.thrust_trim
        self._thr_cut = achieved[3] < control[3] - _SAT_EPS
        if self.thrust_map == "kt":
            return RotorCommand(omega=self.allocation.omega(u))
        if inflow:
            om_max, inflow_omega = self.allocation.omega_max, self._inflow_fns[2]
            return RotorCommand(omega=np.array([inflow_omega(self._inflow, self.kappa, om_max, float(uj), v_ax, v_ed)
                                                for uj in u]))
        return RotorCommand(omega=self.thrust_curve.omega_of_output(u))

    def _update_thrust_trim(self, rotor_speed: np.ndarray, v_axial: float = 0.0, v_edge: float = 0.0) -> None:
        """"stand_rpm", "stand_inflow": integrate (thrust asked for one motor lag ago - thrust
        delivered) into the trim; "stand_inflow" rates the reported speeds with the inflow factor
        at the discs' air speeds (v_axial climb positive, v_edge [m/s])."""
        om_max, w = self.allocation.omega_max, self.allocation.B_n[3]
        delivered = 0.0  # stand curve at the reported speeds, normalised collective (summed as the twin sums)
        for j in range(w.size):
            r = rotor_speed[j] / om_max
            if self.thrust_map == "stand_inflow":
                delivered += w[j] * self._inflow_fns[1](self._inflow, v_axial, v_edge, float(rotor_speed[j])) * (r * r)
            else:
                delivered += w[j] * (r * r)
        delivered *= self.kappa
        self.delivered_thrust = delivered
        if math.isnan(self._thr_ref):  # first telemetry: nothing asked yet that it should match
            self._thr_ref = delivered
            return
        self._thr_ref += self._alpha_motor * (self._thr_asked - self._thr_ref)  # the motor's lag
        if not self._thr_cut:  # anti-windup: no growth while the allocator cuts the collective
            self.thrust_trim = min(max(self.thrust_trim + self._alpha_trim * (self._thr_ref - delivered),
                                       -THRUST_TRIM_LIMIT), THRUST_TRIM_LIMIT)

    @staticmethod
    def _step(t, t_prev, nominal):
        if t_prev is None:
            return nominal
        dt = t - t_prev
        if not dt > 0.0:
            raise ValueError(f"t = {t!r} does not advance past the previous update at {t_prev!r}")
        return dt


# --------------------------------------------------------------------------- linear analysis
def attitude_axis_model(stack: PX4FlightStack, axis: int, open_loop: bool = False):
    """Discrete linear model of one attitude axis closed by the stack's attitude + rate loops.

    Small angles about hover, one body axis (0 roll, 1 pitch, 2 yaw), principal inertia
    J[axis, axis], no saturation. Plant: normalised torque -> (allocation scale) -> first-order
    motor lag tau (the linearised thrust of a rotor lags its speed command with the same tau)
    -> J omega_dot = torque, zero-order hold over one rate-loop period. Controller exactly as
    :meth:`PX4FlightStack.update_inner`: gyro biquad, D on the biquad-filtered gyro difference,
    attitude P (small-angle error = angle error; for yaw MC_YAW_P, the weight cancels),
    rate PID + feed-forward, yaw-torque low-pass. Integrator clamps inactive.

    ``open_loop``: the loop broken at the plant input (the torque command), for margins: the
    input is then the torque fed to the plant and ``C[2]`` the controller's torque command, so
    the loop gain is ``L = -C[2] (zI - A)^-1 B`` (angle set-point zero).

    Returns
    -------
    A : ndarray, shape (n, n); B : ndarray, shape (n, 1)  input: angle set-point [rad]
    C : ndarray, shape (3, n); D : ndarray, shape (3, 1)  outputs at sample k (before the step):
        angle [rad], rate [rad/s], torque command (normalised; it feeds the set-point through)
    dt : float  [s]
    """
    prm = stack.params
    T = stack.dt_inner
    if stack._att_every != 1:
        raise NotImplementedError("the linear model assumes attitude_rate_hz == rate_loop_hz")
    tau = stack.motor_tau
    S = float(stack.allocation.scale[axis])
    J = float(stack.inertia[axis, axis])
    ka = [prm.MC_ROLL_P, prm.MC_PITCH_P, prm.MC_YAW_P][axis]
    kp, ki, kd, kff = (stack._kp_rate[axis], stack._ki_rate[axis], stack._kd_rate[axis], stack._kff_rate[axis])
    # plant x = [torque_actual, omega, angle], ZOH
    Ac = np.array([[-1.0 / tau, 0.0, 0.0], [1.0 / J, 0.0, 0.0], [0.0, 1.0, 0.0]])
    Bc = np.array([[S / tau], [0.0], [0.0]])
    M = expm(np.block([[Ac, Bc], [np.zeros((1, 4))]]) * T)
    Ad, Bd = M[:3, :3], M[:3, 3]
    cg, cd = stack._gyro_coef, stack._dgyro_coef
    al = stack._alpha_yaw if axis == YAW else 1.0
    # controller states: gyro biquad (2), previous omega, dgyro biquad (2), rate integral, yaw lpf
    iw, ith, g0, g1, wp, d0, d1, ii, ty = 1, 2, 3, 4, 5, 6, 7, 8, 9
    n = 10
    # each signal: row over the state (sig) and coefficient on the input r (sig_r)
    wn_g = np.zeros(n); wn_g[iw] = 1.0; wn_g[g0] -= cg[3]; wn_g[g1] -= cg[4]
    w_f = cg[0] * wn_g; w_f[g0] += cg[1]; w_f[g1] += cg[2]
    wn_d = np.zeros(n); wn_d[iw] = 1.0 / T; wn_d[wp] = -1.0 / T; wn_d[d0] -= cd[3]; wn_d[d1] -= cd[4]
    a_f = cd[0] * wn_d; a_f[d0] += cd[1]; a_f[d1] += cd[2]
    w_sp = np.zeros(n); w_sp[ith] = -ka; w_sp_r = ka
    err = w_sp - w_f; err_r = w_sp_r
    tq = kp * err - kd * a_f + kff * w_sp; tq[ii] += 1.0; tq_r = kp * err_r + kff * w_sp_r
    # yaw low-pass y_k = y_{k-1} + al (x_k - y_{k-1}); the output used at step k is y_k
    out = al * tq; out[ty] += 1.0 - al; out_r = al * tq_r
    if open_loop:  # the set-point is zero, the plant is driven from outside
        err_r = out_r = 0.0
    A = np.zeros((n, n)); B = np.zeros((n, 1))
    A[0:3, 0:3] = Ad
    if open_loop:
        B[0:3, 0] = Bd
    else:
        A[0:3, :] += np.outer(Bd, out); B[0:3, 0] = Bd * out_r
    A[g0] = wn_g; A[g1, g0] = 1.0
    A[wp, iw] = 1.0
    A[d0] = wn_d; A[d1, d0] = 1.0
    A[ii, ii] = 1.0; A[ii] += ki * T * err; B[ii, 0] = ki * T * err_r
    A[ty] = out; B[ty, 0] = out_r
    C = np.zeros((3, n)); C[0, ith] = 1.0; C[1, iw] = 1.0
    C[2] = out
    D = np.zeros((3, 1)); D[2, 0] = out_r
    return A, B, C, D, T


def frequency_response(A, B, C, D, dt, freqs_hz) -> np.ndarray:
    """H(e^{j 2 pi f dt}) = C (zI - A)^-1 B + D of a discrete model, shape (len(freqs), n_outputs)."""
    n = A.shape[0]
    I = np.eye(n)
    out = [C @ np.linalg.solve(np.exp(2j * np.pi * f * dt) * I - A, B[:, 0]) + D[:, 0]
           for f in np.atleast_1d(freqs_hz)]
    return np.array(out)


def attitude_bandwidth(stack: PX4FlightStack, axis: int) -> float:
    """-3 dB frequency of angle / angle set-point on :func:`attitude_axis_model` [Hz]."""
    A, B, C, D, dt = attitude_axis_model(stack, axis)
    f = np.logspace(-2, math.log10(0.499 / dt), 4000)
    mag = np.abs(frequency_response(A, B, C[:1], D[:1], dt, f)[:, 0])
    below = np.nonzero(mag < 1.0 / math.sqrt(2.0))[0]
    if below.size == 0:
        return math.inf
    k = below[0]
    if k == 0:
        return float(f[0])
    # interpolate in log f between the bracketing samples
    m0, m1 = 20 * np.log10(mag[k - 1]), 20 * np.log10(mag[k])
    x = (-3.0103 - m0) / (m1 - m0)
    return float(10 ** (np.log10(f[k - 1]) + x * (np.log10(f[k]) - np.log10(f[k - 1]))))


def stability_margins(stack: PX4FlightStack, axis: int) -> dict:
    """Loop at the plant input of :func:`attitude_axis_model`: peak sensitivity and phase margin.

    Returns ``{"Ms": max |1 / (1 + L)|, "phase_margin_deg": at the last unit-gain crossing,
    "crossover_hz": that crossing}``.
    """
    A, B, C, D, dt = attitude_axis_model(stack, axis, open_loop=True)
    f = np.logspace(-2, math.log10(0.499 / dt), 6000)
    L = -frequency_response(A, B, C[2:3], D[2:3], dt, f)[:, 0]
    ms = float(np.max(1.0 / np.abs(1.0 + L)))
    cross = np.nonzero(np.diff(np.sign(np.abs(L) - 1.0)))[0]
    if cross.size == 0:
        return {"Ms": ms, "phase_margin_deg": math.nan, "crossover_hz": math.nan}
    k = cross[-1]
    pm = (180.0 + math.degrees(np.angle(L[k])) + 180.0) % 360.0 - 180.0
    return {"Ms": ms, "phase_margin_deg": pm, "crossover_hz": float(f[k])}
