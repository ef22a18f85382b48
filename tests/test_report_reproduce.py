"""A reduced-length reproduction (point-mass plant, seconds-long runs) end to end."""
from __future__ import annotations

import base64
import io
from pathlib import Path
import re
import struct

import numpy as np
import pandas as pd
import pytest

from slungload.cli import main
from slungload.report import runplots as RP
from slungload.report.paper_values import PAPER_TABLES, TABLE_INDICATORS
from slungload.report.reproduce import parse_references, plan_runs, reproduce
from slungload.report.runs import FAILED, OK, SERIES_RATE_HZ, SKIPPED
from slungload.report.tables import FAILED_PART, NOT_RUN
from slungload.sim import run as sim_run

REFS = ("step", "quintic", "px4")
FIGURES = ("fig4_tc1_swing", "fig5_tc1_energy", "fig6_tc1_load_factor", "fig7_tc2_ground_track", "fig8_tc2_swing",
           "tension_tc1", "tension_tc2")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    stream = io.StringIO()
    report = reproduce(out, model="pointmass", references=",".join(REFS), workers=2, t_final=6.0,
                       stream=stream)
    return out, report, stream.getvalue()


def _png_size(path):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, path
    width, height = struct.unpack(">II", data[16:24])  # IHDR
    return width, height


def test_plan_has_every_run_of_the_paper_for_every_reference():
    plans = plan_runs("hifi", REFS)
    names = {p.name for p in plans}
    assert len(plans) == 24  # 6 paper runs and 2 SDC runs per reference
    for ref in REFS:
        for v in ("vc", "ctc", "ctc-0.8kz", "ctc-1.2kz", "sdc"):
            assert f"tc1-{v}-{ref}" in names
        for v in ("vc", "ctc", "sdc"):
            assert f"tc2-{v}-{ref}" in names
    paper_only = plan_runs("hifi", REFS, beyond=False)
    assert len(paper_only) == 18 and not any(p.variant == "sdc" for p in paper_only)
    assert next(p for p in plans if p.name == "tc2-sdc-step").scenario().controller == "sdc"
    sc = next(p for p in plans if p.name == "tc1-ctc-0.8kz-px4").scenario()
    assert (sc.controller, sc.gains.kz_scale, sc.reference.kind, sc.model) == ("ctc", 0.8, "px4", "hifi")
    assert sc.sim.seed == next(p for p in plans if p.name == "tc1-vc-px4").scenario().sim.seed
    with pytest.raises(ValueError, match="references"):
        parse_references("step,jump")


def test_every_table_row_and_file_is_written(quick):
    out, report, _ = quick
    assert len(report.tables) == 3 * len(PAPER_TABLES)
    for ref in REFS:
        for number, paper in PAPER_TABLES.items():
            md = (out / "tables" / f"table{number}_{ref}.md").read_text(encoding="utf-8")
            n_rows = sum(1 for line in md.splitlines() if re.match(r"\| (t_m|I_ζ|ζ_av|I_ζ̇|ζ̇_av|E_prop)", line))
            assert n_rows == len(TABLE_INDICATORS), (number, ref)
            df = pd.read_csv(out / "tables" / f"table{number}_{ref}.csv")
            assert list(df["indicator"]) == list(TABLE_INDICATORS)
            for col in paper.columns:
                assert f"{col.key}_diff_pct" in df.columns
    summary = pd.read_csv(out / "summary.csv")
    assert set(summary["reference"]) == set(REFS)
    assert len(summary) == 3 * sum(len(p.rows) * len(p.columns) for p in PAPER_TABLES.values())
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 24


def test_vc_on_the_point_mass_plant_is_reported_not_available(quick):
    _, report, _ = quick
    for r in report.records:
        if r.plan.controller == "vc":
            assert r.status == SKIPPED and "not available on this plant" in r.message and r.result is None
        else:
            assert r.status == OK and r.result is not None
    t3 = next(t for t in report.tables if t.paper.number == 3 and t.reference == "step")
    assert all(t3.cell(ind, "vc").ours.flag == NOT_RUN for ind in TABLE_INDICATORS)
    assert "not available on this plant" in report.html.read_text(encoding="utf-8")


def test_every_figure_is_a_non_empty_png(quick):
    out, report, _ = quick
    assert len(report.figures) == len(FIGURES) * len(REFS)
    for ref in REFS:
        for stem in FIGURES:
            path = out / "figures" / f"{stem}_{ref}.png"
            assert path.stat().st_size > 10_000, path
            w, h = _png_size(path)
            assert w >= 600 and h >= 400


def test_time_series_are_written_and_read_back(quick):
    out, report, _ = quick
    for r in report.records:
        if r.status != OK:
            continue
        df = pd.read_parquet(out / "series" / f"{r.name}.parquet")
        # stored at SERIES_RATE_HZ in float32: every k-th recorded sample, and the last one
        t = r.result.t
        k = int(round(1.0 / (SERIES_RATE_HZ * (t[1] - t[0]))))
        idx = np.unique(np.r_[np.arange(0, len(t), k), len(t) - 1])
        assert np.array_equal(df.index.to_numpy(), t[idx])
        np.testing.assert_allclose(df["r_load_x"], r.result.r_load[idx, 0], rtol=2e-7, atol=0)  # float32
        assert {"zeta_deg", "zetadot_deg_s", "E_kin_load_J", "n_x"} <= set(df.columns)
        assert not (out / "series" / f"{r.name}.csv").exists()  # CSV only on request (--csv)


def test_all_series_keeps_every_sample_in_float64(tmp_path):
    report = reproduce(tmp_path, model="pointmass", references="step", workers=1, t_final=1.0, progress=False,
                       html=False, beyond=False, all_series=True, write_csv=True)
    r = report.record("tc1", "ctc", "step")
    df = pd.read_parquet(tmp_path / "series" / f"{r.name}.parquet")
    assert len(df) == len(r.result.t) and np.array_equal(df["r_load_x"].to_numpy(), r.result.r_load[:, 0])
    assert (tmp_path / "series" / f"{r.name}.csv").stat().st_size > 0


def test_html_is_self_contained_with_every_table_and_figure(quick):
    _, report, _ = quick
    text = report.html.read_text(encoding="utf-8")
    # nothing is fetched: no element loads a remote resource (plotly.js, embedded once for the
    # 3-D viewers, mentions URLs in its own code, which load nothing)
    assert not re.search(r"""<(script|img|link|iframe)\b[^>]*(src|href)\s*=\s*["']?(https?:)?//""", text)
    assert not re.search(r"<script\b[^>]*\bsrc\s*=", text)  # every script is inline
    for t in report.tables:
        assert f'id="table{t.paper.number}-{t.reference}"' in text
    imgs = re.findall(r"<img [^>]*src=\"([^\"]+)\"", text)
    assert len(imgs) == len(report.figures) + len(RP.PLOTS) * len(_plotted(report))  # + each run's set
    assert all(src.startswith("data:image/png;base64,") for src in imgs)
    for r in report.records:
        assert r.name in text


def _plotted(report):
    """The runs whose plot set report.html shows: the quintic reference's VC, CTC and SDC runs that flew."""
    return [r for r in report.records if r.plan.reference == "quintic" and r.plan.variant in ("vc", "ctc", "sdc")
            and r.result is not None]


def test_each_run_has_its_plot_set_inline_and_named(quick):
    _, report, _ = quick
    text = report.html.read_text(encoding="utf-8")
    nav, body = text.index('href="#runplots"'), text.index('<h2 id="runplots"')
    section = text[body:text.index("<h2 ", body + 1)]
    assert nav < body and text.index('<h2 id="figures"') < body
    runs = re.findall(r'<details class=run id="runplots-([^"]+)"><summary><code>([^<]+)</code>', section)
    assert [a for a, _ in runs] == [b for _, b in runs] == [r.name for r in _plotted(report)]
    for r in _plotted(report):
        block = section[section.index(f'id="runplots-{r.name}"'):]
        block = block[:block.index("</details>")]
        alts = re.findall(r'<img alt="([^"]+)" src="data:image/png;base64,([^"]+)"', block)
        assert [a for a, _ in alts] == [f"{r.name} {n}" for n in RP.PLOTS]  # the set slungload plot draws
        png = base64.b64decode(alts[0][1])
        assert png[:8] == PNG_SIGNATURE and png[25] == 3  # IHDR colour type 3: the compact palette
        width = struct.unpack(">I", png[16:20])[0]
        assert abs(width - 9.0 * RP.COMPACT["scale"] * RP.COMPACT["dpi"]) <= 2  # swing: 9 in wide, scaled
    for r in report.records:  # the point mass cannot fly the VC: said, with nothing to draw
        if r.plan.reference == "quintic" and r.plan.variant == "vc":
            assert f"<code>{r.name}</code>: not run: not available on this plant" in section


def test_progress_lines_count_runs(quick):
    _, _, log = quick
    lines = [ln for ln in log.splitlines() if ln.startswith("[")]
    assert len(lines) == 24
    assert lines[-1].startswith("[24/24]") and "ETA" in lines[-1] and "elapsed" in lines[-1]


def _raise_for_high_gain(scenario):
    if scenario.gains.kz_scale > 1.0:
        raise RuntimeError("injected failure")
    return sim_run(scenario)


def test_failed_and_raising_runs_are_reported_and_do_not_stop_the_others(tmp_path):
    # RK4 at dt = 0.1 s is unstable for the 130 kN/m cable (omega_n dt ~ 5 > 2.8): the
    # point-mass runs diverge within a couple of seconds, for real.
    report = reproduce(tmp_path, model="pointmass", references="step", workers=1, t_final=3.0, progress=False,
                       overrides={"sim.dt": 0.1, "sim.controller_dt": 0.1}, runner=_raise_for_high_gain,
                       write_csv=False, beyond=False)
    by_name = {r.name: r for r in report.records}
    raised = by_name["tc1-ctc-1.2kz-step"]
    assert raised.status == "error" and "injected failure" in raised.message and raised.failed
    for name in ("tc1-ctc-step", "tc1-ctc-0.8kz-step", "tc2-ctc-step"):
        r = by_name[name]
        assert r.status == FAILED and r.failed and r.t_end < 3.0
        assert r.end_reason in ("diverged", "solver_failed")
        assert "FAILED" in r.statement()
    t2 = next(t for t in report.tables if t.paper.number == 2)
    assert t2.cell("I_zeta", "ctc").ours.flag == FAILED_PART
    assert t2.cell("I_zeta", "ctc-1.2kz").ours.flag == NOT_RUN
    html = report.html.read_text(encoding="utf-8")
    # the summary of findings, computed: the 4 runs flown failed, the VC's 2 are not on this plant
    assert "0 of 4 runs flew their full length" in html and "2 not run (not available on this plant)" in html
    for name in ("tc1-ctc-step", "tc1-ctc-1.2kz-step"):
        assert name in html
    assert "FAILED runs (4)" in report.summary_text()
    plots = html[html.index('<h2 id="runplots"'):]  # each run's own set (reference 'step', the one flown)
    for name in ("tc1-ctc-step", "tc2-ctc-step"):  # labelled with the end reason and time, as in the figures
        r = by_name[name]
        assert (f'<summary><code>{name}</code>: <span class=bad>FAILED ({r.end_reason}) at t = {r.t_end:.2f} s'
                in plots)
    # figures are still drawn from the part that ran
    assert all(p.stat().st_size > 0 for p in report.figures.values())


def test_cli_reproduce(tmp_path, capsys):
    code = main(["reproduce", "--out", str(tmp_path), "--model", "pointmass", "--references", "quintic",
                 "--t-final", "2", "--workers", "1", "--no-html", "--no-csv", "--paper-only"])
    assert code == 0
    captured = capsys.readouterr()
    # the 6 paper runs and the 8 ladder rungs go through one pool and one progress count
    assert "tc1-ctc-quintic" in captured.out and "[14/14]" in captured.err
    assert "sdc" not in captured.out and not (tmp_path / "tables" / "sdc_vs_vc.md").exists()
    # the ladder's runs write no series: only the paper's runs do
    assert not list((tmp_path / "series").glob("*rung*"))
    assert not (tmp_path / "report.html").exists()
    assert (tmp_path / "tables" / "table3_quintic.md").exists()
    assert not list((tmp_path / "series").glob("*.csv"))


def test_sdc_runs_beside_the_paper_and_its_table_says_why_there_is_no_verdict(quick):
    out, report, _ = quick
    sdc = [r for r in report.records if r.plan.variant == "sdc"]
    assert len(sdc) == 2 * len(REFS) and all(r.status == OK for r in sdc)
    md = (out / "tables" / "sdc_vs_vc.md").read_text(encoding="utf-8")
    df = pd.read_csv(out / "tables" / "sdc_vs_vc.csv")
    assert len(df) == 2 * len(REFS)
    # the point-mass plant cannot fly the VC, so no row can be judged, and each says so
    assert all(v.startswith("n/a (VC: skipped") for v in df["bar_met"])
    assert "n/a (VC: skipped" in md
    assert 'id="beyond"' in report.html.read_text(encoding="utf-8")
    # the paper's tables have no SDC column
    assert all("sdc" not in t.runs for t in report.tables)


def _record(variant, status="ok", **ind):
    from slungload.report.runs import RunPlan, RunRecord

    return RunRecord(plan=RunPlan("tc1", variant, "quintic"), status=status, end_reason="time_up",
                     indicators=ind, t_end=60.0, t_final=60.0)


def test_bar_verdict_follows_the_cuts_and_t_m():
    from slungload.report.beyond import beyond_rows

    vc = _record("vc", t_m=30.0, I_zeta=100.0, zeta_av=100.0 / 30.0, zeta_max=10.0)
    cases = {  # SDC indicators -> verdict
        "yes": dict(t_m=20.0, I_zeta=20.0, zeta_av=1.0, zeta_max=2.0),
        "NO (t_m)": dict(t_m=31.0, I_zeta=30.0, zeta_av=30.0 / 31.0, zeta_max=2.0),
        "NO (I_ζ, ζ_av)": dict(t_m=20.0, I_zeta=50.0, zeta_av=2.5, zeta_max=2.0),
    }
    for verdict, ind in cases.items():
        recs = {"vc": vc, "sdc": _record("sdc", **ind)}
        (row,) = beyond_rows(lambda tc, v, ref: recs.get(v), ["tc1"], ["quintic"])
        assert row.verdict == verdict
        assert row.d_I_zeta_pct == 100.0 * (ind["I_zeta"] - 100.0) / 100.0
    recs = {"vc": vc, "sdc": _record("sdc", t_m=float("nan"), I_zeta=30.0, zeta_av=1.0, zeta_max=2.0)}
    (row,) = beyond_rows(lambda tc, v, ref: recs.get(v), ["tc1"], ["quintic"])
    assert row.verdict == "n/a (SDC: t_m not reached)"


def test_every_output_is_renamed_into_place(quick, monkeypatch, tmp_path):
    # issue 13: every output goes to a temporary name and is renamed; none is left behind ...
    out, _, _ = quick
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]
    # ... and a write that fails leaves neither a half-written file nor its temporary
    from slungload.report import figures as F

    fig = F.swing_figure({}, "empty", "")

    def boom(self, fname, *a, **k):
        Path(fname).write_bytes(b"\x89PNG half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(type(fig), "savefig", boom)
    with pytest.raises(OSError):
        F.save_png(fig, tmp_path / "f.png")
    assert list(tmp_path.iterdir()) == []
