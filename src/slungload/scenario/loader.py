"""Load scenarios from TOML (by shipped name or by path) into validated :class:`Scenario` objects.

Unknown keys, missing keys and bad values are refused with :class:`ScenarioError` naming the
dotted field, the value and the reason.
"""
from __future__ import annotations

import copy
import dataclasses
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from slungload.scenario.spec import (
    AtmosphereParams, CableParams, CTCGains, EstimatorParams, FormationParams, ImprovedGains, InitialState, LinkParams,
    MotorParams, ObserverGains, PayloadParams, PX4Params, ReferenceSpec, RotorLayout, RotorParams, Scenario,
    ScenarioError, SensorParams, SimSettings, VehicleParams, WindParams,
)

SECTIONS: dict[str, type] = {
    "vehicle": VehicleParams,
    "rotor": RotorParams,
    "rotor_layout": RotorLayout,
    "motor": MotorParams,
    "payload": PayloadParams,
    "cable": CableParams,
    "formation": FormationParams,
    "gains": CTCGains,
    "initial": InitialState,
    "reference": ReferenceSpec,
    "sim": SimSettings,
    "px4": PX4Params,
    "atmosphere": AtmosphereParams,
    "wind": WindParams,
    "sensors": SensorParams,
    "link": LinkParams,
    "sdc": ImprovedGains,
    "dob": ObserverGains,
    "estimator": EstimatorParams,
}
TOP_LEVEL = {"name", "description", "model", "controller", "drag"}


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped inside the package."""
    d = resources.files("slungload.scenario") / "data"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def _read_toml(name_or_path: str | Path) -> tuple[dict, str]:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ScenarioError("scenario", str(name_or_path), "no such file")
        src = str(p)
        text = _read_text(p, "scenario")
    else:
        res = resources.files("slungload.scenario") / "data" / f"{name_or_path}.toml"
        if not res.is_file():
            raise ScenarioError("scenario", str(name_or_path),
                                f"not a file and not a shipped scenario (shipped: {', '.join(shipped_scenarios())})")
        text = res.read_text()
        src = f"<shipped {name_or_path}>"
    return parse_toml(text, "scenario", src), src


def _read_text(p: Path, field: str) -> str:
    """A file's text as UTF-8 (TOML's encoding), or ScenarioError naming the file and the reason."""
    try:
        return p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(field, str(p), f"not UTF-8 text (byte {exc.start}: {exc.reason}); TOML files are UTF-8") \
            from None
    except OSError as exc:
        raise ScenarioError(field, str(p), f"cannot read it ({exc.strerror or exc})") from None


def parse_toml(text: str, field: str, src: str) -> dict:
    """``tomllib.loads`` with every failure a ScenarioError (bad syntax, deep nesting, huge integers)."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(field, src, f"not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(field, src, "not usable TOML: arrays or tables nested too deeply") from None
    except ValueError as exc:  # e.g. an integer beyond Python's int-string conversion limit
        raise ScenarioError(field, src, f"not usable TOML: {exc}") from None


def _build_section(name: str, cls: type, data: Any):
    if not isinstance(data, dict):
        raise ScenarioError(name, data, "expected a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            raise ScenarioError(f"{name}.{key}", data[key], f"unknown key (known: {', '.join(fields)})")
    for fname, f in fields.items():
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if required and fname not in data:
            raise ScenarioError(f"{name}.{fname}", None, "missing key")
    try:
        return cls(**data)
    except ScenarioError as exc:
        fld = exc.field if exc.field == name or exc.field.startswith(name + ".") else f"{name}.{exc.field}"
        raise ScenarioError(fld, exc.value, exc.reason) from None


def from_dict(data: dict) -> Scenario:
    """Build a validated Scenario from a nested dict (as read from TOML)."""
    for key in data:
        if key not in SECTIONS and key not in TOP_LEVEL:
            raise ScenarioError(key, data[key], "unknown key")
    kwargs: dict[str, Any] = {}
    for key in ("name", "model", "controller"):
        if key not in data:
            raise ScenarioError(key, None, "missing key")
        if not isinstance(data[key], str):
            raise ScenarioError(key, data[key], "expected a string")
        kwargs[key] = data[key]
    kwargs["description"] = str(data.get("description", ""))
    if "drag" in data:
        if not isinstance(data["drag"], bool):
            raise ScenarioError("drag", data["drag"], "expected true or false")
        kwargs["drag"] = data["drag"]
    for sec, cls in SECTIONS.items():
        f = next(f for f in dataclasses.fields(Scenario) if f.name == sec)
        optional = f.default_factory is not dataclasses.MISSING
        if sec not in data:
            if optional:
                continue
            raise ScenarioError(sec, None, "missing table")
        kwargs[sec] = _build_section(sec, cls, data[sec])
    try:
        return Scenario(**kwargs)
    except ScenarioError as exc:
        raise exc from None


def load_scenario(name_or_path: str | Path, **overrides: Any) -> Scenario:
    """Load a shipped scenario by name (``"tc1"``) or a TOML file by path.

    ``overrides`` are dotted paths, e.g. ``load_scenario("tc1", **{"payload.mass": 120.0})``.
    """
    data, _ = _read_toml(name_or_path)
    if overrides:
        data = _apply(data, overrides)
    return from_dict(data)


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def scenario_to_dict(sc: Scenario) -> dict:
    out: dict[str, Any] = {k: getattr(sc, k) for k in ("name", "description", "model", "controller", "drag")}
    for sec in SECTIONS:
        obj = getattr(sc, sec)
        out[sec] = {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    return out


def _apply(data: dict, changes: dict[str, Any]) -> dict:
    data = copy.deepcopy(data)
    for path, value in changes.items():
        parts = path.split(".")
        node = data
        if not isinstance(path, str) or not all(parts):
            raise ScenarioError(str(path), value, "expected a dotted field like 'payload.mass'")
        for i, p in enumerate(parts[:-1]):
            if p not in SECTIONS and node is data:
                raise ScenarioError(path, value, "unknown section")
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ScenarioError(path, value, f"{'.'.join(parts[:i + 1])} is a value, not a table")
        node[parts[-1]] = _plain(value)
    return data


def apply_overrides(sc: Scenario, changes: dict[str, Any]) -> Scenario:
    """A re-validated copy of ``sc`` with dotted-path changes applied."""
    return from_dict(_apply(scenario_to_dict(sc), changes))
