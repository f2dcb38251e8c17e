"""``python -m ingest PATH...``: sources, topics and frame counts of a drive."""

import sys

from ingest.cli import main

sys.exit(main())
