"""``python -m src.data.synthetic --out DIR --images N --seed S [--format jacquard]``; see :mod:`.cli`."""

import sys

from .cli import main

sys.exit(main())
