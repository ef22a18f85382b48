"""sdc-dob: the SDC with disturbance observers (control/improved.py ``_observe_into``).

The observers' estimates against the exact solution of their sampled equations for a constant
external force (a vehicle's share of the momentum, the load's across the cable plane), the SDC
left unchanged by them, determinism, both engines alike, and the refusals of bad parameters.
"""
import numpy as np
import pytest

from slungload import load_scenario
from slungload.control import registry
from slungload.control.improved import SwingDampingController
from slungload.control.interfaces import FormationView, ReferenceSample
from slungload.model.geometry import trim_for
from slungload.scenario.spec import G0, ScenarioError
from slungload.sim import run

SC = load_scenario("tc1", model="pointmass", controller="sdc-dob")
TRIM = trim_for(SC)
DT = SC.sim.controller_dt
REST = ReferenceSample(np.zeros(3), np.zeros(3), np.zeros(3))


def _views(t, rv, vv, rl, vl):
    return [FormationView(t, np.array(rv, float), np.array(vv, float), np.array(rl, float), np.array(vl, float))] * 2


def _make(**dob):
    sc = SC.replace(**{f"dob.{k}": v for k, v in dob.items()})
    return sc, registry.make(sc, trim=trim_for(sc), link=sc.link)


def test_share_observer_converges_to_a_constant_force_as_its_sampled_solution():
    """Each vehicle's momentum m v_i driven by the thrust its stack delivers, f_i (the command
    u_i - ū_i through the first-order lag τ = dob.command_lag, as the observer models it:
    f(k+1) = f(k) + (dt/τ) (u_i(k) - ū_i - f(k))) and a constant external force w_i:
    v_i(k+1) = v_i(k) + dt (f_i(k) + w_i)/m. The sampled observer's estimate then obeys
    ŵ(k+1) = ŵ(k) + λ dt (w - ŵ(k)) per axis of F from ŵ(0) = 0: ŵ(k) = w (1 - (1 - λ dt)^k),
    exactly; after 6 s the estimate is the force (to (1 - λ dt)^600) and it is what u_i lost."""
    lam = np.array([2.0, 1.0, 3.0])
    sc, ctrl = _make(bandwidth=lam.tolist(), load_bandwidth=0.0)
    F = ctrl.design.frame
    m = sc.vehicle.mass
    w = np.array([[6.0, -3.0, 2.0], [-1.0, 4.0, -5.0]])  # N, per vehicle
    rv, rl = TRIM.d_bar.copy(), TRIM.d_bar[0] + TRIM.c_bar[0]
    vv = np.zeros((2, 3))
    f = np.zeros((2, 3))  # the delivered thrust beyond the trim [N]
    tau = sc.dob.command_lag
    sdc = SwingDampingController(sc)  # the same law without the observers, on the same views
    n = 600
    for k in range(n + 1):
        views = _views(k * DT, rv, vv, rl, np.zeros(3))
        u = np.array([s.force for s in ctrl.update(k * DT, views, REST)])
        u0 = np.array([s.force for s in sdc.update(k * DT, views, REST)])
        expect = (w @ F) * (1.0 - (1.0 - lam * DT) ** k) @ F.T  # F diag(1 - (1 - λ dt)^k) F^T w
        np.testing.assert_allclose(ctrl.obs[:, 3:6], expect, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(u, u0 - expect, rtol=1e-12, atol=1e-8)
        vv = vv + DT * (f + w) / m
        f = f + DT / tau * ((u - TRIM.u_bar) - f)
    # converged: within the slowest axis' remaining fraction (1 - λ_min dt)^n = 0.24 % of the force
    np.testing.assert_allclose(ctrl.obs[:, 3:6], w, rtol=0.0, atol=(1.0 - lam.min() * DT) ** n * np.abs(w).max())
    assert np.all(ctrl.obs[:, 7] == 0.0)  # the load observer is off (λ_l = 0)


def test_load_observer_converges_to_a_constant_force_on_the_load():
    """The load displaced by s_0 across the cable plane and pushed by a constant w_l along n:
    m_l v̇_l = -m_l (g/h) s_0 + w_l. ŵ_l(k) = w_l (1 - (1 - λ_l dt)^k) exactly (its effect on the
    command, the lead, is held to the linearised blocks below)."""
    lam = 1.5
    sc, ctrl = _make(bandwidth=[0.0, 0.0, 0.0], load_bandwidth=lam, load_lead=0.7)
    d = ctrl.design
    n_vec, ml = d.frame[:, 0], sc.payload.mass
    s0, w_l = 0.12, 9.0  # m, N
    rv = TRIM.d_bar.copy()
    rl = rv[0] + TRIM.c_bar[0] + s0 * n_vec
    vl = np.zeros(3)
    for k in range(401):
        ctrl.update(k * DT, _views(k * DT, rv, np.zeros((2, 3)), rl, vl), REST)
        np.testing.assert_allclose(ctrl.obs[:, 7], w_l * (1.0 - (1.0 - lam * DT) ** k), rtol=1e-9, atol=1e-9)
        vl = vl + DT * (-G0 / d.h * s0 + w_l / ml) * n_vec
    assert ctrl.obs[0, 7] == pytest.approx(w_l, rel=1e-2)
    assert np.all(ctrl.obs[:, 3:6] == 0.0)  # the share observer is off (every λ_k = 0)


def test_the_sdc_is_unchanged_and_sdc_dob_is_deterministic_in_both_engines():
    """'sdc' never reads [dob]; sdc-dob with every bandwidth 0 is the SDC to the bit; sdc-dob flies
    the same to the bit twice and in both engines (the one kernel both loops call)."""
    base = load_scenario("tc1", model="pointmass", controller="sdc", **{"sim.t_final": 6.0})
    a = run(base)
    b = run(base.replace(**{"dob.bandwidth": [3.0, 1.0, 1.0], "dob.load_bandwidth": 5.0}))
    c = run(base.replace(**{"controller": "sdc-dob", "dob.bandwidth": [0.0, 0.0, 0.0], "dob.load_bandwidth": 0.0}))
    for r in (b, c):
        assert np.array_equal(a.r_load, r.r_load) and np.array_equal(a.thrust_cmd, r.thrust_cmd)
    dob = base.replace(controller="sdc-dob")
    x, y = run(dob), run(dob)
    z = run(dob.replace(**{"sim.engine": "reference"}))
    for r in (y, z):
        assert np.array_equal(x.r_load, r.r_load) and np.array_equal(x.thrust_cmd, r.thrust_cmd)
    assert not np.array_equal(x.thrust_cmd, a.thrust_cmd)  # the observers act (the reference move)


@pytest.mark.parametrize("key, value, match", [
    ("dob.bandwidth", [-1.0, 0.0, 0.0], "non-negative"),
    ("dob.bandwidth", [150.0, 0.0, 0.0], "below 1"),
    ("dob.load_bandwidth", 100.0, "below 1"),
    ("dob.load_lead", 1.5, "<= 1"),
])
def test_bad_observer_parameters_are_refused_by_name(key, value, match):
    with pytest.raises(ScenarioError, match=match) as e:
        load_scenario("tc1", controller="sdc-dob", **{key: value})
    assert key.split(".")[1] in str(e.value)


def test_linearised_observers_are_the_kernels_one_step_map():
    """analysis.linear's blocks of sdc-dob (the SDC's by central differences of its kernel, the
    observers' written out) against the compiled update on a random perturbation of the trim and
    of the controller states: u_i - ū_i = Σ D X + C ξ and ξ̇ = Σ E X + G ξ + H (u_i - ū_i), the
    kernel's states advanced by forward Euler (the law is affine: agreement to rounding)."""
    from slungload.analysis.closed_loop import closed_loop
    from slungload.analysis.linear import controller_blocks
    from slungload.control.improved import SDCDesign, sdc_step_kernel
    from slungload.model import pointmass as pm

    sc = SC.replace(**{"dob.bandwidth": [2.0, 1.5, 3.0], "dob.load_bandwidth": 2.5, "dob.load_lead": 0.7})
    lc = controller_blocks(sc, "sdc", sc.sdc, dob=sc.dob)
    assert lc.n_c == 11  # ι (3), z (3), f (3), z_l, ŵ_prev
    d = SDCDesign.from_scenario(sc, dob=sc.dob)
    cl = closed_loop(sc)
    rng = np.random.default_rng(5)
    # small: the modelled thrust's slew limit (|ū_z| ω_max, not in the linear model) must not bind
    X = rng.normal(0.0, 2e-3, 18)
    xi = rng.normal(0.0, 2e-3, (2, 11)) * np.array([0.5] * 3 + [50.0] * 8)
    rv, vv, rl, vl = (np.ascontiguousarray(a) for a in pm.unpack_state(cl.x_trim + X))
    obs = np.zeros((2, 11))
    obs[:, 0:3], obs[:, 8:11], obs[:, 6:8] = xi[:, 3:6], xi[:, 6:9], xi[:, 9:11]
    iota = xi[:, 0:3].copy()
    ref_s = np.concatenate([cl.r_ref, np.zeros(12)])
    u = sdc_step_kernel(rv, vv, np.stack([rl, rl]), np.stack([vl, vl]), ref_s, iota, obs, DT, 0.0, 0.0, d.consts)
    for i in range(2):
        du = u[i] - TRIM.u_bar[i]
        Xb = [X[6 * b:6 * b + 6] for b in range(3)]
        np.testing.assert_allclose(du, sum(lc.D[i, b] @ Xb[b] for b in range(3)) + lc.C[i] @ xi[i],
                                   rtol=1e-6, atol=1e-6 * np.abs(du).max())
        xi_dot = sum(lc.E[i, b] @ Xb[b] for b in range(3)) + lc.G[i] @ xi[i] + lc.H[i] @ du
        kernel_dot = np.concatenate([iota[i] - xi[i, 0:3], obs[i, 0:3] - xi[i, 3:6], obs[i, 8:11] - xi[i, 6:9],
                                     obs[i, 6:8] - xi[i, 9:11]]) / DT
        np.testing.assert_allclose(kernel_dot, xi_dot, rtol=1e-6, atol=1e-6 * np.abs(xi_dot).max())
