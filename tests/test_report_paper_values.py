"""The paper's printed numbers, held as data, against the paper's own text."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from slungload.report.paper_values import (
    MINUS, PAPER_TABLES, SECTION_3_3, TABLE_2, TABLE_3, TABLE_4_WAYPOINTS, TABLE_5, TABLE_INDICATORS,
    paper_self_check, parse_cell, quantity, relative_pct_bounds,
)

# Section 3.3 of the paper with its tables (CC BY 4.0), kept in the repository so these checks run everywhere
PAPER_TXT = Path(__file__).parent / "data" / "paper_section_3_3.txt"


# --------------------------------------------------------------------------- typed in from the paper
@pytest.mark.parametrize("table, indicator, column, value, pct", [
    (TABLE_2, "t_m", "ctc", 24.54, None),
    (TABLE_2, "t_m", "ctc-0.8kz", 20.91, -14.8),
    (TABLE_2, "I_zeta", "ctc-1.2kz", 46.44, 17.07),
    (TABLE_2, "I_zetadot", "ctc-0.8kz", 0.140, -1.03),
    (TABLE_2, "zetadot_av", "ctc-1.2kz", 0.0102, 76.37),
    (TABLE_2, "E_prop", "ctc-1.2kz", 207.53, -7.24),
    (TABLE_3, "t_m", "vc", 21.33, None),
    (TABLE_3, "I_zeta", "vc", 67.39, None),
    (TABLE_3, "zeta_av", "ctc", 1.61, -48.84),
    (TABLE_3, "zetadot_av", "ctc", 0.0058, -20.26),
    (TABLE_3, "E_prop", "vc", 194.29, None),
    (TABLE_5, "t_m", "ctc", 79.43, -1.60),
    (TABLE_5, "I_zeta", "vc", 139.67, None),
    (TABLE_5, "I_zetadot", "vc", 0.0953, None),
    (TABLE_5, "zetadot_av", "ctc", 0.00009, -92.45),
    (TABLE_5, "E_prop", "ctc", 724.35, -1.68),
])
def test_spot_checks_typed_from_the_paper(table, indicator, column, value, pct):
    cell = table.cell(indicator, column)
    assert cell.value == value
    assert cell.relative_pct == pct


def test_printed_precision_is_kept():
    # trailing zeros are digits the paper printed: 0.140 has 3 decimals, 0.00009 has 5
    assert TABLE_2.cell("I_zetadot", "ctc-0.8kz").decimals == 3
    assert TABLE_5.cell("zetadot_av", "ctc").decimals == 5
    assert TABLE_2.cell("I_zeta", "ctc-0.8kz").text == f"38.90 ({MINUS}1.94%)"
    assert TABLE_2.cell("I_zeta", "ctc-0.8kz").resolution == pytest.approx(0.005)


def test_every_table_has_the_six_indicators_in_the_paper_order():
    for t in PAPER_TABLES.values():
        assert tuple(r.indicator for r in t.rows) == TABLE_INDICATORS
        for r in t.rows:
            assert len(r.cells) == len(t.columns)
            for col, cell in zip(t.columns, r.cells):
                # a printed "(±x%)" exactly where the column has a reference column
                assert (cell.relative_pct is not None) == (col.relative_to is not None)


def test_section_3_3_spot_checks_with_restored_signs():
    assert quantity("L_bar").value == 10.0044
    assert quantity("delta_L_bar").value == 0.0044
    assert quantity("d_bar_z").value == -3.6105
    assert quantity("u_bar_1").value == (0.0, -282.93, -1176.80)
    assert quantity("u_bar_2").value == (0.0, 282.93, -1176.80)
    assert quantity("c_bar_2").value == (0.0, -5.0, 8.6653)
    assert quantity("p3").value == -1.352e12 and quantity("p4").value == 6.76e10
    assert quantity("eig_fast_2").value == -2.13
    assert quantity("tc1_r_0").value == (0.0, 0.0, -11.3895)
    assert TABLE_4_WAYPOINTS[2] == (20.0, -10.0, -11.39)
    with pytest.raises(KeyError, match="no Section 3.3 quantity"):
        quantity("nope")


def test_parse_cell_refuses_garbage():
    with pytest.raises(ValueError, match="table cell"):
        parse_cell("12.3 (approx)")
    c = parse_cell(f"0.0071 ({MINUS}92.57%)")
    assert (c.value, c.relative_pct, c.decimals) == (0.0071, -92.57, 4)


# --------------------------------------------------------------------------- against paper.txt
def _paper_text() -> str:
    return PAPER_TXT.read_text(encoding="utf-8")


def _table_block(text: str, number: int) -> str:
    start = text.index(f"Table {number}. Test Case")
    end = text.find("Table ", start + 200)
    return text[start:end if end > 0 else None]


@pytest.mark.parametrize("number", sorted(PAPER_TABLES))
def test_every_cell_is_verbatim_in_the_paper_text(number):
    block = _table_block(_paper_text(), number)
    lines = block.splitlines()
    for row in PAPER_TABLES[number].rows:
        joined = "".join(c.text for c in row.cells)
        hits = [ln for ln in lines if ln.endswith(joined)]
        assert hits, f"Table {number}, {row.indicator}: {joined!r} is not a row of the paper's table"
        assert f"[{row.unit_printed}]" in hits[0], (row.indicator, hits[0])


def test_section_3_3_numbers_appear_in_the_paper_text():
    text = _paper_text()
    section = text[text.index("3.3. Test Cases"):text.index("4. Conclusions")]

    def norm(s):
        return re.sub(r"[\s_^]+", "", s)

    body = norm(section)
    for q in SECTION_3_3:
        assert norm(q.printed) in body, (q.key, q.printed)


# --------------------------------------------------------------------------- self-consistency
def test_relative_bounds_contain_the_exact_ratio():
    a, b = parse_cell("1.20"), parse_cell("1.00")
    lo, hi = relative_pct_bounds(a, b)
    assert lo < 20.0 < hi
    assert lo == pytest.approx(100 * (1.195 / 1.005 - 1))
    assert hi == pytest.approx(100 * (1.205 / 0.995 - 1))


def test_self_check_flags_exactly_the_contradictory_printed_percentages():
    bad = {(r["table"], r["indicator"], r["column"]) for t in PAPER_TABLES.values()
           for r in paper_self_check(t) if not r["consistent"]}
    # 0.140 vs 0.138 is +1.4 %, printed -1.03 %; 0.231 vs 0.138 is +67.4 %, printed +63.64 %;
    # Table 3's E_prop 223.74 vs 194.29 is +15.16 %, printed +15.05 % (t_m's percentage).
    assert bad == {(2, "I_zetadot", "ctc-0.8kz"), (2, "I_zetadot", "ctc-1.2kz"), (3, "E_prop", "ctc")}
