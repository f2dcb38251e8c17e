"""Cityscapes train ids of what the generator draws (the 19-class ids ENet is trained on)."""

from __future__ import annotations

ROAD = 0
SIDEWALK = 1
"""Sidewalks and curbs, as Cityscapes labels them."""
BUILDING = 2
POLE = 5
VEGETATION = 8
TERRAIN = 9
SKY = 10
CAR = 13
TRUCK = 14
BUS = 15
IGNORE = 255

VEHICLE_CLASSES = {"car": CAR, "truck": TRUCK, "bus": BUS}
