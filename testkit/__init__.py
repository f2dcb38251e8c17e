"""What the tests and the benchmarks share: real drives written with rosbags from the frames in
``../shared`` (``bagmaker``, ``recordmaker``), the real checkpoints at small input sizes and a finished
job's outputs read back (``job_support``), the labelled TuSimple frames (``tusimple_labelled``) and a
process's peak memory (``peak_memory``). Not part of the product: it is not installed."""
