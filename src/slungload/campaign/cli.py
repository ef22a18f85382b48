"""The ``slungload campaign`` subcommand.

The lead's ``cli.py`` wires it in with :func:`add_campaign_parser` and dispatches to
:func:`run_campaign_command`; :func:`cli_main` runs it stand-alone
(``python -m slungload.campaign FILE ...``).
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading

from slungload.argtypes import positive_int
from slungload.scenario.spec import ScenarioError


def _configure(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("file", metavar="FILE", help="campaign TOML file (see docs/campaigns.md)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default out/campaigns/<name>); rerunning resumes from it")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, default=None, metavar="N",
                       help="local worker processes (default: number of CPUs)")
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="run on an existing Dask cluster, e.g. tcp://10.0.0.5:8786")
    where.add_argument("--dask-local", type=positive_int, default=None, metavar="N",
                       help="start a local Dask cluster of N single-thread worker processes")
    p.add_argument("--max-runs", type=int, default=None, metavar="K",
                   help="fly at most K of the missing runs, then stop (resume later)")
    p.add_argument("--retry-failed", action="store_true", help="fly again the stored runs that failed")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--dry-run", action="store_true", help="print the run plan and exit")
    p.add_argument("--force", action="store_true",
                   help="write into a non-empty --out folder that is not a campaign folder (refused otherwise)")
    return p


def add_campaign_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``campaign`` to an ``argparse`` subparsers object; returns the new parser."""
    p = subparsers.add_parser("campaign", help="Monte Carlo and parameter sweeps of a scenario",
                              description="Run a campaign file: many runs of one scenario, locally or on Dask.")
    _configure(p)
    p.set_defaults(func=run_campaign_command)
    return p


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into the same clean stop as Ctrl-C (finished rows written, workers ended)."""


def _on_sigterm(signum, frame):
    raise Terminated()


def run_campaign_command(args: argparse.Namespace) -> int:
    """Execute a parsed ``campaign`` command.

    Returns the exit status: 0 done (failed runs are data), 2 refused (before any run), 3 workers
    cannot start or the Dask scheduler cannot be reached, 4 an output could not be written (disk
    full, ...; what was stored is intact), 130 interrupted (SIGINT), 143 terminated (SIGTERM).
    After 130/143 (or a SIGKILL) the same command resumes.
    """
    from slungload.campaign.backends import WorkerStartError
    from slungload.campaign.engine import default_out_dir, run_campaign
    from slungload.campaign.plan import expand
    from slungload.campaign.spec import load_campaign

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        spec = load_campaign(args.file)
        if args.dry_run:
            plan = expand(spec)
            print(f"campaign {spec.name}: {len(plan)} runs, spec hash {spec.spec_hash[:12]}, "
                  f"output {args.out or default_out_dir(spec)}")
            for r in plan[:20]:
                print(f"  {r.run_id:>20}  seed {r.seed:>20}  {r.params}")
            if len(plan) > 20:
                print(f"  ... {len(plan) - 20} more")
            return 0
        outcome = run_campaign(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                               dask_local=args.dask_local, max_runs=args.max_runs,
                               retry_failed=args.retry_failed, plots=not args.no_plots,
                               force=getattr(args, "force", False))
    except ScenarioError as exc:  # CampaignError included
        print(f"slungload campaign: refused: {exc}", file=sys.stderr)
        return 2
    except WorkerStartError as exc:
        print(f"slungload campaign: {exc}", file=sys.stderr)
        return 3
    except OSError as exc:
        from slungload.cli import _stdout_gone

        if isinstance(exc, BrokenPipeError) and _stdout_gone():
            raise  # stdout's reader left (| head): slungload.cli.main stops quietly
        print(f"slungload campaign: error: {exc}", file=sys.stderr)
        return 4
    except KeyboardInterrupt as exc:
        what = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        print(f"\nslungload campaign: {what}; finished runs are stored, rerun the same command to resume",
              file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    print(f"campaign {spec.name}: {len(outcome.table)}/{outcome.n_runs} runs stored "
          f"({outcome.n_executed} flown now, {outcome.n_skipped} skipped, {outcome.n_failed} failed); "
          f"summary: {outcome.out_dir / 'summary.md'}")
    return 0  # failed runs are data of the campaign, listed in summary.md


def cli_main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point: ``cli_main(["campaigns/tc1-robustness.toml", "--workers", "4"])``."""
    p = _configure(argparse.ArgumentParser(prog="slungload campaign",
                                           description="Run a campaign file: many runs of one scenario."))
    return run_campaign_command(p.parse_args(argv))
