"""Comparison tables: differences, our relative columns, flags for partial and missing runs."""
from __future__ import annotations

import math

import numpy as np
import pytest

from slungload import load_scenario
from slungload.report.paper_values import TABLE_2, TABLE_3, TABLE_5, TABLE_INDICATORS, SECTION_3_3_BY_KEY
from slungload.report.runs import ERROR, FAILED, OK, SKIPPED, RunPlan, RunRecord
from slungload.report.tables import (
    FAILED_PART, NO_DATA, NOT_RUN, PLAIN, TO_END, checkpoint_rows, compare_table, format_number,
    summary_dataframe, summary_markdown,
)

NAN = float("nan")


def _record(variant, values, *, test_case="tc1", status=OK, t_end=60.0, to_end=None):
    plan = RunPlan(test_case=test_case, variant=variant, reference="quintic", model="hifi")
    return RunRecord(plan=plan, status=status, end_reason="time_up" if status == OK else "diverged",
                     indicators=dict(values), to_end=dict(to_end or {}), t_end=t_end, t_final=60.0,
                     wall_time=1.0)


def _paper_values(table, column, scale=1.0):
    return {ind: scale * table.cell(ind, column).value for ind in TABLE_INDICATORS}


def test_differences_and_relative_columns_are_computed_from_the_numbers():
    vc = _paper_values(TABLE_3, "vc", 1.10)  # ours 10 % above the paper everywhere
    ctc = _paper_values(TABLE_3, "ctc", 0.75)  # ours 25 % below the paper everywhere
    t = compare_table(TABLE_3, {"vc": _record("vc", vc), "ctc": _record("ctc", ctc)}, "quintic", "hifi")
    for ind in TABLE_INDICATORS:
        p_vc, p_ctc = TABLE_3.cell(ind, "vc").value, TABLE_3.cell(ind, "ctc").value
        c = t.cell(ind, "vc")
        assert c.diff == pytest.approx(0.10 * p_vc, rel=1e-12)
        assert c.diff_pct == pytest.approx(10.0, rel=1e-9)
        assert c.ours_rel_pct is None  # the VC column has no "(±x%)"
        c = t.cell(ind, "ctc")
        assert c.diff == pytest.approx(-0.25 * p_ctc, rel=1e-12)
        assert c.diff_pct == pytest.approx(-25.0, rel=1e-9)
        # our "(±x%)": our CTC against our VC
        assert c.ours_rel_pct == pytest.approx(100 * (0.75 * p_ctc - 1.10 * p_vc) / (1.10 * p_vc), rel=1e-9)
        assert c.ours.flag == PLAIN


def test_ours_equal_to_the_paper_gives_zero_difference_and_the_printed_relative_change():
    recs = {k: _record(k, _paper_values(TABLE_2, k)) for k in ("ctc", "ctc-0.8kz", "ctc-1.2kz")}
    t = compare_table(TABLE_2, recs, "step", "hifi")
    for ind in TABLE_INDICATORS:
        for col in ("ctc", "ctc-0.8kz", "ctc-1.2kz"):
            assert t.cell(ind, col).diff == 0.0
            assert t.cell(ind, col).diff_pct == 0.0
    # for a self-consistent printed pair, our relative change equals the printed one to rounding
    assert t.cell("I_zeta", "ctc-1.2kz").ours_rel_pct == pytest.approx(17.07, abs=0.01)
    assert t.cell("t_m", "ctc-0.8kz").ours_rel_pct == pytest.approx(-14.8, abs=0.05)


def test_a_run_that_never_reached_t_m_shows_its_whole_run_integrals_marked():
    partial = {"I_zeta": 12.0, "zeta_av": 1.0, "I_zetadot": 3.0, "zetadot_av": 0.25, "E_prop": 50.0}
    rec = _record("ctc", {k: NAN for k in TABLE_INDICATORS}, t_end=12.0, to_end=partial)
    vc = _record("vc", _paper_values(TABLE_3, "vc"))
    t = compare_table(TABLE_3, {"vc": vc, "ctc": rec}, "step", "pointmass")
    c = t.cell("t_m", "ctc")
    assert c.ours.flag == TO_END and not c.ours.numeric and "> 12.00" in c.ours_text()
    c = t.cell("I_zeta", "ctc")
    assert c.ours.flag == TO_END and c.ours.value == 12.0 and c.ours_text().startswith("12.00†")
    # [0, t_end] is not the paper's [0, t_m]: shown, never differenced against the paper
    assert math.isnan(c.diff) and math.isnan(c.diff_pct)
    assert c.ours_rel_flag == TO_END and math.isnan(c.ours_rel_pct)  # nor against our own VC


def test_failed_skipped_and_missing_data_are_flagged():
    failed = _record("ctc", {k: NAN for k in TABLE_INDICATORS}, status=FAILED, t_end=3.2,
                     to_end={"I_zeta": 1.0, "zeta_av": 0.3, "I_zetadot": 0.1, "zetadot_av": 0.03, "E_prop": NAN})
    skipped = RunRecord(plan=RunPlan("tc2", "vc", "step", "pointmass"), status=SKIPPED, end_reason=SKIPPED,
                        message="not available on this plant")
    t = compare_table(TABLE_5, {"vc": skipped, "ctc": failed}, "step", "pointmass")
    assert t.cell("I_zeta", "ctc").ours.flag == FAILED_PART and "‡" in t.cell("I_zeta", "ctc").ours_text()
    assert t.cell("t_m", "ctc").ours.flag == FAILED_PART
    assert t.cell("E_prop", "ctc").ours.flag == NO_DATA and t.cell("E_prop", "ctc").ours_text() == "n/a"
    for ind in TABLE_INDICATORS:
        c = t.cell(ind, "vc")
        assert c.ours.flag == NOT_RUN and c.ours_text() == "n/a" and math.isnan(c.diff)
    assert any("FAILED" in n for n in t.notes) and any("not available" in n for n in t.notes)
    errored = RunRecord(plan=RunPlan("tc2", "ctc", "step"), status=ERROR, end_reason=ERROR, message="boom")
    t = compare_table(TABLE_5, {"vc": None, "ctc": errored}, "step", "hifi")
    assert t.cell("t_m", "ctc").ours.flag == NOT_RUN and "boom" in t.cell("t_m", "ctc").ours.note


def test_renderings_hold_every_row_and_column():
    recs = {k: _record(k, _paper_values(TABLE_2, k, 1.01)) for k in ("ctc", "ctc-0.8kz", "ctc-1.2kz")}
    t = compare_table(TABLE_2, recs, "px4", "hifi")
    md = t.to_markdown()
    for label in ("t_m", "I_ζ(t_m)", "ζ_av", "I_ζ̇(t_m)", "ζ̇_av", "E_prop"):
        assert f"| {label} |" in md
    for col in TABLE_2.columns:
        assert f"{col.heading}: ours" in md
    df = t.to_dataframe()
    assert list(df["indicator"]) == list(TABLE_INDICATORS)
    assert np.allclose(df["ctc-1.2kz_diff_pct"], 1.0)
    long = summary_dataframe([t])
    assert len(long) == len(TABLE_INDICATORS) * len(TABLE_2.columns)
    assert "ours (px4)" in summary_markdown([t])


def test_number_formatting_keeps_the_paper_precision_and_three_significant_digits():
    assert format_number(24.5449, 2) == "24.54"
    assert format_number(0.00912, 4) == "0.00912"  # widened: 0.0091 would keep only 2 digits
    assert format_number(-0.0004, 2) == "-0.0004"
    assert format_number(-0.0, 2) == "0.00"
    assert format_number(NAN, 2) == "—"


def test_checkpoints_match_section_3_3_to_the_printed_digits():
    """The signs restored in paper_values agree with our Lemma 1 (a sign slip fails here)."""
    rows = {r["key"]: r for r in checkpoint_rows(load_scenario("tc1"), load_scenario("tc2"))}
    half_unit = {"L_bar": 5e-5, "d_bar_z": 5e-5, "c_bar_1": 5e-5, "c_bar_2": 5e-5, "c_hat_1": 5e-5,
                 "c_hat_2": 5e-5, "u_bar_1": 5e-3, "u_bar_2": 5e-3, "roll_sp_1": 5e-5, "roll_sp_2": 5e-5,
                 "tc1_pl_0": 5e-5, "tc1_r_0": 5e-5, "d_bar_y1": 0.0, "d_bar_y2": 0.0, "tc1_r1_0": 0.0,
                 "eig_slow_re": 5e-3, "eig_slow_im": 5e-3, "eig_fast_1": 5e-3, "eig_fast_2": 5e-3}
    for key, tol in half_unit.items():
        assert rows[key]["max_abs_diff"] <= tol + 1e-12, (key, rows[key])
    for k in ("p0", "p1", "p3", "p4"):
        assert rows[k]["rel_diff"] < 1e-3, rows[k]
    assert rows["n_real_roots"]["ours"] == 4.0 and rows["n_positive_roots"]["ours"] == 3.0
    assert set(rows) == set(SECTION_3_3_BY_KEY)
