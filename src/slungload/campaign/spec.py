"""Campaign files: TOML in, a validated, frozen :class:`CampaignSpec` out.

A campaign is many runs of one base scenario: a list of controllers, overrides applied to every
run, and ``[vary]`` entries over dotted scenario fields ("payload.mass", "gains.kz_scale",
"initial.load_offset[2]"), either gridded (cartesian product) or drawn at random (Monte Carlo).
See docs/campaigns.md for the file format. A bad file is refused with :class:`CampaignError`
naming the field, the value and the reason, before any run starts.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from slungload.scenario.loader import _read_text, load_scenario, parse_toml
from slungload.scenario.spec import Scenario, ScenarioError

MAX_RUNS = 1_000_000  # runs of one campaign: the plan is a list in memory, the table one row per run
FORMAT_VERSION = 1  # bump when the meaning of a stored row changes: old results then stop matching

GRID_KINDS = ("values", "linspace", "scale_values", "scale_linspace")
RANDOM_KINDS = ("uniform", "normal", "loguniform", "integers", "choice", "scale_uniform", "scale_normal")
KINDS = GRID_KINDS + RANDOM_KINDS
MODES = ("grid", "monte_carlo")
TOP_KEYS = ("name", "description", "scenario", "controllers", "mode", "samples", "seed",
            "indicators", "overrides", "vary")

_PATH_RE = re.compile(r"^(?P<field>[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)?)(?P<index>(\[\d+\])*)$")


class CampaignError(ScenarioError):
    """A campaign file was refused. ``field`` is the dotted key in the campaign file."""


# --------------------------------------------------------------------------- value checks
def _is_number(x) -> bool:
    return not isinstance(x, bool) and isinstance(x, (int, float, np.integer, np.floating))


def _finite_array(field: str, raw, shape: tuple) -> np.ndarray:
    """``raw`` as a finite float array broadcastable to ``shape`` (a scalar always is)."""
    try:
        arr = np.array(raw, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise CampaignError(field, raw, "expected a number or a list of numbers") from None
    if not np.all(np.isfinite(arr)):
        raise CampaignError(field, raw, "must be finite")
    if arr.ndim and arr.shape != shape:
        raise CampaignError(field, raw, f"expected a number or shape {list(shape)} like the base value")
    return arr


def _pair(field: str, raw, shape: tuple) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(raw, list) or len(raw) != 2:
        raise CampaignError(field, raw, "expected [a, b]")
    return _finite_array(f"{field}[0]", raw[0], shape), _finite_array(f"{field}[1]", raw[1], shape)


def _count(field: str, raw) -> int:
    if not _is_number(raw) or not math.isfinite(raw) or raw != int(raw) or raw < 1:
        raise CampaignError(field, raw, "must be a whole number >= 1")
    return int(raw)


def _plain(v: Any) -> Any:
    """numpy scalars and arrays -> Python numbers and (nested) lists, for TOML/JSON/Parquet."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


# --------------------------------------------------------------------------- one varied field
@dataclass(frozen=True)
class Variation:
    """One ``[vary]`` entry: which field, which law, and the base value it may scale.

    ``path`` is a dotted scenario field, optionally with component indices
    ("initial.load_offset[2]"). ``args`` holds the validated arguments of ``kind``:
    grid kinds ``values``/``linspace`` (and their ``scale_`` forms, which multiply the base value),
    random kinds ``uniform [lo, hi]``, ``normal [mu, sigma]``, ``loguniform [lo, hi]``,
    ``integers [lo, hi]`` (inclusive), ``choice [v, ...]``, ``scale_uniform [a, b]`` and
    ``scale_normal [mu, sigma]`` (factors on the base value).
    """

    path: str
    kind: str
    args: tuple
    base: Any  # the field's value in the base scenario after overrides (number, str or ndarray)

    @property
    def is_grid(self) -> bool:
        return self.kind in GRID_KINDS

    @property
    def field(self) -> str:
        """The dotted scenario field without component indices."""
        return self.path.split("[", 1)[0]

    @property
    def index(self) -> tuple[int, ...]:
        return tuple(int(i) for i in re.findall(r"\[(\d+)\]", self.path))

    def grid_values(self) -> list:
        """Every value of a grid entry, in order."""
        if self.kind == "values":
            return [_plain(v) for v in self.args[0]]
        if self.kind == "scale_values":
            return [_plain(np.asarray(self.base, dtype=float) * f) for f in self.args[0]]
        lo, hi, n = self.args
        pts = np.linspace(lo, hi, n)  # broadcasts vector bounds along a new first axis
        if self.kind == "scale_linspace":
            pts = [np.asarray(self.base, dtype=float) * f for f in pts]
        return [_plain(p) for p in pts]

    def sample(self, rng: np.random.Generator) -> Any:
        """One draw of a random entry from ``rng`` (the run's own stream for this field)."""
        shape = np.shape(self.base) if isinstance(self.base, np.ndarray) else ()
        k, a = self.kind, self.args
        if k == "uniform":
            v = rng.uniform(np.broadcast_to(a[0], shape), np.broadcast_to(a[1], shape))
        elif k == "normal":
            v = rng.normal(np.broadcast_to(a[0], shape), np.broadcast_to(a[1], shape))
        elif k == "loguniform":
            v = np.exp(rng.uniform(np.log(np.broadcast_to(a[0], shape)), np.log(np.broadcast_to(a[1], shape))))
        elif k == "integers":
            v = rng.integers(a[0], a[1], endpoint=True)
        elif k == "choice":
            v = a[0][int(rng.integers(len(a[0])))]
        elif k == "scale_uniform":
            v = np.asarray(self.base, dtype=float) * rng.uniform(a[0], a[1])
        else:  # scale_normal
            v = np.asarray(self.base, dtype=float) * rng.normal(a[0], a[1])
        return _plain(np.asarray(v)[()] if isinstance(v, np.ndarray) else v)


def _base_value(data: dict, path: str, key: str) -> Any:
    """Value of a dotted path (with optional [i] indices) in a scenario dict, or refuse it."""
    m = _PATH_RE.match(path)
    if not m:
        raise CampaignError(key, path, "not a dotted scenario field like 'payload.mass' or 'initial.load_offset[2]'")
    node: Any = data
    for part in m.group("field").split("."):
        if not isinstance(node, dict) or part not in node:
            known = ", ".join(sorted(node)) if isinstance(node, dict) else ""
            raise CampaignError(key, path, f"no such scenario field (known here: {known})")
        node = node[part]
    if isinstance(node, dict):
        raise CampaignError(key, path, "names a section, not a field")
    for i in (int(s) for s in re.findall(r"\[(\d+)\]", m.group("index"))):
        if not isinstance(node, list) or i >= len(node):
            raise CampaignError(key, path, f"index {i} out of range for value {node!r}")
        node = node[i]
    return np.array(node, dtype=float) if isinstance(node, list) else node


def _variation(path: str, entry: Any, base_dict: dict) -> Variation:
    key = f"vary.{path}"
    if not isinstance(entry, dict):
        raise CampaignError(key, entry, "expected a table like { uniform = [0.8, 1.2] }")
    kinds = [k for k in entry if k in KINDS]
    unknown = [k for k in entry if k not in KINDS]
    if unknown:
        raise CampaignError(f"{key}.{unknown[0]}", entry[unknown[0]], f"unknown key (known: {', '.join(KINDS)})")
    if len(kinds) != 1:
        raise CampaignError(key, entry, f"give exactly one of {', '.join(KINDS)}")
    kind = kinds[0]
    raw = entry[kind]
    fkey = f"{key}.{kind}"
    base = _base_value(base_dict, path, key)
    numeric_base = _is_number(base) or isinstance(base, np.ndarray)
    shape = base.shape if isinstance(base, np.ndarray) else ()
    if kind.startswith("scale_") and not numeric_base:
        raise CampaignError(fkey, raw, f"relative forms need a numeric base value, base is {base!r}")

    if kind in ("values", "choice", "scale_values"):
        if not isinstance(raw, list) or not raw:
            raise CampaignError(fkey, raw, "expected a non-empty list")
        if kind == "scale_values":
            args = (tuple(float(_finite_array(f"{fkey}[{j}]", f, ())) for j, f in enumerate(raw)),)
        else:
            args = (tuple(raw),)
    elif kind in ("linspace", "scale_linspace"):
        if not isinstance(raw, list) or len(raw) != 3:
            raise CampaignError(fkey, raw, "expected [lo, hi, n]")
        bshape = () if kind == "scale_linspace" else shape
        lo, hi = _pair(fkey, raw[:2], bshape)
        args = (lo, hi, _count(f"{fkey}[2]", raw[2]))
    elif kind == "integers":
        if not isinstance(raw, list) or len(raw) != 2 or not all(
                _is_number(x) and math.isfinite(x) and x == int(x) for x in raw):
            raise CampaignError(fkey, raw, "expected [lo, hi], whole numbers (both included)")
        if raw[0] > raw[1]:
            raise CampaignError(fkey, raw, "lo must not exceed hi")
        args = (int(raw[0]), int(raw[1]))
    else:
        bshape = () if kind.startswith("scale_") else shape
        a, b = _pair(fkey, raw, bshape)
        if kind in ("uniform", "loguniform", "scale_uniform") and np.any(a > b):
            raise CampaignError(fkey, raw, "lo must not exceed hi")
        if kind == "loguniform" and np.any(a <= 0):
            raise CampaignError(fkey, raw, "loguniform bounds must be positive")
        if kind in ("normal", "scale_normal") and np.any(b < 0):
            raise CampaignError(fkey, raw, "sigma must be non-negative")
        args = (a, b)
    if kind in ("uniform", "normal", "loguniform", "linspace") and not numeric_base:
        raise CampaignError(fkey, raw,
                            f"numeric law for a non-numeric field (base value {base!r}); use values or choice")
    return Variation(path=path, kind=kind, args=args, base=base)


# --------------------------------------------------------------------------- the campaign
@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign. Build with :func:`load_campaign` or :func:`parse_campaign`.

    ``base`` is the base scenario with the overrides applied; ``samples`` is the number of
    random draws, each flown at every grid point by every controller, so the number of runs is
    ``n_grid_points * samples * len(controllers)``.
    """

    name: str
    description: str
    source: str  # where the file came from, for messages
    scenario: str  # the base scenario as given (shipped name or path)
    base: Scenario
    controllers: tuple[str, ...]
    overrides: dict  # dotted path -> value, applied to every run
    variations: tuple[Variation, ...]
    modes: tuple[str, ...]  # subset of MODES
    samples: int
    seed: int  # root of every per-run SeedSequence
    indicators: tuple[str, ...] | None  # indicators kept in the table; None keeps all

    @property
    def grid(self) -> tuple[Variation, ...]:
        return tuple(v for v in self.variations if v.is_grid)

    @property
    def random(self) -> tuple[Variation, ...]:
        return tuple(v for v in self.variations if not v.is_grid)

    @property
    def n_grid_points(self) -> int:
        return math.prod(len(v.grid_values()) for v in self.grid)

    @property
    def n_runs(self) -> int:
        return self.n_grid_points * self.samples * len(self.controllers)

    @property
    def spec_hash(self) -> str:
        """sha256 of everything that decides the runs and their rows (not name/description)."""
        content = {
            "format": FORMAT_VERSION,
            "base": self.base.to_dict() | {"name": "", "description": ""},
            "controllers": list(self.controllers),
            "variations": [[v.path, v.kind, _plain(list(v.args))] for v in self.variations],
            "modes": list(self.modes),
            "samples": self.samples,
            "seed": self.seed,
            "indicators": None if self.indicators is None else list(self.indicators),
        }
        text = json.dumps(content, sort_keys=True, default=_plain, allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()


def _flatten(table: dict, prefix: str, is_leaf) -> dict:
    """Nested TOML tables -> {dotted.path: leaf}. TOML's bare dotted keys nest, quoted ones do not."""
    out = {}
    for k, v in table.items():
        path = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict) and not is_leaf(v):
            out.update(_flatten(v, path, is_leaf))
        else:
            out[path] = v
    return out


def _resolve_scenario(ref: str, base_dir: Path | None) -> str:
    """A path relative to the campaign file stays relative to it; a bare name is a shipped scenario."""
    p = Path(ref)
    if (p.suffix == ".toml" or "/" in ref) and not p.is_absolute() and base_dir is not None:
        return str(base_dir / p)
    return ref


def parse_campaign(data: dict, *, base_dir: str | Path | None = None, source: str = "<dict>") -> CampaignSpec:
    """Validate a campaign given as a nested dict (as read from TOML)."""
    base_dir = Path(base_dir) if base_dir is not None else None
    for k in data:
        if k not in TOP_KEYS:
            raise CampaignError(k, data[k], f"unknown key (known: {', '.join(TOP_KEYS)})")

    name = data.get("name", Path(source).stem if source != "<dict>" else "campaign")
    # the name is a folder name (out/campaigns/<name>): it starts with a letter or digit, so
    # neither '.', '..' nor a hidden name can leave or hide in out/campaigns
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,127}", name):
        raise CampaignError("name", name, "expected a word of letters, digits, '-', '_', '.', '+' (at most 128), "
                                          "starting with a letter or digit")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise CampaignError("description", description, "expected a string")

    if "scenario" not in data:
        raise CampaignError("scenario", None, "missing key (a shipped name like 'tc1' or a path)")
    ref = data["scenario"]
    if not isinstance(ref, str):
        raise CampaignError("scenario", ref, "expected a string")
    try:
        scenario0 = load_scenario(_resolve_scenario(ref, base_dir))
    except ScenarioError as exc:
        raise CampaignError("scenario", ref, f"cannot load it: {exc}") from None

    raw_over = data.get("overrides", {})
    if not isinstance(raw_over, dict):
        raise CampaignError("overrides", raw_over, "expected a table of dotted scenario fields")
    overrides = _flatten(raw_over, "", lambda v: False)
    if "controller" in overrides:
        raise CampaignError("overrides.controller", overrides["controller"], "use the 'controllers' list")
    base = scenario0
    for path, value in overrides.items():
        _base_value(scenario0.to_dict(), path, f"overrides.{path}")
        try:
            base = base.replace(**{path: value})
        except ScenarioError as exc:
            raise CampaignError(f"overrides.{path}", value, exc.reason) from None

    controllers = data.get("controllers", [base.controller])
    if isinstance(controllers, str):
        controllers = [controllers]
    if not isinstance(controllers, list) or not controllers:
        raise CampaignError("controllers", controllers, "expected a non-empty list like ['ctc', 'vc']")
    for i, c in enumerate(controllers):
        try:
            base.replace(controller=c)
        except ScenarioError as exc:
            raise CampaignError(f"controllers[{i}]", c, exc.reason) from None
        if c in controllers[:i]:
            raise CampaignError(f"controllers[{i}]", c, "listed twice")

    raw_vary = data.get("vary", {})
    if not isinstance(raw_vary, dict):
        raise CampaignError("vary", raw_vary, "expected a table of dotted scenario fields")
    vary = _flatten(raw_vary, "", lambda v: any(k in KINDS for k in v))
    base_dict = base.to_dict()
    variations = []
    for path, entry in vary.items():
        if path.split("[", 1)[0] == "controller":
            raise CampaignError(f"vary.{path}", entry, "use the 'controllers' list")
        if path.split("[", 1)[0] in overrides:
            raise CampaignError(f"vary.{path}", entry, "also set in [overrides]; keep one")
        variations.append(_variation(path, entry, base_dict))
    for v in variations:
        clash = [p.path for p in variations if p.field == v.field and p is not v and (not p.index or not v.index)]
        if clash:
            raise CampaignError(f"vary.{v.path}", vary[v.path], f"overlaps vary.{clash[0]}")
    n_points = math.prod(len(v.args[0]) if v.kind in ("values", "scale_values") else v.args[2]
                         for v in variations if v.is_grid)
    n_samples = _count("samples", data["samples"]) if "samples" in data else 1
    if n_points * n_samples * len(controllers) > MAX_RUNS:  # before anything is expanded or allocated
        raise CampaignError("samples" if "samples" in data else "vary", data.get("samples", n_points),
                            f"{n_points} grid points x {n_samples} samples x {len(controllers)} controllers = "
                            f"{n_points * n_samples * len(controllers):.4g} runs exceeds the limit {MAX_RUNS:.0e}")
    for v in variations:  # a value of a choice is known now too: refuse a bad one before any run
        if v.kind == "choice":
            for j, val in enumerate(v.args[0]):
                try:
                    scenario_with(base, {v.path: _plain(val)})
                except ScenarioError as exc:
                    raise CampaignError(f"vary.{v.path}.choice[{j}]", val, exc.reason) from None
    for v in variations:  # a bad grid value is known now; refuse it before any run starts
        if v.is_grid:
            for j, val in enumerate(v.grid_values()):
                try:
                    scenario_with(base, {v.path: val})
                except ScenarioError as exc:
                    raise CampaignError(f"vary.{v.path}.{v.kind}[{j}]", val, exc.reason) from None

    has_grid = any(v.is_grid for v in variations)
    has_random = any(not v.is_grid for v in variations)
    raw_mode = data.get("mode")
    if raw_mode is None:
        modes = [m for m, on in (("grid", has_grid), ("monte_carlo", has_random or "samples" in data)) if on]
        modes = modes or ["grid"]
    else:
        modes = [raw_mode] if isinstance(raw_mode, str) else raw_mode
        if (not isinstance(modes, list) or not modes or any(m not in MODES for m in modes)
                or len(set(modes)) < len(modes)):
            raise CampaignError("mode", raw_mode, "expected 'grid', 'monte_carlo' or ['grid', 'monte_carlo']")
    if has_grid and "grid" not in modes:
        v = next(v for v in variations if v.is_grid)
        raise CampaignError(f"vary.{v.path}", vary[v.path], f"a grid entry ({v.kind}) needs 'grid' in mode")
    if has_random and "monte_carlo" not in modes:
        v = next(v for v in variations if not v.is_grid)
        raise CampaignError(f"vary.{v.path}", vary[v.path], f"a random entry ({v.kind}) needs 'monte_carlo' in mode")
    if "monte_carlo" in modes:
        if "samples" not in data:
            raise CampaignError("samples", None, "missing key: the number of random draws (monte_carlo mode)")
        samples = _count("samples", data["samples"])
    else:
        if "samples" in data:
            raise CampaignError("samples", data["samples"], "only used in monte_carlo mode")
        samples = 1

    seed = data.get("seed", 0)
    if not _is_number(seed) or not math.isfinite(seed) or seed != int(seed) or seed < 0:
        raise CampaignError("seed", seed, "must be a whole number >= 0")

    indicators = data.get("indicators")
    if indicators is not None:
        if not isinstance(indicators, list) or not indicators or not all(isinstance(s, str) for s in indicators):
            raise CampaignError("indicators", indicators, "expected a non-empty list of indicator names")
        for i, s in enumerate(indicators):
            if s in indicators[:i]:
                raise CampaignError(f"indicators[{i}]", s, "listed twice")
        known = known_indicators()
        for i, s in enumerate(indicators):
            if known is not None and s not in known:
                raise CampaignError(f"indicators[{i}]", s, f"unknown indicator (known: {', '.join(known)})")
        indicators = tuple(indicators)

    return CampaignSpec(name=name, description=description, source=source, scenario=ref, base=base,
                        controllers=tuple(controllers), overrides=overrides, variations=tuple(variations),
                        modes=tuple(m for m in MODES if m in modes), samples=samples, seed=int(seed),
                        indicators=indicators)


def load_campaign(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign TOML file; relative scenario paths are relative to it."""
    p = Path(path)
    if not p.is_file():
        raise CampaignError("campaign", str(path), "no such file")
    try:
        data = parse_toml(_read_text(p, "campaign"), "campaign", str(path))
    except CampaignError:
        raise
    except ScenarioError as exc:
        raise CampaignError(exc.field, exc.value, exc.reason) from None
    return parse_campaign(data, base_dir=p.parent, source=str(p))


def known_indicators() -> tuple[str, ...] | None:
    """Names ``compute_indicators`` returns (the keys of its ``INDICATOR_UNITS``), if known."""
    try:
        from slungload.metrics.indicators import INDICATOR_UNITS
    except ImportError:
        return None
    return tuple(INDICATOR_UNITS)


def scenario_with(base: Scenario, params: dict[str, Any], **extra: Any) -> Scenario:
    """``base`` with varied values applied; indexed paths set one component of their field."""
    changes: dict[str, Any] = {}
    data = None
    for path, value in params.items():
        if "[" not in path:
            changes[path] = value
            continue
        field = path.split("[", 1)[0]
        if field not in changes:
            data = data or base.to_dict()
            changes[field] = _plain(_base_value(data, field, field))
        node = changes[field]
        idx = [int(i) for i in re.findall(r"\[(\d+)\]", path)]
        for i in idx[:-1]:
            node = node[i]
        node[idx[-1]] = value
    changes.update(extra)
    return base.replace(**changes)
