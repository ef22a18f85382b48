"""Gains chosen on the true closed loop: ``slungload tune SCENARIO [--controller ctc|sdc]``.

The paper sizes the CTC's gains from H (A17) and H̄ (A19) alone; the coupled loop does not have
those modes (docs/reproduction.md). Here gains are chosen on the linearised coupled loop
(analysis/linear.py: the design-model plant with the controller in the loop, continuous, and
sampled with the link delay, zero-order hold and a flight-stack lag), evaluated by
analysis/evaluation.py.

Objective (:func:`tune`), ``objective = "damping"`` (the default): maximise the smallest damping
ratio of the swing modes (every mode whose eigenvector has a swing share of at least
``modes.SWING_SHARE``); ``objective = "settle"``: minimise the time a swing released from 10°
takes to stay below 0.5° on the sampled loop (evaluation.swing_settle_time: delay, ZOH and
actuator lag; the gust table's threshold), with the swing modes damped at least
``min_swing_damping`` (0.5). Both subject to
  - stability with a margin (every mode decays at least at ``min_decay`` 1/s),
  - the CoG time constant: every CoG mode decays at least at 1/``cog_time_constant``,
  - the SDC's stiffness across the plane against a slow force: its k_p and k_i along n at
    least ``min_stiffness`` times PX4's equivalent horizontal gains
    (``placement.slow_force_stiffness``),
  - the other oscillatory modes (cable stretch excepted) damped at least ``min_damping``,
  - the tilt limits: the extra tilt each vehicle's thrust needs to recover from a 10° swing, and
    from a 1 m offset of the whole formation, stays within ``tilt_budget_deg``;
among designs damped alike the one that tilts least wins. The SDC is searched over its
closed-loop poles across the cable plane (``placement.place_sdc_gains``, an exact pole
placement), on the sampled loop; the CTC over its own diagonal gains (K_δ, K_ε, K_ρ, K_σ,
across the plane and in it), on the sampled loop when the load's state is fresh on board (the
shipped reading: there the paper's gains are stable, max Re -5.7e-6 1/s, and the tune finds
better damped ones), and on the continuous loop when it arrives over the delayed link: there
the sampled loop is unstable for every gain (the cancellation term of (31) has none in it;
tests/test_control_tuning.py). ``TuneSettings.loop`` (``tune --loop``) chooses either.
Differential evolution with a fixed seed, so a tune is reproducible.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import differential_evolution

from slungload.analysis.evaluation import Context, LoopReport, evaluate, gains_to_dict
from slungload.analysis.placement import place_sdc_gains, slow_force_stiffness
from slungload.scenario.spec import CTCGains, Scenario, ScenarioError


OBJECTIVES = ("damping", "settle")
SETTLE_SCALE_S = 10.0  # [s] the 'settle' objective is settle_s / this (order one, as a damping ratio)


@dataclass(frozen=True)
class TuneSettings:
    """Constraints of :func:`tune` (see the module docstring)."""

    cog_time_constant: float = 2.0  # every CoG mode decays at least at 1/this [s]
    # SDC: k_p and k_i across the plane at least this fraction of PX4's horizontal ones
    # (slow_force_stiffness: no softer than the VC's flight stack against turbulence); 0: none [-]
    min_stiffness: float = 1.0
    min_decay: float = 0.02  # every mode decays at least at this rate [1/s]
    min_damping: float = 0.5  # damping floor of the other oscillatory modes [-]
    tilt_budget_deg: float = 20.0  # extra tilt allowed in the design cases [deg]
    maxiter: int = 30  # differential-evolution generations
    popsize: int = 10
    seed: int = 0
    polish: bool = True  # finish with L-BFGS-B from the best member (scipy's polish)
    # which linearisation the objective is evaluated on: 'sampled' (delay, ZOH, actuator lag) or
    # 'continuous'; None: default_loop (the sampled one, except the CTC's with the load's state
    # over the link, unstable for every gain: the cancellation term does not depend on them)
    loop: str | None = None
    objective: str = "damping"  # 'damping' (max swing damping) or 'settle' (min released-swing settle time)
    # 'settle': the swing modes' damping floor on the sampled loop (issue 15's bar on the flown,
    # fitted swing damping, report/disturbance.py) [-]
    min_swing_damping: float = 0.5

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ScenarioError("tune.objective", self.objective, f"must be one of {', '.join(OBJECTIVES)}")
        for nm in ("cog_time_constant", "min_decay", "tilt_budget_deg"):
            v = getattr(self, nm)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ScenarioError(f"tune.{nm}", v, "must be a positive number")
        if not (isinstance(self.min_stiffness, (int, float)) and math.isfinite(self.min_stiffness)
                and self.min_stiffness >= 0):
            raise ScenarioError("tune.min_stiffness", self.min_stiffness, "must be a non-negative number")
        if not 0 <= self.min_swing_damping < 1:
            raise ScenarioError("tune.min_swing_damping", self.min_swing_damping, "must lie in [0, 1)")
        if not 0 <= self.min_damping < 1:
            raise ScenarioError("tune.min_damping", self.min_damping, "must lie in [0, 1)")
        for nm in ("maxiter", "popsize"):
            if int(getattr(self, nm)) < 1:
                raise ScenarioError(f"tune.{nm}", getattr(self, nm), "must be a positive whole number")
        if self.loop not in (None, "sampled", "continuous"):
            raise ScenarioError("tune.loop", self.loop, "must be 'sampled' or 'continuous'")


@dataclass(frozen=True)
class TuneResult:
    """Tuned gains with their spectra, beside the reference gains' (the paper's, for the CTC)."""

    controller: str
    settings: TuneSettings
    tuned: LoopReport
    reference: LoopReport  # the scenario's gains (CTC: the paper's)
    paper_ctc: LoopReport  # the CTC with the paper's gains, for comparison
    constraints_met: dict
    parameters: dict  # the optimised parameters (SDC: poles, and the slow-force stiffness they give; CTC: gains)
    loop: str = "sampled"  # the linearisation the objective was evaluated on
    text: str = ""

    @property
    def gains(self):
        return self.tuned.gains

    def fragment(self, scenario_name: str = "") -> str:
        """The tuned gains as a scenario fragment (TOML, :func:`gains_fragment`)."""
        st = self.settings
        what = (f"slungload tune {scenario_name or '<scenario>'} --controller {self.controller}: seed {st.seed}, "
                f"maxiter {st.maxiter}, popsize {st.popsize}{'' if st.polish else ', no polish'}, "
                f"{self.loop} loop; constraints "
                + ("all met" if all(self.constraints_met.values()) else
                   "NOT met: " + ", ".join(k for k, v in self.constraints_met.items() if not v)))
        return gains_fragment(self.controller, self.gains, what)

    def to_dict(self) -> dict:
        return {"controller": self.controller, "settings": dataclasses.asdict(self.settings),
                "parameters": self.parameters, "constraints_met": self.constraints_met, "loop": self.loop,
                "tuned": self.tuned.to_dict(), "reference": self.reference.to_dict(),
                "paper_ctc": self.paper_ctc.to_dict(), "text": self.text}


def _score(rep_s: dict, tilt: dict, st: TuneSettings, stiffness: float | None = None,
           settle_s: float = float("nan")) -> tuple[float, dict]:
    """Objective to minimise and which constraints hold (penalties are exact-zero when met).

    ``stiffness``: :func:`slow_force_stiffness` of an SDC design (None: not constrained, the CTC).
    ``settle_s``: the released swing's settle time (evaluation.swing_settle_time), for
    ``objective = 'settle'``.
    """
    met = {
        "stable": rep_s["max_real"] < 0,
        "min_decay": rep_s["slowest_rate"] >= st.min_decay,
        "cog_time_constant": rep_s["cog_slowest_rate"] >= 1.0 / st.cog_time_constant,
        "min_damping": rep_s["other_damping"] >= st.min_damping,
        "tilt": bool(tilt) and max(tilt.values()) <= st.tilt_budget_deg,
    }
    if stiffness is not None:
        met["stiffness"] = stiffness >= st.min_stiffness
    if st.objective == "settle":
        met["swing_damping"] = rep_s["swing_damping"] >= st.min_swing_damping
    if not met["stable"]:
        return 10.0 + 10.0 * rep_s["max_real"], met
    z = rep_s["swing_damping"]
    pen = 0.0
    pen += 20.0 * max(0.0, st.min_decay - rep_s["slowest_rate"])
    pen += 2.0 * max(0.0, math.log(1.0 / (st.cog_time_constant * max(rep_s["cog_slowest_rate"], 1e-12))))
    pen += 2.0 * max(0.0, st.min_damping - rep_s["other_damping"])
    if stiffness is not None and st.min_stiffness > 0:
        pen += 2.0 * max(0.0, math.log(st.min_stiffness / max(stiffness, 1e-12)))
    if tilt:
        pen += 0.2 * max(0.0, max(tilt.values()) - st.tilt_budget_deg)
    # among designs damped alike prefer the one that tilts least (a tie-break worth <= 0.02 of damping)
    effort = 0.02 * min(max(tilt.values()) / st.tilt_budget_deg, 1.0) if tilt else 0.02
    if st.objective == "settle":
        pen += 2.0 * max(0.0, st.min_swing_damping - (z if math.isfinite(z) else 0.0))
        t_s = settle_s if math.isfinite(settle_s) else 3.0 * SETTLE_SCALE_S
        return t_s / SETTLE_SCALE_S + effort + pen, met
    return -(z if math.isfinite(z) else 0.0) + effort + pen, met


_SDC_BOUNDS = [(0.6, 2.5), (0.4, 1.0), (0.2, 1.5), (0.5, 1.0), (0.05, 1.0)]


def _sdc_from(sc, x):
    return place_sdc_gains(sc, swing=(x[0], x[1]), cog=(x[2], x[3]), integral_rate=x[4])


def _ctc_from(sc, x):
    """CTC gains from log-gains (K_δ, K_ε, K_ρ, K_σ) x (across the cable plane, in it and vertical).

    The CTC's gains are diagonal in NED; the formation frame of the shipped scenarios is NED's
    (n = x), which is checked, so 'across' is x and 'in it and vertical' is y and z.
    """
    from slungload.control.improved import formation_frame
    from slungload.model.geometry import trim_for

    F, _ = formation_frame(trim_for(sc))
    if not np.allclose(np.abs(F), np.eye(3), atol=1e-9):
        raise ScenarioError("formation.a", sc.formation.a.tolist(),
                            "the CTC tuner needs the formation along y (its gains are diagonal in NED)")
    g = np.exp(np.asarray(x)).reshape(4, 2)
    vec = [[gi[0], gi[1], gi[1]] for gi in g]
    return CTCGains(k_delta=vec[0], k_eps=vec[1], k_rho=vec[2], k_sigma=vec[3], kz_scale=sc.gains.kz_scale)


_CTC_BOUNDS = [(math.log(1e-2), math.log(1e2))] * 8


def default_loop(ctx: Context, controller: str) -> str:
    """The loop a tune works on by default: the sampled one (delay, ZOH, lag), except the CTC's
    when any vehicle sees the load's state late (over the link, or 'uniform' mode), where the
    sampled loop is unstable for every CTC gain and only the continuous one can be shaped."""
    if controller == "ctc" and np.any(ctx.delays[:, 2] > 0):
        return "continuous"
    return "sampled"


def tune(sc: Scenario, controller: str = "sdc", settings: TuneSettings | None = None,
         actuator_lag: float | None = None, progress=None) -> TuneResult:
    """Choose gains on the coupled closed loop (module docstring); deterministic for a seed.

    Parameters
    ----------
    sc : Scenario  plant, trim, link and rates; its own gains are the reference
    controller : 'sdc' or 'ctc'
    settings : TuneSettings
    actuator_lag : float, optional  [s]  default :func:`default_actuator_lag`
    progress : optional callable(generation, best_objective)
    """
    st = settings or TuneSettings()
    if controller not in ("sdc", "ctc"):
        raise ScenarioError("controller", controller, "tune knows 'sdc' and 'ctc'")
    ctx = Context.of(sc, actuator_lag)
    make = _sdc_from if controller == "sdc" else _ctc_from
    bounds = _SDC_BOUNDS if controller == "sdc" else _CTC_BOUNDS
    loop = st.loop or default_loop(ctx, controller)
    key = "summary_sampled" if loop == "sampled" else "summary_continuous"

    def objective(x):
        want_sampled = loop == "sampled"
        try:
            g = make(sc, x)
            rep = evaluate(ctx, controller, g, with_tilt=False, tilt_loop=loop, sampled=want_sampled)
        except (ScenarioError, RuntimeError, np.linalg.LinAlgError):
            return 100.0
        s = getattr(rep, key)
        stiff = slow_force_stiffness(sc, g) if controller == "sdc" else None
        if s["max_real"] >= 0:
            return _score(s, {}, st, stiff)[0]
        # the tilt check costs more than the spectrum: only for stable designs
        rep = evaluate(ctx, controller, g, with_tilt=True, tilt_loop=loop, sampled=want_sampled)
        return _score(s, rep.tilt_deg, st, stiff, rep.settle_s)[0]

    gen = [0]

    def report(xk, convergence=None):
        gen[0] += 1
        progress(gen[0], float(objective(xk)))

    cb = report if progress is not None else None

    res = differential_evolution(objective, bounds, seed=st.seed, maxiter=st.maxiter, popsize=st.popsize,
                                 tol=1e-6, polish=bool(st.polish), updating="immediate", callback=cb)
    g_best = make(sc, res.x)
    tuned = evaluate(ctx, controller, g_best, tilt_loop=loop)
    _, met = _score(getattr(tuned, key), tuned.tilt_deg, st,
                    slow_force_stiffness(sc, g_best) if controller == "sdc" else None, tuned.settle_s)
    ref_gains = sc.sdc if controller == "sdc" else sc.gains
    reference = evaluate(ctx, controller, ref_gains, tilt_loop=loop)
    paper = reference if controller == "ctc" else evaluate(ctx, "ctc", sc.gains, tilt_loop="continuous")
    if controller == "sdc":
        params = {"swing_omega": res.x[0], "swing_zeta": res.x[1], "cog_omega": res.x[2],
                  "cog_zeta": res.x[3], "integral_rate": res.x[4],
                  "slow_force_stiffness": slow_force_stiffness(sc, g_best)}
    else:
        params = gains_to_dict(g_best)
    params = {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in params.items()}
    result = TuneResult(controller, st, tuned, reference, paper, met, params, loop)
    return dataclasses.replace(result, text=describe(result))


def describe(r: TuneResult) -> str:
    def line(name, rep: LoopReport):
        c, s = rep.summary_continuous, rep.summary_sampled
        tilt = ", ".join(f"{k} {v:.1f}°" for k, v in rep.tilt_deg.items()) or "n/a (unstable)"
        if math.isfinite(rep.settle_s):
            tilt += f"; released 10° swing below 0.5° after {rep.settle_s:.2f} s"
        return (f"{name}: continuous: swing damping {c['swing_damping']:.3f}, slowest CoG rate "
                f"{c['cog_slowest_rate']:.3g} 1/s, max Re {c['max_real']:.3g}; sampled with delay and lag: "
                f"swing damping {s['swing_damping']:.3f}, slowest CoG rate {s['cog_slowest_rate']:.3g} 1/s, "
                f"max Re {s['max_real']:.3g} 1/s ({'stable' if s['max_real'] < 0 else 'UNSTABLE'}); "
                f"extra tilt {tilt}")

    st = r.settings
    unmet = [k for k, v in r.constraints_met.items() if not v]
    stiff = (f"k_p, k_i across the plane >= {st.min_stiffness:g} x PX4's, " if r.controller == "sdc" else "")
    goal = ("min released-swing settle time (swing damping >= "
            f"{st.min_swing_damping:g})" if st.objective == "settle" else "max swing damping")
    head = (f"tune {r.controller} on the {r.loop} loop, {goal}: CoG time constant <= {st.cog_time_constant:g} s, "
            f"{stiff}decay >= {st.min_decay:g} 1/s, "
            f"other damping >= {st.min_damping:g}, extra tilt <= {st.tilt_budget_deg:g}°. "
            + ("All constraints met." if not unmet else f"NOT met: {', '.join(unmet)}."))
    lines = [head, line("tuned", r.tuned), line("scenario gains" if r.controller == "sdc" else "paper gains",
                                                 r.reference)]
    if r.controller == "sdc":
        lines.append(line("CTC, paper gains", r.paper_ctc))
    return "\n".join(lines)


# --------------------------------------------------------------------------- scenario fragment
TUNED_FIELDS = {"sdc": ("k_p", "k_d", "k_i", "k_swing", "k_swing_p"),  # what place_sdc_gains sets
                "ctc": ("k_delta", "k_eps", "k_rho", "k_sigma")}  # what _ctc_from sets (kz_scale kept)
SECTION = {"sdc": "sdc", "ctc": "gains"}  # the scenario table holding them


def _toml_value(v) -> str:
    """A TOML literal of a number or a vector; repr keeps every bit (inf and nan are TOML too)."""
    arr = np.asarray(v, dtype=float)
    if arr.ndim == 0:
        return repr(float(arr))
    return "[" + ", ".join(repr(float(x)) for x in arr.reshape(-1)) + "]"


def gains_fragment(controller: str, gains, comment: str = "") -> str:
    """The gains ``tune`` chooses, as a scenario fragment (TOML): one table, ``[sdc]`` for the
    SDC and ``[gains]`` for the CTC, holding only the tuned fields (:data:`TUNED_FIELDS`).

    Appended to a scenario file that has no such table it is read as it stands; in one that has,
    its keys replace that table's (the others keep their values). Each key is also a ``--set``
    (listed in the header): ``--set sdc.k_p=[...]``. ``comment`` lines go first, as comments.
    """
    if controller not in TUNED_FIELDS:
        raise ScenarioError("controller", controller, "tune knows 'sdc' and 'ctc'")
    sec = SECTION[controller]
    values = {f: _toml_value(getattr(gains, f)) for f in TUNED_FIELDS[controller]}
    lines = [f"# {c}" if c else "#" for c in comment.splitlines()]
    lines += [f"# Gains chosen by slungload tune, for a scenario's [{sec}] table: add the table to a scenario",
              "# file that has none, or set these keys in the one it has (its other keys keep their values).",
              "# The same as options of any command that takes a scenario:",
              "#   " + " ".join(f"--set {sec}.{k}={v.replace(' ', '')}" for k, v in values.items()),
              f"[{sec}]"]
    lines += [f"{k} = {v}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


def fragment_settings(text: str) -> dict:
    """The dotted overrides of a fragment (``{"sdc.k_p": [...], ...}``), as ``load_scenario`` and
    ``--set`` take them."""
    import tomllib

    data = tomllib.loads(text)
    return {f"{sec}.{k}": v for sec, table in data.items() for k, v in table.items()}
