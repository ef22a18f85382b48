"""Where numba caches the compiled kernels: a directory keyed by a hash of the kernel sources.

Why. numba's ``cache=True`` keys each cached kernel by its own source file's modification
time and size only. A kernel that calls (and inlines) a function of ANOTHER file keeps its
stale cached machine code when only that other file changes: e.g. editing the rotor inflow
solver in ``model/rotor.py`` leaves ``model/hifi.py``'s cached right-hand side running the
old solver until hifi's cache is deleted. Keying the whole cache directory by a hash of every
package file that defines kernels makes any such edit start from a clean cache.

Policy (applied once, by ``slungload/__init__.py``, before any kernel is compiled):

- ``NUMBA_CACHE_DIR`` set by the user: left alone (numba then has the problem above);
- ``SLUNGLOAD_NUMBA_CACHE=default``: nothing is set (numba's ``__pycache__`` beside the sources);
- otherwise ``NUMBA_CACHE_DIR = <cache root>/numba-<hash>``, cache root
  ``$SLUNGLOAD_CACHE_DIR`` or ``$XDG_CACHE_HOME/slungload`` or ``~/.cache/slungload``. Older
  ``numba-*`` siblings beyond the newest :data:`KEEP` that have not been touched for
  :data:`PRUNE_AGE_S` are removed (each import touches its own directory, so one in use by
  a running process is recent).

The hash covers the files whose text contains ``njit`` (the kernel modules), so editing a
report or campaign module does not force a recompile. A cold compile of every kernel takes
about a minute on the project's 2-core machine; docs/performance.md has the figures.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import sys
import time
from pathlib import Path

KEEP = 4  # newest cache directories always kept
PRUNE_AGE_S = 6 * 3600.0  # older ones removed once untouched this long [s] (every import touches its own)
_PACKAGE = Path(__file__).resolve().parents[1]


def _python_files(root: Path) -> list[Path]:
    """Every .py file under root, __pycache__ (thousands of cache files) not entered."""
    out = []
    stack = [str(root)]
    while stack:
        with os.scandir(stack.pop()) as it:
            for e in it:
                if e.is_dir(follow_symlinks=False):
                    if e.name != "__pycache__":
                        stack.append(e.path)
                elif e.name.endswith(".py"):
                    out.append(Path(e.path))
    return sorted(out)


def kernel_source_hash(package_dir: Path = _PACKAGE) -> str:
    """sha256 (first 16 hex digits) of the relative paths and contents of the kernel modules."""
    h = hashlib.sha256()
    for path in _python_files(package_dir):
        data = path.read_bytes()
        if b"njit" in data:
            h.update(path.relative_to(package_dir).as_posix().encode())
            h.update(b"\0")
            h.update(data)
    h.update(sys.version.encode())  # a cache is only valid for one interpreter
    return h.hexdigest()[:16]


def cache_root() -> Path:
    if os.environ.get("SLUNGLOAD_CACHE_DIR"):
        return Path(os.environ["SLUNGLOAD_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "slungload"


def _prune(root: Path, current: Path) -> None:
    try:
        dirs = sorted((d for d in root.glob("numba-*") if d.is_dir() and d != current),
                      key=lambda d: d.stat().st_mtime, reverse=True)
        now = time.time()
        for d in dirs[KEEP - 1:]:
            if now - d.stat().st_mtime > PRUNE_AGE_S:
                shutil.rmtree(d, ignore_errors=True)
    except OSError:
        pass  # pruning is housekeeping: never fail an import for it


def configure_numba_cache() -> str | None:
    """Apply the policy above; returns the directory set, or None when left to the user/numba."""
    if os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("SLUNGLOAD_NUMBA_CACHE", "").lower() == "default":
        return None
    try:
        root = cache_root()
        target = root / f"numba-{kernel_source_hash()}"
        target.mkdir(parents=True, exist_ok=True)
        os.utime(target)  # mark it in use, for the pruning of other processes
    except OSError:
        return None  # unwritable home: numba's default location
    _prune(root, target)
    os.environ["NUMBA_CACHE_DIR"] = str(target)
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before slungload: its config was read already
        numba.config.CACHE_DIR = str(target)
    return str(target)
