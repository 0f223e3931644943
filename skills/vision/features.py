"""ORB features of a colour image, and matching them between two images.

Pixel coordinates follow OpenCV: ``u`` right, ``v`` down, the centre of pixel (row i, column j)
at (u, v) = (j, i).
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

N_FEATURES = 1000  # ORB keypoints per image
RATIO = 0.8  # Lowe's ratio: best Hamming distance < RATIO x second best


class Features(NamedTuple):
    """Keypoints of one image."""

    points: np.ndarray  # (N, 2) float64 pixel coordinates (u, v) [px]
    descriptors: np.ndarray  # (N, 32) uint8 ORB descriptors (256 bits)


def gray(rgb: np.ndarray) -> np.ndarray:
    """Return the 8-bit grayscale image of an HxWx3 RGB image."""
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)


def detect(rgb: np.ndarray, n_features: int = N_FEATURES) -> Features:
    """Detect ORB keypoints on the grayscale of an image and describe them.

    Args:
        rgb: HxWx3 uint8 colour image.
        n_features: the most keypoints to keep (strongest Harris response first).

    Returns:
        The keypoints; empty arrays when the image has none (a blank frame).
    """
    orb = cv2.ORB_create(nfeatures=n_features)
    keypoints, descriptors = orb.detectAndCompute(gray(rgb), None)
    if descriptors is None or not keypoints:
        return Features(np.zeros((0, 2)), np.zeros((0, 32), np.uint8))
    points = np.array([kp.pt for kp in keypoints], dtype=np.float64)
    return Features(points, descriptors)


def match(query: Features, train: Features, ratio: float = RATIO) -> np.ndarray:
    """Match the features of one image to another's: brute-force Hamming and a ratio test.

    Lowe's ratio test rather than a cross-check, because a circuit board repeats the same pads
    and packages: a feature almost as close to a second one is a guess, which the ratio test
    drops and a cross-check keeps whenever the guess happens to be mutual. On rendered RAM-cell
    frames (2 cm, 5 deg apart) the ratio test kept 462 true pairs and 52 wrong ones (10 %), a
    cross-check 480 and 94 (16 %), both together 417 and 43 for a second k-nearest search
    (another 4 ms). RANSAC removes what gets through. Of several query features that chose the
    same train feature only the closest is kept: one-to-one without a second search.

    Args:
        query: features of the current image.
        train: features of the reference (taught) image.
        ratio: the largest ratio of best to second-best distance accepted, in (0, 1].

    Returns:
        (M, 2) int array of (query index, train index) pairs.
    """
    if len(query.points) == 0 or len(train.points) < 2:
        return np.zeros((0, 2), dtype=np.intp)
    # The two nearest train features of each query feature, as arrays: the same search as
    # knnMatch's, without its DMatch objects (unpacking them cost a third as much again).
    distance, nearest = cv2.batchDistance(
        query.descriptors, train.descriptors, cv2.CV_32S, normType=cv2.NORM_HAMMING, K=2
    )
    kept = np.flatnonzero(distance[:, 0] < ratio * distance[:, 1])
    if not len(kept):
        return np.zeros((0, 2), dtype=np.intp)
    table = np.stack([kept, nearest[kept, 0], distance[kept, 0]], axis=1).astype(np.float64)
    # Closest first, then the first occurrence of each train index is the one kept.
    table = table[np.argsort(table[:, 2], kind="stable")]
    _, first = np.unique(table[:, 1], return_index=True)
    pairs = table[np.sort(first), :2].astype(np.intp)
    return pairs[np.argsort(pairs[:, 0], kind="stable")]
