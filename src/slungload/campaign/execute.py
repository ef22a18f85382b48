"""What a worker does with one run: build its scenario, fly it, reduce it to one table row.

A runner is any picklable callable ``runner(scenario) -> RunOutcome`` (or ``-> Result``, whose
indicators are then computed here). :func:`default_runner` flies ``slungload.sim.run`` and
computes the paper's indicators. Whatever the runner does, :func:`execute_run` returns a row:
an exception or a refused parameter value is recorded as a failed run, not raised.
"""
from __future__ import annotations

import math
import os
import socket
import time
import traceback
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Callable

import numpy as np

from slungload.campaign.plan import RunSpec
from slungload.campaign.spec import scenario_with
from slungload.scenario.spec import Scenario, ScenarioError
from slungload.sim.result import EndReason

# End reasons a campaign adds to EndReason's: the run never produced a Result.
ERROR = "error"  # the runner raised
INVALID = "invalid"  # a varied value was refused by the scenario's validation
WORKER_DIED = "worker_died"  # the worker process died on every attempt
CAMPAIGN_FAILURES = (ERROR, INVALID, WORKER_DIED)

FIXED_COLUMNS = ("run_id", "index", "controller", "grid_point", "sample", "seed")
TAIL_COLUMNS = ("end_reason", "failed", "message", "wall_time", "worker", "spec_hash")


@dataclass(frozen=True)
class RunOutcome:
    """What a runner reports: indicator values, why the run ended, and a human-readable detail."""

    indicators: dict[str, float] = field(default_factory=dict)
    end_reason: str = EndReason.TIME_UP.value
    message: str = ""


def is_failure(end_reason: str) -> bool:
    """True for a failed end reason of the simulation or of the campaign machinery."""
    if end_reason in CAMPAIGN_FAILURES:
        return True
    try:
        return EndReason(end_reason).failed
    except ValueError:
        return True  # an unknown reason is not a success we can vouch for


def outcome_from_result(result) -> RunOutcome:
    """Reduce a :class:`~slungload.sim.result.Result` to its indicators and end reason."""
    from slungload.metrics.indicators import compute_indicators

    reason = result.end_reason.value if isinstance(result.end_reason, Enum) else str(result.end_reason)
    try:
        indicators = compute_indicators(result)
    except Exception as exc:  # a failed run may be too short to measure; keep its reason
        return RunOutcome({}, reason, f"{result.message}; indicators failed: {type(exc).__name__}: {exc}")
    return RunOutcome(dict(indicators), reason, result.message)


def default_runner(scenario: Scenario) -> RunOutcome:
    """Fly ``scenario`` with ``slungload.sim.run`` and compute its indicators."""
    from slungload.sim import run

    return outcome_from_result(run(scenario))


def run_scenario(base: Scenario, run: RunSpec) -> Scenario:
    """The scenario of ``run``: the base with its controller, varied values and seed."""
    return scenario_with(base, run.params, controller=run.controller, **{"sim.seed": run.seed})


def flat_params(params: dict[str, Any]) -> dict[str, Any]:
    """One scalar column per varied value; a vector value becomes ``path[i]`` columns."""
    out: dict[str, Any] = {}
    for path, v in params.items():
        arr = np.asarray(v, dtype=object)
        if arr.ndim == 0:
            out[path] = v
        else:
            for idx in np.ndindex(arr.shape):
                out[path + "".join(f"[{i}]" for i in idx)] = arr[idx]
    return out


def _row(run: RunSpec, spec_hash: str, indicators: dict, keep, reason: str, message: str,
         wall_time: float) -> dict:
    row: dict[str, Any] = {"run_id": run.run_id, "index": run.index, "controller": run.controller,
                           "grid_point": run.grid_point, "sample": run.sample, "seed": run.seed}
    row.update(flat_params(run.params))
    names = keep if keep is not None else sorted(indicators)
    for name in names:
        try:
            row[name] = float(indicators.get(name, math.nan))
        except (TypeError, ValueError):
            row[name] = math.nan
    row.update(end_reason=reason, failed=is_failure(reason), message=message[:2000],
               wall_time=wall_time, worker=f"{socket.gethostname()}:{os.getpid()}", spec_hash=spec_hash)
    return row


def execute_run(base: Scenario, run: RunSpec, runner: Callable, keep: tuple[str, ...] | None,
                spec_hash: str) -> dict:
    """Fly one run and return its table row.

    Never raises for a problem of the run itself (recorded as ``error`` or ``invalid``); an
    ImportError propagates, since it would fail every run the same way.
    """
    t0 = time.perf_counter()
    try:
        scenario = run_scenario(base, run)
    except ScenarioError as exc:
        return _row(run, spec_hash, {}, keep, INVALID, str(exc), time.perf_counter() - t0)
    try:
        out = runner(scenario)
        if not isinstance(out, RunOutcome):
            out = outcome_from_result(out)
    except ImportError:
        raise  # a missing module is the installation's fault, not this run's: stop the campaign
    except Exception as exc:
        where = traceback.extract_tb(exc.__traceback__)[-1]
        msg = f"{type(exc).__name__}: {exc} (at {os.path.basename(where.filename)}:{where.lineno})"
        return _row(run, spec_hash, {}, keep, ERROR, msg, time.perf_counter() - t0)
    reason = out.end_reason.value if isinstance(out.end_reason, Enum) else str(out.end_reason)
    return _row(run, spec_hash, out.indicators, keep, reason, out.message, time.perf_counter() - t0)


def worker_died_row(run: RunSpec, spec_hash: str, keep, detail: str) -> dict:
    """Row of a run whose worker process died on every attempt."""
    return _row(run, spec_hash, {}, keep, WORKER_DIED, detail, math.nan)
