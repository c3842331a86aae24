"""Fitting the colour model to frames of the red target: find the target, then choose the parameters.

Pure functions on arrays, no I/O. The steps, each its own function:

1. :func:`detect_target` finds the target in one frame: the largest connected blob of pixels at least
   half as red as the frame's reddest pixels (optionally only inside a hand-given region). A ring of
   ``edge_band_px`` around the blob holds pixels the target only partly covers: they count as neither
   target nor background. Everything else is background.
2. :func:`choose_model` picks the threshold from the background (the lowest redness that keeps all but
   ``background_budget`` of the background pixels at intensity 0, plus a noise margin: a low threshold
   keeps the policy's view of a far, partly covered pixel) and the full scale from the target (a low
   percentile of its redness, so that a pixel fully covered by the target reads 1).
3. :func:`separation_scores` says how well the model separates: share of target pixels it takes as
   target (intensity > 0), share of background pixels it wrongly takes.

:func:`fit_colour_model` runs them over a set of frames and collects per-frame warnings (too dark,
overexposed, no red target). Redness is the colour model's own ``(R - max(G, B)) / 255``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from snaketrack.calibration_file import Separation
from snaketrack.colour_model import ColourModel, redness

Roi = tuple[int, int, int, int]
"""A region of a frame in pixels: (x, y, width, height), x to the right and y down from the top left."""


class FitError(ValueError):
    """The frames do not allow a calibration (no target in any frame, target and background not separable)."""


@dataclass(frozen=True)
class FitSettings:
    """Knobs of target detection, parameter choice and frame warnings. Redness values are in [0, 1]."""

    min_target_redness: float = 0.15
    """Peak redness below which a frame is taken to show no red target."""
    seed_fraction: float = 0.5
    """Target pixels are those at least this share of the frame's peak redness (half maximum)."""
    min_target_area_px: int = 4
    """Smallest blob (pixels) accepted as the target."""
    edge_band_px: int = 2
    """Width (pixels) of the ring around the target left out of both target and background (mixed pixels)."""
    background_budget: float = 0.001
    """Share of background pixels allowed above the threshold before the margin is added."""
    threshold_margin: float = 0.02
    """Added to the background's redness quantile, against noise between frames."""
    min_threshold: float = 0.02
    """The threshold is never chosen lower than this."""
    full_scale_percentile: float = 10.0
    """Percentile of the target's redness taken as full scale: this share of target pixels reads below 1."""
    min_separation: float = 0.05
    """Smallest gap (redness) between threshold and full scale that is accepted as a calibration."""
    dark_mean_brightness: float = 0.15
    """Mean grey level (in [0, 1]) below which a frame is too dark."""
    overexposed_share: float = 0.05
    """Share of a frame's pixels with a channel at 255 above which the frame is overexposed."""
    target_clipped_share: float = 0.25
    """Share of target pixels with red at 255 above which the target is overexposed (its redness saturates)."""


@dataclass(frozen=True)
class TargetDetection:
    """Where the target is in one frame. Masks have the frame's shape (H, W), dtype bool."""

    target: np.ndarray
    """Pixels taken as the target."""
    interior: np.ndarray
    """Target pixels whose 8 neighbours are all target too: fully covered ones (may be empty when small)."""
    background: np.ndarray
    """Pixels taken as surely background (not the target, not its edge band)."""
    peak_redness: float
    """Robust peak redness of the frame's search region (the 5th highest value)."""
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
    target_pixels: int
    mean_brightness: float
    """Mean grey level of the frame, in [0, 1]."""
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class FitResult:
    """A fitted colour model with its evidence."""

    model: ColourModel
    separation: Separation
    detections: tuple[TargetDetection | None, ...]
    """Per input frame; None where no target was found."""
    frames: tuple[FrameReport, ...]
    warnings: tuple[str, ...]
    """Warnings about the set as a whole (each frame's own are in its FrameReport)."""


def _check_frame(frame_bgr: np.ndarray) -> None:
    if not isinstance(frame_bgr, np.ndarray) or frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3:
        shape = getattr(frame_bgr, "shape", None)
        raise ValueError(
            f"expected a BGR frame of shape (H, W, 3), got {type(frame_bgr).__name__} of shape {shape}"
        )
    if frame_bgr.dtype != np.uint8:
        raise ValueError(f"expected a uint8 frame, got dtype {frame_bgr.dtype}")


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


def detect_target(
    frame_bgr: np.ndarray, roi: Roi | None = None, settings: FitSettings = FitSettings()
) -> TargetDetection | None:
    """Find the red target in one frame, or None if the frame shows none.

    Args:
        frame_bgr: uint8 BGR image, shape (H, W, 3).
        roi: optional hand-given region (x, y, w, h) in pixels that holds the target; the search keeps
            inside it, and pixels outside it are background.
    Returns:
        The detection (masks of shape (H, W)), or None when the peak redness in the region is below
        ``settings.min_target_redness`` or no blob reaches ``settings.min_target_area_px``.
    """
    _check_frame(frame_bgr)
    r = redness(frame_bgr)
    search = _roi_mask(r.shape, roi)
    values = r[search]
    k = min(5, values.size)
    peak = float(np.partition(values, values.size - k)[values.size - k])
    if peak < settings.min_target_redness:
        return None
    seed = (search & (r >= settings.seed_fraction * peak)).astype(np.uint8)
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(seed, connectivity=8)
    if count <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    best = 1 + int(np.argmax(areas))
    if areas[best - 1] < settings.min_target_area_px:
        return None
    target = labels == best
    band = 2 * settings.edge_band_px + 1
    near = cv2.dilate(target.astype(np.uint8), np.ones((band, band), np.uint8)).astype(bool)
    x, y, w, h = (int(v) for v in stats[best, :4])
    cx, cy = centroids[best]
    interior = cv2.erode(target.astype(np.uint8), np.ones((3, 3), np.uint8), borderValue=0).astype(bool)
    return TargetDetection(
        target=target,
        interior=interior,
        background=~near,
        peak_redness=peak,
        bbox=(x, y, w, h),
        centroid=(float(cx) + 0.5, float(cy) + 0.5),
    )


def frame_warnings(
    frame_bgr: np.ndarray, detection: TargetDetection | None, settings: FitSettings = FitSettings()
) -> list[str]:
    """Exposure and target warnings for one frame (human-readable, without the frame's name)."""
    grey = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY)
    out = []
    mean = float(grey.mean()) / 255.0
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
    if detection is None:
        out.append("no red target found: check that the target is in view (or give its region with --roi)")
    else:
        red_clipped = float((frame_bgr[..., 2][detection.target] == 255).mean())
        if red_clipped > settings.target_clipped_share:
            out.append(
                f"target overexposed ({red_clipped:.0%} of its pixels have red at 255, so its redness "
                "saturates): lower the exposure"
            )
    return out


def choose_model(
    target_redness: np.ndarray, background_redness: np.ndarray, settings: FitSettings = FitSettings()
) -> ColourModel:
    """The colour model for pooled redness samples, 1-D arrays in [-1, 1].

    Args:
        target_redness: redness of pixels fully covered by the target (the detections' interiors).
        background_redness: redness of background pixels.
    threshold = max(min_threshold, background quantile at 1 - background_budget + threshold_margin);
    full_scale = target redness at full_scale_percentile. Raises FitError if they come closer than
    min_separation, i.e. this camera does not tell the target from the background by redness.
    """
    if target_redness.size == 0 or background_redness.size == 0:
        raise FitError("need both target and background pixels to choose a colour model")
    bg_q = float(np.quantile(background_redness, 1.0 - settings.background_budget))
    threshold = max(settings.min_threshold, bg_q + settings.threshold_margin)
    full_scale = min(1.0, float(np.percentile(target_redness, settings.full_scale_percentile)))
    if full_scale - threshold < settings.min_separation:
        raise FitError(
            f"target and background are not separable by redness: the background reaches {bg_q:.3f} "
            f"(quantile {1 - settings.background_budget:g}) and the target's {settings.full_scale_percentile:g}th "
            f"percentile is {full_scale:.3f}. Remove red things from the background, light the target better, "
            "or give the target's region with --roi"
        )
    return ColourModel(threshold=round(threshold, 4), full_scale=round(full_scale, 4))


def separation_scores(model: ColourModel, target_redness: np.ndarray, background_redness: np.ndarray):
    """(share of target pixels with intensity > 0, share of background pixels with intensity > 0)."""
    found = float((target_redness > model.threshold).mean()) if target_redness.size else 0.0
    taken = float((background_redness > model.threshold).mean()) if background_redness.size else 0.0
    return found, taken


def fit_colour_model(
    frames_bgr: Sequence[np.ndarray],
    rois: Sequence[Roi | None] | None = None,
    settings: FitSettings = FitSettings(),
) -> FitResult:
    """Fit the colour model to frames of the red target.

    Args:
        frames_bgr: uint8 BGR frames, each of shape (H, W, 3) (sizes may differ).
        rois: optional per-frame regions (x, y, w, h) holding the target (None entries search the whole
            frame); same length as frames_bgr.
    Raises:
        FitError: no frames, no target in any frame, or target and background not separable.
    """
    if len(frames_bgr) == 0:
        raise FitError("no frames to calibrate from")
    if rois is None:
        rois = [None] * len(frames_bgr)
    if len(rois) != len(frames_bgr):
        raise ValueError(f"got {len(rois)} regions for {len(frames_bgr)} frames; give one per frame")
    detections, reports, target_parts, interior_parts, background_parts = [], [], [], [], []
    for i, (frame, roi) in enumerate(zip(frames_bgr, rois, strict=True)):
        det = detect_target(frame, roi, settings)
        warns = frame_warnings(frame, det, settings)
        detections.append(det)
        mean = float(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).mean()) / 255.0
        reports.append(
            FrameReport(i, det is not None, 0 if det is None else int(det.target.sum()), mean, tuple(warns))
        )
        if det is not None:
            r = redness(frame)
            target_parts.append(r[det.target])
            interior_parts.append(r[det.interior])
            background_parts.append(r[det.background])
    warnings = []
    if not target_parts:
        raise FitError(
            f"no red target found in any of the {len(frames_bgr)} frames (peak redness below "
            f"{settings.min_target_redness}); point the camera at the target, light it, or give its region with --roi"
        )
    target_r = np.concatenate(target_parts)
    background_r = np.concatenate(background_parts)
    interior_r = np.concatenate(interior_parts)
    if interior_r.size == 0:  # every target too small to have fully covered pixels
        warnings.append("the target is too small in every frame to have fully covered pixels: move it closer")
        interior_r = target_r
    model = choose_model(interior_r, background_r, settings)
    found, taken = separation_scores(model, target_r, background_r)
    worst = min(
        separation_scores(model, t, b)[0] for t, b in zip(target_parts, background_parts, strict=True)
    )
    used = len(target_parts)
    if used < len(frames_bgr):
        warnings.append(
            f"{len(frames_bgr) - used} of {len(frames_bgr)} frames showed no target and were left out"
        )
    if found < 0.9:
        warnings.append(
            f"only {found:.1%} of target pixels are found: the target's redness overlaps the background's"
        )
    if taken > 0.01:
        warnings.append(f"{taken:.2%} of background pixels are taken as target: remove red things from view")
    sep = Separation(
        target_found=found,
        background_taken=taken,
        worst_frame_target_found=worst,
        target_pixels=int(target_r.size),
        background_pixels=int(background_r.size),
        frames_used=used,
        frames_total=len(frames_bgr),
        background_redness_quantile=float(np.quantile(background_r, 1.0 - settings.background_budget)),
        target_redness_percentile=float(np.percentile(interior_r, settings.full_scale_percentile)),
    )
    return FitResult(model, sep, tuple(detections), tuple(reports), tuple(warnings))
