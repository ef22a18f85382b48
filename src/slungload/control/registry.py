"""The cooperative controllers a scenario can name: one registration per controller.

A controller is one module (a class with ``reset()`` and ``update(t, views, ref) -> [set-point]
per vehicle``, control/interfaces.py) plus one :func:`register` call naming it, the factory
that builds it from a Scenario, the plants it flies, how many vehicles it accepts and, if it
has any, the dataclass of its parameters and the scenario table that holds them. The CLI's
``--controller`` choices, the scenario's ``controller`` check and the loops' dispatch read
this table. docs/controllers.md shows a controller written and registered from outside the
package; it flies the readable loops (Python speed), the compiled loop flies the built-in
ones it has kernels for (sim/fast.py ``unsupported_reason``).

The factory is called as ``factory(scenario, trim=trim, link=link)``: ``trim`` the formation
design the loop computed once for the run (Lemma 1: ``d_bar`` the slots, ``u_bar`` the trim
thrusts, model/geometry.py ``Trim``), ``link`` the LinkParams the views it receives carry
(the point-mass loop flies an ideal link unless ``sim.pointmass_link``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

PLANTS = ("pointmass", "hifi")


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller."""

    name: str  # what ``controller = "..."`` and ``--controller`` say
    factory: Callable  # factory(scenario, *, trim, link) -> controller object
    plants: frozenset  # subset of PLANTS it flies
    vehicles: tuple  # (fewest, most) vehicles it accepts
    params: type | None = None  # dataclass of its parameters, if any
    section: str | None = None  # the scenario table holding them ("gains", "sdc")
    description: str = ""

    def accepts(self, plant: str, n_vehicles: int) -> bool:
        return plant in self.plants and self.vehicles[0] <= n_vehicles <= self.vehicles[1]


_REGISTRY: dict[str, ControllerEntry] = {}


def register(name: str, factory: Callable, *, plants=PLANTS, vehicles=(2, 8), params: type | None = None,
             section: str | None = None, description: str = "", replace: bool = False) -> ControllerEntry:
    """Make ``name`` a controller scenarios can fly; returns its entry.

    Parameters
    ----------
    name : str  a word (letters, digits, '-', '_')
    factory : callable(scenario, *, trim, link) -> object with ``reset()`` and ``update(t, views, ref)``
    plants : iterable of 'pointmass' / 'hifi'  the plants it flies (a law that sends position
        set-points needs the hi-fi plant's flight stacks)
    vehicles : (int, int)  fewest and most vehicles it accepts
    params, section : its parameter dataclass and the scenario table that holds it
    replace : allow re-registering an existing name (otherwise refused)
    """
    if not isinstance(name, str) or not name or not all(ch.isalnum() or ch in "-_" for ch in name):
        raise ValueError(f"controller name {name!r}: expected a word (letters, digits, '-', '_')")
    if name in _REGISTRY and not replace:
        raise ValueError(f"controller {name!r} is registered already (pass replace=True to override it)")
    if not callable(factory):
        raise TypeError(f"controller {name!r}: factory must be callable, got {type(factory).__name__}")
    plants = frozenset(plants)
    if not plants or not plants <= set(PLANTS):
        raise ValueError(f"controller {name!r}: plants {sorted(plants)} must be a non-empty subset of {PLANTS}")
    lo, hi = (int(v) for v in vehicles)
    if not 1 <= lo <= hi:
        raise ValueError(f"controller {name!r}: vehicles {vehicles} must be (fewest, most) with 1 <= fewest <= most")
    entry = ControllerEntry(name, factory, plants, (lo, hi), params, section, description)
    _REGISTRY[name] = entry
    return entry


def unregister(name: str) -> None:
    """Remove a registration (a test's or a user's; the built-in ones stay registered)."""
    if name in _BUILTIN:
        raise ValueError(f"controller {name!r} is built in")
    _REGISTRY.pop(name, None)


def names() -> tuple[str, ...]:
    """Registered controller names, in registration order (built-in ones first)."""
    return tuple(_REGISTRY)


def entry(name: str) -> ControllerEntry:
    """The registration of ``name``; ScenarioError naming the known ones if there is none."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):  # TypeError: unhashable (a list where a word belongs)
        from slungload.scenario.validate import ScenarioError

        raise ScenarioError("controller", name, f"must be one of {sorted(_REGISTRY)}") from None


def flying(plant: str) -> tuple[str, ...]:
    """The controllers that fly ``plant``."""
    return tuple(n for n, e in _REGISTRY.items() if plant in e.plants)


def check(scenario) -> ControllerEntry:
    """The scenario's controller entry, or ScenarioError if it does not fly this plant or team."""
    from slungload.scenario.validate import ScenarioError

    e = entry(scenario.controller)
    if scenario.model not in e.plants:
        raise ScenarioError("controller", e.name,
                            f"flies the {' and '.join(sorted(e.plants))} plant only, not {scenario.model!r} "
                            f"(the {scenario.model} plant flies {', '.join(flying(scenario.model))})")
    nv = scenario.n_vehicles
    lo, hi = e.vehicles
    if not lo <= nv <= hi:
        count = f"exactly {lo}" if lo == hi else f"{lo} to {hi}"
        raise ScenarioError("controller", e.name, f"flies {count} vehicles, the scenario has {nv}")
    return e


def make(scenario, *, trim, link=None):
    """Build the scenario's controller (checked against its plant and team by :func:`check`)."""
    e = check(scenario)
    return e.factory(scenario, trim=trim, link=scenario.link if link is None else link)


# --------------------------------------------------------------------------- built-in controllers
def _ctc(sc, *, trim, link):
    from slungload.control.ctc import CooperativeTransportController

    return CooperativeTransportController(sc)


def _vc(sc, *, trim, link):
    from slungload.control.vc import VelocityController

    return VelocityController(sc)


def _sdc(sc, *, trim, link):
    from slungload.control.improved import SwingDampingController

    return SwingDampingController(sc, link=link)  # it predicts over the delay its views carry


def _ctc_cog(sc, *, trim, link):
    from slungload.control.ctc_cog import CoGPathCTC

    return CoGPathCTC(sc)


def _sdc_dob(sc, *, trim, link):
    from slungload.control.improved import SwingDampingController

    return SwingDampingController(sc, link=link, dob=sc.dob)  # the SDC's [sdc] gains, [dob]'s observer


def _register_builtins() -> tuple[str, ...]:
    from slungload.scenario.gains import CTCGains, ImprovedGains, ObserverGains

    register("ctc", _ctc, plants=PLANTS, vehicles=(2, 2), params=CTCGains, section="gains",
             description="the paper's Cooperative Transportation Controller (31)-(38)")
    register("vc", _vc, plants=("hifi",), vehicles=(2, 8),
             description="the paper's baseline: PX4 position set-points on the Lemma 1 slots")
    register("sdc", _sdc, plants=PLANTS, vehicles=(2, 8), params=ImprovedGains, section="sdc",
             description="swing-damping cooperative controller (not in the paper, docs/improved-controller.md)")
    register("ctc-cog", _ctc_cog, plants=PLANTS, vehicles=(2, 2), params=CTCGains, section="gains",
             description="the CTC with its slow loop on the plan's CoG path (not in the paper, control/ctc_cog.py)")
    register("sdc-dob", _sdc_dob, plants=PLANTS, vehicles=(2, 8), params=ObserverGains, section="dob",
             description="the SDC ([sdc] gains) with a disturbance observer per vehicle cancelling the external "
                         "force it estimates ([dob]; not in the paper, docs/improved-controller.md)")
    return tuple(_REGISTRY)


_BUILTIN = _register_builtins()
