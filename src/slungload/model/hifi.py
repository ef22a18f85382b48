"""High-fidelity coupled plant: nv rigid-body multirotors, their rotors and motors, cables, load.

One right-hand side ``x_dot = rhs(t, x, u, params)`` (compiled), built from the per-body
pieces of :mod:`rigidbody`, :mod:`cable`, :mod:`rotor`, :mod:`propulsion`, :mod:`atmosphere`.
It is a pure function of its arguments except for the rotor inflow solver's warm start, kept
in ``params`` (see the notes above ``P_SEG``), which moves the result only within the solver
tolerance.

State layout (``x``, shape ``(nv * (13 + nr) + 6,)``, nr = 8 rotors per vehicle)
-------------------------------------------------------------------------------
vehicle i occupies ``x[i*NS : (i+1)*NS]`` with ``NS = 13 + nr``::

    [ p (3) NED CG position [m] | v (3) NED CG velocity [m/s] | q (4) body->NED (w,x,y,z)
      | omega_b (3) body rates [rad/s] | Omega (nr) rotor shaft speeds [rad/s] ]

then the load ``[p_l (3), v_l (3)]`` (NED). Offsets: :data:`IDX_P`, :data:`IDX_V`,
:data:`IDX_Q`, :data:`IDX_W`, :data:`IDX_ROTOR` within a vehicle block;
:func:`vehicle_offset`, :func:`load_offset`, :func:`state_size`; :func:`unpack` returns a
named view.

Parameters ``params``
---------------------
One flat float64 array (:func:`pack_hifi`; a flat array crosses into numba in ~0.2 us, a
namedtuple of the same data in ~3 us). Scalars sit at the ``P_*`` indices; per-rotor
segments and the rotor model's own pack follow at offsets stored in the header.
:func:`describe` turns it back into a readable dict.

Input ``u = (omega_cmd, wind_ned)``
-----------------------------------
omega_cmd : ndarray, shape (nv, nr)  [rad/s]  saturated rotor-speed commands (after SBUS)
wind_ned : ndarray, shape (nv + 1, 3)  [m/s]  wind velocity at each vehicle, then the load
Both held constant over a step (zero-order hold, the loop samples them at the plant rate).

Forces and moments on vehicle i
-------------------------------
gravity m g; rotor thrusts T_j along -z_b at the hub positions r_j (moment r_j x (-T_j z_b));
rotor reaction torque +spin_j Q_j about z_b (see below); frame drag (4) with the flat-plate
areas in body axes at the centre of pressure (moment r_cp x f_d about the CG); the cable at
the hook point (force T c, moment r_h x R^T T c). Air density from the ISA at each body's
altitude (or the scenario's constant). Rotor inflow sees the hub's air-relative velocity
``R^T (v - w_wind) + omega_b x r_j``. Motors: tau_em dOmega/dt = Omega_cmd - Omega.

Reaction-torque sign: spin +1 is counter-clockwise seen from above, i.e. the rotor turns about
-z_b (up). The air's drag torque on the rotor is along +z_b; the motor drives the rotor with
Q along -z_b, so the rotor drives the airframe with Q along +z_b (down). A CCW rotor therefore
yaws the body clockwise seen from above, which is positive yaw in NED: M_z += spin_j Q_j.
Rotor inertia (gyroscopic and spin-up torques) is not modelled: the paper gives no rotor
inertia.

Failure: ``rhs_flagged`` and :func:`step` also return the number of rotor inflow solves that
failed (``n_fail``, summed over the RK stages); the caller ends the run when it is > 0 or the
state is not finite.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from slungload.model.atmosphere import density_at
from slungload.model.cable import cable_loads_tuple, elastic_energy, hook_kinematics
from slungload.model.rigidbody import (
    euler_to_quat,
    frame_drag_tuple,
    normalize_quaternion_inplace,
    qdot_tuple,
    quat_derivative_reference,
    quat_to_rotmat,
    wdot_tuple,
)
from slungload.model.propulsion import motor_derivative, shaft_power
from slungload.model.rotor import NORMAL, pack_rotor, rotor_forces, rotor_forces_into
from slungload.scenario.spec import G0, CannotHoverError, Scenario, ScenarioError

# --------------------------------------------------------------------------- state layout
IDX_P, IDX_V, IDX_Q, IDX_W, IDX_ROTOR = 0, 3, 6, 10, 13  # offsets inside one vehicle block


def vehicle_offset(i: int, nr: int = 8) -> int:
    """Index of vehicle i's first state entry."""
    return i * (13 + nr)


def load_offset(nv: int, nr: int = 8) -> int:
    """Index of the load's first state entry."""
    return nv * (13 + nr)


def state_size(nv: int, nr: int = 8) -> int:
    """Length of the state vector."""
    return nv * (13 + nr) + 6


# --------------------------------------------------------------------------- parameter layout
ROTOR_QUADRATIC = 0  # T = gamma kT Omega^2, Q = gamma kQ Omega^2 (the paper's control model)
ROTOR_BEMT = 1  # blade element + momentum with coaxial interference (rotor.rotor_forces)
_ROTOR_MODELS = {"quadratic": ROTOR_QUADRATIC, "bemt": ROTOR_BEMT}

P_NV = 0  # number of vehicles
P_NR = 1  # rotors per vehicle
P_ROTOR_MODEL = 2  # ROTOR_QUADRATIC | ROTOR_BEMT
P_MASS = 3  # m [kg]
P_KQ = 4  # quadratic torque coefficient at rho_ref [N m/(rad/s)^2]
P_RHO_REF = 5  # [kg/m^3]
P_TAU = 6  # tau_em [s]
P_DRAG = 7  # 1: drag on vehicles and load, 0: off
P_ML = 8  # m_l [kg]
P_CDA_L = 9  # C_dl A_l [m^2]
P_L = 10  # cable length [m]
P_K = 11  # [N/m]
P_C = 12  # [N s/m]
P_G = 13  # [m/s^2]
P_USE_ISA = 14  # 1: ISA density at each body's altitude, 0: rho_const
P_RHO_CONST = 15  # [kg/m^3]
P_FIELD_ELEV = 16  # altitude of z_NED = 0 [m]
P_J = 17  # 9 entries, full inertia tensor row-major [kg m^2]
P_JINV = 26  # 9 entries
P_HOOK = 35  # 3 entries, hook point from the CG, body FRD [m]
P_CP = 38  # 3 entries, centre of pressure from the CG, body FRD [m]
P_AREA = 41  # 3 entries, flat-plate areas facing body x, y, z [m^2]
P_SEG = 44  # start of the per-rotor segments, in this order:
# r_rotor_b (3 nr, row-major (nr, 3)), spin (nr), upper (nr), kT at rho_ref (nr),
# partner (nr, coaxial partner index or -1, as float), vi memory (nv nr), then rotor.pack_rotor(...)
#
# The "vi memory" segment is the one mutable part: the inflow solver's warm start. Every BEMT
# evaluation starts from the induced velocities it holds and writes its solution back, so the
# next RK stage starts next to its root (at trim: 73 -> 6 us per evaluation). The
# result depends on the memory only through the solver tolerance (rotor.INFLOW_XTOL =
# 1e-11 m/s); bit-for-bit repeatability needs the same call sequence, so pack fresh params
# (or call reset_warm_start) at the start of every run.


@njit(cache=True)
def _segments(p):
    """Start indices (r_rotor, spin, upper, kT, partner, vi memory, rotor_pack) of the segments."""
    nr = int(p[P_NR])
    a = P_SEG
    return a, a + 3 * nr, a + 4 * nr, a + 5 * nr, a + 6 * nr, a + 7 * nr, a + 7 * nr + int(p[P_NV]) * nr


N_DIAG_EXTRA = 4  # diagnostics row per vehicle: T, Q, vi, regime (nr each), thrust_ned (3), tension (1)
N_DIAG_PER_ROTOR = 4


# --------------------------------------------------------------------------- kernels
@njit(cache=True)
def _core(t, x, u, p, diag):
    """x_dot of the coupled plant; writes per-vehicle diagnostics into diag (nv, 4 nr + 4).

    Returns (x_dot, n_fail).
    """
    omega_cmd, wind = u
    nv, nr = int(p[P_NV]), int(p[P_NR])
    s_r, s_spin, s_up, s_kT, s_par, s_vi, s_pack = _segments(p)
    r_rot = p[s_r:s_spin].reshape((nr, 3))
    spin = p[s_spin:s_up]
    kT = p[s_kT:s_par]
    J = p[P_J:P_J + 9].reshape((3, 3))
    J_inv = p[P_JINV:P_JINV + 9].reshape((3, 3))
    r_hook = p[P_HOOK:P_HOOK + 3]
    r_cp = p[P_CP:P_CP + 3]
    mass, g, tau = p[P_MASS], p[P_G], p[P_TAU]
    drag_on = p[P_DRAG] > 0.0
    use_isa = p[P_USE_ISA] > 0.0
    bemt = int(p[P_ROTOR_MODEL]) == ROTOR_BEMT
    upper = p[s_up:s_kT]
    partner = np.empty(nr, dtype=np.int64)
    for j in range(nr):
        partner[j] = int(p[s_par + j])
    rotor_pack = p[s_pack:]
    regime = np.empty(nr, dtype=np.int64)

    ns = 13 + nr
    lo = nv * ns
    xd = np.empty(x.shape[0])
    pl = x[lo:lo + 3]
    vl = x[lo + 3:lo + 6]
    fl0 = fl1 = fl2 = 0.0  # cable forces on the load
    n_fail = 0
    v_rel = np.empty((nr, 3))
    for i in range(nv):
        o = i * ns
        pos = x[o:o + 3]
        vel = x[o + 3:o + 6]
        q = x[o + 6:o + 10]
        w0, w1, w2 = x[o + 10], x[o + 11], x[o + 12]
        Om = x[o + 13:o + 13 + nr]
        R = quat_to_rotmat(q)
        rho = density_at(pos[2], p[P_FIELD_ELEV], use_isa, p[P_RHO_CONST])
        # CG air velocity in body axes, R^T (v - wind)
        a0, a1, a2 = vel[0] - wind[i, 0], vel[1] - wind[i, 1], vel[2] - wind[i, 2]
        vb0 = R[0, 0] * a0 + R[1, 0] * a1 + R[2, 0] * a2
        vb1 = R[0, 1] * a0 + R[1, 1] * a1 + R[2, 1] * a2
        vb2 = R[0, 2] * a0 + R[1, 2] * a1 + R[2, 2] * a2
        row = diag[i]
        if bemt:
            for j in range(nr):  # each hub sees v_air_b + omega x r_j
                v_rel[j, 0] = vb0 + w1 * r_rot[j, 2] - w2 * r_rot[j, 1]
                v_rel[j, 1] = vb1 + w2 * r_rot[j, 0] - w0 * r_rot[j, 2]
                v_rel[j, 2] = vb2 + w0 * r_rot[j, 1] - w1 * r_rot[j, 0]
            vi_mem = p[s_vi + i * nr:s_vi + (i + 1) * nr]  # warm start in, solution out
            n_fail += rotor_forces_into(Om, v_rel, rho, rotor_pack, upper, partner, vi_mem,
                                        row[0:nr], row[nr:2 * nr], vi_mem, regime)
            for j in range(nr):
                row[2 * nr + j] = vi_mem[j]
                row[3 * nr + j] = regime[j]
        else:
            gam = rho / p[P_RHO_REF]
            for j in range(nr):
                om2 = Om[j] * Om[j]
                row[j], row[nr + j] = gam * kT[j] * om2, gam * p[P_KQ] * om2
                row[2 * nr + j], row[3 * nr + j] = 0.0, NORMAL  # no inflow solved
        # rotor force along -z_b and moments about the CG, body axes
        F0 = F1 = F2 = 0.0
        M0 = M1 = M2 = 0.0
        for j in range(nr):
            Tj = row[j]
            F2 -= Tj
            M0 -= r_rot[j, 1] * Tj  # r_j x (0, 0, -T_j) = (-r_y T_j, r_x T_j, 0)
            M1 += r_rot[j, 0] * Tj
            M2 += spin[j] * row[nr + j]  # reaction torque: +spin Q about z_b (module docstring)
        row[4 * nr] = R[0, 2] * F2  # thrust vector, NED
        row[4 * nr + 1] = R[1, 2] * F2
        row[4 * nr + 2] = R[2, 2] * F2
        if drag_on:  # frame drag (4) applied at the centre of pressure
            d0, d1, d2 = frame_drag_tuple(vb0, vb1, vb2, rho, p[P_AREA], p[P_AREA + 1], p[P_AREA + 2])
            F0 += d0
            F1 += d1
            F2 += d2
            M0 += r_cp[1] * d2 - r_cp[2] * d1
            M1 += r_cp[2] * d0 - r_cp[0] * d2
            M2 += r_cp[0] * d1 - r_cp[1] * d0
        # visco-elastic cable at the hook point
        c0, c1, c2, m0, m1, m2, Tc = cable_loads_tuple(pos, vel, R, x[o + 10:o + 13], r_hook, pl, vl,
                                                       p[P_L], p[P_K], p[P_C])
        row[4 * nr + 3] = Tc
        M0 += m0
        M1 += m1
        M2 += m2
        fl0 -= c0
        fl1 -= c1
        fl2 -= c2
        # (2), (3) with the rigid-body attitude: m dv/dt = m g + R F_b + f_c
        xd[o], xd[o + 1], xd[o + 2] = vel[0], vel[1], vel[2]
        xd[o + 3] = (R[0, 0] * F0 + R[0, 1] * F1 + R[0, 2] * F2 + c0) / mass
        xd[o + 4] = (R[1, 0] * F0 + R[1, 1] * F1 + R[1, 2] * F2 + c1) / mass
        xd[o + 5] = (R[2, 0] * F0 + R[2, 1] * F1 + R[2, 2] * F2 + c2) / mass + g
        xd[o + 6], xd[o + 7], xd[o + 8], xd[o + 9] = qdot_tuple(q[0], q[1], q[2], q[3], w0, w1, w2)
        xd[o + 10], xd[o + 11], xd[o + 12] = wdot_tuple(w0, w1, w2, M0, M1, M2, J, J_inv)
        for j in range(nr):
            xd[o + 13 + j] = motor_derivative(Om[j], omega_cmd[i, j], tau)  # ESC + motor lag
    if drag_on:  # load sphere drag (6): the same law as (4) with C_dl A_l on every axis
        rho_l = density_at(pl[2], p[P_FIELD_ELEV], use_isa, p[P_RHO_CONST])
        e0, e1, e2 = frame_drag_tuple(vl[0] - wind[nv, 0], vl[1] - wind[nv, 1], vl[2] - wind[nv, 2], rho_l,
                                      p[P_CDA_L], p[P_CDA_L], p[P_CDA_L])
        fl0 += e0
        fl1 += e1
        fl2 += e2
    ml = p[P_ML]
    xd[lo], xd[lo + 1], xd[lo + 2] = vl[0], vl[1], vl[2]  # (7)
    xd[lo + 3], xd[lo + 4], xd[lo + 5] = fl0 / ml, fl1 / ml, fl2 / ml + g  # (5)
    return xd, n_fail


@njit(cache=True)
def rhs_flagged(t, x, u, p):
    """(x_dot, n_fail): the right-hand side and the number of failed rotor inflow solves."""
    nv, nr = int(p[P_NV]), int(p[P_NR])
    return _core(t, x, u, p, np.empty((nv, N_DIAG_PER_ROTOR * nr + N_DIAG_EXTRA)))


@njit(cache=True)
def rhs(t, x, u, p):
    """x_dot = f(t, x, u, params) of the coupled plant (layouts in the module docstring)."""
    return rhs_flagged(t, x, u, p)[0]


@njit(cache=True)
def step(t, x, u, p, dt):
    """One classical RK4 step (u held), quaternions renormalised; returns (x_new, n_fail).

    The four stages are written out (rather than calling sim.integrators.rk4_step_flagged with
    rhs_flagged as an argument) because numba cannot cache a function that references another
    dispatcher as a first-class value; tests hold the two equal.
    """
    k1, n1 = rhs_flagged(t, x, u, p)
    x_new, n_rest = step_from_k1(t, x, k1, u, p, dt)
    return x_new, n1 + n_rest


@njit(cache=True)
def step_from_k1(t, x, k1, u, p, dt):
    """Stages 2-4 and the update of :func:`step`, given its first stage k1 = rhs(t, x, u).

    For a caller that already evaluated the plant at (t, x) (the compiled loop's diagnostics),
    so the rotor inflow is not solved twice at the same point. Returns (x_new, n_fail of 2-4).
    """
    k2, n2 = rhs_flagged(t + 0.5 * dt, x + (0.5 * dt) * k1, u, p)
    k3, n3 = rhs_flagged(t + 0.5 * dt, x + (0.5 * dt) * k2, u, p)
    k4, n4 = rhs_flagged(t + dt, x + dt * k3, u, p)
    x_new = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    ns = 13 + int(p[P_NR])
    for i in range(int(p[P_NV])):
        normalize_quaternion_inplace(x_new, i * ns + IDX_Q)
    return x_new, n2 + n3 + n4


@njit(cache=True)
def _diagnostics_kernel(t, x, u, p):
    nv, nr = int(p[P_NV]), int(p[P_NR])
    diag = np.empty((nv, N_DIAG_PER_ROTOR * nr + N_DIAG_EXTRA))
    xd, n_fail = _core(t, x, u, p, diag)
    return xd, n_fail, diag


# --------------------------------------------------------------------------- Python-side helpers
@dataclass(frozen=True)
class HifiState:
    """Named view of a hi-fi state vector (copies)."""

    p: np.ndarray  # (nv, 3) CG positions [m]
    v: np.ndarray  # (nv, 3) [m/s]
    q: np.ndarray  # (nv, 4) body->NED (w, x, y, z)
    omega_b: np.ndarray  # (nv, 3) [rad/s]
    rotor_speed: np.ndarray  # (nv, nr) [rad/s]
    p_load: np.ndarray  # (3,) [m]
    v_load: np.ndarray  # (3,) [m/s]


def unpack(x, nv: int = 2, nr: int = 8) -> HifiState:
    """Named copies of the parts of a state vector."""
    x = np.asarray(x, dtype=float)
    blocks = x[:nv * (13 + nr)].reshape(nv, 13 + nr)
    lo = load_offset(nv, nr)
    return HifiState(p=blocks[:, 0:3].copy(), v=blocks[:, 3:6].copy(), q=blocks[:, 6:10].copy(),
                     omega_b=blocks[:, 10:13].copy(), rotor_speed=blocks[:, 13:].copy(),
                     p_load=x[lo:lo + 3].copy(), v_load=x[lo + 3:lo + 6].copy())


def pack(p, v, q, omega_b, rotor_speed, p_load, v_load) -> np.ndarray:
    """State vector from its parts (inverse of :func:`unpack`); per-vehicle arrays (nv, .)."""
    blocks = np.hstack([np.atleast_2d(np.asarray(a, float)) for a in (p, v, q, omega_b, rotor_speed)])
    return np.concatenate([blocks.reshape(-1), np.asarray(p_load, float), np.asarray(v_load, float)])


@dataclass(frozen=True)
class HifiDiagnostics:
    """Signals of one sample that are not states (for the Result).

    x_dot : ndarray, shape (n,)  state derivative (see :attr:`load_acceleration`)
    thrust_ned : ndarray, shape (nv, 3)  [N]  total rotor force of each vehicle, NED
    tension : ndarray, shape (nv,)  [N]
    rotor_thrust, rotor_torque : ndarray, shape (nv, nr)  [N], [N m]
    shaft_power : ndarray, shape (nv, nr)  [W]  Q_j Omega_j (null friction, Section 3.2)
    induced_velocity : ndarray, shape (nv, nr)  [m/s]  (zeros for the quadratic model)
    regime : ndarray, shape (nv, nr), int  rotor working state (rotor.regime_name; VRS is flagged)
    n_fail : int  failed rotor inflow solves at this sample
    """

    x_dot: np.ndarray
    thrust_ned: np.ndarray
    tension: np.ndarray
    rotor_thrust: np.ndarray
    rotor_torque: np.ndarray
    shaft_power: np.ndarray
    induced_velocity: np.ndarray
    regime: np.ndarray
    n_fail: int

    @property
    def load_acceleration(self) -> np.ndarray:
        """[m/s^2], shape (3,)."""
        return self.x_dot[-3:].copy()


def diagnostics(t: float, x, u, params: np.ndarray) -> HifiDiagnostics:
    """Thrust vectors, tensions, rotor T, Q, shaft power, induced velocities at (t, x, u)."""
    x = np.asarray(x, dtype=float)
    xd, n_fail, d = _diagnostics_kernel(float(t), x, u, params)
    nv, nr = int(params[P_NV]), int(params[P_NR])
    omega = unpack(x, nv, nr).rotor_speed
    T, Q = d[:, :nr].copy(), d[:, nr:2 * nr].copy()
    return HifiDiagnostics(x_dot=xd, thrust_ned=d[:, 4 * nr:4 * nr + 3].copy(), tension=d[:, 4 * nr + 3].copy(),
                           rotor_thrust=T, rotor_torque=Q, shaft_power=shaft_power(Q, omega),
                           induced_velocity=d[:, 2 * nr:3 * nr].copy(),
                           regime=d[:, 3 * nr:4 * nr].astype(np.int64), n_fail=int(n_fail))


def coaxial_partners(layout) -> np.ndarray:
    """Index of the rotor on the same shaft line (same STA and BL, other level), or -1; int64 (nr,)."""
    n = len(layout.sta)
    partner = -np.ones(n, dtype=np.int64)
    for j in range(n):
        for k in range(n):
            if (k != j and layout.upper[k] != layout.upper[j]
                    and abs(layout.sta[k] - layout.sta[j]) < 1e-9 and abs(layout.bl[k] - layout.bl[j]) < 1e-9):
                partner[j] = k
    return partner


def pack_hifi(scenario: Scenario, rotor_model: str = "bemt", drag: bool | None = None) -> np.ndarray:
    """Flat parameter array of the compiled plant (layout: the ``P_*`` constants).

    Parameters
    ----------
    scenario : Scenario
    rotor_model : 'bemt' (blade element + momentum, rotor.rotor_forces) or 'quadratic'
    drag : frame and load drag; default ``scenario.drag``

    The inflow warm-start memory starts empty (NaN: the rotor model's closed-form hover
    guess); pack fresh params for every run (see the layout notes above ``P_SEG``).
    """
    if rotor_model not in _ROTOR_MODELS:
        raise ScenarioError("rotor_model", rotor_model, f"must be one of {sorted(_ROTOR_MODELS)}")
    sc = scenario
    ve, ro, lay = sc.vehicle, sc.rotor, sc.rotor_layout
    nv = sc.n_vehicles
    upper = np.asarray(lay.upper, dtype=float)
    nr = upper.size
    kT = np.where(upper > 0.5, ro.kT_up, ro.kT_down)
    head = np.zeros(P_SEG)
    head[P_NV], head[P_NR], head[P_ROTOR_MODEL] = nv, nr, _ROTOR_MODELS[rotor_model]
    head[P_MASS], head[P_KQ], head[P_RHO_REF], head[P_TAU] = ve.mass, ro.kQ, ro.rho_ref, sc.motor.tau
    head[P_DRAG] = 1.0 if (sc.drag if drag is None else drag) else 0.0
    head[P_ML], head[P_CDA_L] = sc.payload.mass, sc.payload.drag_area * sc.payload.drag_coefficient
    head[P_L], head[P_K], head[P_C], head[P_G] = sc.cable.length, sc.cable.stiffness, sc.cable.damping, G0
    head[P_USE_ISA] = 1.0 if sc.atmosphere.use_isa else 0.0
    head[P_RHO_CONST], head[P_FIELD_ELEV] = sc.atmosphere.rho_const, sc.atmosphere.field_elevation
    head[P_J:P_J + 9] = np.asarray(ve.J).reshape(-1)
    head[P_JINV:P_JINV + 9] = np.asarray(ve.J_inv).reshape(-1)
    head[P_HOOK:P_HOOK + 3], head[P_CP:P_CP + 3], head[P_AREA:P_AREA + 3] = ve.hook_b, ve.cp_b, ve.drag_area
    segs = [np.asarray(lay.positions_b(ve.cg), float).reshape(-1), np.asarray(lay.spin, float), upper, kT,
            coaxial_partners(lay).astype(float), np.full(nv * nr, np.nan),
            np.asarray(pack_rotor(ro), float).reshape(-1)]
    return np.ascontiguousarray(np.concatenate([head] + segs))


def reset_warm_start(params: np.ndarray) -> None:
    """Empty the inflow warm-start memory of ``params`` in place (start of a run)."""
    s_vi, s_pack = (int(k) for k in _segments(params)[5:7])
    params[s_vi:s_pack] = np.nan


def describe(params: np.ndarray) -> dict:
    """The parameter array as a readable dict of named scalars and arrays."""
    p = np.asarray(params, dtype=float)
    nv, nr = int(p[P_NV]), int(p[P_NR])
    s_r, s_spin, s_up, s_kT, s_par, s_vi, s_pack = (int(k) for k in _segments(p))
    return {
        "nv": nv, "nr": nr, "rotor_model": {v: k for k, v in _ROTOR_MODELS.items()}[int(p[P_ROTOR_MODEL])],
        "mass": p[P_MASS], "kQ": p[P_KQ], "rho_ref": p[P_RHO_REF], "tau_motor": p[P_TAU],
        "drag": bool(p[P_DRAG]), "load_mass": p[P_ML], "load_cd_area": p[P_CDA_L],
        "L": p[P_L], "K": p[P_K], "C": p[P_C], "g": p[P_G], "use_isa": bool(p[P_USE_ISA]),
        "rho_const": p[P_RHO_CONST], "field_elevation": p[P_FIELD_ELEV],
        "J": p[P_J:P_J + 9].reshape(3, 3), "J_inv": p[P_JINV:P_JINV + 9].reshape(3, 3),
        "r_hook_b": p[P_HOOK:P_HOOK + 3], "r_cp_b": p[P_CP:P_CP + 3], "drag_area": p[P_AREA:P_AREA + 3],
        "r_rotor_b": p[s_r:s_spin].reshape(nr, 3), "spin": p[s_spin:s_up], "upper": p[s_up:s_kT],
        "kT": p[s_kT:s_par], "partner": p[s_par:s_vi].astype(np.int64),
        "vi_memory": p[s_vi:s_pack].reshape(nv, nr), "rotor_pack": p[s_pack:],
    }


def density(params: np.ndarray, z_ned: float) -> float:
    """Air density the plant uses at NED height z [kg/m^3]."""
    return float(density_at(float(z_ned), params[P_FIELD_ELEV], params[P_USE_ISA] > 0, params[P_RHO_CONST]))


def hover_rotor_speed(params: np.ndarray, thrust: float, z_ned: float) -> float:
    """Common speed of all rotors giving total thrust ``thrust`` [N] at rest at height z [rad/s].

    Quadratic model: closed form. BEMT: a bracketing root solve (Brent) on the summed thrust,
    with the coaxial interference the plant uses.
    """
    d = describe(params)
    rho = density(params, z_ned)
    om_q = float(np.sqrt(thrust / (rho / d["rho_ref"] * d["kT"].sum())))
    if d["rotor_model"] == "quadratic":
        return om_q
    from scipy.optimize import brentq

    nr = d["nr"]
    v0 = np.zeros((nr, 3))
    upper, partner = np.ascontiguousarray(d["upper"]), np.ascontiguousarray(d["partner"])
    pack_ = np.ascontiguousarray(d["rotor_pack"])
    guess = np.full(nr, np.nan)

    def excess(om):
        T, _, _, _ = rotor_forces(np.full(nr, om), v0, rho, pack_, upper, partner, guess)
        return float(np.sum(T)) - thrust

    lo, hi = 0.3 * om_q, 3.0 * om_q
    if excess(lo) > 0 or excess(hi) < 0:
        raise CannotHoverError("rotor", f"thrust {thrust:.1f} N",
                               f"no hover rotor speed in [{lo:.0f}, {hi:.0f}] rad/s gives it (BEMT)")
    return float(brentq(excess, lo, hi, xtol=1e-12, rtol=1e-14))


def initial_state(scenario: Scenario, trim, params: np.ndarray | None = None) -> np.ndarray:
    """Vehicles at ``initial.r_vehicles`` with the trim attitude, load at its static equilibrium.

    Rotor speeds: all rotors of vehicle i at the common speed whose thrust equals |u_bar_i|
    (the trim thrust) at rest at that vehicle's altitude, with the plant's rotor model
    (``params``; default :func:`pack_hifi` with BEMT). Rates zero; load at rest at
    ``geometry.initial_load_position``.
    """
    from slungload.model.geometry import initial_load_position

    if params is None:
        params = pack_hifi(scenario)
    nv, nr = int(params[P_NV]), int(params[P_NR])
    p = scenario.initial.r_vehicles
    q = np.stack([euler_to_quat(*trim.euler[i]) for i in range(nv)])
    om = np.stack([np.full(nr, hover_rotor_speed(params, float(np.linalg.norm(trim.u_bar[i])), p[i, 2]))
                   for i in range(nv)])
    return pack(p, scenario.initial.v_vehicles, q, np.zeros((nv, 3)), om, initial_load_position(scenario),
                np.zeros(3))


def energy(x, params: np.ndarray) -> float:
    """Translational + rotational kinetic, gravitational (-m g z) and elastic energy [J]."""
    d = describe(params)
    s = unpack(x, d["nv"], d["nr"])
    m, ml, g, J = d["mass"], d["load_mass"], d["g"], d["J"]
    E = 0.5 * ml * s.v_load @ s.v_load - g * ml * s.p_load[2]
    for i in range(d["nv"]):
        E += 0.5 * m * s.v[i] @ s.v[i] + 0.5 * s.omega_b[i] @ J @ s.omega_b[i] - g * m * s.p[i, 2]
        ph, _ = hook_kinematics(s.p[i], s.v[i], quat_to_rotmat(s.q[i]), s.omega_b[i], d["r_hook_b"])
        E += elastic_energy(ph, s.p_load, d["L"], d["K"])
    return float(E)


def rhs_reference(t: float, x, u, params: np.ndarray) -> np.ndarray:
    """Readable numpy twin of :func:`rhs` (vector algebra; used by the tests to hold the kernel)."""
    omega_cmd, wind = (np.asarray(a, float) for a in u)
    P = describe(params)
    nv, nr = P["nv"], P["nr"]
    s = unpack(x, nv, nr)
    gvec = np.array([0.0, 0.0, P["g"]])
    z_b = np.array([0.0, 0.0, 1.0])
    xd = np.zeros(state_size(nv, nr))
    f_load = P["load_mass"] * gvec
    for i in range(nv):
        q = s.q[i] / np.linalg.norm(s.q[i])
        R = quat_to_rotmat(q)
        w = s.omega_b[i]
        rho = density(params, s.p[i, 2])
        va_b = R.T @ (s.v[i] - wind[i])
        v_hub = va_b + np.cross(w, P["r_rotor_b"])  # each hub: v_air_b + omega x r_j
        if P["rotor_model"] == "bemt":
            T, Q, _, _ = rotor_forces(s.rotor_speed[i], np.ascontiguousarray(v_hub), rho,
                                      np.ascontiguousarray(P["rotor_pack"]), np.ascontiguousarray(P["upper"]),
                                      np.ascontiguousarray(P["partner"]), np.full(nr, np.nan))
        else:
            T = rho / P["rho_ref"] * P["kT"] * s.rotor_speed[i] ** 2
            Q = rho / P["rho_ref"] * P["kQ"] * s.rotor_speed[i] ** 2
        F_rot = -np.outer(T, z_b)  # (nr, 3), each along -z_b
        F_b = F_rot.sum(axis=0)
        M_b = np.cross(P["r_rotor_b"], F_rot).sum(axis=0) + (P["spin"] * Q).sum() * z_b
        if P["drag"]:
            f_d = -0.5 * rho * P["drag_area"] * np.linalg.norm(va_b) * va_b  # (4)
            F_b = F_b + f_d
            M_b = M_b + np.cross(P["r_cp_b"], f_d)
        p_h = s.p[i] + R @ P["r_hook_b"]
        v_h = s.v[i] + R @ np.cross(w, P["r_hook_b"])
        d = s.p_load - p_h
        n = np.linalg.norm(d)
        f_c = np.zeros(3)
        if n > P["L"]:
            c = d / n
            f_c = max(0.0, P["K"] * (n - P["L"]) + P["C"] * c @ (s.v_load - v_h)) * c
        M_b = M_b + np.cross(P["r_hook_b"], R.T @ f_c)
        f_load = f_load - f_c
        o = vehicle_offset(i, nr)
        xd[o:o + 3] = s.v[i]
        xd[o + 3:o + 6] = gvec + (R @ F_b + f_c) / P["mass"]  # (3)
        xd[o + 6:o + 10] = quat_derivative_reference(s.q[i], w)
        xd[o + 10:o + 13] = np.linalg.solve(P["J"], M_b - np.cross(w, P["J"] @ w))
        xd[o + 13:o + 13 + nr] = (omega_cmd[i] - s.rotor_speed[i]) / P["tau_motor"]
    if P["drag"]:
        va_l = s.v_load - wind[nv]
        f_load = f_load - 0.5 * density(params, s.p_load[2]) * P["load_cd_area"] * np.linalg.norm(va_l) * va_l  # (6)
    lo = load_offset(nv, nr)
    xd[lo:lo + 3] = s.v_load
    xd[lo + 3:lo + 6] = f_load / P["load_mass"]  # (5)
    return xd
