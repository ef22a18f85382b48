"""Scenario specification: frozen, validated, typed parameter dataclasses.

Every field carries its SI unit in the comment beside it and, where it comes from the paper
(Costantini, de Angelis, Giulietti, Drones 2025, 9(8), 559), the table or section it comes
from. Frames: Earth NED, body FRD. The structural frame (STA aft, BL starboard, WL up) is used
only for the layout data of Table 1 and Section 3.1 and converted once, here, to body axes
relative to the centre of gravity.

A bad value raises :class:`ScenarioError` naming the field, the value and the reason.
Derived quantities (M, Sigma, inertia inverse, body-frame positions) are computed once in
``__post_init__`` and stored on the frozen instance.
"""
from __future__ import annotations

import cmath
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slungload.scenario.gains import CTCGains, ImprovedGains, ObserverGains  # noqa: F401  ([gains], [sdc], [dob])
from slungload.scenario.validate import CannotHoverError, ScenarioError, _choice, _given, _num, _set, _vec  # noqa: F401

G0 = 9.80665  # standard gravity [m/s^2]
SEED_MAX = 2**53  # sim.seed: the largest whole number float holds exactly
MAX_STEPS = 1e9  # plant steps of one run (t_final / dt)
MAX_RECORDED_SAMPLES = 5e6  # recorded samples of one run (~0.8 kB each in the hi-fi log: ~4 GB)
STEP_STIFFNESS_MAX = 100.0  # |lambda| dt of the stiffest cable mode: beyond, RK4 overflows within steps
CABLE_LENGTH_MAX = 1000.0  # [m]: beyond this the massless cable (Table 1's model) is not a cable
N_VEHICLES_MIN, N_VEHICLES_MAX = 2, 8  # vehicles in a formation


# --------------------------------------------------------------------------- helpers
def structural_to_body(sta_bl_wl, cg_sta_bl_wl) -> np.ndarray:
    """Structural (STA aft, BL starboard, WL up) -> body FRD relative to the CG [m]."""
    p = np.asarray(sta_bl_wl, dtype=float)
    cg = np.asarray(cg_sta_bl_wl, dtype=float)
    d = p - cg
    return np.stack([-d[..., 0], d[..., 1], -d[..., 2]], axis=-1)


# --------------------------------------------------------------------------- physical parts
@dataclass(frozen=True)
class VehicleParams:
    """One multirotor (Table 1). Structural-frame positions [STA, BL, WL] in metres."""

    mass: float  # m [kg], Table 1
    inertia_diag: Any  # [J11, J22, J33] [kg m^2], Table 1
    inertia_products: Any  # [J12, J13, J23] = integral xy dm etc. [kg m^2], Table 1
    cg: Any  # [STA, BL, WL] of the CG [m], Table 1
    cp: Any  # [STA, BL, WL] of the centre of pressure [m], Table 1
    drag_area: Any  # flat-plate areas [A1, A2, A3] facing body x, y, z [m^2], Table 1
    hook: Any  # [STA, BL, WL] of the cable hook point H [m], Table 1
    sensor: Any = (0.0, 0.0, 0.15)  # [STA, BL, WL] of the on-board computer [m], Sec. 3.1

    def __post_init__(self):
        _num(self, "mass", positive=True)
        jd = _vec(self, "inertia_diag", 3)
        jp = _vec(self, "inertia_products", 3)
        for nm in ("cg", "cp", "drag_area", "hook", "sensor"):
            _vec(self, nm, 3)
        if np.any(self.drag_area < 0):
            raise ScenarioError("drag_area", self.drag_area.tolist(), "areas must be non-negative")
        # Products of inertia enter the tensor with a minus sign: J = [[J11,-J12,-J13],...].
        J = np.array([[jd[0], -jp[0], -jp[1]], [-jp[0], jd[1], -jp[2]], [-jp[1], -jp[2], jd[2]]])
        # judged on J scaled to order one: a huge but finite inertia must not overflow before it is
        eig = np.linalg.eigvalsh(J / (float(np.max(np.abs(J))) or 1.0))
        if np.any(eig <= 0):
            raise ScenarioError("inertia_diag", jd.tolist(), "inertia tensor is not positive definite")
        if not (eig[0] + eig[1] >= eig[2] - 1e-9):
            raise ScenarioError("inertia_diag", jd.tolist(), "principal moments violate the triangle inequality")
        J.setflags(write=False)
        Jinv = np.linalg.inv(J)
        Jinv.setflags(write=False)
        _set(self, "J", J)  # full inertia tensor, body axes [kg m^2]
        _set(self, "J_inv", Jinv)
        for nm in ("cp", "hook", "sensor"):
            b = structural_to_body(getattr(self, nm), self.cg)
            b.setflags(write=False)
            _set(self, f"{nm}_b", b)  # position relative to CG in body FRD [m]


@dataclass(frozen=True)
class RotorParams:
    """Propeller blade and the quadratic control model (Table 1, Section 3.1)."""

    n_blades: int  # n_b, Table 1
    radius: float  # R [m], Table 1
    chord_mean: float  # mean aerodynamic chord [m], Table 1
    chord_75: float  # chord at 75 % R [m], Table 1
    lift_slope: float  # a [1/rad], Table 1
    precone: float  # a_0 [rad], Table 1
    theta_root: float  # theta_0 root pitch [rad], Table 1
    theta_twist: float  # theta_t total (linear) twist, tip minus root [rad], Table 1
    kT_up: float  # quadratic thrust coefficient, upper rotors [N/(rad/s)^2], Sec. 3.1
    kT_down: float  # quadratic thrust coefficient, lower rotors [N/(rad/s)^2], Sec. 3.1
    kQ: float  # quadratic torque coefficient [N m/(rad/s)^2], Sec. 3.1
    rho_ref: float  # reference density of kT, kQ [kg/m^3], Sec. 3.1
    cd0: float = 0.010  # profile drag coefficient (not in the paper) [-]
    induced_power_factor: float = 1.15  # kappa (not in the paper) [-]
    tip_loss: bool = True  # Prandtl-style B = 1 - sqrt(2 CT)/N_b
    coax_lower_from_upper: float = 1.0  # fraction of upper inflow seen by the lower rotor
    coax_upper_from_lower: float = 0.6  # fraction of lower inflow seen by the upper rotor
    omega_min: float = 10.0  # below this shaft speed T = Q = 0 [rad/s]; > 0 keeps Q = P/Omega finite

    def __post_init__(self):
        _num(self, "n_blades", positive=True, integer=True)
        for nm in ("radius", "chord_mean", "chord_75", "lift_slope", "kT_up", "kT_down", "kQ", "rho_ref"):
            _num(self, nm, positive=True)
        for nm in ("precone", "theta_root", "theta_twist"):
            _num(self, nm, lo=-math.pi / 2, hi=math.pi / 2)
        _num(self, "cd0", nonneg=True)
        _num(self, "induced_power_factor", lo=1.0)
        _num(self, "coax_lower_from_upper", nonneg=True, hi=2.0)
        _num(self, "coax_upper_from_lower", nonneg=True, hi=2.0)
        _num(self, "omega_min", positive=True)
        if self.chord_mean >= self.radius:
            raise ScenarioError("chord_mean", self.chord_mean, "chord must be smaller than the radius")
        _set(self, "disc_area", math.pi * self.radius**2)  # A [m^2]
        _set(self, "solidity", self.n_blades * self.chord_mean / (math.pi * self.radius))  # sigma


@dataclass(frozen=True)
class RotorLayout:
    """Positions and spin of the 8 rotors (Section 3.1). Rotors 1-4 upper, 5-8 lower; j+4 under j."""

    sta: Any  # [m], 8 values
    bl: Any  # [m], 8 values
    wl: Any  # [m], 8 values
    spin: Any  # +1 counter-clockwise seen from above, -1 clockwise; 8 values
    upper: Any  # 1 for an upper rotor, 0 for a lower one; 8 values

    def __post_init__(self):
        for nm in ("sta", "bl", "wl", "spin", "upper"):
            _vec(self, nm, 8)
        if not np.all(np.isin(self.spin, (-1.0, 1.0))):
            raise ScenarioError("spin", self.spin.tolist(), "each spin must be +1 (CCW) or -1 (CW)")
        if not np.all(np.isin(self.upper, (0.0, 1.0))):
            raise ScenarioError("upper", self.upper.tolist(), "each entry must be 0 or 1")
        if abs(float(np.sum(self.spin))) > 0:
            raise ScenarioError("spin", self.spin.tolist(), "spins must balance (as many CW as CCW)")

    def positions_b(self, cg) -> np.ndarray:
        """Rotor hub positions relative to the CG, body FRD [m], shape (8, 3)."""
        return structural_to_body(np.stack([self.sta, self.bl, self.wl], axis=-1), cg)


@dataclass(frozen=True)
class MotorParams:
    """ESC + brushless motor and the SBUS command window (Section 3.1)."""

    tau: float  # tau_em, first-order lag [s], Sec. 3.1
    sbus_min: int = 202  # zero throttle [counts], Sec. 3.1
    sbus_max: int = 1802  # full throttle [counts], Sec. 3.1
    omega_max: float = 400.0  # shaft speed at full throttle (not in the paper) [rad/s]

    def __post_init__(self):
        _num(self, "tau", positive=True)
        _num(self, "sbus_min", integer=True, nonneg=True)
        _num(self, "sbus_max", integer=True, positive=True)
        _num(self, "omega_max", positive=True)
        if self.sbus_max <= self.sbus_min:
            raise ScenarioError("sbus_max", self.sbus_max, f"must exceed sbus_min = {self.sbus_min}")


@dataclass(frozen=True)
class PayloadParams:
    """Point-mass load with sphere drag (Table 1)."""

    mass: float  # m_l [kg]
    drag_area: float  # A_l [m^2]
    drag_coefficient: float  # C_dl [-]

    def __post_init__(self):
        _num(self, "mass", positive=True)
        _num(self, "drag_area", nonneg=True)
        _num(self, "drag_coefficient", nonneg=True)


@dataclass(frozen=True)
class CableParams:
    """Massless visco-elastic cable (Table 1): f = K dL + C dL/dt along the cable, never pushing."""

    length: float  # L [m]
    stiffness: float  # K [N/m]
    damping: float  # C [N s/m]

    def __post_init__(self):
        _num(self, "length", positive=True)
        _num(self, "stiffness", positive=True)
        _num(self, "damping", nonneg=True)


@dataclass(frozen=True)
class FormationParams:
    """Where the vehicles fly relative to the load: one horizontal slot offset per vehicle.

    Give exactly one of
      a       : [a_x, a_y, 0] [m] Lemma 1's mutual distance (two vehicles): slots ∓a/2 (23);
      offsets : [[s_north, s_east], ...] [m], one slot per vehicle (any layout that hangs);
      radius  : [m] a regular polygon about the load (Section 3.3's line for two vehicles),
                vehicle 1 at ``phase_deg`` from north (towards east; -90: due west, TC1's
                vehicle 1), the others every 360/N degrees.
    The number of vehicles is the number of ``initial.r_vehicles``; a fifth vehicle is one
    more initial position (and one more offset, with ``offsets``).
    """

    a: Any = ()  # [a_x, a_y, 0] [m], two vehicles
    offsets: Any = ()  # [[s_north, s_east], ...] [m]
    radius: float = 0.0  # [m], regular polygon (0: not used)
    phase_deg: float = -90.0  # [deg] bearing of vehicle 1's slot (with radius)

    def __post_init__(self):
        given = [k for k in ("a", "offsets") if _given(getattr(self, k))]
        _num(self, "radius", nonneg=True)
        _num(self, "phase_deg")
        if self.radius > 0:
            given.append("radius")
        if len(given) != 1:
            raise ScenarioError("formation", {k: getattr(self, k) for k in ("a", "offsets", "radius")},
                                "give exactly one of a (two vehicles, Lemma 1), offsets (one [north, east] "
                                f"per vehicle) or radius (a regular polygon); got {given or 'none'}")
        if given == ["a"]:
            a = _vec(self, "a", 3)
            if a[2] != 0.0:
                raise ScenarioError("formation.a", a.tolist(), "a_z must be 0 (Lemma 1)")
            if np.hypot(a[0], a[1]) == 0.0:
                raise ScenarioError("formation.a", a.tolist(), "|a| must be positive")
        elif given == ["offsets"]:
            from slungload.model.formation import as_offsets

            s = as_offsets(self.offsets, "formation.offsets")
            s.setflags(write=False)
            _set(self, "offsets", s)

    @property
    def source(self) -> str:
        """The dotted field the slots come from (named in errors)."""
        return "formation.a" if np.size(self.a) > 0 else \
            "formation.offsets" if np.size(self.offsets) > 0 else "formation.radius"

    def slots(self, n_vehicles: int) -> np.ndarray:
        """Slot offsets s_i = [north, east] of the vehicles from the load [m], shape (N, 2)."""
        from slungload.model import formation as fm

        if np.size(self.a) > 0:
            if n_vehicles != 2:
                raise ScenarioError("formation.a", np.asarray(self.a).tolist(),
                                    f"a is Lemma 1's distance between two vehicles; this scenario has {n_vehicles} "
                                    "(give formation.offsets or formation.radius)")
            return fm.pair_offsets(self.a)
        if np.size(self.offsets) > 0:
            if self.offsets.shape[0] != n_vehicles:
                raise ScenarioError("formation.offsets", self.offsets.tolist(),
                                    f"needs one slot per vehicle ({n_vehicles} in initial.r_vehicles), "
                                    f"got {self.offsets.shape[0]}")
            return np.array(self.offsets)
        return fm.regular_polygon_offsets(n_vehicles, self.radius, math.radians(self.phase_deg))


# --------------------------------------------------------------------------- flight stack
@dataclass(frozen=True)
class PX4Params:
    """PX4 multicopter position/attitude/rate parameters (PX4 names, SI units).

    Position/velocity values are PX4's defaults. Attitude and rate values are PX4-normalised
    (torque 1 = PX4's normalised mix, see ``control/allocation.py``) and tuned for the 70 kg X8
    of Table 1 (attitude bandwidth ~4 Hz, docs/flight-stack.md); PX4's default is in the comment.
    """

    MPC_XY_P: float = 0.95  # [1/s]
    MPC_Z_P: float = 1.0  # [1/s]
    MPC_XY_VEL_P_ACC: float = 1.8  # [1/s]
    MPC_XY_VEL_I_ACC: float = 0.4  # [1/s^2]
    MPC_XY_VEL_D_ACC: float = 0.2  # [-]
    MPC_Z_VEL_P_ACC: float = 4.0  # [1/s]
    MPC_Z_VEL_I_ACC: float = 2.0  # [1/s^2]
    MPC_Z_VEL_D_ACC: float = 0.0  # [-]
    MPC_XY_VEL_MAX: float = 12.0  # [m/s]
    MPC_Z_VEL_MAX_UP: float = 3.0  # [m/s]
    MPC_Z_VEL_MAX_DN: float = 1.5  # [m/s]
    MPC_XY_CRUISE: float = 5.0  # [m/s]
    MPC_ACC_HOR: float = 3.0  # [m/s^2]
    MPC_ACC_UP_MAX: float = 4.0  # [m/s^2]
    MPC_ACC_DOWN_MAX: float = 3.0  # [m/s^2]
    MPC_JERK_AUTO: float = 4.0  # [m/s^3]
    MPC_TILTMAX_AIR: float = 45.0  # [deg]
    MPC_THR_HOVER: float = 0.5  # [-], used only when hover_thrust_source = "param"
    MPC_THR_MIN: float = 0.12  # [-]
    MPC_THR_MAX: float = 1.0  # [-]
    MPC_THR_XY_MARG: float = 0.3  # [-]
    MPC_ACC_DECOUPLE: float = 1.0  # 1: tilt from horizontal acceleration only (PX4 default), 0: full
    MPC_VELD_LP: float = 5.0  # low-pass of the acceleration used by the velocity D term [Hz]
    MC_ROLL_P: float = 11.0  # [1/s] (PX4 4.0)
    MC_PITCH_P: float = 11.0  # [1/s] (PX4 4.0)
    MC_YAW_P: float = 2.8  # [1/s]
    MC_YAW_WEIGHT: float = 0.4  # [-]
    MC_ROLLRATE_MAX: float = 220.0  # [deg/s]
    MC_PITCHRATE_MAX: float = 220.0  # [deg/s]
    MC_YAWRATE_MAX: float = 200.0  # [deg/s]
    MC_ROLLRATE_P: float = 0.35  # [1/(rad/s)] normalised torque (PX4 0.15)
    MC_ROLLRATE_I: float = 0.3  # [1/rad] (PX4 0.2)
    MC_ROLLRATE_D: float = 0.008  # [1/(rad/s^2)] (PX4 0.003)
    MC_ROLLRATE_FF: float = 0.0  # [1/(rad/s)]
    MC_PITCHRATE_P: float = 0.35  # (PX4 0.15)
    MC_PITCHRATE_I: float = 0.3  # (PX4 0.2)
    MC_PITCHRATE_D: float = 0.008  # (PX4 0.003)
    MC_PITCHRATE_FF: float = 0.0
    MC_YAWRATE_P: float = 1.0  # (PX4 0.2)
    MC_YAWRATE_I: float = 0.3  # (PX4 0.1)
    MC_YAWRATE_D: float = 0.05  # (PX4 0.0)
    MC_YAWRATE_FF: float = 0.0
    MC_RR_INT_LIM: float = 0.3  # rate integrator limits, normalised torque [-]
    MC_PR_INT_LIM: float = 0.3
    MC_YR_INT_LIM: float = 0.3
    MC_YAW_TQ_CUTOFF: float = 5.0  # first-order low-pass on the yaw torque [Hz] (PX4 2.0); 0 = off
    IMU_GYRO_CUTOFF: float = 30.0  # 2nd-order low-pass on the gyro [Hz]; 0 = off
    IMU_DGYRO_CUTOFF: float = 30.0  # 2nd-order low-pass on the gyro derivative (D term) [Hz]; 0 = off
    attitude_rate_hz: float = 200.0  # attitude loop rate [Hz]
    rate_loop_hz: float = 200.0  # body-rate loop rate [Hz]
    # Hover thrust (PX4 estimates it online, mc_hover_thrust_estimator). "trim": the vertical trim
    # thrust of Lemma 1 (vehicle + its share of the load) over the full thrust at the initial
    # altitude, i.e. what a converged estimator holds; "param": MPC_THR_HOVER as given.
    hover_thrust_source: str = "trim"
    # Initial velocity integrator. "trim": the horizontal trim thrust (the cable's pull), as after
    # a converged hover; "zero": PX4's value after a reset.
    velocity_integrator_init: str = "trim"
    # How the inner loop turns each rotor's commanded thrust into a speed (Assumption 1: the
    # inner loop delivers the commanded force; docs/flight-stack.md, "Thrust map"):
    # "stand_inflow" (default): "stand_rpm" with the curve scaled by the thrust-per-Omega^2 factor a
    #   wind-tunnel stand gives at the discs' air speeds (navigation velocity in body axes, still
    #   air), so the force is delivered in maneuvering flight too;
    # "stand_rpm": the thrust-stand curve of the plant's own rotors (control/thrust_curve.py)
    #   plus a slow collective trim closed on the rotor speeds the ESCs report, which removes the
    #   bias that noisy commands through the motor lag leave (a hover stand); "stand": the curve alone;
    # "kt": the paper's control model T = gamma kT Omega^2 inverted (Section 3.1), uncalibrated.
    thrust_map: str = "stand_inflow"
    thrust_trim_tau: float = 0.5  # [s] time constant of the "stand_rpm" / "stand_inflow" trim (motor lag: 0.05 s)

    def __post_init__(self):
        for f in dataclasses.fields(self):
            if f.type in ("str", str):
                continue
            _num(self, f.name, nonneg=True)
        _choice(self, "hover_thrust_source", {"trim", "param"})
        _choice(self, "velocity_integrator_init", {"trim", "zero"})
        _choice(self, "thrust_map", {"stand_inflow", "stand_rpm", "stand", "kt"})
        _num(self, "thrust_trim_tau", positive=True)
        for nm in ("MPC_TILTMAX_AIR",):
            _num(self, nm, positive=True, hi=89.0)
        if self.MPC_ACC_DECOUPLE not in (0.0, 1.0):
            raise ScenarioError("px4.MPC_ACC_DECOUPLE", self.MPC_ACC_DECOUPLE, "must be 0 or 1")
        if not self.MC_YAW_WEIGHT <= 1.0:
            raise ScenarioError("px4.MC_YAW_WEIGHT", self.MC_YAW_WEIGHT, "must lie in [0, 1]")
        if not 0 < self.MPC_THR_HOVER < 1:
            raise ScenarioError("px4.MPC_THR_HOVER", self.MPC_THR_HOVER, "must lie in (0, 1)")
        if self.MPC_THR_MIN >= self.MPC_THR_MAX:
            raise ScenarioError("px4.MPC_THR_MIN", self.MPC_THR_MIN, "must be below MPC_THR_MAX")
        if self.MPC_THR_MAX > 1.0:
            raise ScenarioError("px4.MPC_THR_MAX", self.MPC_THR_MAX, "normalised thrust cannot exceed 1")
        for nm in ("MPC_XY_VEL_P_ACC", "attitude_rate_hz", "rate_loop_hz"):
            _num(self, nm, positive=True)
        ratio = self.rate_loop_hz / self.attitude_rate_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ScenarioError("px4.attitude_rate_hz", self.attitude_rate_hz,
                                f"rate_loop_hz = {self.rate_loop_hz} must be a whole multiple of it")


# --------------------------------------------------------------------------- environment
@dataclass(frozen=True)
class AtmosphereParams:
    """ISA troposphere. Altitude h = field_elevation - z_NED."""

    field_elevation: float = 0.0  # [m] above mean sea level
    use_isa: bool = True  # False: constant density rho_const
    rho_const: float = 1.225  # [kg/m^3], used when use_isa is False

    def __post_init__(self):
        _num(self, "field_elevation", lo=-500.0, hi=10000.0)
        _num(self, "rho_const", positive=True)


@dataclass(frozen=True)
class WindParams:
    """Disturbances beyond the paper; 'none' in tc1/tc2."""

    kind: str = "none"  # none | constant | dryden | gust | dryden+constant
    mean_ned: Any = (0.0, 0.0, 0.0)  # constant wind velocity, NED [m/s]
    turbulence: str = "moderate"  # light | moderate | severe (W20 = 15/30/45 kt)
    airspeed_floor: float = 5.0  # V used in the frozen-turbulence filters near hover [m/s]
    gust_amplitude_ned: Any = (0.0, 0.0, 0.0)  # V_m of the 1-cosine gust, NED [m/s]
    gust_length: float = 20.0  # d_m, half-wavelength distance [m]
    gust_start: float = 10.0  # time the gust begins [s]
    gust_shape: str = "bump"  # "bump": full 1-cosine over 2 d_m; "ramp": MIL-F-8785C rise over d_m, then hold

    def __post_init__(self):
        _choice(self, "kind", {"none", "constant", "dryden", "gust", "dryden+constant"})
        _choice(self, "turbulence", {"light", "moderate", "severe"})
        _choice(self, "gust_shape", {"bump", "ramp"})
        _vec(self, "mean_ned", 3)
        _vec(self, "gust_amplitude_ned", 3)
        _num(self, "airspeed_floor", positive=True)
        _num(self, "gust_length", positive=True)
        _num(self, "gust_start", nonneg=True)


PAYLOAD_SOURCES = ("onboard", "link", "estimator")  # sensors.payload_source ("estimator": issue 16, EstimatorParams)
LINK_MODES = ("peers", "uniform", "exchange")  # link.mode; "exchange" is the old name of "peers"


@dataclass(frozen=True)
class SensorParams:
    """Measurement noise (Section 3.1) and where the load's state comes from.

    ``payload_source`` says how each vehicle's cooperative layer learns the load's position and
    velocity (Assumption 1: "each vehicle has knowledge of both position and velocity of other
    objects in the formation, including the payload"; the paper does not say through what):

    - ``"onboard"`` (default, the paper's reading): each vehicle senses the load itself, fresh
      (no link delay) at the controller rate. Remark 1: the swing state is estimated "relying
      only on the onboard IMU, without any extra sensors" of each vehicle. Optional white
      Gaussian noise ``payload_pos_noise_m`` / ``payload_vel_noise_m_s`` (zero: Assumption 1
      read literally), drawn per vehicle from its own stream (``model.sensors.PayloadSensor``);
    - ``"link"``: the load's true state reaches each vehicle as a message, through its own
      delayed, lossy channel (the behaviour before issue 12);
    - ``"estimator"``: each vehicle estimates it from its own IMU, attitude, rotor speeds and
      model (control/estimation.py, :class:`EstimatorParams`; hi-fi plant only, issue 16).
    """

    euler_noise_deg: float = 0.5  # sigma_alpha [deg]
    rate_noise_deg_s: float = 0.1  # sigma_omega [deg/s]
    position_noise: float = 0.0  # [m] (not in the paper)
    velocity_noise: float = 0.0  # [m/s] (not in the paper)
    enabled: bool = True  # False: no noise (the sensor is still at its mounting point)
    # False (paper, "sensor positioning errors"): the flight stack takes the position and
    # velocity of the on-board computer (VehicleParams.sensor) for those of the CG.
    # True: the lever arm is compensated and the stack gets the CG's.
    lever_arm_correction: bool = False
    payload_source: str = "onboard"  # "onboard" | "link" | "estimator" (see the class docstring)
    payload_pos_noise_m: float = 0.0  # sigma of the on-board load position, each axis [m] (not in the paper)
    payload_vel_noise_m_s: float = 0.0  # sigma of the on-board load velocity, each axis [m/s] (not in the paper)

    def __post_init__(self):
        for nm in ("euler_noise_deg", "rate_noise_deg_s", "position_noise", "velocity_noise",
                   "payload_pos_noise_m", "payload_vel_noise_m_s"):
            _num(self, nm, nonneg=True)
        if self.payload_source not in PAYLOAD_SOURCES:
            raise ScenarioError("sensors.payload_source", self.payload_source,
                                f"must be one of {', '.join(repr(v) for v in PAYLOAD_SOURCES)}")
        for nm in ("enabled", "lever_arm_correction"):
            if not isinstance(getattr(self, nm), (bool, np.bool_)):
                raise ScenarioError(f"sensors.{nm}", getattr(self, nm), "expected true or false")


ESTIMATOR_NAV = ("stack", "gnss")  # estimator.vehicle_nav
GNSS_GRADE_NAMES = ("m9n", "rtk")  # estimator.gnss_grade (model.imu.GNSS_GRADES)


@dataclass(frozen=True)
class EstimatorParams:
    """The on-board load estimator and the sensors it reads (``sensors.payload_source =
    "estimator"``, issue 16; none of it is in the paper). Sensor figures and their sources:
    model/imu.py; the filter and its tuning: control/estimation.py, docs/estimator.md."""

    imu_accel_noise_density: float = 6.865e-4  # N_a [m/s^2/sqrt(Hz)]: ICM-42688-P, 70 ug/sqrt(Hz)
    imu_gyro_noise_density: float = 4.887e-5  # N_g [rad/s/sqrt(Hz)]: ICM-42688-P, 2.8 mdps/sqrt(Hz)
    imu_accel_bias0: float = 0.01  # sigma of the residual accelerometer bias, each axis [m/s^2] (~1 mg)
    imu_gyro_bias0: float = 1e-3  # sigma of the residual gyroscope bias, each axis [rad/s]
    imu_accel_bias_walk: float = 2e-4  # accelerometer bias random walk [m/s^2/sqrt(s)]
    imu_gyro_bias_walk: float = 1e-5  # gyroscope bias random walk [rad/s/sqrt(s)]
    imu_noise: bool = True  # False: ideal IMU and GNSS (no noise, no bias)
    gnss_grade: str = "m9n"  # "m9n" (u-blox NEO-M9N standalone) | "rtk" (ZED-F9P RTK fixed)
    vehicle_nav: str = "stack"  # the hook's own position/velocity: "stack" (the flight stack's navigation solution) | "gnss"
    accel_psd: float = 2e-4  # q: white-noise density of the load-acceleration model error [(m/s^2)^2/Hz]
    meas_sigma: float = 0.09  # sigma of the load position the cable's pull gives, each axis [m]
    thrust_error_psd: float = 100.0  # random-walk density of the thrust map's error beta [N^2/s]
    thrust_error_sigma0: float = 20.0  # initial sigma of beta [N]
    omega_dot: bool = True  # remove omega_dot x r_s (differenced gyro) from the accelerometer's lever arm
    payload_mass_scale: float = 1.0  # the payload mass the estimator's model assumes, over the true one (mismatch studies)

    def __post_init__(self):
        for nm in ("imu_accel_noise_density", "imu_gyro_noise_density", "imu_accel_bias0", "imu_gyro_bias0",
                   "imu_accel_bias_walk", "imu_gyro_bias_walk"):
            _num(self, nm, nonneg=True)
        _num(self, "accel_psd", positive=True)
        _num(self, "meas_sigma", positive=True)
        _num(self, "thrust_error_psd", positive=True)
        _num(self, "thrust_error_sigma0", positive=True)
        _num(self, "payload_mass_scale", positive=True)
        _choice(self, "gnss_grade", set(GNSS_GRADE_NAMES))
        _choice(self, "vehicle_nav", set(ESTIMATOR_NAV))
        for nm in ("imu_noise", "omega_dot"):
            if not isinstance(getattr(self, nm), (bool, np.bool_)):
                raise ScenarioError(f"estimator.{nm}", getattr(self, nm), "expected true or false")


@dataclass(frozen=True)
class LinkParams:
    """Inter-agent link (Section 3.1 and the introduction): where the delay t_d acts.

    ``mode``:

    - ``"peers"`` (default, the paper's reading: t_d accounts for "communication issues between
      the agents of the formation", Section 3.1): each vehicle's own state is fresh, every other
      vehicle's reaches it through its own delayed, lossy channel; the load's state as
      ``sensors.payload_source`` says (``"link"``: one more delayed channel per receiver;
      ``"onboard"``: fresh);
    - ``"uniform"``: the whole view (own state and load included) arrives ``delay`` late through
      one lossy channel per vehicle (t_d read as "local processing" as well as communication);
    - ``"exchange"``: the old name, kept so old scenario files load. It means exactly
      ``"peers"``; with ``sensors.payload_source = "link"`` it is the default behaviour before
      issue 12, bit for bit.
    """

    delay: float = 0.04  # t_d [s]
    loss_probability: float = 0.0  # per packet [-]
    mode: str = "peers"  # "peers" | "uniform" | "exchange" (= "peers")

    def __post_init__(self):
        if self.mode not in LINK_MODES:
            raise ScenarioError("link.mode", self.mode, f"must be one of {', '.join(repr(v) for v in LINK_MODES)}")
        _num(self, "delay", nonneg=True, hi=10.0)
        _num(self, "loss_probability", nonneg=True, hi=1.0)
        if self.loss_probability >= 1.0:
            raise ScenarioError("link.loss_probability", self.loss_probability, "must be below 1")


# --------------------------------------------------------------------------- mission
# reference.kind and reference.base (the one list: the CLI's --reference choices are these)
REFERENCE_KINDS = ("step", "quintic", "px4", "sdc-governor", "swing-limited", "swing-optimal", "closed-loop-optimal")
CLOSED_LOOPS = ("ctc", "ctc-lag", "ctc-stack", "sdc", "sdc-stack")  # reference.closed_loop: whose linearised closed loop 'closed-loop-optimal' plans for
REFERENCE_BASES = ("step", "quintic", "px4")
LEAD_ACC_MAX_WORDS = ("MPC_ACC_HOR", "authority")  # reference.lead_acc_max's named bounds


@dataclass(frozen=True)
class ReferenceSpec:
    """Reference point P_r trajectory.

    kind: 'step' (r_r jumps to the target at t_start), 'quintic' (minimum-jerk point-to-point
    of fixed duration), 'px4' (PX4 jerk-limited auto-mode profile: MPC_XY_CRUISE,
    MPC_ACC_HOR, MPC_JERK_AUTO); two shaped kinds, tabulated once per segment before the
    flight (slungload.control.shaping): 'sdc-governor' (the ``base`` profile passed through
    the SDC's reference governor, budgets ``sdc.acc_max``, ``vel_max``, ``jerk_max``,
    ``gov_k_p``, ``gov_k_v``: what ``controller = "sdc"`` flew before the reference layer
    was separated), 'swing-limited' (the load's own motion planned with its swing within
    ``zeta_max_deg``, the reference point leading it by the pendulum's (h/g) a) and
    'swing-optimal' (the same bounds, the time-optimal plan found by a linear programme, with
    the reference point's jerk across the plane bounded by ``jerk_max`` when it is > 0) and
    'closed-loop-optimal' (the time-optimal reference point for the ``closed_loop`` controller's
    linearised closed loop: its predicted swing within ``zeta_max_deg - zeta_margin_deg``, its
    predicted state at rest when the reference arrives; slungload.control.clplan).
    ``preview`` (both swing planners): the tabulated acceleration (the feed-forward) is read
    that many seconds ahead of r and v, for the flight stack's lag.
    ``waypoints`` empty: single move by ``offset`` from the
    initial CoG at ``t_start``. Non-empty: sequence of waypoints (for Agent 1's slot rule):
    the reference starts on waypoint 0, the hold on it may begin at ``t_start``, and each
    segment flies the ``kind`` profile from rest to rest (slungload.control.reference).
    """

    kind: str = "step"
    base: str = "step"  # the profile the 'sdc-governor' kind shapes: step | quintic | px4
    zeta_max_deg: float = 2.0  # 'swing-limited': bound on the load's swing across the cable plane [deg]
    pendulum_lead: bool = True  # 'swing-limited': the reference point leads the load by (h/g) a (False: the load's path)
    lead_acc_ratio: float = 1.0  # 'swing-limited': q, the lead may add q g tan(zeta_max) to the suspension points' acceleration [-]
    jerk_max: float = 0.0  # 'swing-optimal': bound on the reference point's jerk across the plane; 'closed-loop-optimal': on the vehicles' predicted jerk and, in loops with a flight stack, the command's rate [m/s^3] (0: none)
    preview: float = 0.0  # swing planners: the feed-forward a read this far ahead of r, v [s] (0: none)
    # swing planners: bound on the suspension points' acceleration across the cable plane: a number
    # [m/s^2], "MPC_ACC_HOR" (PX4's trajectory-generator limit, the default) or "authority" (the
    # vehicles' own tilt/thrust authority with their load share, halved: control/shaping.py)
    lead_acc_max: Any = "MPC_ACC_HOR"
    closed_loop: str = "ctc"  # 'closed-loop-optimal': whose linearised closed loop the plan is made for
    zeta_margin_deg: float = 0.0  # 'closed-loop-optimal': the predicted swing is held below zeta_max_deg minus this [deg]
    rest_share: float = 0.8  # 'closed-loop-optimal': share of the t_m threshold the predicted |[x; z]| may use from arrival on
    plan_drag: bool = False  # 'closed-loop-optimal': the plant's drag on the predicted flight planned for (a fixed point)
    rest_swing_deg: float = 0.0  # 'closed-loop-optimal': the predicted |ζ| from the arrival on, at most this [deg] (0: no bound)
    t_start: float = 5.0  # [s]
    offset: Any = (15.0, 0.0, 0.0)  # single move, NED [m]
    duration: float = 10.0  # quintic duration per segment [s]
    waypoints: Any = ()  # list of [x, y, z] NED [m] (Table 4)
    waypoint_radius: float = 0.5  # Agent 1 within this distance ... [m], Sec. 3.3.2
    waypoint_hold: float = 5.0  # ... for this long to switch [s], Sec. 3.3.2
    waypoint_target: str = "agent1"  # which point must reach WP: 'agent1' (paper) or 'cog'

    def __post_init__(self):
        _choice(self, "kind", set(REFERENCE_KINDS))
        _choice(self, "base", set(REFERENCE_BASES))
        _num(self, "zeta_max_deg", positive=True, hi=30.0)
        _num(self, "lead_acc_ratio", positive=True, hi=100.0)
        _num(self, "jerk_max", nonneg=True, hi=1000.0)
        _num(self, "preview", nonneg=True, hi=2.0)
        _choice(self, "closed_loop", set(CLOSED_LOOPS))
        _num(self, "zeta_margin_deg", nonneg=True, hi=30.0)
        _num(self, "rest_share", positive=True, hi=1.0)
        _num(self, "rest_swing_deg", nonneg=True, hi=30.0)
        if not self.zeta_margin_deg < self.zeta_max_deg:
            raise ScenarioError("reference.zeta_margin_deg", self.zeta_margin_deg,
                                f"must be below reference.zeta_max_deg = {self.zeta_max_deg:g} (it leaves no swing to plan with)")
        if isinstance(self.lead_acc_max, str):
            if self.lead_acc_max not in LEAD_ACC_MAX_WORDS:
                raise ScenarioError("lead_acc_max", self.lead_acc_max,
                                    f"expected a number [m/s^2] or one of {', '.join(LEAD_ACC_MAX_WORDS)}")
        else:
            _num(self, "lead_acc_max", positive=True, hi=100.0)
        if not isinstance(self.pendulum_lead, (bool, np.bool_)):
            raise ScenarioError("reference.pendulum_lead", self.pendulum_lead, "expected true or false")
        if not isinstance(self.plan_drag, (bool, np.bool_)):
            raise ScenarioError("reference.plan_drag", self.plan_drag, "expected true or false")
        _num(self, "t_start", nonneg=True)
        _vec(self, "offset", 3)
        _num(self, "duration", positive=True)
        _num(self, "waypoint_radius", positive=True)
        _num(self, "waypoint_hold", nonneg=True)
        _choice(self, "waypoint_target", {"agent1", "cog"})
        wp = self.waypoints
        try:
            arr = np.array(wp, dtype=float).reshape(-1, 3) if len(wp) else np.zeros((0, 3))
        except (TypeError, ValueError, OverflowError):
            raise ScenarioError("reference.waypoints", wp, "expected a list of [x, y, z]") from None
        if not np.all(np.isfinite(arr)):
            raise ScenarioError("reference.waypoints", wp, "must be finite")
        arr.setflags(write=False)
        _set(self, "waypoints", arr)


@dataclass(frozen=True)
class InitialState:
    """Initial vehicle positions (NED, m); the load starts at rest at its static equilibrium."""

    r_vehicles: Any  # [[x, y, z], ...] [m], one per vehicle (their number is the formation's)
    v_vehicles: Any = ()  # [[vx, vy, vz], ...] [m/s], default all at rest
    load_offset: Any = (0.0, 0.0, 0.0)  # added to the equilibrium load position [m]

    def __post_init__(self):
        if not _given(self.v_vehicles):
            try:
                _set(self, "v_vehicles", np.zeros(np.shape(self.r_vehicles)))
            except (TypeError, ValueError):
                pass  # a ragged r_vehicles: refused by name below
        for nm in ("r_vehicles", "v_vehicles"):
            raw = getattr(self, nm)
            try:
                arr = np.array(raw, dtype=float)
            except (TypeError, ValueError, OverflowError):
                raise ScenarioError(f"initial.{nm}", raw, "expected a list of [x, y, z]") from None
            if arr.ndim != 2 or arr.shape[1] != 3:
                raise ScenarioError(f"initial.{nm}", raw, "expected a list of [x, y, z]")
            if not np.all(np.isfinite(arr)):
                raise ScenarioError(f"initial.{nm}", raw, "must be finite")
            arr.setflags(write=False)
            _set(self, nm, arr)
        _vec(self, "load_offset", 3)
        if self.v_vehicles.shape != self.r_vehicles.shape:
            raise ScenarioError("initial.v_vehicles", self.v_vehicles.tolist(),
                                f"needs one velocity per vehicle ({self.r_vehicles.shape[0]})")


@dataclass(frozen=True)
class SimSettings:
    """Integration and rates (Section 3.1)."""

    dt: float = 0.005  # plant RK4 step [s] (200 Hz)
    controller_dt: float = 0.01  # cooperative / position controller period [s] (100 Hz)
    t_final: float = 60.0  # [s]
    seed: int = 0  # root of every random stream
    record_every: int = 1  # keep every n-th plant step
    alpha_solver: str = "newton"  # 'lm' (paper: Levenberg-Marquardt from zero) or 'newton'
    pointmass_link: bool = False  # point-mass loop: route the controller through the delayed, lossy link
    rotor_model: str = "bemt"  # hi-fi rotors: 'bemt' (the paper's plant) or 'quadratic' (its kT/kQ control model)
    engine: str = "auto"  # loop: 'fast' (compiled, sim/fast.py), 'reference' (Python), 'auto' (fast where supported)
    stop_at_maneuver_end: bool = False  # end the run once t_m is reached (plus stop_margin)
    stop_margin: float = 5.0  # [s]

    def __post_init__(self):
        _num(self, "dt", positive=True, hi=0.1)
        _num(self, "controller_dt", positive=True, hi=1.0)
        _num(self, "t_final", positive=True)
        if isinstance(self.seed, (int, float, np.integer, np.floating)) and not isinstance(self.seed, bool) \
                and abs(self.seed) > SEED_MAX:  # refused, not rounded: float holds whole numbers exactly only to 2**53
            raise ScenarioError("sim.seed", self.seed, f"must be at most 2**53 = {SEED_MAX}")
        _num(self, "seed", integer=True, nonneg=True)
        _num(self, "record_every", integer=True, positive=True)
        _choice(self, "alpha_solver", {"lm", "newton"})
        _choice(self, "rotor_model", {"bemt", "quadratic"})
        _choice(self, "engine", {"auto", "reference", "fast"})
        _num(self, "stop_margin", nonneg=True)
        ratio = self.controller_dt / self.dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ScenarioError("sim.controller_dt", self.controller_dt,
                                f"must be a whole multiple of sim.dt = {self.dt}")
        steps = self.t_final / self.dt  # bounds before any allocation: the log is preallocated
        if steps > MAX_STEPS:
            raise ScenarioError("sim.t_final", self.t_final, f"t_final / dt = {steps:.3g} plant steps exceeds the "
                                f"limit {MAX_STEPS:.0e}; shorten t_final")
        if steps / self.record_every > MAX_RECORDED_SAMPLES:
            raise ScenarioError("sim.t_final", self.t_final,
                                f"t_final / (dt record_every) = {steps / self.record_every:.3g} recorded samples "
                                f"exceeds the memory limit {MAX_RECORDED_SAMPLES:.0e} (a hi-fi sample is ~0.8 kB); "
                                "raise sim.record_every or shorten t_final")


# --------------------------------------------------------------------------- scenario
@dataclass(frozen=True)
class Scenario:
    """A complete, validated description of one flight."""

    name: str
    description: str
    model: str  # 'pointmass' | 'hifi'
    controller: str  # 'ctc' | 'vc' | 'sdc' | 'sdc-dob' (control/registry.py)
    vehicle: VehicleParams
    rotor: RotorParams
    rotor_layout: RotorLayout
    motor: MotorParams
    payload: PayloadParams
    cable: CableParams
    formation: FormationParams
    gains: CTCGains
    initial: InitialState
    reference: ReferenceSpec
    sim: SimSettings = field(default_factory=SimSettings)
    px4: PX4Params = field(default_factory=PX4Params)
    atmosphere: AtmosphereParams = field(default_factory=AtmosphereParams)
    wind: WindParams = field(default_factory=WindParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    link: LinkParams = field(default_factory=LinkParams)
    sdc: ImprovedGains = field(default_factory=ImprovedGains)  # swing-damping controller (not in the paper)
    dob: ObserverGains = field(default_factory=ObserverGains)  # sdc-dob's disturbance observer (not in the paper)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)  # on-board load estimator (issue 16)
    drag: bool = True  # aerodynamic drag on vehicles and load in the plant

    def __post_init__(self):
        _choice(self, "model", {"pointmass", "hifi"})
        _controllers().entry(self.controller)  # a registered name (control/registry.py)
        _check_name(self.name)
        if self.sensors.payload_source == "estimator" and self.initial.r_vehicles.shape[0] != 2:
            raise ScenarioError("sensors.payload_source", "estimator",
                                f"the load estimator's cable model (the other cable's pull as this one's mirror "
                                f"image) is for 2 vehicles, not {self.initial.r_vehicles.shape[0]}")
        if self.sensors.payload_source == "estimator" and self.model != "hifi":
            raise ScenarioError("sensors.payload_source", "estimator",
                                f"model = {self.model!r} has no accelerometer (nor attitude or rotor speeds) for the "
                                "load estimator to read; use model = 'hifi', or payload_source 'onboard' or 'link'")
        nv = self.initial.r_vehicles.shape[0]
        if not N_VEHICLES_MIN <= nv <= N_VEHICLES_MAX:
            raise ScenarioError("initial.r_vehicles", self.initial.r_vehicles.tolist(),
                                f"one [x, y, z] per vehicle: the number of vehicles must lie in "
                                f"[{N_VEHICLES_MIN}, {N_VEHICLES_MAX}], got {nv}")
        check_plausible(self)
        if self.controller == "sdc-dob" and self.dob.command_lag < self.sim.controller_dt:
            raise ScenarioError("dob.command_lag", self.dob.command_lag,
                                f"must be at least sim.controller_dt = {self.sim.controller_dt:g} s (the observer's lag "
                                "model advances by forward Euler at the controller's period)")
        for nm, lam in (("bandwidth", float(np.max(self.dob.bandwidth))), ("load_bandwidth", self.dob.load_bandwidth)):
            lam_dt = lam * self.sim.controller_dt
            if self.controller == "sdc-dob" and not lam_dt < 1.0:
                raise ScenarioError(f"dob.{nm}", getattr(self.dob, nm).tolist() if nm == "bandwidth" else lam,
                                    f"λ sim.controller_dt = {lam_dt:g} must be below 1 (the sampled observer's "
                                    "estimate then converges without overshoot, error factor 1 - λ dt per update)")
        if np.size(self.formation.a) > 0:
            a = np.hypot(self.formation.a[0], self.formation.a[1])
            if a >= 2 * self.cable.length:
                raise ScenarioError("formation.a", self.formation.a.tolist(),
                                    f"|a| = {a:g} m must be below 2L = {2 * self.cable.length:g} m (Lemma 1)")
        from slungload.model.formation import check_slots

        slots = self.formation.slots(nv)
        check_slots(slots, self.cable.length, self.formation.source)
        slots.setflags(write=False)
        _set(self, "slots", slots)  # (nv, 2) [m], derived (not a field)
        if self.controller == "ctc" and nv != 2:
            raise ScenarioError("controller", "ctc", f"the CTC (31)-(38) is the paper's two-vehicle law and this "
                                                     f"scenario has {nv} vehicles: fly 'vc' or 'sdc'")

    # derived totals (computed on demand; cheap)
    @property
    def n_vehicles(self) -> int:
        return int(self.initial.r_vehicles.shape[0])

    @property
    def total_mass(self) -> float:
        """M = N m + m_l [kg]."""
        return self.n_vehicles * self.vehicle.mass + self.payload.mass

    @property
    def Sigma(self) -> np.ndarray:
        """Sigma = diag(m_l, m_l, M) (Section 2.4)."""
        return np.diag([self.payload.mass, self.payload.mass, self.total_mass])

    def to_dict(self) -> dict:
        """Plain nested dict (lists, numbers, strings) that :func:`from_dict` accepts."""
        from slungload.scenario.loader import scenario_to_dict

        return scenario_to_dict(self)

    def replace(self, **changes: Any) -> "Scenario":
        """New, re-validated scenario with dotted-path overrides: ``replace(**{"payload.mass": 120})``."""
        from slungload.scenario.loader import apply_overrides

        return apply_overrides(self, changes)


def _controllers():
    from slungload.control import registry  # imported here: the registry reads scenario/gains.py

    return registry


# --------------------------------------------------------------------------- plausibility
_NAME_BAD = set('/\\\0') | {chr(c) for c in range(32)}


def _check_name(name: str) -> None:
    """A scenario name becomes part of file names (``run --out``): one plain path component."""
    if not name or name.startswith(".") or any(ch in _NAME_BAD for ch in name) or len(name) > 128:
        raise ScenarioError("name", name, "expected a plain name (no '/', '\\', control characters or leading "
                                          "'.', at most 128 characters): it names output files")


def check_plausible(sc: "Scenario") -> None:
    """Physical plausibility of a whole scenario, with the limit named in the message.

    * the team can lift itself and the load (hi-fi plant, whose rotors saturate; the point-mass
      plant applies any force): (N m + m_l) g below the total full-throttle thrust of the
      quadratic control model, sum_j kT_j omega_max^2 per vehicle (Sec. 3.1);
    * the cable can hold the load: its static stretch m_l g / (N K) stays below its length;
    * the cable is a cable: L <= CABLE_LENGTH_MAX;
    * the plant's RK4 step can at least start on the stiffest cable mode (the load against the
      N vehicles, omega^2 = K (N/m_l + 1/m), damping C (N/m_l + 1/m)): |lambda| dt <= 100.
      RK4 is stable to |lambda| dt ~ 2.8; between the two a run is allowed and ends
      ``diverged`` (a typed end, its log kept), beyond it would overflow within a few steps,
      a refusal rather than a flight.
    """
    m, ml, nv = sc.vehicle.mass, sc.payload.mass, sc.initial.r_vehicles.shape[0]
    K, C, L = sc.cable.stiffness, sc.cable.damping, sc.cable.length
    if L > CABLE_LENGTH_MAX:
        raise ScenarioError("cable.length", L, f"must be at most {CABLE_LENGTH_MAX:g} m (a massless cable)")
    n_up = float(np.sum(sc.rotor_layout.upper))
    thrust_max = (n_up * sc.rotor.kT_up + (8 - n_up) * sc.rotor.kT_down) * sc.motor.omega_max ** 2  # per vehicle [N]
    weight = (nv * m + ml) * G0
    if sc.model == "hifi" and not weight < nv * thrust_max:  # the point-mass plant's thrust is unbounded
        if not nv * m * G0 < nv * thrust_max:
            raise ScenarioError("vehicle.mass", m, f"a vehicle cannot lift itself: m g = {m * G0:.4g} N exceeds its "
                                                   f"full-throttle thrust {thrust_max:.4g} N (kT omega_max^2 summed "
                                                   "over the rotors, Sec. 3.1)")
        raise ScenarioError("payload.mass", ml,
                            f"the team cannot lift it: weight (N m + m_l) g = {weight:.4g} N exceeds the full-throttle "
                            f"thrust {nv * thrust_max:.4g} N (kT omega_max^2 summed over the rotors, Sec. 3.1); the "
                            f"heaviest payload is {nv * thrust_max / G0 - nv * m:.4g} kg")
    stretch = ml * G0 / (nv * K)
    if not stretch < L:
        raise ScenarioError("cable.stiffness", K, f"the cable cannot hold the load: static stretch m_l g / (N K) = "
                                                  f"{stretch:.4g} m exceeds its length L = {L:g} m")
    inv_mu = nv / ml + 1.0 / m
    w2, c = K * inv_mu, C * inv_mu  # x'' + c x' + w2 x = 0: lambda = (-c +- sqrt(c^2 - 4 w2)) / 2
    dt = sc.sim.dt
    lam_dt = (abs(-c - cmath.sqrt(c * c - 4.0 * w2)) / 2.0 * dt) if math.isfinite(w2 + c) else math.inf
    if not lam_dt <= STEP_STIFFNESS_MAX:
        raise ScenarioError("cable.stiffness", K,
                            f"the cable's axial mode (omega = sqrt(K (N/m_l + 1/m)) = {math.sqrt(w2):.4g} rad/s, with "
                            f"payload.mass m_l = {ml:g} kg, vehicle.mass m = {m:g} kg, damping C = {C:g} N s/m) gives "
                            f"|lambda| sim.dt = {lam_dt:.3g}, beyond {STEP_STIFFNESS_MAX:g}: the plant's RK4 step "
                            "(stable to ~2.8) would overflow within a few steps; lower sim.dt or K, or raise the "
                            "masses")
