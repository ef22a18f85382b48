"""Campaign execution with real point-mass runs: determinism across backends, worker deaths,
interruption and resumption, failure recording. Tiny campaigns (t_final = 1 s) keep it quick.
"""
import multiprocessing
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from slungload.campaign import RunOutcome, default_runner, expand, parse_campaign, run_campaign
from slungload.campaign.execute import ERROR, INVALID, WORKER_DIED
from slungload.sim import run as sim_run

CAMPAIGN = {
    "name": "tiny",
    "scenario": "tc1",
    "controllers": ["ctc"],  # the point-mass loop flies the CTC only
    "samples": 6,
    "seed": 42,
    "indicators": ["zeta_max", "zetadot_max", "E_kin_max", "t_m"],
    "overrides": {"model": "pointmass", "sim.t_final": 1.0, "reference.t_start": 0.2},
    "vary": {"gains.kz_scale": {"uniform": [0.8, 1.2]}, "payload.mass": {"scale_uniform": [0.9, 1.1]}},
}
N = 6
VOLATILE = ["wall_time", "worker"]  # where and how fast a run went; everything else must match
# The reference and the two-worker run use the default start method (forkserver); the other
# local-pool tests fork the test process, whose compiled numba kernels the workers then inherit
# (a forkserver worker spends seconds loading them), which keeps this file quick.
FAST = {"mp_context": "fork"} if "fork" in multiprocessing.get_all_start_methods() else {}


class Probe:
    """The real runner, plus: log every call, die (os._exit) or raise on chosen runs.

    Runs are told apart by their seed (pure Monte Carlo, one controller: one seed per run).
    ``die_once`` dies the first time only, remembered by a marker file shared by all workers.
    """

    def __init__(self, log: Path, die: int | None = None, die_once: bool = True, raise_on: int | None = None,
                 diverge_on: int | None = None):
        self.log, self.die, self.die_once = str(log), die, die_once
        self.raise_on, self.diverge_on = raise_on, diverge_on

    def __call__(self, scenario):
        seed = scenario.sim.seed
        with open(self.log, "a") as f:
            f.write(f"{seed}\n")
        if seed == self.die:
            marker = self.log + f".died-{seed}"
            if not (self.die_once and os.path.exists(marker)):
                open(marker, "w").close()
                os._exit(7)  # a worker killed mid-run: no exception, no cleanup
        if seed == self.raise_on:
            raise RuntimeError("boom in the runner")
        if seed == self.diverge_on:
            return RunOutcome({}, "diverged", "made to diverge by the test")
        return default_runner(scenario)


def fly(spec, out, **kw):
    """run_campaign, quiet, no figures, forked workers unless told otherwise."""
    return run_campaign(spec, out, **{"progress": False, "plots": False, **FAST, **kw})


def calls(log: Path) -> list[int]:
    return [int(s) for s in log.read_text().split()] if log.exists() else []


def strip(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=VOLATILE).reset_index(drop=True)


@pytest.fixture(scope="module")
def spec():
    return parse_campaign(CAMPAIGN)


@pytest.fixture(scope="module")
def reference(spec, tmp_path_factory):
    """One worker, the default runner: the table every other way of running must reproduce."""
    sim_run(spec.base)  # compile the numba kernels here once, so the workers load them from the cache
    out = run_campaign(spec, tmp_path_factory.mktemp("ref"), workers=1, progress=False, plots=False)
    assert out.complete and out.n_executed == N
    return out.table


def test_reference_rows_are_the_plan(spec, reference):
    plan = expand(spec)
    assert list(reference["run_id"]) == [r.run_id for r in plan]
    assert list(reference["seed"]) == [r.seed for r in plan]
    np.testing.assert_array_equal(reference["payload.mass"], [r.params["payload.mass"] for r in plan])
    # the run really flew its drawn values: repeat run 3 in this process and compare
    r3 = plan[3]
    again = default_runner(spec.base.replace(controller="ctc", **r3.params, **{"sim.seed": r3.seed}))
    assert reference.loc[3, "end_reason"] == again.end_reason
    np.testing.assert_equal(reference.loc[3, "zeta_max"], again.indicators["zeta_max"])
    assert np.isfinite(reference["zeta_max"]).all()
    assert reference["zeta_max"].nunique() == N  # every draw changes the flight: equal tables mean something


def test_two_workers_give_the_same_table_as_one(spec, reference, tmp_path):
    out = run_campaign(spec, tmp_path, workers=2, progress=False, plots=False)
    pd.testing.assert_frame_equal(strip(out.table), strip(reference))


def test_killed_local_worker_loses_nothing(spec, reference, tmp_path):
    victim = expand(spec)[2].seed
    log = tmp_path / "calls.log"
    out = fly(spec, tmp_path / "out", runner=Probe(log, die=victim), workers=2)
    assert Path(str(log) + f".died-{victim}").exists()  # the worker really died
    pd.testing.assert_frame_equal(strip(out.table), strip(reference))
    c = calls(log)
    assert c.count(victim) == 2  # died once, then flew on a fresh pool
    # only runs in flight with the victim (at most one per other worker) are flown again
    assert len(c) <= N + 2 and set(c) == set(reference["seed"])


def test_a_run_that_always_kills_its_worker_is_recorded_and_the_rest_completes(spec, reference, tmp_path):
    victim = expand(spec)[4].seed
    out = fly(spec, tmp_path / "out", runner=Probe(tmp_path / "calls.log", die=victim, die_once=False),
                       workers=2, max_retries=1)
    assert out.complete
    row = out.table.set_index("seed").loc[victim]
    assert row["end_reason"] == WORKER_DIED and row["failed"] and "died on all 2 attempts" in row["message"]
    rest = out.table[out.table["seed"] != victim]
    pd.testing.assert_frame_equal(strip(rest), strip(reference[reference["seed"] != victim]))
    assert calls(tmp_path / "calls.log").count(victim) == 2  # first try + max_retries


def test_stopped_campaign_resumes_without_recomputing(spec, reference, tmp_path):
    log = tmp_path / "calls.log"
    first = fly(spec, tmp_path / "out", runner=Probe(log), workers=2, max_runs=2)
    assert not first.complete and len(first.table) == 2 and len(calls(log)) == 2
    second = fly(spec, tmp_path / "out", runner=Probe(log), workers=2)
    assert second.n_skipped == 2 and second.n_executed == N - 2
    assert sorted(calls(log)) == sorted(reference["seed"])  # every run flown exactly once in all
    pd.testing.assert_frame_equal(strip(second.table), strip(reference))
    third = fly(spec, tmp_path / "out", runner=Probe(log), workers=2)
    assert third.n_executed == 0 and len(calls(log)) == N


def test_interrupted_campaign_keeps_finished_rows_and_leaves_no_process(spec, reference, tmp_path):
    log = tmp_path / "calls.log"
    seen = []

    def stop_after_two(row):
        seen.append(row["run_id"])
        if len(seen) == 2:
            raise KeyboardInterrupt  # what Ctrl-C raises in the parent

    with pytest.raises(KeyboardInterrupt):
        fly(spec, tmp_path / "out", runner=Probe(log), workers=2, on_row=stop_after_two)
    assert multiprocessing.active_children() == []  # the pool's workers were terminated
    before = len(calls(log))
    resumed = fly(spec, tmp_path / "out", runner=Probe(log), workers=2)
    assert resumed.n_skipped == 2  # both rows reported before the interrupt were on disk
    assert len(calls(log)) - before == N - 2
    pd.testing.assert_frame_equal(strip(resumed.table), strip(reference))


def test_failed_runs_are_recorded_and_do_not_stop_the_campaign(spec, reference, tmp_path):
    plan = expand(spec)
    probe = Probe(tmp_path / "calls.log", raise_on=plan[0].seed, diverge_on=plan[5].seed)
    out = fly(spec, tmp_path / "out", runner=probe, workers=2)
    t = out.table.set_index("run_id")
    assert t.loc[plan[0].run_id, "end_reason"] == ERROR and "boom in the runner" in t.loc[plan[0].run_id, "message"]
    assert t.loc[plan[5].run_id, "end_reason"] == "diverged" and t.loc[plan[5].run_id, "failed"]
    assert np.isnan(t.loc[plan[0].run_id, "zeta_max"])
    assert out.n_failed >= 2 and out.complete
    ok = [r.run_id for r in plan[1:5]]
    pd.testing.assert_frame_equal(strip(t.loc[ok].reset_index()), strip(reference.iloc[1:5]))
    # a rerun keeps the recorded failures; retry_failed flies exactly those again
    again = fly(spec, tmp_path / "out", runner=Probe(tmp_path / "calls2.log"), workers=2,
                         retry_failed=True)
    assert again.n_executed == int(t["failed"].sum())
    pd.testing.assert_frame_equal(strip(again.table), strip(reference))


def test_refused_values_are_recorded_as_invalid(tmp_path):
    data = dict(CAMPAIGN, samples=8, vary={"payload.mass": {"normal": [10.0, 30.0]}})
    spec = parse_campaign(data)
    plan = expand(spec)
    masses = np.array([r.params["payload.mass"] for r in plan])
    assert (masses <= 0).any() and (masses > 0).any()  # seed 42 draws both; the test needs both
    out = fly(spec, tmp_path, runner=Probe(tmp_path / "calls.log"), workers=2)
    invalid = out.table["end_reason"] == INVALID
    np.testing.assert_array_equal(invalid.to_numpy(), masses <= 0)
    assert out.table.loc[invalid, "message"].str.contains("payload.mass").all()
    assert len(calls(tmp_path / "calls.log")) == int((masses > 0).sum())  # refused runs never reach the runner


def test_output_folder_of_another_campaign_is_refused(spec, tmp_path):
    fly(spec, tmp_path, runner=Probe(tmp_path / "calls.log"), workers=1, max_runs=1)
    other = parse_campaign(dict(CAMPAIGN, seed=43))
    with pytest.raises(Exception, match=r"--out .*different campaign spec"):
        fly(other, tmp_path, workers=1)


# --------------------------------------------------------------------------- Dask (last: its threads outlive it)
def test_dask_gives_the_same_table_as_the_local_pool(spec, reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        out = run_campaign(spec, tmp_path, client=client, progress=False, plots=False)
    pd.testing.assert_frame_equal(strip(out.table), strip(reference))


def test_killed_dask_worker_is_rescheduled(spec, reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    victim = expand(spec)[1].seed
    log = tmp_path / "calls.log"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        out = run_campaign(spec, tmp_path / "out", runner=Probe(log, die=victim), client=client,
                           progress=False, plots=False)
    assert Path(str(log) + f".died-{victim}").exists()
    pd.testing.assert_frame_equal(strip(out.table), strip(reference))
    assert calls(log).count(victim) == 2
