"""Campaigns: many runs of one scenario, gridded or drawn at random, on a local pool or Dask.

    spec = load_campaign("campaigns/tc1-robustness.toml")
    outcome = run_campaign(spec, "out/campaigns/tc1-robustness", workers=4)

Modules: ``spec`` (campaign files and validation), ``plan`` (expansion into runs and seeds),
``execute`` (one run -> one row, in a worker), ``backends`` (process pool, Dask), ``store``
(Parquet parts, resume), ``summary`` (statistics, figures, summary.md), ``engine``
(``run_campaign``), ``cli`` (the ``slungload campaign`` subcommand).

Names are imported on first use: a worker process unpickling ``execute_run`` then loads
neither pandas nor matplotlib.
"""
from importlib import import_module

_EXPORTS = {
    "add_campaign_parser": "cli", "cli_main": "cli", "run_campaign_command": "cli",
    "CampaignOutcome": "engine", "run_campaign": "engine",
    "RunOutcome": "execute", "default_runner": "execute", "execute_run": "execute",
    "RunSpec": "plan", "expand": "plan", "parameter_rng": "plan", "sample_seed": "plan",
    "CampaignError": "spec", "CampaignSpec": "spec", "load_campaign": "spec", "parse_campaign": "spec",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(import_module(f"slungload.campaign.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'slungload.campaign' has no attribute {name!r}")
