"""The paper's baseline, the Velocity Controller (VC, Section 3.1 and Figure 3).

Each vehicle flies PX4's position/velocity cascade to its own slot of the formation,
``p_sp,i = r_r + d̄_i`` with d̄_i from Lemma 1 (23)-(24), with the reference velocity as
velocity feed-forward and the reference acceleration as acceleration feed-forward (NaN, i.e.
"not set", wherever the reference gives none). It knows nothing of the load: no swing
feedback, no cable-force compensation beyond what the velocity integrator learns.
The position P and velocity PID themselves run in each vehicle's flight stack
(:class:`~slungload.control.flightstack.PX4FlightStack`), as in PX4.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from slungload.control.interfaces import FormationView, PositionSetpoint, ReferenceSample
from slungload.model.geometry import trim_for
from slungload.scenario.spec import Scenario


class VelocityController:
    """Baseline cooperative layer: one PX4 position set-point per vehicle.

    Parameters
    ----------
    scenario : Scenario
    acceleration_feedforward : bool  pass the reference acceleration as a_ff (PX4's auto mode
        does, from its trajectory generator); False sends NaN.
    yaw : float  [rad]  heading set-point of every vehicle
    """

    def __init__(self, scenario: Scenario, acceleration_feedforward: bool = True, yaw: float = 0.0):
        self.d_bar = np.array(trim_for(scenario).d_bar)  # (nv, 3) slots relative to P_r [m]
        self.d_bar.setflags(write=False)
        self.acceleration_feedforward = bool(acceleration_feedforward)
        self.yaw = float(yaw)

    def reset(self) -> None:
        """The VC holds no state."""

    def update(self, t: float, views: Sequence[FormationView], ref: ReferenceSample) -> list[PositionSetpoint]:
        """Set-points for every vehicle at time t [s]; ``views`` are not used (no load feedback)."""
        r = np.asarray(ref.r, dtype=float)
        v = np.asarray(ref.v, dtype=float)
        a = np.asarray(ref.a, dtype=float) if self.acceleration_feedforward else np.full(3, np.nan)
        return [PositionSetpoint(p=r + d, v_ff=v.copy(), a_ff=a.copy(), yaw=self.yaw) for d in self.d_bar]
