"""One self-contained report.html: inline CSS, figures embedded as base64 PNG, no network.

Reads a :class:`~slungload.report.reproduce.ReproductionReport` (runs, tables, figures) and
renders it like a paper's results section: a summary of findings computed from the runs
(report/findings.py), then the tables, then the figures, then what goes beyond the paper,
and the raw settings last, collapsed. The order is one list, ``SECTION_ORDER``.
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
.statement { margin: 0.2em 0; } .statement.failed { color: #700; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
nav a { margin-right: 1em; white-space: nowrap; } code { background: #f4f4f4; padding: 0 0.2em; }
details > summary { cursor: pointer; color: #555; }
.scroll { overflow-x: auto; }
.runset { display: grid; grid-template-columns: repeat(auto-fill, minmax(520px, 1fr)); gap: 0 0.8em; }
.runset figure { margin: 0.4em 0; } details.run { margin: 0.3em 0; } details.run[open] { margin-bottom: 1.2em; }
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _img(path: Path, alt: str) -> str:
    return img_data(Path(path).read_bytes(), alt)


def img_data(png: bytes, alt: str) -> str:
    """An <img> carrying the PNG ``png`` inline (base64): the page needs no other file."""
    return f'<img alt="{_e(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}">'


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
    "fig6": "Fig. 6, Test Case 1: load factor n = (g − a_l)/g, every component: n_x along the move (north), n_y, n_z (1 at rest).",
    "fig7": "Fig. 7, Test Case 2: ground track (east right, north up) of the reference and both vehicles.",
    "fig8": "Fig. 8, Test Case 2: swing angle ζ and rate ζ̇ for the VC and the CTC (and, when flown, the SDC: not in the paper).",
    "tension_tc1": "Test Case 1: cable tensions T_1, T_2 of every run (not a figure of the paper).",
    "tension_tc2": "Test Case 2: cable tensions T_1, T_2 of every run (not a figure of the paper).",
}
FIGURE_RULES = ("A failed run is drawn up to where it stopped, with an × there and its end reason and time in "
                "the legend; its crash never sets an axis.")


# --------------------------------------------------------------------------- the report's order
# The report is this list of sections, in this order: a summary of findings, then the tables,
# then the figures, then what goes beyond the paper, and the raw settings last. An id is either
# built here (BUILTIN_SECTIONS) or the anchor of a section that build_report adds to
# ``report.extra_sections`` as (anchor, title, html) -- e.g. through reproduce._table_section.
# A new section: add it to extra_sections and put its anchor here where it belongs; an anchor
# missing from this list still shows, just before the settings.
SECTION_ORDER = (
    "findings",  # summary of findings (report/findings.py)
    "tables", "headline", "readings", "ladder", "runs", "checkpoints", "combined", "selfcheck",  # tables
    "figures",  # Figures 4-8 and the cable tensions
    "runplots",  # each run's own plot set (slungload plot), collapsed per run
    "beyond", "frontier", "disturbance", "teams", "estimator", "formation",  # beyond the paper
    "settings",  # raw settings, collapsed
)
NAV_LABELS = {"findings": "summary of findings", "runs": "runs", "checkpoints": "Section 3.3", "tables": "Tables 2, 3, 5",
              "headline": "headline claim", "readings": "readings", "ladder": "ladder", "combined": "combined summary",
              "selfcheck": "paper self-check", "figures": "figures", "runplots": "each run",
              "beyond": "SDC", "frontier": "frontier", "disturbance": "gusts",
              "teams": "teams", "estimator": "estimator", "formation": "3-D", "settings": "settings"}


def _findings_section(report):
    from slungload.report.findings import findings_html

    return "Summary of findings", findings_html(report)


def _tables_section(report):
    parts = [comparison_table_html(t) for ref in report.settings.get("references", [])
             for t in report.tables if t.reference == ref]
    return "The paper's Tables 2, 3 and 5 against ours", "".join(parts)


def _figures_section(report):
    parts = [f"<p class=note>{_e(FIGURE_RULES)}</p>"]
    for ref in report.settings.get("references", []):
        parts.append(f"<h3 id=\"figures-{_e(ref)}\">Reference '{_e(ref)}'</h3>")
        for (fig_id, fref), path in report.figures.items():
            if fref != ref:
                continue
            notes = " ".join(_e(n) for n in getattr(report, "figure_notes", {}).get((fig_id, fref), []))
            parts.append(f"<figure id=\"{_e(fig_id)}-{_e(ref)}\">{_img(path, f'{fig_id} {ref}')}<figcaption>"
                         f"{_e(FIGURE_CAPTIONS.get(fig_id, fig_id))} {notes} Reference '{_e(ref)}', "
                         f"file <code>{_e(Path(path).name)}</code>.</figcaption></figure>")
    return "Figures", "".join(parts)


def _settings_section(report):
    return ("Run settings", "<details><summary>The raw settings of every run (also <code>settings.json</code>)"
            f"</summary>{_settings_html(report.settings)}</details>")


BUILTIN_SECTIONS = {
    "findings": _findings_section,
    "runs": lambda report: ("Runs and how they ended", _runs_html(report)),
    "checkpoints": lambda report: ("Section 3.3 checkpoints", _checkpoints_html(report.checkpoints)),
    "tables": _tables_section,
    "combined": lambda report: ("Combined summary: every reference", _summary_html(report.tables)),
    "selfcheck": lambda report: ("The paper's own relative columns, recomputed from its printed values",
                                 _self_check_html()),
    "figures": _figures_section,
    "settings": _settings_section,
}


def report_sections(report) -> list[tuple[str, str, str]]:
    """(anchor, title, html) of every section, in ``SECTION_ORDER``; extra sections whose
    anchor the list does not name come just before the settings."""
    extra = {a: (a, t, b) for a, t, b in getattr(report, "extra_sections", [])}
    order = list(SECTION_ORDER)
    unknown = [a for a in extra if a not in order and a not in BUILTIN_SECTIONS]
    order[order.index("settings"):order.index("settings")] = unknown
    out = []
    for anchor in order:
        if anchor in BUILTIN_SECTIONS:
            title, body = BUILTIN_SECTIONS[anchor](report)
            out.append((anchor, title, body))
        elif anchor in extra:
            out.append(extra[anchor])
    return out


def render_report(report) -> str:
    """The whole report as one HTML string: the sections of :func:`report_sections`."""
    sections = report_sections(report)
    nav = " ".join(f'<a href="#{_e(a)}">{_e(NAV_LABELS.get(a, a))}</a>' for a, _, _ in sections)
    parts = [
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
        "<title>slungload reproduction: Costantini et al., Drones 2025</title>",
        f"<style>{CSS}</style></head><body>",
        "<h1>Reproduction of Tables 2, 3, 5 and Figures 4-8</h1>",
        "<p>Costantini, de Angelis, Giulietti, “Two-Time-Scale Cooperative UAV Transportation of a "
        "Cable-Suspended Load: A Minimal Swing Approach”, <i>Drones</i> 2025, 9(8), 559 "
        "(doi:10.3390/drones9080559). Generated by <code>slungload reproduce</code>.</p>",
        f"<nav>{nav}</nav>",
    ]
    for anchor, title, body in sections:
        parts.append(f"<h2 id=\"{_e(anchor)}\">{_e(title)}</h2>")
        parts.append(body)
    parts.append("</body></html>")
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
