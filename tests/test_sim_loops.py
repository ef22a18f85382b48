"""The simulation loops: trim holding, determinism, typed end reasons."""
import numpy as np
import pytest

from slungload import load_scenario
from slungload.sim import EndReason, run


def _drift(res):
    """Largest distance of either vehicle from its initial position over the run [m]."""
    return float(np.max(np.linalg.norm(res.r_vehicles - res.r_vehicles[0], axis=2)))


def test_vc_holds_the_tc1_trim_for_60s_with_noise_and_delay():
    sc = load_scenario("tc1", controller="vc", **{"reference.offset": [0.0, 0.0, 0.0], "sim.t_final": 60.0,
                                                  "sim.record_every": 4})
    res = run(sc)
    assert res.end_reason is EndReason.TIME_UP
    assert _drift(res) < 0.1  # PX4 integrators absorb the cable pull and the BEMT/kT mismatch
    late = res.r_vehicles[res.t > 40.0]
    assert np.ptp(late[:, :, 2], axis=0).max() < 0.05  # no drift in the last 20 s


HOLD = {"reference.offset": [0.0, 0.0, 0.0], "sim.t_final": 60.0, "link.delay": 0.0, "sim.record_every": 4}


def test_ctc_holds_the_trim_only_without_bias_and_delay():
    """The faithful CTC holds the TC1 trim for 60 s in the hi-fi plant when nothing biases its
    vertical force (quadratic rotors, no noise) and the link has no delay; with the paper's
    BEMT rotors and the uncalibrated kT map (px4.thrust_map = "kt": ~1.5 % short, plus ~0.2 %
    from the noise) it sinks (its CoG-z mode has no stiffness: docs/reproduction.md)."""
    ideal = run(load_scenario("tc1", **HOLD, **{"sim.rotor_model": "quadratic", "sensors.enabled": False}))
    assert ideal.end_reason is EndReason.TIME_UP and _drift(ideal) < 0.05
    bemt = run(load_scenario("tc1", **{**HOLD, "sim.t_final": 20.0, "px4.thrust_map": "kt"}))
    sink = bemt.r_vehicles[-1, :, 2] - bemt.r_vehicles[0, :, 2]
    assert np.all(sink > 0.5)  # ~0.13 m/s down


def test_ctc_holds_the_trim_with_bemt_rotors_when_the_inner_loop_delivers_its_force():
    """Assumption 1 met (default px4.thrust_map = "stand_inflow": the thrust-stand curve of the
    plant's own rotors, its inflow table and the rotor-speed trim): the same BEMT hold, with the paper's noise,
    no longer sinks; what moves the CoG is the noise, not a force bias."""
    res = run(load_scenario("tc1", **{**HOLD, "sim.t_final": 20.0}))
    assert res.end_reason is EndReason.TIME_UP
    sink = res.r_vehicles[-1, :, 2] - res.r_vehicles[0, :, 2]
    assert np.all(np.abs(sink) < 0.1)  # the kT map: > 0.5 m in the same 20 s (test above)


def test_hifi_run_is_deterministic_and_seed_dependent():
    sc = load_scenario("tc1", controller="vc", **{"sim.t_final": 2.0})
    a, b = run(sc), run(sc)
    for name in ("r_vehicles", "r_load", "rotor_speed", "shaft_power", "tension"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    c = run(sc.replace(**{"sim.seed": 99}))
    assert not np.array_equal(a.rotor_speed, c.rotor_speed)  # the sensor noise changed


def test_pointmass_run_is_deterministic():
    sc = load_scenario("tc1", model="pointmass", **{"sim.t_final": 8.0})
    a, b = run(sc), run(sc)
    assert np.array_equal(a.r_load, b.r_load) and np.array_equal(a.thrust_cmd, b.thrust_cmd)


def test_divergence_is_a_typed_end_with_the_log_kept():
    sc = load_scenario("tc1", model="pointmass", **{"sim.t_final": 20.0, "sim.dt": 0.1, "sim.controller_dt": 0.1})
    res = run(sc)
    assert res.end_reason.failed and res.message
    assert len(res.t) > 1 and np.all(np.isfinite(res.r_load))  # what ran before the failure is kept


def test_vc_on_the_pointmass_plant_is_refused_clearly():
    with pytest.raises(ValueError, match="controller"):
        run(load_scenario("tc1", model="pointmass", controller="vc"))
