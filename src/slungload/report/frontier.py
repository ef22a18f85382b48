"""The swing-time frontier: every controller on every reference family, fastest move per swing bound.

``slungload frontier SCENARIO [--zeta-max DEG] [--json] [--out DIR] [--workers N] [--quick]``

For each controller (VC, CTC, SDC, SDC-DOB) and each reference family

- ``quintic``: minimum-jerk moves of ``reference.duration`` over a range of durations;
- ``px4``: PX4's jerk-limited auto-mode profile over a range of limits (MPC_ACC_HOR = a,
  MPC_JERK_AUTO = 2 a [1/s]);
- ``swing-limited``: the planner of control/shaping.py over a range of swing bounds ζ_plan and
  lead ratios q (``reference.lead_acc_ratio``: how sharply the vehicles may lead the load);
- ``swing-optimal``: the time-optimal plan under the same bounds (a linear programme,
  control/shaping.py) over ζ_plan, q and the feed-forward preview τ (``reference.preview``: the
  reference's acceleration read τ ahead, for the flight stack's lag; every controller flies the
  same previewed reference, so it is the reference's merit, not a controller's), and three
  points with the suspension points held to the vehicles' authority instead of MPC_ACC_HOR
  (``reference.lead_acc_max = "authority"``, q 30);
- ``closed-loop-optimal``: the time-optimal reference point for the CTC's linearised closed loop
  (control/clplan.py; ``reference.closed_loop = "ctc-lag"`` and ``"ctc-stack"``, the latter with
  ``reference.rest_share = 1`` and with and without ``reference.plan_drag``, the suspension points
  at the vehicles' authority) over ζ_max; the SDC flies it with ``sdc.lead = 0`` (the reference is
  the suspension points' path, already leading the load);
- ``sdc-governor``: the SDC's own governed step (one point: the default budgets), the reference
  the old "SDC vs VC" headline gave the SDC alone,

the hi-fi plant is flown (through report/reproduce.py's ``execute``: one process pool) and
each run reduced to (t_m, max ζ, I_ζ) (metrics/indicators.py). Every run flies the scenario's
noise seed; ``--seeds N`` flies each controller's best under the bound again on N more seeds
(:func:`seed_plans`, :func:`seed_spread`): near the bound the peak swing depends on the noise. The Pareto fronts (t_m against
max ζ and against I_ζ, non-dominated points of each controller over all its runs) are plotted
with the physical bound: for a move over D across the cable plane at a swing of at most ζ,
t_m ≥ t_hold + 2 sqrt(D / (g tan ζ)) (summed segment by segment for a waypoint mission, each
waypoint adding its hold), and, for a move of duration T, I_ζ ≥ ∫|ẍ|/g dt ≥ 2 D/(g T).

The SDC (and the SDC-DOB) flies the swing-limited and swing-optimal plans with ``reference.pendulum_lead = false``: it adds the same
pendulum lead (h/g) ẍ itself (``sdc.lead = 1``), so every controller's vehicles are asked for
the same motion; with the lead in the reference too it would lead twice.

With ``--zeta-max``: the fastest t_m each controller reaches with max ζ ≤ the bound, and that
bound's t_m floor. JSON: ``{"zeta_max_deg", "bound_s", "best": [{"controller", "reference",
"t_m", "zeta_max", "I_zeta"}, ...]}``, one entry per controller (``bound_s``: the move bound
Σ 2 sqrt(D_k / (g tan ζ_max)), without holds; null entries where no run met the bound).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slungload.control.shaping import swing_bound_time
from slungload.report.runs import OK, RunPlan
from slungload.scenario.spec import G0

CONTROLLERS = ("vc", "ctc", "sdc", "sdc-dob")
LABELS = {"vc": "VC", "ctc": "CTC", "sdc": "SDC", "sdc-dob": "SDC-DOB"}
COLORS = {"vc": "tab:blue", "ctc": "tab:red", "sdc": "tab:green", "sdc-dob": "tab:purple"}
OWN_LEAD = ("sdc", "sdc-dob")  # the controllers that add the pendulum lead in their own law (sdc.lead)
MARKERS = {"quintic": "o", "px4": "s", "swing-limited": "^", "swing-optimal": "v", "sdc-governor": "D",
           "closed-loop-optimal": "P"}

# sweep values per family; single moves (TC1) and waypoint missions (per-segment values)
SWEEP = {
    "quintic": (8.0, 10.0, 12.0, 14.0, 16.0, 20.0),  # duration [s]
    "px4": (0.2, 0.3, 0.45, 0.7, 1.2, 3.0),  # MPC_ACC_HOR [m/s^2], MPC_JERK_AUTO = 2 a
    # (ζ_plan [deg], q = reference.lead_acc_ratio): q = 1 moves the swing no faster than a free
    # pendulum at the bound; larger q is faster and sharper (control/shaping.py)
    "swing-limited": tuple((z, q) for q in (1.0, 3.0, 8.0) for z in (1.25, 1.5, 1.75, 1.9, 2.0, 2.5)),
    # (ζ_plan [deg], q, τ = reference.preview [s]): the LP plan, its feed-forward read τ ahead
    "swing-optimal": tuple((z, q, tau) for tau in (0.0, 0.15) for q in (3.0, 8.0) for z in (1.75, 1.85, 2.0))
    # (ζ_plan, q, τ, reference.lead_acc_max): the suspension points held to the vehicles' own
    # authority instead of MPC_ACC_HOR (control/shaping.py), the CTC's bests on it (targeted
    # runs) and the SDC's with its preview and J_p = 4 m/s^3 (here only q 8 with J_p 0)
    + ((1.8, 30.0, 0.0, "authority"), (1.85, 30.0, 0.0, "authority"), (1.9, 30.0, 0.0, "authority")),
    "sdc-governor": (0.0,),  # the default budgets (one point)
    # (ζ_max [deg], reference.closed_loop): the time-optimal reference point for the CTC's
    # linearised loop with the flight stack's lag (control/clplan.py), the suspension points at
    # the vehicles' authority; every controller flies the same reference point
    # (ζ_max, "ctc-stack", reference.rest_share[, reference.plan_drag]): the loop with the flight
    # stack's attitude loop and dead time modelled (analysis/reference_loop.py), the predicted rest
    # at the t_m threshold itself, and the plant's drag on the predicted flight planned for
    "closed-loop-optimal": ((1.9, "ctc-lag"), (1.95, "ctc-lag"), (2.0, "ctc-lag"), (1.93, "ctc-stack", 1.0),
                            (1.95, "ctc-stack", 1.0), (1.93, "ctc-stack", 1.0, True), (1.94, "ctc-stack", 1.0, True),
                            (1.96, "ctc-stack", 1.0, True),
                            # [, reference.rest_swing_deg]: no residual swing for the mission's next segment (TC2)
                            (1.75, "ctc-stack", 1.0, False, 0.05), (1.8, "ctc-stack", 1.0, False, 0.05)),
}
QUICK_SWEEP = {"quintic": (12.0,), "px4": (0.45,), "swing-limited": ((1.5, 1.0),), "swing-optimal": (),
               "sdc-governor": (), "closed-loop-optimal": ()}
# `slungload reproduce`'s reduced grid (13 runs per controller and case instead of 56; TC2 without
# the closed-loop-optimal pair): points of every family on the full sweep's fronts of TC1 and TC2,
# and each controller's best at 2° there (VC swing-limited 1.5° q 8, CTC closed-loop-optimal 1.96°
# ctc-stack with the drag, SDC and SDC-DOB swing-optimal 1.75° q 3 with the preview); the full
# sweep stays `slungload frontier`'s
REPRODUCE_SWEEP = {
    "quintic": (12.0, 20.0),
    "px4": (0.7,),
    "swing-limited": ((1.5, 3.0), (1.75, 3.0), (2.0, 3.0), (1.5, 8.0), (1.75, 8.0)),
    # the targeted runs' bests on the time-optimal plan (docs/improved-controller.md): CTC 1.85° q 8,
    # SDC 1.75° q 3 with its 0.15 s preview; the CTC's best at the vehicles' authority (1.85° q 30)
    "swing-optimal": ((1.85, 8.0, 0.0), (1.75, 3.0, 0.15), (1.85, 30.0, 0.0, "authority")),
    "sdc-governor": (),
    "closed-loop-optimal": ((1.9, "ctc-lag"), (1.96, "ctc-stack", 1.0, True)),
}
REPRODUCE_ZETA_MAX = 2.0  # [deg] the bound of reproduce's best-at table (the issue's)
# [s] reproduce's run lengths: past the slowest t_m of this grid on the full sweep (TC1 32.6 s,
# TC2 115.1 s), shorter than the scenario files' 60 and 150 s; a run that has not met the t_m
# criterion by then is no point of the front (the table counts the runs that met it)
REPRODUCE_T_FINAL = {"tc1": 40.0, "tc2": 125.0}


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
        # t_m > 0: a run cut short before its move began (reproduce --t-final) has no maneuver time
        return (self.status == OK and all(math.isfinite(x) for x in (self.t_m, self.zeta_max, self.I_zeta))
                and self.t_m > 0)


def reference_label(family: str, value: float) -> str:
    if family == "quintic":
        return f"quintic {value:g} s"
    if family == "px4":
        return f"px4 a={value:g} m/s^2 j={2 * value:g} m/s^3"
    if family == "swing-limited":
        return f"swing-limited {value[0]:g} deg q={value[1]:g}"
    if family == "swing-optimal":
        lead = f" lead_acc_max={value[3]}" if len(value) > 3 else ""
        return f"swing-optimal {value[0]:g} deg q={value[1]:g} preview={value[2]:g} s{lead}"
    if family == "closed-loop-optimal":
        rest = f" rest_share={value[2]:g}" if len(value) > 2 else ""
        drag = " plan_drag" if len(value) > 3 and value[3] else ""
        swing = f" rest_swing={value[4]:g} deg" if len(value) > 4 else ""
        return f"closed-loop-optimal {value[0]:g} deg loop={value[1]}{rest}{drag}{swing} lead_acc_max=authority"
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
        if controller in OWN_LEAD:
            over["reference.pendulum_lead"] = False  # the SDC adds the lead itself (sdc.lead)
        return over
    if family == "swing-optimal":
        over = {"reference.kind": "swing-optimal", "reference.zeta_max_deg": float(value[0]),
                "reference.lead_acc_ratio": float(value[1]), "reference.preview": float(value[2])}
        if len(value) > 3:  # the suspension points' bound (default MPC_ACC_HOR)
            over["reference.lead_acc_max"] = value[3]
        if controller in OWN_LEAD:
            over["reference.pendulum_lead"] = False
        return over
    if family == "sdc-governor":
        return {"reference.kind": "sdc-governor", "reference.base": "step"}
    if family == "closed-loop-optimal":
        over = {"reference.kind": "closed-loop-optimal", "reference.zeta_max_deg": float(value[0]),
                "reference.closed_loop": value[1], "reference.lead_acc_max": "authority"}
        if len(value) > 2:
            over["reference.rest_share"] = float(value[2])
        if len(value) > 3:
            over["reference.plan_drag"] = bool(value[3])
        if len(value) > 4:
            over["reference.rest_swing_deg"] = float(value[4])
        if controller in OWN_LEAD:
            over["sdc.lead"] = 0.0  # the reference is the suspension points' path already: no second lead
        return over
    raise ValueError(f"family = {family!r}: expected one of {', '.join(SWEEP)}")


def _is_mission(scenario: str) -> bool:
    from slungload import load_scenario

    return len(load_scenario(scenario).reference.waypoints) > 0


def frontier_plans(scenario: str, quick: bool = False, controllers=CONTROLLERS, sweep: dict | None = None,
                   t_final: float | None = None) -> list[tuple[str, float, RunPlan]]:
    """(family, value, RunPlan) of every run of one scenario's frontier (``sweep``: default
    :data:`SWEEP`, :data:`QUICK_SWEEP` with ``quick``; ``t_final``: None, the scenario's)."""
    if sweep is None:
        sweep = QUICK_SWEEP if quick else SWEEP
    out = []
    mission = _is_mission(scenario)
    for ctrl in controllers:
        for family, values in sweep.items():
            for value in values:
                if mission and family == "closed-loop-optimal" and len(value) > 3 and value[3]:
                    # a mission flies no plan_drag point: the fixed point re-plans every segment
                    # three times (12 min for TC2's on the 2-core machine, 1 for TC1's move), and
                    # on TC2 it overshot more than the drag-free plan (2.71° at 1.94°)
                    continue
                over = overrides_for(family, value, ctrl)
                v = "-".join(x if isinstance(x, str) else f"{x:g}" for x in value) \
                    if isinstance(value, tuple) else f"{value:g}"
                tag = f"{family}-{v}".replace(".", "p")
                out.append((family, value, RunPlan(scenario, ctrl, "step", "hifi", t_final,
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
    return points_of(items, records)


def points_of(items, records) -> list[Point]:
    """One :class:`Point` per (family, value, plan) of :func:`frontier_plans` and its flown record."""
    points = []
    for (family, value, plan), rec in zip(items, records):
        ind = rec.indicators
        points.append(Point(plan.variant, family, value, reference_label(family, value), rec.status,
                            float(ind.get("t_m", math.nan)), float(ind.get("zeta_max", math.nan)),
                            float(ind.get("I_zeta", math.nan))))
    return points


def summary(points: list[Point], geometry: Geometry, zeta_max: float, spread: dict | None = None) -> dict:
    """The JSON of the issue: bound and the best run per controller under ζ_max (with ``spread``,
    :func:`seed_spread`'s entry of each controller as its "seeds")."""
    best = []
    for ctrl in CONTROLLERS:
        p = best_under(points, ctrl, zeta_max)
        entry = {"controller": ctrl, "reference": p.label if p else None,
                 "t_m": p.t_m if p else None, "zeta_max": p.zeta_max if p else None,
                 "I_zeta": p.I_zeta if p else None}
        if spread is not None and ctrl in spread:
            entry["seeds"] = spread[ctrl]
        best.append(entry)
    return {"zeta_max_deg": float(zeta_max), "bound_s": geometry.move_bound(zeta_max), "best": best}


def seed_plans(items, points: list[Point], zeta_max: float, seeds: int) -> list[tuple[str, object, RunPlan]]:
    """(family, value, RunPlan) as :func:`frontier_plans` gives them: each controller's best under
    ζ_max flown again on ``sim.seed`` = base + 1 .. base + ``seeds`` (base: the scenario's seed,
    the sweep's): the same reference, plant and disturbances, other sensor-noise and link-loss draws."""
    from slungload import load_scenario

    out = []
    for ctrl in CONTROLLERS:
        b = best_under(points, ctrl, zeta_max)
        if b is None:
            continue
        plan = next(pl for fam, val, pl in items if pl.variant == ctrl and fam == b.family and val == b.value)
        base = int(load_scenario(plan.test_case).sim.seed)
        for k in range(1, seeds + 1):
            over = tuple(sorted({**dict(plan.overrides), "sim.seed": base + k}.items()))
            out.append((b.family, b.value, dataclasses.replace(plan, overrides=over, tag=f"{plan.tag}-seed{base + k}")))
    return out


def seed_spread(best: list[Point], extra: list[Point], zeta_max: float) -> dict:
    """{controller: {"n", "within", "t_m", "zeta_max", "I_zeta"}}: over the sweep's run of each best
    and its re-flights on other seeds (``extra``), how many stay within ζ_max (and meet t_m), and the
    min/median/max of each indicator over the runs that met t_m."""
    out = {}
    for b in best:
        runs = [b] + [p for p in extra if p.controller == b.controller]
        ok = [p for p in runs if p.usable]
        stats = {}
        for key in ("t_m", "zeta_max", "I_zeta"):
            v = np.array([getattr(p, key) for p in ok])
            stats[key] = ({"min": float(v.min()), "median": float(np.median(v)), "max": float(v.max())}
                          if v.size else None)
        out[b.controller] = {"n": len(runs), "within": sum(p.zeta_max <= zeta_max for p in ok), **stats}
    return out


def fly_seeds(seed_items, points: list[Point], zeta_max: float, workers: int, progress=None) -> dict:
    """:func:`seed_spread` of the sweep's ``points`` and the flights of ``seed_items`` (:func:`seed_plans`)."""
    from slungload.report.reproduce import execute

    records = execute([p for _, _, p in seed_items], None, workers=workers, keep_result=False, progress=progress)
    best = [b for b in (best_under(points, c, zeta_max) for c in CONTROLLERS) if b is not None]
    return seed_spread(best, points_of(seed_items, records), zeta_max)


# --------------------------------------------------------------------------- figure
def plot_fronts(points: list[Point], geometry: Geometry, title: str, path: Path, zeta_max: float | None = None):
    from slungload.report.figures import _new_figure, save_png

    fig, axes = _new_figure(1, 2, size=(12, 5))
    ax1, ax2 = axes[0]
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
    # zoom on the fronts: from the 4° floor (the bound's steep part) to just past the slowest run
    # drawn (max ζ <= 8°), at most to 1.25 x the 0.8° floor (far outliers clipped)
    x_lo = geometry.t_m_floor(4.0) - 1.0
    drawn = [p.t_m for p in points if p.usable and p.zeta_max <= 8.0]
    x_hi = min(max(drawn, default=geometry.t_m_floor(0.8)) + 0.1 * (geometry.t_m_floor(0.8) - x_lo),
               1.25 * geometry.t_m_floor(0.8))
    x_hi = max(x_hi, geometry.t_m_floor(1.0))
    for ax in (ax1, ax2):
        ax.set_xlim(x_lo, x_hi)
    ax1.set_ylim(0, 8.0)
    near = [p.I_zeta for p in points if p.usable and x_lo <= p.t_m <= x_hi and p.zeta_max <= 8.0]
    ax2.set_ylim(0, 1.2 * max(near + [1.0]))
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")  # below the bound: no run can be there
    names = {"o": "o", "s": "s", "^": "^", "v": "v", "D": "D", "P": "P"}
    fams = [f"{names[mk]} {fam}" for fam, mk in MARKERS.items() if any(p.family == fam for p in points)]
    fig.suptitle(f"{title}  (markers: {', '.join(fams)})", fontsize=9)
    return save_png(fig, path)


# --------------------------------------------------------------------------- best-at table (reproduce)
def best_rows(points: list[Point], geometry: Geometry, case: str, zeta_max: float) -> list[dict]:
    """One row per controller: its fastest t_m with max ζ ≤ ``zeta_max``, beside the bound."""
    floor = geometry.t_m_floor(zeta_max)
    rows = []
    for ctrl in CONTROLLERS:
        b = best_under(points, ctrl, zeta_max)
        rows.append({"case": case, "zeta_max_deg": float(zeta_max), "bound_s": geometry.move_bound(zeta_max),
                     "t_m_floor_s": floor, "in_plane_s": geometry.in_plane_time, "controller": ctrl,
                     "runs": sum(p.controller == ctrl for p in points),
                     "runs_with_t_m": sum(p.controller == ctrl and p.usable for p in points),
                     "reference": b.label if b else None, "t_m": b.t_m if b else math.nan,
                     "zeta_max": b.zeta_max if b else math.nan, "I_zeta": b.I_zeta if b else math.nan,
                     "over_floor_s": (b.t_m - floor) if b else math.nan})
    return rows


BEST_HEAD = ("case", "bound 2√(D/(g tan ζ)) [s]", "t_m floor [s]", "controller", "runs with t_m", "reference",
             "t_m [s]", "max ζ [°]", "I_ζ [° s]", "over the floor [s]")


def best_cells(r: dict) -> list[str]:
    def f(x, d=2):
        return "—" if x is None or not math.isfinite(x) else f"{x:.{d}f}"
    floor = f(r["t_m_floor_s"])
    if r["in_plane_s"]:
        floor += f" ({r['t_m_floor_s'] + r['in_plane_s']:.2f} with the in-plane moves)"
    return [r["case"], f(r["bound_s"]), floor, LABELS[r["controller"]], f"{r['runs_with_t_m']}/{r['runs']}",
            r["reference"] or "no run within the bound",
            f(r["t_m"]), f(r["zeta_max"], 3), f(r["I_zeta"], 1), f(r["over_floor_s"])]


def best_intro(zeta_max: float, sweep: dict) -> str:
    n = sum(len(v) for v in sweep.values())
    what = "reproduce's reduced grid" if sweep is REPRODUCE_SWEEP else "grid"
    return (f"Fastest t_m with max ζ ≤ {zeta_max:g}° per controller, hi-fi plant, every controller on the same "
            f"references: {n} per controller and case ({what}: "
            + "; ".join(f"{fam} {', '.join(reference_label(fam, v).split(' ', 1)[1] for v in vals)}"
                        for fam, vals in sweep.items() if vals)
            + ("; " + "; ".join(c + " without " + ", ".join(fams) for c, fams in REPRODUCE_SKIP.items())
               if sweep is REPRODUCE_SWEEP and REPRODUCE_SKIP else "")
            + f"). The full sweep ({sum(len(v) for v in SWEEP.values())} per controller): "
              "`slungload frontier CASE --zeta-max 2`. Bound: "
              "2·sqrt(D/(g·tan ζ_max)) per move across the cable plane; t_m floor: the bound plus the holds. "
              "One noise seed per run (the scenario's sim.seed); near the bound the peak swing varies with it "
              "(the CTC's by ±0.04° on TC1), `slungload frontier CASE --zeta-max 2 --seeds N` flies each best "
              "on N more seeds.")


def best_markdown(rows: list[dict], zeta_max: float, sweep: dict) -> str:
    lines = [f"# The swing-time frontier: fastest t_m with max ζ ≤ {zeta_max:g}°", "", best_intro(zeta_max, sweep), "",
             "| " + " | ".join(BEST_HEAD) + " |", "|" + "---|" * len(BEST_HEAD)]
    lines += ["| " + " | ".join(best_cells(r)) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def best_html(rows: list[dict], zeta_max: float, sweep: dict) -> str:
    import html

    head = "".join(f"<th>{html.escape(h)}</th>" for h in BEST_HEAD)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" if k in (0, 3, 5) else
                                    f"<td class=num>{html.escape(c)}</td>" for k, c in enumerate(best_cells(r)))
                   + "</tr>" for r in rows)
    return f"<p>{html.escape(best_intro(zeta_max, sweep))}</p><table><tr>{head}</tr>{body}</table>"


REPRODUCE_CASES = ("tc1", "tc2")
# families reproduce leaves out of a case: TC2's closed-loop-optimal plans are an LP per segment
# (minutes per plan, 12 with the drag) and reproduce's two points exceed the 2° bound there (each
# segment leaves its swing to the next: the CTC peaks at 2.46° on ctc-lag 1.9°); `slungload
# frontier tc2` flies the whole family, with the rest_swing points that hold it (74.39 s at 1.969°,
# docs/improved-controller.md)
REPRODUCE_SKIP = {"tc2": ("closed-loop-optimal",)}


def reproduce_items(quick: bool = False, t_final: float | None = None, overrides=()) -> dict:
    """{case: [(family, value, RunPlan), ...]}: reproduce's frontier runs (:data:`REPRODUCE_SWEEP`;
    with ``quick`` :data:`QUICK_SWEEP`, shortened), ``overrides`` applied under each family's own."""
    from slungload.report.reproduce import QUICK_T_FINAL

    out = {}
    for case in REPRODUCE_CASES:
        length = t_final if t_final is not None else (QUICK_T_FINAL[case] if quick else REPRODUCE_T_FINAL[case])
        items = [it for it in frontier_plans(case, sweep=QUICK_SWEEP if quick else REPRODUCE_SWEEP, t_final=length)
                 if it[0] not in REPRODUCE_SKIP.get(case, ())]
        base = dict(overrides)
        out[case] = [(fam, val, dataclasses.replace(plan, overrides=tuple(sorted({**base, **dict(plan.overrides)}
                                                                                 .items()))))
                     for fam, val, plan in items]
    return out


def reproduce_section(items: dict, records, figures_dir: Path, quick: bool = False):
    """(rows, markdown, html body, figure paths) of reproduce's frontier section from the flown
    ``records`` (in :func:`reproduce_items`' order, case by case)."""
    from slungload import load_scenario
    from slungload.report.html import _img

    sweep = QUICK_SWEEP if quick else REPRODUCE_SWEEP
    rows, figs, k = [], [], 0
    body_figs = ""
    for case, its in items.items():
        recs = records[k:k + len(its)]
        k += len(its)
        points = points_of(its, recs)
        geometry = scenario_geometry(load_scenario(case))
        rows += best_rows(points, geometry, case, REPRODUCE_ZETA_MAX)
        fig = plot_fronts(points, geometry, f"{case}: t_m against max ζ and I_ζ, hi-fi, reproduce's reduced grid",
                          figures_dir / f"frontier_{case}.png", REPRODUCE_ZETA_MAX)
        figs.append(fig)
        body_figs += (f"<figure>{_img(fig, f'frontier {case}')}<figcaption>{case}: each controller's runs "
                      "(markers by reference family) and its Pareto front, t_m against max ζ (left) and I_ζ "
                      f"(right), with the physical bound (dashed). File <code>{fig.name}</code>.</figcaption></figure>")
    return (rows, best_markdown(rows, REPRODUCE_ZETA_MAX, sweep), best_html(rows, REPRODUCE_ZETA_MAX, sweep)
            + body_figs, figs)


# --------------------------------------------------------------------------- CLI
def _text(points, geometry, scenario, zeta_max, spread: dict | None = None) -> str:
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
        if spread:
            lines.append(f"The same bests on {max(v['n'] for v in spread.values())} seeds (sim.seed: the sensor noise "
                         "and link-loss draws; the sweep's run is the first):")
            for ctrl in CONTROLLERS:
                sp = spread.get(ctrl)
                if sp is None:
                    continue
                z, t = sp["zeta_max"], sp["t_m"]
                lines.append(f"  {LABELS[ctrl]:<5} within {zeta_max:g}° on {sp['within']} of {sp['n']}"
                             + (f"; max ζ {z['min']:.3f} / {z['median']:.3f} / {z['max']:.3f}° (min / median / max),"
                                f" t_m {t['min']:.2f} / {t['median']:.2f} / {t['max']:.2f} s" if z else "; no run met t_m"))
    return "\n".join(lines)


def cmd_frontier(args) -> int:
    from slungload import load_scenario
    from slungload.cli import dumps  # strict JSON: NaN as null

    sc = load_scenario(args.scenario)
    geometry = scenario_geometry(sc)
    from slungload.report.reproduce import Progress

    items = frontier_plans(args.scenario, args.quick)
    progress = Progress([p for _, _, p in items], args.workers)
    progress.announce_compile()
    points = fly_frontier(args.scenario, workers=args.workers, quick=args.quick, progress=progress)
    zeta = args.zeta_max if args.zeta_max is not None else 2.0
    spread = None
    if args.seeds:
        seed_items = seed_plans(items, points, zeta, args.seeds)
        spread = fly_seeds(seed_items, points, zeta, args.workers,
                           progress=Progress([p for _, _, p in seed_items], args.workers))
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
            (out / f"frontier_{sc.name}.json").write_text(dumps(summary(points, geometry, args.zeta_max, spread)))
    if args.json:
        print(dumps(summary(points, geometry, zeta, spread)))
    else:
        print(_text(points, geometry, sc.name, zeta if spread else args.zeta_max, spread))
    return 0


def add_frontier_parser(subparsers) -> argparse.ArgumentParser:
    from slungload.argtypes import nonneg_int, positive_int

    f = subparsers.add_parser("frontier", help="t_m against swing for every controller and reference family",
                              description="Fly the VC, the CTC, the SDC and the SDC-DOB on every reference family (hi-fi plant)\n"
                                          "and give the fastest t_m per swing bound "
                                          f"({sum(len(v) for v in SWEEP.values()) * len(CONTROLLERS)} runs: quintic durations, PX4 limits,\n"
                                          "swing-limited and swing-optimal plans, the SDC governor) beside the physical bound.\n\n"
                                          "Exit status: 0 done, 2 refused (a bad scenario or option), 4 an output\n"
                                          "could not be written, 130 interrupted, 143 terminated.",
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    f.add_argument("scenario", help="shipped scenario name (tc1, tc2) or a TOML file")
    f.add_argument("--zeta-max", type=float, help="report the fastest t_m with max ζ ≤ this [deg]")
    f.add_argument("--json", action="store_true", help="print the issue-15 JSON (ζ_max 2° unless --zeta-max)")
    f.add_argument("--out", help="write frontier_<scenario>.{csv,png,json} here")
    f.add_argument("--workers", type=positive_int, default=2, help="parallel runs in a process pool (default 2)")
    f.add_argument("--quick", action="store_true", help="one point per family (tests)")
    f.add_argument("--seeds", type=nonneg_int, default=0, metavar="N",
                   help="fly each controller's best under the bound again on N more seeds (sim.seed + 1 .. + N) "
                        "and report how many stay within it (default 0)")
    f.set_defaults(func=cmd_frontier)
    return f


if __name__ == "__main__":  # pragma: no cover
    ap = argparse.ArgumentParser(prog="slungload-frontier")
    add_frontier_parser(ap.add_subparsers(dest="command", required=True))
    sys.exit(cmd_frontier(ap.parse_args(["frontier"] + sys.argv[1:])))
