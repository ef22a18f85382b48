"""slungload plot / animate: run files, the plot set, the 3-D frames, the video and the viewer.

Geometry is checked against the recorded states (cable ends at the recorded hook and load
positions, body axes the quaternion's rotation of the body axes, an independent rotation
implementation); images are checked as images (decoded frames: count, size, change, and the
load drawn where its recorded position projects).
"""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from slungload.report import animate as A
from slungload.report import runplots as RP


@pytest.fixture(scope="module")
def short_run():
    """A 2 s hi-fi TC1 flight whose quintic move (from t = 0, over 1.5 s) swings the load.

    (It used to start at the scenario's t = 5 s, after the run: the load then moved only
    because the uncalibrated kT inner loop let the formation sink.)"""
    from slungload import load_scenario
    from slungload.sim import run

    sc = load_scenario("tc1", model="hifi", controller="vc",
                       **{"sim.t_final": 2.0, "reference.kind": "quintic", "reference.duration": 1.5,
                          "reference.t_start": 0.0})
    return run(sc)


@pytest.fixture(scope="module")
def saved(short_run, tmp_path_factory):
    """The run saved as ``run --out`` writes it today (CSV) and as reproduce does (Parquet)."""
    from slungload.report.runs import series_frame

    d = tmp_path_factory.mktemp("runs")
    csv = d / "tc1-hifi-vc.csv"
    short_run.to_dataframe().to_csv(csv)
    pq = d / "tc1-vc-quintic.parquet"
    series_frame(short_run).to_parquet(pq)
    return csv, pq


# --------------------------------------------------------------------------- run files
def test_csv_and_parquet_read_back_the_recorded_states(short_run, saved):
    csv, pq = saved
    for path in saved:
        run = RP.load_run(path)
        assert run.n_vehicles == short_run.n_vehicles
        np.testing.assert_allclose(run.t, short_run.t, rtol=1e-15, atol=0)
        np.testing.assert_allclose(run.r_vehicles, short_run.r_vehicles, rtol=1e-15, atol=0)
        np.testing.assert_allclose(run.r_load, short_run.r_load, rtol=1e-15, atol=0)
        np.testing.assert_allclose(run.quat, short_run.quat, rtol=1e-15, atol=0)
        np.testing.assert_allclose(run.rotor_speed, short_run.rotor_speed, rtol=1e-15, atol=0)
        np.testing.assert_allclose(run.euler, short_run.euler, rtol=1e-15, atol=1e-15)
        assert run.meta.source == "inferred" and run.meta.scenario == "tc1"
        assert run.scenario is not None  # rebuilt from the name: d̄ and masses from Lemma 1
    assert RP.load_run(pq).meta.reference == "quintic"
    assert RP.load_run(csv).meta.model == "hifi"


def test_sibling_json_supplies_metadata_and_failed_status(short_run, tmp_path):
    path = tmp_path / "anything.parquet"
    short_run.to_dataframe().to_parquet(path)
    (tmp_path / "anything.json").write_text(json.dumps(
        {"scenario": "tc1", "model": "hifi", "controller": "sdc", "reference": "quintic", "seed": 7,
         "end_reason": "crashed", "message": "load hit the ground", "t_final": 60.0, "indicators": {"t_m": None}}))
    run = RP.load_run(path)
    assert (run.meta.source, run.meta.controller, run.meta.seed, run.meta.t_final) == ("json", "sdc", 7, 60.0)
    assert run.status == "failed"
    assert run.status_line().startswith("FAILED (crashed) at t = 2.00 s of 60 s")


def test_a_full_scenario_in_the_summary_is_used(short_run, tmp_path):
    from slungload.scenario.loader import scenario_to_dict

    path = tmp_path / "r.parquet"
    short_run.to_dataframe().to_parquet(path)
    sd = scenario_to_dict(short_run.scenario)
    (tmp_path / "r.json").write_text(json.dumps({"scenario": sd, "end_reason": "time_up"}, default=str))
    run = RP.load_run(path)
    assert run.scenario is not None and run.scenario.reference.duration == 1.5
    assert (run.meta.reference, run.meta.t_final, run.status) == ("quintic", 2.0, "ok")


def test_early_end_inferred_from_the_scenario_t_final(short_run, tmp_path):
    path = tmp_path / "tc1-hifi-vc.csv"
    short_run.to_dataframe().iloc[:100].to_csv(path)  # stops at 0.495 s of the file's 60 s
    run = RP.load_run(path)
    assert run.status == "early" and "ended early" in run.status_line()


@pytest.mark.parametrize("case", ["missing", "suffix", "columns", "time", "empty"])
def test_bad_run_files_are_refused_by_name(case, short_run, tmp_path):
    path = tmp_path / "r.csv"
    if case == "missing":
        path = tmp_path / "nope.parquet"
    elif case == "suffix":
        path = tmp_path / "r.xlsx"
        path.write_text("x")
    elif case == "columns":
        path.write_text("t,a\n0,1\n1,2\n")
    elif case == "time":
        df = short_run.to_dataframe().reset_index()
        df.loc[5, "t"] = df.loc[4, "t"]
        df.to_csv(path, index=False)
    else:
        path.write_text("")
    with pytest.raises(RP.RunFileError) as exc:
        RP.load_run(path)
    assert str(path) in str(exc.value)


# --------------------------------------------------------------------------- plots
def test_robust_limits_skip_a_crash_spike_but_keep_a_real_peak():
    t = np.linspace(0.0, 60.0, 12001)
    y = np.sin(t)
    y[-20:] = 1e4  # a crash spike in the last 0.1 s
    (lo, hi), clipped = RP.robust_limits(y)
    assert clipped and -1.6 < lo < -1.0 and 1.0 < hi < 1.6
    peak = np.sin(t)
    peak[(t > 5) & (t < 5.5)] = 2.5  # a short overshoot 2.5x the rest: the reader needs to see it
    (lo, hi), clipped = RP.robust_limits(peak)
    assert not clipped and hi >= 2.5 and lo <= -1.0
    (lo, hi), clipped = RP.robust_limits(y, clip=False)  # a run that flew to its end: everything in view
    assert not clipped and hi >= 1e4


def test_a_flat_signal_keeps_a_readable_span():
    # a constant tension with rounding noise: the limits span 0.2 % of its size, not the noise
    y = 566.1050882655 + 1e-10 * np.sin(np.linspace(0.0, 6.0, 601))
    (lo, hi), clipped = RP.robust_limits(y)
    assert not clipped and lo < y.min() and hi > y.max()
    assert hi - lo == pytest.approx(2e-3 * 566.1050882655 * 1.16, rel=1e-6)
    (lo, hi), _ = RP.robust_limits(np.zeros(10))
    assert lo < 0 < hi and hi - lo == pytest.approx(0.1 * 1.16)
    y = np.linspace(500.0, 600.0, 101)  # a signal that varies keeps its own range
    assert RP.robust_limits(y)[0] == pytest.approx((500.0 - 8.0, 600.0 + 8.0))


def test_a_run_that_flew_keeps_its_transients_in_view(short_run):
    df = short_run.to_dataframe()
    df.iloc[150:152, df.columns.get_loc("tension_1")] += 300.0  # a 10 ms jerk in a run that ended well
    run = RP.as_run(df, RP.RunMeta(name="x", scenario="tc1", end_reason="time_up", t_final=2.0, source="json"))
    ax = RP.tension_plot(run).axes[0]
    assert ax.get_ylim()[1] >= df["tension_1"].max()
    assert not any("clipped" in t.get_text() for t in ax.texts)


def test_plot_run_writes_the_set_as_images(saved, tmp_path):
    import imageio.v3 as iio

    paths = RP.plot_run(RP.load_run(saved[0]), tmp_path)
    assert [p.name for p in paths] == [f"tc1-hifi-vc_{n}.png" for n in RP.PLOTS]
    for p in paths:
        img = iio.imread(p)
        assert img.ndim == 3 and img.shape[0] > 400 and img.shape[1] > 800
        assert img[..., :3].std() > 5  # not blank


def test_every_axis_has_units_and_a_failed_run_is_labelled_and_clipped(short_run):
    df = short_run.to_dataframe()
    df.iloc[-5:, df.columns.get_loc("r_load_x")] += 500.0  # a final divergence of the load
    run = RP.as_run(df, RP.RunMeta(name="x", scenario="tc1", end_reason="diverged", t_final=2.0, source="json"))
    for name, fig in RP.run_figures(run).items():
        assert "FAILED (diverged)" in fig._suptitle.get_text(), name
        for ax in fig.axes:
            for label in (ax.get_ylabel(), ax.get_xlabel()):
                if label:
                    assert re.search(r"\[.+\]", label), (name, label)
    sw = RP.swing_plot(run).axes[0]
    zeta = RP.swing_angle(short_run.r_vehicles, short_run.r_load) * RP.RAD2DEG
    lo, hi = sw.get_ylim()
    assert hi < 5 * np.abs(zeta).max() + 1  # not scaled by the divergence's swing
    assert any("axis clipped" in t.get_text() for t in sw.texts)


def test_a_failure_message_never_pushes_the_end_reason_out_of_a_compact_figure(short_run):
    """Regression: a solver's long message (|r| and the whole state vector) made the status
    line of the title wider than the figure, cutting 'FAILED (...) at t = ...' off both sides."""
    msg = "alpha solve (38) did not converge: |r| = 4.154e+34 N after 50 iterations at x = " + "[ 0.0000e+00" * 20
    run = RP.as_run(short_run.to_dataframe(), RP.RunMeta(name="x", scenario="tc1", end_reason="solver_failed",
                                                         message=msg, t_final=60.0, source="json"))
    fig = RP.ground_track_plot(run)  # the narrowest figure of the set
    lines = fig._suptitle.get_text().splitlines()
    assert lines[2].startswith("FAILED (solver_failed) at t = 2.00 s of 60 s") and lines[-1].endswith("…")
    fig.canvas.draw()
    text_in = fig._suptitle.get_window_extent().width / fig.dpi  # fonts keep their size at any scale
    assert text_in <= RP.COMPACT["scale"] * fig.get_size_inches()[0]


# --------------------------------------------------------------------------- geometry
def test_quaternion_rotation_agrees_with_scipy():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    q = rng.normal(size=(50, 4))
    R = A.quat_to_dcm(q)
    qn = q / np.linalg.norm(q, axis=1, keepdims=True)
    ref = Rotation.from_quat(qn[:, [1, 2, 3, 0]]).as_matrix()  # scipy: (x, y, z, w)
    np.testing.assert_allclose(R, ref, atol=1e-14)


def test_view_frame_is_a_proper_rotation_of_ned():
    M = A.ned_to_view(np.eye(3))
    assert np.linalg.det(M) == pytest.approx(1.0)  # no mirror: a drawn body keeps its handedness
    np.testing.assert_array_equal(A.ned_to_view([1.0, 2.0, -3.0]), [2.0, 1.0, 3.0])


def test_drawn_formation_is_the_recorded_one(short_run):
    scene = A.FormationScene(short_run)
    R_all = A.quat_to_dcm(short_run.quat)
    hook_b = short_run.scenario.vehicle.hook_b
    for k in (0, 57, 200, len(short_run.t) - 1):
        g = scene.geometry(k)
        assert g.t == short_run.t[k]
        np.testing.assert_allclose(g.centers, A.ned_to_view(short_run.r_vehicles[k]), atol=1e-12)
        hooks = short_run.r_vehicles[k] + np.einsum("vij,j->vi", R_all[k], hook_b)
        np.testing.assert_allclose(g.cables[:, 0], A.ned_to_view(hooks), atol=1e-12)
        np.testing.assert_allclose(g.cables[:, 1], A.ned_to_view(np.broadcast_to(short_run.r_load[k], (2, 3))),
                                   atol=1e-12)
        np.testing.assert_allclose(g.load, A.ned_to_view(short_run.r_load[k]), atol=1e-12)
        np.testing.assert_allclose(g.ref, A.ned_to_view(short_run.r_ref[k]), atol=1e-12)
        np.testing.assert_array_equal(g.tension, short_run.tension[k])
        np.testing.assert_allclose(g.trail[-1], g.load, atol=1e-12)
        for i in range(short_run.n_vehicles):
            for a in range(3):  # drawn body axis a = L R e_a, in the view frame
                e = np.zeros(3)
                e[a] = 1.0
                np.testing.assert_allclose(g.axes[i, a] - g.centers[i],
                                           A.ned_to_view(scene.axis_length * R_all[k, i] @ e), atol=1e-12)
            arms = g.arms[i] - g.centers[i]  # rigid: lengths and the angle to the nose kept
            np.testing.assert_allclose(np.linalg.norm(arms, axis=1), np.linalg.norm(scene.arms_b, axis=1),
                                       rtol=1e-12)


def test_arms_are_the_rotor_hubs_of_the_scenario(short_run):
    scene = A.FormationScene(short_run, body_scale=1.0)
    hubs = short_run.scenario.rotor_layout.positions_b(short_run.scenario.vehicle.cg).copy()
    hubs[:, 2] = 0.0  # arms drawn in the rotor plane; coaxial pairs share one
    dist = np.linalg.norm(hubs[:, None, :] - scene.arms_b[None, :, :], axis=-1)
    assert np.all(dist.min(axis=1) < 1e-9) and np.all(dist.min(axis=0) < 1e-9)
    assert len(scene.arms_b) == 4


def test_frame_times_sample_the_run_uniformly(short_run):
    idx, times = A.frame_indices(short_run.t, fps=10, duration=2.0)
    assert len(idx) == 21
    np.testing.assert_allclose(times, np.linspace(0, 2.0, 21), atol=0.5 * 0.005 + 1e-12)
    idx, _ = A.frame_indices(short_run.t, fps=4, duration=1.0, t_start=0.5, t_end=1.5)
    assert len(idx) == 5 and short_run.t[idx[0]] == pytest.approx(0.5) and short_run.t[idx[-1]] == pytest.approx(1.5)
    for kw in ({"fps": 0}, {"fps": 10, "duration": -1}, {"fps": 10, "t_start": 1.5, "t_end": 1.0}):
        with pytest.raises(A.AnimationError):
            A.frame_indices(short_run.t, **kw)


# --------------------------------------------------------------------------- images
def _pixel_of(painter, p_view):
    from mpl_toolkits.mplot3d import proj3d

    ax = painter.ax
    x, y, _ = proj3d.proj_transform(*p_view, ax.get_proj())
    px, py = ax.transData.transform((x, y))
    h = painter.fig.canvas.get_width_height()[1]
    return int(round(h - py)), int(round(px))


def test_load_is_painted_where_its_recorded_position_projects(short_run):
    scene = A.FormationScene(short_run)
    painter = A._VideoPainter(scene, size=(640, 480))
    for k in (0, 300):
        img = painter.draw(k)
        row, col = _pixel_of(painter, scene.geometry(k).load)
        patch = img[row - 2:row + 3, col - 2:col + 3].astype(int)
        assert patch.sum(axis=-1).min() < 3 * 60, (k, row, col)  # the black load marker


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video_frames_decode_and_show_the_load_move(suffix, saved, tmp_path):
    import imageio.v3 as iio

    out = A.write_video(RP.load_run(saved[0]), tmp_path / f"a{suffix}", fps=3, duration=1.0,
                        size=(320, 240))
    frames = iio.imread(out)
    assert frames.shape == (4, 240, 320, 3)
    if suffix == ".mp4":
        assert iio.immeta(out, plugin="FFMPEG")["fps"] == pytest.approx(3.0)
    else:  # GIF delays are whole centiseconds
        assert iio.immeta(out)["duration"] == pytest.approx(1000.0 / 3.0, abs=10.0)
    diff = np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean()
    assert diff > 0.5  # the load and the vehicles moved between t = 0 and t = 2 s


def test_video_refuses_bad_options(short_run, tmp_path):
    with pytest.raises(A.AnimationError, match="suffix"):
        A.write_video(short_run, tmp_path / "a.avi")
    with pytest.raises(A.AnimationError, match="divisible by 16"):
        A.write_video(short_run, tmp_path / "a.mp4", size=(330, 240))


def _frames_from_html(text):
    m = re.search(r"Plotly\.addFrames\('[^']+',\s*", text)
    assert m, "no frames in the viewer"
    frames, _ = json.JSONDecoder().raw_decode(text, m.end())
    return frames


def _decode(arr):
    import base64

    if isinstance(arr, dict):
        return np.frombuffer(base64.b64decode(arr["bdata"]), dtype=np.dtype(arr["dtype"]))
    return np.asarray(arr, dtype=float)


def test_html_viewer_is_offline_and_holds_the_frames(short_run, tmp_path):
    path = A.write_html(short_run, tmp_path / "v.html", fps=5, duration=2.0)
    text = path.read_text()
    from html.parser import HTMLParser

    class Scripts(HTMLParser):
        def __init__(self):
            super().__init__()
            self.sources, self.inline = [], 0

        def handle_starttag(self, tag, attrs):
            if tag == "script":
                src = dict(attrs).get("src")
                if src:
                    self.sources.append(src)

        def handle_data(self, data):
            if "Plotly" in data and len(data) > 1_000_000:
                self.inline += 1

    parser = Scripts()
    parser.feed(text)
    assert parser.sources == [] and parser.inline >= 1  # offline: plotly.js embedded, nothing fetched
    frames = _frames_from_html(text)
    idx, times = A.frame_indices(short_run.t, 5, 2.0)
    assert len(frames) == len(idx) == 11
    scene = A.FormationScene(short_run)
    n_vehicles = short_run.n_vehicles
    load_trace = n_vehicles + 3 + n_vehicles + 2  # order of _frame_traces
    for n in (0, 5, 10):
        d = frames[n]["data"][load_trace]
        xyz = np.array([_decode(d[c])[0] for c in "xyz"])
        np.testing.assert_allclose(xyz, scene.geometry(int(idx[n])).load, rtol=1e-6, atol=1e-5)  # float32
    loads = [np.array([_decode(f["data"][load_trace][c])[0] for c in "xyz"]) for f in frames]
    assert np.linalg.norm(loads[-1] - loads[0]) > 0.01  # the frames differ: the load moved


def test_viewer_snippet_for_report_pages(short_run):
    one = A.viewer_html(short_run, include_plotlyjs=False, div_id="tc1-viewer", fps=2, duration=1.0)
    assert one.lstrip().startswith("<div") and 'id="tc1-viewer"' in one and "Plotly.addFrames" in one
    assert len(one) < 200_000  # no plotly.js: the page embeds it once


# --------------------------------------------------------------------------- CLI
def test_cli_plot_and_animate(saved, tmp_path, capsys):
    from slungload.cli import main

    assert main(["plot", str(saved[1]), "--out", str(tmp_path / "p"), "--only", "swing,tension"]) == 0
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == ["tc1-vc-quintic_swing.png",
                                                                "tc1-vc-quintic_tension.png"]
    assert main(["animate", str(saved[0]), "--out", str(tmp_path / "a.gif"), "--fps", "2", "--duration", "1",
                 "--size", "320x240"]) == 0
    assert (tmp_path / "a.gif").stat().st_size > 0


@pytest.mark.parametrize("argv, needle", [
    (["plot", "{d}/nope.csv"], "no such file"),
    (["plot", "{d}/x.txt"], "unknown suffix '.txt'"),
    (["plot", "{csv}", "--only", "swing,bogus"], "bogus"),
    (["animate", "{csv}", "--out", "{d}/a.avi"], "unknown suffix '.avi'"),
    (["animate", "{csv}", "--out", "{d}/a.gif", "--fps", "0"], "fps = 0.0"),
    (["animate", "{csv}", "--out", "{d}/a.gif", "--size", "big"], "--size = 'big'"),
    (["animate", "{csv}", "--out", "{d}/a.gif", "--start", "5"], "time window"),
])
def test_cli_refuses_bad_input_without_traceback(argv, needle, saved, tmp_path, capsys):
    from slungload.cli import main

    (tmp_path / "x.txt").write_text("x")
    argv = [a.format(d=tmp_path, csv=saved[0]) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and err.startswith("slungload: error:")


def test_api_reference_builds_from_the_docstrings(tmp_path):
    pdoc = pytest.importorskip("pdoc")  # the 'docs' extra
    import pdoc.render

    pdoc.render.configure(docformat="numpy", show_source=False)  # as docs/architecture.md's command
    pdoc.pdoc("slungload.report.animate", "slungload.report.runplots", output_directory=tmp_path)
    page = (tmp_path / "slungload" / "report" / "animate.html").read_text()
    assert "frame_geometry" in page and "write_video" in page


@pytest.mark.parametrize("stem, want", [
    ("tc1-hifi-ctc-cog-swing-optimal-seed3", ("tc1", "hifi", "ctc-cog", "swing-optimal", 3)),
    ("tc2-pointmass-sdc-dob-closed-loop-optimal-seed1", ("tc2", "pointmass", "sdc-dob", "closed-loop-optimal", 1)),
    ("tc1-hifi-ctc-quintic-seed2", ("tc1", "hifi", "ctc", "quintic", 2)),
    ("tc1-ctc-0.8kz-quintic", ("tc1", None, "ctc", "quintic", None)),
])
def test_a_run_file_name_with_hyphenated_names_is_read_whole(stem, want):
    # 'ctc-cog' once read as 'ctc', 'swing-optimal' as nothing (names were split at every hyphen)
    m = RP._meta_from_name(stem)
    got = (m.scenario, m.model, m.controller, m.reference, m.seed)
    assert all(w is None or g == w for g, w in zip(got, want)), got
    if stem.endswith("0.8kz-quintic"):
        assert m.kz_scale == 0.8
