"""``python -m inference.train``: train ENet or LaneNet, or make the demo checkpoints (see ``cli``)."""

import sys

from inference.train.cli import main

sys.exit(main())
