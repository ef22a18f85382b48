"""SBUS command chain and the first-order ESC/motor lag (paper Section 3.1)."""
import numpy as np
import pytest

from slungload import load_scenario
from slungload.model.propulsion import (
    motor_command,
    motor_derivative,
    omega_from_counts,
    saturated_speed_command,
    sbus_counts,
    shaft_power,
)

MOTOR = load_scenario("tc1").motor
SMIN, SMAX, WMAX, TAU = float(MOTOR.sbus_min), float(MOTOR.sbus_max), MOTOR.omega_max, MOTOR.tau


def _rk4_step(omega, cmd, dt):
    k1 = motor_derivative(omega, cmd, TAU)
    k2 = motor_derivative(omega + 0.5 * dt * k1, cmd, TAU)
    k3 = motor_derivative(omega + 0.5 * dt * k2, cmd, TAU)
    k4 = motor_derivative(omega + dt * k3, cmd, TAU)
    return omega + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_paper_values():
    assert (MOTOR.sbus_min, MOTOR.sbus_max, MOTOR.tau) == (202, 1802, 0.05)


def test_step_response_reaches_63_percent_at_tau():
    # Exact solution Omega(t) = Omega_c (1 - exp(-t/tau)); RK4 at 200 Hz (dt = 0.005 s) has a
    # per-step error ~ (dt/tau)^5/120 = 8e-8 relative, so 10 steps match to 1e-6.
    cmd = saturated_speed_command(240.0, SMIN, SMAX, WMAX)
    dt = 0.005
    n = int(round(TAU / dt))
    omega = 0.0
    for _ in range(n):
        omega = _rk4_step(omega, cmd, dt)
    exact = cmd * (1.0 - np.exp(-1.0))
    assert omega / cmd == pytest.approx(0.632120558, abs=1e-6)
    assert omega == pytest.approx(exact, rel=1e-6)
    # Whole response over 1 s against the exact exponential.
    omega = 0.0
    for k in range(1, 201):
        omega = _rk4_step(omega, cmd, dt)
        assert omega == pytest.approx(cmd * (1.0 - np.exp(-k * dt / TAU)), abs=1e-4)


def test_sbus_clipping_at_both_ends():
    w = np.array([-50.0, 0.0, WMAX, 2 * WMAX, 1e9])
    s = sbus_counts(w, SMIN, SMAX, WMAX)
    np.testing.assert_array_equal(s, [202, 202, 1802, 1802, 1802])
    np.testing.assert_array_equal(omega_from_counts(np.array([0.0, 202.0, 1802.0, 2047.0]), SMIN, SMAX, WMAX),
                                  [0.0, 0.0, WMAX, WMAX])


def test_counts_are_whole_numbers_and_quantise_speed():
    rng = np.random.default_rng(7)
    w = rng.uniform(0.0, WMAX, 1000)
    s = sbus_counts(w, SMIN, SMAX, WMAX)
    np.testing.assert_array_equal(s, np.round(s))
    step = WMAX / (SMAX - SMIN)  # one count [rad/s]
    w_sat = omega_from_counts(s, SMIN, SMAX, WMAX)
    # Round-to-nearest: the received speed is within half a count of the command.
    assert np.max(np.abs(w_sat - w)) <= 0.5 * step + 1e-12
    np.testing.assert_allclose(np.round(w_sat / step), w_sat / step, atol=1e-9)


def test_round_trip_counts_to_omega_to_counts():
    s = np.arange(SMIN, SMAX + 1.0)
    np.testing.assert_array_equal(sbus_counts(omega_from_counts(s, SMIN, SMAX, WMAX), SMIN, SMAX, WMAX), s)


def test_linear_map_and_hover_count():
    # Linear in Omega: half-way speed is half-way in counts; hover 240.2 rad/s -> 1163 counts.
    assert sbus_counts(WMAX / 2, SMIN, SMAX, WMAX) == (SMIN + SMAX) / 2
    assert sbus_counts(240.2, SMIN, SMAX, WMAX) == 1163.0
    assert saturated_speed_command(240.2, SMIN, SMAX, WMAX) == pytest.approx(240.25)


def test_scalar_and_array_paths_agree():
    w = np.array([12.3, 99.9, 240.2, 399.9])
    np.testing.assert_array_equal(sbus_counts(w, SMIN, SMAX, WMAX),
                                  [sbus_counts(x, SMIN, SMAX, WMAX) for x in w])
    counts, w_sat = motor_command(w, MOTOR)
    assert counts.dtype == np.int64
    np.testing.assert_array_equal(w_sat, omega_from_counts(counts.astype(float), SMIN, SMAX, WMAX))


def test_motor_command_refuses_nan():
    with pytest.raises(ValueError, match="omega_cmd"):
        motor_command([np.nan], MOTOR)


def test_shaft_power():
    assert shaft_power(7.212, 240.2) == pytest.approx(7.212 * 240.2)
    assert motor_derivative(240.0, 240.0, TAU) == 0.0
