"""Thrust curve of the plant's own rotors, measured on a simulated thrust stand (Assumption 1).

The paper's inner loop inverts its control model ``T_j = gamma kT_j Omega_j^2`` (Section 3.1),
but the hi-fi plant's rotors are blade-element rotors in coaxial pairs (``model/rotor.py``).
At the tc1 hover the two disagree by -1.56 % on the pair's thrust, the small difference of two
large effects: the isolated BEMT rotor makes +6.3 % (upper) and +40 % (lower) more thrust than
kT_up, kT_down at the same speed (+20.9 % for the pair), and the coaxial wake (the lower rotor
in the upper's wake, the upper in part of the lower's) takes 18.6 % of the isolated pair's
thrust away (kT_up, kT_down are coaxial values: the upper rotor ends 4.2 % under kT_up, the
lower 1.9 % over kT_down). So an inner loop that inverts kT delivers the commanded force
1.56 % short (``python benchmarks/force_tracking.py`` prints the decomposition).

The stand: one coaxial pair (upper + lower rotor of the scenario, the plant's interference
coefficients) at rest in still air (hover inflow) at the density the flight stack assumes
(``gamma rho_ref``), both rotors at the same speed Omega, swept over
[omega_min, omega_max]. Both rotors of a shaft line run at one speed because the allocation's
weighted pseudo-inverse gives them the same output for thrust, roll and pitch (their columns
differ only in the yaw entry, ``control/allocation.py``); the stand therefore measures the
pair on the line the allocator flies it on, and the pair's thrust is what the mix asks of the
shaft line (both hubs have the same x, y, so the pair's roll and pitch moments follow its
thrust). Only the yaw differential (upper and lower at slightly different speeds) leaves the
stand's line; the yaw rate loop's integrator takes that.

Model fitted: ``T_pair = k_pair Omega^2``. In axial hover the BEMT inflow ratio
``lambda = v / (Omega R)`` of each rotor, and with it C_T and the tip-loss factor, do not depend
on Omega (the residual of rotor.py is homogeneous of degree 2 in (v, Omega R) at V = 0, and the
lower rotor's extra inflow ``k v_upper`` scales the same way), so the stand's curve is exactly
quadratic; the fit's residual (a few 1e-12 of the thrust, the inflow solver's tolerance)
checks that. Normalised: ``kappa = k_pair / (gamma (kT_up + kT_down))``, the pair's thrust over
the kT model's at the same speed (0.9844 for tc1 at 15 m); the flight stack keeps PX4's units
(output ``u_j = T_j / T_max,j`` with ``T_max,j = gamma kT_j Omega_max^2``, ``allocation.py``) and
inverts the stand's curve instead of kT: ``Omega_j = Omega_max sqrt(u_j / kappa)``, at most
Omega_max.

Computed once per (rotor, layout, motor, density) and cached (:func:`stand_curve`); never in
the loop. With ``sim.rotor_model = "quadratic"`` the plant's rotors are the kT model and the
stand gives kappa = 1 exactly (:func:`stand_curve` of the quadratic model).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from slungload.model.hifi import coaxial_partners
from slungload.model.rotor import pack_rotor, rotor_forces
from slungload.scenario.spec import RotorParams, Scenario, ScenarioError

N_STAND_POINTS = 40  # speeds on the stand, uniform in Omega over [omega_min, omega_max]


@dataclass(frozen=True)
class ThrustCurve:
    """One coaxial pair's hover thrust curve ``T_pair = k_pair Omega^2`` from the stand.

    Attributes
    ----------
    rotor_model : str  'bemt' or 'quadratic', the plant rotors it was measured on
    density_ratio : float  gamma = rho / rho_ref of the stand
    omega : ndarray, shape (n,)  [rad/s]  stand speeds
    thrust_upper, thrust_lower : ndarray, shape (n,)  [N]  each rotor's thrust on the stand
    k_pair : float  [N/(rad/s)^2]  least-squares coefficient of the pair's thrust
    kappa : float  [-]  k_pair / (gamma (kT_up + kT_down)): stand over the kT model
    kappa_upper, kappa_lower : float  [-]  each rotor's thrust over gamma kT_j Omega^2 (at the stand's
        top speed; for the decomposition in docs/flight-stack.md)
    residual : float  [-]  max |T_pair - k_pair Omega^2| / T_pair over the stand
    omega_max : float  [rad/s]
    """

    rotor_model: str
    density_ratio: float
    omega: np.ndarray
    thrust_upper: np.ndarray
    thrust_lower: np.ndarray
    k_pair: float
    kappa: float
    kappa_upper: float
    kappa_lower: float
    residual: float
    omega_max: float

    def omega_of_output(self, u: np.ndarray) -> np.ndarray:
        """Rotor speeds [rad/s] for outputs u_j in [0, 1]: ``min(Omega_max sqrt(u_j / kappa), Omega_max)``."""
        return np.minimum(self.omega_max * np.sqrt(np.clip(u, 0.0, 1.0) / self.kappa), self.omega_max)

    def output_of_omega(self, omega: np.ndarray) -> np.ndarray:
        """Normalised thrust u_j the stand's curve gives at rotor speeds omega: ``kappa (Omega / Omega_max)^2``."""
        return self.kappa * (np.asarray(omega, dtype=float) / self.omega_max) ** 2


def thrust_stand(rotor: RotorParams, density_ratio: float, omega) -> tuple[np.ndarray, np.ndarray]:
    """Thrust [N] of an upper and a lower ``rotor`` as one coaxial pair at rest in still air.

    Parameters
    ----------
    rotor : RotorParams  the plant's rotor (its coaxial interference coefficients included)
    density_ratio : float  gamma; the stand's air density is gamma rho_ref
    omega : array_like, shape (n,)  [rad/s]  common speed of both rotors

    Returns
    -------
    thrust_upper, thrust_lower : ndarray, shape (n,)  [N]
    """
    pr = pack_rotor(rotor)
    rho = density_ratio * rotor.rho_ref
    upper = np.array([1.0, 0.0])
    partner = np.array([1, 0], dtype=np.int64)
    om = np.asarray(omega, dtype=float)
    Tu, Tl = np.empty(om.size), np.empty(om.size)
    for k, w in enumerate(om):
        T, _, _, n_fail = rotor_forces(np.array([w, w]), np.zeros((2, 3)), rho, pr, upper, partner,
                                       np.full(2, np.nan))
        if n_fail:
            raise RuntimeError(f"thrust stand: the inflow solve failed at Omega = {w} rad/s")
        Tu[k], Tl[k] = T
    return Tu, Tl


def stand_curve(scenario: Scenario, density_ratio: float, rotor_model: str = "bemt") -> ThrustCurve:
    """The stand's thrust curve for ``scenario``'s rotors at ``density_ratio`` (cached per rotor,
    motor, density and rotor model: built once, however many stacks and runs ask)."""
    if rotor_model not in ("bemt", "quadratic"):
        raise ScenarioError("rotor_model", rotor_model, "must be one of ['bemt', 'quadratic']")
    if not (math.isfinite(density_ratio) and density_ratio > 0):
        raise ScenarioError("density_ratio", density_ratio, "must be a positive number")
    lay = scenario.rotor_layout
    up = np.asarray(lay.upper) > 0.5
    if not np.all(coaxial_partners(lay) >= 0) or int(up.sum()) * 2 != up.size:
        raise ScenarioError("rotor_layout.upper", np.asarray(lay.upper).tolist(),
                            "the thrust stand calibrates coaxial pairs: every rotor needs a partner")
    return _stand_curve(scenario.rotor, float(scenario.motor.omega_max), float(density_ratio), rotor_model)


@functools.lru_cache(maxsize=32)
def _stand_curve(ro: RotorParams, omega_max: float, density_ratio: float, rotor_model: str) -> ThrustCurve:
    omega = np.linspace(max(ro.omega_min, 0.05 * omega_max), omega_max, N_STAND_POINTS)
    if rotor_model == "bemt":
        Tu, Tl = thrust_stand(ro, density_ratio, omega)
    else:  # the plant flies the control model itself: the stand measures kT
        Tu, Tl = density_ratio * ro.kT_up * omega**2, density_ratio * ro.kT_down * omega**2
    Tp = Tu + Tl
    w2 = omega**2
    kt_pair = density_ratio * (ro.kT_up + ro.kT_down)
    # least squares of T = k Omega^2; the quadratic plant is the kT model, kappa = 1 exactly
    k_pair = float(np.dot(Tp, w2) / np.dot(w2, w2)) if rotor_model == "bemt" else kt_pair
    for a in (omega, Tu, Tl):
        a.setflags(write=False)
    return ThrustCurve(rotor_model=rotor_model, density_ratio=density_ratio, omega=omega, thrust_upper=Tu,
                       thrust_lower=Tl, k_pair=k_pair, kappa=k_pair / kt_pair,
                       kappa_upper=float(Tu[-1] / (density_ratio * ro.kT_up * w2[-1])),
                       kappa_lower=float(Tl[-1] / (density_ratio * ro.kT_down * w2[-1])),
                       residual=float(np.max(np.abs(Tp - k_pair * w2) / Tp)), omega_max=omega_max)
