"""Issue 17 items 6 and 8: the ETA, the compile message, --version, --help, strict JSON, pipes, -0.0000, tune --write.

All cheap: the ETA on synthetic completion times, the CLI on commands that fly nothing, the
tune fragment on a synthetic gains object (the CLI's --write rides on test_control_tuning's
cheapest tune).
"""
import dataclasses
import heapq
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from slungload import load_scenario
from slungload.cli import build_parser, dumps, main
from slungload.progress import RunEta, clock_text

SRC = Path(__file__).resolve().parents[1] / "src"


def _strict_loads(text):
    def refuse(token):
        raise ValueError(f"non-strict JSON token {token}")

    return json.loads(text, parse_constant=refuse)


# --------------------------------------------------------------------------- ETA
def _schedule(work, workers, cost, startup, compile_s):
    """List scheduling as a process pool does it: each run starts when a worker is free, in order.

    A worker's first run also pays ``compile_s`` (a cold kernel cache) after ``startup``. Returns
    (finish time, wall time the run reports, size) per run, in finish order, and the makespan."""
    free = [(startup, w) for w in range(workers)]
    heapq.heapify(free)
    first = set(range(workers))
    events = []
    for size in work:
        t, w = heapq.heappop(free)
        wall = cost * size + (compile_s if w in first else 0.0)
        first.discard(w)
        events.append((t + wall, wall, size))
        heapq.heappush(free, (t + wall, w))
    events.sort()
    return events, events[-1][0]


@pytest.mark.parametrize("workers,work", [
    (2, [60.0] * 40),  # a campaign: equal runs
    (2, [120.0] * 6 + [60.0] * 20 + [15.0] * 20),  # reproduce: the longest first
    (1, [60.0] * 10),  # in this process
    (4, [30.0] * 25),
])
def test_eta_ignores_the_compile_of_each_workers_first_run(workers, work):
    cost, compile_s = 0.15, 300.0  # 9 s per 60 s run; 5 min of compile per worker (issue 17)
    events, end = _schedule(work, workers, cost, startup=2.0, compile_s=compile_s)
    eta = RunEta(work, workers, clock=lambda: 0.0)
    longest = cost * max(work)
    known = 0
    for i, (t, wall, size) in enumerate(events):
        eta.finished(size, wall, now=t)
        e = eta.eta(now=t)
        if i == len(events) - 1:
            assert e == 0.0
        elif math.isfinite(e):
            known += 1
            assert abs(e - (end - t)) <= longest + 1e-9, (i, e, end - t)  # within one run, never the compile
    assert known >= len(events) - workers - 2  # known once a run started after the first finish
    assert eta.cost == pytest.approx(cost)  # the first runs' compile left out of the rate, exactly


def test_eta_counts_down_between_finishes_and_is_unknown_before_a_clean_run():
    eta = RunEta([10.0] * 4, workers=2, clock=lambda: 0.0)
    eta.finished(10.0, wall=100.0, now=100.0)  # first run of worker 1 (started at 0): compile
    eta.finished(10.0, wall=101.0, now=101.0)  # first run of worker 2
    assert math.isnan(eta.eta(now=101.0)) and clock_text(eta.eta(now=101.0)) == "?"
    eta.finished(10.0, wall=2.0, now=102.0)  # started at 100 >= the first finish: clean
    assert eta.cost == pytest.approx(0.2)
    assert eta.eta(now=102.0) == pytest.approx(2.0)  # one run of 2 s left on 1 free worker
    assert eta.eta(now=103.0) == pytest.approx(1.0)
    assert eta.eta(now=110.0) == 0.0
    assert eta.runs_per_minute() == pytest.approx(60.0 * 2 / 2.0)


def test_eta_refuses_bad_sizes():
    with pytest.raises(ValueError, match="sizes"):
        RunEta([1.0, math.nan], 2)


# --------------------------------------------------------------------------- compile message
def test_compile_message_is_said_once_per_process(monkeypatch, capsys):
    from slungload import kernel_cache as kc

    monkeypatch.setattr(kc, "_ANNOUNCED", [])
    assert kc.say_compiling() is True
    assert kc.say_compiling() is False
    err = capsys.readouterr().err
    assert err.count("compiling numba kernels") == 1 and "once per machine" in err
    kc.announce_compiles()
    kc.announce_compiles()  # idempotent: one listener
    from numba.core import event

    assert sum(isinstance(x, kc._listener_class()) for x in event._registered["numba:compile"]) == 1


def test_a_killed_batchs_compile_marker_is_pruned_when_stale(tmp_path, monkeypatch):
    """A batch's "compiling" marker left by a killed parent is removed by the next claim once it is
    older than PRUNE_AGE_S; a recent one (a batch still running) stays."""
    import os

    from slungload import kernel_cache as kc

    monkeypatch.setenv("SLUNGLOAD_CACHE_DIR", str(tmp_path))
    old, recent = tmp_path / "compiling-1-1", tmp_path / "compiling-2-2"
    for m in (old, recent):
        m.write_bytes(b"")
    t = old.stat().st_mtime - kc.PRUNE_AGE_S - 60.0
    os.utime(old, (t, t))
    assert kc._claim("3-3") is True and kc._claim("3-3") is False
    assert not old.exists() and recent.exists() and (tmp_path / "compiling-3-3").exists()


def test_kernel_cached_reads_numbas_own_index():
    from slungload import kernel_cache as kc
    from slungload.rotation import quat_to_rotmat

    quat_to_rotmat(np.array([1.0, 0.0, 0.0, 0.0]))  # loaded from the cache, or compiled and saved now
    assert kc.kernel_cached(quat_to_rotmat) is True
    assert kc.kernel_cached(len) is None  # not a cached kernel


# --------------------------------------------------------------------------- CLI basics
def test_version(capsys):
    from slungload import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"slungload {__version__}"


def test_every_subcommand_has_help_with_its_exit_status(capsys):
    ap = build_parser()
    sub = next(a for a in ap._actions if a.dest == "command")
    assert {"geometry", "analyze", "run", "reproduce", "frontier", "campaign", "tune", "plot", "animate",
            "scenarios"} <= set(sub.choices)
    top = ap.format_help()
    for name, p in sub.choices.items():
        text = p.format_help()
        assert "Exit status" in text or "exit" in text.lower(), name
        assert f"slungload {name}" in top or name in ("scenarios",), name  # listed in the synopsis
        for action in p._actions:  # every option says what it does
            if action.dest != "help":
                assert action.help, (name, action.dest)


def test_strict_json_writes_null_for_non_finite_numbers():
    text = dumps({"a": math.nan, "b": [math.inf, 1.0], "c": np.float64(-np.inf), "d": complex(1.0, math.nan),
                  "e": np.array([1.0, np.nan])})
    assert _strict_loads(text) == {"a": None, "b": [None, 1.0], "c": None, "d": [1.0, None], "e": [1.0, None]}


def test_geometry_prints_no_negative_zero(capsys):
    from slungload.fmt import fnum, fvec

    assert main(["geometry", "tc1"]) == 0
    out = capsys.readouterr().out
    assert "-0.0000" not in out and "-0.00 " not in out and "-0.00," not in out
    assert fnum(-3e-7, "+.4f") == "+0.0000" and fnum(-2.5, ".2f") == "-2.50" and fvec([-1e-9, -1.0]) == \
        "[0.0000, -1.0000]"


def test_closed_pipe_ends_quietly():
    """``slungload geometry tc1 --json | head -c 0``: exit 141, no traceback, no message."""
    env = {"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin"}
    proc = subprocess.Popen([sys.executable, "-m", "slungload", "geometry", "tc1", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    proc.stdout.close()  # the reader leaves before the first byte is written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141
    assert "Traceback" not in err and "Broken pipe" not in err and "Exception ignored" not in err


# --------------------------------------------------------------------------- tune --write
@pytest.mark.parametrize("controller", ["sdc", "ctc"])
def test_tune_fragment_round_trip(controller, tmp_path):
    """The fragment of a (synthetic) tune result is read back bit for bit through --set and a scenario file."""
    from slungload.analysis.tune import SECTION, TUNED_FIELDS, fragment_settings, gains_fragment

    sc = load_scenario("tc1")
    if controller == "sdc":
        gains = dataclasses.replace(sc.sdc, k_p=(2.3109636976874723, 2.4, 6.880000000000001),
                                    k_d=(4.250566595536244, 2.42, 4.4), k_swing=-1.6332187433058838,
                                    k_swing_p=1.0 / 3.0)
    else:
        gains = dataclasses.replace(sc.gains, k_delta=(22.33, 28.8217, 28.8217), k_sigma=(0.1, 1.0 / 7.0, 2e-5))
    text = gains_fragment(controller, gains, "a test")
    sec = SECTION[controller]
    assert set(tomllib.loads(text)) == {sec}
    via_set = load_scenario("tc1", **fragment_settings(text))  # what --set KEY=VALUE ... gives
    # a scenario file: tc1.toml with the fragment's table in place of its own (tc1 has [gains], no [sdc])
    lines, keep, skip = _tc1_path().read_text().splitlines(), [], False
    for ln in lines:
        if ln.startswith("["):
            skip = ln.split("]")[0] == f"[{sec}"
        if not skip:
            keep.append(ln)
    path = tmp_path / "tuned.toml"
    path.write_text("\n".join(keep) + "\n" + text)
    via_file = load_scenario(path)
    for sc2 in (via_set, via_file):
        got = getattr(sc2, sec)
        for f in TUNED_FIELDS[controller]:
            np.testing.assert_array_equal(np.asarray(getattr(got, f)), np.asarray(getattr(gains, f)), err_msg=f)
    # the --set line in the header is accepted by the CLI's own parser
    line = next(ln for ln in text.splitlines() if ln.startswith("#   --set"))
    args = build_parser().parse_args(["geometry", "tc1"] + line.lstrip("# ").split())
    assert dict(args.set) == fragment_settings(text)


def _tc1_path() -> Path:
    import slungload.scenario

    return Path(slungload.scenario.__file__).parent / "data" / "tc1.toml"


# --------------------------------------------------------------------------- campaign figures (item 10)
def test_campaign_axes_take_the_scenario_fields_units():
    """The units come from the field comments of scenario/spec.py and gains.py (one source)."""
    from slungload.campaign.summary import _param_label, field_unit

    assert field_unit("payload.mass") == "kg" and field_unit("cable.stiffness") == "N/m"
    assert field_unit("gains.kz_scale") == "-" and field_unit("initial.load_offset[1]") == "m"
    assert field_unit("vehicle.inertia_diag") == "kg m^2"  # not the '[J11, J22, J33]' before it
    assert field_unit("model") is None and _param_label("payload.mass") == "payload.mass [kg]"


def test_kernel_cache_key_ignores_modules_that_only_mention_njit():
    from slungload.kernel_cache import defines_kernels

    assert defines_kernels(b"from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x\n")
    assert defines_kernels(b"_h = njit(cache=True, inline='always')(h)\n")
    assert not defines_kernels(b'"""The hash covers the files that define kernels (``njit``)."""\n')
    src = Path(__import__("slungload.kernel_cache").kernel_cache.__file__).read_bytes()
    assert not defines_kernels(src)  # editing the cache's own module recompiles nothing
