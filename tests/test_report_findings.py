"""The report's summary of findings, its section order and the figures' crash handling, on
synthetic run records and curves (no flights)."""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from slungload.report import findings as FD
from slungload.report.figures import _time_panels
from slungload.report.html import SECTION_ORDER, render_report
from slungload.report.paper_values import PAPER_TABLES
from slungload.report.readings import Outcome, ReadingRow, all_readings
from slungload.report.reproduce import ReproductionReport
from slungload.report.runplots import runs_limits
from slungload.report.runs import RunPlan, RunRecord
from slungload.report.tables import compare_table

CRASH = "t = 1.520 s: a body reached the ground (z = 0.01 m)"


def _record(tc, variant, ref="quintic", status="ok", end="time_up", t_end=60.0, message="", **ind):
    return RunRecord(plan=RunPlan(tc, variant, ref), status=status, end_reason=end, message=message,
                     indicators=ind, to_end=dict(ind), t_end=t_end, t_final=60.0)


def _report(tmp_path, records, readings=()):
    rec = {(r.plan.test_case, r.plan.variant): r for r in records}
    tables = [compare_table(p, {v: rec.get((p.test_case, v)) for v in [c.key for c in p.columns]}, "quintic", "hifi")
              for p in PAPER_TABLES.values()]
    settings = {"model": "hifi", "references": ["quintic"], "runs": len(records), "quick": False}
    return ReproductionReport(out_dir=Path(tmp_path), settings=settings, records=list(records), tables=tables,
                              readings=list(readings))


def _records():
    return [_record("tc1", "vc", t_m=21.0, I_zeta=70.0, zeta_av=3.3),
            _record("tc1", "ctc", status="failed", end="crashed", t_end=1.52, message=CRASH, I_zeta=0.4),
            _record("tc2", "vc", t_m=80.0, I_zeta=140.0), _record("tc2", "ctc", t_m=79.0, I_zeta=83.0)]


def test_summary_says_who_crashed_when_and_why(tmp_path):
    flights = {(f.test_case, f.variant): f for f in FD.flight_rows(_records())}
    crashed = flights[("tc1", "ctc")]
    assert crashed.outcome == "crashed" and crashed.text == "crashed at 1.52 s: a body reached the ground (z = 0.01 m)"
    assert flights[("tc1", "vc")].text == "flew 60.0 s, t_m 21.00 s"
    html = FD.findings_html(_report(tmp_path, _records()))
    assert '<td class="failed">crashed at 1.52 s: a body reached the ground' in html
    assert "3 of 4 runs flew their full length" in html


def test_summary_numbers_are_the_tables_cells(tmp_path):
    report = _report(tmp_path, _records())
    rows = FD.paper_rows(report.tables)
    assert {(r.test_case, r.controller) for r in rows} == {("tc1", "vc"), ("tc1", "ctc"), ("tc2", "vc"), ("tc2", "ctc")}
    assert len(rows) == 4 * len(PAPER_TABLES[3].rows)  # every indicator the paper prints
    t3 = next(t for t in report.tables if t.paper.number == 3)
    vc_izeta = next(r for r in rows if (r.test_case, r.controller, r.indicator) == ("tc1", "vc", "I_zeta"))
    assert vc_izeta.ours["quintic"] is t3.cell("I_zeta", "vc") and vc_izeta.paper == "67.39"
    ctc_izeta = next(r for r in rows if (r.test_case, r.controller, r.indicator) == ("tc1", "ctc", "I_zeta"))
    assert ctc_izeta.ours["quintic"].value_text().endswith("‡")  # the crashed run's part, marked, not compared
    assert math.isnan(ctc_izeta.ours["quintic"].diff_pct)


def test_readings_verdict_counts_what_each_other_reading_does(tmp_path):
    ok = Outcome("time_up", False, 60.0, 15.0, 49.0, 110.0, 1.0, 5.0)
    rows = []
    for r in all_readings():  # the CTC crashes whenever the load's state comes over the link
        crash = "sensors.payload_source" in r.departures
        ctc = Outcome("crashed", True, 1.5 + 0.1 * len(r.departures), *[math.nan] * 5) if crash else ok
        rows.append(ReadingRow(r, "tc1", "quintic", {"ctc": ctc, "vc": ok}))
    v = FD.readings_verdict(rows)["quintic"]
    assert v["paper"].reading.is_paper and v["others"] == (15, {"ctc": 8, "vc": 0})
    link = next(c for c in v["choices"] if c.option == "sensors.payload_source")
    assert link.crashed["ctc"] == (8, 1.6, 1.9) and link.crashed["vc"][0] == 0
    assert link.alone["ctc"].failed and not link.alone["vc"].failed
    html = FD.findings_html(_report(tmp_path, _records(), rows))
    assert "crashed in 8 of 8, at 1.6-1.9 s" in html and "the CTC crashed in 8 and the VC crashed in 0" in html


def test_report_opens_on_the_summary_then_tables_then_figures(tmp_path):
    report = _report(tmp_path, _records())
    report.extra_sections += [("readings", "Readings", "<p>r</p>"), ("newthing", "A new section", "<p>n</p>")]
    html = render_report(report)
    at = {a: html.index(f'<h2 id="{a}"') for a in ("findings", "runs", "tables", "readings", "figures", "newthing",
                                                  "settings")}
    assert at["findings"] < at["tables"] < at["readings"] < at["runs"] < at["figures"] < at["newthing"] < at["settings"]
    assert "<details>" in html[at["settings"]:]  # raw settings collapsed, at the end
    assert 'id="table3-quintic"' in html
    assert SECTION_ORDER[0] == "findings" and SECTION_ORDER[-1] == "settings"


def test_a_crash_spike_sets_no_axis_and_a_run_that_flew_stays_in_view():
    t = np.linspace(0.0, 60.0, 6001)
    flew = np.sin(t)
    flew[(t > 5) & (t < 5.5)] = 2.5  # a real overshoot of a run that flew
    tc = t[t <= 10.0]
    crash = 0.5 * np.cos(tc)
    crash[-5:] = 5e3  # the crash spike in its last samples
    (lo, hi), clipped = runs_limits([(t, flew, False), (tc, crash, True)])
    assert clipped and hi >= 2.5 and lo <= -1.0 and hi < 10.0


def test_a_crashed_run_is_marked_and_an_unseen_curve_is_not_in_the_legend():
    t = np.linspace(0.0, 20.0, 2001)
    runs = {"VC": SimpleNamespace(t=t, y=np.sin(t)), "VC copy": SimpleNamespace(t=t, y=np.sin(t)),
            "CTC": SimpleNamespace(t=t[:300], y=np.r_[np.cos(t[:295]), np.full(5, 1e4)])}
    runs = {"VC copy": runs["VC copy"], "VC": runs["VC"], "CTC": runs["CTC"]}  # the copy drawn first, under VC
    fig = _time_panels(runs, [("y [m]", lambda r: r.y, None)], "title", None, None, None, None, {"CTC": "crashed"})
    ax = fig.axes[0]
    names = [txt.get_text() for txt in ax.get_legend().get_texts()]
    assert names == ["VC copy, VC (the same curve)", "CTC: crashed at 3.0 s"]  # one entry for the two that coincide
    assert ax.get_ylim()[1] < 10.0
    assert any("the curves of VC copy, VC coincide" in n for n in fig.caption_notes)
    assert any("off scale" in n for n in fig.caption_notes)
