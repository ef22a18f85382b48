"""The controller registry: a controller written outside the package, registered from this
test module, flies the reference loops (at Python speed) like a built-in one.

The example is the code block of docs/controllers.md, executed as a module, so the page's
example is the one that is tested.
"""
from __future__ import annotations

import re
import types
from pathlib import Path

import numpy as np
import pytest

from slungload import load_scenario
from slungload.control import registry
from slungload.scenario.spec import ScenarioError
from slungload.sim import run

DOC = Path(__file__).resolve().parents[1] / "docs" / "controllers.md"


@pytest.fixture
def slot_pd():
    """docs/controllers.md's slot_pd.py, imported (it registers "slot-pd"), unregistered after."""
    text = DOC.read_text()
    code = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if b.startswith("# slot_pd.py"))
    mod = types.ModuleType("slot_pd")
    exec(compile(code, str(DOC), "exec"), mod.__dict__)
    yield mod
    registry.unregister("slot-pd")


def test_builtin_controllers_are_registered_with_their_parameters():
    from slungload.scenario.gains import CTCGains, ImprovedGains, ObserverGains

    assert registry.names()[:3] == ("ctc", "vc", "sdc")
    assert registry.entry("ctc").params is CTCGains and registry.entry("ctc").section == "gains"
    assert registry.entry("sdc").params is ImprovedGains and registry.entry("sdc").section == "sdc"
    assert registry.flying("pointmass") == ("ctc", "sdc", "ctc-cog", "sdc-dob")
    assert registry.entry("ctc-cog").params is CTCGains and registry.entry("ctc-cog").vehicles == (2, 2)
    assert registry.entry("sdc-dob").params is ObserverGains and registry.entry("sdc-dob").section == "dob"
    sc = load_scenario("tc1")
    for name in ("ctc", "sdc", "sdc-dob"):  # the scenario holds each controller's parameters in its section
        e = registry.entry(name)
        assert isinstance(getattr(sc, e.section), e.params)


def test_an_unknown_controller_is_refused_naming_the_known_ones():
    with pytest.raises(ScenarioError, match=r"controller = 'nope': must be one of \['ctc', 'ctc-cog', 'sdc', 'sdc-dob', 'vc'\]"):
        load_scenario("tc1", controller="nope")


def test_registration_is_checked():
    with pytest.raises(ValueError, match="registered already"):
        registry.register("ctc", lambda sc, *, trim, link: None)
    with pytest.raises(ValueError, match="plants"):
        registry.register("x-bad", lambda sc, *, trim, link: None, plants=("water",))
    with pytest.raises(ValueError, match="built in"):
        registry.unregister("vc")


def test_a_registered_controller_holds_the_static_equilibrium(slot_pd):
    """At the trim, with the reference at rest, the slot law commands exactly ū_i: the
    point-mass formation stays in its static equilibrium (Lemma 1) to rounding."""
    sc = load_scenario("tc1", model="pointmass", controller="slot-pd", **{"sim.t_final": 3.0})
    res = run(sc)
    assert res.end_reason.value == "time_up"
    drift = max(np.abs(res.r_vehicles - res.r_vehicles[0]).max(), np.abs(res.r_load - res.r_load[0]).max())
    assert drift < 1e-6 * (1.0 + np.abs(res.r_load[0]).max())
    assert np.allclose(res.thrust_cmd, res.thrust_cmd[0], rtol=1e-9, atol=1e-9)


def test_a_registered_controller_flies_a_move_through_the_reference_loop(slot_pd):
    """A short quintic move: the team follows the reference point (hi-fi plant, with its flight
    stacks, and the point-mass plant); sim.engine 'auto' flies it in the readable loop."""
    from slungload.sim.fast import unsupported_reason

    over = {"sim.t_final": 4.0, "reference.kind": "quintic", "reference.t_start": 0.5,
            "reference.duration": 3.0, "reference.offset": [2.0, 0.0, 0.0]}
    for model in ("pointmass", "hifi"):
        sc = load_scenario("tc1", model=model, controller="slot-pd", **over)
        assert unsupported_reason(sc) is not None  # no compiled kernel: Python speed
        res = run(sc)
        assert res.end_reason.value == "time_up", (model, res.message)
        cog = (sc.vehicle.mass * res.r_vehicles.sum(axis=1) + sc.payload.mass * res.r_load) / sc.total_mass
        moved = cog[-1] - cog[0]
        assert 1.0 < moved[0] < 3.0 and abs(moved[1]) < 0.2, (model, moved)  # along the move, not across


def test_a_controller_is_refused_on_a_plant_it_does_not_fly(slot_pd):
    registry.register("slot-pd-pm", slot_pd.registry.entry("slot-pd").factory, plants=("pointmass",))
    try:
        sc = load_scenario("tc1", controller="slot-pd-pm", **{"sim.t_final": 0.1, "sim.engine": "reference"})
        with pytest.raises(ScenarioError, match="flies the pointmass plant only"):
            run(sc)
    finally:
        registry.unregister("slot-pd-pm")
    with pytest.raises(ValueError, match="controller"):  # the VC sends position set-points: hi-fi only
        run(load_scenario("tc1", model="pointmass", controller="vc"))


def test_the_cli_offers_the_registered_controllers(slot_pd):
    from slungload.cli import build_parser

    ap = build_parser()
    args = ap.parse_args(["run", "tc1", "--controller", "slot-pd"])
    assert args.controller == "slot-pd"
