"""The result store of one campaign output folder.

Layout of ``out/``::

    campaign.json            name, spec hash, source file, number of runs
    results/part-NNNNNN.parquet  rows as they finish, a few seconds' worth per part
    results.parquet          every row so far, one per run id (written by consolidate)

Rows are keyed by ``run_id`` and the campaign's ``spec_hash``: a folder holding rows of a
different spec is refused (the hashes are read from the stored rows themselves, so a lost or
edited campaign.json changes nothing), so a rerun never mixes two campaigns and never drops a
row it did not write; consolidation keeps every stored row. A non-empty folder that is not a
campaign folder is refused unless ``force``. Every file is written to a temporary name and
renamed, so a killed process or a full disk leaves whole files only; a stored file that cannot
be read is moved aside (``NAME.corrupt-N``), never deleted. A row waits in memory only if a
part was written less than ``flush_seconds`` before it; those few rows are what a parent
killed outright (SIGKILL) can lose, and they are flown again on resume.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import pandas as pd

from slungload.campaign.spec import CampaignError, CampaignSpec
from slungload.fsio import atomic_path, atomic_write_text, check_output_dir

try:
    import fcntl
except ImportError:  # Windows: no advisory lock, a second writer is the user's business
    fcntl = None


class ResultStore:
    """Append-only Parquet parts plus a consolidated table, for one campaign spec."""

    def __init__(self, out_dir: str | Path, spec: CampaignSpec, *, flush_rows: int = 64,
                 flush_seconds: float = 2.0, force: bool = False):
        self.out = Path(out_dir)
        self.parts = self.out / "results"
        self.spec = spec
        self.spec_hash = spec.spec_hash
        self.flush_rows = flush_rows
        self.flush_seconds = flush_seconds
        self._buffer: list[dict] = []
        self._last_flush = time.monotonic()
        self._lock_file = None
        self.force = force  # write into a non-empty folder that is not a campaign folder
        self.warnings: list[str] = []

    # ------------------------------------------------------------------ open / close
    def open(self) -> "ResultStore":
        """Take the folder: refuse it if it holds anything but this campaign's results.

        Checked before any run: ``--out`` is a folder that can be written; a non-empty folder
        that is not a campaign folder is refused unless ``force``; rows of another spec (read
        from the stored files themselves, not only from campaign.json) are refused. A file
        that cannot be read is moved aside to ``NAME.corrupt-N`` (never deleted) and its runs
        are flown again.
        """
        check_output_dir(self.out)
        markers = ("campaign.json", "results", "results.parquet")
        if not self.force and any(not _ours(e.name) for e in self.out.iterdir()) and not any(
                (self.out / m).exists() for m in markers):
            raise CampaignError("--out", str(self.out),
                                "is not empty and is not a campaign folder (no campaign.json or results); "
                                "choose a new or empty folder, or pass --force to write into it")
        try:
            self.parts.mkdir(exist_ok=True)
            if fcntl is not None:
                self._lock_file = open(self.out / ".lock", "w")
        except OSError as exc:
            raise CampaignError("--out", str(self.out), f"cannot write there ({exc.strerror or exc})") from None
        if fcntl is not None:
            try:
                fcntl.flock(self._lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                self._lock_file.close()
                self._lock_file = None
                raise CampaignError("--out", str(self.out), "another campaign process is writing here") from None
        try:
            self._check_folder()
        except BaseException:
            self.close()
            raise
        meta = {"name": self.spec.name, "spec_hash": self.spec_hash, "source": self.spec.source,
                "scenario": self.spec.scenario, "n_runs": self.spec.n_runs}
        atomic_write_text(self.out / "campaign.json", json.dumps(meta, indent=2) + "\n")
        return self

    def _check_folder(self) -> None:
        for tmp in list(self.parts.glob("*.tmp")) + list(self.out.glob(".*.tmp")):
            tmp.unlink(missing_ok=True)  # a write cut short (kill, full disk): never a stored row
        meta_path = self.out / "campaign.json"
        old = None
        if meta_path.exists():
            try:
                old = json.loads(meta_path.read_text(encoding="utf-8")).get("spec_hash")
            except (OSError, ValueError, AttributeError) as exc:
                self._quarantine(meta_path, exc)
        foreign: dict[str, int] = {}
        for f in self._stored_files():
            try:
                hashes = pd.read_parquet(f, columns=["spec_hash"])["spec_hash"]
            except Exception as exc:  # unreadable: truncated, not Parquet, no spec_hash column
                self._quarantine(f, exc)
                continue
            for h, n in hashes[hashes != self.spec_hash].value_counts().items():
                foreign[str(h)] = foreign.get(str(h), 0) + int(n)
        if foreign:
            h, n = max(foreign.items(), key=lambda kv: kv[1])
            raise CampaignError("--out", str(self.out),
                                f"holds {sum(foreign.values())} rows of a different campaign spec (hash {h[:12]}, "
                                f"this one {self.spec_hash[:12]}); choose another --out (nothing was changed)")
        if old is not None and old != self.spec_hash and self._stored_files():
            raise CampaignError("--out", str(self.out),
                                f"holds results of a different campaign spec (hash {str(old)[:12]}, this one "
                                f"{self.spec_hash[:12]}); choose another --out (nothing was changed)")

    def _quarantine(self, path: Path, exc: BaseException) -> None:
        n = 1
        while path.with_name(f"{path.name}.corrupt-{n}").exists():
            n += 1
        aside = path.with_name(f"{path.name}.corrupt-{n}")
        os.replace(path, aside)
        msg = f"{path} cannot be read ({type(exc).__name__}: {str(exc)[:200]}); moved aside to {aside.name}"
        self.warnings.append(msg)
        print(f"slungload campaign: warning: {msg}", file=sys.stderr)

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

    def _all_rows(self) -> pd.DataFrame:
        frames = [pd.read_parquet(p) for p in self._stored_files()]
        frames = [f for f in frames if len(f)]
        if not frames:
            return pd.DataFrame()
        table = pd.concat(frames, ignore_index=True)
        return table.drop_duplicates(["spec_hash", "run_id"], keep="last")

    def load(self) -> pd.DataFrame:
        """Every stored row of this spec, one per run id (the latest wins), in plan order."""
        table = self._all_rows()
        if not len(table):
            return table
        table = table[table["spec_hash"] == self.spec_hash]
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
        try:
            with atomic_path(path) as tmp:
                arrow_safe(pd.DataFrame(self._buffer)).to_parquet(tmp, index=False)
        except OSError as exc:  # full disk, folder gone: the rows stay in memory, no stray file
            raise StoreWriteError(f"cannot write {path} ({exc.strerror or exc}); {len(self._buffer)} finished "
                                  "row(s) are not stored; rows stored before are intact: free space and rerun "
                                  "the same command to resume") from None
        self._buffer.clear()
        self._last_flush = time.monotonic()

    def consolidate(self) -> pd.DataFrame:
        """Merge every part into results.parquet (one row per run), then drop the parts.

        Every stored row is kept, whatever its spec hash (open() refuses a folder holding rows of
        another spec, so there are none; this is the second lock on the door). Returns this
        spec's rows.
        """
        self.flush(force=True)
        parts = sorted(self.parts.glob("part-*.parquet"))
        if parts or not (self.out / "results.parquet").exists():
            every = self._all_rows()
            if len(every):
                every = every.sort_values(["spec_hash", "index"], kind="stable").reset_index(drop=True)
            try:
                with atomic_path(self.out / "results.parquet") as tmp:
                    arrow_safe(every).to_parquet(tmp, index=False)
            except OSError as exc:
                raise StoreWriteError(f"cannot write {self.out / 'results.parquet'} ({exc.strerror or exc}); "
                                      "the parts in results/ are intact: free space and rerun to resume") from None
            for p in parts:  # only after the merged file is in place
                p.unlink()
        return self.load()


def _ours(name: str) -> bool:
    """Files a killed campaign may leave in a folder before it became a campaign folder."""
    return name == ".lock" or name.startswith(".slungload-probe-") or (name.startswith(".") and name.endswith(".tmp"))


class StoreWriteError(OSError):
    """Rows could not be written (disk full, folder removed); what was stored before is intact."""


def arrow_safe(table: pd.DataFrame) -> pd.DataFrame:
    """A column holding values of different kinds (``choice = ["step", 3]``) as text, so Parquet
    can store it; numbers stay numbers where a column holds only numbers (or only text)."""
    out = table
    for c in table.columns:
        if table[c].dtype != object:
            continue
        kinds = {("num" if isinstance(v, (int, float)) and not isinstance(v, bool) else type(v).__name__)
                 for v in table[c] if v is not None and not (isinstance(v, float) and v != v)}
        if len(kinds) > 1 or kinds - {"num", "str", "bool"}:
            if out is table:
                out = table.copy()
            out[c] = [None if v is None else str(v) for v in table[c]]
    return out
