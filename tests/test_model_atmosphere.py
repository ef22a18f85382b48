"""ISA troposphere against the standard's own tables, and the numba variant against numpy."""
import numpy as np
import pytest

from slungload.model.atmosphere import (
    air_density,
    density_at,
    geopotential_altitude,
    isa,
    isa_altitude_of_density,
    isa_density,
)
from slungload.scenario.spec import AtmosphereParams

# U.S. Standard Atmosphere, 1976 (NOAA-S/T 76-1562), Table I, geometric altitude, metric units;
# identical to ISO 2533 / ICAO Doc 7488 below 32 km. Five significant figures as printed.
#   h [m], T [K], p [Pa], rho [kg/m^3], a [m/s]
US76_TABLE_I = [
    (0.0, 288.150, 1.01325e5, 1.2250, 340.29),
    (1000.0, 281.651, 8.9876e4, 1.1117, 336.43),
    (2000.0, 275.154, 7.9501e4, 1.0066, 332.53),
    (5000.0, 255.676, 5.4048e4, 7.3643e-1, 320.55),
    (10000.0, 223.252, 2.6500e4, 4.1351e-1, 299.53),
]


@pytest.mark.parametrize("h, T_tab, p_tab, rho_tab, a_tab", US76_TABLE_I)
def test_isa_matches_standard_table(h, T_tab, p_tab, rho_tab, a_tab):
    T, p, rho, a = isa(h)
    # The table is rounded to 5 significant figures: half a unit in the last place.
    assert T == pytest.approx(T_tab, abs=6e-4)
    assert p == pytest.approx(p_tab, rel=6e-5)
    assert rho == pytest.approx(rho_tab, rel=6e-5)
    assert a == pytest.approx(a_tab, abs=6e-3)


def test_geometric_to_geopotential_matters_at_10_km():
    # Guards against dropping the conversion: at 10 km geometric, H = 9984.3 m and using h as H
    # would give T = 223.15 K instead of the tabulated 223.252 K.
    assert geopotential_altitude(10000.0) == pytest.approx(9984.29, abs=0.01)
    assert isa(10000.0)[0] - (288.15 - 0.0065 * 10000.0) == pytest.approx(0.102, abs=1e-3)


def test_isa_is_vectorised_and_consistent():
    h = np.linspace(-500.0, 11000.0, 101)
    T, p, rho, a = isa(h)
    assert T.shape == p.shape == rho.shape == a.shape == h.shape
    np.testing.assert_allclose(p, rho * 287.05287 * T, rtol=1e-14)  # ideal gas
    np.testing.assert_allclose(a, np.sqrt(1.4 * 287.05287 * T), rtol=1e-14)
    assert np.all(np.diff(rho) < 0) and np.all(np.diff(p) < 0)


def test_hydrostatic_balance():
    # dp/dH = -rho g0 in geopotential altitude (the law the standard integrates).
    h = np.array([15.0, 900.0, 3000.0, 8000.0])
    dh = 0.5
    H = geopotential_altitude(h)
    dH = geopotential_altitude(h + dh) - geopotential_altitude(h - dh)
    dp = isa(h + dh)[1] - isa(h - dh)[1]
    np.testing.assert_allclose(dp / dH, -isa(h)[2] * 9.80665, rtol=1e-7)
    assert np.all(H < h)


def test_numba_density_equals_numpy():
    for h in (-4000.0, 0.0, 15.0, 897.4, 4321.0, 10999.0):
        assert isa_density(h) == pytest.approx(isa(h)[2], rel=1e-14)


def test_numba_density_clamps_outside_model_range():
    assert isa_density(25000.0) == pytest.approx(isa(11000.0)[2], rel=1e-14)
    assert isa_density(-9000.0) == pytest.approx(isa(-5000.0)[2], rel=1e-14)


def test_isa_refuses_out_of_range_and_nan():
    with pytest.raises(ValueError, match="troposphere"):
        isa(12000.0)
    with pytest.raises(ValueError, match="finite"):
        isa(np.nan)


def test_paper_reference_density_altitude():
    # rho_ref = 1.1229 kg/m^3 of the paper's kT, kQ sits at about 897 m ISA (hifi-model.md).
    assert isa_altitude_of_density(1.1229) == pytest.approx(897.4, abs=0.5)
    assert isa(isa_altitude_of_density(1.1229))[2] == pytest.approx(1.1229, rel=1e-12)


def test_density_from_ned_height_and_field_elevation():
    # h = field_elevation - z_NED: z = -15 m above a 500 m field is 515 m MSL.
    atm = AtmosphereParams(field_elevation=500.0)
    assert air_density(-15.0, atm) == pytest.approx(isa(515.0)[2], rel=1e-14)
    assert density_at(-15.0, 500.0, True, 1.0) == pytest.approx(isa(515.0)[2], rel=1e-14)
    const = AtmosphereParams(use_isa=False, rho_const=1.1)
    assert air_density(-15.0, const) == 1.1
    assert density_at(-15.0, 0.0, False, 1.1) == 1.1
