"""Whether a camera frame can be used at all, before any matching."""

from __future__ import annotations

import numpy as np

BLANK_STD = 2.0  # grey levels: a frame flatter than this shows nothing
MIN_DEPTH = 0.2  # share of pixels with depth below which a frame cannot be located


def frame_problem(frame) -> str:
    """Say what makes ``frame`` unusable (black, saturated, blank, without depth), or ''."""
    rgb = np.asarray(frame.rgb)
    if rgb.std() < BLANK_STD:
        level = float(rgb.mean())
        kind = "black" if level < 40 else "white (saturated)" if level > 215 else "blank"
        return f"the frame is {kind} (mean level {level:.0f}): check the camera and the light"
    valid = float((np.asarray(frame.depth) > 0).mean())
    if valid < MIN_DEPTH:
        return f"only {valid:.0%} of the frame has depth: check the camera's range and what it sees"
    return ""
