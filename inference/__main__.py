"""``python -m inference``: inspect, convert and export checkpoints (see ``inference.cli``)."""

import sys

from inference.cli import main

sys.exit(main())
