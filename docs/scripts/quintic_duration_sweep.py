"""How the VC's TC1 indicators depend on the (unstated) duration of a smooth reference.

    python docs/scripts/quintic_duration_sweep.py [--controller vc] [--workers 2]

Prints one row per quintic duration: t_m, I_ζ, ζ_av, max ζ, E_prop (hi-fi plant, paper's
noise and delay). Used in docs/reproduction.md.
"""
import argparse
from concurrent.futures import ProcessPoolExecutor

from slungload import load_scenario
from slungload.metrics.indicators import compute_indicators
from slungload.sim import run

DURATIONS = (5.0, 8.0, 10.0, 12.0, 15.0, 20.0)


def fly(args):
    ctrl, dur = args
    sc = load_scenario("tc1", controller=ctrl, **{"reference.kind": "quintic", "reference.duration": dur,
                                                  "sim.t_final": 80.0})
    r = run(sc)
    i = compute_indicators(r)
    return dur, r.end_reason.value, i["t_m"], i["I_zeta"], i["zeta_av"], i["zeta_max"], i["E_prop"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller", default="vc")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    print("| duration [s] | end | t_m [s] | I_zeta [deg s] | zeta_av [deg] | max zeta [deg] | E_prop [Wh] |")
    print("|---|---|---|---|---|---|---|")
    with ProcessPoolExecutor(a.workers) as pool:
        for row in pool.map(fly, [(a.controller, d) for d in DURATIONS]):
            d, end, tm, iz, za, zm, ep = row
            print(f"| {d:g} | {end} | {tm:.2f} | {iz:.2f} | {za:.3f} | {zm:.2f} | {ep:.1f} |")


if __name__ == "__main__":
    main()
