"""The report's opening: a summary of findings, computed from the runs (never fixed text).

Three parts, each a list of rows built from what the tables are built from, and rendered
as HTML (report.html opens on them) and Markdown (summary.md):

1. :func:`flight_rows`: which controller flew what, per test case, variant and reference:
   "flew 60 s" or "crashed at 1.52 s" with the reason (a :class:`Flight` per run).
2. :func:`paper_rows`: the paper against ours for both test cases and both controllers, every
   indicator the paper prints (Table 3 for TC1, Table 5 for TC2). The numbers are the cells of
   the :class:`~slungload.report.tables.ComparisonTable` objects the tables print, so the summary
   and the tables cannot disagree.
3. :func:`readings_verdict`: which reading of the paper's text the shipped scenarios take and
   what each other reading does, from the readings table's rows (report/readings.py), and the
   headline claim's verdict per reference.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from html import escape
from typing import Sequence

from slungload.report.paper_values import INDICATOR_LABELS, PAPER_TABLES, RATE_INDICATORS, RATE_NOTE
from slungload.report.runs import ERROR, SKIPPED, VARIANT_LABELS, RunRecord

SUMMARY_CONTROLLERS = ("vc", "ctc")  # the paper's two controllers (Tables 3 and 5)
_T_PREFIX = re.compile(r"^t = ([0-9.eE+-]+) s:\s*")


# --------------------------------------------------------------------------- 1. who flew what
@dataclass(frozen=True)
class Flight:
    """How one run ended, in the summary's words.

    ``outcome``: 'flew' (reached its final time, or stopped at the maneuver's end), 'crashed'
    (any failed end: crashed, diverged, solver failed, cannot hover), 'stopped' (ended early
    without failing), 'error' (the run raised) or 'not run' (the plant cannot fly it).
    """

    test_case: str
    variant: str
    reference: str
    outcome: str
    end_reason: str
    t_end: float  # [s]
    t_final: float  # [s]
    t_m: float  # [s]  NaN when not reached
    reason: str  # why, in words ('' when it flew)

    @property
    def label(self) -> str:
        return f"{self.test_case.upper()} {VARIANT_LABELS.get(self.variant, self.variant)}"

    @property
    def text(self) -> str:
        """'flew 60.0 s, t_m 15.00 s' or 'crashed at 1.52 s: a body reached the ground (z = 0.01 m)'."""
        if self.outcome == "not run":
            return f"not run: {self.reason}"
        if self.outcome == "error":
            return f"error: {self.reason}"
        if self.outcome == "flew":
            t_m = f"t_m {self.t_m:.2f} s" if math.isfinite(self.t_m) else "t_m not reached"
            return f"flew {self.t_end:.1f} s, {t_m}"
        what = self.end_reason.replace("_", " ") if self.outcome == "crashed" else f"stopped ({self.end_reason})"
        return f"{what} at {self.t_end:.2f} s" + (f": {self.reason}" if self.reason else "")


def flight(rec: RunRecord) -> Flight:
    p = rec.plan
    t_m = float(rec.indicators.get("t_m", float("nan")))
    if rec.status == SKIPPED:
        outcome = "not run"
    elif rec.status == ERROR:
        outcome = "error"
    elif rec.failed:
        outcome = "crashed"
    elif rec.ended_early and rec.end_reason != "maneuver_done":
        outcome = "stopped"
    else:
        outcome = "flew"
    reason = "" if outcome == "flew" else _T_PREFIX.sub("", rec.message or "")
    t_end = rec.t_end
    m = _T_PREFIX.match(rec.message or "")
    if outcome == "crashed" and m:  # the time the run says it ended, not its last recorded sample
        t_end = float(m.group(1))
    return Flight(p.test_case, p.variant, p.reference, outcome, rec.end_reason, t_end, rec.t_final, t_m, reason)


def flight_rows(records: Sequence[RunRecord]) -> list[Flight]:
    """One :class:`Flight` per record, in the records' order."""
    return [flight(r) for r in records]


def _flight_grid(flights: Sequence[Flight]):
    """(row labels in first-seen order, references, {(label, reference): Flight})."""
    rows = list(dict.fromkeys((f.test_case, f.variant) for f in flights))
    refs = list(dict.fromkeys(f.reference for f in flights))
    cell = {((f.test_case, f.variant), f.reference): f for f in flights}
    return rows, refs, cell


def _count_sentence(flights: Sequence[Flight]) -> str:
    flown = [f for f in flights if f.outcome != "not run"]
    if not flown:
        return "No run was flown."
    text = f"{sum(f.outcome == 'flew' for f in flown)} of {len(flown)} runs flew their full length"
    for what in ("crashed", "stopped", "error"):
        group = [f for f in flown if f.outcome == what]
        if not group:
            continue
        word = {"crashed": "failed (crashed, diverged or the solver failed)", "stopped": "stopped early",
                "error": "raised an error"}[what]
        text += f"; {len(group)} {word}"
        ts = [f.t_end for f in group if math.isfinite(f.t_end)]
        if ts and what != "error":
            text += f", at {min(ts):.2f} s" if max(ts) - min(ts) < 0.005 else f", at {min(ts):.2f}-{max(ts):.2f} s"
    skipped = len(flights) - len(flown)
    if skipped:
        text += f"; {skipped} not run (not available on this plant)"
    return text + "."


# --------------------------------------------------------------------------- 2. paper against ours
@dataclass(frozen=True)
class PaperRow:
    """One indicator of one controller in one test case: the paper's cell and ours per reference
    (the same :class:`~slungload.report.tables.CellComparison` the tables print)."""

    table: int
    test_case: str
    controller: str
    indicator: str
    unit: str
    paper: str  # as printed, without its "(±x%)"
    ours: dict  # reference -> CellComparison


def paper_rows(tables) -> list[PaperRow]:
    """Rows of Tables 3 (TC1) and 5 (TC2) for the VC and the CTC, ours from every reference's
    :class:`~slungload.report.tables.ComparisonTable` in ``tables``."""
    from slungload.report.tables import UNITS

    rows = []
    for number in (3, 5):
        paper = PAPER_TABLES[number]
        group = [t for t in tables if t.paper.number == number]
        if not group:
            continue
        for ctrl in SUMMARY_CONTROLLERS:
            for row in paper.rows:
                printed = paper.cell(row.indicator, ctrl)
                text = printed.text.split("(")[0].strip()
                rows.append(PaperRow(number, paper.test_case, ctrl, row.indicator, UNITS[row.indicator], text,
                                     {t.reference: t.cell(row.indicator, ctrl) for t in group}))
    return rows


def _by_indicator(rows: Sequence[PaperRow]) -> dict:
    """{(test case, table, indicator, unit): {controller: PaperRow}}, in the tables' row order."""
    out: dict = {}
    for r in rows:
        out.setdefault((r.test_case, r.table, r.indicator, r.unit), {})[r.controller] = r
    return out


def _pct(p: float) -> str:
    """Δ % of a cell, as wide as it needs: '+4.2%', '+344110%'."""
    if p is None or not math.isfinite(p):
        return "—"
    return f"{p:+.0f}%" if abs(p) >= 100 else f"{p:+.1f}%"


def _ref_tag(ref: str, refs: Sequence[str]) -> str:
    return f" ({ref})" if len(refs) > 1 else ""


_PAPER_NOTE = ("The cells of Tables 3 and 5 below; Δ = 100 (ours − paper)/|paper| %. † t_m not reached: over the "
               "whole run, not compared; ‡ failed run: over the part that ran, not compared; n/a: not flown on this "
               "plant. § " + RATE_NOTE)


# --------------------------------------------------------------------------- 3. readings verdict
@dataclass(frozen=True)
class ChoiceVerdict:
    """What departing from the paper's reading in one choice does, over the readings flown."""

    option: str
    label: str
    paper_value: str
    other_value: str
    alone: dict  # controller -> Outcome of the reading departing in this choice only (None if not flown)
    n: int  # readings that depart in this choice
    crashed: dict  # controller -> (count, min t_end, max t_end)


def _crash_stats(outcomes) -> tuple[int, float, float]:
    ts = [o.t_end for o in outcomes if o.failed]
    return (len(ts), min(ts), max(ts)) if ts else (0, float("nan"), float("nan"))


def readings_verdict(rows) -> dict:
    """Per reference: the paper's reading and its outcomes, one :class:`ChoiceVerdict` per choice.

    ``rows``: :class:`~slungload.report.readings.ReadingRow` list. Returns
    ``{reference: {"paper": ReadingRow or None, "choices": [ChoiceVerdict], "others": (n, {ctrl: crashed count})}}``.
    """
    from slungload.report.readings import CHOICE_LABELS, CHOICES, CONTROLLERS

    out = {}
    for ref in dict.fromkeys(r.reference for r in rows):
        group = [r for r in rows if r.reference == ref]
        paper = next((r for r in group if r.reading.is_paper), None)
        choices = []
        for opt, p_val, o_val in CHOICES:
            dep = [r for r in group if opt in r.reading.departures]
            alone = next((r for r in dep if r.reading.departures == (opt,)), None)
            choices.append(ChoiceVerdict(opt, CHOICE_LABELS[opt], p_val, o_val,
                                         {c: (alone.outcomes[c] if alone else None) for c in CONTROLLERS}, len(dep),
                                         {c: _crash_stats([r.outcomes[c] for r in dep]) for c in CONTROLLERS}))
        others = [r for r in group if not r.reading.is_paper]
        out[ref] = {"paper": paper, "choices": choices,
                    "others": (len(others), {c: _crash_stats([r.outcomes[c] for r in others])[0] for c in CONTROLLERS})}
    return out


def _outcome_text(o) -> str:
    if o is None:
        return "not flown"
    if o.failed:
        return f"{o.end_reason.replace('_', ' ')} at {o.t_end:.1f} s"
    t_m = f"t_m {o.t_m:.2f} s" if math.isfinite(o.t_m) else "t_m not reached"
    return f"flew ({t_m})"


def _stats_text(stats, n) -> str:
    k, lo, hi = stats
    if k == 0:
        return f"flew in all {n}"
    when = f"{lo:.1f} s" if abs(hi - lo) < 0.05 else f"{lo:.1f}-{hi:.1f} s"
    return f"crashed in {k} of {n}, at {when}"


# --------------------------------------------------------------------------- rendering
def _f(x, d=2) -> str:
    return f"{x:.{d}f}" if isinstance(x, (int, float)) and math.isfinite(x) else "—"


def findings_html(report) -> str:
    """The summary of findings for report.html (tables use the report's CSS classes)."""

    parts = [f"<p>{escape(_setting_sentence(report.settings))}</p>"]
    flights = flight_rows(report.records)
    rows, refs, cell = _flight_grid(flights)
    # 1. who flew what
    head = "<tr><th>run</th>" + "".join(f"<th>reference '{escape(r)}'</th>" for r in refs) + "</tr>"
    body = []
    for key in rows:
        label = next(f.label for f in flights if (f.test_case, f.variant) == key)
        tds = []
        for ref in refs:
            f = cell.get((key, ref))
            if f is None:
                tds.append("<td>—</td>")
                continue
            cls = {"crashed": "failed", "error": "failed", "stopped": "early", "not run": "skipped"}.get(f.outcome, "")
            tds.append(f"<td class=\"{cls}\">{escape(f.text)}</td>")
        body.append(f"<tr><td>{escape(label)}</td>{''.join(tds)}</tr>")
    parts.append(f"<h3 id=findings-flights>Which controller flew what</h3><p>{escape(_count_sentence(flights))}</p>"
                 f"<div class=scroll><table>{head}{''.join(body)}</table></div>")
    # 2. paper against ours
    prow = paper_rows(report.tables)
    if prow:
        refs_t = list(prow[0].ours)
        ctrls = list(dict.fromkeys(r.controller for r in prow))
        head = ("<tr><th rowspan=2>indicator</th><th rowspan=2>unit</th>"
                + "".join(f"<th colspan={1 + 2 * len(refs_t)}>{c.upper()}</th>" for c in ctrls) + "</tr><tr>"
                + "".join("<th>paper</th>" + "".join(f"<th>ours{_ref_tag(r, refs_t)}</th><th>Δ</th>" for r in refs_t)
                          for _c in ctrls) + "</tr>")
        body, width, last = [], 2 + len(ctrls) * (1 + 2 * len(refs_t)), None
        for (tc, table, ind, unit), by_ctrl in _by_indicator(prow).items():
            if (tc, table) != last:
                body.append(f"<tr><th colspan={width} style=\"text-align:left\">{tc.upper()}: Table {table}</th></tr>")
                last = (tc, table)
            tds = ""
            for c in ctrls:
                r = by_ctrl[c]
                tds += f"<td class=\"num paper\">{escape(r.paper)}</td>" + "".join(
                    f"<td class=\"num ours{' failed' if cc.ours.flag == 'failed' else ''}\" title=\"{escape(cc.ours.note)}\">"
                    f"{escape(cc.value_text())}</td><td class=num>{escape(_pct(cc.diff_pct))}</td>"
                    for cc in r.ours.values())
            mark = " §" if ind in RATE_INDICATORS else ""
            body.append(f"<tr><td>{escape(INDICATOR_LABELS[ind])}{mark}</td><td>{escape(unit)}</td>{tds}</tr>")
        parts.append("<h3 id=findings-paper>The paper against ours</h3>"
                     f"<div class=scroll><table>{head}{''.join(body)}</table></div>"
                     f"<p class=note>{escape(_PAPER_NOTE)}</p>")
    # 3. readings verdict and the headline claim
    parts.append("<h3 id=findings-readings>The readings verdict</h3>" + _readings_html(report))
    return "".join(parts)


def _setting_sentence(settings: dict) -> str:
    refs = ", ".join(settings.get("references", []))
    text = (f"{settings.get('runs', '?')} runs on the {settings.get('model', '?')} plant, references {refs}; "
            f"the paper's reading of its text unless a table says otherwise.")
    if settings.get("quick") or _shortened(settings):
        text += (" Shortened runs (quick mode or --t-final): t_m and the integrals are not comparable with the "
                 "paper's.")
    if settings.get("overrides"):
        text += " Overrides: " + ", ".join(f"{k} = {v}" for k, v in settings["overrides"].items()) + "."
    return text


def _shortened(settings: dict) -> bool:
    from slungload import load_scenario

    for tc in ("tc1", "tc2"):
        tf = (settings.get(f"{tc} settings") or {}).get("t_final_s")
        try:
            if isinstance(tf, (int, float)) and tf < load_scenario(tc).sim.t_final:
                return True
        except Exception:  # a scenario that cannot load: say nothing about its length
            pass
    return False


def _readings_html(report) -> str:
    from slungload.report.readings import CONTROLLERS, PAPER_I_ZETA

    out = []
    rows = list(getattr(report, "readings", []) or [])
    if not rows:
        why = ("the readings table flies on the hi-fi plant only" if report.settings.get("model") != "hifi"
               else "the readings table was not flown (--no-readings)")
        out.append(f"<p>Not available: {escape(why)}.</p>")
    verdict = readings_verdict(rows)
    if verdict:
        leads = []
        for ref, v in verdict.items():
            paper = v["paper"]
            n_other, crashed = v["others"]
            said = ("; ".join(f"the {c.upper()} {_outcome_text(paper.outcomes[c])}" for c in CONTROLLERS)
                    if paper is not None else "not flown")
            leads.append(f"<li>reference '{escape(ref)}': {escape(said)}; of the {n_other} other readings the "
                         + " and the ".join(f"{c.upper()} crashed in {crashed[c]}" for c in CONTROLLERS) + "</li>")
        first = next(iter(verdict.values()))["choices"]
        out.append(f"<p>The shipped scenarios take the paper's reading ({escape(', '.join(f'{c.label} = {c.paper_value}' for c in first))}), "
                   f"{escape(rows[0].test_case.upper())}:</p><ul>{''.join(leads)}</ul>")
        head = ("<tr><th>choice</th><th>the paper's reading (default)</th><th>the other reading</th><th>reference</th>"
                + "".join(f"<th>{c.upper()}: the other reading alone</th>" for c in CONTROLLERS)
                + "".join(f"<th>{c.upper()}: every reading with it</th>" for c in CONTROLLERS) + "</tr>")
        body = []
        for k, c0 in enumerate(first):
            for j, (ref, v) in enumerate(verdict.items()):
                c = v["choices"][k]
                lead = (f"<td rowspan={len(verdict)}>{escape(c.label)} (<code>{escape(c.option)}</code>)</td>"
                        f"<td rowspan={len(verdict)}>{escape(c.paper_value)}</td>"
                        f"<td rowspan={len(verdict)}>{escape(c.other_value)}</td>") if j == 0 else ""
                body.append(
                    f"<tr>{lead}<td>{escape(ref)}</td>"
                    + "".join(f"<td class=\"{'failed' if c.alone[x] is not None and c.alone[x].failed else ''}\">"
                              f"{escape(_outcome_text(c.alone[x]))}</td>" for x in CONTROLLERS)
                    + "".join(f"<td>{escape(_stats_text(c.crashed[x], c.n))}</td>" for x in CONTROLLERS) + "</tr>")
        out.append(f"<div class=scroll><table>{head}{''.join(body)}</table></div>")
    heads = list(getattr(report, "headline", []) or [])
    if heads:
        ratio = PAPER_I_ZETA["ctc"] / PAPER_I_ZETA["vc"]
        items = "".join(f"<li>reference '{escape(h.reference)}': {escape(h.verdict)}</li>" for h in heads)
        out.append(f"<p>The headline claim (Table 3: the CTC's I_ζ {PAPER_I_ZETA['ctc']} against the VC's "
                   f"{PAPER_I_ZETA['vc']} deg s, ratio {ratio:.2f}), on the same TC1 runs:</p><ul>{items}</ul>")
    return "".join(out)


def findings_markdown(report) -> str:
    """The same summary as Markdown (the head of summary.md)."""
    from slungload.report.readings import CONTROLLERS

    out = ["## Summary of findings", "", _setting_sentence(report.settings), "", "### Which controller flew what", ""]
    flights = flight_rows(report.records)
    rows, refs, cell = _flight_grid(flights)
    out += [_count_sentence(flights), "", "| run | " + " | ".join(f"reference '{r}'" for r in refs) + " |",
            "|---|" + "---|" * len(refs)]
    for key in rows:
        label = next(f.label for f in flights if (f.test_case, f.variant) == key)
        out.append(f"| {label} | " + " | ".join(cell[(key, r)].text.replace("|", "\\|") if (key, r) in cell else "—"
                                               for r in refs) + " |")
    prow = paper_rows(report.tables)
    if prow:
        refs_t = list(prow[0].ours)
        ctrls = list(dict.fromkeys(r.controller for r in prow))
        head = ["test case", "indicator", "unit"]
        for c in ctrls:
            head += [f"{c.upper()} paper"] + [x for r in refs_t for x in (f"{c.upper()} ours{_ref_tag(r, refs_t)}",
                                                                          f"{c.upper()} Δ %{_ref_tag(r, refs_t)}")]
        out += ["", "### The paper against ours", "", "| " + " | ".join(head) + " |",
                "|---|---|---|" + "---:|" * (len(head) - 3)]
        for (tc, table, ind, unit), by_ctrl in _by_indicator(prow).items():
            cells = [f"{tc.upper()} (Table {table})", INDICATOR_LABELS[ind] + (" §" if ind in RATE_INDICATORS else ""),
                     unit]
            for c in ctrls:
                r = by_ctrl[c]
                cells += [r.paper.replace(chr(0x2212), "-")] + [x for cc in r.ours.values()
                                                                for x in (cc.value_text(), _pct(cc.diff_pct))]
            out.append("| " + " | ".join(cells) + " |")
        out += ["", _PAPER_NOTE]
    out += ["", "### The readings verdict", ""]
    for ref, v in readings_verdict(list(getattr(report, "readings", []) or [])).items():
        paper = v["paper"]
        out.append(f"Reference '{ref}': the paper's reading "
                   + (", ".join(f"the {c.upper()} {_outcome_text(paper.outcomes[c])}" for c in CONTROLLERS)
                      if paper is not None else "not flown") + ".")
        for c in v["choices"]:
            out.append(f"- {c.label} = {c.other_value} (default {c.paper_value}): alone, "
                       + ", ".join(f"{k.upper()} {_outcome_text(c.alone[k])}" for k in CONTROLLERS)
                       + "; over every reading with it, "
                       + ", ".join(f"{k.upper()} {_stats_text(c.crashed[k], c.n)}" for k in CONTROLLERS) + ".")
        out.append("")
    for h in getattr(report, "headline", []) or []:
        out.append(f"- Headline claim, reference '{h.reference}': {h.verdict}")
    return "\n".join(out) + "\n"
