"""Every number the paper prints in Section 3.3 and Tables 2-5, as data.

Source: Costantini, de Angelis, Giulietti, Drones 2025, 9(8), 559 (doi:10.3390/drones9080559).

Tables 2, 3 and 5 are kept as the paper prints them, cell by cell, verbatim: a cell is a
string such as ``"20.91 (−14.8%)"`` (with the paper's U+2212 minus sign), and
:func:`parse_cell` turns it into a value, the printed relative change and the number of
printed decimals. Keeping the text keeps trailing zeros ("0.140") and so the printed
precision, which the self-consistency check (:func:`printed_relative_consistent`) needs.

Section 3.3's numbers come from a text extraction that lost every minus sign. The signs
here are restored as in docs/design-model.md ("Printed numbers the project checks"), and
each quantity whose sign was restored says so (``PaperQuantity.sign_restored``).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

MINUS = "\u2212"  # the paper's minus sign in Tables 2-5

# Indicator keys (those of slungload.metrics.indicators.compute_indicators) in the order of
# the rows of Tables 2, 3 and 5.
TABLE_INDICATORS = ("t_m", "I_zeta", "zeta_av", "I_zetadot", "zetadot_av", "E_prop")

# Display labels and units (deg/s for the average swing rate; see TABLE_2.notes).
INDICATOR_LABELS = {
    "t_m": "t_m",
    "I_zeta": "I_ζ(t_m)",
    "zeta_av": "ζ_av",
    "I_zetadot": "I_ζ̇(t_m)",
    "zetadot_av": "ζ̇_av",
    "E_prop": "E_prop",
}

_CELL = re.compile(r"^\s*([+\-]?\d+(?:\.\d+)?)\s*(?:\(\s*([+\-]?\d+(?:\.\d+)?)\s*%\s*\))?\s*$")


# --------------------------------------------------------------------------- table cells
@dataclass(frozen=True)
class PrintedCell:
    """One printed table cell.

    Attributes
    ----------
    text : str  verbatim, e.g. ``"20.91 (−14.8%)"``
    value : float  the printed number (20.91)
    relative_pct : float or None  the printed "(±x%)" change against the table's reference column
    decimals : int  decimals printed for ``value`` (2 for "20.91", 3 for "0.140")
    """

    text: str
    value: float
    relative_pct: float | None
    decimals: int

    @property
    def resolution(self) -> float:
        """Half a unit in the last printed digit: the value lies within ± this."""
        return 0.5 * 10.0 ** (-self.decimals)


def parse_cell(text: str) -> PrintedCell:
    """Parse a cell of Tables 2, 3, 5: ``"24.54"`` or ``"20.91 (−14.8%)"``.

    Raises
    ------
    ValueError
        When ``text`` is not a number optionally followed by a parenthesised percentage.
    """
    m = _CELL.match(text.replace(MINUS, "-"))
    if m is None:
        raise ValueError(f"table cell {text!r}: expected 'number' or 'number (±x%)'")
    number, pct = m.group(1), m.group(2)
    decimals = len(number.split(".")[1]) if "." in number else 0
    return PrintedCell(text=text, value=float(number), relative_pct=None if pct is None else float(pct),
                       decimals=decimals)


@dataclass(frozen=True)
class TableColumn:
    """A column of a paper table: which of our runs it is and what its "(±x%)" refers to.

    ``key`` is the run variant (``"vc"``, ``"ctc"``, ``"ctc-0.8kz"``, ``"ctc-1.2kz"``), the
    same key :mod:`slungload.report.reproduce` names its runs with.
    """

    key: str
    heading: str
    relative_to: str | None = None


@dataclass(frozen=True)
class TableRow:
    """One indicator row: our indicator key, the printed label and unit, one cell per column."""

    indicator: str
    label_printed: str
    unit_printed: str
    cells: tuple[PrintedCell, ...]


@dataclass(frozen=True)
class PaperTable:
    number: int
    title: str
    test_case: str  # 'tc1' or 'tc2'
    columns: tuple[TableColumn, ...]
    rows: tuple[TableRow, ...]
    notes: tuple[str, ...] = ()

    def column(self, key: str) -> TableColumn:
        for c in self.columns:
            if c.key == key:
                return c
        raise KeyError(f"Table {self.number} has no column {key!r} (has {[c.key for c in self.columns]})")

    def row(self, indicator: str) -> TableRow:
        for r in self.rows:
            if r.indicator == indicator:
                return r
        raise KeyError(f"Table {self.number} has no row {indicator!r}")

    def cell(self, indicator: str, column: str) -> PrintedCell:
        keys = [c.key for c in self.columns]
        return self.row(indicator).cells[keys.index(self.column(column).key)]


def _table(number, title, test_case, columns, rows, notes=()) -> PaperTable:
    cols = tuple(TableColumn(*c) for c in columns)
    built = []
    for indicator, label, unit, *cells in rows:
        if len(cells) != len(cols):
            raise ValueError(f"Table {number}, row {indicator}: {len(cells)} cells for {len(cols)} columns")
        built.append(TableRow(indicator, label, unit, tuple(parse_cell(c) for c in cells)))
    return PaperTable(number, title, test_case, cols, tuple(built), tuple(notes))


_RATE_NOTE = ("The printed I_ζ̇ and ζ̇_av cannot be ∫|ζ̇|dt in degrees: I_ζ̇ ≥ max|ζ| ≥ ζ_av must "
              "hold, and the printed I_ζ̇ is 10-20 times smaller than ζ_av (docs/reproduction.md). "
              "Compare them as ratios between controllers.")
RATE_NOTE = _RATE_NOTE
RATE_INDICATORS = ("I_zetadot", "zetadot_av")  # the rows RATE_NOTE is about
_EPROP_NOTE = ("The paper's E_prop is almost proportional to t_m (E_prop/t_m ≈ 9.1 Wh/s ≈ 32.8 kW, "
               "about twice the hover shaft power of either rotor model): comparing E_prop mostly "
               "compares maneuver times.")

# Table 2. Test Case 1: CTC robustness to ±20 % perturbations in K_z.
TABLE_2 = _table(
    2, "Test Case 1: CTC robustness to ±20 % perturbations in K_z.", "tc1",
    [("ctc", "Nominal"), ("ctc-0.8kz", "0.8 K_z (−20 %)", "ctc"), ("ctc-1.2kz", "1.2 K_z (+20 %)", "ctc")],
    [
        ("t_m", "t_m", "s", "24.54", "20.91 (−14.8%)", "22.77 (−7.21%)"),
        ("I_zeta", "I_ζ(t_m)", "deg s", "39.67", "38.90 (−1.94%)", "46.44 (+17.07%)"),
        ("zeta_av", "ζ_av", "deg", "1.61", "1.86 (+15.08%)", "2.04 (+26.17%)"),
        ("I_zetadot", "I_ζ̇(t_m)", "deg", "0.138", "0.140 (−1.03%)", "0.231 (+63.64%)"),
        ("zetadot_av", "ζ̇_av", "deg s", "0.0058", "0.0067 (+16.15%)", "0.0102 (+76.37%)"),
        ("E_prop", "E_prop", "Wh", "223.74", "190.65 (−14.8%)", "207.53 (−7.24%)"),
    ],
    notes=("Table 2 prints the unit of ζ̇_av as 'deg s'; it is deg/s (as in Tables 3 and 5).",
           _RATE_NOTE, _EPROP_NOTE),
)

# Table 3. Test Case 1: Relevant performance indicators.
TABLE_3 = _table(
    3, "Test Case 1: Relevant performance indicators.", "tc1",
    [("vc", "VC"), ("ctc", "CTC", "vc")],
    [
        ("t_m", "t_m", "s", "21.33", "24.54 (+15.05%)"),
        ("I_zeta", "I_ζ(t_m)", "deg s", "67.39", "39.67 (−41.14%)"),
        ("zeta_av", "ζ_av", "deg", "3.16", "1.61 (−48.84%)"),
        ("I_zetadot", "I_ζ̇(t_m)", "deg", "0.15", "0.14 (−8.26%)"),
        ("zetadot_av", "ζ̇_av", "deg/s", "0.0072", "0.0058 (−20.26%)"),
        ("E_prop", "E_prop", "Wh", "194.29", "223.74 (+15.05%)"),
    ],
    notes=(_RATE_NOTE, _EPROP_NOTE),
)

# Table 5. Test Case 2: Relevant performance indicators.
TABLE_5 = _table(
    5, "Test Case 2: Relevant performance indicators.", "tc2",
    [("vc", "VC"), ("ctc", "CTC", "vc")],
    [
        ("t_m", "t_m", "s", "80.72", "79.43 (−1.60%)"),
        ("I_zeta", "I_ζ(t_m)", "deg s", "139.67", "82.84 (−40.69%)"),
        ("zeta_av", "ζ_av", "deg", "1.73", "1.04 (−39.72%)"),
        ("I_zetadot", "I_ζ̇(t_m)", "deg", "0.0953", "0.0071 (−92.57%)"),
        ("zetadot_av", "ζ̇_av", "deg/s", "0.0012", "0.00009 (−92.45%)"),
        ("E_prop", "E_prop", "Wh", "736.73", "724.35 (−1.68%)"),
    ],
    notes=(_RATE_NOTE + " Table 5's CTC I_ζ̇ (0.0071) violates the bound even read as radians.",
           _EPROP_NOTE),
)

PAPER_TABLES = {2: TABLE_2, 3: TABLE_3, 5: TABLE_5}

# Table 4. Test Case 2: waypoints of the delivery mission, NED [m] (x north, y east, z down).
TABLE_4_WAYPOINTS = (
    (0.0, 0.0, -11.39),
    (10.0, 0.0, -11.39),
    (20.0, -10.0, -11.39),
    (20.0, 10.0, -11.39),
    (30.0, 0.0, -11.39),
    (30.0, 10.0, -11.39),
)


def relative_pct(value: float, reference: float) -> float:
    """100 (value - reference)/|reference| [%]; NaN when either is NaN or reference is 0."""
    if not (math.isfinite(value) and math.isfinite(reference)) or reference == 0.0:
        return float("nan")
    return 100.0 * (value - reference) / abs(reference)


def relative_pct_bounds(cell: PrintedCell, reference: PrintedCell) -> tuple[float, float]:
    """Range of 100 (v - r)/r [%] over every (v, r) that round to the two printed values."""
    v_lo, v_hi = cell.value - cell.resolution, cell.value + cell.resolution
    r_lo, r_hi = reference.value - reference.resolution, reference.value + reference.resolution
    ratios = [v / r for v in (v_lo, v_hi) for r in (r_lo, r_hi) if r > 0]
    return 100.0 * (min(ratios) - 1.0), 100.0 * (max(ratios) - 1.0)


def printed_relative_consistent(cell: PrintedCell, reference: PrintedCell) -> bool:
    """Whether the printed "(±x%)" of ``cell`` can follow from the two printed values.

    True when the printed percentage, within half a unit of its own last digit, overlaps
    :func:`relative_pct_bounds`; a False says the printed numbers contradict each other.
    """
    if cell.relative_pct is None:
        return True
    pct_text = cell.text.replace(MINUS, "-").split("(")[1].split("%")[0].strip()
    pct_dec = len(pct_text.split(".")[1]) if "." in pct_text else 0
    half = 0.5 * 10.0 ** (-pct_dec)
    lo, hi = relative_pct_bounds(cell, reference)
    return cell.relative_pct + half >= lo and cell.relative_pct - half <= hi


def paper_self_check(table: PaperTable) -> list[dict]:
    """Every printed "(±x%)" of ``table`` set against the one recomputed from printed values.

    Returns
    -------
    list of dict with keys table, indicator, column, printed_pct, recomputed_pct, lo_pct,
    hi_pct (the range rounding allows) and consistent (bool).
    """
    out = []
    for row in table.rows:
        for col, cell in zip(table.columns, row.cells):
            if col.relative_to is None or cell.relative_pct is None:
                continue
            ref = table.cell(row.indicator, col.relative_to)
            lo, hi = relative_pct_bounds(cell, ref)
            out.append({"table": table.number, "indicator": row.indicator, "column": col.key,
                        "printed_pct": cell.relative_pct,
                        "recomputed_pct": relative_pct(cell.value, ref.value),
                        "lo_pct": lo, "hi_pct": hi,
                        "consistent": printed_relative_consistent(cell, ref)})
    return out


# --------------------------------------------------------------------------- Section 3.3
@dataclass(frozen=True)
class PaperQuantity:
    """A number printed in Section 3.3 (signs restored where the extraction lost them).

    ``value`` is a float or a tuple of floats in SI units (NED); ``printed`` is the number as
    the text shows it (magnitudes only where the minus sign was lost).
    """

    key: str
    symbol: str
    value: float | tuple
    unit: str
    printed: str
    sign_restored: bool = False
    note: str = ""


SECTION_3_3 = (
    PaperQuantity("a", "a", (0.0, 10.0, 0.0), "m", "[0, 10, 0]"),
    PaperQuantity("a_norm", "|a|", 10.0, "m", "10"),
    PaperQuantity("d_bar_x", "d̄_x1 = d̄_x2", 0.0, "m", "0"),
    PaperQuantity("d_bar_y1", "d̄_y1", -5.0, "m", "5", True, "d̄_1 = -a/2 (Lemma 1)"),
    PaperQuantity("d_bar_y2", "d̄_y2", 5.0, "m", "5"),
    # (26), in the convention of docs/design-model.md (p4 = 4K² > 0); the paper prints the same
    # magnitudes with the opposite overall sign.
    PaperQuantity("p0", "p0", -1.69e14, "N² m²", "1.69 · 10^14", True, "p0 = -K²L²|a|²"),
    PaperQuantity("p1", "p1", 3.38e13, "N² m", "3.38 · 10^13", True, "p1 = 2K²L|a|²"),
    PaperQuantity("p2", "p2", 5.07e12, "N²", "5.07 · 10^12", True, "p2 = 4K²(L² - |a|²/4) - m_l²g²"),
    PaperQuantity("p3", "p3", -1.352e12, "N² m⁻¹", "1.352 · 10^12", True,
                  "p3 = -8K²L; the paper prints the unit as N²m"),
    PaperQuantity("p4", "p4", 6.76e10, "N² m⁻²", "6.76 · 10^10", True,
                  "p4 = 4K²; the paper prints the unit as N²m²"),
    PaperQuantity("n_real_roots", "real roots of (26)", 4.0, "-", "4 real distinct solutions"),
    PaperQuantity("n_positive_roots", "positive real roots", 3.0, "-", "(3 positive, 1 negative)"),
    PaperQuantity("L_bar", "L̄", 10.0044, "m", "10.0044"),
    PaperQuantity("delta_L_bar", "ΔL̄ = L̄ - L", 0.0044, "m", "0.0044"),
    PaperQuantity("d_bar_z", "d̄_z1 = d̄_z2", -3.6105, "m", "3.6105", True, "(24): above P_r, z down"),
    PaperQuantity("M", "M = 2m + m_l", 240.0, "kg", "240"),
    PaperQuantity("c_bar_1", "c̄_1", (0.0, 5.0, 8.6653), "m", "[0, 5, 8.6653]"),
    PaperQuantity("c_bar_2", "c̄_2", (0.0, -5.0, 8.6653), "m", "[0, 5, 8.6653]", True),
    PaperQuantity("c_hat_1", "ĉ̄_1", (0.0, 0.4998, 0.8662), "-", "[0, 0.4998, 0.8662]"),
    PaperQuantity("c_hat_2", "ĉ̄_2", (0.0, -0.4998, 0.8662), "-", "[0, 0.4998, 0.8662]", True),
    PaperQuantity("u_bar_1", "ū_1", (0.0, -282.93, -1176.80), "N", "[0, 282.93, 1 176.80]", True),
    PaperQuantity("u_bar_2", "ū_2", (0.0, 282.93, -1176.80), "N", "[0, 282.93, 1 176.80]", True),
    PaperQuantity("roll_sp_1", "φ_SP1", -0.2359, "rad", "0.2359", True,
                  "thrust -z_b tilted west for vehicle 1 (ū_y1 < 0) is a negative roll"),
    PaperQuantity("roll_sp_2", "φ_SP2", 0.2359, "rad", "0.2359"),
    PaperQuantity("yaw_sp", "ψ_SP1 = ψ_SP2", 0.0, "rad", "0"),
    PaperQuantity("k_delta", "K_δ", 0.25, "1/s²", "0.25 · I_3"),
    PaperQuantity("k_eps", "K_ε", 2.25, "1/s", "2.25 · I_3"),
    PaperQuantity("k_rho", "K_ρ", 0.1, "1/s²", "0.1 · I_3"),
    PaperQuantity("k_sigma", "K_σ", 0.1, "1/s", "0.1 · I_3"),
    PaperQuantity("eig_slow_re", "Re eig H (A17)", -0.05, "1/s", "0.05", True, "multiplicity 3"),
    PaperQuantity("eig_slow_im", "|Im eig H| (A17)", 0.31, "rad/s", "0.31", False, "multiplicity 3"),
    PaperQuantity("eig_fast_1", "eig H̄ (A19), slow", -0.12, "1/s", "0.12", True, "multiplicity 6"),
    PaperQuantity("eig_fast_2", "eig H̄ (A19), fast", -2.13, "1/s", "2.13", True, "multiplicity 6"),
    PaperQuantity("f_slow", "f_slow", 0.008, "Hz", "0.008", False, "≈ |Re eig H|/(2π)"),
    PaperQuantity("f_fast", "f_fast", 0.02, "Hz", "0.02", False, "≈ 0.12/(2π)"),
    PaperQuantity("f_att", "f_att", 3.0, "Hz", "3", False, "assumed for PX4 attitude loop"),
    # Section 3.3.1, Test Case 1
    PaperQuantity("tc1_r1_0", "r_1(0)", (0.0, -5.0, -15.0), "m", "[0, 5, 15]", True),
    PaperQuantity("tc1_r2_0", "r_2(0)", (0.0, 5.0, -15.0), "m", "[0, 5, 15]", True),
    PaperQuantity("tc1_v_0", "v_1(0) = v_2(0)", (0.0, 0.0, 0.0), "m/s", "[0, 0, 0]"),
    PaperQuantity("tc1_pl_0", "p_l(0)", (0.0, 0.0, -6.3347), "m", "[0, 0, 6.3347]", True),
    PaperQuantity("tc1_r_0", "r(0)", (0.0, 0.0, -11.3895), "m", "[0, 0, 11.3895]", True),
    PaperQuantity("tc1_t_step", "step time", 5.0, "s", "t > 5 s"),
    PaperQuantity("tc1_offset", "r_r - r(0) after the step", (15.0, 0.0, 0.0), "m", "[15, 0, 0]"),
    PaperQuantity("tc1_kz_perturbation", "K_z perturbation", 0.20, "-", "± 20 %"),
    # Section 3.3.2, Test Case 2
    PaperQuantity("tc2_n_waypoints", "waypoints", 6.0, "-", "6"),
    PaperQuantity("tc2_radius", "waypoint radius", 0.5, "m", "0.5"),
    PaperQuantity("tc2_hold", "waypoint hold", 5.0, "s", "5"),
    PaperQuantity("tc2_swing_events", "Fig. 8 swing events near", (0.0, 20.0, 50.0), "s", "0 s, 20 s, and 50 s"),
)

SECTION_3_3_BY_KEY = {q.key: q for q in SECTION_3_3}


def quantity(key: str) -> PaperQuantity:
    """The Section 3.3 quantity named ``key`` (see ``SECTION_3_3``)."""
    try:
        return SECTION_3_3_BY_KEY[key]
    except KeyError:
        raise KeyError(f"no Section 3.3 quantity {key!r} (known: {', '.join(SECTION_3_3_BY_KEY)})") from None
