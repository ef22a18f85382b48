"""Two studies of the SDC quoted in docs/improved-controller.md, hi-fi plant, paper's noise and delay.

    python benchmarks/improved_studies.py budget      # governor budget across the plane vs the bar
    python benchmarks/improved_studies.py ablation    # what each term of the SDC is worth
    python benchmarks/improved_studies.py timing      # µs per 100 Hz update (SDC, CTC)

``budget``: TC1 and TC2 with the quintic reference for acc_max across the cable plane (the
swing direction) from 0.2 to 0.8 m/s^2, everything else as shipped, against the VC.
``ablation``: TC1 (quintic, step, a released 10° swing, moderate turbulence) with one term of
the SDC removed at a time.
"""
from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor

KEYS = ("t_m", "I_zeta", "zeta_av", "zeta_max")


def fly(job: dict) -> dict:
    from slungload import load_scenario
    from slungload.metrics.indicators import compute_indicators
    from slungload.sim import run

    over = {"reference.kind": job["ref"], "sim.t_final": 60.0 if job["tc"] == "tc1" else 150.0,
            "controller": job["controller"], **job["over"]}
    sc = load_scenario(job["tc"], **over)
    res = run(sc)
    ind = compute_indicators(res)
    import numpy as np

    from slungload.metrics.indicators import RAD2DEG, swing, trapezoid

    zeta = np.abs(swing(res)[0]) * RAD2DEG
    above = np.flatnonzero(zeta > 1.0)
    return {**job, "end": res.end_reason.value, **{k: float(ind[k]) for k in KEYS},
            "I_zeta_run": trapezoid(res.t, zeta), "t_below_1deg": float(res.t[above[-1]]) if above.size else 0.0}


def _run(jobs, workers):
    with ProcessPoolExecutor(workers) as ex:
        return list(ex.map(fly, jobs))


def budget(workers: int) -> str:
    jobs = [{"tc": tc, "ref": "quintic", "controller": "vc", "over": {}, "label": "VC"} for tc in ("tc1", "tc2")]
    for a in (0.2, 0.3, 0.45, 0.6, 0.8):
        for tc in ("tc1", "tc2"):
            jobs.append({"tc": tc, "ref": "quintic", "controller": "sdc", "label": f"{a:g}",
                         "over": {"sdc.acc_max": [a, 2.0, 0.5], "sdc.jerk_max": [max(1.0, 1.6 * a), 4.0, 2.0]}})
    res = _run(jobs, workers)
    vc = {r["tc"]: r for r in res if r["controller"] == "vc"}
    lines = ["| acc_max across [m/s²] | quasi-static swing [deg] | TC1 t_m [s] | TC1 I_ζ | TC1 ζ_av | TC1 bar "
             "| TC2 t_m [s] | TC2 I_ζ | TC2 ζ_av | TC2 bar |", "|---|---|---|---|---|---|---|---|---|---|"]
    import math

    rows = {}
    for r in res:
        rows.setdefault(r["label"], {})[r["tc"]] = r
    for label, by_tc in rows.items():
        cells = []
        for tc in ("tc1", "tc2"):
            r, v = by_tc[tc], vc[tc]
            if label == "VC":
                cells += [f"{r['t_m']:.1f}", f"{r['I_zeta']:.1f}", f"{r['zeta_av']:.2f}", "-"]
                continue
            ok = (r["I_zeta"] <= 0.4 * v["I_zeta"] and r["zeta_av"] <= 0.4 * v["zeta_av"] and r["t_m"] <= v["t_m"])
            cells += [f"{r['t_m']:.1f}", f"{r['I_zeta']:.1f}", f"{r['zeta_av']:.2f}", "yes" if ok else "NO"]
        qs = "-" if label == "VC" else f"{math.degrees(math.atan(float(label) / 9.80665)):.2f}"
        lines.append(f"| {label} | {qs} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


ABLATIONS = [
    ("SDC as shipped", {}),
    ("no swing-rate gain (k_swing = 0)", {"sdc.k_swing": 0.0}),
    ("no swing feedback (k_swing = k_swing_p = 0)", {"sdc.k_swing": 0.0, "sdc.k_swing_p": 0.0}),
    ("no lead (lead = 0)", {"sdc.lead": 0.0}),
    ("no integral (integral_limit = 0)", {"sdc.integral_limit": 0.0}),
    ("no prediction over the delay", {"sdc.predict": False}),
    ("no governor (budgets inf)", {"sdc.acc_max": "inf", "sdc.vel_max": "inf", "sdc.jerk_max": "inf"}),
    ("link mode 'uniform' (own state late too)", {"link.mode": "uniform"}),
]


RELEASE_DEG = 10.0  # the released swing of the ablation [deg]


def _release_offset(deg: float) -> list:
    """initial.load_offset that turns TC1's load about the vehicles' line by ``deg`` (cables unstretched)."""
    import math

    from slungload import load_scenario
    from slungload.control.improved import formation_frame
    from slungload.model.geometry import trim_for

    _, h = formation_frame(trim_for(load_scenario("tc1")))
    th = math.radians(deg)
    return [h * math.sin(th), 0.0, -h * (1.0 - math.cos(th))]


def ablation(workers: int) -> str:
    """TC1: quintic, step, a released 10° swing (reference at rest, 30 s) and moderate turbulence."""
    cases = [("quintic", {}), ("step", {}),
             ("release", {"reference.offset": [0.0, 0.0, 0.0], "initial.load_offset": _release_offset(RELEASE_DEG),
                          "sim.t_final": 30.0}),
             ("dryden", {"wind.kind": "dryden", "wind.turbulence": "moderate"})]
    jobs = []
    for label, over in ABLATIONS:
        over = {k: ([float("inf")] * 3 if v == "inf" else v) for k, v in over.items()}
        for case, extra in cases:
            ref = "quintic" if case in ("quintic", "dryden") else "step"
            jobs.append({"tc": "tc1", "ref": ref, "controller": "sdc", "over": {**over, **extra}, "label": label,
                         "case": case})
    res = _run(jobs, workers)
    lines = ["| TC1 | quintic: t_m [s], I_ζ [deg s], ζ_av [deg], ζ_max [deg] | step: t_m, I_ζ, ζ_av, ζ_max | "
             f"released {RELEASE_DEG:g}° swing: below 1° after [s], ∫\\|ζ\\| 30 s [deg s] | "
             "moderate turbulence: ∫\\|ζ\\| 60 s [deg s], ζ_max [deg] |", "|---|---|---|---|---|"]
    by = {}
    for r in res:
        by.setdefault(r["label"], {})[r["case"]] = r

    def mv(r):
        if r["end"] != "time_up":
            return r["end"]
        return f"{r['t_m']:.2f}, {r['I_zeta']:.1f}, {r['zeta_av']:.3f}, {r['zeta_max']:.2f}"

    for label, _ in ABLATIONS:
        b = by[label]
        rel, dry = b["release"], b["dryden"]
        lines.append(f"| {label} | {mv(b['quintic'])} | {mv(b['step'])} | "
                     f"{rel['t_below_1deg']:.1f}, {rel['I_zeta_run']:.1f} | {dry['I_zeta_run']:.1f}, {dry['zeta_max']:.2f} |")
    return "\n".join(lines)


def timing() -> str:
    import numpy as np

    from slungload import load_scenario
    from slungload.control.ctc import CooperativeTransportController
    from slungload.control.improved import SwingDampingController
    from slungload.control.interfaces import FormationView, ReferenceSample
    from slungload.model.geometry import initial_load_position

    sc = load_scenario("tc1")
    rv = np.array(sc.initial.r_vehicles, float)
    rl = initial_load_position(sc)
    views = [FormationView(0.0, rv, np.zeros((2, 3)), rl, np.zeros(3))] * 2
    ref = ReferenceSample(np.array([0.1, 0.0, -11.3]), np.zeros(3), np.zeros(3))
    out = []
    for cls in (SwingDampingController, CooperativeTransportController):
        c = cls(sc)
        c.update(0.0, views, ref)
        best = float("inf")
        for rep in range(5):
            n = 5000
            t0 = time.perf_counter()
            for k in range(1, n):
                c.update(rep * 100.0 + k * 0.01, views, ref)
            best = min(best, (time.perf_counter() - t0) / (n - 1))
        out.append(f"{cls.__name__}: {best * 1e6:.1f} µs per update (both vehicles, best of 5 x 5000)")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study", choices=["budget", "ablation", "timing"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    text = {"budget": lambda: budget(args.workers), "ablation": lambda: ablation(args.workers),
            "timing": timing}[args.study]()
    print(json.dumps({"study": args.study, "table": text}) if args.json else text)
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
