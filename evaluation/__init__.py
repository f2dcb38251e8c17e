"""Benchmarks of the two networks: Cityscapes per-class IoU / mIoU (ENet) and the TuSimple lane
benchmark (LaneNet), defined as the official scripts define them.

The metrics take plain arrays (``cityscapes``: train-id maps; ``tusimple``: lanes as x per row,
made from instance maps by ``job_lanes``); ``cityscapes_run`` / ``tusimple_run`` run a
network over a dataset folder; ``python -m evaluation`` is the command line (``cli``).
"""
