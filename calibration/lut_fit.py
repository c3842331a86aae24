"""Fitting the colour lookup table (:class:`~snaketrack.colour_model.ColourLut`) to labelled pixels: the Bayes
colour classifier, with a margin towards the background.

1. The target's inner pixels and the background pixels are counted in (hue, saturation, value) cells:
   1 hue unit (2 deg) by ``sv_step`` saturation and value units (:func:`bounds_search.pooled_histograms`).
2. Each histogram becomes a density and is spread over neighbouring cells: the target's by a Gaussian
   (``target_spread``: colours between and just beyond those seen, as other exposures, blur and JPEG
   give them), the background's by a maximum filter then a Gaussian (``background_margin``: a cell next to
   a background colour counts as background, so a slightly different light on the same thing is not
   taken).
3. A cell is a candidate where the spread target density reaches ``min_target_density`` (evidence, not a
   tail) and its hue lies within ``hue_reach`` of the target's. Candidates are taken in order of the
   ratio of target to background density (the likelihood ratio), as long as the spread background
   density they take stays within ``background_share`` of the bar's budget: the margin.
4. The gate is the smallest HSV box around the cells taken.

Pure functions on arrays; the caller scores the table on the frames (and on held-back frames).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snaketrack.calibration.bounds_search import SearchSettings, pooled_histograms
from snaketrack.calibration.errors import FitError
from snaketrack.colour_model import HUE_UNITS, ColourLut, ColourModel


@dataclass(frozen=True)
class LutSettings:
    """Knobs of the table fit. HSV in OpenCV units; spreads in cells."""

    sv_step: int = 8
    """Saturation and value units per cell (32 x 32 cells per hue)."""
    target_spread: tuple[float, float, float] = (1.5, 1.0, 2.0)
    """Gaussian sigma (hue, saturation, value cells) spreading the target's density."""
    background_margin: tuple[int, int, int] = (1, 1, 2)
    """Cells (hue, saturation, value) each side over which a background colour also claims its
    neighbours (a maximum filter), before a Gaussian of the same sigmas."""
    outlier_share: float = 0.002
    """Share of the target's pixels at each end of hue, saturation and value left out of the region the
    table may take (stray pixels: a neighbour's colour bled in)."""
    region_margin: tuple[int, int, int] = (2, 1, 1)
    """Cells (hue, saturation, value) the region reaches beyond the target's colours."""
    background_share: float = 0.6
    """Share of the bar's background budget the cells taken may spend, measured on the spread
    background density (the rest is margin for frames not seen)."""
    hue_reach: int = 30
    """Farthest hue (OpenCV units) a cell may lie from the target's."""


BAR = SearchSettings()
"""The default bar (95% of the target, 0.1% of the background)."""


def _gauss(a: np.ndarray, sigma: float, axis: int, wrap: bool) -> np.ndarray:
    """Gaussian blur along one axis (wrapping round for hue, zero beyond the ends otherwise)."""
    if sigma <= 0:
        return a
    r = int(np.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    a = np.moveaxis(a, axis, 0)
    padded = np.concatenate([a[-r:], a, a[:r]]) if wrap else np.pad(a, [(r, r)] + [(0, 0)] * (a.ndim - 1))
    out = sum(w * padded[i : i + a.shape[0]] for i, w in enumerate(k))
    return np.moveaxis(out, 0, axis)


def _spread(h: np.ndarray, sigmas) -> np.ndarray:
    out = h.astype(np.float32)
    for axis, sigma in enumerate(sigmas):
        out = _gauss(out, sigma, axis, wrap=axis == 0)
    return out


def _grow(h: np.ndarray, margin) -> np.ndarray:
    out = h
    for axis, m in enumerate(margin):
        if m <= 0:
            continue
        a = np.moveaxis(out, axis, 0)
        padded = np.concatenate([a[-m:], a, a[:m]]) if axis == 0 else np.pad(a, [(m, m)] + [(0, 0)] * 2)
        a = np.max(np.stack([padded[i : i + a.shape[0]] for i in range(2 * m + 1)]), axis=0)
        out = np.moveaxis(a, 0, axis)
    return out


def fit_lut(
    target_hsv: np.ndarray,
    background_hsv: np.ndarray,
    search: SearchSettings = BAR,
    settings: LutSettings = LutSettings(),
) -> ColourLut:
    """The table from target and background pixels, each HSV rows (N, 3) uint8 (OpenCV units).

    Raises:
        FitError: no target or background pixels, or no cell the target holds clear of the background.
    """
    if len(target_hsv) == 0 or len(background_hsv) == 0:
        raise FitError("need both target and background pixels to fit a colour table")
    bins = 256 // settings.sv_step
    hist = pooled_histograms(target_hsv, background_hsv, SearchSettings(sv_bins=bins))
    n_t, n_b = len(target_hsv), len(background_hsv)
    target = _spread(hist.target, settings.target_spread)  # pixels' worth per cell
    background = _spread(_grow(hist.background, settings.background_margin), settings.background_margin)
    background *= n_b / max(float(background.sum()), 1.0)  # back to pixels' worth after the growth
    region = _region(target_hsv, hist.centre_hue, settings)
    ratio = np.where(background > 0, (target / n_t) / np.maximum(background / n_b, 1e-30), np.inf)
    order = np.argsort(-np.where(region, ratio, -1.0), axis=None, kind="stable")[: int(region.sum())]
    spent = np.cumsum(background.reshape(-1)[order]) / n_b
    keep = int(np.searchsorted(spent, settings.background_share * search.background_budget, side="right"))
    if keep == 0 or not (hist.target.reshape(-1)[order[:keep]]).any():
        raise FitError("every colour of the target is also the background's: no colour table separates them")
    taken = np.zeros(target.size, bool)
    taken[order[:keep]] = True
    return _table(taken.reshape(target.shape), hist.centre_hue, settings.sv_step)


def _region(target_hsv: np.ndarray, centre_hue: int, settings: LutSettings) -> np.ndarray:
    """Cells the table may take, (180, bins, bins) bool in shifted hue: the box holding all but the
    ``outlier_share`` tails of the target's hue, saturation and value, widened by ``region_margin`` cells;
    open upwards in saturation and value, as the HSV box is (a brighter light or a cleaner colour is still
    the target)."""
    step, mid = settings.sv_step, HUE_UNITS // 2
    hue = (target_hsv[:, 0].astype(np.int64) - centre_hue + mid) % HUE_UNITS
    q = 100 * settings.outlier_share
    mh, ms, mv = settings.region_margin
    h_lo, h_hi = np.percentile(hue, [q, 100 - q])
    h_lo = max(int(h_lo) - mh, mid - settings.hue_reach)
    h_hi = min(int(np.ceil(h_hi)) + mh, mid + settings.hue_reach)
    s_lo = max(int(np.percentile(target_hsv[:, 1], q)) // step - ms, 0)
    v_lo = max(int(np.percentile(target_hsv[:, 2], q)) // step - mv, 0)
    bins = 256 // step
    region = np.zeros((HUE_UNITS, bins, bins), bool)
    region[h_lo : h_hi + 1, s_lo:, v_lo:] = True
    return region


def _table(cells: np.ndarray, centre_hue: int, sv_step: int) -> ColourLut:
    """The ColourLut of taken cells (shifted hue x saturation x value, hue index 90 = centre_hue)."""
    hues = np.flatnonzero(cells.any(axis=(1, 2)))
    lo, hi = int(hues.min()), int(hues.max())
    s0 = int(np.flatnonzero(cells.any(axis=(0, 2))).min())
    v0 = int(np.flatnonzero(cells.any(axis=(0, 1))).min())
    mid = HUE_UNITS // 2
    gate = ColourModel(
        hue_low=(lo + centre_hue - mid) % HUE_UNITS,
        hue_high=(hi + centre_hue - mid) % HUE_UNITS,
        min_saturation=s0 * sv_step,
        min_value=v0 * sv_step,
    )
    return ColourLut(gate, cells[lo : hi + 1].copy(), sv_step)
