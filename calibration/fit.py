"""Fitting the colour classifier to frames of the red target: find the target, then choose the HSV bounds.

Pure functions on arrays, no I/O. The steps, each its own function:

1. :func:`detect_target` finds the target in one frame: pixels inside a loose red prior in HSV
   (:attr:`FitSettings.prior`), opened with a small cross so specks go (unless nothing is left, as for
   a far target a few pixels across), the largest blob, grown back to the prior pixels it touches and
   its holes closed (optionally only inside a hand-given region). Its pixels one erosion in are the
   target's *inner* pixels (fully covered); a ring out to ``edge_band_px`` beyond the blob holds pixels
   the target only partly covers and counts as neither target nor background. Everything else is
   background.
2. :mod:`~snaketrack.calibration.bounds_search` pools the inner and the background pixels of all frames
   in hue x saturation x value histograms and chooses the hue window, minimum saturation and minimum
   value that find at least 95% of the inner pixels while taking at most 0.1% of the background, with
   margin on every side; when none does, the fit raises :class:`Inseparable` naming the background
   colours in the way (:mod:`~snaketrack.calibration.colour_words`).
3. :func:`frame_separation` scores the chosen classifier on each frame (what it finds of the inner
   pixels, what it takes of the background), and the frames that miss the bar get a warning that says
   in words what background is taken.

:func:`fit_colour_model` runs them over a set of frames and collects the per-frame scores and warnings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from snaketrack.calibration.bounds_search import (
    SearchSettings,
    choose_model,
    least_bad_model,
    pooled_histograms,
)
from snaketrack.calibration.colour_words import describe_colours
from snaketrack.calibration.errors import FitError, Inseparable
from snaketrack.calibration_file import Separation
from snaketrack.colour_model import ColourModel, check_frame_bgr, hsv_of, mask_of_hsv

Roi = tuple[int, int, int, int]
"""A region of a frame in pixels: (x, y, width, height), x to the right and y down from the top left."""


@dataclass(frozen=True)
class FitSettings:
    """Knobs of target detection, bound choice and frame warnings. HSV values in OpenCV units."""

    prior: ColourModel = ColourModel(hue_low=174, hue_high=6, min_saturation=140, min_value=20)
    """Loose red prior that finds the target: hue within 12 deg of red, saturation >= 0.55, value >= 0.08.
    Only where the target is; the fitted bounds come from the pixels it finds, not from this."""
    min_target_area_px: int = 4
    """Smallest blob (pixels) accepted as the target."""
    edge_band_px: int = 2
    """Width (pixels) of the ring beyond the target left out of both target and background (mixed pixels)."""
    search: SearchSettings = SearchSettings()
    """The bar (95% of the target found, 0.1% of the background taken) and the search for the bounds."""
    dark_mean_brightness: float = 0.08
    """Mean grey level (in [0, 1]) below which a frame is too dark."""
    overexposed_share: float = 0.25
    """Share of a frame's pixels with a channel at 255 above which the frame is overexposed."""


@dataclass(frozen=True)
class TargetDetection:
    """Where the target is in one frame. Masks have the frame's shape (H, W), dtype bool."""

    target: np.ndarray
    """Pixels taken as the target (the blob, holes closed)."""
    inner: np.ndarray
    """The target eroded by one pixel: pixels it covers fully (may be empty when it is small)."""
    background: np.ndarray
    """Pixels taken as surely background (not the target, not its edge band)."""
    bbox: Roi
    """Bounding box of the target (x, y, w, h), pixels."""
    centroid: tuple[float, float]
    """Centre of the target (x, y), pixels, with pixel centres at +0.5."""


@dataclass(frozen=True)
class FrameReport:
    """What the fit made of one frame."""

    index: int
    """Position of the frame in the input sequence (0-based)."""
    target_found: bool
    """Whether a target was detected (the frame went into the fit)."""
    inner_pixels: int
    """Inner target pixels (0 without a target)."""
    background_pixels: int
    found: float
    """Share of the inner pixels the classifier takes, in [0, 1] (NaN without inner pixels)."""
    taken: float
    """Share of the background the classifier takes (wrongly), in [0, 1] (NaN without a target)."""
    mean_brightness: float
    """Mean grey level of the frame, in [0, 1]."""
    warnings: tuple[str, ...]
    missed_bar: bool = False
    """Whether the frame on its own finds less of the target or takes more of the background than the bar."""


@dataclass(frozen=True)
class FitResult:
    """A fitted classifier with its evidence."""

    model: ColourModel
    separation: Separation
    detections: tuple[TargetDetection | None, ...]
    """Per input frame; None where no target was found."""
    frames: tuple[FrameReport, ...]
    warnings: tuple[str, ...]
    """Warnings about the set as a whole (each frame's own are in its FrameReport)."""


def _roi_mask(shape: tuple[int, int], roi: Roi | None) -> np.ndarray:
    h, w = shape
    if roi is None:
        return np.ones((h, w), dtype=bool)
    x, y, rw, rh = (int(v) for v in roi)
    if rw <= 0 or rh <= 0 or x < 0 or y < 0 or x + rw > w or y + rh > h:
        raise ValueError(f"region {roi} (x, y, w, h) does not lie inside the {w}x{h} frame")
    mask = np.zeros((h, w), dtype=bool)
    mask[y : y + rh, x : x + rw] = True
    return mask


_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
_SQUARE = np.ones((3, 3), np.uint8)


def detect_target(
    frame_bgr: np.ndarray, roi: Roi | None = None, settings: FitSettings = FitSettings()
) -> TargetDetection | None:
    """Find the red target in one frame, or None if the frame shows none.

    Args:
        frame_bgr: uint8 BGR image, shape (H, W, 3).
        roi: optional hand-given region (x, y, w, h) in pixels that holds the target; the search keeps
            inside it, and pixels outside it are background.
    Returns:
        The detection (masks of shape (H, W)), or None when no blob of the prior reaches
        ``settings.min_target_area_px``.
    """
    check_frame_bgr(frame_bgr)
    search = _roi_mask(frame_bgr.shape[:2], roi)
    prior = mask_of_hsv(hsv_of(frame_bgr), settings.prior) & search.astype(np.uint8)
    for seeds in (cv2.morphologyEx(prior, cv2.MORPH_OPEN, _CROSS), prior):  # unopened: a far, tiny target
        count, labels, stats, _ = cv2.connectedComponentsWithStats(seeds, connectivity=8)
        areas = stats[1:, cv2.CC_STAT_AREA]
        if count > 1 and areas.max() >= settings.min_target_area_px:
            break
    else:
        return None
    best = 1 + int(np.argmax(areas))
    # grow back to the prior pixels the opening cut off (the blob's rim), then close its holes
    _, prior_labels = cv2.connectedComponents(prior, connectivity=8)
    kept = np.unique(prior_labels[labels == best])
    blob = np.isin(prior_labels, kept[kept > 0]).astype(np.uint8)
    blob = cv2.morphologyEx(blob, cv2.MORPH_CLOSE, _SQUARE) & search.astype(np.uint8)
    target = blob.astype(bool)
    band = 2 * settings.edge_band_px + 1
    near = cv2.dilate(blob, np.ones((band, band), np.uint8)).astype(bool)
    inner = cv2.erode(blob, _SQUARE, borderValue=0).astype(bool)
    ys, xs = np.nonzero(target)
    x0, y0 = int(xs.min()), int(ys.min())
    return TargetDetection(
        target=target,
        inner=inner,
        background=~near,
        bbox=(x0, y0, int(xs.max()) - x0 + 1, int(ys.max()) - y0 + 1),
        centroid=(float(xs.mean()) + 0.5, float(ys.mean()) + 0.5),
    )


def frame_separation(
    model: ColourModel, hsv: np.ndarray, detection: TargetDetection
) -> tuple[float, float, np.ndarray]:
    """(share of inner pixels taken, share of background taken, HSV rows (N, 3) of the background taken)."""
    taken = mask_of_hsv(hsv, model).astype(bool)
    found = float(taken[detection.inner].mean()) if detection.inner.any() else float("nan")
    wrong = taken & detection.background
    share = float(wrong.sum()) / max(int(detection.background.sum()), 1)
    return found, share, hsv[wrong]


def frame_warnings(frame_bgr: np.ndarray, settings: FitSettings = FitSettings()) -> list[str]:
    """Exposure warnings for one frame (human-readable, without the frame's name)."""
    mean = float(cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY).mean()) / 255.0
    out = []
    if mean < settings.dark_mean_brightness:
        out.append(
            f"too dark (mean brightness {mean:.2f} < {settings.dark_mean_brightness:.2f}): "
            "add light or raise the exposure"
        )
    clipped = float((frame_bgr.max(axis=2) == 255).mean())
    if clipped > settings.overexposed_share:
        out.append(
            f"overexposed ({clipped:.0%} of pixels have a channel at 255): lower the exposure or the gain"
        )
    return out


def _names(names: Sequence[str] | None, count: int) -> list[str]:
    if names is None:
        return [f"frame {i}" for i in range(count)]
    if len(names) != count:
        raise ValueError(f"got {len(names)} names for {count} frames; give one per frame")
    return list(names)


def fit_colour_model(
    frames_bgr: Sequence[np.ndarray],
    rois: Sequence[Roi | None] | None = None,
    settings: FitSettings = FitSettings(),
    names: Sequence[str] | None = None,
) -> FitResult:
    """Fit the colour classifier to frames of the red target.

    Args:
        frames_bgr: uint8 BGR frames, each of shape (H, W, 3) (sizes may differ).
        rois: optional per-frame regions (x, y, w, h) holding the target (None entries search the whole
            frame); same length as frames_bgr.
        names: per-frame names for messages (default "frame <i>").
    Raises:
        FitError: no frames or no target in any frame.
        Inseparable: no classifier meets both budgets; the message names the background colours in the
            way and the frames that show them.
    """
    if len(frames_bgr) == 0:
        raise FitError("no frames to calibrate from")
    names = _names(names, len(frames_bgr))
    if rois is None:
        rois = [None] * len(frames_bgr)
    if len(rois) != len(frames_bgr):
        raise ValueError(f"got {len(rois)} regions for {len(frames_bgr)} frames; give one per frame")
    detections, hsvs = [], []
    for frame, roi in zip(frames_bgr, rois, strict=True):
        detections.append(detect_target(frame, roi, settings))
        hsvs.append(hsv_of(frame))
    used = [i for i, d in enumerate(detections) if d is not None]
    if not used:
        raise FitError(
            f"no red target found in any of the {len(frames_bgr)} frames; point the camera at the target, "
            "light it, or give its region with --roi"
        )
    warnings = []
    inner = [hsvs[i][detections[i].inner] for i in used]
    if sum(len(p) for p in inner) == 0:  # every target too small to have fully covered pixels
        warnings.append("the target is too small in every frame to have fully covered pixels: move it closer")
        inner = [hsvs[i][detections[i].target] for i in used]
    background = np.concatenate([hsvs[i][detections[i].background] for i in used])
    hist = pooled_histograms(np.concatenate(inner), background, settings.search)
    try:
        model = choose_model(hist, settings.search)
    except Inseparable:
        raise _inseparable(
            least_bad_model(hist, settings.search), hsvs, detections, used, names, settings
        ) from None
    reports, sep = score_model(model, frames_bgr, hsvs, detections, settings)
    below = sep.frames_below_bar
    if len(used) < len(frames_bgr):
        warnings.append(
            f"{len(frames_bgr) - len(used)} of {len(frames_bgr)} frames showed no target and were left out"
        )
    if below:
        warnings.append(f"{below} of {len(used)} frames do not meet the bar on their own (see above)")
    return FitResult(model, sep, tuple(detections), tuple(reports), tuple(warnings))


def score_model(
    model: ColourModel,
    frames_bgr: Sequence[np.ndarray],
    hsvs: Sequence[np.ndarray],
    detections: Sequence[TargetDetection | None],
    settings: FitSettings = FitSettings(),
) -> tuple[list[FrameReport], Separation]:
    """Each frame's report and the pooled separation of `model` on frames whose target was detected."""
    reports = [
        _frame_report(i, frame, hsvs[i], det, model, settings)
        for i, (frame, det) in enumerate(zip(frames_bgr, detections, strict=True))
    ]
    scored = [r for r in reports if r.target_found]
    with_inner = [r for r in scored if r.inner_pixels]
    inner_total = sum(r.inner_pixels for r in scored)
    background_total = sum(r.background_pixels for r in scored)
    sep = Separation(
        target_found=sum(r.found * r.inner_pixels for r in with_inner) / max(inner_total, 1),
        background_taken=sum(r.taken * r.background_pixels for r in scored) / max(background_total, 1),
        worst_frame_target_found=min((r.found for r in with_inner), default=0.0),
        worst_frame_background_taken=max((r.taken for r in scored), default=0.0),
        target_pixels=inner_total,
        background_pixels=background_total,
        frames_used=len(scored),
        frames_total=len(frames_bgr),
        frames_below_bar=sum(1 for r in scored if r.missed_bar),
    )
    return reports, sep


def _frame_report(
    index: int,
    frame_bgr: np.ndarray,
    hsv: np.ndarray,
    detection: TargetDetection | None,
    model: ColourModel,
    settings: FitSettings,
) -> FrameReport:
    """One frame's scores under the chosen classifier, with its exposure and bar warnings."""
    warns = frame_warnings(frame_bgr, settings)
    mean = float(cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY).mean()) / 255.0
    if detection is None:
        warns.append("no red target found: check that the target is in view (or give its region with --roi)")
        return FrameReport(index, False, 0, 0, float("nan"), float("nan"), mean, tuple(warns))
    found, taken, wrong = frame_separation(model, hsv, detection)
    bar = settings.search
    if found < bar.target_share:  # NaN (no inner pixels) compares False
        warns.append(f"finds only {found:.1%} of the target's inner pixels (bar {bar.target_share:.0%})")
    if taken > bar.background_budget:
        colours = "; ".join(
            f"{g.name} (hue {g.hue_deg:.0f} deg, saturation {g.saturation:.2f}, value {g.value:.2f})"
            for g in describe_colours([wrong])[:3]
        )
        warns.append(
            f"takes {taken:.2%} of the background as target (bar {bar.background_budget:.1%}): {colours}"
        )
    inner, background = int(detection.inner.sum()), int(detection.background.sum())
    missed = found < bar.target_share or taken > bar.background_budget
    return FrameReport(index, True, inner, background, found, taken, mean, tuple(warns), missed)


def _inseparable(model, hsvs, detections, used, names, settings: FitSettings) -> Inseparable:
    """The refusal: what the least bad classifier (it finds the target share) takes of the background,
    described in words with the frames that show it."""
    wrong = []
    for i in used:
        taken = mask_of_hsv(hsvs[i], model).astype(bool)
        wrong.append(hsvs[i][taken & detections[i].background])
    share = sum(len(w) for w in wrong) / max(sum(int(detections[i].background.sum()) for i in used), 1)
    groups = describe_colours(wrong)
    in_the_way = "; ".join(g.describe([names[i] for i in used]) for g in groups[:4])
    bar = settings.search
    return Inseparable(
        f"cannot separate the target from the background: finding {bar.target_share:.0%} of the target's "
        f"pixels also takes {share:.2%} of the background (bar {bar.background_budget:.1%}). In the way: "
        f"{in_the_way}. Remove or cover these things, light the target differently, or give the target's "
        "region with --roi (a thing of the target's own colour cannot be told from it)"
    )
