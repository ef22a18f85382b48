"""Rigid-body kinematics and dynamics (model/rigidbody.py) and the RK4 integrator (sim/integrators.py)."""
import numpy as np
import pytest
from numba import njit
from scipy.spatial.transform import Rotation

import slungload
from slungload.model import rigidbody as rb
from slungload.sim.integrators import rk4_step, rk4_step_flagged


@pytest.fixture(scope="module")
def vehicle():
    return slungload.load_scenario("tc1").vehicle


def random_quats(n, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_inertia_tensor_carries_minus_signs_on_products(vehicle):
    # Table 1: J12 = 0.037, J13 = -0.043, J23 = -0.003 are integrals x y dm etc.
    J = vehicle.J
    assert J[0, 1] == J[1, 0] == pytest.approx(-0.037)
    assert J[0, 2] == J[2, 0] == pytest.approx(0.043)
    assert J[1, 2] == J[2, 1] == pytest.approx(0.003)
    assert np.allclose(J @ vehicle.J_inv, np.eye(3), atol=1e-14)


def test_rotation_matrix_matches_scipy():
    for q in random_quats(50):
        R_ref = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()  # scipy is scalar-last
        assert np.allclose(rb.quat_to_rotmat(q), R_ref, atol=1e-14)
    # an unnormalised quaternion gives the same rotation (the kernel normalises)
    assert np.allclose(rb.quat_to_rotmat(3.0 * random_quats(1)[0]), rb.quat_to_rotmat(random_quats(1)[0]))


def test_euler_321_matches_scipy():
    rng = np.random.default_rng(1)
    for _ in range(50):
        e = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        q = rb.euler_to_quat(*e)
        R_ref = Rotation.from_euler("ZYX", e[::-1]).as_matrix()
        assert np.allclose(rb.quat_to_rotmat(q), R_ref, atol=1e-14)
        assert np.allclose(rb.quat_to_euler(q), e, atol=1e-12)


def test_quaternion_derivative_kernel_equals_matrix_form():
    rng = np.random.default_rng(2)
    for q in random_quats(20, seed=3):
        w = rng.standard_normal(3)
        assert np.allclose(rb.quat_derivative(q, w), rb.quat_derivative_reference(q, w), atol=1e-15)
        assert np.allclose(rb.quat_derivative(q, w), 0.5 * rb.quat_multiply(q, np.r_[0.0, w]), atol=1e-15)


@njit(cache=True)
def _kinematics_only(t, x, u, p):
    return rb.quat_derivative(x, u)


def test_constant_body_rate_gives_analytic_attitude():
    # body rates: q(t) = q0 (x) [cos(|w| t/2), sin(|w| t/2) w/|w|]; checks q (x) [0, w], not [0, w] (x) q
    q0 = random_quats(1, seed=4)[0]
    w = np.array([0.3, -0.7, 1.1])
    q, dt = q0.copy(), 0.005
    for k in range(400):
        q = rk4_step(_kinematics_only, k * dt, q, w, 0.0, dt)
    t = 400 * dt
    n = np.linalg.norm(w)
    expected = rb.quat_multiply(q0, np.r_[np.cos(n * t / 2), np.sin(n * t / 2) * w / n])
    assert np.allclose(q, expected, atol=1e-10)


def test_rigid_body_kernel_equals_reference(vehicle):
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = np.r_[rng.standard_normal(6), random_quats(1, rng.integers(1000))[0], rng.standard_normal(3)]
        F, M = rng.standard_normal(3) * 100, rng.standard_normal(3) * 10
        got = rb.rigid_body_rhs(x, F, M, vehicle.mass, vehicle.J, vehicle.J_inv)
        assert np.allclose(got, rb.rigid_body_rhs_reference(x, F, M, vehicle.mass, vehicle.J), rtol=1e-12, atol=1e-12)


@njit(cache=True)
def _torque_free(t, x, u, p):
    mass, J, J_inv = p
    return rb.rigid_body_rhs(x, np.zeros(3), np.zeros(3), mass, J, J_inv)


def _spin(J, steps=4000, dt=0.005, J_true=None):
    """Integrate a torque-free body for steps*dt; returns (H_ned drift, kinetic-energy drift, max | |q|-1 |)."""
    J_true = J if J_true is None else J_true
    x = np.r_[np.zeros(6), rb.euler_to_quat(0.2, -0.1, 0.4), 0.6, -0.4, 1.2]
    p = (70.0, np.ascontiguousarray(J), np.linalg.inv(J))

    def invariants(x):
        R = rb.quat_to_rotmat(x[6:10])
        w = x[10:13]
        return R @ J_true @ w, 0.5 * w @ J_true @ w

    H0, E0 = invariants(x)
    qerr = 0.0
    for k in range(steps):
        x = rk4_step(_torque_free, k * dt, x, None, p, dt)
        rb.normalize_quaternion_inplace(x, 6)
        qerr = max(qerr, abs(np.linalg.norm(x[6:10]) - 1.0))
    H, E = invariants(x)
    return np.linalg.norm(H - H0) / np.linalg.norm(H0), abs(E - E0) / E0, qerr


def test_torque_free_body_conserves_momentum_and_energy(vehicle):
    # 20 s at 200 Hz with the full Table 1 tensor; omega has components on every axis
    dH, dE, qerr = _spin(vehicle.J)
    assert dH < 1e-9
    assert dE < 1e-9
    assert qerr < 1e-14


def test_conservation_check_detects_dropped_product_signs(vehicle):
    # the common bug: products of inertia entered with a + sign. Integrated with the wrong
    # tensor, the true angular momentum drifts by far more than the tolerance above.
    J_wrong = np.diag(np.diag(vehicle.J)) - (vehicle.J - np.diag(np.diag(vehicle.J)))
    dH, _, _ = _spin(J_wrong, J_true=vehicle.J)
    assert dH > 1e-4


def test_drag_kernels_match_hand_values():
    # f_k = -1/2 rho A_k |v| v_k ; |v| = 5 for v = (3, 0, 4)
    f = rb.frame_drag_b(np.array([3.0, 0.0, 4.0]), 1.2, np.array([0.22, 0.22, 1.03]))
    assert np.allclose(f, [-0.5 * 1.2 * 0.22 * 5 * 3, 0.0, -0.5 * 1.2 * 1.03 * 5 * 4], rtol=1e-15)
    fl = rb.sphere_drag(np.array([0.0, -2.0, 0.0]), 1.2, 0.785 * 0.5)
    assert np.allclose(fl, [0.0, 0.5 * 1.2 * 0.3925 * 2 * 2, 0.0], rtol=1e-15)


@njit(cache=True)
def _decay(t, x, u, p):
    return -x + u * np.cos(t)


@njit(cache=True)
def _decay_flagged(t, x, u, p):
    return -x + u * np.cos(t), 1


def test_rk4_is_fourth_order():
    # x' = -x + cos t, x(0) = 1: x = 0.5 (cos t + sin t) + 0.5 e^-t
    def err(dt):
        x = np.array([1.0])
        n = int(round(2.0 / dt))
        for k in range(n):
            x = rk4_step(_decay, k * dt, x, 1.0, 0.0, dt)
        return abs(x[0] - (0.5 * (np.cos(2.0) + np.sin(2.0)) + 0.5 * np.exp(-2.0)))

    order = np.log2(err(0.1) / err(0.05))
    assert 3.8 < order < 4.2


def test_flagged_rk4_equals_plain_and_sums_flags():
    x = np.array([1.0, 2.0])
    a = rk4_step(_decay, 0.3, x, 1.0, 0.0, 0.01)
    b, n = rk4_step_flagged(_decay_flagged, 0.3, x, 1.0, 0.0, 0.01)
    assert np.array_equal(a, b)
    assert n == 4
