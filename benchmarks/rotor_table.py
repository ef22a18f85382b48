"""Hover rotor figures at the TC1 trim: BEMT kernel vs the paper's quadratic kT/kQ model.

Prints the markdown tables quoted in docs/model.md ("Rotors and propulsion"):

    python benchmarks/rotor_table.py            # markdown
    python benchmarks/rotor_table.py --json     # the same numbers as JSON

Per vehicle thrust: |u_bar| = 1210.3 N (TC1 trim, tilted 0.2359 rad, Lemma 1) and its
vertical part 1176.8 N = (m + m_l/2) g0. Densities: ISA at z_NED = -15 m (the TC1 start
height) and the paper's rho_ref = 1.1229 kg/m^3. Hover, no wind: each rotor sees only its
own and its coaxial partner's induced velocity.
"""
from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
from scipy.optimize import brentq

from slungload import load_scenario
from slungload.model.atmosphere import isa_density
from slungload.model.geometry import trim_for
from slungload.model.rotor import pack_rotor, quadratic_forces, rotor_forces

# Paper, Tables 2, 3 and 5: (case, t_m [s], E_prop [Wh]) for Agent 1.
PAPER_ENERGY = [
    ("TC1 CTC nominal (T2, T3)", 24.54, 223.74),
    ("TC1 CTC 0.8 Kz (T2)", 20.91, 190.65),
    ("TC1 CTC 1.2 Kz (T2)", 22.77, 207.53),
    ("TC1 VC (T3)", 21.33, 194.29),
    ("TC2 VC (T5)", 80.72, 736.73),
    ("TC2 CTC (T5)", 79.43, 724.35),
]

UPPER = np.array([1, 1, 1, 1, 0, 0, 0, 0], dtype=float)
PARTNER = np.array([4, 5, 6, 7, 0, 1, 2, 3], dtype=np.int64)
ISOLATED = np.full(8, -1, dtype=np.int64)


def bemt(omega_up, omega_down, rho, pr, partner=PARTNER):
    """(T_up, T_down, Q_up, Q_down) of one vehicle's 8 rotors in hover."""
    omega = np.array([omega_up] * 4 + [omega_down] * 4)
    T, Q, _, n_fail = rotor_forces(omega, np.zeros((8, 3)), rho, pr, UPPER, partner, np.full(8, np.nan))
    if n_fail:
        raise RuntimeError("rotor solve failed")
    return T[0], T[4], Q[0], Q[4]


def row(model, thrust, rho, w_up, w_dn, T_up, T_dn, Q_up, Q_dn, area):
    P = 4 * (Q_up * w_up + Q_dn * w_dn)
    # Figure of merit of the vehicle against 8 isolated ideal discs carrying the same split.
    p_ideal_8 = 4 * (T_up**1.5 + T_dn**1.5) / np.sqrt(2 * rho * area)
    return dict(model=model, thrust=thrust, rho=rho, omega_up=w_up, omega_down=w_dn, T_up=T_up, T_down=T_dn,
                Q_up=Q_up, Q_down=Q_dn, yaw_moment=4 * (Q_up - Q_dn), power=P, fm_isolated=p_ideal_8 / P,
                kT_up=T_up / w_up**2 * rotor_rho_ref_scale(rho), kT_down=T_dn / w_dn**2 * rotor_rho_ref_scale(rho),
                kQ_up=Q_up / w_up**2 * rotor_rho_ref_scale(rho), kQ_down=Q_dn / w_dn**2 * rotor_rho_ref_scale(rho))


RHO_REF = 1.1229  # the paper's reference density of kT, kQ [kg/m^3]


def rotor_rho_ref_scale(rho):
    """Factor that refers a coefficient measured at rho to rho_ref (kT = gamma kT_ref)."""
    return RHO_REF / rho


def hover_rows(scn, thrust, rho):
    rotor = scn.rotor
    pr = pack_rotor(rotor)
    out = []
    # Quadratic control model, all rotors at one speed.
    w = np.sqrt(thrust / (4 * rho / rotor.rho_ref * (rotor.kT_up + rotor.kT_down)))
    T, Q = quadratic_forces(np.array([w, w]), np.array([1.0, 0.0]), rotor, rho)
    A = rotor.disc_area
    out.append(row("quadratic kT/kQ", thrust, rho, w, w, T[0], T[1], Q[0], Q[1], A))

    # BEMT, all 8 rotors at one speed.
    def total(w_up, w_dn, pr_=pr, partner=PARTNER):
        t = bemt(w_up, w_dn, rho, pr_, partner)
        return 4 * (t[0] + t[1])

    w = brentq(lambda x: total(x, x) - thrust, 50.0, 600.0, xtol=1e-12)
    out.append(row("BEMT, equal speeds", thrust, rho, w, w, *bemt(w, w, rho, pr), A))

    # BEMT, upper/lower speeds that also cancel the yaw torque of each pair (Q_up = Q_down).
    def speeds_for_ratio(r):
        w_up = brentq(lambda x: total(x, r * x) - thrust, 50.0, 600.0, xtol=1e-12)
        return w_up, r * w_up

    def torque_gap(r):
        w_up, w_dn = speeds_for_ratio(r)
        t = bemt(w_up, w_dn, rho, pr)
        return t[2] - t[3]

    r = brentq(torque_gap, 0.8, 1.3, xtol=1e-13)
    w_up, w_dn = speeds_for_ratio(r)
    out.append(row("BEMT, yaw-balanced", thrust, rho, w_up, w_dn, *bemt(w_up, w_dn, rho, pr), A))

    # BEMT without coaxial interference (8 isolated rotors): what the interference costs.
    w = brentq(lambda x: total(x, x, pr, ISOLATED) - thrust, 50.0, 600.0, xtol=1e-12)
    out.append(row("BEMT, no coax interference", thrust, rho, w, w, *bemt(w, w, rho, pr, ISOLATED), A))

    # BEMT without tip loss (equal speeds): sensitivity to the tip-loss model.
    pr_nt = pack_rotor(dataclasses.replace(rotor, tip_loss=False))
    w = brentq(lambda x: total(x, x, pr_nt) - thrust, 50.0, 600.0, xtol=1e-12)
    out.append(row("BEMT, no tip loss", thrust, rho, w, w, *bemt(w, w, rho, pr_nt), A))
    return out


def ideal_power(thrust, rho, rotor, n_discs):
    """Momentum-theory ideal induced power of n equal discs sharing the thrust [W]."""
    t = thrust / n_discs
    return n_discs * t**1.5 / np.sqrt(2 * rho * rotor.disc_area)


def build():
    scn = load_scenario("tc1")
    assert scn.rotor.rho_ref == RHO_REF
    trim = trim_for(scn)
    u_bar = float(np.linalg.norm(trim.u_bar[0]))
    weight = float(abs(trim.u_bar[0][2]))
    rho_15 = float(isa_density(15.0))
    cases = [(u_bar, rho_15), (u_bar, scn.rotor.rho_ref), (weight, rho_15), (weight, scn.rotor.rho_ref)]
    rows = [r for thrust, rho in cases for r in hover_rows(scn, thrust, rho)]
    paper = [dict(case=c, t_m=t, E_prop=e, P_mean=e * 3600 / t) for c, t, e in PAPER_ENERGY]
    p_paper = float(np.mean([p["P_mean"] for p in paper]))
    ideal = {f"{n} discs": ideal_power(u_bar, rho_15, scn.rotor, n) for n in (4, 8)}
    return dict(u_bar=u_bar, weight=weight, rho_15=rho_15, rho_ref=scn.rotor.rho_ref, rows=rows,
                paper=paper, P_paper=p_paper, ideal_power_trim_isa15=ideal)


def markdown(d):
    lines = [f"Trim thrust |u_bar| = {d['u_bar']:.1f} N, vertical {d['weight']:.1f} N; "
             f"rho(ISA, 15 m) = {d['rho_15']:.4f}, rho_ref = {d['rho_ref']:.4f} kg/m^3.", "",
             "| model | thrust [N] | rho [kg/m^3] | Omega up / down [rad/s] | T up / down [N] "
             "| Q up / down [N m] | yaw 4(Qu-Qd) [N m] | P shaft [kW] |",
             "|---|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        lines.append(f"| {r['model']} | {r['thrust']:.1f} | {r['rho']:.4f} | {r['omega_up']:.1f} / "
                     f"{r['omega_down']:.1f} | {r['T_up']:.1f} / {r['T_down']:.1f} | {r['Q_up']:.2f} / "
                     f"{r['Q_down']:.2f} | {r['yaw_moment']:+.2f} | {r['power'] / 1e3:.2f} |")
    trim_isa = [r for r in d["rows"] if r["thrust"] == d["u_bar"] and r["rho"] == d["rho_15"]]
    lines += ["", "Effective coefficients referred to rho_ref (T / Omega^2 x rho_ref / rho; hover is "
              "non-dimensional, so the same at every thrust and density above). Paper: "
              "kT_up 2.90e-3, kT_down 2.20e-3, kQ 1.25e-4. FM against 8 isolated ideal discs:", "",
              "| model | kT up / down [1e-3] | kQ up / down [1e-4] | FM |", "|---|---|---|---|"]
    for r in trim_isa:
        lines.append(f"| {r['model']} | {r['kT_up'] * 1e3:.3f} / "
                     f"{r['kT_down'] * 1e3:.3f} | {r['kQ_up'] * 1e4:.3f} / {r['kQ_down'] * 1e4:.3f} | "
                     f"{r['fm_isolated']:.3f} |")
    lines += ["", "| paper case | t_m [s] | E_prop [Wh] | E_prop / t_m [kW] |", "|---|---|---|---|"]
    for p in d["paper"]:
        lines.append(f"| {p['case']} | {p['t_m']:.2f} | {p['E_prop']:.2f} | {p['P_mean'] / 1e3:.2f} |")
    lines.append(f"| mean | | | {d['P_paper'] / 1e3:.2f} |")
    lines += ["", f"Against the paper's mean {d['P_paper'] / 1e3:.2f} kW (trim thrust, ISA 15 m):", "",
              "| model | P [kW] | paper / model | paper / (2 x model) | FM, 8 isolated discs | FM, 4 discs |",
              "|---|---|---|---|---|---|"]
    p4 = d["ideal_power_trim_isa15"]["4 discs"]
    p8 = d["ideal_power_trim_isa15"]["8 discs"]
    for r in trim_isa:
        lines.append(f"| {r['model']} | {r['power'] / 1e3:.2f} | {d['P_paper'] / r['power']:.3f} | "
                     f"{d['P_paper'] / (2 * r['power']):.3f} | {r['fm_isolated']:.3f} | {p4 / r['power']:.3f} |")
    lines.append(f"| paper E_prop / t_m | {d['P_paper'] / 1e3:.2f} | 1 | 0.5 | {p8 / d['P_paper']:.3f} | "
                 f"{p4 / d['P_paper']:.3f} |")
    lines += ["", f"Ideal induced power at the trim (ISA 15 m): 4 discs {p4 / 1e3:.2f} kW, "
              f"8 discs {d['ideal_power_trim_isa15']['8 discs'] / 1e3:.2f} kW."]
    return "\n".join(lines)


def timing(n_calls=5000):
    """Microseconds per compiled 8-rotor rotor_forces_into call, measured inside numba.

    Three cases at the TC1 hover: warm start equal to the answer; shaft speeds moved by
    0.01 rad/s and by 1 rad/s between calls (an RK4 stage moves them by ~0.01-1 rad/s).
    """
    import math
    import time

    from numba import njit

    from slungload.model.rotor import rotor_forces_into

    pr = pack_rotor(load_scenario("tc1").rotor)

    @njit
    def loop(n, step, pr):
        omega0 = np.full(8, 235.2)
        omega = omega0.copy()
        v_rel = np.zeros((8, 3))
        T, Q, vi = np.empty(8), np.empty(8), np.full(8, np.nan)
        regime = np.empty(8, dtype=np.int64)
        acc = 0.0
        for k in range(n):
            for j in range(8):
                omega[j] = omega0[j] + step * (k % 2)
            rotor_forces_into(omega, v_rel, 1.2232, pr, UPPER, PARTNER, vi, T, Q, vi, regime)
            acc += T[0]
        return acc

    out = {}
    for step in (0.0, 0.01, 1.0):
        loop(10, step, pr)
        best = math.inf
        for _ in range(7):  # best of 7: the machine is shared
            t0 = time.perf_counter()
            loop(n_calls, step, pr)
            best = min(best, time.perf_counter() - t0)
        out[f"dOmega={step:g} rad/s"] = best / n_calls * 1e6
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON instead of markdown")
    ap.add_argument("--timing", action="store_true", help="also time the compiled kernel (us per call)")
    args = ap.parse_args(argv)
    d = build()
    if args.timing:
        d["timing_us_per_8_rotor_call"] = timing()
    print(json.dumps(d, indent=2) if args.json else markdown(d))
    if args.timing and not args.json:
        print("\nCompiled rotor_forces_into, 8 rotors, us per call: " +
              ", ".join(f"{k}: {v:.2f}" for k, v in d["timing_us_per_8_rotor_call"].items()))


if __name__ == "__main__":
    main()
