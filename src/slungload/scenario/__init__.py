"""Scenario specification (frozen dataclasses) and TOML loading."""
from slungload.scenario.loader import from_dict, load_scenario, shipped_scenarios  # noqa: F401
from slungload.scenario.spec import G0, Scenario, ScenarioError  # noqa: F401
