"""slungload: simulation and control of multirotor teams carrying a cable-suspended load.

Implements Costantini, de Angelis, Giulietti, "Two-Time-Scale Cooperative UAV Transportation
of a Cable-Suspended Load: A Minimal Swing Approach", Drones 2025, 9(8), 559.
"""
__version__ = "0.1.0"

from slungload.sim.fast_cache import configure_numba_cache as _configure_numba_cache  # noqa: E402

_configure_numba_cache()  # numba cache keyed by the kernel sources, before any kernel is compiled

from slungload.scenario.loader import load_scenario  # noqa: E402,F401
