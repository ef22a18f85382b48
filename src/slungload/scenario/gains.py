"""Parameters of the cooperative controllers: the CTC's gains (``[gains]``), the SDC's (``[sdc]``) and
the disturbance observer of the SDC-DOB (``[dob]``).

Each is registered with its controller (control/registry.py); the Scenario holds them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from slungload.scenario.validate import ScenarioError, _num, _set, _vec


@dataclass(frozen=True)
class CTCGains:
    """Diagonal gains of the Cooperative Transportation Controller (Section 3.3)."""

    k_delta: Any  # K_delta diagonal [1/s^2]
    k_eps: Any  # K_epsilon diagonal [1/s]
    k_rho: Any  # K_rho diagonal [1/s^2]
    k_sigma: Any  # K_sigma diagonal [1/s]
    kz_scale: float = 1.0  # multiplies K_z = [K_delta K_eps] (Table 2's 0.8 / 1.2 cases) [-]

    def __post_init__(self):
        for nm in ("k_delta", "k_eps", "k_rho", "k_sigma"):
            v = _vec(self, nm, 3)
            if np.any(v <= 0):
                raise ScenarioError(f"gains.{nm}", v.tolist(), "gains must be positive")
        _num(self, "kz_scale", positive=True)

    @property
    def K_z(self) -> np.ndarray:
        """[K_delta K_eps] (3x6), scaled by kz_scale."""
        return self.kz_scale * np.hstack([np.diag(self.k_delta), np.diag(self.k_eps)])

    @property
    def K_x(self) -> np.ndarray:
        """[K_rho K_sigma] (3x6)."""
        return np.hstack([np.diag(self.k_rho), np.diag(self.k_sigma)])


@dataclass(frozen=True)
class ImprovedGains:
    """Gains of the swing-damping cooperative controller ("sdc", control/improved.py).

    Not in the paper: derived and tuned in docs/improved-controller.md (``slungload tune``).
    Vector gains act along the formation frame (n, b, e_z): n normal to the trim cable plane
    (the swing direction), b horizontal in that plane, e_z down; ``gains.kz_scale``
    multiplies k_p, k_d and k_i (the per-vehicle gains, as it does K_z for the CTC).
    """

    # defaults: `slungload tune tc1 --controller sdc` (across the plane, poles: swing 1.7015 rad/s,
    # ζ 0.7161; CoG 0.7445 rad/s, ζ 0.7695; integral 0.5446 1/s, so that k_p and k_i are PX4's or
    # stiffer; in the plane analysis/placement.py RIGID_POLES), docs/improved-controller.md
    k_p: Any = (2.137066, 2.4, 6.88)  # slot position gain along (n, b, z) [1/s^2]
    k_d: Any = (3.759663, 2.42, 4.4)  # slot velocity gain [1/s]
    k_i: Any = (0.450340, 0.72, 3.2)  # slot integral gain [1/s^3]
    # swing-rate gain: suspension acceleration per relative load velocity across the plane [1/s]. It
    # may be negative: at a fixed CoG the swing-rate gain is k_swing + (m_l/M) k_d along n, since
    # the slot's velocity term moves the suspension with the swing too (analysis/placement.py place_sdc_gains)
    k_swing: float = -1.352174
    k_swing_p: float = 1.509930  # swing-position gain [1/s^2]
    integral_limit: float = 2.0  # bound on |integral term| (acceleration units) [m/s^2]
    lead: float = 1.0  # fraction of the quasi-static swing lead fed forward [-], 0..1
    acc_max: Any = (0.3, 2.0, 0.5)  # reference governor: acceleration budget along (n, b, z) [m/s^2]; inf = none
    vel_max: Any = (2.0, 4.0, 1.0)  # reference governor: speed budget along (n, b, z) [m/s]; inf = none
    jerk_max: Any = (1.0, 4.0, 2.0)  # reference governor: jerk budget along (n, b, z) [m/s^3]; inf = none
    gov_k_p: float = 0.8  # reference governor: position gain near the target [1/s]
    gov_k_v: float = 3.2  # reference governor: velocity gain [1/s]
    predict: bool = True  # predict the link-delayed states forward by link.delay with their velocities

    def __post_init__(self):
        for nm in ("k_p", "k_d"):
            v = _vec(self, nm, 3)
            if np.any(v <= 0):
                raise ScenarioError(f"sdc.{nm}", v.tolist(), "gains must be positive")
        v = _vec(self, "k_i", 3)
        if np.any(v < 0):
            raise ScenarioError("sdc.k_i", v.tolist(), "gains must be non-negative")
        _num(self, "k_swing")
        _num(self, "k_swing_p")
        _num(self, "integral_limit", nonneg=True)
        _num(self, "lead", nonneg=True, hi=1.0)
        for nm in ("acc_max", "vel_max", "jerk_max"):
            raw = getattr(self, nm)
            try:
                arr = np.array(raw, dtype=float).reshape(-1)
            except (TypeError, ValueError, OverflowError):
                raise ScenarioError(f"sdc.{nm}", raw, "expected 3 numbers") from None
            if arr.size == 1:
                arr = np.full(3, float(arr[0]))
            if arr.size != 3 or np.any(np.isnan(arr)) or np.any(arr <= 0):
                raise ScenarioError(f"sdc.{nm}", raw, "expected 3 positive numbers (inf: no limit on that axis)")
            arr.setflags(write=False)
            _set(self, nm, arr)
        _num(self, "gov_k_p", positive=True)
        _num(self, "gov_k_v", positive=True)
        need = 0.5 * self.gov_k_v * self.acc_max
        if np.any(self.jerk_max < need):
            k = int(np.argmax(self.jerk_max < need))
            raise ScenarioError("sdc.jerk_max", self.jerk_max.tolist(),
                                f"component {k} must be at least gov_k_v acc_max / 2 = {need[k]:g} m/s^3, or the "
                                "governor's braking limit-cycles against its jerk limit")
        if self.gov_k_v < 2.0 * self.gov_k_p:
            raise ScenarioError("sdc.gov_k_v", self.gov_k_v,
                                f"must be at least 2 gov_k_p = {2 * self.gov_k_p:g} 1/s, or the governor "
                                "overshoots its target (damping below 0.7)")
        if not isinstance(self.predict, (bool, np.bool_)):
            raise ScenarioError("sdc.predict", self.predict, "expected true or false")


@dataclass(frozen=True)
class ObserverGains:
    """The disturbance observer of "sdc-dob" (control/improved.py): the SDC's law, flown with the
    gains of ``[sdc]``, plus each vehicle's estimate of the external force on it and its share of
    the load, from its own momentum and its own thrust command, cancelled in its command.

    Not in the paper (docs/improved-controller.md, "Disturbance rejection on one reference").
    ``bandwidth`` λ acts along the formation frame (n, b, e_z) as the SDC's vector gains do: the
    estimate follows the true force as a first-order lag λ/(s + λ); 0 leaves that axis unobserved.
    """

    # default across the plane only: there the cables do not stretch to first order, so a
    # vehicle's share of the momentum changes with the external force and its own command alone
    # (docs/improved-controller.md); in the plane and vertically the stiff cables' internal forces
    # would enter the estimate
    bandwidth: Any = (2.0, 0.0, 0.0)  # the share observer's λ along (n, b, z) [rad/s]
    load_bandwidth: float = 8.0  # the load observer's λ_l (across the plane) [rad/s]; 0: none
    # the flight stack's lag from commanded to delivered thrust, first order (analysis/linear.py
    # default_actuator_lag: 0.05 s in TC1 and TC2): the share observer models it
    command_lag: float = 0.05  # [s]
    # β: the fraction of the lead (h/g) ŵ_l/m_l that would hold the load against its estimated force [-].
    # Below 1: each vehicle reads the load's pull relative to itself, so in the formation's twist
    # (the vehicles displaced oppositely across the plane, the load at rest) it sees a force that
    # is not there, and β = 1 would leave that mode no stiffness (a zero eigenvalue of the loop)
    load_lead: float = 0.6

    def __post_init__(self):
        v = _vec(self, "bandwidth", 3)
        if np.any(v < 0):
            raise ScenarioError("dob.bandwidth", v.tolist(), "bandwidths must be non-negative (0: that axis unobserved)")
        _num(self, "load_bandwidth", nonneg=True)
        _num(self, "load_lead", nonneg=True, hi=1.0)
        _num(self, "command_lag", positive=True)
