"""Session set-up: the numba kernels compiled on both cores before a broad test session.

On a cold cache most of the suite's time is numba compiling kernels at their first call, in the
one pytest process, on one core (docs/performance.md, "Numba's cache"). When the session holds at
least WARMUP_MIN_TESTS tests, two processes fly tests/warm_kernels.py's two groups of short
flights side by side first; they write the kernels to the on-disk cache, and the tests load them
(~2 s of CPU per process on a warm cache). The same package the tests import is flown (its folder
goes first on the children's PYTHONPATH), so the cache directory is the tests' own.

SLUNGLOAD_TEST_WARMUP=0 skips the warm-up, =1 runs it for any session. A failed warm-up is
reported and the session goes on: the tests then compile what they need themselves.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

WARMUP_MIN_TESTS = 200  # below this (a file, a -k selection) compiling what is used is cheaper
WARMUP_TIMEOUT_S = 1200.0
_WARM = Path(__file__).resolve().parent / "warm_kernels.py"


def _warm_up() -> str:
    import slungload

    pkg_root = str(Path(slungload.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=pkg_root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    procs = {g: subprocess.Popen([sys.executable, str(_WARM), g], env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True) for g in ("pointmass", "hifi")}
    failed, done = [], []
    for g, p in procs.items():
        try:
            out, _ = p.communicate(timeout=max(1.0, WARMUP_TIMEOUT_S - (time.perf_counter() - t0)))
        except subprocess.TimeoutExpired:
            p.kill()
            out, _ = p.communicate()
        last = out.strip().splitlines()[-1] if out and out.strip() else ""
        if p.returncode != 0:
            failed.append(f"{g} (exit {p.returncode}): {last}")
        else:
            done.append(last)
    took = time.perf_counter() - t0
    if failed:
        return f"numba warm-up failed after {took:.0f} s, the tests compile themselves: {'; '.join(failed)}"
    return f"numba warm-up: {took:.1f} s ({'; '.join(done)})"


def pytest_collection_finish(session):
    mode = os.environ.get("SLUNGLOAD_TEST_WARMUP", "")
    if mode == "0" or session.config.option.collectonly:
        return
    if mode != "1" and len(session.items) < WARMUP_MIN_TESTS:
        return
    line = _warm_up()
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.write_line(line)
