"""The ``slungload`` command line.

    slungload geometry SCENARIO [--set KEY=VALUE ...] [--json]
    slungload analyze SCENARIO [--set KEY=VALUE ...] [--json]
    slungload run SCENARIO [--controller ctc|vc|sdc] [--model hifi|pointmass] [--reference KIND]
                  [--t-final S] [--seed N] [--set KEY=VALUE ...] [--out DIR [--csv] [--record-rate HZ]] [--json]
    slungload reproduce [--out DIR] [--quick] [--references step,quintic,px4] [--workers N] [--set KEY=VALUE ...]
    slungload frontier SCENARIO [--zeta-max DEG] [--out DIR] [--workers N] [--json]
    slungload campaign FILE [--out DIR] [--workers N | --dask-local N | --scheduler ADDRESS] [--dry-run]
    slungload tune SCENARIO [--controller ctc|sdc] [--set KEY=VALUE ...] [--write FILE] [--json]
    slungload plot RUN [--out DIR] [--only LIST]
    slungload animate RUN --out FILE.mp4|.gif|.html
    slungload scenarios
    slungload --version

``slungload COMMAND --help`` lists every option of a command. SCENARIO is a shipped name
(``slungload scenarios``: tc1, tc2, ...) or a path to a TOML file. ``--set KEY=VALUE``
(repeatable) changes one value of it: KEY is the dotted path the Python API uses
(``payload.mass``, ``reference.kind``), VALUE a TOML value (a bare word is a string). A bad key
or value is refused like a bad file.

Exit status: 0 done; 1 an internal error (a bug: please report the traceback); 2 refused (a
bad scenario, option or output place, named with its value and the reason, before any work);
3 ``run``: the flight ended in failure (diverged, solver_failed, crashed, cannot_hover; the
indicators and --out are still written), ``reproduce --strict``: a run failed, ``campaign``:
workers cannot start; 4 an output could not be written (disk full, ...); 130 interrupted
(Ctrl-C), 141 stdout closed by its reader (``| head``: no traceback), 143 terminated (SIGTERM).
``--json`` output is strict JSON: a number that is not finite is written as ``null``. Progress
and messages go to stderr (bars only on a terminal), results to stdout. On a cold kernel cache
a command says "compiling numba kernels ..." once on stderr before the first compile.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

import numpy as np

from slungload.argtypes import add_set_option, settings_dict
from slungload.control import registry
from slungload.scenario.spec import ScenarioError


EXIT_PIPE = 141  # 128 + SIGPIPE: what a shell reports for a writer whose reader left (``| head``)


def _fmt_vec(v, digits=4):
    from slungload.fmt import fvec

    return fvec(v, digits)


def strict_json(obj):
    """``obj`` with every non-finite float (NaN, inf) replaced by None, so json.dumps(allow_nan=False) works."""
    if isinstance(obj, dict):
        return {str(k): strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict_json(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, complex):
        return [strict_json(obj.real), strict_json(obj.imag)]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def dumps(obj) -> str:
    """Strict JSON (RFC 8259): no NaN or Infinity tokens."""
    return json.dumps(strict_json(obj), indent=2, default=_json_default, allow_nan=False)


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
    from slungload.fmt import fnum
    from slungload.model.geometry import trim_for

    sc = load_scenario(args.scenario, **settings_dict(args.set))
    tr = trim_for(sc)
    bad = [k for k, v in tr.as_dict().items() if json.dumps(strict_json(v)) != json.dumps(v, default=_json_default)]
    if bad:  # validation should make this impossible; never print nan/inf trims with exit 0
        raise ScenarioError("scenario", sc.name, f"the formation has no finite trim ({', '.join(bad)} not finite)")
    if args.json:
        print(dumps({"scenario": sc.name, **tr.as_dict()}))
        return 0
    if hasattr(tr, "coefficients"):  # two vehicles in symmetric slots: Lemma 1 itself
        print(f"Lemma 1 for scenario {sc.name!r}: a = {_fmt_vec(np.append(sc.slots[1] - sc.slots[0], 0.0), 2)} m, "
              f"L = {sc.cable.length} m, K = {sc.cable.stiffness:g} N/m, m = {sc.vehicle.mass} kg, "
              f"m_l = {sc.payload.mass} kg")
        print("quartic (26) coefficients:")
        for k, c in enumerate(tr.coefficients):
            print(f"  p{k} = {c: .6e}")
        print("roots:", ", ".join(f"{r.real:.6f}" + (f"{r.imag:+.3e}i" if abs(r.imag) > 0 else "") for r in tr.roots))
        print(f"loaded cable length L̄ = {tr.L_bar:.6f} m (ΔL̄ = {tr.delta_L:.6f} m), tension {tr.tension:.2f} N")
    else:
        print(f"Formation of {tr.n} vehicles for scenario {sc.name!r} ({tr.method} solve): L = {sc.cable.length} m, "
              f"K = {sc.cable.stiffness:g} N/m, m = {sc.vehicle.mass} kg, m_l = {sc.payload.mass} kg")
    for i in range(tr.d_bar.shape[0]):
        loaded = "" if hasattr(tr, "coefficients") else f", L̄ = {tr.L_bar[i]:.6f} m, tension {tr.tension[i]:.2f} N"
        print(f"vehicle {i + 1}: d̄ = {_fmt_vec(tr.d_bar[i])} m, c̄ = {_fmt_vec(tr.c_bar[i])} m, "
              f"ū = {_fmt_vec(tr.u_bar[i], 2)} N, trim roll/pitch = {fnum(tr.euler[i, 0], '+.4f')}/"
              f"{fnum(tr.euler[i, 1], '+.4f')} rad" + loaded)
    print(f"load offset from P_r at trim: {_fmt_vec(tr.load_offset)} m")
    return 0


# --------------------------------------------------------------------------- analyze
def cmd_analyze(args) -> int:
    from slungload import load_scenario
    from slungload.analysis.closed_loop import analyze
    from slungload.fmt import fnum

    sc = load_scenario(args.scenario, **settings_dict(args.set))
    res = analyze(sc)
    if args.json:
        print(dumps(res))
        return 0
    print(f"Time-scale analysis of scenario {sc.name!r} (gains K_δ={res['gains']['k_delta']}, "
          f"K_ε={res['gains']['k_eps']}, K_ρ={res['gains']['k_rho']}, K_σ={res['gains']['k_sigma']})")
    print("\nPredicted by the paper (Appendix B):")
    slow = sorted({(round(a, 4), round(abs(b), 4)) for a, b in res["predicted"]["slow"]})
    fast = sorted({(round(a, 4), round(abs(b), 4)) for a, b in res["predicted"]["fast"]})
    print("  slow, eig H (A17):  " + ", ".join(f"{fnum(a, '+.4f')} ± {b:.4f}i" if b else fnum(a, "+.4f")
                                               for a, b in slow))
    print("  fast, eig H̄ (A19): " + ", ".join(f"{fnum(a, '+.4f')} ± {b:.4f}i" if b else fnum(a, "+.4f")
                                               for a, b in fast))
    print("\nFull coupled closed loop (point-mass plant + continuous CTC, no drag, linearised at trim):")
    print(f"  {'real [1/s]':>11} {'imag [rad/s]':>13} {'damping':>8} {'tau [s]':>10}  mode")
    for m in res["closed_loop"]:
        if m["im"] < 0:
            continue
        im = f"±{m['im']:.4f}" if m["im"] > 0 else "0"
        print(f"  {fnum(m['re'], '11.5f')} {im:>13} {fnum(m['damping'], '8.4f')} "
              f"{fnum(m['time_constant_s'], '10.2f')}  {m['mode']}")
    print("\n" + res["separation"]["text"])
    return 0


# --------------------------------------------------------------------------- run
def cmd_run(args) -> int:
    from pathlib import Path

    from slungload import load_scenario
    from slungload.fmt import fnum
    from slungload.fsio import OutputError, atomic_path, check_output_dir, inside
    from slungload.sim import run

    over = settings_dict(args.set)  # the dedicated options below win over --set
    if args.controller:
        over["controller"] = args.controller
    if args.model:
        over["model"] = args.model
    if args.t_final is not None:  # 0 is refused by the validation, not ignored
        over["sim.t_final"] = args.t_final
    if args.seed is not None:
        over["sim.seed"] = args.seed
    if args.reference:
        over["reference.kind"] = args.reference
    if args.record_rate is not None:
        if not (args.record_rate > 0 and np.isfinite(args.record_rate)):
            raise ScenarioError("--record-rate", args.record_rate, "must be a positive rate in Hz")
        base = load_scenario(args.scenario, **over)
        over["sim.record_every"] = max(1, int(round(1.0 / (args.record_rate * base.sim.dt))))
    sc = load_scenario(args.scenario, **over)
    paths = {}
    if args.out:  # checked before the flight: a refused output never costs a flight
        out = check_output_dir(args.out)
        stem = f"{sc.name}-{sc.model}-{sc.controller}-{sc.reference.kind}-seed{sc.sim.seed}"
        for kind in ("parquet", "json") + (("csv",) if args.csv else ()):
            path = out / f"{stem}.{kind}"
            if not inside(path, out) or path.parent.resolve() != out.resolve():
                raise OutputError("name", sc.name, f"would write outside --out {args.out}")
            if path.is_dir():
                raise OutputError("--out", args.out, f"{path.name} there is a folder")
            paths[kind] = path
    print(f"flying {sc.name} ({sc.model} plant, {sc.controller.upper()}, reference {sc.reference.kind}, "
          f"{sc.sim.t_final:g} s) ...", file=sys.stderr)
    from slungload.progress import bar

    with bar(total=float(sc.sim.t_final), desc=f"{sc.name} {sc.controller}", unit="s sim",
             bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s sim [{elapsed}<{remaining}]") as b:
        def progress(t):  # the hi-fi loops call it once per simulated second
            b.update(t - b.n)

        # a bar on a terminal only; the point-mass loop takes no progress callback (hi-fi only)
        res = run(sc, progress=progress) if sc.model == "hifi" and not b.disable else run(sc)
    print(f"ended: {res.end_reason.value} {res.message} after {res.t[-1] if len(res.t) else 0:.2f} s simulated "
          f"in {res.wall_time:.2f} s wall", file=sys.stderr)
    try:
        from slungload.metrics.indicators import compute_indicators

        ind = compute_indicators(res)
    except ImportError:
        ind = {}
    except Exception as exc:  # a run too short to measure (ended at t = 0): its end reason still counts
        print(f"indicators not computed: {type(exc).__name__}: {exc}", file=sys.stderr)
        ind = {}
    summary = {"scenario": sc.name, "controller": sc.controller, "model": sc.model,
               "reference": sc.reference.kind, "seed": sc.sim.seed,
               "end_reason": res.end_reason.value, "message": res.message,
               "t_end": float(res.t[-1]) if len(res.t) else None, "indicators": ind}
    from slungload.metrics.estimation import estimation_errors

    est = estimation_errors(res)  # payload_source "estimator": the estimate against the truth (issue 16)
    if est is not None:
        summary["estimation"] = est
        ind = {**ind, **est}
    if args.json:
        print(dumps(summary))
    else:
        for k, v in ind.items():
            print(f"  {k:>14s} = {fnum(v, '.6g')}" if isinstance(v, (int, float)) else f"  {k:>14s} = {v}")
    if paths:
        from slungload.scenario.loader import scenario_to_dict

        df = res.to_dataframe()
        with atomic_path(paths["parquet"]) as tmp:
            df.to_parquet(tmp, compression="zstd")
        if "csv" in paths:
            with atomic_path(paths["csv"]) as tmp:
                df.to_csv(tmp, float_format="%.9g")
        with atomic_path(paths["json"]) as tmp:  # the summary and the scenario as flown, beside the series
            Path(tmp).write_text(dumps({**summary, "scenario_spec": scenario_to_dict(sc)}) + "\n", encoding="utf-8")
        for p in paths.values():
            print(f"written: {Path(p)}", file=sys.stderr)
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

    from slungload.report.runplots import EXTRA_PLOTS, PLOTS, RunFileError, load_run, plot_run

    which = None
    if args.only:
        which = [w.strip() for w in args.only.split(",") if w.strip()]
        bad = [w for w in which if w not in PLOTS and w not in EXTRA_PLOTS]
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
    from slungload import __version__

    ap = argparse.ArgumentParser(prog="slungload", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=f"slungload {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    def parser(name, help, exits="0 done, 2 refused (a bad scenario or option)"):
        return sub.add_parser(name, help=help, description=f"{help[0].upper()}{help[1:]}.\n\nExit status: {exits}.",
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    scenario_help = "shipped scenario name (slungload scenarios) or a TOML file"
    g = parser("geometry", "formation geometry and trim (Lemma 1 for two vehicles)")
    g.add_argument("scenario", help=scenario_help)
    add_set_option(g)
    g.add_argument("--json", action="store_true", help="print the trim as strict JSON")
    g.set_defaults(func=cmd_geometry)
    a = parser("analyze", "predicted spectra and the coupled closed loop")
    a.add_argument("scenario", help=scenario_help)
    add_set_option(a)
    a.add_argument("--json", action="store_true", help="print the spectra as strict JSON")
    a.set_defaults(func=cmd_analyze)
    r = parser("run", "fly one scenario and print its indicators",
               "0 done, 2 refused (before the flight: the scenario, an option or --out),\n3 the flight "
               "ended in failure (indicators and --out still written), 4 an output could\nnot be written, "
               "130 interrupted")
    r.add_argument("scenario", help=scenario_help)
    r.add_argument("--controller", choices=registry.names(), help="controller (default: the scenario's)")
    r.add_argument("--model", choices=["hifi", "pointmass"], help="plant (default: the scenario's)")
    from slungload.scenario.spec import REFERENCE_KINDS

    r.add_argument("--reference", choices=REFERENCE_KINDS,
                   help="reference.kind (default: the scenario file's)")
    r.add_argument("--t-final", type=float, help="sim.t_final [s]")
    r.add_argument("--seed", type=int, help="sim.seed")
    add_set_option(r)
    r.add_argument("--out", help="folder: <scenario>-<model>-<controller>-<reference>-seed<N>.parquet "
                                 "(every recorded signal) and .json (summary, indicators, the scenario as flown)")
    r.add_argument("--csv", action="store_true", help="with --out: also write the series as CSV")
    r.add_argument("--record-rate", type=float, help="recording rate [Hz] (sim.record_every; default: every "
                                                     "plant step, 200 Hz)")
    r.add_argument("--json", action="store_true", help="print the summary as strict JSON")
    r.set_defaults(func=cmd_run)
    s = parser("scenarios", "list the shipped scenarios", "0")
    s.set_defaults(func=cmd_scenarios)
    pl = parser("plot", "plot a saved run (PNG): swing, tensions, thrust, attitude, errors, track",
                "0 done, 2 refused (the run file or an option)")
    pl.add_argument("run", help="run file: .parquet or .csv with Result.to_dataframe() columns")
    pl.add_argument("--out", help="folder for the PNG files (default: <run stem>-plots beside the run)")
    pl.add_argument("--only", help="comma-separated subset of: swing,tension,thrust,attitude,position_error,"
                                   "ground_track")
    pl.set_defaults(func=cmd_plot)
    an = parser("animate", "3-D animation of a saved run: MP4/GIF video or offline HTML viewer",
                "0 done, 2 refused (the run file or an option), 4 the file could not be written")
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
        from slungload.analysis.cli import add_tune_parser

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


def _on_sigterm(signum, frame):
    from slungload.campaign.cli import Terminated

    raise Terminated()


def _stdout_gone() -> bool:
    """Whether the reader of stdout has gone (``slungload ... | head``): a pipe whose read end
    is closed polls as POLLERR; where poll cannot tell, a flush that fails says the same."""
    try:
        import select

        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        return any(ev & select.POLLERR for _, ev in poller.poll(0))
    except (AttributeError, OSError, ValueError):
        pass
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        return True
    except (OSError, ValueError, AttributeError):
        return False
    return False


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush raises nothing."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():  # SIGTERM: the same clean stop as Ctrl-C
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        from slungload.kernel_cache import announce_compiles

        announce_compiles()  # one stderr line when this process compiles the kernels (cold cache)
    except Exception:  # the message is a courtesy; numba's event API may change
        pass
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handlers below
        return code
    except ScenarioError as exc:
        print(f"slungload: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        if _stdout_gone():  # the reader of stdout left (| head): stop quietly, as a killed pipe writer
            _quiet_stdout()
            return EXIT_PIPE
        print("slungload: error: broken pipe", file=sys.stderr)
        return 4
    except OSError as exc:  # disk full, a file vanished: a message, not a traceback
        if _stdout_gone():
            _quiet_stdout()
            return EXIT_PIPE
        print(f"slungload: error: {exc}", file=sys.stderr)
        return 4
    except KeyboardInterrupt as exc:
        term = type(exc).__name__ == "Terminated"
        print(f"slungload: {'terminated (SIGTERM)' if term else 'interrupted'}", file=sys.stderr)
        return 143 if term else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
