"""The readings table, the headline-claim check, and failed runs in the paper's tables."""
import math

import pytest

from slungload.report import readings as R
from slungload.report.paper_values import TABLE_3
from slungload.report.runs import FAILED, OK, RunPlan, RunRecord
from slungload.report.tables import compare_table


def test_the_readings_are_the_full_factorial_with_the_papers_first():
    rs = R.all_readings()
    assert len({r.values for r in rs}) == 2 ** len(R.CHOICES) == len(rs)
    assert rs[0].is_paper and not any(r.is_paper for r in rs[1:])
    # ordered by how far each departs from the paper's reading
    assert [len(r.departures) for r in rs] == sorted(len(r.departures) for r in rs)
    # the plans carry exactly those overrides, one CTC and one VC flight per reading
    plans = R.reading_plans("tc1", ("step",))
    assert len(plans) == 2 * len(rs)
    assert {dict(p.overrides)["sensors.payload_source"] for p in plans} == {"onboard", "link"}


def _record(variant, status, t_m, I_zeta, I_run, t_end=60.0):
    plan = RunPlan(test_case="tc1", variant=variant, reference="quintic")
    return RunRecord(plan=plan, status=status, end_reason="time_up" if status == OK else "crashed",
                     indicators={"t_m": t_m, "I_zeta": I_zeta, "zeta_av": I_zeta / t_m if t_m else math.nan,
                                 "zeta_max": 3.0},
                     to_end={"I_zeta": I_run}, t_end=t_end, t_final=60.0)


@pytest.mark.parametrize("ctc, vc, word", [
    ((20.0, 30.0, 40.0), (20.0, 60.0, 80.0), "holds"),  # 0.5 of the VC's over the run
    ((20.0, 50.0, 60.0), (20.0, 60.0, 70.0), "weaker than claimed"),  # 0.86
    # found on the quadratic plant: 0.52 to each one's own t_m, 1.01 over the same window
    ((15.0, 49.4, 114.3), (31.5, 95.3, 113.7), "does not hold"),
    ((math.nan, math.nan, 16.4), (52.3, 527.4, 536.7), "not comparable"),  # the CTC never arrived
])
def test_headline_verdict_is_judged_on_the_common_window(ctc, vc, word):
    recs = {"ctc": _record("ctc", OK, *ctc), "vc": _record("vc", OK, *vc)}
    row = R.headline_rows(lambda tc, v, ref: recs.get(v), ["quintic"])[0]
    assert row.ratio_run == pytest.approx(ctc[2] / vc[2])
    assert row.verdict.startswith(word)
    if math.isfinite(ctc[0]):
        assert row.ratio == pytest.approx(ctc[1] / vc[1])


def test_headline_verdict_for_a_failed_ctc_is_not_a_ratio():
    recs = {"ctc": _record("ctc", FAILED, math.nan, math.nan, 0.5, t_end=1.52),
            "vc": _record("vc", OK, 30.0, 90.0, 100.0)}
    row = R.headline_rows(lambda tc, v, ref: recs.get(v), ["step"])[0]
    assert math.isnan(row.ratio) and row.verdict.startswith("does not hold: the CTC failed")


def test_a_failed_run_gets_no_difference_against_the_paper():
    # regression: a CTC crashed at 1.5 s showed "-99.99 %" against Table 3 (a 'success' in the summary)
    crashed = _record("ctc", FAILED, 1.0, 0.004, 0.004, t_end=1.52)
    vc = _record("vc", OK, 30.0, 90.0, 100.0)
    t = compare_table(TABLE_3, {"ctc": crashed, "vc": vc}, "step", "hifi")
    for row in TABLE_3.rows:
        c = t.cell(row.indicator, "ctc")
        assert math.isnan(c.diff) and math.isnan(c.diff_pct), row.indicator
        assert c.ours_rel_pct is None or math.isnan(c.ours_rel_pct)
    # the run that flew is still compared
    assert math.isfinite(t.cell("I_zeta", "vc").diff_pct)
