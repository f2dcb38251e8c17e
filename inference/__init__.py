"""ENet and LaneNet: models, checkpoints, pre-processing, batched runner and lane clustering."""
