"""Training of ENet (Cityscapes layout) and LaneNet (TuSimple layout), and the demo checkpoints.

- ``config.TrainConfig``: every setting, one frozen dataclass.
- ``sources``: what a data set is to the loop; ``cityscapes_data`` / ``tusimple_data`` /
  ``synthetic_data``: samples (BGR image + label map) from a Cityscapes-layout folder, a
  TuSimple-layout folder, or the procedural generator (``synthetic``).
- ``augment``: random rotation / scaling / crop, colour jitter and dimming, as pure numpy functions.
- ``batches``: the batch of training step ``k``, a pure function of (seed, k), so a run resumes exactly.
- ``losses``: weighted cross-entropy (ENet), dice and the discriminative loss (LaneNet).
- ``tasks``: the model, metadata and loss of each network; ``state``: the resumable training state.
- ``loop.train``: the resumable, deterministic loop; weights written in the ``roadconf/v1`` format.
- ``demo``: the small demo checkpoints trained on generated scenes (``inference/demo_weights/``).
- ``python -m training enet|lanenet|demo ...``: the command line (``cli``).
"""
