"""Choosing the classifier's bounds from pooled histograms of target and background pixels.

1. :func:`pooled_histograms` counts the target's inner pixels and the background pixels in a
   hue x saturation x value histogram (OpenCV units: 180 hues, saturation and value in bins of
   ``256 / sv_bins``).
2. :func:`score_candidates` counts, for every candidate at once (hue window around the target's hue,
   minimum saturation, minimum value), the target and background pixels it takes: suffix sums over
   saturation and value, prefix sums over hue.
3. :func:`choose_model` keeps the candidates that find at least ``target_share`` of the target while
   taking at most ``background_budget`` of the background and picks the one with margin on every side:
   in the strictest non-empty feasible set of ``strict_levels`` (then the bar's), the deepest point,
   then each bound moved to the middle of the range over which it stays feasible with the others held.
   It raises :class:`~snaketrack.calibration.errors.Inseparable` when no candidate is feasible;
   :func:`least_bad_model` is then the candidate whose mistakes a message describes.

Pure functions on arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from snaketrack.calibration.colour_words import circular_mean_hue
from snaketrack.calibration.errors import FitError, Inseparable
from snaketrack.colour_model import HUE_UNITS, ColourModel


@dataclass(frozen=True)
class SearchSettings:
    """The bar a classifier must meet and how the bounds are searched. HSV in OpenCV units."""

    target_share: float = 0.95
    """Share of the target's inner pixels the classifier must find (pooled over frames)."""
    background_budget: float = 0.001
    """Share of background pixels the classifier may take (pooled over frames)."""
    strict_levels: tuple[tuple[float, float], ...] = ((0.999, 0.00001), (0.995, 0.0001), (0.99, 0.0003))
    """(target share, background share) pairs tried before the bar, strictest first. The bounds are centred
    in the strictest of these (or the bar's) feasible sets that is not empty, so that each bound keeps its
    distance from the bulk of the target and from where background starts to be taken, not from where
    the budget runs out (a bound centred in the bar's own set would spend the budget on, e.g., the
    shaded side of an orange box)."""
    sv_bins: int = 64
    """Bins of saturation and of value in the histograms (256 / sv_bins units each: the bounds' step)."""
    hue_reach: int = 30
    """Farthest a hue bound may lie from the target's hue (OpenCV units, 2 deg each)."""
    centring_rounds: int = 3
    """Rounds of moving each bound to the middle of its feasible range."""


@dataclass(frozen=True)
class Histograms:
    """Pooled counts of target inner pixels and background pixels over (hue, saturation bin, value bin).

    Hue is shifted so that the target's hue sits at index HUE_UNITS // 2 (no wrap near it):
    shifted = (hue - centre_hue + 90) mod 180.
    """

    target: np.ndarray
    """Counts, shape (180, sv_bins, sv_bins) int64."""
    background: np.ndarray
    """Counts, shape (180, sv_bins, sv_bins) int64."""
    centre_hue: int
    """The target's circular mean hue (OpenCV units), at shifted index 90."""
    sv_step: int
    """Saturation and value units per bin."""


def _hist(hsv_pixels: np.ndarray, centre_hue: int, sv_bins: int) -> np.ndarray:
    step = 256 // sv_bins
    h = (hsv_pixels[:, 0].astype(np.int64) - centre_hue + HUE_UNITS // 2) % HUE_UNITS
    s = hsv_pixels[:, 1].astype(np.int64) // step
    v = hsv_pixels[:, 2].astype(np.int64) // step
    flat = np.bincount((h * sv_bins + s) * sv_bins + v, minlength=HUE_UNITS * sv_bins * sv_bins)
    return flat.reshape(HUE_UNITS, sv_bins, sv_bins)


def pooled_histograms(
    target_hsv: np.ndarray, background_hsv: np.ndarray, settings: SearchSettings = SearchSettings()
) -> Histograms:
    """Histograms of target and background pixels, each given as HSV rows of shape (N, 3) uint8."""
    if 256 % settings.sv_bins:
        raise ValueError(f"sv_bins must divide 256, got {settings.sv_bins}")
    centre = int(round(circular_mean_hue(target_hsv[:, 0]))) % HUE_UNITS
    return Histograms(
        _hist(target_hsv, centre, settings.sv_bins),
        _hist(background_hsv, centre, settings.sv_bins),
        centre,
        256 // settings.sv_bins,
    )


@dataclass(frozen=True)
class Candidates:
    """Every candidate classifier's counts. Axes: (lo, hi, saturation bin, value bin), where the hue
    window is [90 - reach + lo, 90 + hi] in shifted hue, i.e. lo, hi in [0, reach] from the far side."""

    found: np.ndarray
    """Target inner pixels taken, shape (reach + 1, reach + 1, sv_bins, sv_bins) int64."""
    taken: np.ndarray
    """Background pixels taken, same shape."""
    target_total: int
    background_total: int


def score_candidates(hist: Histograms, reach: int) -> Candidates:
    """Counts of every candidate from cumulative sums: suffix sums over saturation and value (a pixel
    counts for every minimum at or below it), prefix sums over hue (a window is a difference)."""
    mid = HUE_UNITS // 2

    def counts(h):
        sv = h[:, ::-1, ::-1].cumsum(1).cumsum(2)[:, ::-1, ::-1]  # [hue, s0, v0]: pixels with s>=s0, v>=v0
        prefix = np.concatenate([np.zeros_like(sv[:1]), sv.cumsum(0)])  # prefix[k] = hues < k
        lows = np.arange(mid - reach, mid + 1)  # window starts
        highs = np.arange(mid, mid + reach + 1)  # window ends (inclusive)
        return prefix[highs + 1][None, :] - prefix[lows][:, None]

    return Candidates(
        counts(hist.target), counts(hist.background), int(hist.target.sum()), int(hist.background.sum())
    )


def _erode(feasible: np.ndarray) -> np.ndarray:
    """One step of chessboard erosion of the 4-D feasible set. Outside the grid is infeasible, except
    below saturation bin 0 and value bin 0 (no lower bound is as loose as it gets: same as bin 0)."""
    out = feasible.copy()
    for axis in range(4):
        lower_edge_same = axis >= 2
        f = np.moveaxis(feasible, axis, 0)
        o = np.moveaxis(out, axis, 0)
        o[1:] &= f[:-1]
        o[:-1] &= f[1:]
        o[-1] = False
        if not lower_edge_same:
            o[0] = False
    return out


def _run_middle(line: np.ndarray, at: int) -> int:
    """Middle index of the run of True in a 1-D bool array that holds index `at` (line[at] is True)."""
    off = np.flatnonzero(~line)
    lo = int(off[off < at].max()) + 1 if (off < at).any() else 0
    hi = int(off[off > at].min()) - 1 if (off > at).any() else line.size - 1
    return (lo + hi) // 2


def choose_model(hist: Histograms, settings: SearchSettings = SearchSettings()) -> ColourModel:
    """The classifier with margin on every side among those meeting both budgets.

    Raises:
        FitError: no target or background pixels.
        Inseparable: no candidate meets both budgets (the message is completed by the caller, which
            knows the frames: see :func:`fit_colour_model`).
    """
    reach = settings.hue_reach
    cand = score_candidates(hist, reach)
    if cand.target_total == 0 or cand.background_total == 0:
        raise FitError("need both target and background pixels to choose a colour model")
    for share, budget in (*settings.strict_levels, (settings.target_share, settings.background_budget)):
        feasible = (cand.found >= share * cand.target_total) & (cand.taken <= budget * cand.background_total)
        if feasible.any():
            break
    else:
        raise Inseparable("no hue window, minimum saturation and minimum value meet both budgets")
    core = feasible
    while True:
        deeper = _erode(core)
        if not deeper.any():
            break
        core = deeper
    idx = np.argwhere(core)
    point = list(idx[np.argmin(((idx - idx.mean(axis=0)) ** 2).sum(axis=1))])  # the core's most central
    for _ in range(settings.centring_rounds):
        for axis in range(4):
            sl = list(point)
            sl[axis] = slice(None)
            point[axis] = _run_middle(feasible[tuple(sl)], point[axis])
    return _model_of(point, hist, reach)


def _model_of(point: Sequence[int], hist: Histograms, reach: int) -> ColourModel:
    lo, hi, s0, v0 = (int(v) for v in point)
    mid = HUE_UNITS // 2
    low_shifted, high_shifted = mid - reach + lo, mid + hi
    return ColourModel(
        hue_low=(low_shifted + hist.centre_hue - mid) % HUE_UNITS,
        hue_high=(high_shifted + hist.centre_hue - mid) % HUE_UNITS,
        min_saturation=s0 * hist.sv_step,
        min_value=v0 * hist.sv_step,
    )


def least_bad_model(hist: Histograms, settings: SearchSettings = SearchSettings()) -> ColourModel:
    """Of the candidates that find ``target_share`` of the target, the one taking the least background."""
    cand = score_candidates(hist, settings.hue_reach)
    keeps = cand.found >= settings.target_share * max(cand.target_total, 1)
    taken = np.where(keeps, cand.taken, np.iinfo(np.int64).max)
    return _model_of(np.unravel_index(np.argmin(taken), taken.shape), hist, settings.hue_reach)
