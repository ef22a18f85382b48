"""Disturbance rejection on the same reference: a 1-cosine gust across the cable plane and Dryden turbulence.

``python -m slungload.report.disturbance [--out DIR] [--workers N] [--quick]`` writes
``disturbance.md`` and ``disturbance.csv``.

Cases (TC1's hi-fi plant, every controller on the same reference):

- ``gust-hover``: hovering (the reference at rest), a 1-cosine gust ("bump") of
  ``GUST_AMPLITUDE`` m/s along n, the normal of the cable plane (the swing direction), over a
  half-wavelength ``GUST_LENGTH`` m, starting at ``GUST_START`` s. The wind model penetrates the
  gust at the airspeed floor (5 m/s), so it lasts 2 d_m / 5 m/s = 6 s, about the pendulum's
  period 2π sqrt(h/g) = 5.9 s: close to the worst length for the swing.
- ``gust-move``: the same gust starting mid-move, during TC1's 15 m move flown on the
  swing-limited plan at ζ_max = 2° (the SDC with the lead in its own law, as in the frontier).
  Measured on ζ_gust(t) - ζ_calm(t), the difference from the same flight without the gust, so
  the planned swing is not counted as a response.
- ``dryden-hover``: hovering in moderate Dryden turbulence (MIL-F-8785C, W20 = 30 kt) for
  ``DRYDEN_T`` s; peak and RMS only (the excitation never stops, so no settling or decay).

Per run: peak |ζ| after the disturbance starts; the time from its start until |ζ| stays below
0.5°; the swing damping ratio fitted to the free response after the gust has passed (a damped
sinusoid ζ = A e^{-σ t} cos(ω_d t + φ) + c, least squares, ratio σ/sqrt(σ² + ω_d²)); RMS ζ and
the RMS of |r_ref - r_CoG| after the start. Beside it the closed-loop swing mode's damping
ratio of the linearised coupled loop (analysis/evaluation.py ``evaluate``: the sampled loop with the
link delay and the actuator lag, what ``slungload tune`` and ``slungload analyze`` compute);
the linearisation has no model of the VC's PX4 cascade, so the VC has none. "sdc-dob" is the SDC
with its disturbance observers (control/improved.py ``_observe_load_into``, ``_observe_share_into``):
the same gains, plus each
vehicle's estimate of the external force on the load (its suspension follows the acceleration
that force gives the load) and on its own share of the formation (cancelled).
"""
from __future__ import annotations

import argparse
import functools
import math
import sys
from pathlib import Path

import numpy as np

from slungload.metrics.indicators import swing
from slungload.report.runs import RunPlan

CONTROLLERS = ("vc", "ctc", "sdc", "sdc-dob")
LABELS = {"vc": "VC", "ctc": "CTC", "sdc": "SDC", "sdc-dob": "SDC-DOB"}
GUST_AMPLITUDE = 8.0  # V_m [m/s], along n
GUST_LENGTH = 15.0  # d_m [m]
GUST_START = 10.0  # [s] hover case
GUST_START_MOVE = 12.0  # [s] mid-move: the move starts at 5 s and lasts ~14 s at 2 deg
SETTLE_DEG = 0.5
HOVER_T = 45.0  # [s]
DRYDEN_T = 60.0  # [s]
MOVE_ZETA = 2.0  # [deg] the swing-limited plan the move flies


def _gust(start: float) -> dict:
    return {"wind.kind": "gust", "wind.gust_amplitude_ned": [GUST_AMPLITUDE, 0.0, 0.0],
            "wind.gust_length": GUST_LENGTH, "wind.gust_start": start, "wind.gust_shape": "bump"}


def _move(ctrl: str) -> dict:
    over = {"reference.kind": "swing-limited", "reference.zeta_max_deg": MOVE_ZETA}
    if ctrl in ("sdc", "sdc-dob"):
        over["reference.pendulum_lead"] = False
    return over


def cases(quick: bool = False) -> list[tuple[str, str, RunPlan]]:
    """(case, controller, plan); a 'gust-move' case has a calm twin, case 'calm-move'."""
    hover = {"reference.offset": [0.0, 0.0, 0.0]}
    out = []
    t_h = 25.0 if quick else HOVER_T
    for ctrl in CONTROLLERS:
        def plan(tag, over, t_final):
            return RunPlan("tc1", ctrl, "step", "hifi", t_final, tuple(sorted(over.items(), key=lambda kv: kv[0])),
                           tag)
        out.append(("gust-hover", ctrl, plan("gust-hover", {**hover, **_gust(GUST_START)}, t_h)))
        if quick:
            continue
        out.append(("gust-move", ctrl, plan("gust-move", {**_move(ctrl), **_gust(GUST_START_MOVE)}, 50.0)))
        out.append(("calm-move", ctrl, plan("calm-move", _move(ctrl), 50.0)))
        out.append(("dryden-hover", ctrl, plan("dryden-hover", {**hover, "wind.kind": "dryden",
                                                                "wind.turbulence": "moderate"}, DRYDEN_T)))
    return out


# --------------------------------------------------------------------------- measures
def settle_time(t, zeta_deg, t0: float, threshold: float = SETTLE_DEG) -> float:
    """Time after t0 until |ζ| stays below ``threshold`` to the end [s]; 0 if it never rises
    above it after t0, NaN if it is above at the end."""
    t = np.asarray(t, dtype=float)
    z = np.abs(np.asarray(zeta_deg, dtype=float))
    after = t >= t0
    above = np.flatnonzero(after & ~(z < threshold))
    if above.size == 0:
        return 0.0
    if above[-1] == t.size - 1:
        return float("nan")
    return float(t[above[-1] + 1] - t0)


def fit_damping(t, y) -> tuple[float, float]:
    """(damping ratio, damped frequency [rad/s]) of y ≈ A e^{-σ t} cos(ω_d t + φ) + c (least squares).

    Started from the dominant FFT frequency and a log-decrement guess; NaN when the fit fails
    or the response has no oscillation to fit.
    """
    from scipy.optimize import curve_fit

    t = np.asarray(t, dtype=float) - float(t[0])
    y = np.asarray(y, dtype=float)
    if t.size < 20 or not np.all(np.isfinite(y)) or np.ptp(y) == 0:
        return float("nan"), float("nan")
    yc = y - y.mean()
    spec = np.abs(np.fft.rfft(yc * np.hanning(y.size)))
    freqs = np.fft.rfftfreq(y.size, d=float(np.median(np.diff(t))))
    k = int(np.argmax(spec[1:]) + 1)
    w0 = 2 * math.pi * freqs[k]
    env = np.abs(yc)
    a0 = float(np.max(env))
    best = None
    for sigma0 in (0.05, 0.3, 1.0):
        try:
            p, _ = curve_fit(lambda tt, A, s, w, ph, c: A * np.exp(-s * tt) * np.cos(w * tt + ph) + c, t, y,
                             p0=[a0, sigma0, max(w0, 0.3), 0.0, 0.0], maxfev=20000)
        except (RuntimeError, ValueError):
            continue
        res = float(np.sum((p[0] * np.exp(-p[1] * t) * np.cos(p[2] * t + p[3]) + p[4] - y) ** 2))
        if best is None or res < best[0]:
            best = (res, p)
    if best is None:
        return float("nan"), float("nan")
    _, (A, s, w, _, _) = best
    w = abs(w)
    if not (s > 0 and w > 0):
        return float("nan"), w
    return float(s / math.hypot(s, w)), float(w)


def measures(res, t0: float, zeta_ref=None, fit_from: float | None = None) -> dict:
    t = np.asarray(res.t, dtype=float)
    z, _ = swing(res)
    z = np.degrees(z)
    if zeta_ref is not None:
        z = z - np.interp(t, zeta_ref[0], zeta_ref[1])
    after = t >= t0
    nan = float("nan")
    if not np.any(after):  # the run ended before the disturbance
        return {"peak_deg": nan, "settle_s": nan, "rms_zeta_deg": nan, "rms_pos_m": nan,
                "damping_fit": nan, "omega_fit": nan}
    err = np.linalg.norm(np.asarray(res.r_ref) - np.asarray(res.cog), axis=1)
    out = {"peak_deg": float(np.nanmax(np.abs(z[after]))),
           "settle_s": settle_time(t, z, t0),
           "rms_zeta_deg": float(np.sqrt(np.nanmean(z[after] ** 2))),
           "rms_pos_m": float(np.sqrt(np.nanmean(err[after] ** 2))),
           "damping_fit": float("nan"), "omega_fit": float("nan")}
    if fit_from is not None:
        keep = t >= fit_from
        zeta_fit, w = fit_damping(t[keep], z[keep])
        out["damping_fit"], out["omega_fit"] = zeta_fit, w
    return out


@functools.lru_cache(maxsize=None)
def linear_swing_damping(controller: str) -> float:
    """Closed-loop swing mode damping of the linearised sampled loop (NaN for the VC; sdc-dob: the
    SDC's blocks with its observers, analysis.linear ``_observer_blocks``)."""
    if controller == "vc":
        return float("nan")
    from slungload import load_scenario
    from slungload.analysis.evaluation import Context, evaluate

    sc = load_scenario("tc1")
    try:
        if controller in ("sdc", "sdc-dob"):
            rep = evaluate(Context.of(sc), "sdc", sc.sdc, with_tilt=False,
                           dob=sc.dob if controller == "sdc-dob" else None)
        else:
            rep = evaluate(Context.of(sc), controller, sc.gains, with_tilt=False)
    except Exception:  # noqa: BLE001 - an unlinearisable loop has no figure
        return float("nan")
    return float(rep.summary_sampled.get("swing_damping", float("nan")))


# --------------------------------------------------------------------------- table
def run_table(workers: int = 2, quick: bool = False, progress=None) -> list[dict]:
    from slungload.report.reproduce import execute

    items = cases(quick)
    recs = execute([p for _, _, p in items], None, workers=workers, keep_result=True, progress=progress)
    return rows_of(items, recs)


def rows_of(items, recs) -> list[dict]:
    """The table's rows from :func:`cases`' (case, controller, plan) and their flown records
    (with their Results)."""
    by = {(case, ctrl): rec for (case, ctrl, _), rec in zip(items, recs)}
    gust_time = 2.0 * GUST_LENGTH / 5.0  # at the 5 m/s airspeed floor
    rows = []
    for (case, ctrl), rec in by.items():
        if case == "calm-move":
            continue
        row = {"case": case, "controller": ctrl, "status": rec.status, "message": rec.message[:80]}
        if rec.result is not None and len(rec.result.t) > 10:
            if case == "gust-hover":
                m = measures(rec.result, GUST_START, fit_from=GUST_START + gust_time)
            elif case == "gust-move":
                calm = by.get(("calm-move", ctrl))
                ref = None
                if calm is not None and calm.result is not None:
                    zc, _ = swing(calm.result)
                    ref = (np.asarray(calm.result.t), np.degrees(zc))
                m = measures(rec.result, GUST_START_MOVE, ref, fit_from=GUST_START_MOVE + gust_time)
            else:
                m = measures(rec.result, 5.0)
                m["settle_s"] = float("nan")
            row.update(m)
        row["damping_linear"] = linear_swing_damping(ctrl)
        rows.append(row)
    return rows


HEAD = ("case", "controller", "status", "peak ζ [°]", "settle < 0.5° [s]", "fitted damping", "fitted ω_d [rad/s]",
        "linearised swing damping", "RMS ζ [°]", "RMS position error [m]")


def cells(r: dict) -> list[str]:
    def f(x, d=2):
        return "—" if x is None or not (isinstance(x, float) and math.isfinite(x)) else f"{x:.{d}f}"
    return [r["case"], LABELS[r["controller"]], r["status"], f(r.get("peak_deg")), f(r.get("settle_s"), 1),
            f(r.get("damping_fit")), f(r.get("omega_fit")), f(r.get("damping_linear")),
            f(r.get("rms_zeta_deg"), 3), f(r.get("rms_pos_m"), 3)]


def intro() -> str:
    return (f"Gust: 1-cosine bump {GUST_AMPLITUDE:g} m/s across the cable plane (north), d_m = {GUST_LENGTH:g} m "
            f"(6 s at the 5 m/s airspeed floor); hover gust at {GUST_START:g} s, mid-move gust at "
            f"{GUST_START_MOVE:g} s of TC1's swing-limited 2° move (measured against the calm flight); "
            f"Dryden: moderate, {DRYDEN_T:g} s hover. hi-fi plant, TC1.")


def markdown(rows: list[dict]) -> str:
    return "\n".join([intro(), "", "| " + " | ".join(HEAD) + " |", "|" + "---|" * len(HEAD)]
                     + ["| " + " | ".join(cells(r)) + " |" for r in rows]) + "\n"


def html_table(rows: list[dict]) -> str:
    import html

    head = "".join(f"<th>{html.escape(h)}</th>" for h in HEAD)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" if k < 3 else f"<td class=num>{html.escape(c)}</td>"
                                    for k, c in enumerate(cells(r))) + "</tr>" for r in rows)
    return (f"<p>{html.escape(intro())} Settle: from the gust's start until |ζ| stays below 0.5°; fitted damping: "
            "a damped sinusoid fitted after the gust has passed; linearised: the swing mode of the sampled "
            f"coupled loop (no model of the VC's PX4 cascade there).</p><table><tr>{head}</tr>{body}</table>")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m slungload.report.disturbance", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="out/tables")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    from slungload.report.reproduce import Progress

    progress = Progress([p for _, _, p in cases(args.quick)], args.workers)
    rows = run_table(args.workers, args.quick, progress)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    md = markdown(rows)
    (out / "disturbance.md").write_text(md)
    import pandas as pd

    pd.DataFrame(rows).to_csv(out / "disturbance.csv", index=False)
    print(md)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
