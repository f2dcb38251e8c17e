"""Pre-processing and feature extraction of the classical ego-lane detector: the frame at its working
size, the car's bonnet, the paint contrast of lane markings and the straight segments they form.

Lane markings are paint brighter than the asphalt beside them and narrower than a lane line can be:
a white top-hat (the image less its opening by a horizontal bar ``MARKING_WIDTH`` wide) of the mean
of the red and green channels, in which white and yellow paint are both bright and grey asphalt is
not. Pixels at least ``MIN_CONTRAST`` brighter are marking pixels, joined into straight segments by
the probabilistic Hough transform; each segment is scored by the mean contrast along it. Only the
rows below the horizon and above the bonnet are looked at. Every function is pure over numpy arrays.
"""

from __future__ import annotations

import cv2
import numpy as np

#: Width of the working image (pixels): wide enough for a dashed line 50 m ahead to keep a few
#: pixels, small enough to cost a few milliseconds. Smaller frames are not enlarged.
WORK_WIDTH = 640
#: Rows above this share of the height are sky, buildings, far traffic: no marking is looked for.
HORIZON = 0.40
#: Widest marking, as a share of the width: at the bottom row of a dashboard view, where the 3.7 m
#: ego lane spans about 80 % of the width, a 15 cm line is 3 % of it; anything wider (a car, a
#: patch of sun) is not a marking.
MARKING_WIDTH = 0.035
#: How much brighter (grey levels) paint must be than the road beside it: fresh paint is ~100
#: brighter, worn paint 20-40; asphalt's and concrete's grain stays below ~20 at the working size.
MIN_CONTRAST = 22
#: Rows (shares of the height) that are road, not bonnet, in any dashboard view.
ROAD_ROWS = (0.55, 0.7)
#: The bottom rows are a bonnet when at most this share of the road's brightness; the bonnet ends,
#: going up, where the rows are back to ``ROAD_LEVEL`` of it.
BONNET_DARK = 0.7
ROAD_LEVEL = 0.85
#: Shortest segment and largest gap the Hough transform joins, as shares of the width.
SEGMENT_LENGTH = 0.03
SEGMENT_GAP = 0.04
HOUGH_VOTES = 15


def working_image(bgr: np.ndarray) -> np.ndarray:
    """``bgr`` (H×W×3 uint8) resized to ``WORK_WIDTH`` columns, its aspect kept; narrower frames as
    they are."""
    height, width = bgr.shape[:2]
    if width <= WORK_WIDTH:
        return bgr
    size = (WORK_WIDTH, max(1, round(height * WORK_WIDTH / width)))
    return cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)


def bonnet_top(grey: np.ndarray) -> int:
    """The first row of the car's bonnet in a grey frame, or its height when none shows.

    A bonnet (or dashboard) is a band at the bottom of the frame much darker than the road ahead:
    its rows' median brightness, over the central columns, is at most ``BONNET_DARK`` of the road's
    (the rows ``ROAD_ROWS``, beyond any bonnet). Going up from the bottom, it ends at the first row
    back to ``ROAD_LEVEL`` of the road's brightness. A bright bonnet is not seen (the lane then runs
    over it); a shadow over only the nearest rows of road is taken for one (the lane then stops at
    the shadow's edge).
    """
    height, width = grey.shape
    columns = grey[:, int(width * 0.2) : int(width * 0.8) : 4]
    profile = np.median(columns[int(height * ROAD_ROWS[0]) :], axis=1)
    start = int(height * ROAD_ROWS[0])
    road = float(np.median(profile[: int(height * ROAD_ROWS[1]) - start]))
    near = float(np.median(profile[-max(2, int(height * 0.04)) :]))
    if road <= 0 or near > BONNET_DARK * road:
        return height
    back = np.flatnonzero(profile >= ROAD_LEVEL * road)
    return start + int(back[-1]) + 1 if back.size else height


def paint_contrast(bgr: np.ndarray, top: int, bottom: int) -> np.ndarray:
    """uint8 map of ``bgr``'s size: on rows ``top:bottom``, how much brighter each pixel is than the
    road beside it, in the mean of the red and green channels, where white and yellow paint are
    both bright and grey asphalt is not (a white top-hat by a bar ``MARKING_WIDTH`` wide); 0 on the
    other rows."""
    height, width = bgr.shape[:2]
    out = np.zeros((height, width), np.uint8)
    if bottom <= top:
        return out
    band = bgr[top:bottom]
    paint = cv2.addWeighted(band[:, :, 1], 0.5, band[:, :, 2], 0.5, 0.0)
    bar = cv2.getStructuringElement(cv2.MORPH_RECT, (max(3, int(MARKING_WIDTH * width) | 1), 1))
    out[top:bottom] = cv2.morphologyEx(paint, cv2.MORPH_TOPHAT, bar)
    return out


def marking_pixels(contrast: np.ndarray) -> np.ndarray:
    """uint8 mask (255 = marking) of the pixels at least ``MIN_CONTRAST`` brighter than the road."""
    return cv2.threshold(contrast, MIN_CONTRAST - 1, 255, cv2.THRESH_BINARY)[1]


def segment_contrast(contrast: np.ndarray, segs: np.ndarray, samples: int = 9) -> np.ndarray:
    """(N,) mean paint contrast along each segment (the best of the pixel under each of ``samples``
    points and its two horizontal neighbours, as a segment may run a pixel off its line's middle)."""
    if segs.shape[0] == 0:
        return np.zeros(0)
    t = np.linspace(0.0, 1.0, samples)
    xs = np.rint(segs[:, :1] + t * (segs[:, 2:3] - segs[:, :1])).astype(np.intp)
    ys = np.rint(segs[:, 1:2] + t * (segs[:, 3:4] - segs[:, 1:2])).astype(np.intp)
    width = contrast.shape[1]
    values = [contrast[ys, np.clip(xs + d, 0, width - 1)] for d in (-1, 0, 1)]
    return np.max(values, axis=0).mean(axis=1)


def segments(pixels: np.ndarray) -> np.ndarray:
    """(N, 4) float64 segments (x1, y1, x2, y2) of the marking pixels, y1 <= y2; (0, 4) for none."""
    width = pixels.shape[1]
    found = cv2.HoughLinesP(
        pixels,
        1,
        np.pi / 180,
        threshold=HOUGH_VOTES,
        minLineLength=max(2, int(SEGMENT_LENGTH * width)),
        maxLineGap=max(1, int(SEGMENT_GAP * width)),
    )
    if found is None:
        return np.zeros((0, 4), np.float64)
    segs = found.reshape(-1, 4).astype(np.float64)
    flip = segs[:, 1] > segs[:, 3]
    segs[flip] = segs[flip][:, [2, 3, 0, 1]]
    return segs
