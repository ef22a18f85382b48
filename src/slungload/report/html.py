"""One self-contained report.html: inline CSS, figures embedded as base64 PNG, no network.

Reads a :class:`~slungload.report.reproduce.ReproductionReport` (runs, tables, figures) and
renders every table and figure, the run settings, the end reason of every run and a
statement for each run that ended early or failed.
"""
from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

from slungload.report.paper_values import INDICATOR_LABELS, PAPER_TABLES
from slungload.report.tables import (
    LEGEND, UNITS, ComparisonTable, checkpoint_note, format_pct, format_quantity, format_scalar,
    self_check_dataframe,
)

CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 1.5em auto;
       max-width: 1250px; padding: 0 1em; color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { border-bottom: 2px solid #ccc; padding-bottom: 0.2em;
       margin-top: 2em; } h3 { margin-top: 1.6em; font-size: 1.1em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.86em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; vertical-align: top; }
th { background: #f0f0f0; } td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.paper { background: #f7f7ff; } td.ours { background: #f7fff7; font-weight: 600; }
tr.failed td, td.failed { background: #ffe3e3; } tr.early td { background: #fff4d6; }
tr.skipped td { color: #777; }
.bad { color: #b00; font-weight: 700; } .note { color: #555; font-size: 0.85em; }
.statement { margin: 0.2em 0; } .statement.failed { color: #b00; font-weight: 600; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
nav a { margin-right: 1em; } code { background: #f4f4f4; padding: 0 0.2em; }
.scroll { overflow-x: auto; }
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img alt="{_e(alt)}" src="data:image/png;base64,{data}">'


def comparison_table_html(t: ComparisonTable) -> str:
    """One paper table with ours beside it, in the paper's layout."""
    cols = t.paper.columns
    head1 = "<tr><th rowspan=2>Indicator</th><th rowspan=2>Unit</th>" + "".join(
        f"<th colspan=4>{_e(c.heading)}</th>" for c in cols) + "</tr>"
    head2 = "<tr>" + "<th>paper</th><th>ours</th><th>Δ</th><th>Δ %</th>" * len(cols) + "</tr>"
    rows = []
    for row in t.paper.rows:
        cells = [f"<td>{_e(INDICATOR_LABELS[row.indicator])}</td><td>{_e(UNITS[row.indicator])}</td>"]
        for col in cols:
            c = t.cell(row.indicator, col.key)
            cls = "num ours" + (" failed" if c.ours.flag == "failed" else "")
            cells.append(f'<td class="num paper">{_e(c.paper.text)}</td><td class="{cls}" '
                         f'title="{_e(c.ours.note)}">{_e(c.ours_text())}</td>'
                         f'<td class="num">{_e(c.diff_text())}</td><td class="num">{_e(format_pct(c.diff_pct))}</td>')
        rows.append("<tr>" + "".join(cells) + "</tr>")
    runs = ", ".join(f"{_e(t.paper.column(k).heading)} = <code>{_e(v or 'none')}</code>" for k, v in t.runs.items())
    notes = "".join(f"<li>{_e(n)}</li>" for n in (*LEGEND, *t.notes, *t.paper.notes))
    return (f"<h3 id=\"table{t.paper.number}-{_e(t.reference)}\">{_e(t.title)}</h3>"
            f"<div class=scroll><table>{head1}{head2}{''.join(rows)}</table></div>"
            f"<p class=note>Runs: {runs}. Δ = ours − paper; Δ % = 100 Δ/|paper|; the '(±x%)' in 'ours' "
            f"is our own change against the column the paper's '(±x%)' refers to.</p>"
            f"<ul class=note>{notes}</ul>")


def _runs_html(report) -> str:
    head = ("<tr><th>#</th><th>run</th><th>test case</th><th>controller</th><th>K_z scale</th>"
            "<th>reference</th><th>status</th><th>end reason</th><th>t_end / t_final [s]</th>"
            "<th>t_m [s]</th><th>wall [s]</th><th>message</th></tr>")
    rows = []
    for k, r in enumerate(report.records, 1):
        cls = "failed" if r.failed else ("skipped" if r.status == "skipped" else ("early" if r.ended_early else ""))
        t_m = r.indicators.get("t_m", float("nan"))
        rows.append(
            f"<tr class=\"{cls}\"><td>{k}</td><td><code>{_e(r.name)}</code></td><td>{_e(r.plan.test_case)}</td>"
            f"<td>{_e(r.plan.controller.upper())}</td><td>{r.plan.kz_scale:g}</td><td>{_e(r.plan.reference)}</td>"
            f"<td>{'<span class=bad>' + _e(r.status.upper()) + '</span>' if r.failed else _e(r.status)}</td>"
            f"<td>{_e(r.end_reason)}</td><td class=num>{format_scalar(r.t_end)} / {format_scalar(r.t_final)}</td>"
            f"<td class=num>{format_scalar(t_m) if math.isfinite(t_m) else ('—' if r.result is None else 'not reached')}</td>"
            f"<td class=num>{f'{r.wall_time:.1f}' if math.isfinite(r.wall_time) else '—'}</td><td>{_e(r.message)}</td></tr>")
    statements = []
    for r in report.records:
        if r.failed or r.ended_early or r.status == "skipped":
            cls = "statement failed" if r.failed else "statement"
            statements.append(f"<p class=\"{cls}\">{_e(r.statement())}</p>")
    if not statements:
        statements.append("<p class=statement>Every run reached its final time.</p>")
    return (f"<div class=scroll><table>{head}{''.join(rows)}</table></div>"
            f"<h3>Runs that ended early, failed or were not run</h3>{''.join(statements)}")


def _settings_html(settings: dict) -> str:
    rows = "".join(f"<tr><th style=\"text-align:left\">{_e(k)}</th><td>{_settings_value(v)}</td></tr>"
                   for k, v in settings.items())
    return f"<table>{rows}</table>"


def _settings_value(v) -> str:
    if isinstance(v, dict) and v and all(not isinstance(x, dict) for x in v.values()):
        return "<table>" + "".join(f"<tr><td>{_e(k)}</td><td>{_e(_plain(x))}</td></tr>" for k, x in v.items()) + "</table>"
    return _e(_plain(v))


def _plain(v) -> str:
    if isinstance(v, (dict, list, tuple)):
        return json.dumps(v, default=str)
    return str(v)


def _checkpoints_html(rows) -> str:
    head = "<tr><th>quantity</th><th>unit</th><th>paper</th><th>ours</th><th>max abs diff</th><th>rel diff</th><th>note</th></tr>"
    body = "".join(
        f"<tr><td>{_e(r['symbol'])}</td><td>{_e(r['unit'])}</td><td class=\"num paper\">{_e(format_quantity(r['paper']))}</td>"
        f"<td class=\"num ours\">{_e(format_quantity(r['ours']))}</td><td class=num>{_e(format_scalar(r['max_abs_diff']))}</td>"
        f"<td class=num>{_e(format_scalar(r['rel_diff']))}</td><td>{_e(checkpoint_note(r))}</td></tr>" for r in rows)
    return (f"<div class=scroll><table>{head}{body}</table></div><p class=note>Section 3.3's signs are restored "
            f"as in docs/design-model.md; the text extraction of the paper lost every minus sign.</p>")


def _self_check_html() -> str:
    df = self_check_dataframe()
    head = ("<tr><th>table</th><th>indicator</th><th>column</th><th>printed %</th><th>from printed values %</th>"
            "<th>rounding allows %</th><th>consistent</th></tr>")
    body = "".join(
        f"<tr><td>{r.table}</td><td>{_e(INDICATOR_LABELS[r.indicator])}</td><td>{_e(r.column)}</td>"
        f"<td class=num>{r.printed_pct:+.2f}</td><td class=num>{r.recomputed_pct:+.2f}</td>"
        f"<td class=num>{r.lo_pct:+.2f} … {r.hi_pct:+.2f}</td>"
        f"<td>{'yes' if r.consistent else '<span class=bad>NO</span>'}</td></tr>" for r in df.itertuples())
    return (f"<table>{head}{body}</table><p class=note>'NO': no pair of unrounded values that round to the two "
            f"printed numbers gives the printed percentage (within half a unit of its last digit).</p>")


FIGURE_CAPTIONS = {
    "fig4": "Fig. 4, Test Case 1: swing angle ζ and rate ζ̇ for the VC, the CTC and the CTC at 0.8 K_z and 1.2 K_z (and, when flown, the SDC: not in the paper).",
    "fig5": "Fig. 5, Test Case 1: load kinetic energy E_kin,l(t) and Agent 1's propulsive energy E_prop(t).",
    "fig6": "Fig. 6, Test Case 1: load factor n_x = (g − a_l)_x/g along the primary (north) axis.",
    "fig7": "Fig. 7, Test Case 2: ground track (east right, north up) of the reference and both vehicles.",
    "fig8": "Fig. 8, Test Case 2: swing angle ζ and rate ζ̇ for the VC and the CTC (and, when flown, the SDC: not in the paper).",
}


FINDINGS_FIRST = ("headline", "readings")  # extra sections shown before the settings and tables


def render_report(report) -> str:
    """The whole report as one HTML string."""
    refs = list(report.settings.get("references", []))
    nav = " ".join(f'<a href="#ref-{_e(r)}">reference {_e(r)}</a>' for r in refs)
    extra_nav = "".join(f'<a href="#{_e(a)}">{_e(a)}</a>' for a, _, _ in getattr(report, "extra_sections", []))
    parts = [
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
        "<title>slungload reproduction: Costantini et al., Drones 2025</title>",
        f"<style>{CSS}</style></head><body>",
        "<h1>Reproduction of Tables 2, 3, 5 and Figures 4-8</h1>",
        "<p>Costantini, de Angelis, Giulietti, “Two-Time-Scale Cooperative UAV Transportation of a "
        "Cable-Suspended Load: A Minimal Swing Approach”, <i>Drones</i> 2025, 9(8), 559 "
        "(doi:10.3390/drones9080559). Generated by <code>slungload reproduce</code>.</p>",
        f"<nav><a href=\"#settings\">settings</a><a href=\"#runs\">runs</a><a href=\"#checkpoints\">Section 3.3</a>"
        f"{nav}{extra_nav}<a href=\"#summary\">summary</a><a href=\"#selfcheck\">paper self-check</a></nav>",
    ]
    failed = [r for r in report.records if r.failed]
    if failed:
        parts.append(f"<p class=\"statement failed\">{len(failed)} of {len(report.records)} runs FAILED: "
                     f"{_e(', '.join(r.name for r in failed))}. See the run list.</p>")
    if report.settings.get("quick"):
        parts.append("<p class=\"statement failed\">Quick mode: runs were shortened; the numbers are not "
                     "comparable with the paper's.</p>")
    extra = list(getattr(report, "extra_sections", []))
    first = [sec for sec in extra if sec[0] in FINDINGS_FIRST]  # what the paper's verdict rests on, first
    for anchor, title, body in first:
        parts.append(f"<h2 id=\"{_e(anchor)}\">{_e(title)}</h2>")
        parts.append(body)
    parts += ["<h2 id=settings>Run settings</h2>", _settings_html(report.settings),
              "<h2 id=runs>Runs and how they ended</h2>", _runs_html(report),
              "<h2 id=checkpoints>Section 3.3 checkpoints</h2>", _checkpoints_html(report.checkpoints)]
    for ref in refs:
        parts.append(f"<h2 id=\"ref-{_e(ref)}\">Reference '{_e(ref)}'</h2>")
        for t in report.tables:
            if t.reference == ref:
                parts.append(comparison_table_html(t))
        for (fig_id, fref), path in sorted(report.figures.items()):
            if fref == ref:
                parts.append(f"<figure>{_img(path, f'{fig_id} {ref}')}<figcaption>"
                             f"{_e(FIGURE_CAPTIONS.get(fig_id, fig_id))} Reference '{_e(ref)}', "
                             f"file <code>{_e(Path(path).name)}</code>.</figcaption></figure>")
    for anchor, title, body in extra:
        if (anchor, title, body) in first:
            continue
        parts.append(f"<h2 id=\"{_e(anchor)}\">{_e(title)}</h2>")
        parts.append(body)
    parts.append("<h2 id=summary>Combined summary</h2>")
    parts.append(_summary_html(report.tables))
    parts += ["<h2 id=selfcheck>The paper's own relative columns, recomputed from its printed values</h2>",
              _self_check_html(), "</body></html>"]
    return "\n".join(parts)


def _summary_html(tables) -> str:
    out = []
    for number in sorted(PAPER_TABLES):
        group = [t for t in tables if t.paper.number == number]
        if not group:
            continue
        paper = group[0].paper
        head = "<tr><th>indicator</th><th>unit</th><th>column</th><th>paper</th>" + "".join(
            f"<th>ours ({_e(t.reference)})</th><th>Δ % ({_e(t.reference)})</th>" for t in group) + "</tr>"
        rows = []
        for row in paper.rows:
            for col in paper.columns:
                cells = [f"<td>{_e(INDICATOR_LABELS[row.indicator])}</td><td>{_e(UNITS[row.indicator])}</td>"
                         f"<td>{_e(col.heading)}</td><td class=\"num paper\">{_e(paper.cell(row.indicator, col.key).text)}</td>"]
                for t in group:
                    c = t.cell(row.indicator, col.key)
                    cls = "num ours" + (" failed" if c.ours.flag == "failed" else "")
                    cells.append(f"<td class=\"{cls}\">{_e(c.ours_text())}</td>"
                                 f"<td class=num>{_e(format_pct(c.diff_pct))}</td>")
                rows.append("<tr>" + "".join(cells) + "</tr>")
        out.append(f"<h3>Table {number} ({paper.test_case.upper()}): {_e(paper.title)}</h3>"
                   f"<div class=scroll><table>{head}{''.join(rows)}</table></div>")
    return "".join(out)


def write_report(report, path: str | Path) -> Path:
    """Render ``report`` and write it to ``path`` (UTF-8)."""
    from slungload.fsio import atomic_write_text

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, render_report(report))
    return path
