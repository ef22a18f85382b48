"""Where numba caches the compiled kernels: a directory keyed by a hash of the kernel sources.

Why. numba's ``cache=True`` keys each cached kernel by its own source file's modification
time and size only. A kernel that calls (and inlines) a function of ANOTHER file keeps its
stale cached machine code when only that other file changes: e.g. editing the rotor inflow
solver in ``model/rotor.py`` leaves ``model/hifi.py``'s cached right-hand side running the
old solver until hifi's cache is deleted. Keying the cache directory by a hash of every
package file that defines kernels makes any such edit start from a clean cache.

How. numba picks a cache *locator* for each ``cache=True`` function when it is decorated
(``numba.core.caching.CacheImpl``: the first class of its ``_locator_classes`` whose
``from_function`` accepts the function). :func:`install` (called once by
``slungload/__init__.py``, before any kernel module is imported) puts
:class:`KeyedCacheLocator` first in that list. It accepts only functions defined in this
package's own files, so no other numba code in the process changes where it caches; it
sets no environment variable and no ``numba.config`` value, and writes nothing at import:
the directory is created (and its old siblings pruned) when the first kernel module is
imported. Policy:

- ``NUMBA_CACHE_DIR`` set by the user (numba's ``config.CACHE_DIR``): the locator declines,
  numba's own locator uses that directory (numba then has the problem above);
- ``SLUNGLOAD_NUMBA_CACHE=default``: the locator declines (numba's ``__pycache__`` beside
  the sources);
- otherwise ``<cache root>/numba-<hash>``, cache root ``$SLUNGLOAD_CACHE_DIR`` or
  ``$XDG_CACHE_HOME/slungload`` or ``~/.cache/slungload``, with numba's own per-source-folder
  subdirectories inside. Older ``numba-*`` siblings beyond the newest :data:`KEEP` that have
  not been touched for :data:`PRUNE_AGE_S` are removed (each process touches its own
  directory, so one in use by a running process is recent).

The hash covers the files that define kernels (:func:`defines_kernels`: a numba decorator
line, or a kernel made by calling the decorator), so editing a report or campaign module, or
this one, does not force a recompile. A cold compile of every kernel takes
about a minute on the project's 2-core machine; docs/performance.md has the figures.
"""
from __future__ import annotations

import functools
import hashlib
import os
import re
import shutil
import sys
import time
from pathlib import Path

KEEP = 4  # newest cache directories always kept
PRUNE_AGE_S = 6 * 3600.0  # older ones removed once untouched this long [s] (every process touches its own)
_PACKAGE = Path(__file__).resolve().parent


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


_KERNEL_RE = re.compile(rb"^\s*@njit\b|=\s*njit\(", re.M)


def defines_kernels(source: bytes) -> bool:
    """Whether a module's source defines a numba kernel (an ``@njit`` line, or the decorator called
    on a function and assigned); a module that only mentions the word, as this one, does not."""
    return _KERNEL_RE.search(source) is not None


def kernel_source_hash(package_dir: Path = _PACKAGE) -> str:
    """sha256 (first 16 hex digits) of the relative paths and contents of the kernel modules."""
    h = hashlib.sha256()
    for path in _python_files(package_dir):
        data = path.read_bytes()
        if defines_kernels(data):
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


def _prune(root: Path, current: Path, pattern: str = "numba-*") -> None:
    """Remove the ``pattern`` siblings of ``current`` beyond the newest :data:`KEEP` untouched for
    :data:`PRUNE_AGE_S` (the kernels' directories; the planners' too, control/plancache.py)."""
    try:
        dirs = sorted((d for d in root.glob(pattern) if d.is_dir() and d != current),
                      key=lambda d: d.stat().st_mtime, reverse=True)
        now = time.time()
        for d in dirs[KEEP - 1:]:
            if now - d.stat().st_mtime > PRUNE_AGE_S:
                shutil.rmtree(d, ignore_errors=True)
    except OSError:
        pass  # pruning is housekeeping: never fail a kernel import for it


def policy_declines() -> bool:
    """True when the user chose the cache location (``NUMBA_CACHE_DIR``) or numba's default."""
    from numba.core import config

    return bool(config.CACHE_DIR or os.environ.get("NUMBA_CACHE_DIR")) \
        or os.environ.get("SLUNGLOAD_NUMBA_CACHE", "").lower() == "default"


@functools.lru_cache(maxsize=1)
def keyed_cache_dir() -> str | None:
    """``<cache root>/numba-<hash>``, created, touched and its old siblings pruned, once per
    process; None when it cannot be written (numba's default location is used then)."""
    try:
        root = cache_root()
        target = root / f"numba-{kernel_source_hash()}"
        target.mkdir(parents=True, exist_ok=True)
        os.utime(target)  # mark it in use, for the pruning of other processes
    except OSError:
        return None
    _prune(root, target)
    return str(target)


def _claims(py_file: str) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(_PACKAGE)
    except (OSError, ValueError):
        return False


def _locator_base():
    from numba.core import caching

    return getattr(caching, "UserProvidedCacheLocator", None) or caching._UserProvidedCacheLocator


def _make_locator_class():
    base = _locator_base()

    class KeyedCacheLocator(base):
        """numba's user-provided-directory locator, with the keyed directory, for this package only."""

        def __init__(self, py_func, py_file, cache_dir):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(cache_dir, self.get_suitable_cache_subpath(py_file))

        @classmethod
        def from_function(cls, py_func, py_file):
            if not _claims(py_file) or policy_declines() or not os.path.exists(py_file):
                return None
            cache_dir = keyed_cache_dir()
            if cache_dir is None:
                return None
            self = cls(py_func, py_file, cache_dir)
            try:
                self.ensure_cache_path()
            except OSError:
                return None  # unwritable: the next locator (numba's) takes the function
            return self

    return KeyedCacheLocator


_INSTALLED: list = []


def install() -> None:
    """Put :class:`KeyedCacheLocator` first among numba's cache locators (once per process)."""
    if _INSTALLED:
        return
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    cls = _make_locator_class()
    impl._locator_classes = [cls, *impl._locator_classes]
    _INSTALLED.append(cls)


def locator_class():
    """The installed locator class (None before :func:`install`)."""
    return _INSTALLED[0] if _INSTALLED else None


# --------------------------------------------------------------------------- is the cache cold?
# The one line a command writes on stderr before numba compiles this package's kernels (issue 17).
COMPILE_MESSAGE = ("compiling numba kernels ... (once per machine and slungload version, about a minute "
                   "per process on 2 cores; cached after that)")
LOOP_KERNELS = {"hifi": "hifi_chunk", "pointmass": "pointmass_chunk"}  # sim/fast_loops.py, per plant
_ANNOUNCED: list = []  # once per process: the message has been written
_ENABLED: list = []  # this process announces compiles (the CLI, a progress line): its workers do too


def kernel_cached(dispatcher) -> bool | None:
    """Whether numba's on-disk cache holds ``dispatcher`` compiled for this machine from its source
    as it is now: numba's own index, read as ``Dispatcher.compile`` reads it before compiling
    (its source stamp, numba version, the bytecode hash and this CPU's codegen key must match).

    True: at least one signature is cached, so a call loads it instead of compiling; False: a
    call compiles; None: not a cached kernel, or numba's cache layout is not the one known here.
    """
    try:
        cache = dispatcher._cache
        index = cache._cache_file._load_index()  # {} when absent, stale (source stamp) or of another numba
        codegen = dispatcher.targetctx.codegen()
        want = cache._index_key(None, codegen)[1:]  # (codegen.magic_tuple(), bytecode hashes)
    except (AttributeError, TypeError, OSError, EOFError, ValueError, ImportError):
        return None
    return any(isinstance(k, tuple) and tuple(k[1:]) == tuple(want) for k in index)


def loop_kernels_cached(models=("hifi",)) -> bool | None:
    """Whether the compiled loop of every plant in ``models`` ('hifi', 'pointmass') is cached
    (:func:`kernel_cached` of ``sim/fast_loops``' chunk kernels, which inline or call every
    kernel a flight runs). None when that cannot be told."""
    from slungload.sim import fast_loops

    states = [kernel_cached(getattr(fast_loops, LOOP_KERNELS[m])) for m in dict.fromkeys(models)]
    if any(s is None for s in states):
        return None
    return all(states)


@functools.lru_cache(maxsize=1)
def batch_key() -> str:
    """This process's key for "said once across its worker processes" (pid and start time)."""
    return f"{os.getpid()}-{time.time_ns()}"


def _marker(batch: str) -> Path:
    """The batch's marker, in the cache root beside the kernels (the one place outside ``--out``
    the package writes), not the system's temp folder."""
    return cache_root() / f"compiling-{batch}"


def _prune_markers(root: Path, now: float | None = None) -> None:
    """Remove ``compiling-*`` markers untouched for :data:`PRUNE_AGE_S`: a batch whose parent was
    killed before :func:`release` leaves its marker behind, and nothing else would remove it."""
    now = time.time() if now is None else now
    try:
        for m in root.glob("compiling-*"):
            try:
                if now - m.stat().st_mtime > PRUNE_AGE_S:
                    m.unlink()
            except OSError:
                pass
    except OSError:
        pass


def _claim(batch: str) -> bool:
    """True for the first process of ``batch`` to ask (an O_EXCL marker file); True when that cannot be told."""
    try:
        marker = _marker(batch)
        marker.parent.mkdir(parents=True, exist_ok=True)
        _prune_markers(marker.parent)
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
        return True
    except FileExistsError:
        return False
    except OSError:
        return True


def worker_batch() -> str | None:
    """The key a pool's workers announce their compiles under (:func:`announce_compiles`), or
    None when this process does not announce (a library call without progress: workers stay quiet)."""
    return batch_key() if _ENABLED else None


def release(batch: str | None = None) -> None:
    """Remove the marker of ``batch`` (default this process's), once its workers are done."""
    try:
        _marker(batch or batch_key()).unlink(missing_ok=True)
    except OSError:
        pass


def say_compiling(stream=None, batch: str | None = None) -> bool:
    """Write :data:`COMPILE_MESSAGE` on ``stream`` (default stderr), once per process and, with a
    ``batch`` key, once across the processes sharing it (a parent and its pool); True if written now."""
    if _ANNOUNCED:
        return False
    _ANNOUNCED.append(True)
    if batch is not None and not _claim(batch):
        return False
    try:
        print(COMPILE_MESSAGE, file=stream if stream is not None else sys.stderr, flush=True)
    except (OSError, ValueError):
        pass  # a closed stderr never stops a command
    return True


def announce_if_cold(models=("hifi",), stream=None) -> bool:
    """Before worker processes fly ``models``: :func:`say_compiling` when their loop is not cached
    at all. Workers started by ``campaign/backends.py`` also listen (:func:`announce_compiles`
    with this process's :func:`batch_key`), for what this look cannot see: a new signature of a
    cached kernel (another controller's arrays). One line in all. True if said here."""
    _ENABLED.append(True)
    try:
        cached = loop_kernels_cached(models)
    except Exception:  # a look at the cache never stops a command
        cached = None
    return cached is False and say_compiling(stream, batch=batch_key())


def announce_compiles(stream=None, batch: str | None = None) -> None:
    """Say :data:`COMPILE_MESSAGE` the moment this process first compiles one of this package's
    kernels: a listener on numba's ``numba:compile`` event, which ``Dispatcher.compile`` raises
    only after the on-disk cache had no entry for the signature (a cache hit raises none). Once
    per process, and once per ``batch`` (default: this process's own key)."""
    from numba.core import event

    _ENABLED.append(True)
    cls = _listener_class()
    if any(isinstance(x, cls) for x in getattr(event, "_registered", {}).get("numba:compile", ())):
        return
    event.register("numba:compile", cls(stream, batch or batch_key()))


def _is_ours(dispatcher) -> bool:
    mod = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
    return mod == "slungload" or mod.startswith("slungload.")


def _make_listener_class():
    from numba.core import event

    class CompileListener(event.Listener):
        def __init__(self, stream=None, batch=None):
            self.stream, self.batch = stream, batch

        def on_start(self, ev):
            data = ev.data if isinstance(ev.data, dict) else {}
            if not _ANNOUNCED and _is_ours(data.get("dispatcher")):
                say_compiling(self.stream, self.batch)

        def on_end(self, ev):
            pass

    return CompileListener


@functools.lru_cache(maxsize=1)
def _listener_class():
    """The listener class, built on first use (numba is not imported with this module)."""
    return _make_listener_class()
