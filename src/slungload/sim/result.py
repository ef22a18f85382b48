"""The named result of one run, shared by every plant and controller.

Arrays are sampled at the recorded plant steps (every ``sim.record_every``-th step, 200 Hz
by default). Shapes use N samples and nv vehicles. Frames: NED unless a name ends in ``_b``
(body FRD). Optional signals (rotor speeds, attitudes) are ``None`` for the point-mass plant.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np


class EndReason(str, Enum):
    """Why a run ended. Keeps 'the physics failed' apart from 'time ran out'."""

    TIME_UP = "time_up"  # reached sim.t_final
    MANEUVER_DONE = "maneuver_done"  # stop_at_maneuver_end and t_m + stop_margin reached
    DIVERGED = "diverged"  # a state became NaN/inf or left the physical envelope
    SOLVER_FAILED = "solver_failed"  # a root solve (alpha, rotor inflow) did not converge
    CRASHED = "crashed"  # a body reached the ground (z_NED >= 0 with field at z = 0)
    INTERRUPTED = "interrupted"  # stopped by the user
    CANNOT_HOVER = "cannot_hover"  # no trim exists (Lemma 1 or the rotors' hover solve failed): nothing flown

    @property
    def failed(self) -> bool:
        return self in (EndReason.DIVERGED, EndReason.SOLVER_FAILED, EndReason.CRASHED, EndReason.CANNOT_HOVER)


def empty_signals(scenario) -> dict[str, np.ndarray]:
    """The required signals of a run that recorded nothing, with their shapes (0, ...) so that
    columns() and to_dataframe() still name every column."""
    nv = int(np.shape(scenario.initial.r_vehicles)[0]) if scenario is not None else 2
    shapes = {"t": (), "r_vehicles": (nv, 3), "v_vehicles": (nv, 3), "tension": (nv,), "thrust_cmd": (nv, 3),
              "thrust": (nv, 3), "waypoint_index": ()}
    out = {k: np.zeros((0,) + shapes.get(k, (3,))) for k in ResultBuilder.REQUIRED}
    out["waypoint_index"] = out["waypoint_index"].astype(int)
    return out


GROUND_ENVELOPE = 1000.0  # [m] below the ground: no body gets there in one step; a state there has blown up


def ground_end(t: float, z: float) -> tuple["EndReason", str]:
    """A body at z_NED >= 0: CRASHED, unless it is so deep that the state has blown up (DIVERGED)."""
    if z > GROUND_ENVELOPE:
        return EndReason.DIVERGED, (f"t = {t:.3f} s: state left the physical envelope (a body at z = {z:.3g} m, "
                                    f"more than {GROUND_ENVELOPE:g} m below the ground)")
    return EndReason.CRASHED, f"t = {t:.3f} s: a body reached the ground (z = {z:.2f} m)"


def bad_thrust_message(t: float, force) -> str:
    """The DIVERGED message of a non-finite thrust command (both loops word it alike)."""
    return f"t = {t:.3f} s: the cooperative controller commanded a non-finite thrust force {np.asarray(force).tolist()}"


@dataclass(frozen=True)
class Result:
    """Time series of one flight. Build with :class:`ResultBuilder`.

    Attributes
    ----------
    t : ndarray, shape (N,)  [s]
    r_vehicles, v_vehicles : ndarray, shape (N, nv, 3)  [m], [m/s]  CoG of each vehicle
    r_load, v_load, a_load : ndarray, shape (N, 3)  [m], [m/s], [m/s^2]
    r_ref, v_ref, a_ref : ndarray, shape (N, 3)  reference point P_r
    tension : ndarray, shape (N, nv)  [N]  cable tension (>= 0)
    thrust_cmd : ndarray, shape (N, nv, 3)  [N]  controller's thrust-force command u_i (NED)
    thrust : ndarray, shape (N, nv, 3)  [N]  thrust force actually produced (NED)
    quat : ndarray, shape (N, nv, 4) or None  body->NED Hamilton quaternion (w, x, y, z)
    omega_b : ndarray, shape (N, nv, 3) or None  [rad/s]  body rates
    rotor_speed : ndarray, shape (N, nv, n_rotors) or None  [rad/s]
    shaft_power : ndarray, shape (N, nv, n_rotors) or None  [W]  Q_j * Omega_j
    waypoint_index : ndarray, shape (N,), int  active waypoint (0 for single moves)
    extras : dict of name -> ndarray  controller internals (alpha, errors, ...)
    end_reason : EndReason
    message : str  human-readable detail of the end reason
    """

    scenario: Any
    t: np.ndarray
    r_vehicles: np.ndarray
    v_vehicles: np.ndarray
    r_load: np.ndarray
    v_load: np.ndarray
    a_load: np.ndarray
    r_ref: np.ndarray
    v_ref: np.ndarray
    a_ref: np.ndarray
    tension: np.ndarray
    thrust_cmd: np.ndarray
    thrust: np.ndarray
    waypoint_index: np.ndarray
    end_reason: EndReason
    message: str = ""
    quat: np.ndarray | None = None
    omega_b: np.ndarray | None = None
    rotor_speed: np.ndarray | None = None
    shaft_power: np.ndarray | None = None
    extras: dict = field(default_factory=dict)
    wall_time: float = float("nan")  # [s] spent computing the run

    @property
    def controller(self) -> str:
        return self.scenario.controller

    @property
    def model(self) -> str:
        return self.scenario.model

    @property
    def n_vehicles(self) -> int:
        return int(self.r_vehicles.shape[1])

    @property
    def cog(self) -> np.ndarray:
        """Formation CoG r = (m r_1 + m r_2 + m_l r_l)/M (16), shape (N, 3)."""
        m, ml = self.scenario.vehicle.mass, self.scenario.payload.mass
        return (m * self.r_vehicles.sum(axis=1) + ml * self.r_load) / (m * self.n_vehicles + ml)

    @property
    def cog_velocity(self) -> np.ndarray:
        m, ml = self.scenario.vehicle.mass, self.scenario.payload.mass
        return (m * self.v_vehicles.sum(axis=1) + ml * self.v_load) / (m * self.n_vehicles + ml)

    @property
    def euler(self) -> np.ndarray | None:
        """Roll, pitch, yaw (3-2-1) [rad], shape (N, nv, 3), or None."""
        if self.quat is None:
            return None
        w, x, y, z = (self.quat[..., k] for k in range(4))
        roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.stack([roll, pitch, yaw], axis=-1)

    def columns(self) -> dict[str, np.ndarray]:
        """Flat, named 1-D columns of every signal (for tables, CSV, Parquet, MATLAB)."""
        cols: dict[str, np.ndarray] = {"t": self.t}
        ax = "xyz"

        def add(name, arr, labels):
            arr = np.asarray(arr)
            flat = arr.reshape(arr.shape[0], int(np.prod(arr.shape[1:])))  # not -1: N may be 0
            for k in range(flat.shape[1]):
                cols[f"{name}{labels(k)}"] = flat[:, k]

        nv = self.n_vehicles
        add("r", self.r_vehicles, lambda k: f"{k // 3 + 1}_{ax[k % 3]}")
        add("v", self.v_vehicles, lambda k: f"{k // 3 + 1}_{ax[k % 3]}")
        for nm in ("r_load", "v_load", "a_load", "r_ref", "v_ref", "a_ref"):
            add(nm, getattr(self, nm), lambda k: f"_{ax[k]}")
        add("tension", self.tension, lambda k: f"_{k + 1}")
        add("u_cmd", self.thrust_cmd, lambda k: f"{k // 3 + 1}_{ax[k % 3]}")
        add("thrust", self.thrust, lambda k: f"{k // 3 + 1}_{ax[k % 3]}")
        cols["waypoint_index"] = self.waypoint_index
        if self.quat is not None:
            add("q", self.quat, lambda k: f"{k // 4 + 1}_{'wxyz'[k % 4]}")
            add("euler", self.euler, lambda k: f"{k // 3 + 1}_{('roll', 'pitch', 'yaw')[k % 3]}")
        if self.omega_b is not None:
            add("omega_b", self.omega_b, lambda k: f"{k // 3 + 1}_{ax[k % 3]}")
        if self.rotor_speed is not None:
            nr = self.rotor_speed.shape[2]
            add("rotor_speed", self.rotor_speed, lambda k: f"{k // nr + 1}_{k % nr + 1}")
        if self.shaft_power is not None:
            nr = self.shaft_power.shape[2]
            add("shaft_power", self.shaft_power, lambda k: f"{k // nr + 1}_{k % nr + 1}")
        for nm, arr in self.extras.items():
            arr = np.asarray(arr)
            if arr.ndim == 1:
                cols[nm] = arr
            else:
                add(nm, arr, lambda k: f"_{k}")
        del nv
        return cols

    def to_dataframe(self):
        """All signals as a pandas DataFrame indexed by time."""
        import pandas as pd

        return pd.DataFrame(self.columns()).set_index("t")


class ResultBuilder:
    """Accumulates samples during a run; :meth:`build` returns the frozen :class:`Result`.

    Samples are appended as dicts of arrays; whatever was recorded before a failure is kept.
    """

    REQUIRED = ("t", "r_vehicles", "v_vehicles", "r_load", "v_load", "a_load", "r_ref", "v_ref",
                "a_ref", "tension", "thrust_cmd", "thrust", "waypoint_index")
    OPTIONAL = ("quat", "omega_b", "rotor_speed", "shaft_power")

    def __init__(self, scenario):
        self.scenario = scenario
        self._rows: dict[str, list] = {}

    def append(self, **signals):
        for k, v in signals.items():
            self._rows.setdefault(k, []).append(np.array(v, dtype=float, copy=True))

    def __len__(self):
        return len(self._rows.get("t", []))

    def build(self, end_reason: EndReason, message: str = "", wall_time: float = float("nan")) -> Result:
        n = len(self)
        data: dict[str, Any] = {}
        extras = {}
        for k, rows in self._rows.items():
            arr = np.stack(rows[:n]) if n else np.zeros((0,))
            if k in self.REQUIRED or k in self.OPTIONAL:
                data[k] = arr
            else:
                extras[k] = arr
        empty = empty_signals(self.scenario)
        for k in self.REQUIRED:
            if k not in data or not n:
                data[k] = empty[k]
        data["waypoint_index"] = data["waypoint_index"].astype(int)
        return Result(scenario=self.scenario, end_reason=end_reason, message=message,
                      extras=extras, wall_time=wall_time, **data)
