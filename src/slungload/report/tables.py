"""Tables 2, 3 and 5 in the paper's layout, the paper's value beside ours, and the differences.

For each indicator row and paper column a :class:`CellComparison` holds the printed cell,
our value, the difference ours - paper (absolute, and in % of |paper|) and, for the columns
the paper gives a "(±x%)" for, that relative change recomputed from our own runs (ours
against our reference column, e.g. our CTC against our VC in Table 3).

Our value is marked when it is not the plain indicator:
- ``†`` t_m was not reached within the run: t_m is shown as "> t_end" and the integrals and
  averages cover the whole run [0, t_end] instead of [0, t_m];
- ``‡`` the run failed: the numbers cover the part that ran;
- ``n/a`` the run was not flown on this plant, raised, or the plant records no rotor data
  (E_prop on the point-mass plant).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from slungload.report.paper_values import (
    INDICATOR_LABELS, PaperTable, PrintedCell, SECTION_3_3, paper_self_check, relative_pct,
)
from slungload.report.runs import ERROR, SKIPPED, RunRecord

# flags of OurValue
PLAIN = ""
TO_END = "to_end"  # t_m not reached: over [0, t_end]
FAILED_PART = "failed"  # failed run: over the part that ran
NOT_RUN = "not_run"  # skipped or raised
NO_DATA = "no_data"  # the plant records no such signal
MARKS = {PLAIN: "", TO_END: "†", FAILED_PART: "‡", NOT_RUN: "", NO_DATA: ""}
LEGEND = ("† t_m not reached within the run: t_m shown as '> t_end', integrals and averages over "
          "the whole run [0, t_end], not compared with the paper's [0, t_m] (no Δ).",
          "‡ the run failed: values over the part that ran (see the run list), not compared with the paper (no Δ).",
          "n/a: not flown on this plant, the run raised, or no rotor data (E_prop on the point-mass plant).")
UNITS = {"t_m": "s", "I_zeta": "deg s", "zeta_av": "deg", "I_zetadot": "deg", "zetadot_av": "deg/s",
         "E_prop": "Wh"}


@dataclass(frozen=True)
class OurValue:
    """Our number for one table cell, and how far it is the paper's indicator (``flag``)."""

    value: float
    flag: str = PLAIN
    note: str = ""

    @property
    def numeric(self) -> bool:
        return math.isfinite(self.value)


def our_value(record: RunRecord | None, indicator: str) -> OurValue:
    """The value of ``indicator`` from one run, flagged as described in the module docstring."""
    nan = float("nan")
    if record is None:
        return OurValue(nan, NOT_RUN, "no run")
    if record.status == SKIPPED:
        return OurValue(nan, NOT_RUN, record.message)
    if record.status == ERROR:
        return OurValue(nan, NOT_RUN, "run raised: " + record.message)
    failed = record.failed
    if record.t_m_reached:
        value = float(record.indicators.get(indicator, nan))
        flag = FAILED_PART if failed else PLAIN
    elif indicator == "t_m":
        return OurValue(nan, FAILED_PART if failed else TO_END, f"> {record.t_end:.2f}")
    else:
        value = float(record.to_end.get(indicator, nan))
        flag = FAILED_PART if failed else TO_END
    if indicator == "E_prop" and not math.isfinite(value):
        return OurValue(nan, NO_DATA, "no rotor data on this plant")
    return OurValue(value, flag)


def format_number(x: float, decimals: int) -> str:
    """``x`` with the paper cell's decimals, widened to at least 3 significant digits."""
    if not math.isfinite(x):
        return "—"
    text = f"{x:.{decimals}f}"
    if text.startswith("-") and not text.strip("-0."):
        text = text[1:]  # no "-0.00"
    digits = text.replace("-", "").replace(".", "").lstrip("0")
    if len(digits) < 3 and x != 0.0:
        text = f"{x:.3g}"
    return text


def format_pct(p: float | None) -> str:
    if p is None or not math.isfinite(p):
        return "—"
    return f"{p:+.2f}%"


@dataclass(frozen=True)
class CellComparison:
    """One indicator in one paper column.

    Attributes
    ----------
    paper : PrintedCell
    ours : OurValue
    diff : float  ours - paper, in the row's unit (NaN when ours is not numeric)
    diff_pct : float  100 (ours - paper)/|paper| [%]
    ours_rel_pct : float or None  our "(±x%)": 100 (ours - ours_ref)/|ours_ref| against the
        column the paper's "(±x%)" refers to; None for a column without one
    ours_rel_flag : str  the worse of the two flags entering ours_rel_pct
    """

    paper: PrintedCell
    ours: OurValue
    diff: float
    diff_pct: float
    ours_rel_pct: float | None = None
    ours_rel_flag: str = PLAIN

    def value_text(self) -> str:
        """Our value with its mark, in the paper cell's decimals (no "(±x%)")."""
        o = self.ours
        if o.flag == NOT_RUN or o.flag == NO_DATA:
            return "n/a"
        if not o.numeric:
            return (o.note or "—") + MARKS[o.flag]
        return format_number(o.value, self.paper.decimals) + MARKS[o.flag]

    def ours_text(self) -> str:
        """:meth:`value_text` and, where the paper prints one, our own "(±x%)"."""
        text = self.value_text()
        if not self.ours.numeric:
            return text
        if self.ours_rel_pct is not None and math.isfinite(self.ours_rel_pct):
            text += f" ({format_pct(self.ours_rel_pct)}){MARKS[self.ours_rel_flag]}"
        return text

    def diff_text(self) -> str:
        return format_number(self.diff, self.paper.decimals) if math.isfinite(self.diff) else "—"


def _worse(a: str, b: str) -> str:
    order = [PLAIN, TO_END, FAILED_PART, NO_DATA, NOT_RUN]
    return a if order.index(a) >= order.index(b) else b


@dataclass(frozen=True)
class ComparisonTable:
    """A paper table (2, 3 or 5) with our values from one reference kind."""

    paper: PaperTable
    reference: str
    model: str
    cells: dict  # (indicator, column key) -> CellComparison
    runs: dict  # column key -> run name ('' when there was no run)
    notes: tuple = ()  # run-specific remarks (which runs failed, were skipped, ...)

    @property
    def title(self) -> str:
        return (f"Table {self.paper.number} ({self.paper.test_case.upper()}), reference '{self.reference}', "
                f"{self.model} plant: {self.paper.title}")

    def cell(self, indicator: str, column: str) -> CellComparison:
        return self.cells[(indicator, column)]

    # ----------------------------------------------------------------- renderings
    def header(self) -> list[str]:
        head = ["Indicator", "Unit"]
        for col in self.paper.columns:
            h = col.heading
            head += [f"{h}: paper", f"{h}: ours", f"{h}: Δ", f"{h}: Δ %"]
        return head

    def body(self) -> list[list[str]]:
        """Display rows (strings) in the paper's layout, one per indicator."""
        out = []
        for row in self.paper.rows:
            line = [INDICATOR_LABELS[row.indicator], UNITS[row.indicator]]
            for col in self.paper.columns:
                c = self.cell(row.indicator, col.key)
                line += [c.paper.text.replace("\u2212", "-"), c.ours_text(), c.diff_text(),
                         format_pct(c.diff_pct)]
            out.append(line)
        return out

    def to_markdown(self) -> str:
        lines = [f"### {self.title}", ""]
        head = self.header()
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "|".join(["---"] * 2 + ["---:"] * (len(head) - 2)) + "|")
        for line in self.body():
            lines.append("| " + " | ".join(_md_escape(x) for x in line) + " |")
        lines.append("")
        runs = ", ".join(f"{self.paper.column(k).heading} = `{v or 'none'}`" for k, v in self.runs.items())
        lines.append(f"Runs: {runs}. Δ = ours - paper; Δ % = 100 Δ/|paper|; '(±x%)' in 'ours' is our "
                     f"own change against the column the paper's '(±x%)' refers to.")
        lines.append("")
        for note in (*LEGEND, *self.notes, *self.paper.notes):
            lines.append(f"- {note}")
        lines.append("")
        return "\n".join(lines)

    def to_dataframe(self):
        """Numeric wide table, one row per indicator (CSV-ready)."""
        import pandas as pd

        rows = []
        for row in self.paper.rows:
            rec = {"table": self.paper.number, "reference": self.reference, "model": self.model,
                   "indicator": row.indicator, "unit": UNITS[row.indicator],
                   "unit_printed": row.unit_printed}
            for col in self.paper.columns:
                c = self.cell(row.indicator, col.key)
                k = col.key
                rec[f"{k}_paper"] = c.paper.value
                rec[f"{k}_paper_rel_pct"] = c.paper.relative_pct
                rec[f"{k}_ours"] = c.ours.value
                rec[f"{k}_ours_rel_pct"] = c.ours_rel_pct
                rec[f"{k}_diff"] = c.diff
                rec[f"{k}_diff_pct"] = c.diff_pct
                rec[f"{k}_flag"] = c.ours.flag or "plain"
                rec[f"{k}_run"] = self.runs.get(k, "")
            rows.append(rec)
        return pd.DataFrame(rows)

    def long_rows(self) -> list[dict]:
        """One dict per (indicator, column): the combined summary's rows."""
        out = []
        for row in self.paper.rows:
            for col in self.paper.columns:
                c = self.cell(row.indicator, col.key)
                out.append({"table": self.paper.number, "test_case": self.paper.test_case,
                            "reference": self.reference, "model": self.model,
                            "indicator": row.indicator, "unit": UNITS[row.indicator],
                            "column": col.key, "run": self.runs.get(col.key, ""),
                            "paper": c.paper.value, "paper_rel_pct": c.paper.relative_pct,
                            "ours": c.ours.value, "ours_rel_pct": c.ours_rel_pct,
                            "diff": c.diff, "diff_pct": c.diff_pct, "flag": c.ours.flag or "plain",
                            "ours_text": c.ours_text()})
        return out


def _md_escape(text: str) -> str:
    return str(text).replace("|", "\\|")


def compare_table(paper: PaperTable, records: Mapping[str, RunRecord | None], reference: str,
                  model: str) -> ComparisonTable:
    """Set our runs against one paper table.

    Parameters
    ----------
    paper : PaperTable  (paper_values.TABLE_2, TABLE_3 or TABLE_5)
    records : mapping column key (variant) -> RunRecord or None, for the runs of
        ``paper.test_case`` flown with ``reference``
    reference, model : str  for the titles
    """
    cells = {}
    for row in paper.rows:
        ours = {col.key: our_value(records.get(col.key), row.indicator) for col in paper.columns}
        for col, printed in zip(paper.columns, row.cells):
            o = ours[col.key]
            # a failed run's numbers cover the part that ran, and a run that never reached t_m
            # integrates over [0, t_end] instead of [0, t_m]: shown (marked), never compared
            comparable = o.numeric and o.flag == PLAIN
            diff = o.value - printed.value if comparable else float("nan")
            rel, rel_flag = None, PLAIN
            if col.relative_to is not None:
                base = ours[col.relative_to]
                rel_flag = _worse(o.flag, base.flag)
                rel = relative_pct(o.value, base.value) if rel_flag == PLAIN else float("nan")
            cells[(row.indicator, col.key)] = CellComparison(
                paper=printed, ours=o, diff=diff,
                diff_pct=relative_pct(o.value, printed.value) if comparable else float("nan"),
                ours_rel_pct=rel, ours_rel_flag=rel_flag)
    runs = {col.key: (records[col.key].name if records.get(col.key) is not None else "")
            for col in paper.columns}
    notes = []
    for col in paper.columns:
        rec = records.get(col.key)
        if rec is None:
            notes.append(f"{col.heading}: no run.")
        elif rec.status != "ok" or rec.ended_early:
            notes.append(f"{col.heading}: {rec.statement()}")
    return ComparisonTable(paper=paper, reference=reference, model=model, cells=cells, runs=runs,
                           notes=tuple(notes))


# --------------------------------------------------------------------------- combined summary
def summary_dataframe(tables):
    """Every cell of every ComparisonTable, one row each (long format)."""
    import pandas as pd

    return pd.DataFrame([r for t in tables for r in t.long_rows()])


def summary_markdown(tables) -> str:
    """Per paper table: each (indicator, column) with the paper's value and ours for every
    reference kind side by side."""
    by_number: dict[int, list[ComparisonTable]] = {}
    for t in tables:
        by_number.setdefault(t.paper.number, []).append(t)
    out = ["## Combined summary: the paper against every reference kind", ""]
    for number in sorted(by_number):
        group = by_number[number]
        paper = group[0].paper
        out.append(f"### Table {number} ({paper.test_case.upper()}): {paper.title}")
        out.append("")
        head = ["Indicator", "Unit", "Column", "Paper"]
        for t in group:
            head += [f"ours ({t.reference})", f"Δ % ({t.reference})"]
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "|".join(["---"] * 3 + ["---:"] * (len(head) - 3)) + "|")
        for row in paper.rows:
            for col in paper.columns:
                line = [INDICATOR_LABELS[row.indicator], UNITS[row.indicator], col.heading,
                        paper.cell(row.indicator, col.key).text.replace("\u2212", "-")]
                for t in group:
                    c = t.cell(row.indicator, col.key)
                    line += [c.ours_text(), format_pct(c.diff_pct)]
                out.append("| " + " | ".join(_md_escape(x) for x in line) + " |")
        out.append("")
    out += [f"- {n}" for n in LEGEND]
    out.append("")
    return "\n".join(out)


# --------------------------------------------------------------------------- paper self-check
def self_check_dataframe():
    """Every printed "(±x%)" of Tables 2, 3, 5 against the printed values it relates."""
    import pandas as pd

    from slungload.report.paper_values import PAPER_TABLES

    return pd.DataFrame([r for t in PAPER_TABLES.values() for r in paper_self_check(t)])


def self_check_markdown() -> str:
    df = self_check_dataframe()
    out = ["## The paper's own relative columns, recomputed from its printed values", "",
           "| Table | Indicator | Column | printed % | from printed values % | rounding allows % | consistent |",
           "|---|---|---|---:|---:|---:|---|"]
    for r in df.itertuples():
        out.append(f"| {r.table} | {INDICATOR_LABELS[r.indicator]} | {r.column} | {r.printed_pct:+.2f} | "
                   f"{r.recomputed_pct:+.2f} | {r.lo_pct:+.2f} … {r.hi_pct:+.2f} | "
                   f"{'yes' if r.consistent else '**NO**'} |")
    out += ["", "A 'NO' means no pair of unrounded values that round to the two printed numbers gives the "
                "printed percentage (within half a unit of its last digit).", ""]
    return "\n".join(out)


# --------------------------------------------------------------------------- Section 3.3
def checkpoint_rows(tc1, tc2) -> list[dict]:
    """Section 3.3's printed numbers against ours (Lemma 1, gains, spectra, initial state).

    Parameters
    ----------
    tc1, tc2 : Scenario  the two test cases (as flown)

    Returns
    -------
    list of dict with keys key, symbol, unit, paper, ours (float or tuple, NaN where we have
    no counterpart), max_abs_diff, sign_restored, note
    """
    from slungload.analysis.closed_loop import analyze
    from slungload.model.geometry import initial_load_position, trim_for

    trim = trim_for(tc1)
    roots = np.asarray(trim.roots)
    real = roots[np.abs(roots.imag) <= 1e-9 * np.abs(roots)].real
    c_hat = trim.c_bar / np.linalg.norm(trim.c_bar, axis=1, keepdims=True)
    pred = analyze(tc1)["predicted"]
    slow = np.array([complex(a, b) for a, b in pred["slow"]])
    fast = np.sort(np.array([a for a, _ in pred["fast"]]))
    rl0 = initial_load_position(tc1)
    rv0 = np.asarray(tc1.initial.r_vehicles, dtype=float)
    cog0 = (tc1.vehicle.mass * rv0.sum(axis=0) + tc1.payload.mass * rl0) / tc1.total_mass
    wps = np.asarray(tc2.reference.waypoints).reshape(-1, 3)
    nan = float("nan")
    ours = {
        "a": tuple(tc1.formation.a), "a_norm": float(np.hypot(*tc1.formation.a[:2])),
        "d_bar_x": float(trim.d_bar[0, 0]), "d_bar_y1": float(trim.d_bar[0, 1]),
        "d_bar_y2": float(trim.d_bar[1, 1]),
        **{f"p{k}": float(trim.coefficients[k]) for k in range(5)},
        "n_real_roots": float(real.size), "n_positive_roots": float(np.sum(real > 0)),
        "L_bar": float(trim.L_bar), "delta_L_bar": float(trim.delta_L), "d_bar_z": float(trim.d_bar[0, 2]),
        "M": float(tc1.total_mass), "c_bar_1": tuple(trim.c_bar[0]), "c_bar_2": tuple(trim.c_bar[1]),
        "c_hat_1": tuple(c_hat[0]), "c_hat_2": tuple(c_hat[1]),
        "u_bar_1": tuple(trim.u_bar[0]), "u_bar_2": tuple(trim.u_bar[1]),
        "roll_sp_1": float(trim.euler[0, 0]), "roll_sp_2": float(trim.euler[1, 0]),
        "yaw_sp": float(trim.euler[0, 2]),
        "k_delta": float(tc1.gains.k_delta[0]), "k_eps": float(tc1.gains.k_eps[0]),
        "k_rho": float(tc1.gains.k_rho[0]), "k_sigma": float(tc1.gains.k_sigma[0]),
        "eig_slow_re": float(np.max(slow.real)), "eig_slow_im": float(np.max(np.abs(slow.imag))),
        "eig_fast_1": float(fast[-1]), "eig_fast_2": float(fast[0]),
        "f_slow": float(abs(np.max(slow.real)) / (2 * np.pi)), "f_fast": float(abs(fast[-1]) / (2 * np.pi)),
        "f_att": nan,
        "tc1_r1_0": tuple(rv0[0]), "tc1_r2_0": tuple(rv0[1]),
        "tc1_v_0": tuple(np.asarray(tc1.initial.v_vehicles, dtype=float)[0]),
        "tc1_pl_0": tuple(rl0), "tc1_r_0": tuple(cog0),
        "tc1_t_step": float(tc1.reference.t_start), "tc1_offset": tuple(tc1.reference.offset),
        "tc1_kz_perturbation": 0.2,
        "tc2_n_waypoints": float(wps.shape[0]), "tc2_radius": float(tc2.reference.waypoint_radius),
        "tc2_hold": float(tc2.reference.waypoint_hold), "tc2_swing_events": nan,
    }
    rows = []
    for q in SECTION_3_3:
        mine = ours.get(q.key, nan)
        p = np.atleast_1d(np.asarray(q.value, dtype=float))
        o = np.atleast_1d(np.asarray(mine, dtype=float))
        diff = float(np.max(np.abs(o - p))) if o.shape == p.shape and np.all(np.isfinite(o)) else nan
        scale = float(np.max(np.abs(p)))
        rows.append({"key": q.key, "symbol": q.symbol, "unit": q.unit, "paper": q.value, "ours": mine,
                     "max_abs_diff": diff, "rel_diff": diff / scale if scale > 0 else float("nan"),
                     "sign_restored": q.sign_restored, "note": q.note})
    return rows


def format_quantity(v) -> str:
    if isinstance(v, tuple):
        return "[" + ", ".join(format_scalar(x) for x in v) + "]"
    return format_scalar(v)


def format_scalar(x) -> str:
    x = float(x) + 0.0  # + 0.0 turns -0.0 into 0.0
    if not math.isfinite(x):
        return "—"
    if x != 0.0 and (abs(x) >= 1e5 or abs(x) < 1e-3):
        return f"{x:.4e}"
    return f"{x:.6g}"


def checkpoint_note(row: dict) -> str:
    return "; ".join(x for x in ("sign restored" if row["sign_restored"] else "", row["note"]) if x)


def checkpoint_markdown(rows) -> str:
    out = ["## Section 3.3 checkpoints: printed numbers against ours", "",
           "| Quantity | Unit | Paper | Ours | max abs diff | rel diff | Note |", "|---|---|---:|---:|---:|---:|---|"]
    for r in rows:
        note = checkpoint_note(r)
        out.append(f"| {r['symbol']} | {r['unit']} | {format_quantity(r['paper'])} | {format_quantity(r['ours'])} | "
                   f"{format_scalar(r['max_abs_diff'])} | {format_scalar(r['rel_diff'])} | {_md_escape(note)} |")
    out += ["", "Signs of Section 3.3 are restored as in docs/design-model.md: the text "
                "extraction of the paper lost every minus sign.", ""]
    return "\n".join(out)


def checkpoint_dataframe(rows):
    import pandas as pd

    return pd.DataFrame([{**r, "paper": format_quantity(r["paper"]), "ours": format_quantity(r["ours"])} for r in rows])
