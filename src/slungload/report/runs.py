"""The runs behind the paper's tables and figures, and what each one left behind.

A :class:`RunPlan` names one flight (test case, controller variant, reference kind, plant);
:func:`fly` flies it and returns a :class:`RunRecord` holding the Result, its indicators and
why it ended. :func:`fly` never raises for a bad run: an exception is recorded as an
``'error'`` run, a plant that cannot fly the controller as a ``'skipped'`` one, so one bad
run never stops the others.

Variants (Section 3.3): ``vc`` (Velocity Controller), ``ctc`` (nominal CTC), ``ctc-0.8kz`` and
``ctc-1.2kz`` (CTC with K_z scaled by 0.8 and 1.2, Table 2). Test Case 1 flies all four, Test
Case 2 the VC and the CTC. Beyond the paper, both test cases also fly ``sdc``, the
swing-damping cooperative controller (docs/improved-controller.md), reported beside the
paper's runs and never inside its tables. Every variant of a test case flies the same
scenario file with the same seed and the same reference generator; only the controller (and
K_z) change.
"""
from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from slungload.control import registry
from slungload.metrics.indicators import (
    INDICATOR_UNITS, RAD2DEG, compute_indicators, load_factor_history, load_kinetic_energy,
    propulsive_energy, swing, trapezoid,
)
from slungload.sim.result import EndReason

REFERENCE_KINDS = ("step", "quintic", "px4")
MODELS = ("hifi", "pointmass")
SERIES_RATE_HZ = 25.0  # default rate of the stored series [Hz] (above twice the cable modes, 4-7 Hz); None: every sample

# variant key -> (controller, K_z scale)
VARIANTS = {
    "vc": ("vc", 1.0),
    "ctc": ("ctc", 1.0),
    "ctc-0.8kz": ("ctc", 0.8),
    "ctc-1.2kz": ("ctc", 1.2),
    "sdc": ("sdc", 1.0),
    "sdc-dob": ("sdc-dob", 1.0),
}
VARIANT_LABELS = {"vc": "VC", "ctc": "CTC", "ctc-0.8kz": "CTC 0.8 K_z", "ctc-1.2kz": "CTC 1.2 K_z",
                  "sdc": "SDC (not in the paper)", "sdc-dob": "SDC-DOB (not in the paper)"}
PAPER_VARIANTS = {"tc1": ("vc", "ctc", "ctc-0.8kz", "ctc-1.2kz"), "tc2": ("vc", "ctc")}
BEYOND_VARIANTS = ("sdc",)  # flown beside the paper's runs unless asked not to
TEST_CASE_VARIANTS = {tc: v + BEYOND_VARIANTS for tc, v in PAPER_VARIANTS.items()}

# Record statuses.
OK, FAILED, ERROR, SKIPPED = "ok", "failed", "error", "skipped"


@dataclass(frozen=True)
class RunPlan:
    """One flight of the reproduction.

    Attributes
    ----------
    test_case : str  'tc1' or 'tc2' (a shipped scenario name)
    variant : str  a key of ``VARIANTS``
    reference : str  'step', 'quintic' or 'px4' (``reference.kind``)
    model : str  'hifi' or 'pointmass'
    t_final : float or None  [s]  overrides ``sim.t_final`` (None: the scenario file's)
    overrides : tuple of (dotted path, value)  further scenario overrides, applied last
    tag : str  appended to the name, to tell apart plans that differ only in their overrides
        (the readings table, the realism ladder)
    """

    test_case: str
    variant: str
    reference: str
    model: str = "hifi"
    t_final: float | None = None
    overrides: tuple = ()
    tag: str = ""

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant = {self.variant!r}: expected one of {', '.join(VARIANTS)}")
        if self.reference not in REFERENCE_KINDS:
            raise ValueError(f"reference = {self.reference!r}: expected one of {', '.join(REFERENCE_KINDS)}")
        if self.model not in MODELS:
            raise ValueError(f"model = {self.model!r}: expected one of {', '.join(MODELS)}")

    @property
    def controller(self) -> str:
        return VARIANTS[self.variant][0]

    @property
    def kz_scale(self) -> float:
        return VARIANTS[self.variant][1]

    @property
    def name(self) -> str:
        """File-name-safe run name, e.g. ``tc1-ctc-0.8kz-quintic`` (``-<tag>`` when tagged)."""
        return f"{self.test_case}-{self.variant}-{self.reference}" + (f"-{self.tag}" if self.tag else "")

    @property
    def label(self) -> str:
        return VARIANT_LABELS[self.variant]

    @property
    def available(self) -> bool:
        """Whether the plant's loop can fly this controller at all."""
        return self.controller in registry.flying(self.model)

    def scenario(self):
        """The validated Scenario this run flies."""
        from slungload import load_scenario

        over: dict[str, Any] = {"model": self.model, "controller": self.controller,
                                "gains.kz_scale": self.kz_scale, "reference.kind": self.reference}
        if self.t_final is not None:
            over["sim.t_final"] = float(self.t_final)
        over.update(dict(self.overrides))
        return load_scenario(self.test_case, **over)


@dataclass
class RunRecord:
    """What one run left behind.

    Attributes
    ----------
    plan : RunPlan
    status : str  'ok' (ended by time or maneuver end), 'failed' (``EndReason.failed``),
        'error' (the run raised), 'skipped' (the plant cannot fly the controller)
    end_reason : str  the EndReason value, or 'error' / 'skipped'
    message : str  why, in words
    result : Result or None
    indicators : dict  ``compute_indicators(result)``: integrals over [0, t_m]
    to_end : dict  the same integrals over the whole recorded run [0, t_end]; the tables use
        them (marked) when t_m was not reached or the run failed
    t_end : float  [s]  last recorded time (NaN without samples)
    t_final : float  [s]  the time the run was asked to reach
    wall_time : float  [s]
    files : tuple of str  time-series files written
    """

    plan: RunPlan
    status: str
    end_reason: str
    message: str = ""
    result: Any = None
    indicators: dict = field(default_factory=dict)
    to_end: dict = field(default_factory=dict)
    t_end: float = float("nan")
    t_final: float = float("nan")
    wall_time: float = float("nan")
    files: tuple = ()

    @property
    def name(self) -> str:
        return self.plan.name

    @property
    def failed(self) -> bool:
        return self.status in (FAILED, ERROR)

    @property
    def ended_early(self) -> bool:
        """Flown but stopped before t_final (failures, maneuver-end stops, interrupts)."""
        if self.status == SKIPPED:
            return False
        if self.status == ERROR or not math.isfinite(self.t_end):
            return True
        return self.t_end < self.t_final - 1e-9 * max(1.0, self.t_final)

    @property
    def t_m_reached(self) -> bool:
        return math.isfinite(self.indicators.get("t_m", float("nan")))

    def statement(self) -> str:
        """One sentence saying how the run ended."""
        if self.status == SKIPPED:
            return f"{self.name}: not run: {self.message}"
        if self.status == ERROR:
            return f"{self.name}: FAILED to run ({self.message})"
        when = f"at t = {self.t_end:.2f} s of {self.t_final:.2f} s"
        if self.status == FAILED:
            return (f"{self.name}: FAILED ({self.end_reason}) {when}: {self.message}. Its indicators "
                    f"cover only the part that ran.")
        if self.ended_early:
            return f"{self.name}: ended early ({self.end_reason}) {when}. {self.message}".rstrip()
        return f"{self.name}: {self.end_reason} {when}."


def indicators_to_end(result) -> dict:
    """The integrals and averages of Section 3.2 over the whole recorded run [0, t_end].

    What the tables show (marked) for a run that never reached t_m or failed part-way: the
    same quantities as :func:`~slungload.metrics.indicators.compute_indicators`, same units,
    with t_end in place of t_m. ``t_m`` itself is NaN here.
    """
    t = np.asarray(result.t, dtype=float)
    nan = float("nan")
    if t.size < 2:
        return {name: nan for name in INDICATOR_UNITS}
    zeta, zeta_dot = swing(result)
    elapsed = float(t[-1] - t[0])
    I_zeta = trapezoid(t, np.abs(zeta) * RAD2DEG)
    I_zetadot = trapezoid(t, np.abs(zeta_dot) * RAD2DEG)
    out = {name: nan for name in INDICATOR_UNITS}
    out.update(I_zeta=I_zeta, zeta_av=I_zeta / elapsed if elapsed > 0 else nan, I_zetadot=I_zetadot,
               zetadot_av=I_zetadot / elapsed if elapsed > 0 else nan,
               E_prop=propulsive_energy(result, float(t[-1])))
    return out


def cumulative_propulsive_energy(result) -> np.ndarray | None:
    """E_prop(t) of Agent 1 [Wh], shape (N,): ∫_0^t Σ_j Q_j Ω_j ds, trapezoid rule; None
    without rotor data. Its value at t_m is the E_prop of the tables."""
    if result.shaft_power is None or len(result.t) == 0:
        return None
    power = np.sum(np.asarray(result.shaft_power, dtype=float)[:, 0, :], axis=-1)  # [W]
    t = np.asarray(result.t, dtype=float)
    steps = 0.5 * (power[1:] + power[:-1]) * np.diff(t)
    return np.concatenate([[0.0], np.cumsum(steps)]) / 3600.0


def series_frame(result):
    """The Result's own columns plus the derived signals the figures plot (DataFrame, index t).

    Added: ``zeta_deg``, ``zetadot_deg_s`` (Section 3.2), ``E_kin_load_J``, ``n_x``, ``n_y``,
    ``n_z`` (load factor) and, with rotor data, ``E_prop_agent1_Wh`` (cumulative).
    """
    df = result.to_dataframe()
    zeta, zeta_dot = swing(result)
    df["zeta_deg"] = zeta * RAD2DEG
    df["zetadot_deg_s"] = zeta_dot * RAD2DEG
    df["E_kin_load_J"] = load_kinetic_energy(result)
    n = load_factor_history(result)
    for k, ax in enumerate("xyz"):
        df[f"n_{ax}"] = n[:, k]
    e_prop = cumulative_propulsive_energy(result)
    if e_prop is not None:
        df["E_prop_agent1_Wh"] = e_prop
    return df


def _error_record(plan: RunPlan, exc: BaseException, t_final: float, wall0: float) -> RunRecord:
    where = traceback.extract_tb(exc.__traceback__)
    origin = f" ({Path(where[-1].filename).name}:{where[-1].lineno})" if where else ""
    return RunRecord(plan=plan, status=ERROR, end_reason=ERROR,
                     message=f"{type(exc).__name__}: {exc}{origin}", t_final=t_final,
                     wall_time=time.perf_counter() - wall0)


def fly(plan: RunPlan, series_dir: str | Path | None = None, *, write_csv: bool = False,
        runner: Callable | None = None, keep_result: bool = True,
        series_rate: float | None = SERIES_RATE_HZ) -> RunRecord:
    """Fly ``plan`` and reduce it to a :class:`RunRecord`; never raises for a bad run.

    Parameters
    ----------
    plan : RunPlan
    series_dir : path or None  where to write ``<name>.parquet`` (and ``.csv``); None: nowhere
    write_csv : bool  also write the time series as CSV
    series_rate : float or None  [Hz]  rate of the stored series (float32); None: every sample
    runner : callable ``runner(scenario) -> Result`` or None  (None: ``slungload.sim.run``)
    keep_result : bool  keep the Result in the record (False: indicators only, for tables of
        many runs; nothing large crosses the process pool)
    """
    wall0 = time.perf_counter()
    try:
        sc = plan.scenario()
    except Exception as exc:  # a refused override is this run's failure, not the batch's
        return _error_record(plan, exc, float(plan.t_final or float("nan")), wall0)
    t_final = float(sc.sim.t_final)
    if not plan.available:
        return RunRecord(plan=plan, status=SKIPPED, end_reason=SKIPPED, t_final=t_final,
                         message=f"not available on this plant ({plan.model} loop flies "
                                 f"{', '.join(sorted(registry.flying(plan.model))).upper()} only)")
    if runner is None:
        from slungload.sim import run as runner
    try:
        result = runner(sc)
    except Exception as exc:
        return _error_record(plan, exc, t_final, wall0)
    reason = result.end_reason if isinstance(result.end_reason, EndReason) else EndReason(result.end_reason)
    t = np.asarray(result.t, dtype=float)
    record = RunRecord(plan=plan, status=FAILED if reason.failed else OK, end_reason=reason.value,
                       message=result.message, result=result, t_final=t_final,
                       t_end=float(t[-1]) if t.size else float("nan"))
    try:
        record.indicators = compute_indicators(result)
        record.to_end = indicators_to_end(result)
    except Exception as exc:  # keep the flight; say the reduction failed
        record.message = (record.message + "; " if record.message else "") + \
            f"indicators failed: {type(exc).__name__}: {exc}"
    if series_dir is not None and t.size:
        record.files = _write_series(result, Path(series_dir) / plan.name, write_csv, series_rate)
    if not keep_result:
        record.result = None
    record.wall_time = time.perf_counter() - wall0
    return record


def thin_series(df, rate_hz: float | None):
    """Every k-th row (k from the recorded rate) and float32 values: what a plot or a check by
    eye needs, at about 1/8 of the size. ``rate_hz`` None: the frame unchanged."""
    import numpy as np

    if rate_hz is None or len(df) < 2:
        return df
    dt = float(np.median(np.diff(df.index.to_numpy(dtype=float))))
    k = max(1, int(round(1.0 / (rate_hz * dt)))) if dt > 0 else 1
    keep = np.zeros(len(df), dtype=bool)
    keep[::k] = True
    keep[-1] = True  # the last sample says how the run ended
    out = df[keep]
    f32 = np.finfo(np.float32).max
    # a blown-up run's huge values stay float64 rather than turn into inf
    small = [c for c in out.columns if out[c].dtype == "float64"
             and not (np.abs(out[c].to_numpy()[np.isfinite(out[c].to_numpy())]) >= f32).any()]
    return out.astype({c: "float32" for c in small})


def _write_series(result, stem: Path, write_csv: bool, rate_hz: float | None = SERIES_RATE_HZ) -> tuple[str, ...]:
    stem.parent.mkdir(parents=True, exist_ok=True)
    df = thin_series(series_frame(result), rate_hz)
    files = []
    from slungload.fsio import atomic_path

    path = stem.parent / f"{stem.name}.parquet"  # not with_suffix: run names contain dots (0.8kz)
    with atomic_path(path) as tmp:  # temporary name, renamed: never a half-written series
        df.to_parquet(tmp, compression="zstd")
    files.append(str(path))
    if write_csv:
        path = stem.parent / f"{stem.name}.csv"
        with atomic_path(path) as tmp:
            df.to_csv(tmp, float_format="%.9g")
        files.append(str(path))
    return tuple(files)
