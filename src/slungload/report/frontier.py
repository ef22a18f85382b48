"""The swing-time frontier: every controller on every reference family, fastest move per swing bound.

``slungload frontier SCENARIO [--zeta-max DEG] [--json] [--out DIR] [--workers N] [--quick]``

For each controller (VC, CTC, SDC) and each reference family

- ``quintic``: minimum-jerk moves of ``reference.duration`` over a range of durations;
- ``px4``: PX4's jerk-limited auto-mode profile over a range of limits (MPC_ACC_HOR = a,
  MPC_JERK_AUTO = 2 a [1/s]);
- ``swing-limited``: the planner of control/shaping.py over a range of swing bounds ζ_plan and
  lead ratios q (``reference.lead_acc_ratio``: how sharply the vehicles may lead the load);
- ``sdc-governor``: the SDC's own governed step (one point: the default budgets), the reference
  the old "SDC vs VC" headline gave the SDC alone,

the hi-fi plant is flown (through report/reproduce.py's ``execute``: one process pool) and
each run reduced to (t_m, max ζ, I_ζ) (metrics/indicators.py). The Pareto fronts (t_m against
max ζ and against I_ζ, non-dominated points of each controller over all its runs) are plotted
with the physical bound: for a move over D across the cable plane at a swing of at most ζ,
t_m ≥ t_hold + 2 sqrt(D / (g tan ζ)) (summed segment by segment for a waypoint mission, each
waypoint adding its hold), and, for a move of duration T, I_ζ ≥ ∫|ẍ|/g dt ≥ 2 D/(g T).

The SDC flies the swing-limited plans with ``reference.pendulum_lead = false``: it adds the same
pendulum lead (h/g) ẍ itself (``sdc.lead = 1``), so every controller's vehicles are asked for
the same motion; with the lead in the reference too it would lead twice.

With ``--zeta-max``: the fastest t_m each controller reaches with max ζ ≤ the bound, and that
bound's t_m floor. JSON: ``{"zeta_max_deg", "bound_s", "best": [{"controller", "reference",
"t_m", "zeta_max", "I_zeta"}, ...]}``, one entry per controller (``bound_s``: the move bound
Σ 2 sqrt(D_k / (g tan ζ_max)), without holds; null entries where no run met the bound).
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slungload.control.shaping import swing_bound_time
from slungload.report.runs import OK, RunPlan
from slungload.scenario.spec import G0

CONTROLLERS = ("vc", "ctc", "sdc")
LABELS = {"vc": "VC", "ctc": "CTC", "sdc": "SDC"}
COLORS = {"vc": "tab:blue", "ctc": "tab:red", "sdc": "tab:green"}
MARKERS = {"quintic": "o", "px4": "s", "swing-limited": "^", "sdc-governor": "D"}

# sweep values per family; single moves (TC1) and waypoint missions (per-segment values)
SWEEP = {
    "quintic": (8.0, 10.0, 12.0, 14.0, 16.0, 20.0),  # duration [s]
    "px4": (0.2, 0.3, 0.45, 0.7, 1.2, 3.0),  # MPC_ACC_HOR [m/s^2], MPC_JERK_AUTO = 2 a
    # (ζ_plan [deg], q = reference.lead_acc_ratio): q = 1 moves the swing no faster than a free
    # pendulum at the bound; larger q is faster and sharper (control/shaping.py)
    "swing-limited": tuple((z, q) for q in (1.0, 3.0, 8.0) for z in (1.25, 1.5, 1.75, 1.9, 2.0, 2.5)),
    "sdc-governor": (0.0,),  # the default budgets (one point)
}
QUICK_SWEEP = {"quintic": (12.0,), "px4": (0.45,), "swing-limited": ((1.5, 1.0),), "sdc-governor": ()}


@dataclass(frozen=True)
class Point:
    controller: str
    family: str
    value: object  # the family's parameter (a duration, a limit, or (ζ_plan, q))
    label: str  # the reference, in words
    status: str
    t_m: float
    zeta_max: float
    I_zeta: float

    @property
    def usable(self) -> bool:
        return self.status == OK and all(math.isfinite(x) for x in (self.t_m, self.zeta_max, self.I_zeta))


def reference_label(family: str, value: float) -> str:
    if family == "quintic":
        return f"quintic {value:g} s"
    if family == "px4":
        return f"px4 a={value:g} m/s^2 j={2 * value:g} m/s^3"
    if family == "swing-limited":
        return f"swing-limited {value[0]:g} deg q={value[1]:g}"
    return "sdc-governor (step)"


def overrides_for(family: str, value: float, controller: str) -> dict:
    """Scenario overrides of one point of a family (on top of the scenario file)."""
    if family == "quintic":
        return {"reference.kind": "quintic", "reference.duration": float(value)}
    if family == "px4":
        return {"reference.kind": "px4", "px4.MPC_ACC_HOR": float(value), "px4.MPC_JERK_AUTO": 2.0 * float(value)}
    if family == "swing-limited":
        over = {"reference.kind": "swing-limited", "reference.zeta_max_deg": float(value[0]),
                "reference.lead_acc_ratio": float(value[1])}
        if controller == "sdc":
            over["reference.pendulum_lead"] = False  # the SDC adds the lead itself (sdc.lead)
        return over
    if family == "sdc-governor":
        return {"reference.kind": "sdc-governor", "reference.base": "step"}
    raise ValueError(f"family = {family!r}: expected one of {', '.join(SWEEP)}")


def frontier_plans(scenario: str, quick: bool = False, controllers=CONTROLLERS) -> list[tuple[str, float, RunPlan]]:
    """(family, value, RunPlan) of every run of one scenario's frontier."""
    sweep = QUICK_SWEEP if quick else SWEEP
    out = []
    for ctrl in controllers:
        for family, values in sweep.items():
            for value in values:
                over = overrides_for(family, value, ctrl)
                v = "-".join(f"{x:g}" for x in value) if isinstance(value, tuple) else f"{value:g}"
                tag = f"{family}-{v}".replace(".", "p")
                out.append((family, value, RunPlan(scenario, ctrl, "step", "hifi", None,
                                                   tuple(sorted(over.items())), tag)))
    return out


# --------------------------------------------------------------------------- fronts and bounds
def pareto_front(xs, ys) -> np.ndarray:
    """Indices of the non-dominated points (both coordinates minimised), sorted by x.

    A point is dominated when another is no worse in both coordinates and better in one. NaN
    points are never on the front.
    """
    x = np.asarray(xs, dtype=float)
    y = np.asarray(ys, dtype=float)
    ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    order = ok[np.lexsort((y[ok], x[ok]))]  # by x, then y
    front, best_y = [], math.inf
    for i in order:
        if y[i] < best_y:
            if front and x[front[-1]] == x[i]:  # same x, lower y: cannot happen after the sort
                continue
            front.append(int(i))
            best_y = y[i]
    return np.array(front, dtype=int)


@dataclass(frozen=True)
class Geometry:
    """What the bounds need: the moves across the cable plane and the time spent holding."""

    distances: tuple  # D_k across the plane per segment [m]
    hold_time: float  # time before/around the moves that no move can save [s]
    in_plane_time: float = 0.0  # [s] the segments within the cable plane at the PX4 limits (not in the bound)

    def move_bound(self, zeta_deg: float) -> float:
        return float(sum(swing_bound_time(d, zeta_deg) for d in self.distances))

    def t_m_floor(self, zeta_deg: float) -> float:
        return self.hold_time + self.move_bound(zeta_deg)

    def I_zeta_floor(self, t_m) -> np.ndarray:
        """min ∫|ζ| dt [deg s] for a maneuver ending at t_m: 2 (Σ sqrt D_k)² / (g T), T = t_m - hold."""
        T = np.asarray(t_m, dtype=float) - self.hold_time
        s = sum(math.sqrt(d) for d in self.distances) ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(T > 0, np.degrees(2.0 * s / (G0 * T)), np.nan)


def scenario_geometry(sc) -> Geometry:
    from slungload.control.improved import formation_frame
    from slungload.model.geometry import trim_for

    frame, _ = formation_frame(trim_for(sc))
    n = frame[:, 0]
    spec = sc.reference
    wps = np.asarray(spec.waypoints, dtype=float).reshape(-1, 3)
    if wps.shape[0]:
        from slungload.control.reference import SCurve, px4_segment_limits

        d = tuple(abs(float(n @ (b - a))) for a, b in zip(wps[:-1], wps[1:]))
        plane = sum(SCurve(float(np.linalg.norm(b - a)), *px4_segment_limits(a, b, sc.px4)).duration
                    for a, b, dk in zip(wps[:-1], wps[1:], d) if dk == 0.0)
        return Geometry(d, spec.t_start + spec.waypoint_hold * wps.shape[0], plane)
    return Geometry((abs(float(n @ np.asarray(spec.offset, dtype=float))),), spec.t_start)


def best_under(points: list[Point], controller: str, zeta_max: float) -> Point | None:
    cand = [p for p in points if p.controller == controller and p.usable and p.zeta_max <= zeta_max]
    return min(cand, key=lambda p: (p.t_m, p.I_zeta)) if cand else None


# --------------------------------------------------------------------------- flying
def fly_frontier(scenario: str, workers: int = 2, quick: bool = False, progress=None,
                 controllers=CONTROLLERS) -> list[Point]:
    from slungload.report.reproduce import execute

    items = frontier_plans(scenario, quick, controllers)
    records = execute([p for _, _, p in items], None, workers=workers, keep_result=False, progress=progress)
    points = []
    for (family, value, plan), rec in zip(items, records):
        ind = rec.indicators
        points.append(Point(plan.variant, family, value, reference_label(family, value), rec.status,
                            float(ind.get("t_m", math.nan)), float(ind.get("zeta_max", math.nan)),
                            float(ind.get("I_zeta", math.nan))))
    return points


def summary(points: list[Point], geometry: Geometry, zeta_max: float) -> dict:
    """The JSON of the issue: bound and the best run per controller under ζ_max."""
    best = []
    for ctrl in CONTROLLERS:
        p = best_under(points, ctrl, zeta_max)
        best.append({"controller": ctrl, "reference": p.label if p else None,
                     "t_m": p.t_m if p else None, "zeta_max": p.zeta_max if p else None,
                     "I_zeta": p.I_zeta if p else None})
    return {"zeta_max_deg": float(zeta_max), "bound_s": geometry.move_bound(zeta_max), "best": best}


# --------------------------------------------------------------------------- figure
def plot_fronts(points: list[Point], geometry: Geometry, title: str, path: Path, zeta_max: float | None = None):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 5))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    for ctrl in CONTROLLERS:
        pts = [p for p in points if p.controller == ctrl and p.usable]
        if not pts:
            if any(p.controller == ctrl for p in points):
                ax1.plot([], [], color=COLORS[ctrl], lw=1.8, label=f"{LABELS[ctrl]}: no run reached t_m")
            continue
        for fam, mk in MARKERS.items():
            sel = [p for p in pts if p.family == fam]
            if sel:
                ax1.scatter([p.t_m for p in sel], [p.zeta_max for p in sel], marker=mk, color=COLORS[ctrl],
                            alpha=0.45, s=28)
                ax2.scatter([p.t_m for p in sel], [p.I_zeta for p in sel], marker=mk, color=COLORS[ctrl],
                            alpha=0.45, s=28)
        t = np.array([p.t_m for p in pts])
        for ax, ys in ((ax1, np.array([p.zeta_max for p in pts])), (ax2, np.array([p.I_zeta for p in pts]))):
            f = pareto_front(t, ys)
            ax.step(t[f], ys[f], where="post", color=COLORS[ctrl], lw=1.8, label=f"{LABELS[ctrl]} front")
    all_t = [p.t_m for p in points if p.usable]
    t_hi = max(all_t) if all_t else geometry.t_m_floor(1.0) + 10
    z = np.linspace(0.3, 10.0, 400)
    tf = np.array([geometry.t_m_floor(zz) for zz in z])
    keep = tf <= t_hi * 1.05
    ax1.plot(tf[keep], z[keep], "k--", lw=1.2, label="physical bound t_hold + Σ 2√(D/(g tan ζ))")
    if geometry.in_plane_time:
        ax1.plot(tf[keep] + geometry.in_plane_time, z[keep], "k:", lw=1.0,
                 label=f"+ in-plane moves at the PX4 limits ({geometry.in_plane_time:.1f} s)")
    tt = np.linspace(geometry.hold_time + 1.0, t_hi * 1.05, 300)
    ax2.plot(tt, geometry.I_zeta_floor(tt), "k--", lw=1.2, label="I_ζ ≥ 2(Σ√D)²/(g (t_m - t_hold))")
    if zeta_max is not None:
        ax1.axhline(zeta_max, color="0.5", lw=0.8, ls=":")
        ax1.axvline(geometry.t_m_floor(zeta_max), color="0.5", lw=0.8, ls=":")
    ax1.set_xlabel("t_m [s]")
    ax1.set_ylabel("max ζ [deg]")
    ax2.set_xlabel("t_m [s]")
    ax2.set_ylabel("I_ζ [deg s]")
    # zoom on the fronts: from the 8° floor to past the slowest move near 1° (far outliers clipped)
    x_lo, x_hi = geometry.t_m_floor(8.0) - 1.0, geometry.t_m_floor(0.8) + 0.25 * geometry.t_m_floor(0.8)
    for ax in (ax1, ax2):
        ax.set_xlim(x_lo, x_hi)
    ax1.set_ylim(0, 8.0)
    near = [p.I_zeta for p in points if p.usable and x_lo <= p.t_m <= x_hi and p.zeta_max <= 8.0]
    ax2.set_ylim(0, 1.2 * max(near + [1.0]))
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title + "  (markers: o quintic, s px4, ^ swing-limited, D sdc-governor)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


# --------------------------------------------------------------------------- CLI
def _text(points, geometry, scenario, zeta_max) -> str:
    lines = [f"Swing-time frontier of {scenario} (hi-fi): {len(points)} runs"]
    lines.append(f"  holds and hover no move can save: {geometry.hold_time:g} s; moves across the cable plane: "
                 + ", ".join(f"{d:g} m" for d in geometry.distances))
    for z in sorted({1.0, 2.0, 3.0} | ({zeta_max} if zeta_max else set())):
        per = ", ".join(f"{swing_bound_time(d, z):.2f}" for d in geometry.distances)
        lines.append(f"  bound at ζ_max = {z:g}°: moves {geometry.move_bound(z):.2f} s "
                     f"(2·sqrt(D/(g·tan ζ)) per move: {per}), t_m ≥ {geometry.t_m_floor(z):.2f} s")
    if geometry.in_plane_time:
        lines.append(f"  (the moves within the cable plane are free in that bound; at the PX4 limits "
                     f"MPC_XY_CRUISE/ACC_HOR/JERK_AUTO they take {geometry.in_plane_time:.2f} s more)")
    lines.append(f"  {'controller':<5} {'reference':<34} {'status':<7} {'t_m [s]':>8} {'max ζ [°]':>9} {'I_ζ [° s]':>9}")
    for p in points:
        lines.append(f"  {LABELS[p.controller]:<5} {p.label:<34} {p.status:<7} {p.t_m:8.2f} {p.zeta_max:9.3f} "
                     f"{p.I_zeta:9.2f}")
    if zeta_max is not None:
        floor = geometry.t_m_floor(zeta_max)
        extra = (f", {floor + geometry.in_plane_time:.2f} s with the in-plane moves at the PX4 limits"
                 if geometry.in_plane_time else "")
        lines.append(f"Fastest t_m with max ζ ≤ {zeta_max:g}° (t_m floor {floor:.2f} s{extra}):")
        for ctrl in CONTROLLERS:
            b = best_under(points, ctrl, zeta_max)
            lines.append(f"  {LABELS[ctrl]:<5} " + (f"{b.t_m:.2f} s ({b.label}; max ζ {b.zeta_max:.3f}°, "
                                                    f"I_ζ {b.I_zeta:.2f} ° s), {b.t_m - floor:+.2f} s from the floor"
                                                    if b else "no run within the bound"))
    return "\n".join(lines)


def cmd_frontier(args) -> int:
    from slungload import load_scenario
    from slungload.cli import dumps  # strict JSON: NaN as null

    sc = load_scenario(args.scenario)
    geometry = scenario_geometry(sc)
    from slungload.report.reproduce import Progress

    progress = Progress([p for _, _, p in frontier_plans(args.scenario, args.quick)], args.workers)
    progress.announce_compile()
    points = fly_frontier(args.scenario, workers=args.workers, quick=args.quick, progress=progress)
    out = Path(args.out) if args.out else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        import csv

        with open(out / f"frontier_{sc.name}.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["controller", "family", "value", "reference", "status", "t_m", "zeta_max", "I_zeta"])
            for p in points:
                w.writerow([p.controller, p.family, p.value, p.label, p.status, p.t_m, p.zeta_max, p.I_zeta])
        plot_fronts(points, geometry, f"{sc.name}: t_m against max ζ and I_ζ, hi-fi",
                    out / f"frontier_{sc.name}.png", args.zeta_max)
        if args.zeta_max is not None:
            (out / f"frontier_{sc.name}.json").write_text(dumps(summary(points, geometry, args.zeta_max)))
    if args.json:
        zeta = args.zeta_max if args.zeta_max is not None else 2.0
        print(dumps(summary(points, geometry, zeta)))
    else:
        print(_text(points, geometry, sc.name, args.zeta_max))
    return 0


def add_frontier_parser(subparsers) -> argparse.ArgumentParser:
    from slungload.argtypes import positive_int

    f = subparsers.add_parser("frontier", help="t_m against swing for every controller and reference family",
                              description="Fly the VC, the CTC and the SDC on every reference family (hi-fi plant)\n"
                                          "and give the fastest t_m per swing bound.\n\n"
                                          "Exit status: 0 done, 2 refused (a bad scenario or option), 4 an output\n"
                                          "could not be written, 130 interrupted, 143 terminated.",
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    f.add_argument("scenario", help="shipped scenario name (tc1, tc2) or a TOML file")
    f.add_argument("--zeta-max", type=float, help="report the fastest t_m with max ζ ≤ this [deg]")
    f.add_argument("--json", action="store_true", help="print the issue-15 JSON (ζ_max 2° unless --zeta-max)")
    f.add_argument("--out", help="write frontier_<scenario>.{csv,png,json} here")
    f.add_argument("--workers", type=positive_int, default=2, help="parallel runs in a process pool (default 2)")
    f.add_argument("--quick", action="store_true", help="one point per family (tests)")
    f.set_defaults(func=cmd_frontier)
    return f


if __name__ == "__main__":  # pragma: no cover
    ap = argparse.ArgumentParser(prog="slungload-frontier")
    add_frontier_parser(ap.add_subparsers(dest="command", required=True))
    sys.exit(cmd_frontier(ap.parse_args(["frontier"] + sys.argv[1:])))
