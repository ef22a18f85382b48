"""Fixed-step classical Runge-Kutta (RK4), compiled.

The paper integrates with a 4th-order Runge-Kutta solver at 200 Hz (Section 3.1). The input
``u`` is held constant over the step (zero-order hold): the loop samples every discrete
block (controllers, wind) at its own rate and passes the held values in.

``f`` is any ``@njit`` right-hand side ``f(t, x, u, params) -> x_dot``; numba compiles one
specialisation of :func:`rk4_step` per ``f``. Plants whose right-hand side also reports a
failure count (the rotor inflow solver) use :func:`rk4_step_flagged` with
``g(t, x, u, params) -> (x_dot, n_fail)``. Renormalising quaternions is the plant's job after
the step (``slungload.model.hifi.step`` does it), so the integrator stays generic.
"""
from __future__ import annotations

from numba import njit


@njit
def rk4_step(f, t, x, u, params, dt):
    """x(t + dt) by one classical RK4 step of dx/dt = f(t, x, u, params), u held."""
    k1 = f(t, x, u, params)
    k2 = f(t + 0.5 * dt, x + (0.5 * dt) * k1, u, params)
    k3 = f(t + 0.5 * dt, x + (0.5 * dt) * k2, u, params)
    k4 = f(t + dt, x + dt * k3, u, params)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@njit
def rk4_step_flagged(g, t, x, u, params, dt):
    """As :func:`rk4_step` for ``g -> (x_dot, n_fail)``; returns (x_new, n_fail summed over stages)."""
    k1, n1 = g(t, x, u, params)
    k2, n2 = g(t + 0.5 * dt, x + (0.5 * dt) * k1, u, params)
    k3, n3 = g(t + 0.5 * dt, x + (0.5 * dt) * k2, u, params)
    k4, n4 = g(t + dt, x + dt * k3, u, params)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), n1 + n2 + n3 + n4
