"""Campaigns: many runs of one scenario, gridded or drawn at random, on a local pool or Dask.

    spec = load_campaign("campaigns/tc1-robustness.toml")
    outcome = run_campaign(spec, "out/campaigns/tc1-robustness", workers=4)

Modules: ``spec`` (campaign files and validation), ``plan`` (expansion into runs and seeds),
``execute`` (one run -> one row, in a worker), ``backends`` (process pool, Dask), ``store``
(Parquet parts, resume), ``summary`` (statistics, figures, summary.md), ``engine``
(``run_campaign``), ``cli`` (the ``slungload campaign`` subcommand).
"""
from slungload.campaign.cli import add_campaign_parser, cli_main, run_campaign_command  # noqa: F401
from slungload.campaign.engine import CampaignOutcome, run_campaign  # noqa: F401
from slungload.campaign.execute import RunOutcome, default_runner, execute_run  # noqa: F401
from slungload.campaign.plan import RunSpec, expand, parameter_rng, sample_seed  # noqa: F401
from slungload.campaign.spec import CampaignError, CampaignSpec, load_campaign, parse_campaign  # noqa: F401
