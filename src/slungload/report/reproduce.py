"""``slungload reproduce``: fly the paper's runs and write its tables and figures, one command.

Runs (Section 3.3): Test Case 1 with the VC, the CTC and the CTC at 0.8 K_z and 1.2 K_z;
Test Case 2 with the VC and the CTC; each for every requested reference kind (step, quintic,
px4), the same reference generator and seed for both controllers. Default plant: hi-fi,
with the scenario files' noise, delay and rates. Beyond the paper (``--paper-only`` skips
them), both test cases also fly the swing-damping cooperative controller (SDC), drawn in the
figures and set against the VC in its own table, never in the paper's; and (hi-fi plant) the
team scenarios, the SDC on its on-board load estimate, the TC1 and TC2 swing-time fronts of
every controller on the same references (report/frontier.py on its reduced grid
``REPRODUCE_SWEEP``, each of its points for every controller of ``frontier.CONTROLLERS`` on
both cases; the full sweep is ``slungload frontier``) and the gust and turbulence table
(report/disturbance.py: four cases for each of its ``CONTROLLERS``).

Output folder::

    report.html              everything below, self-contained (figures inline), and the plot set of
                             ``slungload plot`` for the VC's, CTC's and SDC's runs (quintic), small
    summary.md, summary.csv  combined summary: every table cell for every reference kind
    runs.csv                 one line per run: status, end reason, indicators
    settings.json            what was flown
    tables/                  table{2,3,5}_{reference}.{md,csv}, checkpoints.*, paper_self_check.*,
                             sdc_vs_vc.{md,csv}, frontier_best.{md,csv} (the fastest t_m per
                             controller at max ζ ≤ 2°, TC1 and TC2, with the bound),
                             disturbance.{md,csv} (gust and Dryden, TC1) (beyond the paper)
    figures/                 fig4_tc1_swing_{reference}.png ... fig8_tc2_swing_{reference}.png,
                             frontier_tc1.png, frontier_tc2.png (the Pareto fronts, beyond the paper)
    series/                  <run>.parquet: every signal of every run, float32 at SERIES_RATE_HZ
                             (--all-series: every recorded sample in float64; --csv: also CSV)

Failed runs are reported, never hidden, and never stop the others.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import functools
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterable, Sequence, TextIO

from slungload.argtypes import add_set_option, positive_int, settings_dict
from slungload.report.paper_values import PAPER_TABLES, TABLE_4_WAYPOINTS
from slungload.report.runs import (
    BEYOND_VARIANTS, ERROR, MODELS, SERIES_RATE_HZ, PAPER_VARIANTS, REFERENCE_KINDS, SKIPPED, TEST_CASE_VARIANTS, VARIANT_LABELS,
    RunPlan, RunRecord, fly,
)

QUICK_T_FINAL = {"tc1": 12.0, "tc2": 15.0}  # [s] run length in quick mode (TC1's step is at 5 s)
HEARTBEAT_S = 30.0  # print a "still running" line when no run has finished for this long [s]


# --------------------------------------------------------------------------- plan
def parse_references(refs: str | Iterable[str]) -> tuple[str, ...]:
    """``"step,quintic"`` or ``["step", "quintic"]`` -> validated tuple, order kept, no repeats."""
    items = [r.strip() for r in (refs.split(",") if isinstance(refs, str) else refs)]
    items = [r for r in items if r]
    if not items:
        raise ValueError(f"references = {refs!r}: give at least one of {', '.join(REFERENCE_KINDS)}")
    for r in items:
        if r not in REFERENCE_KINDS:
            raise ValueError(f"references = {refs!r}: {r!r} is not a reference kind "
                             f"(expected a comma-separated subset of {', '.join(REFERENCE_KINDS)})")
    return tuple(dict.fromkeys(items))


def plan_runs(model: str = "hifi", references: Iterable[str] = REFERENCE_KINDS, *, quick: bool = False,
              t_final: float | None = None, overrides: dict | None = None, beyond: bool = True) -> list[RunPlan]:
    """Every run of the reproduction, in report order (reference, test case, variant).

    ``t_final`` [s] overrides every run's length; otherwise quick mode uses ``QUICK_T_FINAL``
    and full mode the scenario files' ``sim.t_final``. ``beyond`` adds the runs that are not
    in the paper (``BEYOND_VARIANTS``: the SDC) after each test case's paper runs.
    """
    if model not in MODELS:
        raise ValueError(f"model = {model!r}: expected one of {', '.join(MODELS)}")
    if t_final is not None and not (isinstance(t_final, (int, float)) and t_final > 0):
        raise ValueError(f"t_final = {t_final!r}: must be a positive number of seconds")
    over = tuple(sorted((overrides or {}).items()))
    plans = []
    for ref in parse_references(references):
        for tc, variants in (TEST_CASE_VARIANTS if beyond else PAPER_VARIANTS).items():
            length = t_final if t_final is not None else (QUICK_T_FINAL[tc] if quick else None)
            for v in variants:
                plans.append(RunPlan(test_case=tc, variant=v, reference=ref, model=model, t_final=length,
                                     overrides=over))
    return plans


# --------------------------------------------------------------------------- progress
def _clock(s: float) -> str:
    from slungload.progress import clock_text

    return clock_text(s)


@functools.lru_cache(maxsize=None)
def _file_t_final(test_case: str) -> float:
    from slungload import load_scenario

    return float(load_scenario(test_case).sim.t_final)


def planned_seconds(plan: RunPlan) -> float:
    """The simulated seconds ``plan`` asks for (its t_final, a sim.t_final override, or its file's)."""
    over = dict(plan.overrides)
    try:
        return float(plan.t_final if plan.t_final is not None else over.get("sim.t_final")
                     or _file_t_final(plan.test_case))
    except Exception:  # an unloadable plan fails as a run; here it only weighs 1 s
        return 1.0


class Progress:
    """stderr lines as runs finish: run k/N, name, how it ended, elapsed, ETA.

    The ETA is :class:`slungload.progress.RunEta` on the planned simulated seconds: the runs a
    worker flew first (its start-up, a cold kernel compile) do not set the rate.
    """

    def __init__(self, plans: Sequence[RunPlan], workers: int, stream: TextIO | None = None,
                 enabled: bool = True):
        from slungload.progress import RunEta

        self.total = len(plans)
        self.to_fly = sum(p.available for p in plans)
        self.workers = max(1, workers)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.models = tuple(dict.fromkeys(p.model for p in plans if p.available))
        self.done = 0
        self.flown = 0
        self.t0 = time.perf_counter()
        self.estimate = RunEta([planned_seconds(p) for p in plans if p.available], self.workers)
        self.width = max((len(p.name) for p in plans), default=10)

    def _print(self, text: str) -> None:
        if self.enabled:
            print(text, file=self.stream, flush=True)

    def start(self, model: str) -> None:
        self._print(f"reproduce: {self.total} runs ({self.to_fly} to fly on the {model} plant, "
                    f"{self.total - self.to_fly} not available on it) on {self.workers} worker(s)")
        self.announce_compile()

    def announce_compile(self) -> None:
        """The one-line compile message, when the plants' compiled loops are not cached yet."""
        if self.enabled and self.to_fly:
            from slungload.kernel_cache import announce_if_cold

            announce_if_cold(self.models, self.stream)

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def eta(self) -> float:
        return self.estimate.eta()

    def update(self, rec: RunRecord) -> None:
        self.done += 1
        if rec.status != SKIPPED:
            self.flown += 1
            self.estimate.finished(planned_seconds(rec.plan), rec.wall_time)
        if rec.status == SKIPPED:
            how = "skipped: not available on this plant"
        elif rec.status == ERROR:
            how = f"ERROR: {rec.message}"
        else:
            how = (f"{'FAILED ' if rec.failed else ''}{rec.end_reason} at {rec.t_end:.2f}/{rec.t_final:.2f} s "
                   f"sim, {rec.wall_time:.1f} s wall")
        self._print(f"[{self.done:>{len(str(self.total))}}/{self.total}] {rec.name:<{self.width}}  {how}  | "
                    f"elapsed {_clock(self.elapsed())}, ETA {_clock(self.eta())}")

    def note(self, text: str) -> None:
        self._print(f"reproduce: {text}")

    def heartbeat(self, running: Sequence[str]) -> None:
        self._print(f"    ... still running: {', '.join(running)} | elapsed {_clock(self.elapsed())}, "
                    f"ETA {_clock(self.eta())}")


# --------------------------------------------------------------------------- execution
def execute(plans: Sequence[RunPlan], series_dir: Path | None, *, workers: int, write_csv: bool = False,
            runner: Callable | None = None, progress: Progress | None = None,
            keep_result: bool | Sequence[bool] = True,
            write_series: Sequence[bool] | None = None,
            series_rate: float | None = SERIES_RATE_HZ) -> list[RunRecord]:
    """Fly every plan (on the campaign's process pool when ``workers`` > 1); records in plan order.

    ``keep_result``: False (for all, or per plan) drops the Result once its indicators are
    computed, in the worker, so nothing large crosses the pool. ``write_series`` (per plan,
    default all True): where False, no series file is written; ``series_rate`` [Hz] (None: every
    recorded sample) as in :func:`~slungload.report.runs.fly`.

    The pool is :func:`slungload.campaign.backends.map_local`: a run whose worker process dies
    is flown again alone, and recorded as an 'error' run if it dies there too; a run that raises
    is an 'error' run (:func:`~slungload.report.runs.fly`). ``runner`` must be picklable when
    ``workers`` > 1.
    """
    from slungload.campaign.backends import WorkerStartError, map_local

    records: dict[int, RunRecord] = {}
    keep = [bool(keep_result)] * len(plans) if isinstance(keep_result, bool) else [bool(k) for k in keep_result]
    where = [series_dir if write_series is None or write_series[i] else None for i in range(len(plans))]

    def done(i: int, rec: RunRecord) -> None:
        records[i] = rec
        if progress is not None:
            progress.update(rec)

    def fly_here(i: int) -> RunRecord:
        return fly(plans[i], where[i], write_csv=write_csv, runner=runner, keep_result=keep[i],
                   series_rate=series_rate)

    flyable = [i for i, p in enumerate(plans) if p.available]
    for i, p in enumerate(plans):
        if not p.available:  # answered at once, without a worker
            done(i, fly(p, None))
    n_workers = min(workers, len(flyable))
    if n_workers > 1:
        # the longest runs first, so that no worker is left with a long one at the end
        order = sorted(flyable, key=lambda i: -(plans[i].t_final or 0.0))
        task = functools.partial(_fly_item, write_csv=write_csv, runner=runner, series_rate=series_rate)
        items = [(i, plans[i], where[i], keep[i]) for i in order]
        try:
            map_local(task, items, workers=n_workers, on_done=lambda item, rec: done(item[0], rec),
                      on_died=lambda item, detail: done(item[0], RunRecord(
                          plan=item[1], status=ERROR, end_reason=ERROR, message=f"worker failed: {detail}",
                          t_final=float(item[1].t_final or float("nan")))),
                      on_idle=None if progress is None else
                      (lambda running: progress.heartbeat([item[1].name for item in running])),
                      idle_s=HEARTBEAT_S)
        except WorkerStartError:  # e.g. the main module is stdin: workers cannot re-import it
            if progress is not None:
                progress.note("worker processes could not start; flying the remaining runs in this process")
    for i in flyable:
        if i not in records:
            done(i, fly_here(i))
    return [records[i] for i in range(len(plans))]


def _fly_item(item, *, write_csv, runner, series_rate) -> RunRecord:
    """One pool task: ``fly`` the plan of ``item = (index, plan, series_dir, keep_result)``."""
    _, plan, series_dir, keep_result = item
    return fly(plan, series_dir, write_csv=write_csv, runner=runner, keep_result=keep_result, series_rate=series_rate)


# --------------------------------------------------------------------------- report
@dataclass
class ReproductionReport:
    """Everything ``reproduce`` produced.

    Attributes
    ----------
    out_dir : Path
    settings : dict  what was flown (plant, lengths, seeds, rates, noise, delay)
    records : list of RunRecord  one per run, in plan order
    tables : list of ComparisonTable  Tables 2, 3, 5 for each reference kind
    checkpoints : list of dict  Section 3.3's numbers against ours
    figures : dict (figure id, reference) -> Path
    files : list of Path  tables, summaries, settings (not figures or series)
    html : Path or None
    """

    out_dir: Path
    settings: dict
    records: list
    tables: list = field(default_factory=list)
    checkpoints: list = field(default_factory=list)
    figures: dict = field(default_factory=dict)
    files: list = field(default_factory=list)
    html: Path | None = None
    extra_sections: list = field(default_factory=list)  # (anchor id, title, html): placed by html.SECTION_ORDER
    figure_notes: dict = field(default_factory=dict)  # (figure id, reference) -> caption sentences
    headline: list = field(default_factory=list)  # readings.HeadlineRow per reference
    readings: list = field(default_factory=list)  # readings.ReadingRow per (reference, reading)

    @property
    def failed(self) -> list[RunRecord]:
        return [r for r in self.records if r.failed]

    def record(self, test_case: str, variant: str, reference: str) -> RunRecord | None:
        for r in self.records:
            p = r.plan
            if (p.test_case, p.variant, p.reference) == (test_case, variant, reference):
                return r
        return None

    def summary_text(self) -> str:
        """Plain-text table of every run: status, end, t_m and the table indicators."""
        head = ("run", "status", "end reason", "t_end[s]", "t_m[s]", "I_zeta[deg s]", "zeta_av[deg]",
                "I_zdot[deg]", "zdot_av[deg/s]", "E_prop[Wh]", "wall[s]")
        lines = [head]
        for r in self.records:
            ind = r.indicators if r.t_m_reached else r.to_end
            mark = "‡" if r.failed else ("" if r.t_m_reached else "†")

            def f(key, digits=2):
                v = ind.get(key, float("nan"))
                return f"{v:.{digits}f}{mark}" if math.isfinite(v) else "-"

            t_m = r.indicators.get("t_m", float("nan"))
            lines.append((r.name, r.status.upper() if r.failed else r.status, r.end_reason,
                          f"{r.t_end:.2f}" if math.isfinite(r.t_end) else "-",
                          f"{t_m:.2f}" if math.isfinite(t_m) else "-", f("I_zeta"), f("zeta_av", 3),
                          f("I_zetadot", 3), f("zetadot_av", 4), f("E_prop"),
                          f"{r.wall_time:.1f}" if math.isfinite(r.wall_time) else "-"))
        widths = [max(len(str(row[k])) for row in lines) for k in range(len(head))]
        out = ["  ".join(str(c).ljust(w) if k == 0 else str(c).rjust(w) for k, (c, w) in enumerate(zip(row, widths)))
               for row in lines]
        out.insert(1, "-" * len(out[0]))
        out.append("† t_m not reached: integrals and averages over the whole run [0, t_end]. "
                   "‡ failed run: over the part that ran.")
        if self.failed:
            out.append(f"FAILED runs ({len(self.failed)}): " + ", ".join(r.name for r in self.failed))
        return "\n".join(out)


def _settings(plans: Sequence[RunPlan], model: str, quick: bool, references, workers: int,
              overrides: dict | None) -> dict:
    import slungload

    per_tc: dict[str, dict] = {}
    for p in plans:
        if p.test_case in per_tc:
            continue
        try:
            sc = p.scenario()
        except Exception as exc:
            per_tc[p.test_case] = {"error": f"{type(exc).__name__}: {exc}"}
            continue
        per_tc[p.test_case] = {
            "t_final_s": sc.sim.t_final, "seed": sc.sim.seed, "plant_dt_s": sc.sim.dt,
            "controller_dt_s": sc.sim.controller_dt, "record_every": sc.sim.record_every,
            "euler_noise_deg": sc.sensors.euler_noise_deg, "rate_noise_deg_s": sc.sensors.rate_noise_deg_s,
            "sensors_enabled": bool(sc.sensors.enabled), "link_delay_s": sc.link.delay,
            "link_loss_probability": sc.link.loss_probability, "drag": sc.drag, "wind": sc.wind.kind,
            "alpha_solver": sc.sim.alpha_solver,
        }
    return {
        "model": model, "quick": quick, "references": list(references), "workers": workers,
        "runs": len(plans), "variants": {tc: list(dict.fromkeys(p.variant for p in plans if p.test_case == tc))
                                         for tc in TEST_CASE_VARIANTS},
        **{f"{tc} settings": v for tc, v in per_tc.items()},
        "overrides": dict(overrides or {}),
        "generated_utc": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S"),
        "slungload": slungload.__version__, "python": platform.python_version(),
    }


def _figure_runs(report: ReproductionReport, test_case: str, reference: str):
    """Figure keywords: label -> Result (None when absent), label -> note, label -> style,
    label -> t_m, and label -> end reason of each failed run."""
    from slungload.report.figures import VARIANT_STYLES

    runs, notes, styles, t_m, failed = {}, {}, {}, {}, {}
    planned = {r.plan.variant for r in report.records}
    for v in TEST_CASE_VARIANTS[test_case]:
        if v in BEYOND_VARIANTS and v not in planned:  # --paper-only: not a missing run
            continue
        rec = report.record(test_case, v, reference)
        label = VARIANT_LABELS[v].replace("K_z", "$K_z$")  # mathtext in the legend
        if rec is not None and rec.failed and rec.result is not None:
            failed[label] = rec.end_reason
        if rec is None or rec.result is None or len(rec.result.t) == 0:
            runs[label] = None
            notes[label] = rec.message if rec is not None and rec.status == SKIPPED else \
                (f"FAILED: {rec.message}" if rec is not None else "no run")
        else:
            runs[label] = rec.result
            t_m[label] = rec.indicators.get("t_m", float("nan"))
        styles[label] = VARIANT_STYLES[v]
    return {"styles": styles, "notes": notes, "t_m": t_m, "failed": failed}, runs


# (figure id, file stem, test case, figure function name, title, what its dotted lines are)
FIGURES = (
    ("fig4", "tc1_swing", "tc1", "swing_figure", "Fig. 4: Test Case 1, swing angle and rate", "t_m"),
    ("fig5", "tc1_energy", "tc1", "energy_figure",
     "Fig. 5: Test Case 1, load kinetic energy and Agent 1 propulsive energy", "t_m"),
    ("fig6", "tc1_load_factor", "tc1", "load_factor_figure", "Fig. 6: Test Case 1, load factor, every component", None),
    ("fig7", "tc2_ground_track", "tc2", "ground_track_figure",
     "Fig. 7: Test Case 2, ground track (NED: east right, north up)", None),
    ("fig8", "tc2_swing", "tc2", "swing_figure", "Fig. 8: Test Case 2, swing angle and rate", "t_m"),
    ("tension_tc1", "", "tc1", "tension_figure", "Test Case 1, cable tensions (not a figure of the paper)", "trim"),
    ("tension_tc2", "", "tc2", "tension_figure", "Test Case 2, cable tensions (not a figure of the paper)", "trim"),
)


def make_figures(report: ReproductionReport, fig_dir: Path) -> dict:
    """Figures 4-8 and the cable tensions for every reference kind; returns (figure id,
    reference) -> path, in ``FIGURES`` order. Each figure's caption notes (clipped axes,
    curves that cannot be seen) go to ``report.figure_notes`` under the same key."""
    from slungload.report import figures as F

    out = {}
    model = report.settings.get("model", "")
    for ref in report.settings["references"]:
        sub = f"reference '{ref}', {model} plant" + ("; quick (shortened) runs" if report.settings.get("quick") else "")
        kws = {tc: _figure_runs(report, tc, ref) for tc in ("tc1", "tc2")}
        for fig_id, what, tc, draw, title, dotted in FIGURES:
            kw, runs = kws[tc]
            if draw == "ground_track_figure":
                kwargs = {"waypoints": TABLE_4_WAYPOINTS, "notes": kw["notes"], "failed": kw["failed"]}
            else:
                kwargs = {**kw, "t_m": kw["t_m"] if dotted == "t_m" else None}
            subtitle = sub + ("; dotted: t_m" if dotted == "t_m" else "; dotted: trim tension" if dotted else "")
            fig = getattr(F, draw)(runs, title, subtitle, **kwargs)
            out[(fig_id, ref)] = F.save_png(fig, fig_dir / ("_".join(x for x in (fig_id, what, ref) if x) + ".png"))
            report.figure_notes[(fig_id, ref)] = list(getattr(fig, "caption_notes", []))
    return out


def _write(path: Path, text: str, files: list) -> None:
    from slungload.fsio import atomic_write_text

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text)
    files.append(path)


def _write_csv(path: Path, df, files: list) -> None:
    """``df`` as CSV (no index) under a temporary name, renamed into place."""
    from slungload.fsio import atomic_path

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False)
    files.append(path)


def _table_section(report, stem: str, markdown: str, rows, anchor: str, title: str, html: str) -> None:
    """tables/<stem>.md and .csv (one line per row's ``as_dict()``) and a report.html section."""
    import pandas as pd

    _write(report.out_dir / "tables" / f"{stem}.md", markdown, report.files)
    _write_csv(report.out_dir / "tables" / f"{stem}.csv",
               pd.DataFrame([r if isinstance(r, dict) else r.as_dict() for r in rows]), report.files)
    report.extra_sections.append((anchor, title, html))


def estimator_plans(*, quick: bool = False, t_final: float | None = None, overrides=()) -> list[RunPlan]:
    """TC1 and TC2 with the SDC on the quintic reference, the load's state from each vehicle's own
    estimator (``sensors.payload_source = "estimator"``, docs/estimator.md)."""
    over = tuple(overrides) + (("sensors.payload_source", "estimator"),)
    return [RunPlan(test_case=tc, variant="sdc", reference="quintic", model="hifi",
                    t_final=t_final if t_final is not None else (QUICK_T_FINAL[tc] if quick else None),
                    overrides=over, tag="estimator") for tc in ("tc1", "tc2")]


@dataclass(frozen=True)
class EstimateRow:
    """One run flown on the on-board estimate: its end, indicators and estimation errors."""

    run: str
    end: str
    t_m: float
    I_zeta: float
    zeta_rms_err_deg: float
    zetadot_rms_err_deg_s: float
    load_pos_rms_err_m: float

    def as_dict(self) -> dict:
        return dict(self.__dict__)


_ESTIMATE_COLUMNS = (("t_m", "t_m [s]", 2), ("I_zeta", "I_ζ [deg s]", 1), ("zeta_rms_err_deg", "ζ RMS error [deg]", 3),
                     ("zetadot_rms_err_deg_s", "ζ̇ RMS error [deg/s]", 3),
                     ("load_pos_rms_err_m", "load position RMS error [m]", 3))


def _estimator_section(report, records: Sequence[RunRecord]) -> None:
    """Estimation errors against the truth (tables/estimator.{md,csv}), and each run's
    estimate-vs-truth figure, as one report section."""
    import html as H

    from slungload.metrics.estimation import estimation_errors
    from slungload.report.figures import save_png
    from slungload.report.html import _img
    from slungload.report.runplots import estimate_plot

    rows, figs = [], []
    for rec in records:
        err = (estimation_errors(rec.result) if rec.result is not None else None) or {}
        ind = rec.indicators or {}
        rows.append(EstimateRow(rec.name, rec.end_reason, ind.get("t_m", math.nan), ind.get("I_zeta", math.nan),
                                *(err.get(k, math.nan) for k, _, _ in _ESTIMATE_COLUMNS[2:])))
        if rec.result is not None and len(rec.result.t) > 1:
            path = save_png(estimate_plot(rec.result), report.out_dir / "figures" / f"estimate_{rec.plan.test_case}.png")
            figs.append(path)
            report.files.append(path)

    def cells(r: EstimateRow) -> list[str]:
        nums = [getattr(r, k) for k, _, _ in _ESTIMATE_COLUMNS]
        return [r.run, r.end] + [f"{v:.{d}f}" if math.isfinite(v) else "-" for v, (_, _, d) in zip(nums, _ESTIMATE_COLUMNS)]

    head = ["run", "end"] + [h for _, h, _ in _ESTIMATE_COLUMNS]
    md = "\n".join(["# The load's state from each vehicle's own sensors (SDC, quintic reference)", "",
                    "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                   + ["| " + " | ".join(cells(r)) + " |" for r in rows]) + "\n"
    table = ("<table><tr>" + "".join(f"<th>{H.escape(h)}</th>" for h in head) + "</tr>"
             + "".join("<tr>" + "".join(f"<td>{H.escape(c)}</td>" for c in cells(r)) + "</tr>" for r in rows)
             + "</table>")
    intro = ("Remark 1: the swing state from each vehicle's own IMU. Here each vehicle's accelerometer, "
             "gyro and GNSS (model/imu.py) feed its own Kalman filter of the load (control/estimation.py); "
             "the SDC flies on that estimate. Errors are estimate against truth over the run, both vehicles.")
    body = f"<p>{H.escape(intro)}</p>{table}" + "".join(
        f"<figure>{_img(p, p.stem)}<figcaption>Estimate against truth, file <code>{p.name}</code>.</figcaption></figure>"
        for p in figs)
    _table_section(report, "estimator", md, rows, "estimator", "Beyond the paper: the load's state from on-board sensors",
                   body)


def _runs_dataframe(records: Sequence[RunRecord]):
    import pandas as pd

    from slungload.metrics.indicators import INDICATOR_UNITS

    rows = []
    for r in records:
        row = {"run": r.name, "test_case": r.plan.test_case, "variant": r.plan.variant,
               "controller": r.plan.controller, "kz_scale": r.plan.kz_scale, "reference": r.plan.reference,
               "model": r.plan.model, "status": r.status, "failed": r.failed, "ended_early": r.ended_early,
               "end_reason": r.end_reason, "message": r.message, "t_end": r.t_end, "t_final": r.t_final,
               "wall_time": r.wall_time}
        for k in INDICATOR_UNITS:
            row[k] = r.indicators.get(k, float("nan"))
        for k in ("I_zeta", "zeta_av", "I_zetadot", "zetadot_av", "E_prop"):
            row[f"{k}_to_end"] = r.to_end.get(k, float("nan"))
        row["files"] = ";".join(Path(f).name for f in r.files)
        rows.append(row)
    return pd.DataFrame(rows)


def _viewers_html(report: ReproductionReport) -> str:
    """Offline 3-D viewers of TC1 and TC2 (report/animate.py): the CTC's run with the quintic
    reference (or the first one flown) where it flew to the end, else the VC's."""
    from html import escape

    from slungload.report.animate import viewer_html

    refs = report.settings["references"]
    ref = "quintic" if "quintic" in refs else refs[0]
    parts, with_js = [], True
    for tc in ("tc1", "tc2"):
        recs = [report.record(tc, v, ref) for v in ("ctc", "vc", "sdc")]
        rec = next((r for r in recs if r is not None and r.result is not None and not r.failed
                    and len(r.result.t) > 1), None)
        if rec is None:
            parts.append(f"<p>{tc.upper()}: no run flew to the end with reference '{escape(ref)}'.</p>")
            continue
        try:
            snippet = viewer_html(rec.result, include_plotlyjs=with_js, div_id=f"viewer-{tc}")
        except Exception as exc:  # a viewer that cannot be drawn costs the viewer, not the report
            parts.append(f"<p class=bad>{tc.upper()}: viewer failed: {escape(type(exc).__name__)}: "
                         f"{escape(str(exc))}</p>")
            continue
        with_js = False  # plotly.js once per page
        parts.append(f"<h3>{tc.upper()}: <code>{escape(rec.name)}</code></h3>{snippet}")
    return ("<p>Vehicles with their attitude, cables coloured by tension, the load and its trail, the "
            "reference point. Drag to rotate; the slider scrubs time. The same viewer for any saved run: "
            "<code>slungload animate RUN --out run.html</code> (or <code>.mp4</code>).</p>" + "".join(parts))


RUNPLOT_VARIANTS = ("vc", "ctc", "sdc")  # each run's plot set in report.html: the paper's two laws and the SDC


def _runplots_html(report: ReproductionReport) -> str:
    """The VC's, the CTC's and the SDC's runs of each test case with the quintic reference (or
    the first one flown; the K_z-scaled CTC runs are in Fig. 4): the plot set of
    ``slungload plot`` (report/runplots.py, the same figures), inlined at ``runplots.COMPACT``,
    one collapsed block per run; a run that failed says so in its summary and in every title."""
    from html import escape

    from slungload.report.html import img_data
    from slungload.report.runplots import COMPACT, PLOT_TITLES, run_pngs

    refs = report.settings["references"]
    ref = "quintic" if "quintic" in refs else refs[0]
    parts = []
    for rec in (r for r in report.records if r.plan.reference == ref and r.plan.variant in RUNPLOT_VARIANTS):
        name, said = escape(rec.name), escape(rec.statement().removeprefix(f"{rec.name}: "))
        if rec.result is None or len(rec.result.t) < 2:
            parts.append(f"<p class=\"statement{' failed' if rec.failed else ''}\"><code>{name}</code>: {said} "
                         f"(no plots: nothing was recorded).</p>")
            continue
        try:
            pngs = run_pngs(rec.result, **COMPACT)
        except Exception as exc:  # a plot set that cannot be drawn costs that run's plots, not the report
            parts.append(f"<p class=bad>{name}: plots failed: {escape(type(exc).__name__)}: {escape(str(exc))}</p>")
            continue
        figs = "".join(f"<figure>{img_data(png, f'{rec.name} {plot}')}<figcaption><code>{name}</code>: "
                       f"{escape(PLOT_TITLES.get(plot, plot))}</figcaption></figure>" for plot, png in pngs.items())
        said = f"<span class=bad>{said}</span>" if rec.failed else said  # 'FAILED (crashed) at t = ...: why'
        parts.append(f"<details class=run id=\"runplots-{name}\"><summary><code>{name}</code>: {said}</summary>"
                     f"<div class=runset>{figs}</div></details>")
    intro = (f"The VC's, the CTC's and the SDC's run of each test case with reference '{escape(ref)}', one by one "
             "(the CTC at 0.8 and 1.2 K_z: Fig. 4): the plot set <code>slungload plot</code> "
             "draws (the same code), from the run's samples at the recorded rate. Open a run to see its swing angle "
             "and rate, cable tensions, thrust and rotor speeds, attitudes, position errors and ground track. "
             f"Drawn small here ({COMPACT['dpi']} dpi, a {COMPACT['colors']}-colour palette) to keep the page light; "
             "<code>slungload plot series/RUN.parquet</code> draws them full size from the stored series "
             f"({SERIES_RATE_HZ:g} Hz unless <code>--all-series</code>).")
    return f"<p>{intro}</p>" + "".join(parts)


def build_report(records: Sequence[RunRecord], out_dir: str | Path, settings: dict, *,
                 html: bool = True, ladder_records: Sequence[RunRecord] | None = None,
                 readings_records: Sequence[RunRecord] | None = None,
                 teams_records: Sequence[RunRecord] | None = None,
                 estimator_records: Sequence[RunRecord] | None = None,
                 frontier: tuple | None = None, disturbance: tuple | None = None) -> ReproductionReport:
    """Tables, figures, summaries and report.html from finished runs (no simulation here).

    ``ladder_records``: the realism ladder's runs (``ladder.ladder_plans`` order);
    ``readings_records``: the readings table's runs (``readings.reading_plans``);
    ``teams_records``: the team scenarios' runs (``teams.team_plans``);
    ``estimator_records``: the SDC flown on each vehicle's on-board load estimate
    (:func:`estimator_plans`);
    ``frontier``: (items, records, quick): the TC1 and TC2 fronts' runs (``frontier.reproduce_items``);
    ``disturbance``: (items, records): the gust and turbulence runs (``disturbance.cases``).
    """
    from slungload import load_scenario
    from slungload.report import tables as T
    from slungload.report.beyond import beyond_html, beyond_markdown, beyond_rows
    from slungload.report.html import write_report

    out = Path(out_dir)
    report = ReproductionReport(out_dir=out, settings=settings, records=list(records))
    files = report.files
    for ref in settings["references"]:
        for number, paper in PAPER_TABLES.items():
            recs = {v: report.record(paper.test_case, v, ref) for v in PAPER_VARIANTS[paper.test_case]}
            t = T.compare_table(paper, recs, ref, settings["model"])
            report.tables.append(t)
            _write(out / "tables" / f"table{number}_{ref}.md", t.to_markdown(), files)
            _write_csv(out / "tables" / f"table{number}_{ref}.csv", t.to_dataframe(), files)
    beyond = beyond_rows(report.record, list(TEST_CASE_VARIANTS), settings["references"])
    if any(r.plan.variant in BEYOND_VARIANTS for r in report.records) and beyond:
        _table_section(report, "sdc_vs_vc", beyond_markdown(beyond, settings["model"]), beyond, "beyond",
                       "Beyond the paper: the swing-damping controller (SDC) against the VC", beyond_html(beyond))
    report.checkpoints = T.checkpoint_rows(load_scenario("tc1"), load_scenario("tc2"))
    _write(out / "tables" / "checkpoints.md", T.checkpoint_markdown(report.checkpoints), files)
    _write_csv(out / "tables" / "checkpoints.csv", T.checkpoint_dataframe(report.checkpoints), files)
    _write(out / "tables" / "paper_self_check.md", T.self_check_markdown(), files)
    _write_csv(out / "tables" / "paper_self_check.csv", T.self_check_dataframe(), files)

    _write_csv(out / "summary.csv", T.summary_dataframe(report.tables), files)
    _write_csv(out / "runs.csv", _runs_dataframe(report.records), files)
    _write(out / "settings.json", json.dumps(settings, indent=2, default=str), files)

    report.figures = make_figures(report, out / "figures")
    from slungload.report import readings as R

    if report.record("tc1", "ctc", settings["references"][0]) is not None:
        heads = R.headline_rows(report.record, settings["references"])
        _table_section(report, "headline_claim", R.headline_markdown(heads), heads, "headline",
                       "The paper's headline claim, checked on the same runs", R.headline_html(heads))
        report.headline = heads
    if readings_records:
        rows = R.readings_rows(readings_records)
        _table_section(report, "readings", R.readings_markdown(rows), rows, "readings",
                       "How the verdict depends on the reading of the paper", R.readings_html(rows))
        report.readings = rows
    if ladder_records:
        from slungload.report.ladder import ladder_html, ladder_markdown, ladder_rows

        plan = ladder_records[0].plan
        lad = (plan.test_case, plan.controller, plan.reference)
        rows = ladder_rows(ladder_records)
        _table_section(report, "ctc_ladder", ladder_markdown(rows, *lad), rows, "ladder",
                       "The CTC from the design model to the paper's set-up and past it: a realism ladder",
                       ladder_html(rows, *lad))
    if teams_records:
        from slungload.report import teams as TM
        from slungload.report.html import _img

        rows = TM.team_rows(teams_records)
        fig = TM.teams_figure(teams_records, out / "figures" / "teams_swing_tension.png")
        body = TM.teams_html(rows)
        if fig is not None:
            files.append(fig)
            body += (f"<figure>{_img(fig, 'teams')}<figcaption>Swing ζ of the VC and the SDC (top) and every "
                     f"cable's tension, per team scenario. File <code>{fig.name}</code>.</figcaption></figure>")
        _table_section(report, "teams", TM.teams_markdown(rows), rows, "teams",
                       "Beyond the paper: teams of three and four vehicles", body)
    if estimator_records:
        _estimator_section(report, estimator_records)
    if frontier is not None:
        from slungload.report import frontier as FR

        rows, md, body, figs = FR.reproduce_section(frontier[0], frontier[1], out / "figures", quick=frontier[2])
        files.extend(figs)
        _table_section(report, "frontier_best", md, rows, "frontier",
                       "Every controller on the same references: the swing-time frontier (TC1, TC2)", body)
    if disturbance is not None:
        from slungload.report import disturbance as DI

        rows = DI.rows_of(*disturbance)
        _table_section(report, "disturbance", "# Disturbance rejection on one reference\n\n" + DI.markdown(rows),
                       rows, "disturbance", "Disturbance rejection on one reference: gust and turbulence (TC1)",
                       DI.html_table(rows))
    from slungload.report.findings import findings_markdown

    run_lines = ["## Runs", ""] + [f"- {r.statement()}" for r in report.records] + [""]
    _write(out / "summary.md", "# slungload reproduction\n\n" + findings_markdown(report) + "\n"
           + "\n".join(run_lines) + "\n" + T.summary_markdown(report.tables), files)
    if html:  # the sections' order in report.html is html.SECTION_ORDER
        report.extra_sections.append(("runplots", "Each run, one by one: the plot set of slungload plot",
                                      _runplots_html(report)))
        report.extra_sections.append(("formation", "The formation in 3-D (interactive)", _viewers_html(report)))
        report.html = write_report(report, out / "report.html")
    return report


def reproduce(out_dir: str | Path = "out", quick: bool = False, model: str = "hifi",
              references: str | Iterable[str] = REFERENCE_KINDS, workers: int | None = None,
              progress: bool = True, *, t_final: float | None = None, overrides: dict | None = None,
              write_csv: bool = False, html: bool = True, runner: Callable | None = None,
              stream: TextIO | None = None, ladder: bool = False, beyond: bool = True,
              readings: bool = False, all_series: bool = False, disturbance: bool = True) -> ReproductionReport:
    """Fly the paper's runs and write its tables and figures into ``out_dir``.

    Parameters
    ----------
    out_dir : path  output folder (created)
    quick : bool  shortened runs (``QUICK_T_FINAL``) for smoke tests
    model : 'hifi' or 'pointmass'  (the point-mass loop flies the CTC only: VC runs are
        reported as not available on that plant)
    references : comma-separated str or iterable  reference kinds to fly
    workers : int or None  process-pool size (None: the CPU count; 1: in this process)
    progress : bool  stderr progress lines
    t_final : float or None  [s]  every run's length (overrides ``quick``)
    overrides : dict or None  dotted scenario overrides applied to every run
    write_csv : bool  write each run's time series as CSV besides Parquet
    all_series : bool  store every recorded sample in float64 (default: SERIES_RATE_HZ, float32)
    html : bool  write report.html
    runner : callable ``runner(scenario) -> Result`` or None  (None: ``slungload.sim.run``);
        picklable when workers > 1
    stream : text stream for progress (default stderr)
    ladder : bool  also fly the realism ladder of the CTC (report/ladder.py; 8 more TC1 runs)
    beyond : bool  also fly the SDC (not in the paper) on both test cases, every reference
    readings : bool  also fly the readings table (report/readings.py: 16 readings x CTC and VC on
        TC1, every reference; hi-fi plant only)
    disturbance : bool  with ``beyond``, also fly the gust and turbulence table
        (report/disturbance.py, 12 TC1 runs; hi-fi plant only)
    """
    refs = parse_references(references)
    if workers is None:
        workers = os.cpu_count() or 1
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers = {workers!r}: must be a positive integer")
    plans = plan_runs(model, refs, quick=quick, t_final=t_final, overrides=overrides, beyond=beyond)
    from slungload.fsio import check_output_dir

    out = check_output_dir(out_dir)  # before any flight: a file or an unwritable place is refused now
    settings = _settings(plans, model, quick, refs, workers, overrides)
    lad_t = t_final if t_final is not None else (QUICK_T_FINAL["tc1"] if quick else None)
    extra: dict[str, list[RunPlan]] = {}
    if ladder:
        from slungload.report.ladder import ladder_plans

        extra["ladder"] = ladder_plans("tc1", "ctc", "quintic" if "quintic" in refs else refs[0], t_final=lad_t)
    if readings and model == "hifi":
        from slungload.report.readings import reading_plans

        extra["readings"] = reading_plans("tc1", refs, model=model, t_final=lad_t)
    if beyond and model == "hifi":
        from slungload.report.teams import team_plans

        over = tuple(sorted((overrides or {}).items()))
        extra["teams"] = team_plans(quick=quick, t_final=t_final, overrides=over)
        extra["estimator"] = estimator_plans(quick=quick, t_final=t_final, overrides=over)
        from slungload.report import disturbance as DI
        from slungload.report.frontier import reproduce_items

        front_items = reproduce_items(quick=quick, t_final=t_final, overrides=over)
        extra["frontier"] = [p for its in front_items.values() for _f, _v, p in its]
        if disturbance:
            dist_items = [(c, k, dataclasses.replace(p, overrides=tuple(sorted({**dict(over),
                                                                                 **dict(p.overrides)}.items()))))
                          for c, k, p in DI.cases(quick)]
            extra["disturbance"] = [p for _c, _k, p in dist_items]
    # one pool for every run: the paper's (with their series), the ladder's and the readings'
    every = plans + [p for ps in extra.values() for p in ps]
    kind = ["paper"] * len(plans) + [w for w, ps in extra.items() for _p in ps]
    prog = Progress(every, min(workers, max(1, sum(p.available for p in every))), stream=stream, enabled=progress)
    prog.start(model)
    if extra:
        prog.note(f"of which the paper's and the SDC's: {len(plans)}; " +
                  ", ".join(f"the {k}: {len(v)} runs" for k, v in extra.items()))
    flown = execute(every, out / "series", workers=workers, write_csv=write_csv, runner=runner, progress=prog,
                    keep_result=[k not in ("readings", "frontier") for k in kind],
                    write_series=[k == "paper" for k in kind],
                    series_rate=None if all_series else SERIES_RATE_HZ)
    records = flown[:len(plans)]
    by_what, k = {}, len(plans)
    for what, ps in extra.items():
        by_what[what] = flown[k:k + len(ps)]
        k += len(ps)
    report = build_report(records, out, settings, html=html, ladder_records=by_what.get("ladder"),
                          readings_records=by_what.get("readings"), teams_records=by_what.get("teams"),
                          estimator_records=by_what.get("estimator"),
                          frontier=(front_items, by_what["frontier"], quick) if "frontier" in by_what else None,
                          disturbance=(dist_items, by_what["disturbance"]) if "disturbance" in by_what else None)
    if progress:
        print(f"reproduce: wrote {out} ({len(report.figures)} figures, {len(report.tables)} tables"
              f"{', report.html' if report.html else ''}) in {_clock(prog.elapsed())}",
              file=stream if stream is not None else sys.stderr)
    return report


# --------------------------------------------------------------------------- CLI
def _references_arg(text: str) -> tuple[str, ...]:
    try:
        return parse_references(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_reproduce_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``slungload reproduce`` on an argparse subparsers object."""
    p = subparsers.add_parser(
        "reproduce", help="fly the paper's runs and write Tables 2, 3, 5, Figures 4-8 and report.html",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out", help="output folder (default ./out)")
    p.add_argument("--quick", action="store_true", help="shortened runs, for smoke tests")
    p.add_argument("--model", choices=list(MODELS), default="hifi", help="plant (default hifi)")
    p.add_argument("--references", type=_references_arg, default=REFERENCE_KINDS,
                   help="comma-separated reference kinds to fly (default step,quintic,px4)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="parallel runs in a process pool (default: CPU count; 1: no pool)")
    p.add_argument("--t-final", type=float, default=None, help="every run's length [s] (overrides --quick)")
    p.add_argument("--no-html", action="store_true", help="do not write report.html")
    p.add_argument("--csv", action="store_true", help="also write every run's time series as CSV")
    add_set_option(p)
    p.add_argument("--no-csv", action="store_true", help=argparse.SUPPRESS)  # the default now; kept for old scripts
    p.add_argument("--all-series", action="store_true",
                   help=f"store every recorded sample in float64 (default: {SERIES_RATE_HZ:g} Hz, float32)")
    p.add_argument("--strict", action="store_true", help="exit with status 3 when any run failed")
    p.add_argument("--paper-only", action="store_true",
                   help="fly only the paper's runs (skip the SDC, which is not in the paper, the teams, the "
                        "estimator, the TC1/TC2 swing-time fronts and the gust table)")
    p.add_argument("--no-ladder", action="store_true",
                   help="skip the CTC realism ladder (8 extra TC1 runs, design model -> paper's set-up -> past it)")
    p.add_argument("--no-readings", action="store_true",
                   help="skip the readings table (16 readings of the paper x CTC, VC on TC1 per reference)")
    p.add_argument("--no-disturbance", action="store_true",
                   help="skip the gust and turbulence table (12 TC1 runs; wind runs take the readable loop, "
                        "~8x slower than the compiled one)")
    p.set_defaults(func=cmd_reproduce)
    return p


def cmd_reproduce(args) -> int:
    """Exit status 0 once the report is written: a run that fails is a finding, reported in the
    tables and report.html. With ``--strict``, 3 when any run failed."""
    report = reproduce(args.out, quick=args.quick, model=args.model, references=args.references,
                       workers=args.workers, progress=True, t_final=args.t_final,
                       overrides=settings_dict(args.set) or None,
                       write_csv=args.csv and not args.no_csv, all_series=args.all_series, html=not args.no_html, ladder=not args.no_ladder,
                       beyond=not args.paper_only, readings=not args.no_readings,
                       disturbance=not args.no_disturbance)
    print(report.summary_text())
    if report.html is not None:
        print(f"report: {report.html}", file=sys.stderr)
    return 3 if (report.failed and args.strict) else 0
