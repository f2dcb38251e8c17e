"""Fusion of road representations into a per-pixel road confidence map (solidity-weighted)."""
