"""Simulation loops and the Result type.

``run(scenario)`` flies a scenario with the plant (``scenario.model``) and cooperative
controller (``scenario.controller``) it names and returns a :class:`Result`, with the loop
``sim.engine`` names: 'reference' (the readable Python loops, hifi_loop.py and
pointmass_loop.py), 'fast' (the compiled twins, fast.py) or 'auto' (fast where supported).
``run_batch(scenarios, workers)`` flies many over a process pool.
"""
from __future__ import annotations

from slungload.sim.fast_batch import run_batch  # noqa: F401
from slungload.sim.result import EndReason, Result, ResultBuilder  # noqa: F401


def run(scenario, **kwargs) -> Result:
    """Fly ``scenario``; dispatch on ``sim.engine``, then on ``scenario.model`` ('pointmass' or 'hifi').

    kwargs go to the loop (``controller``, ``rotor_model``, ``progress``); under 'auto' a
    controller object (or anything else :func:`fast.unsupported_reason` names) flies the
    reference loop.
    """
    from slungload.scenario.spec import CannotHoverError

    try:
        return _dispatch(scenario, **kwargs)
    except CannotHoverError as exc:  # no trim or hover: a typed end before the first step, not a traceback
        return ResultBuilder(scenario).build(EndReason.CANNOT_HOVER, f"t = 0.000 s: {exc}", wall_time=0.0)


def _dispatch(scenario, **kwargs) -> Result:
    engine = scenario.sim.engine
    if engine != "reference":
        from slungload.sim.fast import run_fast, unsupported_reason

        if engine == "fast" or unsupported_reason(scenario, **kwargs) is None:
            return run_fast(scenario, **kwargs)  # 'fast' raises ScenarioError where unsupported
    if scenario.model == "pointmass":
        from slungload.sim.pointmass_loop import run_pointmass

        return run_pointmass(scenario, **kwargs)
    from slungload.sim.hifi_loop import run_hifi

    return run_hifi(scenario, **kwargs)
