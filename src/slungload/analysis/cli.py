"""``slungload tune SCENARIO [--controller ctc|sdc] [--json]``: the command line of :mod:`slungload.analysis.tune`.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from slungload.analysis.evaluation import gains_to_dict
from slungload.analysis.tune import OBJECTIVES, TuneSettings, tune


def _print_modes(title, modes):
    print(f"  {title}")
    print(f"    {'real [1/s]':>11} {'imag [rad/s]':>13} {'damping':>8} {'swing':>6}  mode")
    for m in modes:
        if m.eigenvalue.imag < 0 or abs(m.eigenvalue) > 60:
            continue
        im = f"±{m.eigenvalue.imag:.4f}" if m.eigenvalue.imag > 0 else "0"
        print(f"    {m.eigenvalue.real:11.5f} {im:>13} {m.damping:8.4f} {m.shares.get('swing', 0.0):6.2f}  {m.mode}")


def cmd_tune(args) -> int:
    from slungload import load_scenario
    from slungload.argtypes import settings_dict

    sc = load_scenario(args.scenario, **settings_dict(getattr(args, "set", None)))
    st = TuneSettings(cog_time_constant=args.cog_time_constant, tilt_budget_deg=args.tilt_budget,
                      min_stiffness=args.min_stiffness,
                      maxiter=args.maxiter, popsize=args.popsize, seed=args.seed, polish=not args.no_polish,
                      objective=args.objective, min_swing_damping=args.min_swing_damping)
    r = tune(sc, args.controller, st)
    if args.json:
        print(json.dumps({"scenario": sc.name, **r.to_dict()}, indent=2, default=_json_default))
        return 0
    print(r.text)
    print(f"\ntuned gains ({r.controller}):")
    for k, v in gains_to_dict(r.gains).items():
        print(f"  {k} = {np.round(v, 4).tolist() if isinstance(v, list) else v}")
    if r.controller == "sdc":
        poles = {k: v for k, v in r.parameters.items() if k != "slow_force_stiffness"}
        print("  from the poles " + ", ".join(f"{k} = {v:.4f}" for k, v in poles.items()))
        print(f"  slow-force stiffness across the plane: {r.parameters['slow_force_stiffness']:.3f} x PX4's")
    print("")
    loop = r.loop
    what = "sampled loop (link delay, ZOH, actuator lag)" if loop == "sampled" else "continuous loop (no delay)"
    pick = (lambda rep: rep.sampled) if loop == "sampled" else (lambda rep: rep.continuous)
    _print_modes(f"tuned, {what}, |λ| <= 60 1/s:", pick(r.tuned))
    _print_modes(f"{'scenario' if r.controller == 'sdc' else 'paper'} gains, {what}:", pick(r.reference))
    return 0


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, complex):
        return [o.real, o.imag]
    raise TypeError(type(o).__name__)


def add_tune_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``slungload tune SCENARIO [--controller ctc|sdc] [--json]``."""
    p = subparsers.add_parser("tune", help="choose gains on the coupled closed loop (linearised, with delay)")
    p.add_argument("scenario")
    p.add_argument("--controller", choices=["sdc", "ctc"], default="sdc")
    from slungload.argtypes import add_set_option

    add_set_option(p)
    p.add_argument("--cog-time-constant", type=float, default=TuneSettings.cog_time_constant,
                   help="every CoG mode must decay at least this fast [s]")
    p.add_argument("--min-stiffness", type=float, default=TuneSettings.min_stiffness,
                   help="SDC: k_p and k_i across the cable plane at least this fraction of PX4's (0: none)")
    p.add_argument("--tilt-budget", type=float, default=TuneSettings.tilt_budget_deg,
                   help="extra tilt allowed after a 10° swing or a 1 m offset [deg]")
    p.add_argument("--objective", choices=OBJECTIVES, default=TuneSettings.objective,
                   help="damping: maximise the swing modes' damping ratio; settle: minimise the time a released "
                        "10° swing takes to stay below 0.5° (sampled loop), swing damping >= --min-swing-damping")
    p.add_argument("--min-swing-damping", type=float, default=TuneSettings.min_swing_damping,
                   help="--objective settle: the swing modes' damping floor on the sampled loop")
    p.add_argument("--maxiter", type=int, default=TuneSettings.maxiter, help="differential-evolution generations")
    p.add_argument("--popsize", type=int, default=TuneSettings.popsize)
    p.add_argument("--no-polish", action="store_true", help="skip the final L-BFGS-B polish")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_tune)
    return p
