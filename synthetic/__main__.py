"""``python -m synthetic OUT.bag --frames N --seed S``: a synthetic drive as a ROS1 bag."""

import sys

from synthetic.cli import main

sys.exit(main())
