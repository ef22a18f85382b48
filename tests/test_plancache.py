"""The planners' disk cache (control/plancache.py): a plan computed once is read back, not
recomputed, by a process that has not seen it; a file that cannot be read is computed again;
SLUNGLOAD_PLAN_CACHE=off writes nothing; the key carries every input of the plan."""
import numpy as np
import pytest

from slungload.control import plancache


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setattr(plancache, "plan_dir", lambda: tmp_path / "plans")
    monkeypatch.setattr(plancache, "_MEMO", {})
    return tmp_path / "plans"


def test_a_plan_is_computed_once_and_read_back(cache, monkeypatch):
    calls = []

    def compute():
        calls.append(1)
        return {"T": 13.86, "w": np.arange(5.0)}

    a = plancache.memo("swing-optimal", (1.0, b"x"), compute)
    monkeypatch.setattr(plancache, "_MEMO", {})  # another process: only the disk is shared
    b = plancache.memo("swing-optimal", (1.0, b"x"), compute)
    assert calls == [1] and b["T"] == a["T"] and np.array_equal(b["w"], a["w"])
    assert len(list(cache.glob("swing-optimal-*.pkl"))) == 1 and not list(cache.glob("*.tmp"))
    plancache.memo("swing-optimal", (1.0 + 1e-12, b"x"), compute)  # any change of the inputs: another plan
    assert calls == [1, 1]


def test_an_unreadable_file_is_computed_again(cache, monkeypatch):
    plancache.memo("closed-loop-optimal", ("k",), lambda: 1.0)
    (path,) = cache.glob("*.pkl")
    path.write_bytes(b"not a pickle")
    monkeypatch.setattr(plancache, "_MEMO", {})
    assert plancache.memo("closed-loop-optimal", ("k",), lambda: 2.0) == 2.0


def test_off_keeps_plans_in_memory_only(tmp_path, monkeypatch):
    monkeypatch.setenv("SLUNGLOAD_PLAN_CACHE", "off")
    monkeypatch.setenv("SLUNGLOAD_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(plancache, "_MEMO", {})
    assert plancache.plan_dir() is None
    assert plancache.memo("swing-optimal", ("k",), lambda: 3.0) == 3.0
    assert not any(tmp_path.iterdir())
    monkeypatch.delenv("SLUNGLOAD_PLAN_CACHE")
    assert plancache.plan_dir().parent == tmp_path  # the kernels' cache root
    assert plancache.plan_dir().name == f"plans-{plancache.planner_source_hash()}"


def test_the_loop_key_carries_the_drag_model():
    """Two loops alike but for the drag model (which A does not see) plan differently with
    reference.plan_drag: their keys differ."""
    from slungload import load_scenario
    from slungload.analysis.reference_loop import linear_loop

    k1 = linear_loop(load_scenario("tc1"), "ctc").key
    k2 = linear_loop(load_scenario("tc1", **{"payload.drag_coefficient": 1.3}), "ctc").key
    assert k1[:4] == k2[:4] and k1 != k2


def test_old_plan_directories_are_pruned_as_the_kernels_are(tmp_path, monkeypatch):
    """A planner change starts a new plans-<hash> directory; the old ones go as the kernels' do:
    the newest KEEP stay, the rest once PRUNE_AGE_S untouched; the one in use is touched."""
    import os

    from slungload import kernel_cache as kc

    old = [tmp_path / f"plans-{k:016x}" for k in range(kc.KEEP + 2)]
    for k, d in enumerate(old):
        d.mkdir()
        t = 1e9 + k  # long ago, the later ones newer
        os.utime(d, (t, t))
    current = tmp_path / "plans-current"
    monkeypatch.setattr(plancache, "plan_dir", lambda: current)
    monkeypatch.setattr(plancache, "_MEMO", {})
    monkeypatch.setattr(plancache, "_TOUCHED", set())
    plancache.memo("swing-optimal", ("k",), lambda: 1.0)
    left = sorted(p.name for p in tmp_path.glob("plans-*"))
    assert left == sorted([current.name] + [d.name for d in old[-(kc.KEEP - 1):]])
