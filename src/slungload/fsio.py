"""Safe file output shared by the command line, the campaign store and the reports.

* :func:`atomic_path` writes to a temporary name beside the target and renames it into place,
  so a reader (or a process killed mid-write, or a full disk) never leaves a half-written file
  under the real name; the temporary file is removed when writing fails.
* :func:`check_output_dir` checks, before any work, that a folder can be created and written.
* :func:`inside` tells whether a path stays inside a folder (no ``..`` or absolute escape).
"""
from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from slungload.scenario.spec import ScenarioError


class OutputError(ScenarioError):
    """An output place was refused (a file where a folder is needed, no permission, ...)."""


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it to ``path``, else remove it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def check_output_dir(folder: str | Path, option: str = "--out") -> Path:
    """Create ``folder`` if needed and prove it writable (a probe file); refuse with OutputError."""
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise OutputError(option, str(folder), "is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        for stale in out.glob(".slungload-probe-*"):  # left by a process killed between these lines
            stale.unlink(missing_ok=True)
        probe = out / f".slungload-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink(missing_ok=True)
    except OSError as exc:
        raise OutputError(option, str(folder), f"cannot write there ({exc.strerror or exc})") from None
    return out


def inside(path: str | Path, folder: str | Path) -> bool:
    """True if ``path`` resolves to ``folder`` or somewhere below it."""
    p, f = Path(path).resolve(), Path(folder).resolve()
    return p == f or f in p.parents
