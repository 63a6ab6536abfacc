"""Proxy disparities from a classical stereo matcher, for Depth Hints (Watson, Firman,
Brostow and Mac Aodha, ICCV 2019).

The photometric loss of Monodepth only sees a few pixels around the current estimate, so a
net that starts at a small disparity rarely finds the large disparities of a wall half a
metre away. Semi-global matching (OpenCV's ``StereoSGBM``) searches every disparity up to the
net's maximum; its answer, where it has one, is offered to the loss as a hint that is used
only where it explains the stereo pair better than the prediction
(:func:`hetnav.perception.depth_losses.monodepth_loss`). The hints come from the training
pairs alone; ground-truth depth is never read.
"""

from __future__ import annotations

import numpy as np

__all__ = ["beyond_cap_hints", "near_hints", "near_shares", "sgbm_disparity", "stereo_hints"]

BLOCK = 5
CAP_CLAMP = 0.98  # beyond-the-cap hints: this share of the net's largest disparity


def sgbm_disparity(left: np.ndarray, right: np.ndarray, max_disparity: float) -> np.ndarray:
    """Left-view disparity ``(h, w) float32`` (fraction of width, NaN where the matcher gave
    none) of the rectified pair ``left``, ``right (h, w, 3) uint8``; the right camera sits at
    +x, so a left pixel at ``x`` matches the right one at ``x - d * w``."""
    import cv2

    w = left.shape[1]
    n = max(16, int(np.ceil(max_disparity * w / 16.0)) * 16)
    m = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=n,
        blockSize=BLOCK,
        P1=8 * 3 * BLOCK * BLOCK,
        P2=32 * 3 * BLOCK * BLOCK,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    raw = m.compute(np.ascontiguousarray(left), np.ascontiguousarray(right))
    d = raw.astype(np.float32) / 16.0
    d[raw <= 0] = np.nan
    return d / float(w)


def stereo_hints(
    left: np.ndarray,
    right: np.ndarray,
    max_disparity: float,
    progress: bool = False,
    *,
    desc: str = "stereo hints",
) -> np.ndarray:
    """Hints of both views of every pair ``left``, ``right (N, h, w, 3) uint8``:
    ``(N, 2, h, w) float16``, channel 0 the left view's disparity, 1 the right view's (the
    mirrored pair matched the other way round), NaN where there is none. Deterministic: one
    OpenCV thread."""
    import cv2
    from tqdm import tqdm

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        n, h, w, _ = left.shape
        out = np.empty((n, 2, h, w), np.float16)
        for i in tqdm(range(n), desc=desc, unit="pair", disable=not progress):
            out[i, 0] = sgbm_disparity(left[i], right[i], max_disparity)
            mirrored = sgbm_disparity(right[i, :, ::-1], left[i, :, ::-1], max_disparity)
            out[i, 1] = mirrored[:, ::-1]
    finally:
        cv2.setNumThreads(threads)
    return out


def near_hints(
    hints: np.ndarray, focal_ratio: float, baseline_m: float, near_m: float
) -> np.ndarray:
    """``hints`` (fractions of width, NaN where none) with NaN wherever the matcher puts the
    surface farther than ``near_m`` (its disparity below ``focal_ratio * baseline_m /
    near_m``, ``focal_ratio`` the focal length over the image width); ``near_m`` 0 keeps
    every hint. Returns a new array."""
    if near_m <= 0:
        return hints.copy()
    d_min = focal_ratio * baseline_m / near_m
    out = hints.copy()
    out[~(out >= d_min)] = np.nan
    return out


def near_shares(
    hints: np.ndarray, focal_ratio: float, baseline_m: float, near_m: float
) -> np.ndarray:
    """Per pair of ``hints (N, 2, h, w)`` (fractions of width, NaN where none), the share of
    its pixels (both views) where the matcher puts the surface within ``near_m``: hint
    disparity at least ``focal_ratio * baseline_m / near_m``. ``(N,) float64`` in [0, 1]."""
    if not near_m > 0:
        raise ValueError(f"near_m: must be above 0, got {near_m}")
    d_min = focal_ratio * baseline_m / near_m
    n = len(hints)
    out = np.empty(n, np.float64)
    for i in range(n):  # one pair at a time: the comparison of all of them at once is big
        out[i] = float(np.mean(np.asarray(hints[i], np.float32) >= d_min))
    return out


def beyond_cap_hints(
    hints: np.ndarray, wide: np.ndarray, max_disparity: float, clamp: float = CAP_CLAMP
) -> np.ndarray:
    """``hints`` (matched within the net's ``max_disparity``) with the surfaces nearer than
    the net can represent marked: wherever the wider search ``wide`` (the same pairs matched
    over a larger disparity range) answers beyond ``clamp * max_disparity``, the hint becomes
    that bound, ``clamp * max_disparity``; every other hint stays as it is. Returns a new
    array.

    Why: with ``0.3 * sigmoid`` disparities a camera 0.10 m from a wall (the robot facing it
    at its clearance) needs 0.6 of the width, twice what the net can output; the narrow
    search cannot match there and answers wrongly or not at all. The bound tells the net to
    put such a surface as near as it can. :func:`hint_bound` gives the value the loss uses to
    recognise these hints (it uses them without the photometric test, which the bound itself
    cannot pass: it is not the true disparity). The narrow search reaches a little past the
    bound (its range is rounded up to 16 pixels: 80 of 256, 0.31), and its few answers there
    are kept as they are; the loss takes them without the test too, like the bound."""
    bound = clamp * max_disparity
    out = hints.astype(np.float32).copy()
    beyond = np.asarray(wide, np.float32) > bound
    out[beyond] = bound
    return out.astype(hints.dtype)


def hint_bound(max_disparity: float, clamp: float = CAP_CLAMP) -> float:
    """The value of a beyond-the-cap hint (:func:`beyond_cap_hints`) as the loss compares it:
    the bound rounded through the hints' float16 storage, less a hair."""
    return float(np.float16(clamp * max_disparity)) - 1e-4
