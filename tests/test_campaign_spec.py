"""Campaign files, their validation, and the expansion into runs and seeds (no simulation here)."""
import copy
import zlib
from pathlib import Path

import numpy as np
import pytest

from slungload.campaign import CampaignError, expand, load_campaign, parse_campaign, sample_seed
from slungload.campaign.execute import flat_params, run_scenario
from slungload.campaign.plan import parameter_rng

BASE = {
    "name": "t",
    "scenario": "tc1",
    "controllers": ["ctc", "vc"],
    "samples": 5,
    "seed": 11,
    "overrides": {"model": "pointmass", "sim": {"t_final": 2.0}},
    "vary": {
        "gains.kz_scale": {"uniform": [0.8, 1.2]},
        "payload": {"mass": {"scale_uniform": [0.8, 1.2]}},  # TOML's bare dotted key nests
    },
}


def campaign(**changes):
    data = copy.deepcopy(BASE)
    for k, v in changes.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v
    return data


def test_shipped_tc1_robustness_file():
    spec = load_campaign(Path(__file__).parents[1] / "campaigns" / "tc1-robustness.toml")
    assert spec.controllers == ("vc", "ctc", "sdc")  # the controllers that fly, the VC the baseline
    assert spec.n_runs == len(expand(spec)) == 40 * 3
    assert spec.overrides["reference.kind"] == "quintic" == spec.base.reference.kind  # one reference for all
    runs = expand(spec)
    kz = np.array([r.params["gains.kz_scale"] for r in runs])
    mass = np.array([r.params["payload.mass"] for r in runs])
    assert kz.min() >= 0.8 and kz.max() <= 1.2
    assert mass.min() >= 80.0 and mass.max() <= 120.0  # tc1's 100 kg times U(0.8, 1.2)


# --------------------------------------------------------------------------- refusals
BAD = [
    (dict(colour="red"), "colour", "unknown key"),
    (dict(scenario=None), "scenario", "missing"),
    (dict(scenario="tc9"), "scenario", "not a file and not a shipped scenario"),
    (dict(controllers=["ctc", "pid"]), "controllers[1]", "must be one of"),
    (dict(controllers=["ctc", "ctc"]), "controllers[1]", "listed twice"),
    (dict(overrides={"cable": {"length": -1.0}}), "overrides.cable.length", "must be positive"),
    (dict(overrides={"cable.lenght": 3.0}), "overrides.cable.lenght", "no such scenario field"),
    (dict(overrides={"controller": "vc"}), "overrides.controller", "controllers"),
    (dict(vary={"payload.mas": {"uniform": [1, 2]}}), "vary.payload.mas", "no such scenario field"),
    (dict(vary={"payload": {"mass": {"uniform": [120, 80]}}}), "vary.payload.mass.uniform", "lo must not exceed hi"),
    (dict(vary={"payload.mass": {"normal": [100, -5]}}), "vary.payload.mass.normal", "sigma must be non-negative"),
    (dict(vary={"payload.mass": {"uniform": [80, 120], "normal": [100, 5]}}), "vary.payload.mass", "exactly one"),
    (dict(vary={"payload.mass": {"uniform": [80, 120], "law": 1}}), "vary.payload.mass.law", "unknown key"),
    (dict(vary={"payload.mass": 100.0}), "vary.payload.mass", "expected a table"),
    (dict(vary={"wind.kind": {"scale_uniform": [0.8, 1.2]}}), "vary.wind.kind.scale_uniform", "numeric base"),
    (dict(vary={"cable.length": {"values": [6.0, -2.0]}}), "vary.cable.length.values[1]", "must be positive"),
    (dict(vary={"cable.length": {"linspace": [6.0, 8.0, 0]}}), "vary.cable.length.linspace[2]", ">= 1"),
    (dict(vary={"initial.load_offset[3]": {"uniform": [0, 1]}}), "vary.initial.load_offset[3]", "out of range"),
    (dict(vary={"gains.k_delta": {"uniform": [[0.1, 0.2], [0.3, 0.4]]}}), "vary.gains.k_delta.uniform[0]", "shape"),
    (dict(vary={"cable.length": {"values": [6.0, 8.0]}}, mode="monte_carlo"), "vary.cable.length", "needs 'grid'"),
    (dict(mode="grid", samples=None), "vary.gains.kz_scale", "needs 'monte_carlo'"),
    (dict(mode="sweep"), "mode", "expected 'grid'"),
    (dict(samples=None), "samples", "missing"),
    (dict(samples=0), "samples", ">= 1"),
    (dict(vary={"cable.length": {"values": [6.0]}}, samples=3, mode="grid"), "samples", "only used in monte_carlo"),
    (dict(seed=-1), "seed", ">= 0"),
    (dict(indicators=["t_m", "zeta_avg"]), "indicators[1]", "unknown indicator"),
    (dict(vary={"payload.mass": {"uniform": [80, 120]}}, overrides={"payload.mass": 90.0}),
     "vary.payload.mass", "also set in [overrides]"),
]


@pytest.mark.parametrize("changes,field,reason", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_campaign_is_refused_with_field_and_reason(changes, field, reason):
    with pytest.raises(CampaignError) as info:
        parse_campaign(campaign(**changes))
    assert info.value.field == field
    assert reason in info.value.reason
    assert field in str(info.value)


def test_bad_file_names_field_and_value(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('scenario = "tc1"\nsamples = 3\n[vary]\n"sensors.euler_noise_deg" = { loguniform = [0.0, 1.0] }\n')
    with pytest.raises(CampaignError, match=r"vary\.sensors\.euler_noise_deg\.loguniform = \[0\.0, 1\.0\]: "
                                            r"loguniform bounds must be positive"):
        load_campaign(f)
    f.write_text("scenario = [1\n")
    with pytest.raises(CampaignError, match="not valid TOML"):
        load_campaign(f)


def test_relative_scenario_path_is_relative_to_the_campaign_file(tmp_path):
    shipped = Path(__file__).parents[1] / "src" / "slungload" / "scenario" / "data" / "tc1.toml"
    (tmp_path / "sc").mkdir()
    (tmp_path / "sc" / "mine.toml").write_text(shipped.read_text().replace("mass = 100.0", "mass = 55.0"))
    (tmp_path / "c.toml").write_text('scenario = "sc/mine.toml"\n')
    spec = load_campaign(tmp_path / "c.toml")
    assert spec.base.payload.mass == 55.0
    assert spec.n_runs == 1 and spec.modes == ("grid",)


# --------------------------------------------------------------------------- seeds and draws
def test_expansion_is_deterministic_and_keyed():
    spec = parse_campaign(campaign())
    a, b = expand(spec), expand(parse_campaign(campaign()))
    assert a == b
    assert [r.run_id for r in a[:4]] == ["ctc-s0000", "vc-s0000", "ctc-s0001", "vc-s0001"]
    # both controllers fly sample k with the same draws and seed; samples differ from each other
    for k in range(spec.samples):
        ctc, vc = a[2 * k], a[2 * k + 1]
        assert ctc.params == vc.params and ctc.seed == vc.seed
    assert len({r.seed for r in a}) == spec.samples
    # run k's seed is SeedSequence(seed).spawn(k + 1)[k]'s first child, whatever else happens
    for r in a:
        child = np.random.SeedSequence(11).spawn(r.sample + 1)[r.sample].spawn(1)[0]
        assert r.seed == int(child.generate_state(1, np.uint64)[0] >> np.uint64(12)) == sample_seed(11, r.sample)
        assert a[r.index] is r


def test_draws_do_not_depend_on_sample_count_or_other_fields():
    small = expand(parse_campaign(campaign(samples=3)))
    data = campaign(samples=8)
    data["vary"]["cable.damping"] = {"normal": [215.0, 10.0]}
    large = expand(parse_campaign(data))
    for s in small:
        l_ = next(r for r in large if r.run_id == s.run_id)
        assert l_.seed == s.seed
        assert l_.params["gains.kz_scale"] == s.params["gains.kz_scale"]
        assert l_.params["payload.mass"] == s.params["payload.mass"]
    assert expand(parse_campaign(campaign(seed=12)))[0].seed != small[0].seed


def test_random_laws_have_their_moments():
    n = 4000
    spec = parse_campaign({
        "scenario": "tc1", "samples": n, "seed": 3,
        "vary": {"gains.kz_scale": {"uniform": [0.8, 1.2]},
                 "payload.mass": {"scale_uniform": [0.8, 1.2]},
                 "cable.damping": {"normal": [215.0, 20.0]},
                 "link.delay": {"loguniform": [0.01, 0.1]},
                 "sim.seed": {"integers": [3, 5]},
                 "wind.turbulence": {"choice": ["light", "severe"]}},
    })
    runs = expand(spec)
    col = {p: np.array([r.params[p] for r in runs]) for p in runs[0].params}
    kz = col["gains.kz_scale"]
    assert kz.min() >= 0.8 and kz.max() <= 1.2
    assert abs(kz.mean() - 1.0) < 4 * (0.4 / np.sqrt(12)) / np.sqrt(n)
    assert abs(kz.std() - 0.4 / np.sqrt(12)) < 0.01
    ratio = col["payload.mass"] / 100.0
    assert ratio.min() >= 0.8 and ratio.max() <= 1.2 and abs(ratio.mean() - 1.0) < 0.01
    c = col["cable.damping"]
    assert abs(c.mean() - 215.0) < 4 * 20.0 / np.sqrt(n) and abs(c.std() - 20.0) < 1.0
    ld = np.log(col["link.delay"])
    assert ld.min() >= np.log(0.01) and ld.max() <= np.log(0.1)
    assert abs(ld.mean() - 0.5 * (np.log(0.01) + np.log(0.1))) < 0.05
    assert set(col["sim.seed"]) == {3, 4, 5}  # inclusive bounds
    assert [r.seed for r in runs] == list(col["sim.seed"])  # a varied sim.seed is the run's seed
    assert set(col["wind.turbulence"]) == {"light", "severe"}
    # two fields never share a stream: their draws are uncorrelated
    assert abs(np.corrcoef(kz, ratio)[0, 1]) < 4 / np.sqrt(n)


def test_grid_is_the_cartesian_product():
    spec = parse_campaign({
        "scenario": "tc1", "controllers": ["ctc", "vc"],
        "vary": {"cable.length": {"linspace": [8.0, 12.0, 3]},
                 "payload.mass": {"scale_values": [0.8, 1.2]},
                 "initial.load_offset[1]": {"values": [-0.5, 0.5]}},
    })
    runs = expand(spec)
    assert spec.modes == ("grid",) and spec.n_runs == len(runs) == 3 * 2 * 2 * 2
    combos = {(r.params["cable.length"], r.params["payload.mass"], r.params["initial.load_offset[1]"], r.controller)
              for r in runs}
    assert combos == {(L, m, y, c) for L in (8.0, 10.0, 12.0) for m in (80.0, 120.0) for y in (-0.5, 0.5)
                      for c in ("ctc", "vc")}
    assert runs[0].run_id == "ctc-g000" and len({r.seed for r in runs}) == 1  # same noise at every point


def test_grid_and_monte_carlo_together():
    spec = parse_campaign(campaign(vary={"gains.kz_scale": {"values": [0.8, 1.0, 1.2]},
                                         "payload.mass": {"normal": [100.0, 5.0]}},
                                   controllers=["ctc"], samples=4))
    runs = expand(spec)
    assert spec.modes == ("grid", "monte_carlo") and len(runs) == 12
    assert runs[5].run_id == "ctc-g001-s0001"
    # sample k carries the same draw and seed at every grid point (common random numbers)
    for k in range(4):
        same = [r for r in runs if r.sample == k]
        assert len({r.params["payload.mass"] for r in same}) == 1 and len({r.seed for r in same}) == 1


def test_vector_fields_and_components():
    spec = parse_campaign({"scenario": "tc1", "samples": 3,
                           "vary": {"initial.load_offset[2]": {"uniform": [-0.2, 0.2]},
                                    "gains.k_eps": {"uniform": [[2.0, 2.1, 2.2], [2.5, 2.6, 2.7]]}}})
    r = expand(spec)[1]
    sc = run_scenario(spec.base, r)
    np.testing.assert_array_equal(sc.initial.load_offset, [0.0, 0.0, r.params["initial.load_offset[2]"]])
    assert np.all(sc.gains.k_eps >= [2.0, 2.1, 2.2]) and np.all(sc.gains.k_eps <= [2.5, 2.6, 2.7])
    # regression: 63-bit seeds were rounded by the scenario's float validation; seeds are 52-bit
    assert sc.sim.seed == r.seed and sc.controller == r.controller and sc.model == "hifi"
    flat = flat_params(r.params)
    assert list(flat) == ["initial.load_offset[2]", "gains.k_eps[0]", "gains.k_eps[1]", "gains.k_eps[2]"]


def test_spec_hash_follows_what_decides_the_runs():
    h = parse_campaign(campaign()).spec_hash
    assert parse_campaign(campaign(name="other", description="words")).spec_hash == h
    assert parse_campaign(campaign(samples=6)).spec_hash != h
    assert parse_campaign(campaign(seed=12)).spec_hash != h
    assert parse_campaign(campaign(overrides={"model": "pointmass", "sim.t_final": 3.0})).spec_hash != h
    assert parse_campaign(campaign(indicators=["t_m"])).spec_hash != h


def test_parameter_streams_are_the_documented_ones():
    data = campaign()
    data["vary"]["cable.damping"] = {"normal": [215.0, 10.0]}
    runs = expand(parse_campaign(data))
    for r in runs:
        k = r.sample
        assert r.params["gains.kz_scale"] == parameter_rng(11, k, "gains.kz_scale").uniform(0.8, 1.2)
        assert r.params["payload.mass"] == 100.0 * parameter_rng(11, k, "payload.mass").uniform(0.8, 1.2)
        assert r.params["cable.damping"] == parameter_rng(11, k, "cable.damping").normal(215.0, 10.0)
    # and parameter_rng is the documented SeedSequence(seed, spawn_key=(k, 1, crc32(path)))
    ss = np.random.SeedSequence(11, spawn_key=(3, 1, zlib.crc32(b"cable.damping")))
    assert parameter_rng(11, 3, "cable.damping").random() == np.random.Generator(np.random.PCG64(ss)).random()
