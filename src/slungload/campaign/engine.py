"""Run a campaign: plan, skip what is stored, execute the rest, store rows, summarise.

``run_campaign(spec, out_dir)`` is the one entry point; the CLI is a thin layer over it.
"""
from __future__ import annotations

import math
import os
import pickle
import re
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, TextIO

import pandas as pd

from slungload.campaign.backends import WorkerStartError, run_dask, run_local
from slungload.campaign.execute import default_runner
from slungload.campaign.plan import RunSpec, expand
from slungload.campaign.spec import CampaignError, CampaignSpec, load_campaign
from slungload.campaign.store import ResultStore
from slungload.campaign.summary import write_summary
from slungload.fsio import atomic_path


SCHEDULER_TIMEOUT_S = 10.0  # a Dask scheduler that does not answer within this is unreachable
_SCHEDULER_RE = re.compile(r"^((tcp|tls|ucx|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)(:\d{1,5})?/?$")


def check_scheduler(address) -> str:
    """Refuse a malformed ``--scheduler`` address before any work (the form: tcp://HOST:PORT)."""
    if not isinstance(address, str) or not _SCHEDULER_RE.match(address):
        raise CampaignError("--scheduler", address, "expected an address like tcp://10.0.0.5:8786")
    port = address.rstrip("/").rsplit(":", 1)[-1]
    if port.isdigit() and not 0 < int(port) < 65536:
        raise CampaignError("--scheduler", address, "the port must lie in 1..65535")
    return address


@dataclass(frozen=True)
class CampaignOutcome:
    """What :func:`run_campaign` did. ``table`` holds one row per stored run, in plan order."""

    out_dir: Path
    table: pd.DataFrame
    n_runs: int  # runs in the plan
    n_skipped: int  # already stored when the call began
    n_executed: int  # flown by this call
    n_failed: int  # failed rows in the table

    @property
    def complete(self) -> bool:
        return len(self.table) == self.n_runs


class Progress:
    """One status line on ``stream``: runs done / total, failures, rate and ETA.

    Rate and ETA are :class:`slungload.progress.RunEta`'s on the runs' planned simulated seconds
    (``sizes``, default 1 each): a worker's first run (its start-up, a cold kernel compile) does
    not set them.
    """

    def __init__(self, name: str, total: int, already: int, todo: int, stream: TextIO | None = None,
                 every: float = 2.0, sizes=None, workers: int = 1):
        from slungload.progress import RunEta

        self.name, self.total, self.already, self.todo = name, total, already, todo
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = every  # seconds between lines when not on a terminal
        self.done = self.failed = 0
        self.sizes = list(sizes) if sizes is not None else [1.0] * todo
        self.estimate = RunEta(self.sizes, workers)
        self._last = -math.inf

    def line(self) -> str:
        from slungload.progress import clock_text

        rate = self.estimate.runs_per_minute()
        eta = self.estimate.eta()
        rate_text = f"{rate:.1f} runs/min" if math.isfinite(rate) else "? runs/min"
        return (f"campaign {self.name}: {self.already + self.done}/{self.total} runs "
                f"({self.done} now, {self.failed} failed), {rate_text}, ETA {clock_text(eta)}")

    def update(self, row: dict, size: float | None = None) -> None:
        self.done += 1
        self.failed += bool(row.get("failed"))
        wall = row.get("wall_time", math.nan)
        self.estimate.finished(size, float(wall) if isinstance(wall, (int, float)) else math.nan)
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self.line() + "\x1b[K")
            self.stream.flush()
        elif now - self._last >= self.every or self.done == self.todo:
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self._last = now

    def close(self) -> None:
        if self.tty and self.done:
            self.stream.write("\n")
            self.stream.flush()


def _planned_seconds(spec: CampaignSpec, run: RunSpec) -> float:
    """The simulated seconds ``run`` asks for: a varied or overridden sim.t_final, else the base's."""
    try:
        return float(run.params.get("sim.t_final", spec.base.sim.t_final))
    except (TypeError, ValueError, AttributeError):
        return 1.0


def _models(spec: CampaignSpec, runs) -> tuple[str, ...]:
    """The plants ``runs`` fly (a varied ``model`` included)."""
    return tuple(dict.fromkeys(str(r.params.get("model", spec.base.model)) for r in runs))


def default_out_dir(spec: CampaignSpec) -> Path:
    return Path("out") / "campaigns" / spec.name


def run_campaign(spec: CampaignSpec | str | Path, out_dir: str | Path | None = None, *,
                 runner: Callable = default_runner, workers: int | None = None,
                 scheduler: str | None = None, dask_local: int | None = None, client=None,
                 max_runs: int | None = None, retry_failed: bool = False, max_retries: int = 2,
                 progress: bool | TextIO = True, on_row: Callable[[dict], None] | None = None,
                 mp_context: str | None = None, plots: bool = True, force: bool = False) -> CampaignOutcome:
    """Run every run of ``spec`` not yet stored in ``out_dir``, then write the summary.

    Parameters
    ----------
    spec : CampaignSpec, or the path of a campaign TOML file
    out_dir : folder for results (default ``out/campaigns/<name>``); reruns resume from it
    runner : picklable ``runner(scenario) -> RunOutcome | Result``; default flies ``slungload.sim.run``
    workers : local process-pool size (default ``os.cpu_count()``)
    scheduler : address of an existing Dask scheduler (``tcp://host:8786``); runs go there
    dask_local : start a Dask ``LocalCluster`` of this many single-thread worker processes
    client : an existing ``distributed.Client`` to use (takes precedence over the two above)
    max_runs : fly at most this many of the missing runs, then stop (the rest on a later call)
    retry_failed : fly again the stored runs that failed
    max_retries : times a run is retried after its worker process died
    progress : status line on stderr (True), on a given stream, or none (False)
    on_row : called in the parent with each finished row, after it is stored
    mp_context : multiprocessing start method of the local pool (default forkserver / spawn)
    plots : write the PNG figures
    force : write into a non-empty folder that is not a campaign folder (never needed to resume)

    Nothing is written outside ``out_dir``; no stored row is deleted; a folder holding rows of
    another spec is refused before any run (docs/campaigns.md, "What is kept, what is refused").
    """
    if not isinstance(spec, CampaignSpec):
        src = Path(spec)
        spec = load_campaign(src)
    else:
        src = Path(spec.source) if Path(spec.source).is_file() else None
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise CampaignError("--workers", workers, "must be a whole number >= 1")
    if dask_local is not None and (int(dask_local) != dask_local or dask_local < 1):
        raise CampaignError("--dask-local", dask_local, "must be a whole number >= 1")
    if sum(x is not None for x in (scheduler, dask_local, client)) > 1:
        raise CampaignError("--scheduler", scheduler, "give one of --scheduler, --dask-local (or a client)")
    if scheduler is not None:
        check_scheduler(scheduler)
    if max_runs is not None and (int(max_runs) != max_runs or max_runs < 0):
        raise CampaignError("max_runs", max_runs, "must be a whole number >= 0")
    out = Path(out_dir) if out_dir is not None else default_out_dir(spec)
    plan = expand(spec)
    keep = spec.indicators
    spec_hash = spec.spec_hash

    with ResultStore(out, spec, force=force) as store:
        if src is not None:
            with atomic_path(out / "campaign.toml") as tmp:
                shutil.copyfile(src, tmp)  # provenance beside the results
        stored = store.load()
        finished = set(stored["run_id"]) if len(stored) else set()
        if retry_failed and len(stored):
            finished -= set(stored.loc[stored["failed"].astype(bool), "run_id"])
        todo: list[RunSpec] = [r for r in plan if r.run_id not in finished]
        n_skipped = len(plan) - len(todo)
        if max_runs is not None:
            todo = todo[:max_runs]

        stream = None if progress is False else (sys.stderr if progress is True else progress)
        local = client is None and scheduler is None
        n_workers = (int(dask_local) if dask_local is not None else
                     min(int(workers or os.cpu_count() or 1), max(1, len(todo))))
        size_of = {r.run_id: _planned_seconds(spec, r) for r in todo}
        bar = Progress(spec.name, len(plan), n_skipped, len(todo), stream, sizes=list(size_of.values()),
                       workers=n_workers) if stream is not None else None
        if bar is not None and todo and local:  # remote Dask workers: their caches are not ours to read
            from slungload.kernel_cache import announce_if_cold

            announce_if_cold(_models(spec, todo), stream)
        n_executed = 0

        def record(row: dict) -> None:
            nonlocal n_executed
            store.add(row)
            n_executed += 1
            if bar is not None:
                bar.update(row, size_of.get(row.get("run_id")))
            if on_row is not None:
                on_row(row)

        try:
            if todo:
                _execute(todo, spec, runner, keep, spec_hash, record, workers=workers, scheduler=scheduler,
                         dask_local=dask_local, client=client, max_retries=max_retries, mp_context=mp_context)
        finally:
            if bar is not None:
                bar.close()
            store.flush(force=True)  # what finished is on disk even after an interrupt
        table = store.consolidate()

    write_summary(table, spec, out, n_runs=len(plan), plots=plots)
    n_failed = int(table["failed"].astype(bool).sum()) if len(table) else 0
    return CampaignOutcome(out_dir=out, table=table, n_runs=len(plan), n_skipped=n_skipped,
                           n_executed=n_executed, n_failed=n_failed)


def _execute(todo, spec, runner, keep, spec_hash, record, *, workers, scheduler, dask_local, client,
             max_retries, mp_context) -> None:
    if client is not None:
        run_dask(todo, spec.base, runner, keep, spec_hash, client=client, on_row=record, max_retries=max_retries)
        return
    if scheduler is not None or dask_local is not None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise CampaignError("--scheduler" if scheduler else "--dask-local", scheduler or dask_local,
                                "needs dask.distributed: pip install 'slungload[dask]'") from None
        if scheduler is not None:
            try:
                c = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
            except (OSError, TimeoutError, ValueError) as exc:
                raise WorkerStartError(f"--scheduler {scheduler}: cannot reach the Dask scheduler within "
                                       f"{SCHEDULER_TIMEOUT_S:g} s ({type(exc).__name__}: {exc})") from None
            with c:
                run_dask(todo, spec.base, runner, keep, spec_hash, client=c, on_row=record,
                         max_retries=max_retries)
        else:
            with LocalCluster(n_workers=int(dask_local), threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster) as c:
                run_dask(todo, spec.base, runner, keep, spec_hash, client=c, on_row=record,
                         max_retries=max_retries)
        return
    try:
        pickle.dumps(runner)
    except Exception as exc:
        raise CampaignError("runner", runner, f"must be picklable to reach worker processes ({exc}); "
                            "define it at module level") from None
    n = min(int(workers or os.cpu_count() or 1), len(todo))
    run_local(todo, spec.base, runner, keep, spec_hash, workers=n,
              on_row=record, max_retries=max_retries, mp_context=mp_context)
