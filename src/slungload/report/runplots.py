"""The plots a reader looks for in one flight, drawn from a saved run or a Result.

:func:`load_run` reads a run file (Parquet or CSV with the columns of
:meth:`Result.to_dataframe <slungload.sim.result.Result.to_dataframe>`, as written by
``slungload run --out`` and by ``slungload reproduce`` into ``series/``) into a
:class:`RunData`; :func:`as_run` wraps a Result or a DataFrame the same way. Metadata
(scenario, plant, controller, reference, seed, why the run ended) comes from a sibling
``<stem>.json`` when there is one, else is inferred from the file name and the columns and
marked as inferred.

:func:`run_figures` returns the set, one matplotlib Figure (Agg canvas, no pyplot) each:

- ``swing``: swing angle ζ [deg] and rate ζ̇ [deg/s] (Section 3.2)
- ``tension``: cable tensions [N]
- ``thrust``: thrust magnitude produced and commanded [N]; rotor speeds [rad/s] (hi-fi plant)
- ``attitude``: roll, pitch, yaw of each vehicle [deg] (hi-fi plant)
- ``position_error``: δ_i = P_r + d̄_i - r_i per vehicle and ρ = P_r - r of the CoG [m], NED
- ``ground_track``: north against east of the vehicles, the load and P_r [m]

:func:`plot_run` writes them as PNG (:func:`run_pngs`, :func:`figure_png`: the same figures at a
chosen dpi, size and palette; report.html inlines each run's set at :data:`COMPACT`). A
failed or early-ended run is labelled in every title and an × marks where each curve stops.
In a failed run, a signal whose final moments dwarf the rest (a crash spike) gets axes from
robust percentiles of the samples before them, with the samples outside shaded and their
range written in the panel (:func:`robust_limits`); a run that flew to its end keeps every
sample in view.
"""
from __future__ import annotations

import io
import json
import math
import re
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from slungload.fsio import atomic_path
from slungload.metrics.indicators import RAD2DEG, swing_angle, swing_rate
from slungload.sim.result import EndReason

DPI = 120
# report.html's set of each run (figure_png): 9 in x 0.75 at 90 dpi = 608 px, two to a row at
# their own pixel size; a 256-colour palette. 13-45 kB a figure instead of 80-240 kB (hi-fi, full length).
COMPACT = {"dpi": 90, "scale": 0.75, "colors": 256}
TITLE_CHARS = 68  # a title line at 10 pt fits the 7.5 in ground track at COMPACT's scale (5.6 in)
VEHICLE_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")
RUN_SUFFIXES = (".parquet", ".pq", ".csv")
FAILED_REASONS = frozenset({r.value for r in EndReason if r.failed} | {"error"})

# Columns every run file must have (vehicle 1; more vehicles are found by number).
_REQUIRED = ("r1_x", "r1_y", "r1_z", "v1_x", "v1_y", "v1_z", "r_load_x", "r_load_y", "r_load_z",
             "v_load_x", "v_load_y", "v_load_z", "r_ref_x", "r_ref_y", "r_ref_z", "tension_1")
_MODELS = ("hifi", "pointmass")


class RunFileError(ValueError):
    """A run file was refused: ``path`` names it, ``reason`` says why."""

    def __init__(self, path, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


# --------------------------------------------------------------------------- run data
@dataclass
class RunMeta:
    """What is known about a run besides its samples.

    Attributes
    ----------
    name : str  file stem or scenario name
    scenario : str or None  shipped scenario name or TOML path
    model, controller, reference : str or None
    seed : int or None
    kz_scale : float  CTC K_z scale (reproduction variants ``ctc-0.8kz`` etc.)
    end_reason : str or None  an EndReason value ('time_up', 'crashed', ...)
    message : str
    t_final : float  [s]  time the run was asked to reach (NaN if unknown)
    source : str  'json' (sibling summary), 'result' (a Result in memory) or 'inferred'
    overrides : dict  dotted scenario overrides recorded with the run
    scenario_dict : dict or None  a full scenario recorded in the summary (scenario_to_dict form)
    """

    name: str = "run"
    scenario: str | None = None
    model: str | None = None
    controller: str | None = None
    reference: str | None = None
    seed: int | None = None
    kz_scale: float = 1.0
    end_reason: str | None = None
    message: str = ""
    t_final: float = float("nan")
    source: str = "inferred"
    overrides: dict = field(default_factory=dict)
    scenario_dict: dict | None = field(default=None, repr=False)


@dataclass
class RunData:
    """One run's samples (DataFrame indexed by t [s]) with its metadata and, where it could
    be rebuilt, its Scenario (for d̄_i, masses, t_final, rotor layout and limits)."""

    frame: Any
    meta: RunMeta
    scenario: Any = None

    # ---- arrays
    @property
    def t(self) -> np.ndarray:
        return np.asarray(self.frame.index, dtype=float)

    @property
    def n_vehicles(self) -> int:
        n = 0
        while f"r{n + 1}_x" in self.frame.columns:
            n += 1
        return n

    def _stack(self, fmt: str, labels) -> np.ndarray:
        nv = self.n_vehicles
        return np.stack([np.stack([self.frame[fmt.format(i=i + 1, a=a)].to_numpy(float) for a in labels], -1)
                         for i in range(nv)], axis=1)

    def _has(self, fmt: str, labels) -> bool:
        return all(fmt.format(i=i + 1, a=a) in self.frame.columns for i in range(self.n_vehicles) for a in labels)

    def _vec(self, prefix: str) -> np.ndarray:
        return np.stack([self.frame[f"{prefix}_{a}"].to_numpy(float) for a in "xyz"], -1)

    @property
    def r_vehicles(self) -> np.ndarray:
        """[m], shape (N, nv, 3), NED."""
        return self._stack("r{i}_{a}", "xyz")

    @property
    def v_vehicles(self) -> np.ndarray:
        return self._stack("v{i}_{a}", "xyz")

    @property
    def r_load(self) -> np.ndarray:
        return self._vec("r_load")

    @property
    def v_load(self) -> np.ndarray:
        return self._vec("v_load")

    @property
    def r_ref(self) -> np.ndarray:
        return self._vec("r_ref")

    @property
    def tension(self) -> np.ndarray:
        """[N], shape (N, nv)."""
        return np.stack([self.frame[f"tension_{i + 1}"].to_numpy(float) for i in range(self.n_vehicles)], -1)

    @property
    def thrust(self) -> np.ndarray | None:
        return self._stack("thrust{i}_{a}", "xyz") if self._has("thrust{i}_{a}", "xyz") else None

    @property
    def thrust_cmd(self) -> np.ndarray | None:
        return self._stack("u_cmd{i}_{a}", "xyz") if self._has("u_cmd{i}_{a}", "xyz") else None

    @property
    def quat(self) -> np.ndarray | None:
        """body->NED Hamilton quaternion (w, x, y, z), shape (N, nv, 4), or None."""
        return self._stack("q{i}_{a}", "wxyz") if self._has("q{i}_{a}", "wxyz") else None

    @property
    def euler(self) -> np.ndarray | None:
        """roll, pitch, yaw (3-2-1) [rad], shape (N, nv, 3), or None."""
        if self._has("euler{i}_{a}", ("roll", "pitch", "yaw")):
            return self._stack("euler{i}_{a}", ("roll", "pitch", "yaw"))
        q = self.quat
        if q is None:
            return None
        w, x, y, z = (q[..., k] for k in range(4))
        roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.stack([roll, pitch, yaw], axis=-1)

    @property
    def rotor_speed(self) -> np.ndarray | None:
        """[rad/s], shape (N, nv, n_rotors), or None."""
        nr = 0
        while f"rotor_speed1_{nr + 1}" in self.frame.columns:
            nr += 1
        if nr == 0:
            return None
        return np.stack([np.stack([self.frame[f"rotor_speed{i + 1}_{j + 1}"].to_numpy(float) for j in range(nr)], -1)
                         for i in range(self.n_vehicles)], axis=1)

    # ---- status
    @property
    def t_end(self) -> float:
        t = self.t
        return float(t[-1]) if t.size else float("nan")

    @property
    def status(self) -> str:
        """'failed', 'early' (stopped before t_final without failing) or 'ok'."""
        reason = (self.meta.end_reason or "").lower()
        if reason in FAILED_REASONS:
            return "failed"
        tf = self.meta.t_final
        t = self.t
        dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        if math.isfinite(tf) and t.size and self.t_end < tf - max(dt, 1e-9 * tf):
            return "early"
        return "ok"

    def label(self) -> str:
        """One line naming the run: scenario, plant, controller, reference, seed."""
        m = self.meta
        parts = [m.scenario or m.name]
        if m.model:
            parts.append(m.model)
        if m.controller:
            parts.append(m.controller.upper() + (f" {m.kz_scale:g} K_z" if m.kz_scale != 1.0 else ""))
        if m.reference:
            parts.append(f"reference {m.reference}")
        if m.seed is not None:
            parts.append(f"seed {m.seed}")
        return " · ".join(parts) + (" (metadata inferred from the file name)" if m.source == "inferred" else "")

    def status_line(self) -> str:
        """How the run ended, in words; upper case FAILED for a failed run."""
        m = self.meta
        of = f" of {m.t_final:g} s" if math.isfinite(m.t_final) else ""
        when = f"at t = {self.t_end:.2f} s{of}"
        reason = m.end_reason or "end reason unknown"
        msg = f": {m.message}" if m.message else ""
        if self.status == "failed":
            return f"FAILED ({reason}) {when}{msg}"
        if self.status == "early":
            return f"ended early ({reason}) {when}{msg}"
        return f"{reason} {when}"

    # ---- derived
    def d_bar(self) -> tuple[np.ndarray, str]:
        """Desired offsets d̄_i of the vehicles from P_r [m], shape (nv, 3), and where they
        came from: Lemma 1 for the run's scenario, else the first sample (a run starts at trim)."""
        if self.scenario is not None:
            try:
                from slungload.model.geometry import trim_for

                d = np.asarray(trim_for(self.scenario).d_bar, dtype=float)
                if d.shape[0] == self.n_vehicles:
                    return d, "Lemma 1"
            except Exception:  # a scenario the trim cannot solve: fall back to the data
                pass
        return self.r_vehicles[0] - self.r_ref[0][None, :], "first sample"

    def cog(self) -> np.ndarray | None:
        """Formation CoG (16) [m], shape (N, 3), when the masses are known."""
        if self.scenario is None:
            return None
        m, ml = self.scenario.vehicle.mass, self.scenario.payload.mass
        return (m * self.r_vehicles.sum(axis=1) + ml * self.r_load) / (m * self.n_vehicles + ml)


def _check_frame(df, path) -> Any:
    import pandas as pd

    if not isinstance(df, pd.DataFrame):
        raise RunFileError(path, f"expected a table of samples, got {type(df).__name__}")
    if "t" in df.columns:
        df = df.set_index("t")
    missing = [c for c in _REQUIRED if c not in df.columns]
    if missing:
        shown = ", ".join(missing[:6]) + (", ..." if len(missing) > 6 else "")
        raise RunFileError(path, f"not a slungload run: missing column(s) {shown} (expected the columns of "
                                 f"Result.to_dataframe(): t, r1_x, ..., r_load_x, ..., tension_1, ...)")
    if df.index.name != "t":
        raise RunFileError(path, f"not a slungload run: no time column 't' (index is {df.index.name!r})")
    if len(df) < 2:
        raise RunFileError(path, f"{len(df)} sample(s): a run needs at least 2 to plot")
    t = np.asarray(df.index, dtype=float)
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise RunFileError(path, "time column 't' is not finite and strictly increasing")
    return df


def _flatten(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and k not in ("scenario", "overrides", "set"):
            for k2, v2 in v.items():
                out.setdefault(k2, v2)
        out[k] = v
    return out


def _meta_from_name(stem: str) -> RunMeta:
    """Read what the file name says: ``tc1-hifi-vc`` (run --out), ``tc1-ctc-0.8kz-quintic``
    (reproduce), ``...-seed3`` / ``...-s3``."""
    from slungload.control import registry
    from slungload.scenario.loader import shipped_scenarios
    from slungload.scenario.spec import REFERENCE_KINDS

    meta = RunMeta(name=stem)
    tokens = stem.split("-")
    if tokens and tokens[0] in shipped_scenarios():
        meta.scenario = tokens[0]
    controllers, references = set(registry.names()), set(REFERENCE_KINDS)
    k = 1
    while k < len(tokens):
        # names with hyphens ('ctc-cog', 'swing-optimal', 'closed-loop-optimal'): the longest known
        # name starting at this token wins, so 'ctc-cog' is not read as 'ctc'
        for j in range(len(tokens), k, -1):
            word = "-".join(tokens[k:j])
            if word in controllers or word in references:
                if word in controllers:
                    meta.controller = word
                else:
                    meta.reference = word
                break
        else:
            j = k + 1
            tok = tokens[k]
            if tok in _MODELS:
                meta.model = tok
            elif (m := re.fullmatch(r"(\d+(?:\.\d+)?)kz", tok)) and tokens[k - 1] == "ctc":
                meta.kz_scale = float(m.group(1))
            elif m := re.fullmatch(r"(?:seed|s)(\d+)", tok):
                meta.seed = int(m.group(1))
        k = j
    return meta


def _meta_from_json(path: Path, stem: str) -> RunMeta:
    try:
        raw = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise RunFileError(path, f"metadata file is not valid JSON ({exc})") from None
    if not isinstance(raw, dict):
        raise RunFileError(path, "metadata file must hold a JSON object")
    d = _flatten(raw)
    meta = _meta_from_name(stem)
    meta.source = "json"
    sc = d.get("scenario", d.get("scenario_name"))
    if isinstance(sc, dict):
        meta.scenario = sc.get("name", meta.scenario)
    elif isinstance(sc, str):
        meta.scenario = sc
    for key in ("model", "controller"):
        if isinstance(d.get(key), str):
            setattr(meta, key, d[key])
    ref = d.get("reference_kind", d.get("reference"))
    if isinstance(ref, dict):
        ref = ref.get("kind")
    if isinstance(ref, str):
        meta.reference = ref
    seed = d.get("seed")
    if isinstance(seed, (int, float)) and not isinstance(seed, bool):
        meta.seed = int(seed)
    for key in ("end_reason", "status"):
        if isinstance(d.get(key), str):
            meta.end_reason = d[key]
            break
    if isinstance(d.get("message"), str):
        meta.message = d["message"]
    tf = d.get("t_final")
    if isinstance(tf, (int, float)) and not isinstance(tf, bool):
        meta.t_final = float(tf)
    over = d.get("overrides", d.get("set"))
    if isinstance(over, dict):
        meta.overrides = dict(over)
    sd = next((raw[k] for k in ("scenario_spec", "scenario") if isinstance(raw.get(k), dict)), None)  # run --out: scenario_spec
    meta.scenario_dict = sd
    if sd is not None:  # a full scenario (scenario_to_dict form) fills what the summary left out
        meta.model = meta.model or sd.get("model")
        meta.controller = meta.controller or sd.get("controller")
        if not meta.reference and isinstance(sd.get("reference"), dict):
            meta.reference = sd["reference"].get("kind")
        sim = sd.get("sim") if isinstance(sd.get("sim"), dict) else {}
        if meta.seed is None and isinstance(sim.get("seed"), int):
            meta.seed = sim["seed"]
        if not math.isfinite(meta.t_final) and isinstance(sim.get("t_final"), (int, float)):
            meta.t_final = float(sim["t_final"])
    return meta


def _scenario_for(meta: RunMeta):
    """The Scenario the run flew, rebuilt from its metadata; None when it cannot be."""
    from slungload.scenario.loader import from_dict, load_scenario

    sd = meta.scenario_dict
    try:
        if isinstance(sd, dict) and "vehicle" in sd:
            return from_dict(sd)
        if not meta.scenario:
            return None
        over: dict[str, Any] = dict(meta.overrides)
        if meta.model:
            over.setdefault("model", meta.model)
        if meta.controller:
            over.setdefault("controller", meta.controller)
        if meta.reference:
            over.setdefault("reference.kind", meta.reference)
        if meta.seed is not None:
            over.setdefault("sim.seed", meta.seed)
        if meta.kz_scale != 1.0:
            over.setdefault("gains.kz_scale", meta.kz_scale)
        return load_scenario(meta.scenario, **over)
    except Exception:  # metadata that does not rebuild a scenario: plot without it
        return None


def _infer_end(run: RunData) -> None:
    """Fill end_reason and t_final when no summary says them."""
    sc = run.scenario
    if sc is not None and not math.isfinite(run.meta.t_final):
        run.meta.t_final = float(sc.sim.t_final)
    if run.meta.end_reason:
        return
    tail = run.frame[list(_REQUIRED)].iloc[-1].to_numpy(float)
    z = np.concatenate([run.r_vehicles[-1, :, 2], run.r_load[-1, 2:3]])
    if not np.all(np.isfinite(tail)):
        run.meta.end_reason, run.meta.message = "diverged", "non-finite state in the last sample (inferred)"
    elif np.any(z >= 0.0):
        run.meta.end_reason, run.meta.message = "crashed", "a body at or below the ground in the last sample (inferred)"
    elif math.isfinite(run.meta.t_final) and run.status == "early":
        run.meta.end_reason = "unknown"
        run.meta.message = "stopped before t_final, no summary says why"
    elif math.isfinite(run.meta.t_final):
        run.meta.end_reason = "time_up"


def load_run(path: str | Path) -> RunData:
    """Read a saved run: ``.parquet``/``.pq`` or ``.csv`` with Result.to_dataframe() columns.

    Metadata from ``<stem>.json`` beside the file when present, else from the file name.
    Raises :class:`RunFileError` naming the file and the reason (missing, unknown suffix,
    unreadable, wrong columns).
    """
    import pandas as pd

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in RUN_SUFFIXES:
        raise RunFileError(path, f"unknown suffix {path.suffix!r}: expected one of {', '.join(RUN_SUFFIXES)}")
    if not path.is_file():
        raise RunFileError(path, "no such file" if not path.exists() else "not a file")
    try:
        if suffix == ".csv":
            df = pd.read_csv(path)
        else:
            df = pd.read_parquet(path)
    except Exception as exc:  # pyarrow / parser errors: name the file, not a traceback
        raise RunFileError(path, f"cannot read as {suffix[1:].upper()} ({type(exc).__name__}: {exc})") from None
    side = path.with_name(path.stem + ".json")
    meta = _meta_from_json(side, path.stem) if side.is_file() else _meta_from_name(path.stem)
    if len(df) < 2 and meta.end_reason:
        raise RunFileError(path, f"{len(df)} sample(s) recorded: nothing to plot (the run ended "
                                 f"{meta.end_reason}{': ' + meta.message if meta.message else ''})")
    df = _check_frame(df, path)
    run = RunData(frame=df, meta=meta, scenario=_scenario_for(meta))
    if meta.model is None:
        meta.model = "hifi" if run.quat is not None else "pointmass"
    _infer_end(run)
    return run


def as_run(obj, meta: RunMeta | None = None) -> RunData:
    """A :class:`RunData` from a Result, a DataFrame (Result.to_dataframe() columns), a
    RunData or a path."""
    import pandas as pd

    if isinstance(obj, RunData):
        return obj
    if isinstance(obj, (str, Path)):
        return load_run(obj)
    if isinstance(obj, pd.DataFrame):
        run = RunData(frame=_check_frame(obj, "<DataFrame>"), meta=meta or RunMeta(name="run"))
        run.scenario = _scenario_for(run.meta)
        _infer_end(run)
        return run
    if hasattr(obj, "to_dataframe") and hasattr(obj, "scenario"):
        sc = obj.scenario
        reason = getattr(obj.end_reason, "value", obj.end_reason)
        m = meta or RunMeta(name=f"{sc.name}-{sc.model}-{sc.controller}-{sc.reference.kind}", scenario=sc.name,
                            model=sc.model, controller=sc.controller, reference=sc.reference.kind,
                            seed=int(sc.sim.seed), kz_scale=float(getattr(sc.gains, "kz_scale", 1.0)),
                            end_reason=str(reason), message=obj.message, t_final=float(sc.sim.t_final),
                            source="result")
        return RunData(frame=_check_frame(obj.to_dataframe(), "<Result>"), meta=m, scenario=sc)
    raise TypeError(f"cannot plot a {type(obj).__name__}: expected a Result, a DataFrame or a path")


# --------------------------------------------------------------------------- axes helpers
def robust_limits(values, lo_pct: float = 0.5, hi_pct: float = 99.5, factor: float = 3.0, pad: float = 0.08,
                  basis=None, clip: bool = True):
    """y-limits that a few extreme samples (a crash spike) do not set.

    With p_lo, p_hi the ``lo_pct``/``hi_pct`` percentiles of the finite samples (of
    ``basis`` when given: for a failed run, the samples before its final moments): when the
    full range exceeds ``factor`` times p_hi - p_lo, the limits are p_lo, p_hi widened by
    25 % of that span and ``clipped`` is True; otherwise the full range padded by ``pad``.
    A legitimate short peak (a step's overshoot) stays within the factor and is not clipped.
    ``clip`` False: always the full range (the plots clip failed runs only: a run that flew
    to its end keeps every sample in view).

    Returns
    -------
    (lo, hi), clipped : tuple of float, bool
    """
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (-1.0, 1.0), False
    lo, hi = float(v.min()), float(v.max())
    b = v if basis is None else np.asarray(basis, dtype=float).ravel()
    b = b[np.isfinite(b)]
    if b.size == 0:
        b = v
    p_lo, p_hi = (float(x) for x in np.percentile(b, [lo_pct, hi_pct]))
    span = p_hi - p_lo
    if span <= 0:
        span = max(abs(p_hi), 1.0) * 0.1
    if clip and hi - lo > factor * span:
        return (p_lo - 0.25 * span, p_hi + 0.25 * span), True
    # a (nearly) flat signal keeps a span of 0.2 % of its size, so the ticks are not read at
    # rounding level (566.1050882655 N on a constant tension)
    floor = 2e-3 * max(abs(lo), abs(hi)) if max(abs(lo), abs(hi)) > 0 else 0.1
    if hi - lo < floor:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 0.5 * floor, mid + 0.5 * floor
    full = hi - lo
    return (lo - pad * full, hi + pad * full), False


def runs_limits(curves, pad: float = 0.08, widen: float = 0.5):
    """y-limits for several runs in one panel, set by no crash spike.

    ``curves``: iterable of ``(t, y, failed)``. Every finite sample of the runs that flew is
    in view. A failed run counts only with its samples before its final moments
    (:func:`_final_moments`), and of those the :func:`robust_limits` range; when runs that
    flew share the panel, that range may widen theirs by at most ``widen`` times their span
    on each side, so a run that crashed early (the load falling for its whole second of
    flight) never squeezes the runs that flew into a corner.

    Returns
    -------
    (lo, hi), clipped : tuple of float, bool  clipped: some finite sample lies outside
    """
    flew, fail, every = [], [], []
    for t, y, failed in curves:
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float).reshape(len(t), -1)
        every.append(y[np.isfinite(y)])
        if failed:
            keep = ~_final_moments(t) if len(t) > 10 else np.ones(len(t), dtype=bool)
            pre = y[keep]
            pre = pre[np.isfinite(pre)]
            if pre.size >= 10:
                (lo, hi), _ = robust_limits(pre, pad=pad)
                fail.append((lo, hi))
            continue
        fin = y[np.isfinite(y)]
        if fin.size:
            lo, hi = float(fin.min()), float(fin.max())
            full = hi - lo if hi > lo else max(abs(hi), 1.0) * 0.1
            flew.append((lo - pad * full, hi + pad * full))
    allv = np.concatenate(every) if every else np.zeros(0)
    if not flew and not fail:  # nothing but failed runs too short to judge: every finite sample
        return robust_limits(allv, clip=False, pad=pad)
    if flew:
        lo, hi = min(s[0] for s in flew), max(s[1] for s in flew)
        room = widen * (hi - lo)
        if fail:
            lo = max(lo - room, min(lo, min(s[0] for s in fail)))
            hi = min(hi + room, max(hi, max(s[1] for s in fail)))
    else:
        lo, hi = min(s[0] for s in fail), max(s[1] for s in fail)
    clipped = bool(allv.size) and bool(allv.min() < lo or allv.max() > hi)
    return (lo, hi), clipped


def _final_moments(t) -> np.ndarray:
    """Mask of the last max(0.5 s, 2 %) of a run: where a crash or divergence spikes."""
    t = np.asarray(t, dtype=float)
    tail = max(0.5, 0.02 * (t[-1] - t[0]))
    return t > t[-1] - tail


def _apply_limits(ax, t, series: list[np.ndarray], unit: str, failed: bool = False) -> None:
    """Set robust y-limits on ``ax``; shade where any of ``series`` leaves them and say by how much.

    Only a failed run is clipped, with percentiles from the samples before its final moments."""
    allv = np.concatenate([np.asarray(s, float).ravel() for s in series]) if series else np.zeros(0)
    basis = None
    if failed and len(t) > 10:
        keep = ~_final_moments(t)
        if keep.sum() >= 10:
            basis = np.concatenate([np.asarray(s, float).reshape(len(t), -1)[keep].ravel() for s in series])
    (lo, hi), clipped = robust_limits(allv, basis=basis, clip=failed)
    ax.set_ylim(lo, hi)
    ax.ticklabel_format(axis="y", useOffset=False)
    if not clipped:
        return
    outside = np.zeros(len(t), dtype=bool)
    for s in series:
        s = np.asarray(s, float)
        s = s.reshape(len(t), -1)
        with np.errstate(invalid="ignore"):
            outside |= np.any((s < lo) | (s > hi) | ~np.isfinite(s), axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], outside.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color="tab:red", alpha=0.12, lw=0)
    finite = allv[np.isfinite(allv)]
    ax.text(0.01, 0.97, f"axis clipped (shaded: off scale); full range [{finite.min():.4g}, {finite.max():.4g}] {unit}",
            transform=ax.transAxes, ha="left", va="top", fontsize=7.5, color="tab:red",
            bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})


def waypoints(run: RunData) -> np.ndarray | None:
    """The scenario's waypoints [m] NED, shape (n, 3), or None."""
    if run.scenario is None:
        return None
    w = np.asarray(run.scenario.reference.waypoints, dtype=float).reshape(-1, 3)
    return w if len(w) else None


def view_points(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    """Every drawn position (vehicles, load, P_r, waypoints) [m] NED, shape (M, 3), and the
    subset that sets a view's extent: all of them, or for a failed run those before its final
    moments (and the waypoints)."""
    pts = np.concatenate([run.r_vehicles, run.r_load[:, None, :], run.r_ref[:, None, :]], axis=1)  # (N, nv+2, 3)
    basis = pts
    if run.status == "failed" and len(run.t) > 10:
        keep = ~_final_moments(run.t)
        if keep.sum() >= 10:
            basis = pts[keep]
    pts, basis = pts.reshape(-1, 3), basis.reshape(-1, 3)
    wps = waypoints(run)
    if wps is not None:  # a mission not flown to its end still shows where it was going
        wps = np.repeat(wps, max(1, len(basis) // (50 * len(wps))), axis=0)  # weight against the percentiles
        pts, basis = np.concatenate([pts, wps]), np.concatenate([basis, wps])
    return pts, basis


def _new_figure(nrows: int, ncols: int = 1, size=(9.0, 6.5), sharex: bool = True):
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False, sharex=sharex)


def _title(fig, run: RunData, what: str) -> None:
    """What the figure shows, the run's label and how it ended, wrapped to the narrowest figure
    drawn (ground track at COMPACT size): a failure's long message never pushes 'FAILED (why) at
    t = ...' out of the picture; the message is cut after three lines."""
    fail = run.status != "ok"
    lines = [*textwrap.wrap(what, TITLE_CHARS), *textwrap.wrap(run.label(), TITLE_CHARS),
             *textwrap.wrap(run.status_line(), TITLE_CHARS, max_lines=3, placeholder=" …")]
    fig.suptitle("\n".join(lines), fontsize=10,
                 color="tab:red" if run.status == "failed" else ("darkorange" if fail else "black"))


def _plot_lines(ax, run: RunData, t, ys, labels, colors, unit, styles=None):
    for k, (y, lab, c) in enumerate(zip(ys, labels, colors)):
        st = (styles or [{}] * len(ys))[k]
        ax.plot(t, y, color=c, label=lab, **{"lw": 1.3, **st})
        if run.status != "ok":
            fin = np.flatnonzero(np.isfinite(y))
            if fin.size:
                ax.plot(t[fin[-1]], y[fin[-1]], "x", ms=9, mew=2, color=c)
    _apply_limits(ax, t, list(ys), unit, failed=run.status == "failed")
    ax.grid(True, alpha=0.3)


def _no_data(ax, text):
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.35")
    ax.set_yticks([])


def _legend(ax, **kw):
    h, labels = ax.get_legend_handles_labels()
    if h:
        ax.legend(loc=kw.pop("loc", "upper right"), fontsize=8, **kw)


# --------------------------------------------------------------------------- figures
def swing_plot(run) -> Figure:
    """ζ(t) [deg] and ζ̇(t) [deg/s] (Section 3.2, the analytic rate)."""
    run = as_run(run)
    t = run.t
    fig, axes = _new_figure(2)
    if run.n_vehicles < 2:
        _no_data(axes[0, 0], "swing angle needs two vehicles")
    else:
        zeta = swing_angle(run.r_vehicles, run.r_load) * RAD2DEG
        zeta_dot = swing_rate(run.r_vehicles, run.v_vehicles, run.r_load, run.v_load) * RAD2DEG
        _plot_lines(axes[0, 0], run, t, [zeta], [r"$\zeta$"], ["black"], "deg")
        _plot_lines(axes[1, 0], run, t, [zeta_dot], [r"$\dot\zeta$"], ["tab:red"], "deg/s")
    axes[0, 0].set_ylabel(r"swing angle $\zeta$ [deg]")
    axes[1, 0].set_ylabel(r"swing rate $\dot\zeta$ [deg/s]")
    axes[-1, 0].set_xlabel("time t [s]")
    _title(fig, run, "Load swing")
    return fig


def tension_plot(run) -> Figure:
    """Cable tension of each vehicle [N], with the Lemma 1 trim tension when known."""
    run = as_run(run)
    t = run.t
    fig, axes = _new_figure(1, size=(9.0, 4.4))
    ax = axes[0, 0]
    nv = run.n_vehicles
    _plot_lines(ax, run, t, [run.tension[:, i] for i in range(nv)], [f"cable {i + 1}" for i in range(nv)],
                VEHICLE_COLORS, "N")
    if run.scenario is not None:
        try:
            from slungload.model.geometry import trim_for

            for k, T in enumerate(np.unique(np.atleast_1d(trim_for(run.scenario).tension))):  # one per distinct value
                ax.axhline(T, color="0.4", ls=":", lw=1.0, label="trim tension" if k == 0 else None)
        except Exception:
            pass
    ax.set_ylabel("cable tension [N]")
    ax.set_xlabel("time t [s]")
    _legend(ax)
    _title(fig, run, "Cable tensions")
    return fig


def thrust_plot(run) -> Figure:
    """|thrust| produced (solid) and commanded (dashed) [N]; rotor speeds [rad/s] per vehicle."""
    run = as_run(run)
    t = run.t
    nv = run.n_vehicles
    rs = run.rotor_speed
    fig, axes = _new_figure(1 + nv, size=(9.0, 3.0 + 2.2 * nv))
    ax = axes[0, 0]
    ys, labels, colors, styles = [], [], [], []
    for name, arr, ls in (("produced", run.thrust, "-"), ("commanded", run.thrust_cmd, "--")):
        if arr is None:
            continue
        for i in range(nv):
            ys.append(np.linalg.norm(arr[:, i], axis=-1))
            labels.append(f"vehicle {i + 1} {name}")
            colors.append(VEHICLE_COLORS[i % len(VEHICLE_COLORS)])
            styles.append({"ls": ls, "lw": 1.3 if ls == "-" else 1.0})
    if ys:
        _plot_lines(ax, run, t, ys, labels, colors, "N", styles)
        _legend(ax, ncol=2)
    else:
        _no_data(ax, "no thrust recorded")
    ax.set_ylabel("thrust |T| [N]")
    omega_max = None
    if run.scenario is not None:
        omega_max = getattr(getattr(run.scenario, "motor", None), "omega_max", None)
    upper = None
    if run.scenario is not None and rs is not None:
        up = np.asarray(getattr(run.scenario.rotor_layout, "upper", []), dtype=float)
        upper = up.astype(bool) if up.shape == (rs.shape[2],) and 0 < up.sum() < up.size else None
    for i in range(nv):
        ax = axes[1 + i, 0]
        if rs is None:
            _no_data(ax, "no rotors: the point-mass plant records thrust only")
        else:
            # eight noisy lines hide each other: the band spans all rotors, lines are means
            w = rs[:, i, :]
            with np.errstate(invalid="ignore"):
                ax.fill_between(t, np.nanmin(w, axis=1), np.nanmax(w, axis=1), color="0.75", alpha=0.6, lw=0,
                                label=f"range over the {w.shape[1]} rotors")
            if upper is not None:
                ys = [np.nanmean(w[:, upper], axis=1), np.nanmean(w[:, ~upper], axis=1)]
                labels = ["mean of the upper rotors", "mean of the lower rotors"]
                colors = ["tab:blue", "tab:purple"]
                ys, labels, colors = ys[::-1], labels[::-1], colors[::-1]  # upper drawn dashed, on top
            else:
                ys, labels, colors = [np.nanmean(w, axis=1)], ["mean over the rotors"], ["tab:blue"]
            _plot_lines(ax, run, t, ys, labels, colors, "rad/s",
                        [{"lw": 1.3}, {"lw": 1.5, "ls": "--"}][:len(ys)])
            _apply_limits(ax, t, [w], "rad/s", failed=run.status == "failed")
            if omega_max and float(omega_max) <= ax.get_ylim()[1]:
                ax.axhline(float(omega_max), color="tab:red", ls=":", lw=1.0, label=r"$\Omega_{max}$")
            elif omega_max:
                ax.text(0.99, 0.97, rf"$\Omega_{{max}}$ = {float(omega_max):g} rad/s (above the axis)",
                        transform=ax.transAxes, ha="right", va="top", fontsize=7.5, color="tab:red")
            _legend(ax, ncol=4, loc="lower right")
        ax.set_ylabel(f"vehicle {i + 1}\nrotor speed [rad/s]")
    axes[-1, 0].set_xlabel("time t [s]")
    _title(fig, run, "Thrust and rotor speeds")
    return fig


def attitude_plot(run) -> Figure:
    """Roll, pitch and yaw (3-2-1 Euler angles of the body->NED quaternion) [deg]."""
    run = as_run(run)
    t = run.t
    eul = run.euler
    fig, axes = _new_figure(3, size=(9.0, 7.0))
    names = ("roll", "pitch", "yaw")
    for k, name in enumerate(names):
        ax = axes[k, 0]
        if eul is None:
            _no_data(ax, "no attitude: the point-mass plant has none")
        else:
            ys = []
            for i in range(run.n_vehicles):
                y = eul[:, i, k]
                if name == "yaw":
                    fin = np.isfinite(y)
                    y = y.copy()
                    y[fin] = np.unwrap(y[fin])
                ys.append(y * RAD2DEG)
            _plot_lines(ax, run, t, ys, [f"vehicle {i + 1}" for i in range(run.n_vehicles)], VEHICLE_COLORS, "deg")
            _legend(ax)
        ax.set_ylabel(f"{name} [deg]")
    axes[-1, 0].set_xlabel("time t [s]")
    _title(fig, run, "Vehicle attitudes")
    return fig


def position_error_plot(run) -> Figure:
    """δ_i = P_r + d̄_i - r_i for each vehicle and ρ = P_r - r for the CoG (11)-(22) [m], per NED axis."""
    run = as_run(run)
    t = run.t
    d_bar, source = run.d_bar()
    delta = run.r_ref[:, None, :] + d_bar[None] - run.r_vehicles
    cog = run.cog()
    fig, axes = _new_figure(3, size=(9.0, 7.0))
    for k, axis in enumerate(("north", "east", "down")):
        ax = axes[k, 0]
        ys = [delta[:, i, k] for i in range(run.n_vehicles)]
        labels = [rf"vehicle {i + 1} $\delta_{i + 1}$" for i in range(run.n_vehicles)]
        colors = list(VEHICLE_COLORS[:run.n_vehicles])
        if cog is not None:
            ys.append(run.r_ref[:, k] - cog[:, k])
            labels.append(r"CoG $\rho$")
            colors.append("black")
        _plot_lines(ax, run, t, ys, labels, colors, "m")
        ax.set_ylabel(f"{axis} error [m]")
        _legend(ax)
    axes[-1, 0].set_xlabel("time t [s]")
    note = f"d̄ from {source}" + ("" if cog is not None else "; CoG error needs the scenario's masses (not known)")
    _title(fig, run, f"Position errors ({note})")
    return fig


def ground_track_plot(run) -> Figure:
    """North against east [m]: vehicles, load, reference point P_r; start ○, end × (failed) or ●."""
    run = as_run(run)
    fig, axes = _new_figure(1, size=(7.5, 7.0), sharex=False)
    ax = axes[0, 0]
    ref = run.r_ref
    ax.plot(ref[:, 1], ref[:, 0], "k--", lw=1.6, zorder=5, label=r"reference point $P_r$")
    tracks = [(run.r_vehicles[:, i], f"vehicle {i + 1}", VEHICLE_COLORS[i % len(VEHICLE_COLORS)])
              for i in range(run.n_vehicles)] + [(run.r_load, "load", "0.45")]
    end_marker = "x" if run.status != "ok" else "o"
    for r, lab, c in tracks:
        fin = np.all(np.isfinite(r), axis=1)
        r = r[fin]
        if not len(r):
            continue
        ax.plot(r[:, 1], r[:, 0], color=c, lw=1.4, label=lab)
        ax.plot(r[0, 1], r[0, 0], "o", mfc="white", mec=c, ms=7)
        ax.plot(r[-1, 1], r[-1, 0], end_marker, color=c, ms=8, mew=2)
    wps = waypoints(run)
    if wps is not None:
        ax.plot(wps[:, 1], wps[:, 0], "s", ms=8, mfc="none", mec="tab:green", mew=1.5, label="waypoints")
        for j, w in enumerate(wps):
            ax.annotate(f"WP{j + 1}", (w[1], w[0]), textcoords="offset points", xytext=(6, 5), fontsize=8,
                        color="tab:green")
    # robust limits so a diverged end does not shrink the flight to a dot
    allp, basis = view_points(run)
    failed = run.status == "failed"
    (xlo, xhi), cx = robust_limits(allp[:, 1], basis=basis[:, 1], clip=failed)
    (ylo, yhi), cy = robust_limits(allp[:, 0], basis=basis[:, 0], clip=failed)
    half = max(xhi - xlo, yhi - ylo, 2.0) / 2
    xc, yc = (xlo + xhi) / 2, (ylo + yhi) / 2
    ax.set_xlim(xc - half, xc + half)
    ax.set_ylim(yc - half, yc + half)
    ax.set_aspect("equal")
    if cx or cy:
        ax.text(0.01, 0.99, "view clipped: part of the track is off scale", transform=ax.transAxes, ha="left",
                va="top", fontsize=8, color="tab:red")
    ax.set_xlabel(r"east $y_E$ [m]")
    ax.set_ylabel(r"north $x_E$ [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    _title(fig, run, "Ground track (start ○, end " + ("×" if run.status != "ok" else "●") + ")")
    return fig


def _estimate_columns(run) -> bool:
    return f"r_load_est_{3 * run.n_vehicles - 1}" in run.frame.columns and "v_load_est_0" in run.frame.columns


def estimate_plot(run) -> Figure:
    """ζ and ζ̇ of each vehicle's on-board load estimate (``sensors.payload_source = "estimator"``,
    the true vehicle positions with the estimated load) against the truth, and the load position
    error |r_est,i - r_l| [m]."""
    run = as_run(run)
    t = run.t
    fig, axes = _new_figure(3, size=(9.0, 8.0))
    if run.n_vehicles < 2 or not _estimate_columns(run):
        _no_data(axes[0, 0], "no on-board estimate in this run (sensors.payload_source = \"estimator\")")
    else:
        nv = run.n_vehicles
        est_r = np.stack([run.frame[f"r_load_est_{3 * i + a}"].to_numpy(float) for i in range(nv) for a in range(3)],
                         -1).reshape(-1, nv, 3)
        est_v = np.stack([run.frame[f"v_load_est_{3 * i + a}"].to_numpy(float) for i in range(nv) for a in range(3)],
                         -1).reshape(-1, nv, 3)
        rv, vv, rl, vl = run.r_vehicles, run.v_vehicles, run.r_load, run.v_load
        z = [swing_angle(rv, rl) * RAD2DEG] + [swing_angle(rv, est_r[:, i]) * RAD2DEG for i in range(nv)]
        zd = [swing_rate(rv, vv, rl, vl) * RAD2DEG] + [swing_rate(rv, vv, est_r[:, i], est_v[:, i]) * RAD2DEG
                                                        for i in range(nv)]
        labels = ["truth"] + [f"vehicle {i + 1}'s estimate" for i in range(nv)]
        colors = ["black"] + list(VEHICLE_COLORS[:nv])
        styles = [{"lw": 2.0}] + [{"lw": 1.0, "ls": "--"}] * nv
        _plot_lines(axes[0, 0], run, t, z, labels, colors, "deg", styles)
        _plot_lines(axes[1, 0], run, t, zd, labels, colors, "deg/s", styles)
        _plot_lines(axes[2, 0], run, t, [np.linalg.norm(est_r[:, i] - rl, axis=1) for i in range(nv)],
                    labels[1:], colors[1:], "m")
        _legend(axes[0, 0])
    axes[0, 0].set_ylabel(r"swing angle $\zeta$ [deg]")
    axes[1, 0].set_ylabel(r"swing rate $\dot\zeta$ [deg/s]")
    axes[2, 0].set_ylabel("load position error [m]")
    axes[-1, 0].set_xlabel("time t [s]")
    _title(fig, run, "On-board load estimate against the truth")
    return fig


PLOTS = {
    "swing": swing_plot,
    "tension": tension_plot,
    "thrust": thrust_plot,
    "attitude": attitude_plot,
    "position_error": position_error_plot,
    "ground_track": ground_track_plot,
}
EXTRA_PLOTS = {"estimate": estimate_plot}  # drawn by default only for runs that carry an on-board estimate
PLOT_TITLES = {"swing": "swing angle ζ and rate ζ̇", "tension": "cable tensions", "thrust": "thrust and rotor speeds",
               "attitude": "roll, pitch, yaw", "position_error": "position errors δ_i and ρ",
               "ground_track": "ground track", "estimate": "on-board load estimate against the truth"}


def run_figures(run, which=None) -> dict[str, Figure]:
    """The plot set for one run (Result, DataFrame, RunData or path): name -> Figure."""
    run = as_run(run)
    names = which or list(PLOTS) + (["estimate"] if _estimate_columns(run) else [])
    return {name: {**PLOTS, **EXTRA_PLOTS}[name](run) for name in names}


def figure_png(fig: Figure, *, dpi: float = DPI, scale: float = 1.0, colors: int | None = None) -> bytes:
    """``fig`` as PNG bytes: at ``dpi``, its size times ``scale`` (the layout is constrained,
    so it is laid out again at the new size; fonts keep their point size, so a smaller
    ``scale`` gives the text more of the picture), and with ``colors`` set, reduced to a
    palette of that many colours (octree, no dithering: a line plot's few colours survive,
    the file is about a third). The defaults are what ``slungload plot`` writes."""
    for name, value, ok in (("dpi", dpi, dpi > 0), ("scale", scale, scale > 0),
                            ("colors", colors, colors is None or 2 <= colors <= 256)):
        if not ok:
            raise ValueError(f"figure_png: {name} = {value!r}: expected "
                             + ("2 to 256 (a PNG palette)" if name == "colors" else "a positive number"))
    w, h = fig.get_size_inches()
    buf = io.BytesIO()
    try:
        if scale != 1.0:
            fig.set_size_inches(w * scale, h * scale)
        fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": "slungload"})
    finally:
        fig.set_size_inches(w, h)
    if colors is None:
        return buf.getvalue()
    from PIL import Image  # Pillow: matplotlib writes its PNGs with it (a dependency of matplotlib and imageio)

    img = Image.open(io.BytesIO(buf.getvalue())).convert("RGB")
    img = img.quantize(colors=int(colors), method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    out = io.BytesIO()
    img.save(out, format="PNG", optimize=True, pnginfo=_png_info())
    return out.getvalue()


def _png_info():
    from PIL.PngImagePlugin import PngInfo

    info = PngInfo()
    info.add_text("Software", "slungload")
    return info


def run_pngs(run, which=None, *, dpi: float = DPI, scale: float = 1.0, colors: int | None = None) -> dict[str, bytes]:
    """:func:`run_figures` as PNG bytes (:func:`figure_png`): name -> bytes. ``slungload plot``
    writes them at the defaults; report.html inlines them at :data:`COMPACT`."""
    return {name: figure_png(fig, dpi=dpi, scale=scale, colors=colors) for name, fig in run_figures(run, which).items()}


def plot_run(run, out_dir: str | Path, prefix: str | None = None, which=None, **png) -> list[Path]:
    """Write :func:`run_pngs` as ``<out_dir>/<prefix>_<name>.png`` and return the paths;
    ``png``: :func:`figure_png`'s ``dpi``, ``scale``, ``colors``."""
    run = as_run(run)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prefix = prefix or run.meta.name
    paths = []
    for name, data in run_pngs(run, which, **png).items():
        p = out / f"{prefix}_{name}.png"
        with atomic_path(p) as tmp:
            tmp.write_bytes(data)
        paths.append(p)
    return paths
