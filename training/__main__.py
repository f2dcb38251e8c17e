"""``python -m training``: train ENet or LaneNet, or make the demo checkpoints (see ``cli``)."""

import sys

from training.cli import main

sys.exit(main())
