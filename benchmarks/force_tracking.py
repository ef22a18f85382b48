"""Force tracking of the inner loop (the paper's Assumption 1), before and after calibration.

    python benchmarks/force_tracking.py                 # table + out/force_tracking.png
    python benchmarks/force_tracking.py --out fig.png --t-final 40

Assumption 1: "inner-loop autopilot systems allow the i-th agent to track the desired control
force u_i with sufficient accuracy". Measured here as the steady-state force-tracking error:
the thrust the plant's rotors deliver (``Result.thrust``, NED) minus the force the flight stack
was asked for (``Result.thrust_cmd``: the CTC's u_i, or the VC's thrust-force set-point), as
a percentage of the vehicle's hover thrust |u_bar_i| = 1210.3 N (Lemma 1).

Set-up: the full tc1 plant (two vehicles, the 100 kg load on its elastic cables, BEMT rotors
with coaxial interference, SBUS, motor lag, ISA air) in hover: the reference point held at its
initial value (``reference.offset = 0``), the paper's sensor noise (tc1: 0.5 deg on the Euler
angles, 0.1 deg/s on the rates), ``link.delay = 0`` so that the CTC holds the hover whatever
the link carries (the load's state goes over the link on this branch; with the paper's 0.04 s
on it the CTC does not fly, which is not what is measured here). The first 10 s are dropped
(start-up), the mean is taken over the rest. Each vehicle flies in its real loaded trim (tilted
0.236 rad against the cable's pull), so this is "one vehicle in hover with its share of the
load", with the load's real dynamics rather than a constant force. Both the CTC (the law
Assumption 1 is about) and the VC (a position hold that stays exactly on station) command the
force; the inner loop does not know which.

Maneuvering flight (the second table): the CTC on the quintic reference in the paper's set-up as
``slungload run tc1|tc2 --controller ctc --reference quintic`` flies it (load on board, 0.04 s on
the peers, the paper's noise), for the maps kt, stand_rpm (the hover stand) and stand_inflow
(the wind-tunnel table), plus stand_inflow on quadratic rotors (where every map is exact): the
along-u error low-passed by a 1 s running mean over the span where the reference moves, mean
and max |.| per vehicle (% of the hover thrust), the run's end, t_m and the final CoG error.

Decomposition printed below the table:

- the thrust stand (control/thrust_curve.py): the plant's rotors against the kT model at the
  hover speed, isolated and as a coaxial pair; density (the stack's gamma against the plant's
  ISA density at the vehicle's mean altitude);
- the noise-induced part: the same run with the sensor noise off (the difference is the bias
  that noisy commands through sqrt, the motor lag and T ~ Omega^2 leave);
- the attitude-jitter part: mean |T| (cos theta - 1), theta the angle between delivered and
  commanded thrust (the rest of the error is in the magnitude).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from slungload import load_scenario
from slungload.control.flightstack import density_ratio_at
from slungload.control.thrust_curve import stand_curve, thrust_stand
from slungload.model.geometry import trim_for
from slungload.model.atmosphere import isa_density
from slungload.sim import run

MAPS = ("kt", "stand", "stand_rpm", "stand_inflow")
LABEL = {"kt": "kt (before: paper's kT map)", "stand": "stand (thrust-stand curve)",
         "stand_rpm": "stand_rpm (curve + rpm trim)",
         "stand_inflow": "stand_inflow (curve x inflow table + rpm trim, default)"}
MOVE_MAPS = ("kt", "stand_rpm", "stand_inflow")  # maneuvering flight: before (hover stand) / after
MOVE_CASES = ("tc1", "tc2")  # the CTC on the quintic reference: tc1's 15 m move, tc2's mission
BOUND = 0.2  # [% of hover thrust] issue 12's bar


def hover_scenario(controller: str, thrust_map: str, t_final: float, noise: bool = True):
    over = {"controller": controller, "reference.offset": [0.0, 0.0, 0.0], "link.delay": 0.0,
            "sim.t_final": t_final, "px4.thrust_map": thrust_map}
    if not noise:
        over.update({"sensors.euler_noise_deg": 0.0, "sensors.rate_noise_deg_s": 0.0})
    return load_scenario("tc1", **over)


def tracking(result, t_skip: float, hover_thrust: np.ndarray) -> dict:
    """Steady-state force-tracking error of each vehicle (means over t >= t_skip)."""
    m = result.t >= t_skip
    T, u = result.thrust[m], result.thrust_cmd[m]  # (n, nv, 3) [N]
    un = np.linalg.norm(u, axis=-1)
    Tn = np.linalg.norm(T, axis=-1)
    along = np.einsum("nvk,nvk->nv", T, u) / un - un  # delivered along u minus |u| [N]
    cos = np.clip(np.einsum("nvk,nvk->nv", T, u) / (Tn * un), -1.0, 1.0)
    return {"along_pct": 100 * along.mean(axis=0) / hover_thrust,
            "magnitude_pct": 100 * (Tn - un).mean(axis=0) / hover_thrust,
            "direction_pct": 100 * (Tn * (cos - 1.0)).mean(axis=0) / hover_thrust,
            "axis_N": (T - u).mean(axis=0),
            "t": result.t[m], "along_series_pct": 100 * along / hover_thrust,
            "z_mean": result.r_vehicles[m, :, 2].mean(axis=0), "end": result.end_reason.value}


def running_mean(x: np.ndarray, n: int) -> np.ndarray:
    c = np.cumsum(np.insert(x, 0, 0.0))
    return (c[n:] - c[:-n]) / n


def move_scenario(case: str, thrust_map: str, rotor_model: str = "bemt"):
    """The paper's set-up as the CLI flies it (its reading: load on board, 0.04 s on the peers, the
    paper's noise), CTC, quintic reference; only the inner loop's map (and the rotors) changed."""
    return load_scenario(case, controller="ctc", **{"reference.kind": "quintic", "px4.thrust_map": thrust_map,
                                                    "sim.rotor_model": rotor_model})


def move_tracking(result, hover_thrust: np.ndarray, t_lp: float = 1.0) -> dict:
    """Force-tracking error during the move: the along-u error (% of hover thrust), low-passed by a
    t_lp running mean, over the span where the reference moves (|v_ref| > 1 mm/s; the low-pass
    window lies inside it), per vehicle: mean and max |.|; and the CTC's t_m."""
    from slungload.metrics.indicators import compute_indicators

    T, u = result.thrust, result.thrust_cmd
    un = np.linalg.norm(u, axis=-1)
    along = 100 * (np.einsum("nvk,nvk->nv", T, u) / un - un) / hover_thrust
    moving = np.linalg.norm(result.v_ref.reshape(len(result.t), -1)[:, :3], axis=1) > 1e-3
    n = int(round(t_lp / np.median(np.diff(result.t))))
    lp = np.stack([running_mean(along[:, i], n) for i in range(along.shape[1])], axis=1)
    tl = result.t[n - 1:]
    t0, t1 = (result.t[moving][0], result.t[moving][-1]) if moving.any() else (math.nan, math.nan)
    m = (tl >= t0 + t_lp) & (tl <= t1)
    nan2 = np.full(along.shape[1], math.nan)
    sc = result.scenario
    cog = (sc.vehicle.mass * result.r_vehicles.sum(axis=1) + sc.payload.mass * result.r_load) / sc.total_mass
    return {"mean": lp[m].mean(axis=0) if m.any() else nan2, "max": np.abs(lp[m]).max(axis=0) if m.any() else nan2,
            "span": (t0, t1),
            "t_m": compute_indicators(result).get("t_m", math.nan), "end": result.end_reason.value,
            "cog_err": cog[-1] - result.r_ref[-1].reshape(-1)[:3], "t": tl, "lp": lp}


def stand_report(sc) -> list[str]:
    tr = trim_for(sc)
    gamma = density_ratio_at(sc, float(sc.initial.r_vehicles[0, 2]))
    ro = sc.rotor
    th = float(np.linalg.norm(tr.u_bar[0]))
    om = math.sqrt(th / (gamma * 4 * (ro.kT_up + ro.kT_down)))  # the kT map's hover speed
    Tu, Tl = (a[0] for a in thrust_stand(ro, gamma, [om]))
    iso = ro.__class__(**{**{f: getattr(ro, f) for f in ro.__dataclass_fields__},
                          "coax_lower_from_upper": 0.0, "coax_upper_from_lower": 0.0})
    Iu, Il = (a[0] for a in thrust_stand(iso, gamma, [om]))
    ku, kl = gamma * ro.kT_up * om**2, gamma * ro.kT_down * om**2
    curve = stand_curve(sc, gamma)
    return [
        f"thrust stand at the kT map's hover speed {om:.2f} rad/s, gamma = {gamma:.4f} (ISA at 15 m):",
        f"  kT model            upper {ku:7.2f} N  lower {kl:7.2f} N  pair {ku + kl:7.2f} N",
        f"  BEMT isolated       upper {Iu:7.2f} N ({100 * (Iu / ku - 1):+.2f} %)  lower {Il:7.2f} N "
        f"({100 * (Il / kl - 1):+.2f} %)  pair {100 * ((Iu + Il) / (ku + kl) - 1):+.2f} % (blade element + inflow)",
        f"  BEMT coaxial pair   upper {Tu:7.2f} N ({100 * (Tu / ku - 1):+.2f} %)  lower {Tl:7.2f} N "
        f"({100 * (Tl / kl - 1):+.2f} %)  pair {100 * ((Tu + Tl) / (ku + kl) - 1):+.2f} % "
        f"(coaxial wake: {100 * ((Tu + Tl) / (Iu + Il) - 1):+.2f} % of the isolated pair)",
        f"  stand curve T_pair = {curve.k_pair:.6e} Omega^2: kappa = {curve.kappa:.6f}, fit residual "
        f"{curve.residual:.1e} of the thrust",
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/force_tracking.png", help="figure path (PNG)")
    ap.add_argument("--t-final", type=float, default=40.0, help="run length [s]")
    ap.add_argument("--t-skip", type=float, default=10.0, help="start-up dropped from the means [s]")
    args = ap.parse_args(argv)

    sc0 = hover_scenario("ctc", "kt", args.t_final)
    hover = np.linalg.norm(trim_for(sc0).u_bar, axis=1)  # |u_bar_i| [N]
    res = {}
    for ctrl in ("ctc", "vc"):
        for tm in MAPS:
            res[ctrl, tm, True] = tracking(run(hover_scenario(ctrl, tm, args.t_final)), args.t_skip, hover)
        for tm in ("kt", "stand"):
            res[ctrl, tm, False] = tracking(run(hover_scenario(ctrl, tm, args.t_final, noise=False)),
                                            args.t_skip, hover)

    print(f"tc1 hover, BEMT plant, sensor noise 0.5 deg / 0.1 deg/s, link.delay = 0, means over "
          f"t in [{args.t_skip:g}, {args.t_final:g}] s; % of the hover thrust |u_bar_i| = {hover[0]:.1f} N")
    print(f"{'law':4} {'px4.thrust_map':11} {'vehicle':>7} {'along u [%]':>12} {'|T|-|u| [%]':>12} "
          f"{'tilt [%]':>9} {'mean T - u, NED [N]':>28} {'end':>8}")
    for ctrl in ("ctc", "vc"):
        for tm in MAPS:
            r = res[ctrl, tm, True]
            for i in range(2):
                ax = r["axis_N"][i]
                ok = "" if tm == "kt" else ("  <= 0.2 %" if abs(r["along_pct"][i]) <= BOUND else "  > 0.2 % !")
                print(f"{ctrl:4} {tm:11} {i + 1:>7} {r['along_pct'][i]:+12.3f} {r['magnitude_pct'][i]:+12.3f} "
                      f"{r['direction_pct'][i]:+9.4f}   [{ax[0]:+7.2f} {ax[1]:+7.2f} {ax[2]:+7.2f}] "
                      f"{r['end']:>8}{ok}")
    print()
    for line in stand_report(sc0):
        print(line)
    g_stack = density_ratio_at(sc0, float(sc0.initial.r_vehicles[0, 2]))
    z = res["vc", "kt", True]["z_mean"][0]
    print(f"density: the stack's gamma {g_stack:.6f} (ISA at the initial 15 m); the plant's at the mean "
          f"hover height {-z:.2f} m: {isa_density(-z) / sc0.rotor.rho_ref:.6f} "
          f"({100 * (isa_density(-z) / sc0.rotor.rho_ref / g_stack - 1):+.4f} %)")
    print("noise-induced part (noise on - noise off, along u, vehicle 1):")
    for ctrl in ("ctc", "vc"):
        for tm in ("kt", "stand"):
            on, off = res[ctrl, tm, True]["along_pct"][0], res[ctrl, tm, False]["along_pct"][0]
            print(f"  {ctrl:4} {tm:6} noise off {off:+.3f} %, on {on:+.3f} %: noise {on - off:+.3f} %")

    print()
    print("maneuvering flight: CTC, quintic reference, the paper's set-up (delay 0.04 s on the peers, "
          "paper's noise);")
    print(f"along-u error low-passed by a 1 s running mean over the move, % of the hover thrust; "
          f"t_m = first time |[x; z]| of the CoG stays < 0.25 m")
    print(f"{'case':5} {'rotors':9} {'px4.thrust_map':13} {'move [s]':>12} {'mean v1, v2 [%]':>17} "
          f"{'max |.| v1, v2 [%]':>19} {'end':>8} {'t_m [s]':>8} {'final CoG - ref [m]':>26}")
    moves = {}
    for case in MOVE_CASES:
        sc_c = move_scenario(case, "kt")
        hover_c = np.linalg.norm(trim_for(sc_c).u_bar, axis=1)
        for rm, maps in (("bemt", MOVE_MAPS), ("quadratic", ("stand_inflow",))):
            for tm in maps:
                r = moves[case, rm, tm] = move_tracking(run(move_scenario(case, tm, rm)), hover_c)
                e = r["cog_err"]
                print(f"{case:5} {rm:9} {tm:13} {r['span'][0]:5.1f}-{r['span'][1]:5.1f} "
                      f"{r['mean'][0]:+8.3f} {r['mean'][1]:+7.3f} {r['max'][0]:9.3f} {r['max'][1]:8.3f}  "
                      f"{r['end']:>8} {r['t_m']:8.2f}   [{e[0]:+7.3f} {e[1]:+7.3f} {e[2]:+7.3f}]")

    _figure(res, Path(args.out), args.t_skip, moves)
    print(f"figure: {args.out}")
    return 0


def _figure(res, path: Path, t_skip: float, moves=None) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 10.5), layout="constrained")
    FigureCanvasAgg(fig)
    a1, a2, a3 = fig.subplots(3, 1, height_ratios=[1.4, 1, 1.2])
    colours = {"kt": "tab:red", "stand": "tab:orange", "stand_rpm": "tab:green", "stand_inflow": "tab:blue"}
    for tm in MAPS:
        r = res["ctc", tm, True]
        n = int(round(1.0 / np.median(np.diff(r["t"]))))  # 1 s running mean
        a1.plot(r["t"][n - 1:], running_mean(r["along_series_pct"][:, 0], n), color=colours[tm], label=LABEL[tm])
    a1.axhspan(-BOUND, BOUND, color="0.85", zorder=0, label=f"issue 12's bar, ±{BOUND} %")
    a1.axhline(0.0, color="k", lw=0.6)
    a1.set_xlabel("t [s]")
    a1.set_ylabel("delivered - commanded, along u [% of hover thrust]")
    a1.set_title(f"tc1 hover, CTC, vehicle 1, BEMT plant, paper's sensor noise (1 s running mean; t ≥ {t_skip:g} s)")
    a1.legend(loc="center right", fontsize=8)
    x = np.arange(len(MAPS))
    for k, ctrl in enumerate(("ctc", "vc")):
        vals = [res[ctrl, tm, True]["along_pct"][0] for tm in MAPS]
        bars = a2.bar(x + (k - 0.5) * 0.36, vals, 0.34, label=ctrl.upper(), color=["tab:blue", "tab:gray"][k], zorder=2)
        for b, v in zip(bars, vals):
            a2.annotate(f"{v:+.3f} %", (b.get_x() + b.get_width() / 2, v), ha="center",
                        va="top" if v < 0 else "bottom", fontsize=8)
    a2.axhspan(-BOUND, BOUND, color="0.85", zorder=0)
    a2.axhline(0.0, color="k", lw=0.6)
    a2.set_xticks(x, list(MAPS), fontsize=8)
    a2.set_ylabel("mean error [% of hover]")
    a2.set_ylim(min(-2.2, a2.get_ylim()[0]), 0.5)
    a2.legend(fontsize=8)
    for tm in MOVE_MAPS if moves else ():
        r = moves["tc1", "bemt", tm]
        a3.plot(r["t"], r["lp"][:, 0], color=colours[tm], label=f"{LABEL[tm]}, t_m = {r['t_m']:.1f} s")
    a3.axhspan(-BOUND, BOUND, color="0.85", zorder=0)
    a3.axhline(0.0, color="k", lw=0.6)
    a3.set_xlim(0.0, 30.0)
    a3.set_ylim(-2.0, 1.6)
    a3.set_xlabel("t [s]")
    a3.set_ylabel("along u [% of hover], 1 s mean")
    a3.set_title("tc1 CTC, quintic move (5-15 s), paper's set-up, vehicle 1")
    a3.legend(loc="lower right", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    raise SystemExit(main())
