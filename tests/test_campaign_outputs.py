"""Campaign outputs: statistics against hand-computed values, the result store, and the CLI."""
import argparse
import json

import numpy as np
import pandas as pd
import pytest

from slungload.campaign import add_campaign_parser, cli_main, parse_campaign
from slungload.campaign.execute import FIXED_COLUMNS, TAIL_COLUMNS
from slungload.campaign.store import ResultStore
from slungload.campaign.summary import indicator_columns, paired_differences, param_columns, summarize

SPEC = parse_campaign({"scenario": "tc1", "controllers": ["ctc", "vc"], "samples": 4, "seed": 1,
                       "vary": {"payload.mass": {"scale_uniform": [0.8, 1.2]},
                                "initial.load_offset[0]": {"uniform": [-0.1, 0.1]}}})


def synthetic_table() -> pd.DataFrame:
    """Two controllers x 4 samples; vc = ctc + 2 on indicator 'a' except one failed vc run."""
    rows = []
    a_ctc = [1.0, 2.0, 3.0, 10.0]
    for k in range(4):
        for c, a in (("ctc", a_ctc[k]), ("vc", a_ctc[k] + 2.0)):
            failed = c == "vc" and k == 3
            rows.append({"run_id": f"{c}-s{k}", "index": len(rows), "controller": c, "grid_point": 0, "sample": k,
                         "seed": k, "payload.mass": 90.0 + k, "initial.load_offset[0]": 0.01 * k,
                         "a": a if not failed else 1e9, "b": np.nan if k == 0 else float(k),
                         "end_reason": "diverged" if failed else "time_up", "failed": failed, "message": "",
                         "wall_time": 1.0, "worker": "h:1", "spec_hash": SPEC.spec_hash})
    return pd.DataFrame(rows)


def test_columns_are_told_apart():
    t = synthetic_table()
    assert param_columns(t, SPEC) == ["payload.mass", "initial.load_offset[0]"]
    assert indicator_columns(t, SPEC) == ["a", "b"]
    assert set(FIXED_COLUMNS) | set(TAIL_COLUMNS) | {"payload.mass", "initial.load_offset[0]", "a", "b"} == set(t)


def test_statistics_skip_failed_runs_and_nan():
    s = summarize(synthetic_table(), SPEC).set_index(["controller", "indicator"])
    ctc = np.array([1.0, 2.0, 3.0, 10.0])
    assert s.loc[("ctc", "a"), "n"] == 4
    assert s.loc[("ctc", "a"), "mean"] == pytest.approx(4.0)
    assert s.loc[("ctc", "a"), "std"] == pytest.approx(np.std(ctc, ddof=1))
    assert s.loc[("ctc", "a"), "p50"] == pytest.approx(2.5)
    assert s.loc[("ctc", "a"), "p95"] == pytest.approx(3.0 + 0.85 * 7.0)  # linear interpolation
    # the failed vc run (a = 1e9) is left out, as is the NaN of b
    assert s.loc[("vc", "a"), "n"] == 3 and s.loc[("vc", "a"), "max"] == pytest.approx(5.0)
    assert s.loc[("ctc", "b"), "n"] == 3 and s.loc[("ctc", "b"), "mean"] == pytest.approx(2.0)


def test_paired_differences_match_samples():
    p = paired_differences(synthetic_table(), SPEC).set_index("indicator")
    assert p.loc["a", "controller"] == "vc" and p.loc["a", "reference"] == "ctc"
    assert p.loc["a", "n"] == 3 and p.loc["a", "mean_diff"] == pytest.approx(2.0)
    assert p.loc["a", "stderr"] == pytest.approx(0.0)


def test_store_keeps_every_row_once_across_parts_and_consolidation(tmp_path):
    rows = synthetic_table().to_dict("records")
    with ResultStore(tmp_path, SPEC, flush_rows=3) as store:
        for r in rows[:5]:
            store.add(r)
    assert len(list((tmp_path / "results").glob("part-*.parquet"))) == 2  # 3 rows, then 2 at close
    with ResultStore(tmp_path, SPEC) as store:
        assert list(store.load()["run_id"]) == [r["run_id"] for r in rows[:5]]
        store.consolidate()
        for r in rows[4:]:  # row 4 again (a retried run): the newer one wins
            store.add(dict(r, message="again"))
    with ResultStore(tmp_path, SPEC) as store:
        t = store.consolidate()
    assert list(t["run_id"]) == [r["run_id"] for r in rows] and t.loc[4, "message"] == "again"
    assert not list((tmp_path / "results").glob("part-*.parquet"))
    assert json.loads((tmp_path / "campaign.json").read_text())["spec_hash"] == SPEC.spec_hash


def test_cli_runs_a_campaign_file_and_refuses_a_bad_one(tmp_path, capsys):
    f = tmp_path / "tiny.toml"
    f.write_text("""
name = "tiny-cli"
scenario = "tc1"
controllers = ["ctc"]
samples = 3
seed = 9
indicators = ["zeta_max", "E_kin_max"]
[overrides]
model = "pointmass"
sim.t_final = 1.0
reference.t_start = 0.2
[vary]
payload.mass = { scale_uniform = [0.9, 1.1] }
""")
    out = tmp_path / "out"
    assert cli_main([str(f), "--out", str(out), "--workers", "1"]) == 0
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == 3 and set(table["controller"]) == {"ctc"}
    assert (out / "summary.md").read_text().startswith("# Campaign tiny-cli")
    assert (out / "plots" / "dist-zeta_max.png").stat().st_size > 1000
    assert (out / "plots" / "vs-zeta_max.png").stat().st_size > 1000
    assert "3/3 runs stored" in capsys.readouterr().out
    assert cli_main([str(f), "--out", str(out), "--workers", "1"]) == 0  # resumes: nothing to fly
    assert "(0 flown now, 3 skipped" in capsys.readouterr().out

    f.write_text(f.read_text().replace("scale_uniform = [0.9, 1.1]", "scale_uniform = [1.1, 0.9]"))
    assert cli_main([str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "vary.payload.mass.scale_uniform = [1.1, 0.9]: lo must not exceed hi" in err


def test_parser_wires_into_a_parent_cli():
    parser = argparse.ArgumentParser(prog="slungload")
    add_campaign_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["campaign", "c.toml", "--out", "d", "--dask-local", "3"])
    assert (args.file, args.out, args.dask_local, args.workers, args.scheduler) == ("c.toml", "d", 3, None, None)
    assert callable(args.func)
    with pytest.raises(SystemExit):  # one place to run at a time
        parser.parse_args(["campaign", "c.toml", "--workers", "2", "--scheduler", "tcp://h:8786"])
