"""The planners' plans, kept per process and on disk: a swing-optimal or closed-loop-optimal plan
is a linear programme (or a bisection of them) that takes seconds to a minute, and the same plan
is asked for by every run, every worker process and every later command that flies it.

``memo(kind, key, compute)`` returns the plan of ``key`` (the planner's whole input: the
loop's matrices, the segment, the bounds, the grid), from this process's memory, else from
``<cache root>/plans-<hash>/<kind>-<key hash>.pkl``, else computes it and writes it there (by a
rename, so concurrent workers never read half a file). The cache root is the kernels'
(:func:`slungload.kernel_cache.cache_root`: ``$SLUNGLOAD_CACHE_DIR``, ``$XDG_CACHE_HOME/slungload``
or ``~/.cache/slungload``); ``<hash>`` covers the planners' own source files
(:data:`PLANNER_FILES`), so a change to how plans are made starts an empty directory, while a
change to the plant or the controller changes the key itself (the loop's matrices are in it).
``SLUNGLOAD_PLAN_CACHE=off`` keeps plans in memory only. A file that cannot be read is computed
again; a directory that cannot be written leaves the plan in memory only. Older ``plans-*``
directories are pruned as the kernels' are (the newest four kept, the rest once 6 hours untouched).
"""
from __future__ import annotations

import functools
import hashlib
import os
import pickle
from pathlib import Path
from typing import Callable

PLANNER_FILES = ("control/clplan.py", "control/shaping.py", "control/plancache.py", "analysis/reference_loop.py")
_PACKAGE = Path(__file__).resolve().parent.parent
_MEMO: dict = {}


@functools.lru_cache(maxsize=1)
def planner_source_hash() -> str:
    """sha256 (first 16 hex digits) of the planners' source files."""
    h = hashlib.sha256()
    for rel in PLANNER_FILES:
        h.update(rel.encode())
        h.update((_PACKAGE / rel).read_bytes())
    return h.hexdigest()[:16]


def plan_dir() -> Path | None:
    """Where plans are kept on disk, or None (``SLUNGLOAD_PLAN_CACHE=off``)."""
    if os.environ.get("SLUNGLOAD_PLAN_CACHE", "").strip().lower() in ("0", "off", "false", "no"):
        return None
    from slungload.kernel_cache import cache_root

    return cache_root() / f"plans-{planner_source_hash()}"


_TOUCHED: set = set()


def _in_use(where: Path) -> None:
    """Once per process and directory: mark it in use and prune its old siblings, as the
    kernels' directories are (:func:`slungload.kernel_cache._prune`)."""
    if where in _TOUCHED:
        return
    _TOUCHED.add(where)
    from slungload.kernel_cache import _prune

    try:
        if where.is_dir():
            os.utime(where)
    except OSError:
        pass
    _prune(where.parent, where, "plans-*")


def memo(kind: str, key: tuple, compute: Callable[[], object]):
    """The plan of ``key`` (module docstring); ``kind`` names the planner."""
    k = (kind, key)
    if k in _MEMO:
        return _MEMO[k]
    where = plan_dir()
    if where is not None:
        _in_use(where)
    path = None if where is None else where / f"{kind}-{hashlib.sha256(repr(key).encode()).hexdigest()[:32]}.pkl"
    if path is not None and path.is_file():
        try:
            with open(path, "rb") as fh:
                _MEMO[k] = pickle.load(fh)
            return _MEMO[k]
        except Exception:  # noqa: BLE001  (truncated or from another version: computed again)
            pass
    value = compute()
    _MEMO[k] = value
    if path is not None:
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        try:
            where.mkdir(parents=True, exist_ok=True)
            with open(tmp, "wb") as fh:
                pickle.dump(value, fh, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        except OSError:  # read-only or full: the plan stays in memory
            try:
                tmp.unlink()
            except OSError:
                pass
    return value
