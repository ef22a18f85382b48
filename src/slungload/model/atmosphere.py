"""International Standard Atmosphere, troposphere (ISO 2533 / U.S. Standard Atmosphere 1976).

The paper (Section 3.1) lets air properties vary with altitude by the ISA model; the rotor
thrust and torque scale with the density returned here. Altitude above mean sea level is
``h = field_elevation - z_NED`` (NED z points down). The ISA layers are defined in
geopotential altitude H; a geometric height h is converted by H = r0 h / (r0 + h) with the
standard's Earth radius r0 = 6356.766 km (a 16 m difference at 10 km, 0.035 mm at 15 m).

Troposphere (H < 11 km):
    T = T0 - L H,  p = p0 (T / T0)^(g0 / (R L)),  rho = p / (R T),  a = sqrt(gamma R T).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from slungload.scenario.spec import G0, AtmosphereParams

T0 = 288.15  # sea-level temperature [K]
P0 = 101325.0  # sea-level pressure [Pa]
LAPSE = 0.0065  # troposphere lapse rate [K/m]
R_AIR = 287.05287  # specific gas constant of dry air, R*/M of the standard [J/(kg K)]
GAMMA_AIR = 1.4  # ratio of specific heats [-]
R_EARTH = 6356766.0  # Earth radius used by the standard for geopotential altitude [m]
PRESSURE_EXPONENT = G0 / (R_AIR * LAPSE)  # 5.25588 [-]
H_MIN = -5000.0  # lowest tabulated altitude of the standard [m]
H_MAX = 11000.0  # tropopause [m]; above it the troposphere formulas do not hold


def geopotential_altitude(h):
    """Geopotential altitude H [m] of a geometric height h [m] (scalar or array)."""
    h = np.asarray(h, dtype=float)
    return R_EARTH * h / (R_EARTH + h)


def isa(h):
    """ISA troposphere state at geometric altitude h above mean sea level.

    Parameters
    ----------
    h : float or ndarray  [m]  geometric altitude, -5000 <= h <= 11000

    Returns
    -------
    T : float or ndarray  [K]  temperature
    p : float or ndarray  [Pa]  pressure
    rho : float or ndarray  [kg/m^3]  density
    a : float or ndarray  [m/s]  speed of sound
    """
    h_arr = np.asarray(h, dtype=float)
    if not np.all(np.isfinite(h_arr)):
        raise ValueError(f"h = {h!r}: altitude must be finite")
    if np.any(h_arr < H_MIN) or np.any(h_arr > H_MAX):
        raise ValueError(f"h = {h!r}: the ISA troposphere model holds for {H_MIN:g} <= h <= {H_MAX:g} m")
    H = geopotential_altitude(h_arr)
    T = T0 - LAPSE * H
    p = P0 * (T / T0) ** PRESSURE_EXPONENT
    rho = p / (R_AIR * T)
    a = np.sqrt(GAMMA_AIR * R_AIR * T)
    if h_arr.ndim == 0:
        return float(T), float(p), float(rho), float(a)
    return T, p, rho, a


@njit(cache=True)
def isa_density(h):
    """ISA troposphere density [kg/m^3] at geometric altitude h [m], for numba kernels.

    Hot-path variant of :func:`isa`: it cannot raise, so h is clamped to the model's range
    [-5000, 11000] m (a vehicle outside that range has left the scenario long before).
    """
    hc = min(max(h, H_MIN), H_MAX)
    H = R_EARTH * hc / (R_EARTH + hc)
    T = T0 - LAPSE * H
    p = P0 * (T / T0) ** PRESSURE_EXPONENT
    return p / (R_AIR * T)


@njit(cache=True)
def density_at(z_ned, field_elevation, use_isa, rho_const):
    """Air density [kg/m^3] at NED height z_ned [m] for numba kernels.

    ``use_isa`` False gives the constant ``rho_const`` (AtmosphereParams.use_isa).
    """
    if use_isa:
        return isa_density(field_elevation - z_ned)
    return rho_const


def air_density(z_ned, atmosphere: AtmosphereParams):
    """Air density [kg/m^3] at NED height z_ned [m] (scalar or array) for a scenario's atmosphere."""
    if not atmosphere.use_isa:
        rho = np.full(np.shape(z_ned), atmosphere.rho_const)
        return float(rho) if rho.ndim == 0 else rho
    return isa(atmosphere.field_elevation - np.asarray(z_ned, dtype=float))[2]


def isa_altitude_of_density(rho):
    """Geometric altitude [m] at which the ISA troposphere has density rho [kg/m^3].

    Inverse of the density law, used to place the paper's reference density rho_ref = 1.1229
    kg/m^3 (about 897 m).
    """
    rho = float(rho)
    rho_lo = isa(H_MAX)[2]
    rho_hi = isa(H_MIN)[2]
    if not rho_lo <= rho <= rho_hi:
        raise ValueError(f"rho = {rho!r}: outside the ISA troposphere range [{rho_lo:.4f}, {rho_hi:.4f}] kg/m^3")
    # rho = rho0 (T/T0)^(n - 1): invert for T, then H, then h.
    rho0 = P0 / (R_AIR * T0)
    T = T0 * (rho / rho0) ** (1.0 / (PRESSURE_EXPONENT - 1.0))
    H = (T0 - T) / LAPSE
    return float(R_EARTH * H / (R_EARTH - H))


__all__ = [
    "isa",
    "isa_density",
    "density_at",
    "air_density",
    "geopotential_altitude",
    "isa_altitude_of_density",
    "T0",
    "P0",
    "LAPSE",
    "R_AIR",
    "GAMMA_AIR",
    "R_EARTH",
]
