"""3D points from pixels and depth, and the rigid motion between two point sets (Kabsch, RANSAC).

Points are in a camera optical frame: z forward, x right, y down [m].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

DEPTH_WINDOW = 3  # [px] side of the square of depths a pixel's depth is the median of
MIN_VALID_DEPTHS = 5  # of the window's pixels, at least this many must have depth
# RANSAC samples, all fitted at once: with 30 % inliers, 0.1 % of runs would draw no all-inlier
# sample ((1 - 0.3^3)^256); rendered frames have 42-99 % inliers.
HYPOTHESES = 256
REFITS = 4  # at most this many inlier refits after the best sample
MIN_SAMPLE_SPAN = 5.0  # a sample's triangle must span this many inlier thresholds


class RigidFit(NamedTuple):
    """A rigid motion fitted to matched points, ``Q ~ R P + t``."""

    T: np.ndarray  # 4x4 (R, t)
    inliers: np.ndarray  # (N,) bool, the pairs within the threshold of the final fit
    rms: float  # [m] RMS residual of the inliers


def back_project(
    points: np.ndarray, depth: np.ndarray, K: np.ndarray, window: int = DEPTH_WINDOW
) -> tuple[np.ndarray, np.ndarray]:
    """Return the 3D points of pixels, ``X = Z (u - cx) / fx``, ``Y = Z (v - cy) / fy``.

    Z is the median of the valid depths in a ``window`` x ``window`` square around the pixel:
    it ignores a dropped pixel and averages the noise of the others, and at a depth edge it
    takes the side most of the window is on rather than a value between the two (unless an
    even count of valid depths splits evenly).

    Args:
        points: (N, 2) pixel coordinates (u, v) [px].
        depth: HxW depth along the optical axis [m]; 0 or NaN where there is none.
        K: 3x3 intrinsics.
        window: odd side of the depth window [px].

    Returns:
        (N, 3) points [m] (NaN rows where dropped) and the (N,) bool mask of the points kept:
        those with at least ``MIN_VALID_DEPTHS`` valid depths (all of them for a 1 px window).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    h, w = depth.shape
    half = window // 2
    offsets = np.arange(-half, half + 1)
    cols = np.clip(np.rint(points[:, 0]).astype(np.intp)[:, None] + offsets, 0, w - 1)
    rows = np.clip(np.rint(points[:, 1]).astype(np.intp)[:, None] + offsets, 0, h - 1)
    samples = depth[rows[:, :, None], cols[:, None, :]].reshape(len(points), -1)
    samples = np.where(samples > 0, samples, np.inf)  # NaN > 0 is False: NaN becomes inf too
    samples.sort(axis=1)
    count = np.isfinite(samples).sum(axis=1)
    kept = count >= min(MIN_VALID_DEPTHS, window * window)
    n = np.arange(len(points))
    lo, hi = (np.maximum(count, 1) - 1) // 2, np.maximum(count, 1) // 2
    z = np.where(kept, 0.5 * (samples[n, lo] + samples[n, hi]), np.nan)
    xyz = np.empty((len(points), 3))
    xyz[:, 0] = z * (points[:, 0] - K[0, 2]) / K[0, 0]
    xyz[:, 1] = z * (points[:, 1] - K[1, 2]) / K[1, 1]
    xyz[:, 2] = z
    return xyz, kept


def fit_rigid_batch(P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fit ``Q ~ R P + t`` in the least-squares sense for a batch of point sets (Kabsch).

    The rotation is ``V diag(1, 1, d) U^T`` of the SVD ``U S V^T`` of the cross-covariance,
    with ``d = sign(det(V U^T))``: the reflection guard, without which a noisy or planar set
    can give a mirror image (det -1) instead of a rotation.

    Args:
        P: (B, N, 3) or (N, 3) points.
        Q: points of the same shape, matched row by row.

    Returns:
        R (B, 3, 3) and t (B, 3), or (3, 3) and (3,) for unbatched input.
    """
    single = P.ndim == 2
    if single:
        P, Q = P[None], Q[None]
    p0, q0 = P.mean(axis=1), Q.mean(axis=1)
    H = (P - p0[:, None]).transpose(0, 2, 1) @ (Q - q0[:, None])
    U, _, Vt = np.linalg.svd(H)
    V, Ut = Vt.transpose(0, 2, 1), U.transpose(0, 2, 1)
    d = np.where(np.linalg.det(V @ Ut) < 0, -1.0, 1.0)
    V[:, :, 2] *= d[:, None]
    R = V @ Ut
    t = q0 - (R @ p0[:, :, None])[:, :, 0]
    return (R[0], t[0]) if single else (R, t)


def fit_rigid(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Return the 4x4 least-squares rigid motion ``T`` with ``Q ~ T P`` (see fit_rigid_batch)."""
    R, t = fit_rigid_batch(np.asarray(P, float), np.asarray(Q, float))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _samples(n: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """Return (count, 3) indices in [0, n), three different ones in each row (n >= 3)."""
    i = rng.integers(0, n, count)
    j = rng.integers(0, n - 1, count)
    j += j >= i
    k = rng.integers(0, n - 2, count)
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    k += k >= lo
    k += k >= hi
    return np.stack([i, j, k], axis=1)


def _squared_residuals(R: np.ndarray, t: np.ndarray, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Return (B, N) squared distances |R P + t - Q|^2 [m^2] for B motions."""
    # One (3B, 3) x (3, N) product, not B small ones: a quarter of the time for 256 motions.
    diff = (R.reshape(-1, 3) @ P.T).reshape(len(R), 3, len(P))
    diff += t[:, :, None]
    diff -= Q.T[None]
    diff *= diff
    return diff.sum(axis=1)


def ransac_rigid(
    P: np.ndarray,
    Q: np.ndarray,
    rng: np.random.Generator,
    threshold: float | np.ndarray,
    hypotheses: int = HYPOTHESES,
) -> RigidFit | None:
    """Fit ``Q ~ R P + t`` to matched points with outliers (RANSAC, vectorised).

    Draws ``hypotheses`` samples of three pairs, fits them all at once (batched SVD), and
    scores each with MSAC: the sum over pairs of ``min((r / threshold)^2, 1)``, which ranks
    hypotheses with equal inlier counts by how well they fit. A sample whose triangle spans less
    than ``MIN_SAMPLE_SPAN`` thresholds (squared, twice its area) is not scored: three nearly
    collinear points leave the rotation about their line free. The best is refitted on its
    inliers until the inlier set stops changing (at most ``REFITS`` times).

    Args:
        P: (N, 3) points [m].
        Q: (N, 3) matched points [m].
        rng: the source of the samples.
        threshold: the largest residual |R p + t - q| of an inlier [m], one for all pairs or
            (N,) one per pair.
        hypotheses: number of samples.

    Returns:
        The fit, or None when there are fewer than 3 pairs or no sample spans a triangle.
    """
    n = len(P)
    if n < 3:
        return None
    threshold = np.broadcast_to(np.asarray(threshold, dtype=np.float64), (n,))
    limit = threshold**2
    idx = _samples(n, hypotheses, rng)
    a, b, c = P[idx[:, 0]], P[idx[:, 1]], P[idx[:, 2]]
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    good = area2 > (MIN_SAMPLE_SPAN * np.median(threshold)) ** 2
    if not good.any():
        return None
    idx = idx[good]
    R, t = fit_rigid_batch(P[idx], Q[idx])
    r2 = _squared_residuals(R, t, P, Q) / limit
    best = int(np.argmin(np.minimum(r2, 1.0).sum(axis=1)))
    return _refit(P, Q, limit, R[best], t[best], r2[best] < 1.0)


def _refit(
    P: np.ndarray,
    Q: np.ndarray,
    limit: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    inliers: np.ndarray,
) -> RigidFit:
    """Refit on the inliers until they stop changing; ``limit`` is threshold^2 [m^2]."""
    for _ in range(REFITS):
        if inliers.sum() < 3:
            break
        R, t = fit_rigid_batch(P[inliers], Q[inliers])
        now = _squared_residuals(R[None], t[None], P, Q)[0] < limit
        if np.array_equal(now, inliers):
            break
        inliers = now
    res2 = _squared_residuals(R[None], t[None], P, Q)[0]
    inliers = res2 < limit
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    rms = float(np.sqrt(np.mean(res2[inliers]))) if inliers.any() else float("inf")
    return RigidFit(T, inliers, rms)
