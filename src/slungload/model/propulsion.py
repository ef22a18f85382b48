"""Propulsion chain: rotor-speed command -> SBUS counts -> ESC/motor lag -> shaft speed.

Section 3.1 of the paper: every motor command is clipped to the SBUS throttle window,
202 counts (zero throttle, no thrust) to 1802 counts (full throttle), and each ESC +
brushless motor is a first-order lag with tau_em = 0.05 s from the saturated rotor-speed
command to the shaft speed.

Throttle-to-speed map (not in the paper; chosen here): linear in shaft speed,
    u = (s - sbus_min) / (sbus_max - sbus_min),   Omega_cmd = u * omega_max,
so a commanded speed maps to s = sbus_min + (sbus_max - sbus_min) Omega / omega_max,
rounded to a whole count (SBUS carries integers) and clipped to the window. With the
shipped omega_max = 400 rad/s one count is 0.25 rad/s, i.e. 0.2 % of hover thrust at
240 rad/s. A speed-governing ESC makes the map linear in Omega; the thrust curve is then
quadratic in u, which is what the quadratic control model T = kT Omega^2 assumes.

Shaft power P = Q Omega (paper, E_prop integrand, no friction torque).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from slungload.scenario.spec import MotorParams


@njit(cache=True)
def sbus_counts(omega_cmd, sbus_min, sbus_max, omega_max):
    """SBUS counts for a commanded shaft speed: whole numbers clipped to [sbus_min, sbus_max].

    Parameters
    ----------
    omega_cmd : float or ndarray  [rad/s]  commanded rotor speed (any value; clipped)
    sbus_min, sbus_max : float  [counts]  zero and full throttle (202, 1802)
    omega_max : float  [rad/s]  shaft speed at full throttle

    Returns
    -------
    counts : float or ndarray  [counts]  float64 holding whole numbers (round half up)
    """
    raw = sbus_min + (sbus_max - sbus_min) * omega_cmd / omega_max
    return np.minimum(np.maximum(np.floor(raw + 0.5), sbus_min), sbus_max)


@njit(cache=True)
def omega_from_counts(counts, sbus_min, sbus_max, omega_max):
    """Shaft-speed command [rad/s] of SBUS counts: u = clip((s - min)/(max - min), 0, 1), u omega_max."""
    u = np.minimum(np.maximum((counts - sbus_min) / (sbus_max - sbus_min), 0.0), 1.0)
    return u * omega_max


@njit(cache=True)
def saturated_speed_command(omega_cmd, sbus_min, sbus_max, omega_max):
    """The speed the ESC actually receives: omega_cmd through the quantised, clipped SBUS link."""
    return omega_from_counts(sbus_counts(omega_cmd, sbus_min, sbus_max, omega_max),
                             sbus_min, sbus_max, omega_max)


@njit(cache=True)
def motor_derivative(omega, omega_cmd_saturated, tau):
    """First-order ESC/motor lag: dOmega/dt = (Omega_cmd - Omega) / tau_em  [rad/s^2]."""
    return (omega_cmd_saturated - omega) / tau


@njit(cache=True)
def shaft_power(Q, omega):
    """Shaft power P = Q Omega [W] (torque Q [N m] opposing the rotation, Omega [rad/s])."""
    return Q * omega


def motor_command(omega_cmd, motor: MotorParams):
    """Counts and saturated speed command for an array of rotor-speed commands.

    Parameters
    ----------
    omega_cmd : ndarray, shape (n,)  [rad/s]
    motor : MotorParams

    Returns
    -------
    counts : ndarray, shape (n,), int64  [counts]
    omega_cmd_saturated : ndarray, shape (n,)  [rad/s]
    """
    w = np.asarray(omega_cmd, dtype=float)
    if not np.all(np.isfinite(w)):
        raise ValueError(f"omega_cmd = {omega_cmd!r}: rotor-speed commands must be finite")
    s = sbus_counts(w, float(motor.sbus_min), float(motor.sbus_max), motor.omega_max)
    return s.astype(np.int64), omega_from_counts(s, float(motor.sbus_min), float(motor.sbus_max), motor.omega_max)


__all__ = [
    "sbus_counts",
    "omega_from_counts",
    "saturated_speed_command",
    "motor_derivative",
    "shaft_power",
    "motor_command",
]
