"""The realism ladder reproduces the documented failure of the faithful CTC (docs/reproduction.md)."""
import math

from slungload.report.ladder import RUNGS, ladder_markdown, run_ladder


def test_ladder_rungs_and_the_delay_instability():
    rows = run_ladder("tc1", "ctc", "quintic", t_final=2.5)
    assert [r.rung for r in rows] == list(range(len(RUNGS)))
    by = {r.name: r for r in rows}
    # without the link delay the faithful CTC holds the formation for the first seconds ...
    for name in ("design model", "hi-fi, ideal", "+ BEMT rotors"):
        assert by[name].end_reason == "time_up", by[name]
        assert by[name].cog_error_end < 0.5  # BEMT with the kT map: the 1.5 % mismatch sinks it ~0.25 m by 2.5 s
    # ... with the paper's 0.04 s on what the agents exchange it diverges within 2 s (K t_d negative damping)
    paper = by["+ 0.04 s, exchange"]
    assert paper.end_reason in ("crashed", "diverged", "solver_failed")
    assert paper.t_end < 2.0
    md = ladder_markdown(rows, "tc1", "ctc", "quintic")
    assert md.count("\n| ") == len(RUNGS) + 1 and all(math.isnan(r.t_m) or r.t_m >= 0 for r in rows)
