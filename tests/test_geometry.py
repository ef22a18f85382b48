"""Lemma 1: quartic (25)-(26), loaded length, offsets, cable vectors and trim (Appendix A)."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from slungload import load_scenario
from slungload.model.geometry import (initial_load_position, quartic_coefficients, quartic_residual,
                                      solve_trim, trim_for)
from slungload.scenario.spec import G0, ScenarioError


def test_tc1_matches_paper_printed_digits():
    tr = trim_for(load_scenario("tc1"))
    p = tr.coefficients
    # Section 3.3 prints magnitudes; docs/design-model.md restores the signs (+ - + + - from p4 down).
    np.testing.assert_allclose(np.abs(p), [1.69e14, 3.38e13, 5.07e12, 1.352e12, 6.76e10], rtol=5e-3)
    assert np.sign(p).tolist() == [-1, 1, 1, -1, 1]
    real = np.sort(tr.roots[np.abs(tr.roots.imag) < 1e-9].real)
    assert len(real) == 4 and (real > 0).sum() == 3 and (real < 0).sum() == 1
    assert round(tr.L_bar, 4) == 10.0044
    assert round(tr.delta_L, 4) == 0.0044
    np.testing.assert_allclose(np.round(tr.d_bar[:, 2], 4), [-3.6105, -3.6105])
    np.testing.assert_allclose(np.round(tr.c_bar, 4), [[0, 5, 8.6653], [0, -5, 8.6653]])
    np.testing.assert_allclose(np.round(tr.u_bar, 2), [[0, -282.93, -1176.80], [0, 282.93, -1176.80]])
    np.testing.assert_allclose(np.round(np.abs(tr.euler[:, 0]), 4), [0.2359, 0.2359])
    unit = tr.c_bar / np.linalg.norm(tr.c_bar, axis=1, keepdims=True)
    np.testing.assert_allclose(np.round(np.abs(unit), 4), [[0, 0.4998, 0.8662]] * 2)


def test_tc1_initial_state_matches_paper():
    sc = load_scenario("tc1")
    rl = initial_load_position(sc)
    np.testing.assert_allclose(np.round(rl, 4), [0, 0, -6.3347])
    cog = (70 * sc.initial.r_vehicles.sum(axis=0) + 100 * rl) / 240
    np.testing.assert_allclose(np.round(cog, 4), [0, 0, -11.3895])


params = st.fixed_dictionaries({
    "K": st.floats(1e3, 1e6), "L": st.floats(1.0, 30.0), "frac": st.floats(0.05, 0.95),
    "ang": st.floats(0, 2 * np.pi), "m": st.floats(1.0, 200.0), "ml": st.floats(0.5, 500.0),
})


@settings(max_examples=150, deadline=None)
@given(params)
def test_lemma1_residuals_and_identities(q):
    a_norm = q["frac"] * 2 * q["L"]
    a = a_norm * np.array([np.cos(q["ang"]), np.sin(q["ang"]), 0.0])
    tr = solve_trim(q["K"], q["L"], a, q["m"], q["ml"])
    m, ml, K, L = q["m"], q["ml"], q["K"], q["L"]
    M = 2 * m + ml
    # (25) holds at L̄ to rounding of its largest term, and L̄ is the largest root above L
    scale = np.sum(np.abs(tr.coefficients) * tr.L_bar ** np.arange(5))
    assert abs(quartic_residual(tr.L_bar, K, L, a_norm, ml)) <= 1e-12 * scale
    assert tr.L_bar > L
    real = tr.roots[np.abs(tr.roots.imag) < 1e-6 * np.abs(tr.roots)].real
    assert abs(tr.L_bar - real.max()) <= 1e-6 * tr.L_bar  # the companion matrix's largest root
    # loaded cables have length L̄
    np.testing.assert_allclose(np.linalg.norm(tr.c_bar, axis=1), tr.L_bar, rtol=1e-10)
    # m_l c̄_i = -Σ d̄_i
    Sigma = np.diag([ml, ml, M])
    for i in range(2):
        np.testing.assert_allclose(ml * tr.c_bar[i], -Sigma @ tr.d_bar[i], atol=1e-9 * M * L)
    # the load at trim is in equilibrium: m_l g = Σ K(|c̄_i| - L) ĉ_i
    f = sum(K * (np.linalg.norm(c) - L) * c / np.linalg.norm(c) for c in tr.c_bar)
    np.testing.assert_allclose(f, [0, 0, ml * G0], atol=1e-7 * ml * G0)
    # each vehicle at trim is in equilibrium: ū_i + m g + f̄_li = 0
    for i in range(2):
        c = tr.c_bar[i]
        fli = K * (np.linalg.norm(c) - L) * c / np.linalg.norm(c)
        np.testing.assert_allclose(tr.u_bar[i] + [0, 0, m * G0] + fli, 0.0, atol=1e-7 * M * G0)
    # the CoG lies on P_r: m d̄_1 + m d̄_2 + m_l (d̄_1 + c̄_1) = 0
    np.testing.assert_allclose(m * tr.d_bar.sum(0) + ml * (tr.d_bar[0] + tr.c_bar[0]), 0, atol=1e-9 * M * L)
    # the trim attitude points the thrust axis along ū
    for i in range(2):
        roll, pitch, _ = tr.euler[i]
        zb = np.array([np.cos(roll) * np.sin(pitch), -np.sin(roll), np.cos(roll) * np.cos(pitch)])
        np.testing.assert_allclose(-zb * np.linalg.norm(tr.u_bar[i]), tr.u_bar[i], atol=1e-9 * M * G0)


def test_coefficients_expand_the_quartic():
    K, L, a, ml = 5e4, 7.0, 6.0, 40.0
    p = quartic_coefficients(K, L, a, ml)
    for x in (0.3, 4.0, 7.5, 11.0):
        assert np.isclose(np.polyval(p[::-1], x), quartic_residual(x, K, L, a, ml), rtol=1e-12)


def test_bad_distance_refused():
    with pytest.raises(ScenarioError, match="formation.a"):
        solve_trim(1e5, 10.0, [0, 20.0, 0], 70, 100)
    with pytest.raises(ScenarioError, match="2L"):
        load_scenario("tc1", **{"formation.a": [0.0, 21.0, 0.0]})
