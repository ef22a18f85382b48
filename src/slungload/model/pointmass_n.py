"""The design-model plant for N = 2..8 vehicles: N + 1 point masses, equations (2)-(8).

State x (6N + 6,) = [r_1, v_1, ..., r_N, v_N, r_l, v_l] (NED, m and m/s; for N = 2 the
layout of model/pointmass.py); input u (N, 3): thrust force of each vehicle [N], NED.

    dr_i/dt = v_i                                          (2)
    m_i dv_i/dt = m_i g e3 + f_di + f_li + u_i             (3)
    dr_l/dt = v_l                                          (7)
    m_l dv_l/dt = m_l g e3 + f_dl - Σ_i f_li               (5)

f_li from model/cable.py's one copy of the cable force (Hooke (8) with C = 0, visco-elastic
and unilateral otherwise); drag (4), (6) optional, as in model/pointmass.py (the point-mass
vehicle has no attitude: flat plates in Earth axes, a level vehicle).

``rhs(t, x, u, params)`` is a pure right-hand side in readable numpy (for N = 2 a test holds
it equal to ``pointmass.rhs``); ``PointMassNParams`` its frozen parameters.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from slungload.model.cable import cable_force
from slungload.scenario.spec import G0, ScenarioError


@dataclass(frozen=True)
class PointMassNParams:
    """Parameters of :func:`rhs`.

    masses : ndarray, shape (N,)  [kg]  vehicle masses m_i (Table 1: 70)
    load_mass : float  [kg]  m_l (Table 1: 100)
    stiffness : float  [N/m]  K;  length : float  [m]  L;  damping : float  [N s/m]  C (0: (8))
    g : float  [m/s²]
    drag : bool  include (4) and (6)
    rho : float  [kg/m³]  air density (used only with drag)
    drag_area : ndarray, shape (3,)  [m²]  vehicle flat-plate areas facing x, y, z (Table 1)
    load_drag_area : float  [m²]  C_dl A_l of the load
    """

    masses: np.ndarray
    load_mass: float
    stiffness: float
    length: float
    damping: float = 0.0
    g: float = G0
    drag: bool = False
    rho: float = 1.225
    drag_area: np.ndarray = field(default_factory=lambda: np.zeros(3))
    load_drag_area: float = 0.0

    def __post_init__(self):
        m = np.array(self.masses, dtype=float).reshape(-1)
        if not 2 <= m.size <= 8:
            raise ScenarioError("masses", m.tolist(), "the number of vehicles must lie in [2, 8]")
        if not np.all(m > 0):
            raise ScenarioError("masses", m.tolist(), "masses must be positive")
        for name in ("load_mass", "stiffness", "length"):
            if not float(getattr(self, name)) > 0:
                raise ScenarioError(name, getattr(self, name), "must be positive")
        A = np.array(self.drag_area, dtype=float).reshape(3)
        m.setflags(write=False)
        A.setflags(write=False)
        object.__setattr__(self, "masses", m)
        object.__setattr__(self, "drag_area", A)
        # derived once: -1/2 rho A_k per vehicle axis and -1/2 rho C_dl A_l (zeros without drag)
        half_rho = 0.5 * self.rho * (1.0 if self.drag else 0.0)
        cd = -(half_rho * A)
        cd.setflags(write=False)
        object.__setattr__(self, "_drag_coef", cd)
        object.__setattr__(self, "_load_drag_coef", -half_rho * float(self.load_drag_area))

    @property
    def n(self) -> int:
        return int(self.masses.size)

    @property
    def total_mass(self) -> float:
        return float(self.masses.sum() + self.load_mass)

    @property
    def state_size(self) -> int:
        return 6 * self.n + 6

    @classmethod
    def from_pointmass(cls, p, n: int = 2) -> "PointMassNParams":
        """From model/pointmass.py's packed vector (``pack_pointmass``): n vehicles of its mass."""
        from slungload.model import pointmass as pm

        return cls(masses=np.full(n, p[pm.P_M]), load_mass=float(p[pm.P_ML]), stiffness=float(p[pm.P_K]),
                   length=float(p[pm.P_L]), damping=float(p[pm.P_C]), g=float(p[pm.P_G]),
                   drag=bool(p[pm.P_DRAG]), rho=float(p[pm.P_RHO]),
                   drag_area=np.array(p[pm.P_AX:pm.P_AZ + 1]), load_drag_area=float(p[pm.P_AL_CD]))


def pack_state(r_vehicles, v_vehicles, r_load, v_load) -> np.ndarray:
    """x (6N + 6,) from r_vehicles, v_vehicles (N, 3), r_load, v_load (3,)."""
    rv = np.asarray(r_vehicles, dtype=float)
    n = rv.shape[0]
    x = np.empty(6 * n + 6)
    X = x[:6 * n].reshape(n, 6)
    X[:, :3] = rv
    X[:, 3:] = v_vehicles
    x[6 * n:6 * n + 3] = r_load
    x[6 * n + 3:] = v_load
    return x


def unpack_state(x, n: int):
    """(r_vehicles (N, 3), v_vehicles (N, 3), r_load (3,), v_load (3,)), views into x."""
    X = x[:6 * n].reshape(n, 6)
    return X[:, :3], X[:, 3:], x[6 * n:6 * n + 3], x[6 * n + 3:6 * n + 6]


def trim_state(trim, r_ref) -> np.ndarray:
    """The formation at rest at its trim (a ``formation.FormationTrim``) about P_r = r_ref [m]."""
    r_ref = np.asarray(r_ref, dtype=float)
    n = trim.n
    return pack_state(r_ref + trim.d_bar, np.zeros((n, 3)), r_ref + trim.load_offset, np.zeros(3))


def cable_forces(x, params: PointMassNParams):
    """(f (N, 3), T (N,)): cable force f_li on each vehicle [N] (the load feels -f_li), tensions [N]."""
    n = params.n
    r, v, rl, vl = unpack_state(x, n)
    f = np.empty((n, 3))
    T = np.empty(n)
    for i in range(n):
        f[i], T[i] = cable_force(r[i], v[i], rl, vl, params.length, params.stiffness, params.damping)  # (8)
    return f, T


def rhs(t, x, u, params: PointMassNParams) -> np.ndarray:
    """ẋ of (2), (3), (5), (7) with cable forces (8); u (N, 3) thrust forces [N], NED."""
    n = params.n
    r, v, rl, vl = unpack_state(x, n)
    f, _ = cable_forces(x, params)
    xd = np.empty_like(x)
    XD = xd[:6 * n].reshape(n, 6)
    speed = np.sqrt(np.einsum("ij,ij->i", v, v))
    fd = params._drag_coef * v * speed[:, None]  # (4), level vehicle
    XD[:, :3] = v  # (2)
    XD[:, 3:] = (f + fd + u) / params.masses[:, None]  # (3)
    XD[:, 5] += params.g
    fl = np.zeros(3)
    for i in range(n):  # the load feels -f_li (sequential: the same sum as pointmass.rhs)
        fl -= f[i]
    fdl = params._load_drag_coef * np.sqrt(vl @ vl) * vl  # (6)
    xd[6 * n:6 * n + 3] = vl  # (7)
    xd[6 * n + 3:] = (fl + fdl) / params.load_mass  # (5)
    xd[6 * n + 5] += params.g
    return xd


def tensions(x, params: PointMassNParams) -> np.ndarray:
    """Cable tensions [N], shape (N,)."""
    return cable_forces(x, params)[1]


def momentum(x, params: PointMassNParams) -> np.ndarray:
    """Total linear momentum Σ m_i v_i + m_l v_l  [kg m/s]."""
    _, v, _, vl = unpack_state(x, params.n)
    return params.masses @ v + params.load_mass * vl


def energy(x, params: PointMassNParams, u=None) -> float:
    """Kinetic + gravitational + elastic energy [J] (NED: potential -m g z).

    With u (N, 3) the potential -Σ u_i·r_i of constant thrusts is added: the sum is conserved
    by the undamped, drag-free system under thrusts held constant.
    """
    r, v, rl, vl = unpack_state(x, params.n)
    m, ml, g = params.masses, params.load_mass, params.g
    E = 0.5 * (m @ np.einsum("ij,ij->i", v, v) + ml * vl @ vl) - g * (m @ r[:, 2] + ml * rl[2])
    stretch = np.maximum(np.linalg.norm(rl - r, axis=1) - params.length, 0.0)
    E += 0.5 * params.stiffness * stretch @ stretch
    if u is not None:
        E -= float(np.sum(np.asarray(u) * r))
    return float(E)
