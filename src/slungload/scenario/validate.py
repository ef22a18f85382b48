"""The scenario's validators: every refusal is a :class:`ScenarioError` naming field, value, reason.

Used by the parameter dataclasses of scenario/spec.py, scenario/gains.py and their loader;
each coerces one field of a frozen dataclass in its ``__post_init__`` and stores it back.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np


class ScenarioError(ValueError):
    """A scenario value was refused. ``field`` is the dotted path, ``value`` what was given."""

    def __init__(self, field_name: str, value: Any, reason: str):
        self.field = field_name
        self.value = value
        self.reason = reason
        super().__init__(f"{field_name} = {value!r}: {reason}")


class CannotHoverError(ScenarioError):
    """No hover exists for this scenario (no trim, no rotor speed, hover thrust out of range).

    A ScenarioError where it is raised; ``slungload.sim.run`` turns it into a run that ends
    ``cannot_hover`` before its first step.
    """


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


def _given(value) -> bool:
    """False for an empty list, tuple or array (a list field's "not given" default), True
    otherwise. A value numpy cannot read as an array (ragged, mixed) counts as given, so that
    the field's own check refuses it by name rather than numpy raising here."""
    try:
        return np.size(value) > 0
    except (TypeError, ValueError):
        return True


def _vec(obj, name: str, n: int) -> np.ndarray:
    """Coerce field ``name`` to a read-only float array of length n, or refuse it."""
    raw = getattr(obj, name)
    try:
        arr = np.array(raw, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise ScenarioError(name, raw, f"expected {n} numbers") from None
    if arr.size == 1 and n > 1:
        arr = np.full(n, float(arr[0]))
    if arr.size != n:
        raise ScenarioError(name, raw, f"expected {n} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(name, raw, "must be finite")
    arr.setflags(write=False)
    _set(obj, name, arr)
    return arr


def _num(obj, name: str, *, positive=False, nonneg=False, lo=None, hi=None, integer=False):
    raw = getattr(obj, name)
    if isinstance(raw, bool) or not isinstance(raw, (int, float, np.integer, np.floating)):
        raise ScenarioError(name, raw, "expected a number")
    try:
        val = float(raw)
    except OverflowError:  # an integer beyond the float range (a 400-digit TOML integer)
        raise ScenarioError(name, f"{str(raw)[:20]}... ({len(str(raw))} digits)", "too large for a float") from None
    if not math.isfinite(val):
        raise ScenarioError(name, raw, "must be finite")
    if integer:
        if val != int(val):
            raise ScenarioError(name, raw, "must be a whole number")
        val = int(val)
    if positive and not val > 0:
        raise ScenarioError(name, raw, "must be positive")
    if nonneg and val < 0:
        raise ScenarioError(name, raw, "must be non-negative")
    if lo is not None and val < lo:
        raise ScenarioError(name, raw, f"must be >= {lo}")
    if hi is not None and val > hi:
        raise ScenarioError(name, raw, f"must be <= {hi}")
    _set(obj, name, val)
    return val


def _choice(obj, name: str, choices):
    raw = getattr(obj, name)
    try:
        known = raw in choices
    except TypeError:  # unhashable (a list or table where a word belongs)
        known = False
    if not known:
        raise ScenarioError(name, raw, f"must be one of {sorted(choices)}")
    return raw
