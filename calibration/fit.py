"""Fitting the colour classifier to frames of the red target: find the target, then choose the classifier.

Pure functions on arrays, no I/O. The steps, each its own function:

1. Where the target is, per frame. With a label from the user (:mod:`~snaketrack.calibration.labels`)
   :func:`detect_from_label` takes the mask as given, or grows the ball's region from a point or inside
   a box (:func:`~snaketrack.calibration.regions.grow_from_point`); the figures are then measured
   against the user's labels. Without one, :func:`detect_target` takes the blobs of a loose red prior
   (:attr:`FitSettings.prior`), opened with a small cross so specks go, grown back to the prior pixels
   they touch and their holes closed, and keeps the most ball-like (round, solid, shaded:
   :func:`ball_likeness`), not the largest, and grows the ball's region from its centre as from a
   point label, so that highlights and soft edges the prior misses are the target's; a frame whose
   second blob is nearly as ball-like is ambiguous and left out with a warning. The figures are then
   measured against this detection, and say so. Either way the region's pixels one erosion in are the target's *inner* pixels (fully
   covered); a ring out to ``edge_band_px`` beyond it holds pixels the target only partly covers and
   counts as neither target nor background. Everything else is background.
2. :mod:`~snaketrack.calibration.bounds_search` pools the inner and the background pixels of all frames
   and chooses the HSV box (hue window, minimum saturation, minimum value) that finds at least 95% of
   the inner pixels while taking at most 0.1% of the background, with margin on every side. The bounds
   come from the target's own pixels: highlights, blurred and JPEG edges are in them when the labels
   hold them, and the box takes them in as far as the background allows.
3. Cross-validation: the frames are split into up to ``folds`` groups; each group is held back in turn,
   the classifier fitted on the others and scored on it (:func:`held_out_scores`).
4. The choice: the box when it meets the bar on the frames, pooled on the held-back frames and on
   each held-back frame on its own (except a frame whose background it takes beyond the budget even
   when fitted to it: that frame is warned about by name); otherwise the colour lookup table (:mod:`~snaketrack.calibration.lut_fit`) when it
   does; otherwise the fit is refused (:class:`BelowBar`, or :class:`Inseparable` naming the
   background colours in the way, :mod:`~snaketrack.calibration.colour_words`) unless
   ``accept_below_bar``.
5. :func:`frame_separation` scores the chosen classifier on each frame, and the frames that miss the
   bar get a warning that says in words what background is taken.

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
from snaketrack.calibration.errors import BelowBar, FitError, Inseparable
from snaketrack.calibration.labels import Label
from snaketrack.calibration.lut_fit import LutSettings, fit_lut
from snaketrack.calibration.regions import (
    DiscSettings,
    GrowSettings,
    ball_circle,
    convex_fill,
    disc_mask,
    fill_holes,
    grow_from_point,
    roundness,
)
from snaketrack.calibration_file import ModelChoice, Separation
from snaketrack.colour_model import Classifier, ColourModel, check_frame_bgr, hsv_of, mask_of_hsv

Roi = tuple[int, int, int, int]
"""A region of a frame in pixels: (x, y, width, height), x to the right and y down from the top left."""

BOX, TABLE = "hsv-box", "colour-table"
"""The two kinds of classifier (:class:`ColourModel`, :class:`ColourLut`) as the report and file name them."""


@dataclass(frozen=True)
class FitSettings:
    """Knobs of target detection, bound choice and frame warnings. HSV values in OpenCV units."""

    prior: ColourModel = ColourModel(hue_low=174, hue_high=6, min_saturation=140, min_value=20)
    """Loose red prior that finds the target without labels: hue within 12 deg of red, saturation >= 0.55,
    value >= 0.08. Only where the target is; the fitted bounds come from the pixels it finds, not from this."""
    min_target_area_px: int = 4
    """Smallest blob (pixels) accepted as the target."""
    edge_band_px: int = 2
    """Width (pixels) of the ring beyond the target left out of both target and background (mixed pixels)."""
    search: SearchSettings = SearchSettings()
    """The bar (95% of the target found, 0.1% of the background taken) and the search for the bounds."""
    lut: LutSettings = LutSettings()
    """The colour table's fit, tried when the box misses the bar."""
    grow: GrowSettings = GrowSettings()
    """Growing the ball's region from a point label."""
    disc: DiscSettings | None = DiscSettings()
    """Fitting the ball's disc to the edge of the region grown from a point or box label (None: the
    grown region as it is)."""
    folds: int = 4
    """Most groups of frames held back in turn for the cross-validation (fewer with fewer frames; none
    with one frame)."""
    grow_detection: bool = True
    """Without labels: grow the ball's region from the chosen blob's centre (as from a point label) so
    that its highlights and soft edges are the target's, not background."""
    ambiguity: float = 0.8
    """Without labels: a frame whose second most ball-like blob scores at least this share of the best's
    (and is at least half its size) is ambiguous and left out."""
    dark_mean_brightness: float = 0.08
    """Mean grey level (in [0, 1]) below which a frame is too dark."""
    overexposed_share: float = 0.25
    """Share of a frame's pixels with a channel at 255 above which the frame is overexposed."""


@dataclass(frozen=True)
class TargetDetection:
    """Where the target is in one frame. Masks have the frame's shape (H, W), dtype bool."""

    target: np.ndarray
    """Pixels taken as the target (the blob or labelled region, holes closed)."""
    inner: np.ndarray
    """The target eroded by one pixel: pixels it covers fully (may be empty when it is small)."""
    background: np.ndarray
    """Pixels taken as surely background (not the target, not its edge band)."""
    bbox: Roi
    """Bounding box of the target (x, y, w, h), pixels."""
    centroid: tuple[float, float]
    """Centre of the target (x, y), pixels, with pixel centres at +0.5."""
    source: str = "detection"
    """What says where the target is: "mask", "point" or "box" (the user's label) or "detection"."""
    label: Label | None = None
    """The user's label, when there is one."""
    ambiguous: str = ""
    """Without a label: why the detection cannot be trusted (a second blob nearly as ball-like), else ""."""
    fit_inner: np.ndarray | None = None
    """Inner pixels the classifier is fitted to when they are not `inner` (from a point or box: those of
    the grown region, while the figures are measured on the ball's fitted disc); None: `inner`."""
    fit_background: np.ndarray | None = None
    """Background the classifier is fitted to when it is not `background`; None: `background`."""
    circle: tuple[float, float, float] | None = None
    """The ball's fitted circle (x, y, radius; pixels, centres at +0.5) when `target` is its disc (from a
    point or a box), else None."""
    within: np.ndarray | None = None
    """The box the disc is kept inside (H, W) bool, for a box label; None: the whole frame."""
    disc_agreement: float = 1.0
    """With a fitted disc: its overlap (intersection over union) with the region grown from the label.
    Below :data:`DISC_AGREEMENT_MIN` the disc likely took the outline of a thing beside the ball."""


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
    held_out_found: float = float("nan")
    """Share of the inner pixels found by the classifier fitted without this frame's group (NaN: none)."""
    held_out_taken: float = float("nan")
    """Share of the background taken by the classifier fitted without this frame's group."""
    disc_band: tuple[int, int, int, int] | None = None
    """With a fitted disc: (inner pixels found, inner pixels) with its radius half a pixel smaller, then
    the same half a pixel larger (:func:`disc_band_counts`); None otherwise."""


@dataclass(frozen=True)
class FitResult:
    """A fitted classifier with its evidence."""

    model: Classifier
    separation: Separation
    """Figures on the frames fitted to, and (held_out_*) on held-back frames; `measured_against` says
    whether against the user's labels or the tool's own detection."""
    detections: tuple[TargetDetection | None, ...]
    """Per input frame; None where no target was found."""
    frames: tuple[FrameReport, ...]
    warnings: tuple[str, ...]
    """Warnings about the set as a whole (each frame's own are in its FrameReport)."""
    choice: ModelChoice = ModelChoice(BOX, "")
    meets_bar: bool = True
    """Whether the chosen classifier meets the bar on the frames and on the held-back frames."""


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


def _detection(target: np.ndarray, settings: FitSettings, **extra) -> TargetDetection:
    """Inner pixels, background and box of a target mask (H, W) bool."""
    blob = target.astype(np.uint8)
    band = 2 * settings.edge_band_px + 1
    near = cv2.dilate(blob, np.ones((band, band), np.uint8)).astype(bool)
    inner = cv2.erode(blob, _SQUARE, borderValue=0).astype(bool)
    ys, xs = np.nonzero(target)
    x0, y0 = int(xs.min()), int(ys.min())
    return TargetDetection(
        target=target.astype(bool),
        inner=inner,
        background=~near,
        bbox=(x0, y0, int(xs.max()) - x0 + 1, int(ys.max()) - y0 + 1),
        centroid=(float(xs.mean()) + 0.5, float(ys.mean()) + 0.5),
        **extra,
    )


def ball_likeness(blob: np.ndarray, value: np.ndarray) -> float:
    """How ball-like a blob (H, W) bool is, in [0, 1]: roundness of its filled hull x solidity x a shading
    term (0.4 for a flat patch, 1 from a spread of value of 0.15 of its mean, as on a lit sphere).
    `value`: the frame's HSV value channel (H, W)."""
    filled = fill_holes(blob)
    hull = convex_fill(filled)
    solidity = float(filled.sum()) / max(int(hull.sum()), 1)
    v = value[filled].astype(np.float64)
    shading = float(v.std() / max(v.mean(), 1.0))
    return roundness(hull) * solidity * (0.4 + 0.6 * min(shading / 0.15, 1.0))


def detect_target(
    frame_bgr: np.ndarray, roi: Roi | None = None, settings: FitSettings = FitSettings()
) -> TargetDetection | None:
    """Find the red target in one frame, or None if the frame shows none.

    Args:
        frame_bgr: uint8 BGR image, shape (H, W, 3).
        roi: optional hand-given region (x, y, w, h) in pixels that holds the target; the search keeps
            inside it, and pixels outside it are background.
    Returns:
        The detection of the most ball-like blob (masks of shape (H, W)), or None when no blob of the
        prior reaches ``settings.min_target_area_px``. Its ``ambiguous`` says why it cannot be trusted
        when a second blob is nearly as ball-like.
    """
    check_frame_bgr(frame_bgr)
    search = _roi_mask(frame_bgr.shape[:2], roi)
    hsv = hsv_of(frame_bgr)
    prior = mask_of_hsv(hsv, settings.prior) & search.astype(np.uint8)
    for seeds in (cv2.morphologyEx(prior, cv2.MORPH_OPEN, _CROSS), prior):  # unopened: a far, tiny target
        count, labels, stats, _ = cv2.connectedComponentsWithStats(seeds, connectivity=8)
        areas = stats[1:, cv2.CC_STAT_AREA]
        if count > 1 and areas.max() >= settings.min_target_area_px:
            break
    else:
        return None
    _, prior_labels = cv2.connectedComponents(prior, connectivity=8)
    blobs = []
    for k in np.flatnonzero(areas >= settings.min_target_area_px) + 1:
        # grow back to the prior pixels the opening cut off (the blob's rim), then close its holes
        kept = np.unique(prior_labels[labels == k])
        blob = np.isin(prior_labels, kept[kept > 0]).astype(np.uint8)
        blob = cv2.morphologyEx(blob, cv2.MORPH_CLOSE, _SQUARE) & search.astype(np.uint8)
        blob = blob.astype(bool)
        if blob.any():
            blobs.append((ball_likeness(blob, hsv[..., 2]), int(blob.sum()), blob))
    blobs.sort(key=lambda b: (-b[0], -b[1]))
    score, area, target = blobs[0]
    ambiguous = ""
    if len(blobs) > 1:
        other_score, other_area, other = blobs[1]
        if other_score >= settings.ambiguity * score and other_area >= area / 2:
            ys, xs = np.nonzero(target)
            oys, oxs = np.nonzero(other)
            ambiguous = (
                f"two ball-like red blobs, at ({xs.mean():.0f}, {ys.mean():.0f}) and ({oxs.mean():.0f}, "
                f"{oys.mean():.0f}) (ball-likeness {score:.2f} and {other_score:.2f}): label where the ball is"
            )
    if settings.grow_detection:
        target = _grown(hsv, target, search, settings)
    return _detection(target, settings, ambiguous=ambiguous)


def _grown(hsv: np.ndarray, blob: np.ndarray, search: np.ndarray, settings: FitSettings) -> np.ndarray:
    """The ball's region grown from the blob's centre, as from a point label, where it agrees with the
    blob (holds most of it, is not much larger than its hull): the prior's blob lacks the highlights and
    the soft edges that the fit must learn. Else the blob as it is."""
    ys, xs = np.nonzero(blob)
    region = grow_from_point(hsv, (float(xs.mean()), float(ys.mean())), search, settings.grow)
    if region is None:
        return blob
    hull = convex_fill(fill_holes(blob))
    if (region & blob).sum() < 0.8 * blob.sum() or region.sum() > 2.0 * hull.sum():
        return blob
    return region


def label_seed(label: Label, shape: tuple[int, int]) -> tuple[tuple[float, float], np.ndarray | None]:
    """Where to grow the ball's region from a point or box label in a frame of shape (H, W): the seed pixel
    (x, y) and the pixels the region must stay within (H, W) bool, None for a point (anywhere)."""
    if label.point is not None:
        return label.point, None
    x, y, w, h = label.box
    return (x + w / 2, y + h / 2), _roi_mask(shape, label.box)


def detect_from_label(
    frame_bgr: np.ndarray, label: Label, settings: FitSettings = FitSettings()
) -> TargetDetection | None:
    """The target where the user's label says it is: a mask as given; from a point, the ball's region
    grown from it; in a box, the region grown from the box's centre, inside the box. None when nothing of
    the ball's colour is at the point."""
    check_frame_bgr(frame_bgr)
    label.check(frame_bgr.shape[:2])
    if label.mask is not None:
        return _detection(label.mask, settings, source="mask", label=label)
    hsv = hsv_of(frame_bgr)
    point, within = label_seed(label, hsv.shape[:2])
    region = grow_from_point(hsv, point, within, settings.grow)
    if region is None or region.sum() < settings.min_target_area_px:
        return None
    grown = _detection(region, settings, source=label.kind, label=label)
    if settings.disc is not None:
        circle = ball_circle(frame_bgr, region, point, within, settings.disc)
        disc = None if circle is None else disc_mask(region.shape, circle, within)
        if disc is not None and disc.sum() >= settings.min_target_area_px:
            agreement = float((disc & region).sum()) / max(int((disc | region).sum()), 1)
            return _detection(disc, settings, source=label.kind, label=label, fit_inner=grown.inner,
                              fit_background=grown.background, circle=circle, within=within,
                              disc_agreement=agreement)  # fmt: skip
    return grown


def frame_separation(
    model: Classifier, hsv: np.ndarray, detection: TargetDetection
) -> tuple[float, float, np.ndarray]:
    """(share of inner pixels taken, share of background taken, HSV rows (N, 3) of the background taken)."""
    return _separation_of(mask_of_hsv(hsv, model).astype(bool), hsv, detection)


def _separation_of(
    taken: np.ndarray, hsv: np.ndarray, detection: TargetDetection
) -> tuple[float, float, np.ndarray]:
    """:func:`frame_separation` of the classifier's mask `taken` (H, W) bool."""
    found = float(taken[detection.inner].mean()) if detection.inner.any() else float("nan")
    wrong = taken & detection.background
    share = float(wrong.sum()) / max(int(detection.background.sum()), 1)
    return found, share, hsv[wrong]


DISC_AGREEMENT_MIN = 0.5
"""A fitted disc that overlaps the region grown from its label by less than this is warned about. On the
photographic test set this marks every disc that overlaps the true ball by less than half (7 of 197
frames), and 2 good ones where the region grew over the ball's highlight only."""

DISC_BAND_PX = 0.5
"""How far the report moves a fitted disc's radius each way to show what the found share depends on it."""


def disc_band_counts(taken: np.ndarray, detection: TargetDetection) -> tuple[int, int, int, int] | None:
    """With the detection's disc `DISC_BAND_PX` smaller and then larger in radius: (inner pixels the
    classifier mask `taken` (H, W) bool takes, inner pixels) of each, the inner pixels being the disc
    eroded by one pixel as in :func:`_detection`; None for a detection without a fitted circle."""
    if detection.circle is None:
        return None
    out = []
    for grow in (-DISC_BAND_PX, DISC_BAND_PX):
        disc = disc_mask(taken.shape, detection.circle, detection.within, grow).astype(np.uint8)
        inner = cv2.erode(disc, _SQUARE, borderValue=0).astype(bool)
        out += [int(taken[inner].sum()), int(inner.sum())]
    return tuple(out)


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


def _pixels(hsvs, detections, frames: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Pooled inner (or, when every target is too small for inner pixels, target) and background pixels."""

    def fitted(d, name):
        own = getattr(d, f"fit_{name}")
        return getattr(d, name) if own is None else own

    inner = [hsvs[i][fitted(detections[i], "inner")] for i in frames]
    if sum(len(p) for p in inner) == 0:
        inner = [hsvs[i][detections[i].target] for i in frames]
    background = np.concatenate([hsvs[i][fitted(detections[i], "background")] for i in frames])
    return np.concatenate(inner), background


def fit_kind(
    kind: str, target_hsv: np.ndarray, background_hsv: np.ndarray, settings: FitSettings
) -> Classifier:
    """Fit one kind of classifier to pooled pixels (HSV rows (N, 3)). Raises Inseparable / FitError."""
    if kind == BOX:
        return choose_model(pooled_histograms(target_hsv, background_hsv, settings.search), settings.search)
    return fit_lut(target_hsv, background_hsv, settings.search, settings.lut)


def held_out_scores(
    kind: str, hsvs, detections, used: Sequence[int], settings: FitSettings = FitSettings()
) -> dict[int, tuple[float, float, int, int]] | None:
    """Cross-validation: frame index -> (found, taken, inner pixels, background pixels) of the classifier
    of `kind` fitted without that frame's group. Groups: every ``folds``-th used frame. None with fewer
    than two frames. A fold whose fit fails finds nothing (found 0, taken 0)."""
    folds = min(settings.folds, len(used))
    if folds < 2:
        return None
    out = {}
    for k in range(folds):
        held = used[k::folds]
        rest = [i for i in used if i not in held]
        try:
            model = fit_kind(kind, *_pixels(hsvs, detections, rest), settings)
        except FitError:
            model = None
        for i in held:
            d = detections[i]
            inner, background = int(d.inner.sum()), int(d.background.sum())
            if model is None:
                out[i] = (0.0, 0.0, inner, background)
            else:
                found, taken, _ = frame_separation(model, hsvs[i], d)
                out[i] = (found, taken, inner, background)
    return out


def _pooled(scores: dict[int, tuple[float, float, int, int]]) -> tuple[float, float]:
    """(found, taken) pooled over frames from per-frame (found, taken, inner, background)."""
    inner = sum(n for f, _, n, _ in scores.values() if n)
    background = sum(b for *_, b in scores.values())
    found = sum(f * n for f, _, n, _ in scores.values() if n) / max(inner, 1)
    taken = sum(t * b for _, t, _, b in scores.values()) / max(background, 1)
    return found, taken


MIN_JUDGED_PX = 20
"""Inner pixels a held-back frame needs for its own found share to count in the acceptance."""


@dataclass(frozen=True)
class _Candidate:
    """One kind of classifier fitted to the frames (model None where its fit failed, `error`), with its
    pooled (found, taken) on them (`train`) and its cross-validation scores per frame (`held`)."""

    kind: str
    model: Classifier | None
    train: tuple[float, float]
    held: dict | None
    error: FitError | None = None
    scores: dict | None = None
    """Per frame index: (found, taken, inner pixels, background pixels) when fitted to."""

    def held_pooled(self) -> tuple[float, float] | None:
        return None if self.held is None else _pooled(self.held)

    def meets(self, bar: SearchSettings) -> bool:
        """The bar pooled over the frames and pooled over the held-back frames, and on every held-back
        frame on its own (its found share only where it has ``MIN_JUDGED_PX`` inner pixels): a few
        frames' pooled figure is too loose a guide to frames not seen. A frame whose background the
        classifier takes beyond the budget even when fitted to it (a thing of the target's colour in
        view) is warned about by name instead."""
        if self.held is None:  # one frame: nothing to check the fit on
            return False
        figures = [self.train, self.held_pooled()]
        figures += [
            (f if n >= MIN_JUDGED_PX else 1.0, t)
            for i, (f, t, n, _) in self.held.items()
            if self.scores[i][1] <= bar.background_budget
        ]
        return self.model is not None and all(
            f >= bar.target_share and t <= bar.background_budget for f, t in figures
        )

    def words(self) -> str:
        name = "HSV box" if self.kind == BOX else "colour table"
        if self.model is None:
            return f"no {name} finds the bar's share of the target within the background budget"
        text = f"{name}: found {self.train[0]:.1%}, background {self.train[1]:.3%}"
        held = self.held_pooled()
        if held is not None:
            text += f"; held back: found {held[0]:.1%}, background {held[1]:.3%}"
        return text


def _candidate(kind, hsvs, detections, used, settings) -> _Candidate:
    try:
        model = fit_kind(kind, *_pixels(hsvs, detections, used), settings)
    except FitError as err:
        return _Candidate(kind, None, (0.0, 1.0), None, err)
    scores = {}
    for i in used:
        d = detections[i]
        found, taken, _ = frame_separation(model, hsvs[i], d)
        scores[i] = (found, taken, int(d.inner.sum()), int(d.background.sum()))
    if sum(n for *_, n, _ in scores.values()) == 0:  # no inner pixels anywhere: score on the targets
        scores = {i: (float(mask_of_hsv(hsvs[i], model).astype(bool)[detections[i].target].mean()), t, 1, b)
                  for i, (_, t, _, b) in scores.items()}  # fmt: skip
    held = held_out_scores(kind, hsvs, detections, used, settings)
    return _Candidate(kind, model, _pooled(scores), held, None, scores)


def fit_colour_model(
    frames_bgr: Sequence[np.ndarray],
    rois: Sequence[Roi | None] | None = None,
    settings: FitSettings = FitSettings(),
    names: Sequence[str] | None = None,
    labels: Sequence[Label | None] | None = None,
    accept_below_bar: bool = False,
) -> FitResult:
    """Fit the colour classifier to frames of the red target.

    Args:
        frames_bgr: uint8 BGR frames, each of shape (H, W, 3) (sizes may differ).
        rois: optional per-frame regions (x, y, w, h) holding the target (None entries search the whole
            frame); same length as frames_bgr.
        names: per-frame names for messages (default "frame <i>").
        labels: optional per-frame labels (None entries: detect the target); same length as frames_bgr.
        accept_below_bar: return the better classifier even when none meets the bar (its
            ``meets_bar`` is False) instead of raising.
    Raises:
        FitError: no frames, or no target in any frame (or every frame ambiguous).
        BelowBar: no classifier meets the bar on the frames and on the held-back frames; the message
            names the frames and their figures and what is taken as the target.
        Inseparable: without labels, no HSV box meets both budgets on the frames and the table does
            not meet the bar either; the message names the background colours in the way and the
            frames that show them.
    """
    if len(frames_bgr) == 0:
        raise FitError("no frames to calibrate from")
    names = _names(names, len(frames_bgr))
    rois = [None] * len(frames_bgr) if rois is None else list(rois)
    labels = [None] * len(frames_bgr) if labels is None else list(labels)
    for what, given in (("regions", rois), ("labels", labels)):
        if len(given) != len(frames_bgr):
            raise ValueError(f"got {len(given)} {what} for {len(frames_bgr)} frames; give one per frame")
    detections, hsvs = [], []
    for frame, roi, label in zip(frames_bgr, rois, labels, strict=True):
        detections.append(
            detect_target(frame, roi, settings)
            if label is None
            else detect_from_label(frame, label, settings)
        )
        hsvs.append(hsv_of(frame))
    found_any = [i for i, d in enumerate(detections) if d is not None]
    used = [i for i in found_any if not detections[i].ambiguous]
    if not found_any:
        raise FitError(
            f"no red target found in any of the {len(frames_bgr)} frames; point the camera at the target, "
            "light it, or say where it is with --labels or --masks (or --roi)"
        )
    if not used:
        raise FitError(
            f"the ball is ambiguous in every one of the {len(found_any)} frames with red in them ("
            + "; ".join(f"{names[i]}: {detections[i].ambiguous}" for i in found_any[:3])
            + "); say where the ball is with --labels (a point or box per frame) or --masks"
        )
    labelled = sum(detections[i].source != "detection" for i in used)
    measured = "labels" if labelled == len(used) else "detection" if labelled == 0 else "labels and detection"
    warnings = []
    if sum(int(detections[i].inner.sum()) for i in used) == 0:
        warnings.append("the target is too small in every frame to have fully covered pixels: move it closer")
    bar = settings.search
    box = _candidate(BOX, hsvs, detections, used, settings)
    candidates = [box]
    if not box.meets(bar):
        candidates.append(_candidate(TABLE, hsvs, detections, used, settings))
    chosen = next((c for c in candidates if c.meets(bar)), None)
    if chosen is None:
        fitted = [c for c in candidates if c.model is not None]
        if not accept_below_bar or not fitted:
            raise _refusal(candidates, hsvs, detections, used, names, settings, measured)
        chosen = max(fitted, key=lambda c: _shortfall_key(c, bar))
    choice = ModelChoice(chosen.kind, _reason(chosen, candidates, bar))
    reports, sep = score_model(chosen.model, frames_bgr, hsvs, detections, settings, chosen.held, measured)
    below = sep.frames_below_bar
    if len(found_any) < len(frames_bgr):
        warnings.append(
            f"{len(frames_bgr) - len(found_any)} of {len(frames_bgr)} frames showed no target and were left out"
        )
    if len(used) < len(found_any):
        warnings.append(
            f"{len(found_any) - len(used)} frames were left out as ambiguous (see above): label them"
        )
    if below:
        warnings.append(f"{below} of {len(used)} frames do not meet the bar on their own (see above)")
    if chosen.held is None:
        warnings.append("one frame only: no frame was held back to check the fit on; give more frames")
    return FitResult(
        chosen.model, sep, tuple(detections), tuple(reports), tuple(warnings), choice, chosen.meets(bar)
    )


def _shortfall_key(c: _Candidate, bar: SearchSettings) -> tuple[float, float]:
    f, t = c.held_pooled() or c.train
    return (min(f - bar.target_share, 0.0) - max(t - bar.background_budget, 0.0) * 100, f)


def _reason(chosen: _Candidate, candidates: Sequence[_Candidate], bar: SearchSettings) -> str:
    if not chosen.meets(bar):
        return ("neither classifier meets the bar; kept the closer one, accepted below the bar: "
                + "; ".join(c.words() for c in candidates))  # fmt: skip
    if chosen.kind == BOX:
        return f"the HSV box is enough: {chosen.words()}"
    return (
        f"the HSV box misses the bar ({candidates[0].words()}); the colour table meets it ({chosen.words()})"
    )


def score_model(
    model: Classifier,
    frames_bgr: Sequence[np.ndarray],
    hsvs: Sequence[np.ndarray],
    detections: Sequence[TargetDetection | None],
    settings: FitSettings = FitSettings(),
    held: dict | None = None,
    measured_against: str = "detection",
) -> tuple[list[FrameReport], Separation]:
    """Each frame's report and the pooled separation of `model` on frames whose target was detected
    (ambiguous frames are reported but not scored). `held`: cross-validation scores per frame index."""
    held = held or {}
    reports = [
        _frame_report(i, frame, hsvs[i], det, model, settings, held.get(i))
        for i, (frame, det) in enumerate(zip(frames_bgr, detections, strict=True))
    ]
    scored = [r for r in reports if r.target_found]
    with_inner = [r for r in scored if r.inner_pixels]
    inner_total = sum(r.inner_pixels for r in scored)
    background_total = sum(r.background_pixels for r in scored)
    held_found, held_taken = _pooled(held) if held else (float("nan"), float("nan"))
    found = sum(r.found * r.inner_pixels for r in with_inner) / max(inner_total, 1)
    band_low, band_high = _pooled_band(with_inner, found)
    sep = Separation(
        target_found=found,
        background_taken=sum(r.taken * r.background_pixels for r in scored) / max(background_total, 1),
        worst_frame_target_found=min((r.found for r in with_inner), default=0.0),
        worst_frame_background_taken=max((r.taken for r in scored), default=0.0),
        target_pixels=inner_total,
        background_pixels=background_total,
        frames_used=len(scored),
        frames_total=len(frames_bgr),
        frames_below_bar=sum(1 for r in scored if r.missed_bar),
        measured_against=measured_against,
        held_out_target_found=held_found,
        held_out_background_taken=held_taken,
        held_out_frames=len(held),
        disc_band_low=band_low,
        disc_band_high=band_high,
    )
    return reports, sep


def _pooled_band(reports: Sequence[FrameReport], found: float) -> tuple[float, float]:
    """(lowest, highest) pooled share of inner pixels found: `found` (the discs as fitted), with every
    fitted disc half a pixel smaller, or every one half a pixel larger (a mask-labelled frame counts as it
    is); NaNs without a fitted disc."""
    if not any(r.disc_band for r in reports):
        return float("nan"), float("nan")
    found_small = inner_small = found_large = inner_large = 0
    for r in reports:
        fs, ns, fl, nl = r.disc_band or (round(r.found * r.inner_pixels), r.inner_pixels) * 2
        found_small, inner_small = found_small + fs, inner_small + ns
        found_large, inner_large = found_large + fl, inner_large + nl
    shares = (found, found_small / max(inner_small, 1), found_large / max(inner_large, 1))
    return min(shares), max(shares)


def _frame_report(
    index: int,
    frame_bgr: np.ndarray,
    hsv: np.ndarray,
    detection: TargetDetection | None,
    model: Classifier,
    settings: FitSettings,
    held: tuple[float, float, int, int] | None = None,
) -> FrameReport:
    """One frame's scores under the chosen classifier, with its exposure and bar warnings."""
    warns = frame_warnings(frame_bgr, settings)
    mean = float(cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY).mean()) / 255.0
    nan = float("nan")
    if detection is None:
        warns.append(
            "no red target found: check that the target is in view (or say where it is with --labels)"
        )
        return FrameReport(index, False, 0, 0, nan, nan, mean, tuple(warns))
    if detection.ambiguous:
        warns.append(f"left out: {detection.ambiguous}")
        return FrameReport(index, False, 0, 0, nan, nan, mean, tuple(warns))
    taken_mask = mask_of_hsv(hsv, model).astype(bool)
    found, taken, wrong = _separation_of(taken_mask, hsv, detection)
    if detection.disc_agreement < DISC_AGREEMENT_MIN:
        warns.append(
            f"the ball's disc fitted to the {detection.source} overlaps the region grown from it by only "
            f"{detection.disc_agreement:.0%}: it may have taken the outline of a thing beside the ball, so this "
            "frame's figures may be off; check the overlay, or label this frame with a mask"
        )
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
    hf, ht = (held[0], held[1]) if held is not None else (nan, nan)
    band = disc_band_counts(taken_mask, detection)
    return FrameReport(index, True, inner, background, found, taken, mean, tuple(warns), missed, hf, ht, band)


def _refusal(candidates, hsvs, detections, used, names, settings: FitSettings, measured: str) -> FitError:
    """Why no classifier is accepted: against labels, the figures frame by frame (BelowBar); against the
    tool's own detection, the background colours in the way (Inseparable)."""
    bar = settings.search
    if len(used) < 2 and any(c.model is not None and c.train[0] >= bar.target_share
                             and c.train[1] <= bar.background_budget for c in candidates):  # fmt: skip
        return BelowBar(
            f"only one frame shows the ball ({names[used[0]]}): no frame can be held back to check the fit "
            "on, and a fit to one frame is no guide to the next. Give at least two frames of the ball (20 to "
            "40 from where the robot will run are better), or pass --accept-below-bar"
        )
    if measured == "detection" and candidates[0].model is None:
        hist = pooled_histograms(*_pixels(hsvs, detections, used), settings.search)
        return _inseparable(least_bad_model(hist, settings.search), hsvs, detections, used, names, settings)
    best = max(
        (c for c in candidates if c.model is not None), key=lambda c: _shortfall_key(c, bar), default=None
    )
    if best is None:
        hist = pooled_histograms(*_pixels(hsvs, detections, used), settings.search)
        return _inseparable(least_bad_model(hist, settings.search), hsvs, detections, used, names, settings)
    rows = []
    for i in used:
        found, taken, _ = frame_separation(best.model, hsvs[i], detections[i])
        held = "" if best.held is None else f", held back {best.held[i][0]:.1%} / {best.held[i][1]:.3%}"
        if (
            found < bar.target_share
            or taken > bar.background_budget
            or (
                best.held is not None
                and (best.held[i][0] < bar.target_share or best.held[i][1] > bar.background_budget)
            )
        ):
            rows.append(f"{names[i]} found {found:.1%}, background {taken:.3%}{held}")
    wrong = [hsvs[i][mask_of_hsv(hsvs[i], best.model).astype(bool) & detections[i].background] for i in used]
    groups = describe_colours(wrong)
    in_the_way = "; ".join(g.describe([names[i] for i in used]) for g in groups[:3])
    return BelowBar(
        f"no classifier meets the bar ({bar.target_share:.0%} of the target, at most {bar.background_budget:.1%} "
        f"of the background, on the frames and on held-back frames) against the {measured}: "
        + "; ".join(c.words() for c in candidates)
        + f". Frames below it ({len(rows)}): "
        + "; ".join(rows[:8])
        + ("; ..." if len(rows) > 8 else "")
        + (f". Taken as target: {in_the_way}" if in_the_way else "")
        + ". Remove or cover those things, light the ball differently, or pass --accept-below-bar to write "
        "the closer classifier anyway"
    )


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
        f"{in_the_way}. Remove or cover these things, light the target differently, or say where the target "
        "is with --labels or --roi (a thing of the target's own colour cannot be told from it)"
    )
