"""Issue 13, reliability: each numbered finding reproduced and held fixed (test names say which),
then the property-based tests (any TOML, any override, strict --json) and the fault-injection
test (a campaign's parent SIGKILLed at random moments, resumed: exactly the rows of an
uninterrupted campaign, no orphan process).
"""
import errno
import json
import math
import multiprocessing
import os
import random
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from slungload import load_scenario
from slungload.campaign import RunOutcome, parse_campaign, run_campaign
from slungload.campaign.execute import INVALID
from slungload.campaign.spec import CampaignError, load_campaign
from slungload.campaign.store import ResultStore, StoreWriteError
from slungload.cli import main as cli_main
from slungload.scenario.spec import ScenarioError
from slungload.sim import run as sim_run
from slungload.sim.result import GROUND_ENVELOPE, EndReason, ResultBuilder, ground_end

SRC = str(Path(__file__).resolve().parents[1] / "src")
FAST = {"mp_context": "fork"} if "fork" in multiprocessing.get_all_start_methods() else {}
PM = {"model": "pointmass", "sim.t_final": 0.3, "reference.t_start": 0.1}  # a flight of milliseconds


def quick_runner(scenario) -> RunOutcome:
    """No flight: a row from the scenario's values (module level: picklable)."""
    return RunOutcome({"t_m": float(scenario.payload.mass), "zeta_max": float(scenario.gains.kz_scale)}, "time_up", "")


def campaign(samples: int, **extra) -> dict:
    return {"name": "rel", "scenario": "tc1", "controllers": ["ctc"], "samples": samples, "seed": 3,
            "indicators": ["t_m", "zeta_max"], "overrides": dict(PM),
            "vary": {"payload.mass": {"scale_uniform": [0.9, 1.1]}}, **extra}


def fly(spec, out, **kw):
    return run_campaign(spec, out, **{"runner": quick_runner, "progress": False, "plots": False, "workers": 1,
                                      **FAST, **kw})


def strict_loads(text: str):
    def refuse(token):
        raise ValueError(f"not JSON: {token}")
    return json.loads(text, parse_constant=refuse)


# --------------------------------------------------------------------------- 1: data loss, writes outside --out
def test_issue13_1_campaign_without_campaign_json_keeps_rows_of_another_spec(tmp_path):
    """`campaign big --out o; rm o/campaign.json; campaign mid --out o` turned 32 rows into 20."""
    out = tmp_path / "o"
    fly(parse_campaign(campaign(32)), out)
    (out / "campaign.json").unlink()
    with pytest.raises(CampaignError, match="holds 32 rows of a different campaign spec"):
        fly(parse_campaign(campaign(20, seed=4)), out)
    assert len(pd.read_parquet(out / "results.parquet")) == 32
    again = fly(parse_campaign(campaign(32)), out)  # the same spec resumes: nothing to fly
    assert len(again.table) == 32 and again.n_executed == 0


def test_issue13_1_campaign_named_dotdot_is_refused():
    """A campaign named '..' wrote into ./out, replacing reproduce's summary.md and summary.csv."""
    for bad in ("..", ".", ".hidden", "a/b", ""):
        with pytest.raises(CampaignError, match="^name = "):
            parse_campaign(campaign(2, name=bad))


def test_issue13_1_non_campaign_folder_is_refused_unless_forced(tmp_path):
    """A non-empty folder that is not a campaign was written into without a word."""
    (tmp_path / "mine.txt").write_text("precious")
    with pytest.raises(CampaignError, match="not a campaign folder"):
        fly(parse_campaign(campaign(2)), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]
    assert len(fly(parse_campaign(campaign(2)), tmp_path, force=True).table) == 2
    assert (tmp_path / "mine.txt").read_text() == "precious"


def test_issue13_1_consolidation_never_drops_rows_it_did_not_write(tmp_path):
    """The store's last lock: rows of another hash that reach consolidate are kept."""
    spec_a, spec_b = parse_campaign(campaign(3)), parse_campaign(campaign(3, seed=9))
    fly(spec_a, tmp_path)
    foreign = pd.read_parquet(tmp_path / "results.parquet").assign(spec_hash=spec_b.spec_hash)
    with ResultStore(tmp_path, spec_a) as store:
        pass
    foreign.to_parquet(store.parts / "part-000009.parquet")  # as if planted after open()
    table = store.consolidate()
    assert len(table) == 3 and len(pd.read_parquet(tmp_path / "results.parquet")) == 6


# --------------------------------------------------------------------------- 2: scenario name escapes --out
@pytest.mark.parametrize("name", ["../../escaped", "/tmp/abs", "a/b", "..", ".", "x\0y", ""])
def test_issue13_2_scenario_name_cannot_leave_out(name, tmp_path, capsys):
    with pytest.raises(ScenarioError, match="^name = "):
        load_scenario("tc1", name=name)
    toml = (Path(SRC) / "slungload/scenario/data/tc1.toml").read_text()
    toml = toml.replace('name = "tc1"', f"name = {json.dumps(name)}")
    f = tmp_path / "f.toml"
    f.write_text(toml)
    assert cli_main(["run", str(f), "--model", "pointmass", "--t-final", "0.1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "name = " in err and "flying" not in err  # refused before the flight
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.toml"]


# --------------------------------------------------------------------------- 3: one bad draw
def test_issue13_3_bad_choice_is_refused_before_any_run():
    """choice = ["step", 3] gave ArrowInvalid and an empty results/."""
    spec = campaign(4, vary={"reference.kind": {"choice": ["step", 3]}})
    with pytest.raises(CampaignError, match=r"vary.reference.kind.choice\[1\] = 3"):
        parse_campaign(spec)


def test_issue13_3_mixed_type_column_is_stored(tmp_path):
    """Values of two kinds in one column (both valid) are stored, as text, with every row."""
    spec = parse_campaign(campaign(6, vary={"description": {"choice": ["step", 3]}}))
    out = fly(spec, tmp_path)
    assert len(out.table) == 6 and set(out.table["description"]) <= {"step", "3"}


def test_issue13_3_a_refused_draw_is_recorded_and_the_campaign_goes_on(tmp_path):
    spec = parse_campaign(campaign(12, vary={"payload.mass": {"normal": [100.0, 150.0]}}))
    out = fly(spec, tmp_path)
    bad = out.table[out.table["end_reason"] == INVALID]
    assert len(out.table) == 12 and 0 < len(bad) < 12
    assert all("payload.mass" in m for m in bad["message"])


# --------------------------------------------------------------------------- 4, 9: typed ends, the log kept
@pytest.mark.parametrize("model", ["pointmass", "hifi"])
def test_issue13_4_divergence_ends_diverged_in_both_engines(model):
    """gains.kz_scale = 1e308 raised ValueError (ThrustSetpoint.force ...) from fast.py."""
    sc = load_scenario("tc1", **{"gains.kz_scale": 1e308, "sim.t_final": 0.2, "model": model})
    with np.errstate(all="ignore"):
        fast, ref = sim_run(sc), sim_run(sc.replace(**{"sim.engine": "reference"}))
    for r in (fast, ref):
        assert r.end_reason is EndReason.DIVERGED and r.end_reason.failed
        assert r.to_dataframe().shape[0] == len(r.t)  # the log up to the end (issue 13.9: t = 0 too)
    assert fast.message == ref.message
    np.testing.assert_array_equal(fast.t, ref.t)


def test_issue13_4_a_body_far_below_ground_is_divergence_not_a_crash():
    """Blown-up states ended 'crashed' at z = 4e13 m."""
    assert ground_end(1.0, 0.3)[0] is EndReason.CRASHED
    reason, msg = ground_end(1.0, 4e13)
    assert reason is EndReason.DIVERGED and f"{GROUND_ENVELOPE:g} m" in msg


def test_issue13_4_payload_the_team_cannot_lift_is_refused_naming_the_limit():
    """payload.mass = 1e5 gave a brentq NaN error."""
    with pytest.raises(ScenarioError, match=r"payload.mass = 100000.0: the team cannot lift it.*heaviest payload"):
        load_scenario("tc1", **{"payload.mass": 1e5})
    with pytest.raises(ScenarioError, match="vehicle.mass = 1e\\+308: a vehicle cannot lift itself"):
        load_scenario("tc1", **{"vehicle.mass": 1e308})


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_issue13_4_no_hover_ends_cannot_hover(engine):
    """A team that can lift the load at sea level but not at 9 km: a typed end, not an exception."""
    sc = load_scenario("tc1", **{"atmosphere.field_elevation": 9000.0, "payload.mass": 400.0, "sim.t_final": 0.2,
                                 "sim.engine": engine})
    r = sim_run(sc)
    assert r.end_reason is EndReason.CANNOT_HOVER and r.end_reason.failed and "cannot hover" in r.message
    assert r.to_dataframe().shape == (0, r.to_dataframe().shape[1])


def test_issue13_9_empty_result_makes_a_dataframe():
    """Result.to_dataframe() raised IndexError on a run that ended at t = 0."""
    sc = load_scenario("tc1", model="pointmass")
    df = ResultBuilder(sc).build(EndReason.DIVERGED, "at once").to_dataframe()
    assert len(df) == 0 and {"r1_x", "r2_z", "tension_2", "u_cmd1_x"} <= set(df.columns)


# --------------------------------------------------------------------------- 5, 8: bounds and parsing
@pytest.mark.parametrize("t_final, reason", [("0", "must be positive"), ("1e308", "plant steps exceeds"),
                                             ("1e7", "plant steps exceeds"), ("1e6", "memory limit")])
def test_issue13_5_t_final_is_checked_not_ignored(t_final, reason, capsys):
    """--t-final 0 was ignored (60 s flown), 1e308 raised OverflowError, 1e7 a 89 GiB MemoryError."""
    assert cli_main(["run", "tc1", "--model", "pointmass", "--t-final", t_final]) == 2
    assert reason in capsys.readouterr().err


def test_issue13_5_huge_campaign_is_refused_before_expansion(tmp_path, capsys):
    """samples = 300000000 hung even --dry-run."""
    t0 = time.monotonic()
    with pytest.raises(CampaignError, match="exceeds the limit"):
        parse_campaign(campaign(300_000_000))
    with pytest.raises(CampaignError, match="exceeds the limit"):
        parse_campaign(campaign(10, vary={"gains.kz_scale": {"linspace": [0.5, 1.5, 10**9]}}))
    assert time.monotonic() - t0 < 30


@pytest.mark.parametrize("text, reason", [
    (b'name = "tc1\xff"\n', "not UTF-8"),
    (b"a = " + b"[" * 500 + b"]" * 500 + b"\n", "nested too deeply"),
    (b"name = 1" + b"0" * 5000 + b"\n", "not usable TOML"),
])
def test_issue13_8_unparsable_files_are_scenario_errors(text, reason, tmp_path):
    f = tmp_path / "s.toml"
    f.write_bytes(text)
    with pytest.raises(ScenarioError, match=reason):
        load_scenario(f)
    c = tmp_path / "c.toml"
    c.write_bytes(text)
    with pytest.raises(CampaignError, match=reason):
        load_campaign(c)


@pytest.mark.parametrize("changes, field", [
    ({"payload.mass.x": 1}, "payload.mass.x"),
    ({"payload.mass": 10**400}, "payload.mass"),
    ({"cable.length": 1e308}, "cable.length"),
    ({"cable.stiffness": 1e308}, "cable.stiffness"),
    ({"cable.stiffness": 1e-300}, "cable.stiffness"),
    ({"payload.mass": 1e-300}, "cable.stiffness"),  # the load's cable mode: named with the masses
])
def test_issue13_8_implausible_values_are_refused_naming_the_field(changes, field):
    """1e308 cable length or stiffness, 1e-300 stiffness or payload failed later (LinAlgError, ...)."""
    with pytest.raises(ScenarioError) as exc:
        load_scenario("tc1", **changes)
    assert exc.value.field == field


def test_issue13_8_bounds_accept_the_shipped_scenarios_with_margin():
    """The plausibility bounds are physical limits, far from the paper's values (Table 1)."""
    for name in ("tc1", "tc2"):
        sc = load_scenario(name)
        sc.replace(**{"payload.mass": 4 * sc.payload.mass, "cable.stiffness": 10 * sc.cable.stiffness})


# --------------------------------------------------------------------------- 7: I/O
@pytest.mark.parametrize("command", [["run", "tc1", "--model", "pointmass", "--t-final", "0.1"], ["campaign"]])
def test_issue13_7_out_naming_a_file_is_refused_before_the_flight(command, tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("keep")
    if command == ["campaign"]:
        c = tmp_path / "c.toml"
        c.write_text('scenario = "tc1"\nsamples = 1\n[overrides]\nmodel = "pointmass"\n"sim.t_final" = 0.1\n')
        command = ["campaign", str(c)]
    assert cli_main(command + ["--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err and "flying" not in err and f.read_text() == "keep"


def test_issue13_7_corrupt_store_files_are_moved_aside_not_fatal(tmp_path, capsys):
    """A corrupt results.parquet or campaign.json was a traceback until the user deleted a file."""
    spec = parse_campaign(campaign(4))
    fly(spec, tmp_path)
    (tmp_path / "results.parquet").write_bytes(b"PAR1 garbage")
    (tmp_path / "campaign.json").write_text("{not json")
    out = fly(spec, tmp_path)
    assert len(out.table) == 4 and out.n_executed == 4
    assert (tmp_path / "results.parquet.corrupt-1").read_bytes() == b"PAR1 garbage"  # kept, never deleted
    assert (tmp_path / "campaign.json.corrupt-1").exists()
    assert "moved aside" in capsys.readouterr().err


def test_issue13_7_disk_full_keeps_what_was_stored_and_leaves_no_tmp(tmp_path, monkeypatch):
    spec = parse_campaign(campaign(4))
    fly(spec, tmp_path)
    before = pd.read_parquet(tmp_path / "results.parquet")
    real = pd.DataFrame.to_parquet

    def full(self, path, *a, **k):
        Path(path).write_bytes(b"half")  # a write cut short
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pd.DataFrame, "to_parquet", full)
    with pytest.raises(StoreWriteError, match="No space left on device"):
        fly(parse_campaign(campaign(6)), tmp_path / "other")
    monkeypatch.setattr(pd.DataFrame, "to_parquet", real)
    assert not list((tmp_path / "other").rglob("*.tmp"))
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "results.parquet"), before)


def test_issue13_7_scheduler_is_checked_before_any_work(tmp_path, capsys):
    c = tmp_path / "c.toml"
    c.write_text('scenario = "tc1"\nsamples = 1\n[overrides]\nmodel = "pointmass"\n')
    t0 = time.monotonic()
    assert cli_main(["campaign", str(c), "--out", str(tmp_path / "o"), "--scheduler", "tcp://no such host"]) == 2
    assert "expected an address like tcp://" in capsys.readouterr().err and time.monotonic() - t0 < 20


# --------------------------------------------------------------------------- 10: strict JSON, seeds, geometry
def test_issue13_10_run_json_is_strict(capsys):
    """run --json printed bare NaN."""
    assert cli_main(["run", "tc1", "--model", "pointmass", "--t-final", "0.2", "--json"]) == 0
    doc = strict_loads(capsys.readouterr().out)
    assert doc["end_reason"] == "time_up" and None in doc["indicators"].values()


def test_issue13_10_seed_above_2_53_is_refused(capsys):
    """Seeds above 2**53 were silently rounded (through float)."""
    load_scenario("tc1", **{"sim.seed": 2**53})
    with pytest.raises(ScenarioError, match="sim.seed = 9007199254740993: must be at most 2\\*\\*53"):
        load_scenario("tc1", **{"sim.seed": 2**53 + 1})
    assert cli_main(["run", "tc1", "--seed", str(2**64)]) == 2


def test_issue13_10_geometry_refuses_a_vehicle_it_cannot_trim(capsys):
    """geometry printed nan/inf trims with exit 0 for a 1e308 vehicle mass."""
    assert cli_main(["geometry", "tc1", "--json"]) == 0
    strict_loads(capsys.readouterr().out)
    f = Path(SRC) / "slungload/scenario/data/tc1.toml"
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "heavy.toml"
        p.write_text(f.read_text().replace("mass = 70.0", "mass = 1e308", 1))
        assert cli_main(["geometry", str(p)]) == 2
    assert "vehicle.mass = 1e+308" in capsys.readouterr().err


# --------------------------------------------------------------------------- property-based
KNOWN = load_scenario("tc1").to_dict()
PATHS = ([f"{sec}.{k}" for sec, v in KNOWN.items() if isinstance(v, dict) for k in v]
         + [k for k, v in KNOWN.items() if not isinstance(v, dict)])
LEAF = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -0.0, 1e308, -1e308, 1e-300, 5e-324]),
    st.text(max_size=12), st.sampled_from(["step", "ctc", "hifi", "pointmass", "../x", "tc1", "none"]),
)
VALUE = st.recursive(LEAF, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                    st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                     max_leaves=12)


def _toml_key(k: str) -> str:
    return json.dumps(k, ensure_ascii=False)  # a TOML basic string (a bad escape is the parser's to refuse)


def _toml_value(v) -> str:
    if v is None:
        return '""'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"


def _toml(doc: dict) -> str:
    top = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    tables = [f"[{_toml_key(k)}]\n" + "\n".join(f"{_toml_key(a)} = {_toml_value(b)}" for a, b in v.items())
              for k, v in doc.items() if isinstance(v, dict)]
    return "\n".join(top) + "\n" + "\n\n".join(tables) + "\n"


@st.composite
def fuzzed_toml(draw) -> bytes:
    """tc1 with random keys deleted, replaced or added (any type, magnitude, nesting), then
    encoded in a random encoding, sometimes cut short or with bytes flipped."""
    doc = json.loads(json.dumps(KNOWN))
    for _ in range(draw(st.integers(1, 6))):
        path = draw(st.one_of(st.sampled_from(PATHS), st.text(min_size=1, max_size=10)))
        sec, _, key = path.partition(".")
        action = draw(st.sampled_from(["set", "set", "delete", "section"]))
        if action == "delete":
            (doc.get(sec, {}) if key and isinstance(doc.get(sec), dict) else doc).pop(key or sec, None)
        elif action == "section":
            doc[sec] = draw(VALUE)
        elif key and isinstance(doc.get(sec), dict):
            doc[sec][key] = draw(VALUE)
        else:
            doc[path] = draw(VALUE)
    text = _toml(doc)
    raw = text.encode(draw(st.sampled_from(["utf-8", "utf-8", "utf-16", "latin-1", "utf-8-sig"])), "replace")
    cut = draw(st.one_of(st.none(), st.integers(0, len(raw))))
    if cut is not None:
        raw = raw[:cut]
    if draw(st.booleans()):
        i = draw(st.integers(0, max(0, len(raw) - 1)))
        raw = raw[:i] + bytes([draw(st.integers(0, 255))]) + raw[i + 1:]
    return raw


FUZZ_EXAMPLES = 200


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(raw=fuzzed_toml())
def test_any_toml_loads_or_raises_scenario_error(raw, tmp_path_factory):
    f = tmp_path_factory.mktemp("fuzz") / "s.toml"
    f.write_bytes(raw)
    try:
        sc = load_scenario(f)
    except ScenarioError:
        return
    assert sc.sim.t_final > 0 and np.isfinite(sc.payload.mass)


@settings(max_examples=FUZZ_EXAMPLES, deadline=None)
@given(changes=st.dictionaries(st.one_of(st.sampled_from(PATHS), st.sampled_from([p + ".x" for p in PATHS]),
                                         st.text(max_size=12)), VALUE, min_size=1, max_size=3))
@example(changes={"formation.a": [None, []]})  # ragged values: found by this test on CI
@example(changes={"formation.offsets": [[1, 2], [3]]})
@example(changes={"initial.r_vehicles": [[0, 0, -5], [1]]})
@example(changes={"vehicle.inertia_diag": [1e308, 1e308, 1.7e308]})  # overflowed numpy in the check once
def test_any_override_loads_or_raises_scenario_error(changes):
    try:
        load_scenario("tc1", **changes)
    except ScenarioError:
        pass



@pytest.mark.parametrize("diag, ok", [([1e308, 1e308, 1.7e308], True), ([1e300, 1.0, 1.0], False),
                                      ([1e-12, 1e-12, 1.5e-12], True), ([1e-12, 1e-12, 2.5e-12], False)])
def test_inertia_checks_hold_at_any_scale_without_numpy_warnings(diag, ok):
    # the triangle and definiteness checks are scale-free: judged on J scaled to order one
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            load_scenario("tc1", **{"vehicle.inertia_diag": diag, "vehicle.inertia_products": [0.0, 0.0, 0.0]})
            accepted = True
        except ScenarioError as e:
            assert "inertia_diag" in str(e)
            accepted = False
    assert accepted is ok

JSON_EXAMPLES = 20


@settings(max_examples=JSON_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(t_final=st.sampled_from(["0.005", "0.05", "0.3", "1.0"]),
       kz=st.sampled_from([1.0, 0.01, 1e3, 1e300, 1e308]), mass=st.floats(20.0, 500.0),
       seed=st.integers(0, 2**53))
def test_run_json_always_parses_strictly(t_final, kz, mass, seed, capsys, tmp_path):
    doc = json.loads(json.dumps(KNOWN))
    doc["gains"]["kz_scale"], doc["payload"]["mass"] = kz, mass
    f = tmp_path / "j.toml"
    f.write_text(_toml(doc))
    capsys.readouterr()
    with np.errstate(all="ignore"):
        rc = cli_main(["run", str(f), "--model", "pointmass", "--t-final", t_final, "--seed", str(seed), "--json"])
    out = capsys.readouterr().out
    if rc == 2:  # refused before the flight (a bound): nothing on stdout
        assert out == ""
        return
    doc = strict_loads(out)
    assert rc in (0, 3) and doc["end_reason"] in {e.value for e in EndReason}


# --------------------------------------------------------------------------- 6: signals, orphans, fault injection
def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _alive(pids) -> set[int]:
    left = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            left.add(p)
    return left


def _wait_gone(pids, timeout=20.0) -> set[int]:
    t0 = time.monotonic()
    while _alive(pids) and time.monotonic() - t0 < timeout:
        time.sleep(0.2)
    return _alive(pids)


def _stored_rows(out: Path) -> int:
    """Rows on disk now (a part merged away between listing and reading: count again)."""
    for _ in range(20):
        files = ([out / "results.parquet"] if (out / "results.parquet").exists() else []) + sorted(
            (out / "results").glob("part-*.parquet"))
        try:
            return len(pd.concat([pd.read_parquet(f) for f in files]).drop_duplicates("run_id")) if files else 0
        except (OSError, ValueError):
            time.sleep(0.05)
    return 0


FI_CAMPAIGN = """name = "fi"
scenario = "tc1"
controllers = ["ctc"]
samples = 8
seed = 11
indicators = ["zeta_max", "E_kin_max"]
[overrides]
model = "pointmass"
"sim.t_final" = 40.0
"sim.engine" = "reference"
"reference.t_start" = 0.2
[vary]
payload.mass = { scale_uniform = [0.9, 1.1] }
"""
FI_RUNS = 8
FI_SIGNALS = (signal.SIGKILL, signal.SIGKILL, signal.SIGTERM, signal.SIGKILL)
VOLATILE = ["wall_time", "worker"]


def _campaign_proc(file: Path, out: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-m", "slungload", "campaign", str(file), "--out", str(out),
                             "--workers", "1", "--no-plots"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find child processes")
def test_fault_injection_killed_parent_resumes_to_the_uninterrupted_rows(tmp_path):
    """Issue 13.6: SIGKILL of the parent left the forkserver, workers and resource tracker running,
    and SIGTERM was not handled. Here the parent is killed at random moments (start-up, flights,
    the final write; SIGKILL, and once SIGTERM, which must end it cleanly with 143), resumed each
    time; the result equals an uninterrupted campaign, row for row, and no process outlives it."""
    f = tmp_path / "fi.toml"
    f.write_text(FI_CAMPAIGN)
    reference = run_campaign(load_campaign(f), tmp_path / "ref", progress=False, plots=False, workers=1, **FAST).table
    out = tmp_path / "out"
    rng = random.Random(1313)
    kills, stored = 0, []  # (exit code, rows on disk before the signal, after it)
    for attempt, sig in enumerate(FI_SIGNALS):
        started = time.time()
        p = _campaign_proc(f, out)
        if sig == signal.SIGTERM:  # once this process has opened the store (its handler is in place)
            meta = out / "campaign.json"
            while p.poll() is None and not (meta.exists() and meta.stat().st_mtime >= started - 1):
                time.sleep(0.05)
        if attempt == 0:  # during start-up: imports, the folder check, the pool starting
            time.sleep(rng.uniform(0.2, 3.0))
        else:  # while flying: once 1 or 2 more rows are on disk, plus a random delay
            target, t0 = min(_stored_rows(out) + rng.randint(1, 2), FI_RUNS - 1), time.monotonic()
            while _stored_rows(out) < target and p.poll() is None and time.monotonic() - t0 < 120:
                time.sleep(0.05)
            time.sleep(rng.uniform(0.0, 0.5))
        family, rows_before = _descendants(p.pid), _stored_rows(out)
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
        if sig == signal.SIGTERM:  # 0: it had just finished; -15: after its last word, the work all done
            assert p.returncode in (143, 0) or (p.returncode == -signal.SIGTERM and rows_before == FI_RUNS), err
            assert p.returncode != 143 or "terminated (SIGTERM)" in err
        kills += p.returncode in (-signal.SIGKILL, 143)
        assert not _wait_gone(family), f"orphans after signal {sig} ({attempt + 1})"
        stored.append((p.returncode, rows_before, _stored_rows(out)))
    p = _campaign_proc(f, out)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    got = pd.read_parquet(out / "results.parquet")
    print(f"fault injection: {kills} of {len(FI_SIGNALS)} signals hit a running campaign, rows stored after "
          f"each: {stored}, run wall time {reference['wall_time'].mean():.2f} s")
    assert kills >= 1 and len(got) == len(reference) == FI_RUNS, stored
    pd.testing.assert_frame_equal(got.drop(columns=VOLATILE), reference.drop(columns=VOLATILE))
