"""``python -m slungload``: the same command line as the ``slungload`` script."""
import sys

from slungload.cli import main

sys.exit(main())
