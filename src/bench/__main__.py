"""``python -m src.bench``: the benchmarks' command line (:func:`src.bench.cli.main`)."""

import sys

from .cli import main

sys.exit(main())
