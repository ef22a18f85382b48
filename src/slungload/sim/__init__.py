"""Simulation loops and the Result type.

``run(scenario)`` flies a scenario with the plant (``scenario.model``) and cooperative
controller (``scenario.controller``) it names and returns a :class:`Result`.
"""
from __future__ import annotations

from slungload.sim.result import EndReason, Result, ResultBuilder  # noqa: F401


def run(scenario, **kwargs) -> Result:
    """Fly ``scenario``; dispatch on ``scenario.model`` ('pointmass' or 'hifi')."""
    if scenario.model == "pointmass":
        from slungload.sim.pointmass_loop import run_pointmass

        return run_pointmass(scenario, **kwargs)
    from slungload.sim.hifi_loop import run_hifi

    return run_hifi(scenario, **kwargs)
