"""How the verdict on the paper depends on how its text is read.

The paper leaves four modelling choices open that decide whether its controller flies. Each
is a scenario option; the default of the shipped scenarios is the reading the paper's own
words support best (docs/reproduction.md quotes them):

=================  ======================  =============================================
choice             the paper's reading     the other reading
=================  ======================  =============================================
load's state       ``onboard``: sensed on  ``link``: sent over the delayed, lossy link
(sensors.payload_  board, fresh (Remark 1:
source)            "estimated on board")
where the delay    ``peers``: on what the  ``uniform``: on every input of the layer, the
acts (link.mode)   agents send each other  vehicle's own state and the load's included
                   (Sec. 3.1)
inner loop         ``stand_inflow``:       ``kt``: the kT/kQ control model, uncalibrated
(px4.thrust_map)   tracks the commanded    against the blade-element rotors (~1.5 % short
                   force (Assumption 1):   in hover)
                   stand curve, inflow
                   table, rotor-speed trim
rotors             ``bemt``: the paper's   ``quadratic``: the kT/kQ model the stack
(sim.rotor_model)  blade-element plant     inverts (a plant that Assumption 1 holds in)
=================  ======================  =============================================

:func:`reading_plans` builds the full factorial (16 readings) for the CTC and the VC on one
test case and reference, the paper's reading first, then the readings one choice away from
it, and so on; :func:`readings_rows` reduces the flown records to one :class:`ReadingRow`
each. Every run is an ordinary :class:`~slungload.report.runs.RunPlan` with overrides, flown
through the same pool as the paper's runs (``report.reproduce.execute``).

:func:`headline_rows` checks the paper's headline claim (Table 3: the CTC swings about half
as much as the VC, I_ζ 39.67 against 67.39 deg s) on the reproduction's own TC1 runs.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from html import escape as _e
from typing import Callable, Sequence

from slungload.report.runs import RunPlan, RunRecord

# (option, the paper's reading, the other reading, short name of each)
CHOICES: tuple[tuple[str, str, str], ...] = (
    ("sensors.payload_source", "onboard", "link"),
    ("link.mode", "peers", "uniform"),
    ("px4.thrust_map", "stand_inflow", "kt"),
    ("sim.rotor_model", "bemt", "quadratic"),
)
CHOICE_LABELS = {"sensors.payload_source": "load state", "link.mode": "delay on",
                 "px4.thrust_map": "inner loop", "sim.rotor_model": "rotors"}
CONTROLLERS = ("ctc", "vc")

# The paper's headline claim (Table 3, TC1): I_ζ of the CTC and of the VC [deg s].
PAPER_I_ZETA = {"ctc": 39.67, "vc": 67.39}
# The claim "about half as much swing" is taken to hold when our CTC/VC ratio of I_ζ is at
# most HOLDS_RATIO, and to fail when it is at least FAILS_RATIO (between: "weaker than claimed").
HOLDS_RATIO = 0.70
FAILS_RATIO = 0.95


@dataclass(frozen=True)
class Reading:
    """One combination of the four choices (values in ``CHOICES`` order)."""

    values: tuple[str, ...]

    @property
    def overrides(self) -> dict:
        return {opt: v for (opt, _p, _o), v in zip(CHOICES, self.values)}

    @property
    def departures(self) -> tuple[str, ...]:
        """The options where this reading departs from the paper's."""
        return tuple(opt for (opt, paper, _o), v in zip(CHOICES, self.values) if v != paper)

    @property
    def is_paper(self) -> bool:
        return not self.departures

    @property
    def label(self) -> str:
        return ", ".join(self.values)


def all_readings() -> list[Reading]:
    """The 16 readings, the paper's first, then by how many choices depart from it."""
    combos = [Reading(tuple(v)) for v in itertools.product(*[(p, o) for _opt, p, o in CHOICES])]
    return sorted(combos, key=lambda r: len(r.departures))  # stable: product order within a rank


@dataclass(frozen=True)
class Outcome:
    """How one controller flew one reading."""

    end_reason: str
    failed: bool
    t_end: float
    t_m: float
    I_zeta: float  # over [0, t_m] [deg s] (NaN when t_m was not reached)
    I_zeta_run: float  # over the whole run [0, t_end] [deg s]
    zeta_av: float  # [deg]
    zeta_max: float  # [deg]

    @classmethod
    def from_record(cls, rec: RunRecord | None) -> "Outcome":
        nan = float("nan")
        if rec is None:
            return cls("no run", True, nan, nan, nan, nan, nan, nan)
        ind, end = rec.indicators, rec.to_end
        return cls(rec.end_reason, rec.failed, rec.t_end, ind.get("t_m", nan), ind.get("I_zeta", nan),
                   end.get("I_zeta", nan), ind.get("zeta_av", nan), ind.get("zeta_max", nan))

    def as_dict(self, prefix: str) -> dict:
        return {f"{prefix}_{k}": getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class ReadingRow:
    reading: Reading
    test_case: str
    reference: str
    outcomes: dict  # controller -> Outcome

    def as_dict(self) -> dict:
        out = {"test_case": self.test_case, "reference": self.reference, "paper_reading": self.reading.is_paper,
               **{opt: v for opt, v in self.reading.overrides.items()},
               "departures": ";".join(self.reading.departures)}
        for c, o in self.outcomes.items():
            out.update(o.as_dict(c))
        return out


def reading_plans(test_case: str = "tc1", references: Sequence[str] = ("quintic",), *, model: str = "hifi",
                  t_final: float | None = None) -> list[RunPlan]:
    """One RunPlan per (reference, reading, controller), tagged ``reading<k>`` (k: the reading's
    place in :func:`all_readings`, 00 = the paper's)."""
    return [RunPlan(test_case=test_case, variant=c, reference=ref, model=model, t_final=t_final,
                    overrides=tuple(sorted(r.overrides.items())), tag=f"reading{k:02d}")
            for ref in references for k, r in enumerate(all_readings()) for c in CONTROLLERS]


def readings_rows(records: Sequence[RunRecord]) -> list[ReadingRow]:
    """Group flown reading plans back into one row per (reference, reading)."""
    by_key: dict = {}
    for rec in records:
        p = rec.plan
        values = tuple(dict(p.overrides)[opt] for opt, _p, _o in CHOICES)
        by_key.setdefault((p.test_case, p.reference, values), {})[p.controller] = rec
    rows = []
    for (tc, ref, values), recs in by_key.items():
        rows.append(ReadingRow(Reading(values), tc, ref, {c: Outcome.from_record(recs.get(c)) for c in CONTROLLERS}))
    return rows


def _f(x: float, d: int = 2) -> str:
    return "–" if not (isinstance(x, (int, float)) and math.isfinite(x)) else f"{x:.{d}f}"


def _end(o: Outcome) -> str:
    return f"{o.end_reason} at {_f(o.t_end, 1)} s" if o.failed else o.end_reason


HEAD = ["reading (load state, delay on, inner loop, rotors)", "departs from the paper's reading in"]
COLS = ("how it ended", "t_m [s]", "I_ζ [deg s]", "I_ζ over run [deg s]", "ζ_av [deg]", "max ζ [deg]")


def _cells(o: Outcome) -> list[str]:
    return [_end(o), _f(o.t_m), _f(o.I_zeta), _f(o.I_zeta_run), _f(o.zeta_av, 3), _f(o.zeta_max)]


def readings_markdown(rows: Sequence[ReadingRow]) -> str:
    out = []
    for ref in dict.fromkeys(r.reference for r in rows):
        group = [r for r in rows if r.reference == ref]
        tc = group[0].test_case
        out += [f"### How the verdict depends on the reading: {tc.upper()}, reference '{ref}'", ""]
        head = HEAD + [f"{c.upper()}: {h}" for c in CONTROLLERS for h in COLS]
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "|".join(["---"] * 2 + ["---:"] * (len(head) - 2)) + "|")
        for r in group:
            dep = ", ".join(CHOICE_LABELS[d] for d in r.reading.departures) or "**the paper's reading**"
            line = [r.reading.label, dep] + [c for ctrl in CONTROLLERS for c in _cells(r.outcomes[ctrl])]
            out.append("| " + " | ".join(line) + " |")
        out.append("")
    out += ["t_m '–': the error |[x; z]| never stayed below 0.25 m (I_ζ and ζ_av are then undefined); "
            "'I_ζ over run' integrates over the whole run, failed runs over the part that ran.", ""]
    return "\n".join(out)


def readings_html(rows: Sequence[ReadingRow]) -> str:
    parts = ["<p>The same TC1 flight for the CTC and the VC under each reading of the four choices the paper "
             "leaves open (the paper's reading first; docs/reproduction.md quotes the text behind it). "
             "Options: <code>sensors.payload_source</code>, <code>link.mode</code>, <code>px4.thrust_map</code>, "
             "<code>sim.rotor_model</code>.</p>"]
    for ref in dict.fromkeys(r.reference for r in rows):
        group = [r for r in rows if r.reference == ref]
        head = ("<tr><th rowspan=2>reading</th><th rowspan=2>departs in</th>"
                + "".join(f"<th colspan={len(COLS)}>{c.upper()}</th>" for c in CONTROLLERS) + "</tr><tr>"
                + "".join(f"<th>{_e(h)}</th>" for _c in CONTROLLERS for h in COLS) + "</tr>")
        body = []
        for r in group:
            dep = ", ".join(CHOICE_LABELS[d] for d in r.reading.departures) or "<b>the paper's reading</b>"
            cells = "".join(
                "".join((f"<td class=\"{'failed' if o.failed else ''}\">{_e(_end(o))}</td>" if k == 0 else
                         f"<td class=num>{_e(v)}</td>") for k, v in enumerate(_cells(o)))
                for o in (r.outcomes[c] for c in CONTROLLERS))
            body.append(f"<tr><td>{_e(r.reading.label)}</td><td>{dep}</td>{cells}</tr>")
        parts.append(f"<h3>{_e(group[0].test_case.upper())}, reference '{_e(ref)}'</h3>"
                     f"<div class=scroll><table>{head}{''.join(body)}</table></div>")
    return "".join(parts)


# --------------------------------------------------------------------------- the headline claim
@dataclass(frozen=True)
class HeadlineRow:
    """Table 3's claim checked on one reference: CTC against VC on the same TC1 runs."""

    reference: str
    ctc: Outcome
    vc: Outcome

    @property
    def ratio(self) -> float:
        """CTC I_ζ / VC I_ζ, each over [0, t_m] as Table 3 (NaN when either did not reach t_m
        or failed)."""
        if self.ctc.failed or self.vc.failed:
            return float("nan")
        return self.ctc.I_zeta / self.vc.I_zeta if self.vc.I_zeta > 0 else float("nan")

    @property
    def ratio_run(self) -> float:
        """The same over the whole run (both flew the same length)."""
        if self.ctc.failed or self.vc.failed:
            return float("nan")
        return self.ctc.I_zeta_run / self.vc.I_zeta_run if self.vc.I_zeta_run > 0 else float("nan")

    @property
    def verdict(self) -> str:
        """Judged on the common window (the whole run, which both fly for the same length):
        Table 3's own I_ζ ends at each controller's own t_m, so a controller that finishes
        sooner integrates over a shorter window; that ratio is shown beside it."""
        if self.ctc.failed:
            return f"does not hold: the CTC failed ({self.ctc.end_reason} at {self.ctc.t_end:.1f} s)"
        if self.vc.failed:
            return f"not decided: the VC failed ({self.vc.end_reason})"
        r = self.ratio_run
        if not math.isfinite(r):
            return "not decided: no swing integral"
        own = (f"; to each one's own t_m (Table 3's definition) {self.ratio:.2f}" if math.isfinite(self.ratio)
               else "")
        if not math.isfinite(self.ctc.t_m) and math.isfinite(self.vc.t_m):
            return (f"not comparable: the CTC never finished the move (t_m not reached) while the VC did; "
                    f"its I_ζ over the run is {r:.2f} of the VC's")
        if r <= HOLDS_RATIO:
            return f"holds: the CTC's I_ζ over the run is {r:.2f} of the VC's{own}"
        if r >= FAILS_RATIO:
            return f"does not hold: the CTC's I_ζ over the run is {r:.2f} of the VC's{own}"
        return f"weaker than claimed: the CTC's I_ζ over the run is {r:.2f} of the VC's{own}"

    def as_dict(self) -> dict:
        return {"reference": self.reference, **self.ctc.as_dict("ctc"), **self.vc.as_dict("vc"),
                "ratio": self.ratio, "ratio_run": self.ratio_run,
                "paper_ratio": PAPER_I_ZETA["ctc"] / PAPER_I_ZETA["vc"], "verdict": self.verdict}


def headline_rows(record: Callable, references: Sequence[str], test_case: str = "tc1") -> list[HeadlineRow]:
    """``record(test_case, variant, reference) -> RunRecord | None`` (ReproductionReport.record)."""
    return [HeadlineRow(ref, Outcome.from_record(record(test_case, "ctc", ref)),
                        Outcome.from_record(record(test_case, "vc", ref))) for ref in references]


def _claim_text() -> str:
    paper = PAPER_I_ZETA["ctc"] / PAPER_I_ZETA["vc"]
    return (f"Table 3 (TC1): I_ζ {PAPER_I_ZETA['ctc']} deg s for the CTC against {PAPER_I_ZETA['vc']} for the VC, "
            f"a ratio of {paper:.2f}, each integral to its own controller's t_m. Judged here over the same window "
            f"(the whole run: same scenario, reference, plant, seed and length for both): the claim holds when our "
            f"ratio is at most {HOLDS_RATIO}, and does not from {FAILS_RATIO} up. A CTC that has not finished the "
            f"move when the VC has is not compared.")


def headline_markdown(rows: Sequence[HeadlineRow]) -> str:
    out = ["### The paper's headline claim: the CTC swings about half as much as the VC", "", _claim_text(), "",
           "| reference | CTC: how it ended | CTC t_m [s] | CTC I_ζ [deg s] | VC t_m [s] | VC I_ζ [deg s] | "
           "CTC/VC I_ζ [0, t_m] | CTC/VC I_ζ over run | CTC max ζ [deg] | VC max ζ [deg] | verdict |",
           "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        out.append(f"| {r.reference} | {_end(r.ctc)} | {_f(r.ctc.t_m)} | {_f(r.ctc.I_zeta)} | {_f(r.vc.t_m)} | "
                   f"{_f(r.vc.I_zeta)} | {_f(r.ratio)} | {_f(r.ratio_run)} | {_f(r.ctc.zeta_max)} | "
                   f"{_f(r.vc.zeta_max)} | {r.verdict} |")
    return "\n".join(out) + "\n"


def headline_html(rows: Sequence[HeadlineRow]) -> str:
    head = ("<tr><th>reference</th><th>CTC: how it ended</th><th>CTC t_m [s]</th><th>CTC I_ζ [deg s]</th>"
            "<th>VC t_m [s]</th><th>VC I_ζ [deg s]</th><th>CTC/VC I_ζ [0, t_m]</th><th>CTC/VC I_ζ over run</th>"
            "<th>CTC max ζ [deg]</th><th>VC max ζ [deg]</th><th>verdict</th></tr>")
    body = "".join(
        f"<tr><td>{_e(r.reference)}</td><td class=\"{'failed' if r.ctc.failed else ''}\">{_e(_end(r.ctc))}</td>"
        f"<td class=num>{_f(r.ctc.t_m)}</td><td class=num>{_f(r.ctc.I_zeta)}</td><td class=num>{_f(r.vc.t_m)}</td>"
        f"<td class=num>{_f(r.vc.I_zeta)}</td><td class=num>{_f(r.ratio)}</td><td class=num>{_f(r.ratio_run)}</td>"
        f"<td class=num>{_f(r.ctc.zeta_max)}</td><td class=num>{_f(r.vc.zeta_max)}</td><td>{_e(r.verdict)}</td></tr>"
        for r in rows)
    return f"<p>{_e(_claim_text())}</p><div class=scroll><table>{head}{body}</table></div>"
