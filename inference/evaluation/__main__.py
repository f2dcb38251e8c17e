"""``python -m inference.evaluation``: see ``inference.evaluation.cli``."""

import sys

from inference.evaluation.cli import main

sys.exit(main())
