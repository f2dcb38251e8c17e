"""Speed and memory, measured as ratios against a reference in the same run: each module runs as
``python -m benchmarks.NAME`` from the project root; today's figures are in ``benchmarks/RESULTS.md``."""
