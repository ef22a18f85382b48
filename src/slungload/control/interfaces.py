"""Typed messages between the sim loop, the cooperative layer and the per-vehicle flight stack.

Data flow of one hi-fi control cycle::

    plant state --sensors/link--> FormationView (one per vehicle: own state fresh,
                                  the others' and the load's through the delayed link)
    cooperative layer (CTC or VC), 100 Hz:
        update(t, views, ref) -> list[ThrustSetpoint | PositionSetpoint], one per vehicle
    flight stack of vehicle i (PX4-style):
        update_outer(t, meas, setpoint)   position/velocity or acceleration path, 100 Hz
        update_inner(t, meas) -> RotorCommand   attitude + rate + allocation, 200 Hz

All vectors NED [SI] unless the name ends in ``_b`` (body FRD).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np


@dataclass(frozen=True)
class ReferenceSample:
    """Reference point P_r at one instant."""

    r: np.ndarray  # (3,) [m]
    v: np.ndarray  # (3,) [m/s]
    a: np.ndarray  # (3,) [m/s^2]
    waypoint_index: int = 0
    finished: bool = False  # last waypoint reached (waypoint missions)


@dataclass(frozen=True)
class FormationView:
    """What one vehicle's cooperative layer knows of the formation (Assumption 1)."""

    t: float
    r_vehicles: np.ndarray  # (nv, 3) [m]
    v_vehicles: np.ndarray  # (nv, 3) [m/s]
    r_load: np.ndarray  # (3,) [m]
    v_load: np.ndarray  # (3,) [m/s]


@dataclass(frozen=True)
class VehicleMeasurement:
    """One vehicle's own navigation solution, as its flight stack sees it."""

    t: float
    p: np.ndarray  # (3,) position of the CoG [m]
    v: np.ndarray  # (3,) velocity [m/s]
    q: np.ndarray  # (4,) attitude body->NED (w, x, y, z), built from the noisy Euler angles
    omega_b: np.ndarray  # (3,) body rates (noisy) [rad/s]
    a: np.ndarray  # (3,) kinematic acceleration estimate [m/s^2]


@dataclass(frozen=True)
class ThrustSetpoint:
    """Thrust-force vector command u_i [N] (CTC). The paper's a_sp = u_i/m (specific thrust)."""

    force: np.ndarray  # (3,) [N], points "up" (force[2] < 0 in hover)
    yaw: float = 0.0  # [rad]


@dataclass(frozen=True)
class PositionSetpoint:
    """Position set-point with feed-forward (VC, PX4 position mode / auto mode)."""

    p: np.ndarray  # (3,) [m]
    v_ff: np.ndarray  # (3,) [m/s]; NaN entries mean "not set" (PX4 addIfNotNan)
    a_ff: np.ndarray  # (3,) [m/s^2]; NaN entries mean "not set"
    yaw: float = 0.0  # [rad]


@dataclass(frozen=True)
class RotorCommand:
    """Rotor-speed commands before the SBUS window [rad/s]."""

    omega: np.ndarray  # (n_rotors,)


class CooperativeController(Protocol):
    """The 100 Hz formation layer (CTC or VC)."""

    def reset(self) -> None: ...

    def update(self, t: float, views: Sequence[FormationView], ref: ReferenceSample) -> list: ...


class FlightStack(Protocol):
    """One vehicle's PX4-style cascade, from set-point to rotor speeds."""

    def reset(self) -> None: ...

    def update_outer(self, t: float, meas: VehicleMeasurement, setpoint) -> None: ...

    def update_inner(self, t: float, meas: VehicleMeasurement) -> RotorCommand: ...
