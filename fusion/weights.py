"""The weight of one region in the confidence map, under each fusion rule."""

from __future__ import annotations

from fusion.errors import FusionConfigError


def region_weight(solidity: float, n_representations: int, rule: str = "solidity") -> float:
    """w_i = s_i / N ("solidity", the paper) or 1 / N ("uniform", the older method); 0 when N = 0."""
    if n_representations <= 0:
        return 0.0
    if rule == "solidity":
        return solidity / n_representations
    if rule == "uniform":
        return 1.0 / n_representations
    raise FusionConfigError(f"unknown fusion rule {rule!r}; use 'solidity' or 'uniform'.")
