"""Progress on stderr: the ETA of a batch of runs, and progress bars for long single tasks.

:class:`RunEta` is the estimate ``slungload reproduce``, ``frontier`` and ``campaign`` print.
:func:`bar` is a tqdm progress bar on stderr that shows only when stderr is a terminal
(``tune``'s generations, a hi-fi ``run``'s simulated seconds); elsewhere it is a silent no-op,
so nothing reaches a log or a pipe, and never stdout (``--json`` output stays clean).
"""
from __future__ import annotations

import math
import sys
import time
from typing import Callable, TextIO


class RunEta:
    """Remaining wall time of a batch of runs flown by ``workers`` parallel workers.

    Each run has a size: its planned simulated seconds (1 per run to count runs). The cost c,
    wall seconds per unit of size on one worker, is Σ wall / Σ size over the finished runs that
    *started after the first run finished*. A run that started before that was the first of its
    worker: it paid for the worker's start-up and, on a cold kernel cache, for the compile (a
    minute or more per process), which once made the ETA read 56:25 with two minutes left
    (issue 17). A run's start is its finish time less its own wall time; no other run can start
    before the first finish, since a worker takes its next run only when its current one ends.

    The estimate is ``c × (size of the unfinished runs) / min(workers, unfinished runs)``, made at
    the last finish and counted down since. It ignores how far the runs in flight had got at that
    finish, so it errs late, by at most one run. NaN (printed "?") until a run that started after
    the first finish has finished.

    Parameters
    ----------
    sizes : sizes of every run to fly (sim seconds, or 1 each)
    workers : parallel workers (>= 1)
    clock : time source [s] (tests pass their own)
    """

    START_TOLERANCE_S = 1.0  # a finish is seen in the parent a little after it happened [s]

    def __init__(self, sizes, workers: int, clock: Callable[[], float] = time.monotonic):
        sizes = [float(s) for s in sizes]
        if any(not (math.isfinite(s) and s >= 0) for s in sizes):
            raise ValueError(f"sizes = {sizes!r}: every size must be a finite number >= 0")
        self.clock = clock
        self.t0 = clock()
        self.workers = max(1, int(workers))
        self.left_runs = len(sizes)
        self.left_size = sum(sizes)
        self.mean_size = self.left_size / len(sizes) if sizes else 0.0
        self.first_finish: float | None = None
        self.last_finish: float | None = None
        self.clean_wall = 0.0
        self.clean_size = 0.0
        self.clean_runs = 0

    def finished(self, size: float | None = None, wall: float = math.nan, now: float | None = None) -> None:
        """A run of ``size`` (default: the mean size) finished after ``wall`` seconds of its own."""
        now = self.clock() if now is None else now
        size = self.mean_size if size is None or not math.isfinite(size) else float(size)
        self.left_runs = max(0, self.left_runs - 1)
        self.left_size = max(0.0, self.left_size - size)
        if self.first_finish is None:
            self.first_finish = now
        self.last_finish = now
        if math.isfinite(wall) and wall >= 0 and size > 0 and \
                now - wall >= self.first_finish - self.START_TOLERANCE_S and now > self.first_finish:
            self.clean_wall += wall
            self.clean_size += size
            self.clean_runs += 1

    @property
    def cost(self) -> float:
        """Wall seconds per unit of size on one worker (NaN while unknown)."""
        return self.clean_wall / self.clean_size if self.clean_size > 0 else math.nan

    def eta(self, now: float | None = None) -> float:
        """Seconds until the last run finishes (0 when none is left, NaN while unknown)."""
        if self.left_runs == 0:
            return 0.0
        c = self.cost
        if not math.isfinite(c):
            return math.nan
        now = self.clock() if now is None else now
        at_last = c * self.left_size / min(self.workers, self.left_runs)
        return max(0.0, at_last - (now - self.last_finish))

    def runs_per_minute(self) -> float:
        """The batch's throughput without start-up: workers / (cost × mean size) [runs/min]."""
        c = self.cost
        if not (math.isfinite(c) and c > 0 and self.mean_size > 0):
            return math.nan
        return 60.0 * self.workers / (c * self.mean_size)


def clock_text(s: float) -> str:
    """``m:ss`` or ``h:mm:ss``; ``?`` for NaN."""
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def is_tty(stream: TextIO | None) -> bool:
    try:
        return bool(stream is not None and stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def bar(total=None, desc: str = "", unit: str = "it", stream: TextIO | None = None, **kwargs):
    """A tqdm progress bar on ``stream`` (default stderr), shown only when it is a terminal.

    Elsewhere (a log file, a pipe, CI) the bar is disabled: its methods do nothing, so callers
    need no test of their own.
    """
    from tqdm import tqdm

    stream = sys.stderr if stream is None else stream
    return tqdm(total=total, desc=desc, unit=unit, file=stream, disable=not is_tty(stream), leave=False,
                dynamic_ncols=True, **kwargs)
