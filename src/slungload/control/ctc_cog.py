"""``controller = "ctc-cog"``: the CTC (31)-(38) told the CoG path of the load's plan (not in the paper).

Why (docs/improved-controller.md, "Where the overshoot comes from"): the CTC has one reference
point r_r for two things, the slots of its fast loop (δ_i = r_r + d̄_i - r_i, ε_i = v_r - v_i)
and the CoG of its slow loop (ρ = r_r - r, σ = v_r - ṙ, through α in (38)). At rest they
coincide (Lemma 1: the CoG on P_r). While the load accelerates they do not: the suspension points
lead the load by (h/g) ẍ_l across the cable plane, the CoG leads it by only (2m/M)(h/g) ẍ_l. Given
the suspension points' path, the CTC's α, whose ρ is the CoG error, pulls the vehicles off that
path by the part of the lead the CoG does not share; the load then overshoots the planned swing
(TC1 hi-fi, swing-optimal 1.85°, q 8: by 7.5 %, 5.8 % of it in the linearised design model).

This variant flies the load's own plan (``reference.pendulum_lead = false``: r, v, a of the
reference are the load's planned x_l, ẋ_l, ẍ_l) and gives each loop its own point: with n the
normal of the trim cable plane, c = h/g and k = 2m/M,

    slots:  r_s = r + c (n·a) n,    v_s = v + c (n·ȧ) n        (δ_i, ε_i)
    CoG:    r_c = r + k c (n·a) n,  v_c = v + k c (n·ȧ) n      (ρ, σ and so α)

ȧ by the backward difference of a over the controller period. (31) is affine in δ_i and ε_i
given α (the cable-force cancellation depends on the measured positions only: r_r drops out of
c_i), so the law is the CTC's kernel evaluated at (r_c, v_c) plus m K_δ (r_s - r_c) +
m K_ε (v_s - v_c): the paper's law, gains and α solve unchanged, nothing else added (no
acceleration feed-forward: through the flight stack's lag it makes the hi-fi overshoot worse).
At rest, or at a constant velocity, it is the CTC exactly. It flies the reference loop (the
compiled loop flies the paper's CTC only).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from slungload.control.ctc import CooperativeTransportController
from slungload.control.interfaces import FormationView, ReferenceSample, ThrustSetpoint
from slungload.scenario.spec import G0, Scenario, ScenarioError

SWING_PLANNERS = ("swing-limited", "swing-optimal")


class CoGPathCTC(CooperativeTransportController):
    """The CTC with its slow loop on the plan's CoG path and its fast loop on the slots' path."""

    def __init__(self, scenario: Scenario, **kwargs):
        if scenario.reference.kind in SWING_PLANNERS and scenario.reference.pendulum_lead:
            raise ScenarioError("reference.pendulum_lead", True,
                                "controller 'ctc-cog' adds the pendulum lead itself: fly the load's own plan "
                                "(reference.pendulum_lead = false)")
        super().__init__(scenario, **kwargs)
        from slungload.control.improved import formation_frame

        frame, h = formation_frame(self.design.trim)
        d = self.design
        self.n = frame[:, 0].copy()
        self.c = h / G0  # [s^2]
        self.k = 2.0 * d.m / d.M  # the CoG's share of the lead
        self.dt = float(scenario.sim.controller_dt)
        self.K_delta = np.diag(d.k_delta)
        self.K_eps = np.diag(d.k_eps)

    def reset(self) -> None:
        super().reset()
        self._a_prev = None  # the reference acceleration one controller period ago

    def points(self, ref: ReferenceSample):
        """(r_s, v_s), (r_c, v_c): the slots' and the CoG's reference (module docstring)."""
        a = np.asarray(ref.a, dtype=float)
        a_dot = np.zeros(3) if self._a_prev is None else (a - self._a_prev) / self.dt
        n, c, k = self.n, self.c, self.k
        lead_r, lead_v = c * float(n @ a) * n, c * float(n @ a_dot) * n
        r, v = np.asarray(ref.r, dtype=float), np.asarray(ref.v, dtype=float)
        return (r + lead_r, v + lead_v), (r + k * lead_r, v + k * lead_v)

    def update(self, t: float, views: Sequence[FormationView], ref: ReferenceSample) -> list[ThrustSetpoint]:
        (r_s, v_s), (r_c, v_c) = self.points(ref)
        self._a_prev = np.asarray(ref.a, dtype=float).copy()
        cog = ReferenceSample(r_c, v_c, np.asarray(ref.a, dtype=float), ref.waypoint_index, ref.finished)
        slot_shift = self.design.m * (self.K_delta @ (r_s - r_c) + self.K_eps @ (v_s - v_c))
        out = []
        for i, view in enumerate(views):
            ui, _ = self.compute(view, cog, i)
            out.append(ThrustSetpoint(force=ui + slot_shift, yaw=0.0))
        return out
