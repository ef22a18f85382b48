"""Expand a campaign into its deterministic list of runs.

Runs are ordered grid point, then random sample, then controller, so a campaign stopped early
holds comparable runs of every controller. Randomness is keyed, never sequential: with the
campaign seed ``s``,

* the simulation seed (``sim.seed``) of sample ``k`` comes from ``SeedSequence(s, spawn_key=(k, 0))``;
* the draw of random field ``p`` for sample ``k`` comes from its own
  ``Generator(PCG64(SeedSequence(s, spawn_key=(k, 1, crc32(p)))))``.

``SeedSequence(s, spawn_key=(k,))`` is exactly ``SeedSequence(s).spawn(k + 1)[k]``; keying the
streams this way makes run k's values independent of worker count, execution order, machine,
the number of samples and of which other fields are varied. Every controller and every grid
point flies sample k with the same draws and noise (common random numbers), so differences
between them are differences of controller or grid value, not of luck.
"""
from __future__ import annotations

import itertools
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slungload.campaign.spec import CampaignSpec, _plain

_SIM_SEED_STREAM = 0
_PARAM_STREAM = 1


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign. ``params`` maps each varied dotted path to its value."""

    index: int  # position in the plan (0-based)
    run_id: str  # stable name, e.g. 'ctc-g002-s0017'
    controller: str
    grid_point: int
    sample: int
    seed: int  # sim.seed of this run
    params: dict[str, Any] = field(default_factory=dict)


def sample_seed(campaign_seed: int, sample: int) -> int:
    """``sim.seed`` of random sample ``sample``: 52 bits of SeedSequence(seed, spawn_key=(k, 0)).

    52 bits, not 64: the scenario validates numbers through float, exact only below 2**53, and
    52 bits keep seed collisions negligible even for 10^5 samples.
    """
    ss = np.random.SeedSequence(campaign_seed, spawn_key=(sample, _SIM_SEED_STREAM))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(12))


def parameter_rng(campaign_seed: int, sample: int, path: str) -> np.random.Generator:
    """The generator that draws field ``path`` for sample ``sample`` (its own stream)."""
    key = zlib.crc32(path.encode())
    return np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(campaign_seed, spawn_key=(sample, _PARAM_STREAM, key))))


def _run_id(controller: str, g: int, k: int, spec: CampaignSpec) -> str:
    parts = [controller]
    if spec.grid:
        parts.append(f"g{g:0{max(3, len(str(spec.n_grid_points - 1)))}d}")
    if "monte_carlo" in spec.modes:
        parts.append(f"s{k:0{max(4, len(str(spec.samples - 1)))}d}")
    return "-".join(parts)


def expand(spec: CampaignSpec) -> list[RunSpec]:
    """Every run of ``spec``, in plan order. Pure: the same spec gives the same list."""
    grid = spec.grid
    grid_points = list(itertools.product(*[v.grid_values() for v in grid])) if grid else [()]
    runs: list[RunSpec] = []
    for g, point in enumerate(grid_points):
        for k in range(spec.samples):
            params = {v.path: _plain(val) for v, val in zip(grid, point)}
            for v in spec.random:
                params[v.path] = v.sample(parameter_rng(spec.seed, k, v.path))
            if "sim.seed" in params:
                seed = int(params["sim.seed"])
            elif "sim.seed" in spec.overrides:  # the file fixes one seed for every run
                seed = int(spec.base.sim.seed)
            else:
                seed = sample_seed(spec.seed, k)
            for c in spec.controllers:
                runs.append(RunSpec(index=len(runs), run_id=_run_id(c, g, k, spec), controller=c,
                                    grid_point=g, sample=k, seed=seed, params=dict(params)))
    return runs
