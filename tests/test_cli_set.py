"""--set on every scenario command, run --out's Parquet + JSON, --version."""
import json

import numpy as np
import pandas as pd
import pytest

from slungload import load_scenario
from slungload.argtypes import scenario_setting
from slungload.cli import main


@pytest.mark.parametrize("text, key, value", [
    ("payload.mass=120", "payload.mass", 120),
    ("payload.mass=120.5", "payload.mass", 120.5),
    ("formation.a=[0.0, 12.0, 0.0]", "formation.a", [0.0, 12.0, 0.0]),
    ("drag=false", "drag", False),
    ('reference.kind="quintic"', "reference.kind", "quintic"),
    ("reference.kind=quintic", "reference.kind", "quintic"),  # a bare word is a string
    (" sim.seed = 7 ", "sim.seed", 7),
])
def test_set_values_are_toml(text, key, value):
    assert scenario_setting(text) == (key, value)


@pytest.mark.parametrize("text", ["payload.mass", "=3", "payload..mass=3", ".mass=3"])
def test_set_refuses_what_is_not_a_dotted_key(text, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["geometry", "tc1", "--set", text])
    assert exc.value.code == 2 and "--set" in capsys.readouterr().err


def test_set_changes_the_scenario_like_the_api(capsys):
    assert main(["geometry", "tc1", "--set", "payload.mass=120", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    from slungload.model.geometry import trim_for

    want = trim_for(load_scenario("tc1", **{"payload.mass": 120.0}))
    assert np.allclose(got["u_bar"], want.u_bar, rtol=1e-12, atol=0)
    # a bad key or value is refused like a bad file: exit 2, the field named
    assert main(["geometry", "tc1", "--set", "payload.mas=1"]) == 2
    assert "payload.mas" in capsys.readouterr().err


def test_run_out_writes_parquet_and_a_strict_json_summary(tmp_path, capsys):
    code = main(["run", "tc1", "--model", "pointmass", "--set", "reference.kind=quintic", "--set", "sim.t_final=1.0",
                 "--seed", "3", "--out", str(tmp_path), "--json", "--record-rate", "50"])
    assert code == 0
    printed = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    stem = "tc1-pointmass-ctc-quintic-seed3"
    df = pd.read_parquet(tmp_path / f"{stem}.parquet")
    side = json.loads((tmp_path / f"{stem}.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    assert side["indicators"] == printed["indicators"] and side["reference"] == "quintic" and side["seed"] == 3
    assert side["scenario_spec"]["sim"]["t_final"] == 1.0
    # 50 Hz of a 200 Hz plant: every 4th step, 0 ... 1 s
    assert np.allclose(np.diff(df.index.to_numpy()), 0.02) and df.index[-1] == pytest.approx(1.0)
    assert not (tmp_path / f"{stem}.csv").exists()
    # the same scenario through the API gives the same samples
    from slungload.sim import run

    sc = load_scenario("tc1", model="pointmass", **{"reference.kind": "quintic", "sim.t_final": 1.0,
                                                   "sim.seed": 3, "sim.record_every": 4})
    assert np.array_equal(df["r_load_x"].to_numpy(), run(sc).r_load[:, 0])


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    from slungload import __version__

    assert capsys.readouterr().out.strip() == f"slungload {__version__}"


def test_run_reference_choices_are_the_specs_kinds(capsys):
    """`run --reference` offers exactly the kinds ReferenceSpec accepts (one list), and refuses others."""
    import argparse

    from slungload.cli import build_parser
    from slungload.scenario.spec import REFERENCE_KINDS, ReferenceSpec

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    ref = next(a for a in sub.choices["run"]._actions if a.dest == "reference")
    assert tuple(ref.choices) == REFERENCE_KINDS
    for kind in REFERENCE_KINDS:
        assert ReferenceSpec(kind=kind).kind == kind
    with pytest.raises(SystemExit) as exc:
        main(["run", "tc1", "--reference", "no-such-kind"])
    assert exc.value.code == 2 and "swing-limited" in capsys.readouterr().err
