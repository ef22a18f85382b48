"""``slungload tune SCENARIO [--controller ctc|sdc] [--write FILE] [--json]``: the command line of
:mod:`slungload.analysis.tune`.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from slungload.analysis.evaluation import gains_to_dict
from slungload.analysis.tune import OBJECTIVES, TuneSettings, tune


def _print_modes(title, modes):
    print(f"  {title}")
    print(f"    {'real [1/s]':>11} {'imag [rad/s]':>13} {'damping':>8} {'swing':>6}  mode")
    from slungload.fmt import fnum

    for m in modes:
        if m.eigenvalue.imag < 0 or abs(m.eigenvalue) > 60:
            continue
        im = f"±{m.eigenvalue.imag:.4f}" if m.eigenvalue.imag > 0 else "0"
        print(f"    {fnum(m.eigenvalue.real, '11.5f')} {im:>13} {fnum(m.damping, '8.4f')} "
              f"{fnum(m.shares.get('swing', 0.0), '6.2f')}  {m.mode}")


def cmd_tune(args) -> int:
    from pathlib import Path

    from slungload import load_scenario
    from slungload.argtypes import settings_dict
    from slungload.cli import dumps
    from slungload.fsio import OutputError, atomic_path
    from slungload.progress import bar

    sc = load_scenario(args.scenario, **settings_dict(getattr(args, "set", None)))
    st = TuneSettings(cog_time_constant=args.cog_time_constant, tilt_budget_deg=args.tilt_budget,
                      min_stiffness=args.min_stiffness,
                      maxiter=args.maxiter, popsize=args.popsize, seed=args.seed, polish=not args.no_polish,
                      objective=args.objective, min_swing_damping=args.min_swing_damping,
                      loop=None if args.loop == "auto" else args.loop)
    write = Path(args.write) if getattr(args, "write", None) else None
    if write is not None:  # refused before the tune, not after minutes of it
        if write.is_dir():
            raise OutputError("--write", str(write), "is a folder; give a file name, e.g. tuned.toml")
        if not write.parent.is_dir():
            raise OutputError("--write", str(write), f"its folder {str(write.parent)!r} does not exist")
    with bar(total=st.maxiter, desc=f"tune {args.controller}", unit="gen") as b:
        def progress(generation, best):
            b.update(1)
            b.set_postfix_str(f"objective {best:.4f}" + (", polishing (L-BFGS-B)" if generation >= st.maxiter
                                                          and st.polish else ""))

        # the progress callback costs one objective evaluation per generation: only for a visible bar
        r = tune(sc, args.controller, st, progress=progress if not b.disable else None)
    if write is not None:
        with atomic_path(write) as tmp:
            Path(tmp).write_text(r.fragment(sc.name), encoding="utf-8")
        print(f"written: {write} (the tuned gains as a scenario fragment, [{'sdc' if r.controller == 'sdc' else 'gains'}])",
              file=sys.stderr)
    if args.json:
        print(dumps({"scenario": sc.name, **r.to_dict()}))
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


def add_tune_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``slungload tune SCENARIO [--controller ctc|sdc] [--write FILE] [--json]``."""
    p = subparsers.add_parser(
        "tune", help="choose gains on the coupled closed loop (linearised, with delay)",
        description="Choose the SDC's or the CTC's gains on the linearised coupled closed loop\n"
                    "(docs/improved-controller.md). Differential evolution with a fixed seed: the same\n"
                    "scenario, options and seed give the same gains. A progress bar shows on a terminal.\n\n"
                    "Exit status: 0 done, 2 refused (a bad scenario, option or --write place), 4 an\n"
                    "output could not be written, 130 interrupted.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="shipped scenario name (tc1, tc2) or a TOML file; its gains are the reference")
    p.add_argument("--controller", choices=["sdc", "ctc"], default="sdc", help="whose gains (default sdc)")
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
    p.add_argument("--loop", choices=("auto", "sampled", "continuous"), default="auto",
                   help="the linearisation tuned on: sampled (link delay, ZOH, actuator lag) or continuous; auto "
                        "(default): sampled, except the CTC's with the load's state over the delayed link, whose "
                        "sampled loop no CTC gain stabilises")
    p.add_argument("--maxiter", type=int, default=TuneSettings.maxiter,
                   help=f"differential-evolution generations (default {TuneSettings.maxiter})")
    p.add_argument("--popsize", type=int, default=TuneSettings.popsize,
                   help=f"differential-evolution population per parameter (default {TuneSettings.popsize})")
    p.add_argument("--no-polish", action="store_true", help="skip the final L-BFGS-B polish")
    p.add_argument("--seed", type=int, default=TuneSettings.seed, help="optimiser seed (default 0)")
    p.add_argument("--write", metavar="FILE",
                   help="write the tuned gains as a scenario fragment (TOML table [sdc] or [gains]) to FILE")
    p.add_argument("--json", action="store_true", help="print the result as strict JSON")
    p.set_defaults(func=cmd_tune)
    return p
