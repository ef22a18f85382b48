"""The design-model plant: two vehicles and the load as three point masses, equations (2)-(8)
(docs/design-model.md).

State x (18,) = [r_1, v_1, r_2, v_2, r_l, v_l] (NED, m and m/s); input u (2, 3): thrust force of
each vehicle [N]. Cables are Hooke springs with optional damping C, unilateral (a cable cannot
push). Drag (4), (6) is optional; the point-mass vehicle has no attitude, so its flat-plate
areas are taken in Earth axes (a level vehicle).

``rhs`` is a pure compiled right-hand side ``x_dot = f(t, x, u, p)``; ``pack_pointmass`` builds p.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from slungload.model.cable import cable_force
from slungload.scenario.spec import G0, Scenario

# packed parameter layout
P_M, P_ML, P_K, P_L, P_C, P_G, P_DRAG, P_RHO = 0, 1, 2, 3, 4, 5, 6, 7
P_AX, P_AY, P_AZ, P_AL_CD = 8, 9, 10, 11
P_SIZE = 12

IDX_R = (slice(0, 3), slice(6, 9))
IDX_V = (slice(3, 6), slice(9, 12))
IDX_RL, IDX_VL = slice(12, 15), slice(15, 18)


def pack_pointmass(sc: Scenario, damping: bool = True, drag: bool | None = None, rho: float | None = None):
    """Parameter vector for :func:`rhs` from a scenario.

    damping : include the cable damping C (the hi-fi cable); False gives the design model (8).
    drag : include (4) and (6); default ``sc.drag``.
    rho : air density [kg/m^3]; default ISA at the initial altitude.
    """
    p = np.zeros(P_SIZE)
    p[P_M], p[P_ML] = sc.vehicle.mass, sc.payload.mass
    p[P_K], p[P_L] = sc.cable.stiffness, sc.cable.length
    p[P_C] = sc.cable.damping if damping else 0.0
    p[P_G] = G0
    p[P_DRAG] = 1.0 if (sc.drag if drag is None else drag) else 0.0
    if rho is None and not p[P_DRAG]:
        rho = 1.225  # unused without drag
    if rho is None:
        from slungload.model.atmosphere import isa_density

        h = sc.atmosphere.field_elevation - float(np.mean(sc.initial.r_vehicles[:, 2]))
        rho = isa_density(h) if sc.atmosphere.use_isa else sc.atmosphere.rho_const
    p[P_RHO] = rho
    p[P_AX:P_AZ + 1] = sc.vehicle.drag_area
    p[P_AL_CD] = sc.payload.drag_area * sc.payload.drag_coefficient
    return p


def pack_state(r_vehicles, v_vehicles, r_load, v_load) -> np.ndarray:
    x = np.zeros(18)
    for i in range(2):
        x[IDX_R[i]] = r_vehicles[i]
        x[IDX_V[i]] = v_vehicles[i]
    x[IDX_RL], x[IDX_VL] = r_load, v_load
    return x


def unpack_state(x):
    """(r_vehicles (2,3), v_vehicles (2,3), r_load (3,), v_load (3,))."""
    rv = np.stack([x[IDX_R[0]], x[IDX_R[1]]])
    vv = np.stack([x[IDX_V[0]], x[IDX_V[1]]])
    return rv, vv, x[IDX_RL].copy(), x[IDX_VL].copy()


@njit(cache=True)
def rhs(t, x, u, p):
    """ẋ of (2), (3), (5), (7) with cable forces (8); u (2,3) thrust forces [N]."""
    m, ml, g = p[P_M], p[P_ML], p[P_G]
    xd = np.empty(18)
    rl = x[12:15]
    vl = x[15:18]
    fl_load = np.zeros(3)
    half_rho = 0.5 * p[P_RHO] * p[P_DRAG]
    for i in range(2):
        o = 6 * i
        ri = x[o:o + 3]
        vi = x[o + 3:o + 6]
        f_top, _ = cable_force(ri, vi, rl, vl, p[P_L], p[P_K], p[P_C])  # f_li on vehicle i (8)
        sp = np.sqrt(vi[0] * vi[0] + vi[1] * vi[1] + vi[2] * vi[2])
        for k in range(3):
            fd = -half_rho * p[P_AX + k] * vi[k] * sp  # (4), level vehicle
            xd[o + k] = vi[k]  # (2)
            xd[o + 3 + k] = (f_top[k] + fd + u[i, k]) / m  # (3)
            fl_load[k] -= f_top[k]
        xd[o + 5] += g
    spl = np.sqrt(vl[0] * vl[0] + vl[1] * vl[1] + vl[2] * vl[2])
    for k in range(3):
        fdl = -half_rho * p[P_AL_CD] * spl * vl[k]  # (6)
        xd[12 + k] = vl[k]  # (7)
        xd[15 + k] = (fl_load[k] + fdl) / ml  # (5)
    xd[17] += g
    return xd


@njit(cache=True)
def tensions(x, p):
    """Cable tensions [N], shape (2,)."""
    out = np.empty(2)
    for i in range(2):
        o = 6 * i
        _, T = cable_force(x[o:o + 3], x[o + 3:o + 6], x[12:15], x[15:18], p[P_L], p[P_K], p[P_C])
        out[i] = T
    return out


@njit(cache=True)
def rk4_step(t, x, u, p, dt):
    """One classical Runge–Kutta step of :func:`rhs` with u held (zero-order hold)."""
    return rk4_step_from_k1(t, x, rhs(t, x, u, p), u, p, dt)


@njit(cache=True)
def rk4_step_from_k1(t, x, k1, u, p, dt):
    """:func:`rk4_step` given its first stage k1 = rhs(t, x, u, p) (a caller that has it already)."""
    k2 = rhs(t + 0.5 * dt, x + 0.5 * dt * k1, u, p)
    k3 = rhs(t + 0.5 * dt, x + 0.5 * dt * k2, u, p)
    k4 = rhs(t + dt, x + dt * k3, u, p)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def energy(x, p) -> float:
    """Kinetic + gravitational + elastic energy [J] (NED: potential -m g z)."""
    m, ml, g, K, L = p[P_M], p[P_ML], p[P_G], p[P_K], p[P_L]
    rv, vv, rl, vl = unpack_state(x)
    E = 0.5 * m * np.sum(vv**2) + 0.5 * ml * vl @ vl - g * (m * rv[:, 2].sum() + ml * rl[2])
    for i in range(2):
        s = max(np.linalg.norm(rl - rv[i]) - L, 0.0)
        E += 0.5 * K * s * s
    return float(E)


def momentum(x, p) -> np.ndarray:
    m, ml = p[P_M], p[P_ML]
    _, vv, _, vl = unpack_state(x)
    return m * vv.sum(axis=0) + ml * vl
