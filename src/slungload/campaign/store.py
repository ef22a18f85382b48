"""The result store of one campaign output folder.

Layout of ``out/``::

    campaign.json            name, spec hash, source file, number of runs
    results/part-NNNNNN.parquet  rows as they finish, a few seconds' worth per part
    results.parquet          every row so far, one per run id (written by consolidate)

Rows are keyed by ``run_id`` and the campaign's ``spec_hash``: a folder holding results of a
different spec is refused, so a rerun never mixes two campaigns. Parts are written to a
temporary name and renamed, so a killed process leaves whole files only. A row waits in memory
only if a part was written less than ``flush_seconds`` before it; those few rows are what a
parent killed outright (SIGKILL) can lose.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pandas as pd

from slungload.campaign.spec import CampaignError, CampaignSpec

try:
    import fcntl
except ImportError:  # Windows: no advisory lock, a second writer is the user's business
    fcntl = None


class ResultStore:
    """Append-only Parquet parts plus a consolidated table, for one campaign spec."""

    def __init__(self, out_dir: str | Path, spec: CampaignSpec, *, flush_rows: int = 64,
                 flush_seconds: float = 2.0):
        self.out = Path(out_dir)
        self.parts = self.out / "results"
        self.spec = spec
        self.spec_hash = spec.spec_hash
        self.flush_rows = flush_rows
        self.flush_seconds = flush_seconds
        self._buffer: list[dict] = []
        self._last_flush = time.monotonic()
        self._lock_file = None

    # ------------------------------------------------------------------ open / close
    def open(self) -> "ResultStore":
        self.parts.mkdir(parents=True, exist_ok=True)
        if fcntl is not None:
            self._lock_file = open(self.out / ".lock", "w")
            try:
                fcntl.flock(self._lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                self._lock_file.close()
                self._lock_file = None
                raise CampaignError("--out", str(self.out), "another campaign process is writing here") from None
        meta_path = self.out / "campaign.json"
        if meta_path.exists():
            old = json.loads(meta_path.read_text()).get("spec_hash")
            if old != self.spec_hash and self._stored_files():
                self.close()
                raise CampaignError("--out", str(self.out),
                                    f"holds results of a different campaign spec (hash {str(old)[:12]}, this one "
                                    f"{self.spec_hash[:12]}); choose another --out or remove the folder")
        meta = {"name": self.spec.name, "spec_hash": self.spec_hash, "source": self.spec.source,
                "scenario": self.spec.scenario, "n_runs": self.spec.n_runs}
        _atomic_write_text(meta_path, json.dumps(meta, indent=2) + "\n")
        return self

    def close(self) -> None:
        if self._lock_file is not None:
            self._lock_file.close()  # releases the flock
            self._lock_file = None

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        try:
            self.flush(force=True)
        finally:
            self.close()

    # ------------------------------------------------------------------ rows
    def _stored_files(self) -> list[Path]:
        files = sorted(self.parts.glob("part-*.parquet"))
        consolidated = self.out / "results.parquet"
        return ([consolidated] if consolidated.exists() else []) + files

    def load(self) -> pd.DataFrame:
        """Every stored row of this spec, one per run id (the latest wins), in plan order."""
        frames = [pd.read_parquet(p) for p in self._stored_files()]
        frames = [f for f in frames if len(f)]
        if not frames:
            return pd.DataFrame()
        table = pd.concat(frames, ignore_index=True)
        table = table[table["spec_hash"] == self.spec_hash]
        table = table.drop_duplicates("run_id", keep="last")
        return table.sort_values("index").reset_index(drop=True)

    def add(self, row: dict) -> None:
        self._buffer.append(row)
        self.flush()

    def flush(self, force: bool = False) -> None:
        """Write buffered rows as a new part if enough rows or time have gathered (or ``force``)."""
        if not self._buffer:
            return
        due = len(self._buffer) >= self.flush_rows or time.monotonic() - self._last_flush >= self.flush_seconds
        if not (due or force):
            return
        numbers = [int(p.stem.split("-")[1]) for p in self.parts.glob("part-*.parquet")]
        path = self.parts / f"part-{max(numbers, default=0) + 1:06d}.parquet"
        tmp = path.with_suffix(".tmp")
        pd.DataFrame(self._buffer).to_parquet(tmp, index=False)
        os.replace(tmp, path)
        self._buffer.clear()
        self._last_flush = time.monotonic()

    def consolidate(self) -> pd.DataFrame:
        """Merge every part into results.parquet (one row per run), then drop the parts."""
        self.flush(force=True)
        parts = sorted(self.parts.glob("part-*.parquet"))
        table = self.load()
        if parts or not (self.out / "results.parquet").exists():
            tmp = self.out / "results.parquet.tmp"
            table.to_parquet(tmp, index=False)
            os.replace(tmp, self.out / "results.parquet")
            for p in parts:  # only after the merged file is in place
                p.unlink()
        return table


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
