"""A realism ladder: the same flight from the design model up to the paper's hi-fi plant.

The paper validates the CTC only in its full high-fidelity set-up. When a faithful
implementation fails there, the useful question is *which* ingredient breaks it. The ladder
flies one test case with one controller at increasing realism, one ingredient per rung:

    0  design model: point-mass plant, ideal link (no delay), drag on
    1  hi-fi plant, quadratic (kT/kQ) rotors = the flight stack's own model, no noise, no drag,
       no link delay
    2  + sensor noise and frame/load drag
    3  + blade-element rotors (the paper's plant; ~1.5 % thrust mismatch with kT)
    4  + 0.04 s delay on the whole input of the cooperative layer (link.mode = "uniform")
    5  + 0.04 s delay on what the agents exchange only, the load's state among it
       (link.mode = "peers", sensors.payload_source = "link": the default before issue 12)

Each rung is an ordinary scenario (overrides of the shipped file), so any row can be flown
again with ``slungload run`` and the listed overrides. Rungs 4 and 5 pin the load's state to
the link (``sensors.payload_source = "link"``): the shipped files now sense it on board.
"""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

RUNGS: tuple[tuple[str, str, dict], ...] = (
    ("design model", "point-mass plant, no link delay", {"model": "pointmass"}),
    ("hi-fi, ideal", "quadratic rotors, no noise, no drag, no delay",
     {"sim.rotor_model": "quadratic", "sensors.enabled": False, "drag": False, "link.delay": 0.0}),
    ("+ noise, drag", "quadratic rotors, no delay",
     {"sim.rotor_model": "quadratic", "link.delay": 0.0}),
    ("+ BEMT rotors", "the paper's plant, no delay", {"link.delay": 0.0}),
    ("+ 0.04 s, uniform", "whole controller input delayed",
     {"link.mode": "uniform", "sensors.payload_source": "link"}),
    ("+ 0.04 s, exchange", "the peer's and the load's states delayed (the default before issue 12)",
     {"link.mode": "peers", "sensors.payload_source": "link"}),
)


@dataclass(frozen=True)
class LadderRow:
    rung: int
    name: str
    description: str
    overrides: dict
    end_reason: str
    message: str
    t_end: float
    t_m: float
    zeta_av: float
    zeta_max: float
    cog_error_end: float  # |r_r - r| at the end of the run [m]
    cog_dz_end: float  # vertical CoG error at the end [m] (+: below the reference)

    def as_dict(self) -> dict:
        return {"rung": self.rung, "name": self.name, "description": self.description,
                "overrides": self.overrides, "end_reason": self.end_reason, "message": self.message,
                "t_end_s": self.t_end, "t_m_s": self.t_m, "zeta_av_deg": self.zeta_av,
                "zeta_max_deg": self.zeta_max, "cog_error_end_m": self.cog_error_end,
                "cog_dz_end_m": self.cog_dz_end}


def _fly(args) -> LadderRow:
    k, test_case, controller, reference, t_final = args
    from slungload import load_scenario
    from slungload.metrics.indicators import compute_indicators
    from slungload.sim import run

    name, desc, over = RUNGS[k]
    o = {"controller": controller, "reference.kind": reference, **over}
    if t_final is not None:
        o["sim.t_final"] = t_final
    sc = load_scenario(test_case, **o)
    res = run(sc)
    ind = compute_indicators(res)
    if len(res.t):
        err = res.r_ref[-1] - res.cog[-1]
        e_end, dz = float(np.linalg.norm(err)), float(-err[2])
        t_end = float(res.t[-1])
    else:
        e_end = dz = t_end = math.nan
    return LadderRow(k, name, desc, over, res.end_reason.value, res.message, t_end, ind["t_m"],
                     ind["zeta_av"], ind["zeta_max"], e_end, dz)


def run_ladder(test_case: str = "tc1", controller: str = "ctc", reference: str = "quintic",
               t_final: float | None = None, workers: int = 1) -> list[LadderRow]:
    """Fly every rung; returns one row per rung, in order."""
    jobs = [(k, test_case, controller, reference, t_final) for k in range(len(RUNGS))]
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            return list(pool.map(_fly, jobs))
    return [_fly(j) for j in jobs]


def _f(x, d=2):
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}f}"


def ladder_markdown(rows: list[LadderRow], test_case: str, controller: str, reference: str) -> str:
    lines = [f"Realism ladder: {test_case}, {controller.upper()}, reference '{reference}'", "",
             "| rung | set-up | how it ended | t_end [s] | t_m [s] | ζ_av [deg] | max ζ [deg] | CoG error at end [m] | of which below ref [m] | overrides |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ov = ", ".join(f"{k}={v}" for k, v in r.overrides.items()) or "(none)"
        lines.append(f"| {r.rung} | {r.name}: {r.description} | {r.end_reason} | {_f(r.t_end)} | {_f(r.t_m)} | "
                     f"{_f(r.zeta_av)} | {_f(r.zeta_max)} | {_f(r.cog_error_end, 3)} | {_f(r.cog_dz_end, 3)} | {ov} |")
    lines.append("")
    lines.append("t_m: '–' = the error |[x; z]| never stayed below 0.25 (integrals then undefined).")
    return "\n".join(lines) + "\n"


def ladder_html(rows: list[LadderRow], test_case: str, controller: str, reference: str) -> str:
    from html import escape as e

    head = ("<tr><th>rung</th><th>set-up</th><th>how it ended</th><th>t_end [s]</th><th>t_m [s]</th>"
            "<th>ζ_av [deg]</th><th>max ζ [deg]</th><th>CoG error at end [m]</th><th>below ref [m]</th></tr>")
    body = "".join(
        f"<tr><td>{r.rung}</td><td>{e(r.name)}: {e(r.description)}</td>"
        f"<td>{'<span class=bad>' + e(r.end_reason) + '</span>' if r.end_reason not in ('time_up', 'maneuver_done') else e(r.end_reason)}</td>"
        f"<td class=num>{_f(r.t_end)}</td><td class=num>{_f(r.t_m)}</td><td class=num>{_f(r.zeta_av)}</td>"
        f"<td class=num>{_f(r.zeta_max)}</td><td class=num>{_f(r.cog_error_end, 3)}</td>"
        f"<td class=num>{_f(r.cog_dz_end, 3)}</td></tr>" for r in rows)
    return (f"<p>{e(test_case)}, {e(controller.upper())}, reference '{e(reference)}': the same flight from the "
            f"design model to the paper's set-up, one ingredient per rung (docs/reproduction.md explains each "
            f"failure).</p><div class=scroll><table>{head}{body}</table></div>")
