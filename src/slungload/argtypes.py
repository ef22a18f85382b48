"""argparse value types shared by the command-line entry points.

argparse prefixes a type's error with the option's name ("argument --workers: ..."), so the
messages here name the value and the reason only.
"""
from __future__ import annotations

import argparse


def _whole_at_least(text: str, low: int) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if n < low:
        raise argparse.ArgumentTypeError(f"{text!r} must be a whole number >= {low}")
    return n


def positive_int(text: str) -> int:
    """A whole number >= 1 (process counts, run counts)."""
    return _whole_at_least(text, 1)


def nonneg_int(text: str) -> int:
    """A whole number >= 0 (extra seeds)."""
    return _whole_at_least(text, 0)


def scenario_setting(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` for ``--set``: KEY a dotted scenario path (``payload.mass``), VALUE parsed as
    a TOML value (``120.0``, ``[0.0, 10.0, 0.0]``, ``true``, ``"quintic"``); a VALUE that is not
    TOML is taken as a plain string, so ``reference.kind=quintic`` works unquoted."""
    import tomllib

    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"{text!r}: expected KEY=VALUE, e.g. payload.mass=120")
    if not all(part.strip() and part == part.strip() for part in key.split(".")):
        raise argparse.ArgumentTypeError(f"{text!r}: {key!r} is not a dotted key (e.g. reference.kind)")
    value = value.strip()
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError, ValueError):
        parsed = value  # a bare word
    return key, parsed


def settings_dict(pairs) -> dict:
    """The ``--set`` pairs as load_scenario overrides (a later KEY wins)."""
    return dict(pairs or ())


def add_set_option(parser: argparse.ArgumentParser) -> None:
    """``--set KEY=VALUE`` (repeatable) on a command that takes a scenario."""
    parser.add_argument("--set", action="append", type=scenario_setting, metavar="KEY=VALUE", default=[],
                        help="change one scenario value (dotted key, TOML value; repeatable), "
                             "e.g. --set payload.mass=120 --set reference.kind=quintic")
