"""Compile (or load) the package's numba kernels into the on-disk cache: one group of short flights.

``python tests/warm_kernels.py GROUP`` with GROUP 'pointmass' or 'hifi'. tests/conftest.py runs
the two groups in two processes side by side before a broad test session, so that the kernels'
cold compile (most of a cold suite, docs/performance.md) uses both cores instead of one; the
tests then load the kernels from the cache. The flights are the tests' own kinds (both plants,
both loops, every built-in controller, the on-board estimator) and as short as compiling allows:
they check nothing. The callees the two compiled loops share (the CTC and SDC updates, the link,
the reference) come first in the point-mass group and the hi-fi plant and flight stacks first in
the hi-fi group, so each group mostly finds the other's kernels cached when it needs them (a
kernel both compile at once is compiled twice, no harm done). The groups cost about the same
(cold: 107 s of CPU for the point-mass group, 130 s for the hi-fi one; warm: ~2 s each).
"""
from __future__ import annotations

import sys
import time


def _fly(**over) -> None:
    from slungload import load_scenario
    from slungload.sim import run

    run(load_scenario("tc1", **over))


HIFI = {"model": "hifi", "sim.t_final": 0.05}
ESTIMATOR = {"controller": "sdc", "sensors.payload_source": "estimator"}


def pointmass() -> None:
    pm = {"model": "pointmass", "sim.t_final": 0.05}
    for engine in ("fast", "reference"):
        for controller in ("ctc", "sdc"):
            _fly(controller=controller, **pm, **{"sim.engine": engine})
    # last, for balance: by now the hi-fi group has cached the plant and the flight stacks this
    # flight also needs, and the compiled hi-fi loop will find the estimator's kernels cached
    _fly(**HIFI, **ESTIMATOR, **{"sim.engine": "reference"})


def hifi() -> None:
    for engine in ("reference", "fast"):
        for controller in ("vc", "ctc", "sdc"):
            _fly(controller=controller, **HIFI, **{"sim.engine": engine})
    _fly(**HIFI, **ESTIMATOR, **{"sim.engine": "fast"})


GROUPS = {"pointmass": pointmass, "hifi": hifi}

if __name__ == "__main__":
    t0 = time.perf_counter()
    GROUPS[sys.argv[1]]()
    print(f"warm {sys.argv[1]}: {time.perf_counter() - t0:.1f} s wall, {time.process_time():.1f} s CPU")
