"""``python -m slungload.campaign FILE [--out DIR] [--workers N] ...``"""
import sys

from slungload.campaign.cli import cli_main

sys.exit(cli_main())
