"""The ``slungload`` command line.

    slungload geometry SCENARIO [--json]
    slungload analyze SCENARIO [--json]
    slungload run SCENARIO [--controller ctc|vc] [--model hifi|pointmass] [--t-final S] [--out DIR]
    slungload reproduce [--out DIR] [--quick]
    slungload campaign FILE [--out DIR] [--workers N] [--scheduler ADDRESS] [--dask-local N]
    slungload tune SCENARIO [--controller ctc|sdc] [--json]
    slungload scenarios

SCENARIO is a shipped name (``tc1``, ``tc2``) or a path to a TOML file.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from slungload.scenario.spec import ScenarioError


def _fmt_vec(v, digits=4):
    return "[" + ", ".join(f"{x:.{digits}f}" for x in np.asarray(v, float)) + "]"


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, complex):
        return [o.real, o.imag]
    raise TypeError(type(o).__name__)


# --------------------------------------------------------------------------- geometry
def cmd_geometry(args) -> int:
    from slungload import load_scenario
    from slungload.model.geometry import trim_for

    sc = load_scenario(args.scenario)
    tr = trim_for(sc)
    if args.json:
        print(json.dumps({"scenario": sc.name, **tr.as_dict()}, indent=2, default=_json_default))
        return 0
    print(f"Lemma 1 for scenario {sc.name!r}: a = {_fmt_vec(sc.formation.a, 2)} m, L = {sc.cable.length} m, "
          f"K = {sc.cable.stiffness:g} N/m, m = {sc.vehicle.mass} kg, m_l = {sc.payload.mass} kg")
    print("quartic (26) coefficients:")
    for k, c in enumerate(tr.coefficients):
        print(f"  p{k} = {c: .6e}")
    print("roots:", ", ".join(f"{r.real:.6f}" + (f"{r.imag:+.3e}i" if abs(r.imag) > 0 else "") for r in tr.roots))
    print(f"loaded cable length L̄ = {tr.L_bar:.6f} m (ΔL̄ = {tr.delta_L:.6f} m), tension {tr.tension:.2f} N")
    for i in range(2):
        print(f"vehicle {i + 1}: d̄ = {_fmt_vec(tr.d_bar[i])} m, c̄ = {_fmt_vec(tr.c_bar[i])} m, "
              f"ū = {_fmt_vec(tr.u_bar[i], 2)} N, trim roll/pitch = {tr.euler[i, 0]:+.4f}/{tr.euler[i, 1]:+.4f} rad")
    print(f"load offset from P_r at trim: {_fmt_vec(tr.load_offset)} m")
    return 0


# --------------------------------------------------------------------------- analyze
def cmd_analyze(args) -> int:
    from slungload import load_scenario
    from slungload.control.analysis import analyze

    sc = load_scenario(args.scenario)
    res = analyze(sc)
    if args.json:
        print(json.dumps(res, indent=2, default=_json_default))
        return 0
    print(f"Time-scale analysis of scenario {sc.name!r} (gains K_δ={res['gains']['k_delta']}, "
          f"K_ε={res['gains']['k_eps']}, K_ρ={res['gains']['k_rho']}, K_σ={res['gains']['k_sigma']})")
    print("\nPredicted by the paper (Appendix B):")
    slow = sorted({(round(a, 4), round(abs(b), 4)) for a, b in res["predicted"]["slow"]})
    fast = sorted({(round(a, 4), round(abs(b), 4)) for a, b in res["predicted"]["fast"]})
    print("  slow, eig H (A17):  " + ", ".join(f"{a:+.4f} ± {b:.4f}i" if b else f"{a:+.4f}" for a, b in slow))
    print("  fast, eig H̄ (A19): " + ", ".join(f"{a:+.4f} ± {b:.4f}i" if b else f"{a:+.4f}" for a, b in fast))
    print("\nFull coupled closed loop (point-mass plant + continuous CTC, no drag, linearised at trim):")
    print(f"  {'real [1/s]':>11} {'imag [rad/s]':>13} {'damping':>8} {'tau [s]':>10}  mode")
    for m in res["closed_loop"]:
        if m["im"] < 0:
            continue
        im = f"±{m['im']:.4f}" if m["im"] > 0 else "0"
        print(f"  {m['re']:11.5f} {im:>13} {m['damping']:8.4f} {m['time_constant_s']:10.2f}  {m['mode']}")
    print("\n" + res["separation"]["text"])
    return 0


# --------------------------------------------------------------------------- run
def cmd_run(args) -> int:
    from slungload import load_scenario
    from slungload.sim import run

    over = {}
    if args.controller:
        over["controller"] = args.controller
    if args.model:
        over["model"] = args.model
    if args.t_final:
        over["sim.t_final"] = args.t_final
    if args.seed is not None:
        over["sim.seed"] = args.seed
    if args.reference:
        over["reference.kind"] = args.reference
    sc = load_scenario(args.scenario, **over)
    print(f"flying {sc.name} ({sc.model} plant, {sc.controller.upper()}, reference {sc.reference.kind}, "
          f"{sc.sim.t_final:g} s) ...", file=sys.stderr)
    res = run(sc)
    print(f"ended: {res.end_reason.value} {res.message} after {res.t[-1] if len(res.t) else 0:.2f} s simulated "
          f"in {res.wall_time:.2f} s wall", file=sys.stderr)
    try:
        from slungload.metrics.indicators import compute_indicators

        ind = compute_indicators(res)
    except ImportError:
        ind = {}
    if args.json:
        print(json.dumps({"scenario": sc.name, "controller": sc.controller, "model": sc.model,
                          "end_reason": res.end_reason.value, "message": res.message,
                          "indicators": ind}, indent=2, default=_json_default))
    else:
        for k, v in ind.items():
            print(f"  {k:>14s} = {v:.6g}" if isinstance(v, (int, float)) else f"  {k:>14s} = {v}")
    if args.out:
        from pathlib import Path

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"{sc.name}-{sc.model}-{sc.controller}.csv"
        res.to_dataframe().to_csv(path)
        print(f"time series written to {path}", file=sys.stderr)
    return 0 if not res.end_reason.failed else 3


def cmd_scenarios(args) -> int:
    from slungload.scenario.loader import shipped_scenarios

    for name in shipped_scenarios():
        print(name)
    return 0


# --------------------------------------------------------------------------- plot, animate
def cmd_plot(args) -> int:
    """Write the plot set of a saved run (report/runplots.py) as PNG files."""
    from pathlib import Path

    from slungload.report.runplots import PLOTS, RunFileError, load_run, plot_run

    which = None
    if args.only:
        which = [w.strip() for w in args.only.split(",") if w.strip()]
        bad = [w for w in which if w not in PLOTS]
        if bad or not which:
            print(f"slungload: error: --only = {args.only!r}: unknown plot(s) {', '.join(bad) or '(none given)'}; "
                  f"expected some of {', '.join(PLOTS)}", file=sys.stderr)
            return 2
    try:
        run = load_run(args.run)
    except RunFileError as exc:
        print(f"slungload: error: run file {exc}", file=sys.stderr)
        return 2
    path = Path(args.run)
    out = Path(args.out) if args.out else path.with_name(path.stem + "-plots")
    if out.exists() and not out.is_dir():
        print(f"slungload: error: --out = {str(out)!r}: exists and is not a folder", file=sys.stderr)
        return 2
    for p in plot_run(run, out, prefix=path.stem, which=which):
        print(p)
    return 0


def cmd_animate(args) -> int:
    """Write a 3-D animation of a saved run: MP4/GIF video or an offline HTML viewer."""
    from pathlib import Path

    from slungload.report.animate import HTML_SUFFIXES, VIDEO_SUFFIXES, AnimationError, animate
    from slungload.report.runplots import RunFileError, load_run

    out = Path(args.out)
    if out.suffix.lower() not in VIDEO_SUFFIXES + HTML_SUFFIXES:
        print(f"slungload: error: --out = {args.out!r}: unknown suffix {out.suffix!r}; expected one of "
              f"{', '.join(VIDEO_SUFFIXES + HTML_SUFFIXES)}", file=sys.stderr)
        return 2
    size = None
    if args.size:
        try:
            size = tuple(int(v) for v in args.size.lower().split("x"))
            if len(size) != 2:
                raise ValueError
        except ValueError:
            print(f"slungload: error: --size = {args.size!r}: expected WIDTHxHEIGHT in pixels, e.g. 1280x720",
                  file=sys.stderr)
            return 2
    try:
        run = load_run(args.run)
    except RunFileError as exc:
        print(f"slungload: error: run file {exc}", file=sys.stderr)
        return 2
    html = out.suffix.lower() in HTML_SUFFIXES
    fps = args.fps if args.fps is not None else (20.0 if out.suffix.lower() == ".mp4" else 10.0)
    options = {"fps": fps, "duration": args.duration,
               "t_start": args.start, "t_end": args.end, "trail": args.trail, "body_scale": args.body_scale}
    if not html:
        if size:
            options["size"] = size
        step = {"next": 0.0}

        def progress(done, total):
            if done / total >= step["next"] or done == total:
                print(f"  frame {done}/{total}", file=sys.stderr)
                step["next"] += 0.1

        options["progress"] = progress
    try:
        written = animate(run, out, **options)
    except AnimationError as exc:
        print(f"slungload: error: {exc}", file=sys.stderr)
        return 2
    print(written)
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="slungload", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    g = sub.add_parser("geometry", help="Lemma 1: formation geometry and trim")
    g.add_argument("scenario")
    g.add_argument("--json", action="store_true")
    g.set_defaults(func=cmd_geometry)
    a = sub.add_parser("analyze", help="predicted spectra and the coupled closed loop")
    a.add_argument("scenario")
    a.add_argument("--json", action="store_true")
    a.set_defaults(func=cmd_analyze)
    r = sub.add_parser("run", help="fly one scenario and print its indicators")
    r.add_argument("scenario")
    r.add_argument("--controller", choices=["ctc", "vc", "sdc"])
    r.add_argument("--model", choices=["hifi", "pointmass"])
    r.add_argument("--reference", choices=["step", "quintic", "px4"])
    r.add_argument("--t-final", type=float)
    r.add_argument("--seed", type=int)
    r.add_argument("--out", help="write the time series (CSV) here")
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=cmd_run)
    s = sub.add_parser("scenarios", help="list the shipped scenarios")
    s.set_defaults(func=cmd_scenarios)
    pl = sub.add_parser("plot", help="plot a saved run (PNG): swing, tensions, thrust, attitude, errors, track")
    pl.add_argument("run", help="run file: .parquet or .csv with Result.to_dataframe() columns")
    pl.add_argument("--out", help="folder for the PNG files (default: <run stem>-plots beside the run)")
    pl.add_argument("--only", help="comma-separated subset of: swing,tension,thrust,attitude,position_error,"
                                   "ground_track")
    pl.set_defaults(func=cmd_plot)
    an = sub.add_parser("animate", help="3-D animation of a saved run: MP4/GIF video or offline HTML viewer")
    an.add_argument("run", help="run file: .parquet or .csv with Result.to_dataframe() columns")
    an.add_argument("--out", required=True, help="output file; its suffix picks the format: .mp4, .gif, .html")
    an.add_argument("--fps", type=float, help="frames per second of playback (default 20 MP4, 10 GIF and HTML)")
    an.add_argument("--duration", type=float, help="playback length [s] (default: real time)")
    an.add_argument("--start", type=float, help="first simulated time shown [s] (default: the run's start)")
    an.add_argument("--end", type=float, help="last simulated time shown [s] (default: the run's end)")
    an.add_argument("--trail", type=float, default=5.0, help="length of the load's trail [s] (default 5)")
    an.add_argument("--body-scale", type=float, help="drawn/true vehicle size (default: true size, enlarged "
                                                     "to stay visible in a large view)")
    an.add_argument("--size", help="video frame WIDTHxHEIGHT in pixels (default 1280x720)")
    an.set_defaults(func=cmd_animate)
    try:
        from slungload.report.reproduce import add_reproduce_parser

        add_reproduce_parser(sub)
    except ImportError:
        pass
    try:
        from slungload.control.tuning import add_tune_parser

        add_tune_parser(sub)
    except ImportError:
        pass
    try:
        from slungload.report.frontier import add_frontier_parser

        add_frontier_parser(sub)
    except ImportError:
        pass
    try:
        from slungload.campaign import add_campaign_parser

        add_campaign_parser(sub)
    except ImportError:
        pass
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ScenarioError as exc:
        print(f"slungload: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
