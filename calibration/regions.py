"""The ball's region in one frame: from the user's label, or found by how ball-like a blob is.

- :func:`grow_from_point`: from a pixel on the ball, the connected pixels of the ball's hue, grown with a
  widening hue tolerance for as long as the region stays round (a leak into a neighbour of a close hue
  makes it lose its roundness or jump in size), then its holes (a highlight) and its convex hull (a
  highlight or a blurred edge on the rim) filled: a ball's silhouette is convex. A region much larger
  than the disc inscribed in it at the point (the ball touches a thing of its own colour) becomes that
  disc (:func:`inscribed_disc`).
- :func:`ball_candidates`: every blob of a loose red prior, each scored on roundness (its area over that
  of its smallest enclosing circle), solidity (area over convex hull area) and shading (a lit sphere's
  value varies across it, a flat patch's little), best first.

Masks are (H, W) bool; points and boxes in pixels from the top left.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from snaketrack.colour_model import HUE_UNITS, ColourModel, mask_of_hsv

BALL_PRIOR = ColourModel(hue_low=170, hue_high=10, min_saturation=90, min_value=20)
"""Loose red prior whose blobs are the ball candidates without labels (hue within 20 deg of red,
saturation >= 0.35, value >= 0.08): only where to look, never the fitted bounds."""


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """`mask` with every hole (background not connected to the frame's border) filled, (H, W) bool."""
    m = mask.astype(np.uint8)
    padded = np.pad(m, 1)
    flood = padded.copy()
    cv2.floodFill(flood, np.zeros((flood.shape[0] + 2, flood.shape[1] + 2), np.uint8), (0, 0), 1)
    return (m | (1 - flood[1:-1, 1:-1])).astype(bool)


def convex_fill(mask: np.ndarray) -> np.ndarray:
    """The convex hull of a mask's pixels, filled, (H, W) bool."""
    pts = cv2.findNonZero(mask.astype(np.uint8))
    out = np.zeros(mask.shape, np.uint8)
    if pts is not None:
        cv2.fillConvexPoly(out, cv2.convexHull(pts), 1)
    return out.astype(bool) | mask


def roundness(mask: np.ndarray) -> float:
    """Area of the mask over the area of its smallest enclosing circle, in (0, 1]: 1 for a disc,
    0.64 for a square, 0.5 for a 2:1 ellipse."""
    pts = cv2.findNonZero(mask.astype(np.uint8))
    if pts is None:
        return 0.0
    _, r = cv2.minEnclosingCircle(pts)
    return float(min(1.0, mask.sum() / (np.pi * (r + 0.5) ** 2)))


def disc_of(mask: np.ndarray) -> tuple[np.ndarray, tuple[float, float], float]:
    """(the disc of pixels whose centre lies within the mask's smallest enclosing circle, (H, W) bool;
    its centre (x, y); its radius), pixels."""
    pts = cv2.findNonZero(mask.astype(np.uint8))
    (cx, cy), r = cv2.minEnclosingCircle(pts)
    cx, cy, r = cx + 0.5, cy + 0.5, r + 0.5  # from pixel indices to pixel centres at +0.5, edge to edge
    ys, xs = np.mgrid[0 : mask.shape[0], 0 : mask.shape[1]]
    return (xs + 0.5 - cx) ** 2 + (ys + 0.5 - cy) ** 2 < r**2, (float(cx), float(cy)), float(r)


def _hue_distance(hue: np.ndarray, centre: float) -> np.ndarray:
    d = np.abs(hue.astype(np.float64) - centre) % HUE_UNITS
    return np.minimum(d, HUE_UNITS - d)


@dataclass(frozen=True)
class GrowSettings:
    """Knobs of :func:`grow_from_point`. HSV in OpenCV units."""

    hue_steps: tuple[int, ...] = (3, 5, 7, 9, 12, 15)
    """Hue tolerances (units of 2 deg) tried in turn, narrowest first."""
    min_saturation_share: float = 0.35
    """A pixel joins when its saturation is at least this share of the seed's."""
    min_value: int = 12
    """Darkest value that joins (hue means nothing below)."""
    min_roundness: float = 0.6
    """Least roundness a grown region keeps; a wider tolerance that loses it is a leak."""
    max_growth: float = 1.8
    """Largest factor by which one step's region may outgrow the previous step's before it counts as
    a leak."""
    seed_px: int = 2
    """Half-size of the square around the point whose median colour is the seed's."""


def grow_from_point(
    hsv: np.ndarray, point: tuple[float, float], within: np.ndarray | None = None,
    settings: GrowSettings = GrowSettings(),
) -> np.ndarray | None:  # fmt: skip
    """The ball's region grown from `point` (x, y) in an HSV frame (H, W, 3) uint8, (H, W) bool, or None
    when nothing of the seed's colour is connected to it. `within` (H, W) bool limits the region (a box)."""
    h, w = hsv.shape[:2]
    x, y = int(point[0]), int(point[1])
    r = settings.seed_px
    patch = hsv[max(y - r, 0) : y + r + 1, max(x - r, 0) : x + r + 1].reshape(-1, 3)
    patch = patch[np.argsort(patch[:, 1])[len(patch) // 2 :]]  # the more saturated half: not a highlight
    angle = patch[:, 0] * (2 * np.pi / HUE_UNITS)
    seed_hue = (
        float(np.arctan2(np.sin(angle).mean(), np.cos(angle).mean()) * HUE_UNITS / (2 * np.pi)) % HUE_UNITS
    )
    seed_sat = float(np.median(patch[:, 1]))
    base = (hsv[..., 1] >= settings.min_saturation_share * seed_sat) & (hsv[..., 2] >= settings.min_value)
    if within is not None:
        base &= within
    dist = _hue_distance(hsv[..., 0], seed_hue)
    best = None
    for tol in settings.hue_steps:
        candidate = (base & (dist <= tol)).astype(np.uint8)
        count, labels = cv2.connectedComponents(candidate, connectivity=8)
        near = labels[max(y - r, 0) : y + r + 1, max(x - r, 0) : x + r + 1]
        ids = near[near > 0]
        if ids.size == 0:
            continue
        region = labels == np.bincount(ids).argmax()
        region = convex_fill(fill_holes(region))
        if within is not None:
            region &= within
        if best is not None and (
            roundness(region) < settings.min_roundness or region.sum() > settings.max_growth * best.sum()
        ):
            break
        best = region
    if best is None:
        return None
    return _half_level(hsv, best, dist, (x, y), within)


def inscribed_disc(region: np.ndarray, point: tuple[int, int]) -> np.ndarray:
    """The ball inside a region that also holds a thing of its colour it touches: from `point`, climb the
    region's distance to its edge to the nearest local maximum (the ball's centre, the thing's neck
    being narrower than the ball) and take the disc of that radius there, (H, W) bool."""
    dist = cv2.distanceTransform(np.pad(region.astype(np.uint8), 1), cv2.DIST_L2, 5)[1:-1, 1:-1]
    h, w = region.shape
    x, y = point
    while True:
        y0, x0 = max(y - 1, 0), max(x - 1, 0)
        window = dist[y0 : y + 2, x0 : x + 2]
        dy, dx = np.unravel_index(int(np.argmax(window)), window.shape)
        if window[dy, dx] <= dist[y, x]:
            break
        y, x = y0 + dy, x0 + dx
    r = float(dist[y, x]) + 0.5  # the distance is to the nearest outside pixel's centre
    ys, xs = np.mgrid[0:h, 0:w]
    return (xs - x) ** 2 + (ys - y) ** 2 < r**2


def _half_level(hsv, region, hue_distance, point, within) -> np.ndarray:
    """The grown region cut at its edge: blur and JPEG smear the ball's colour a pixel or two beyond it,
    so the edge is where saturation (hue-weighted) falls halfway from the ball's to its surroundings'
    (a pixel half covered by the ball); in dark surroundings, where a dimmed red stays saturated, where
    chroma (saturation x value) does. Holes and hull are filled again afterwards."""
    ring = cv2.dilate(region.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool) & ~region
    core = cv2.erode(region.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    if not ring.any() or not core.any():
        return region
    sat = hsv[..., 1].astype(np.float64)
    if np.median(hsv[..., 2][ring]) < 0.5 * np.median(hsv[..., 2][core]):
        sat = sat * hsv[..., 2] / 255.0
    sat = sat * np.clip(1.0 - hue_distance / 15.0, 0.0, 1.0)
    ball, around = np.percentile(sat[core], 60), np.median(sat[ring])
    kept = (region & (sat >= (ball + around) / 2)).astype(np.uint8)
    count, labels = cv2.connectedComponents(kept, connectivity=8)
    x, y = point
    near = labels[max(y - 2, 0) : y + 3, max(x - 2, 0) : x + 3]
    ids = near[near > 0]
    if ids.size == 0:
        return region
    solid = fill_holes(labels == np.bincount(ids).argmax())
    out = convex_fill(solid)
    disc = inscribed_disc(solid, point)
    if out.sum() > LEAK_FACTOR * max(int(disc.sum()), 1):  # joined to a thing of its colour
        out = disc
    return out & within if within is not None else out


LEAK_FACTOR = 2.0
"""A grown region this many times larger than the disc inscribed in it at the point holds more than the
ball (a thing of its colour it touches): the disc is taken instead."""


@dataclass(frozen=True)
class Candidate:
    """One blob that might be the ball."""

    mask: np.ndarray
    """Its pixels, holes and hull filled, (H, W) bool."""
    score: float
    """Ball-likeness in [0, 1]: roundness x solidity x shading term."""
    roundness: float
    solidity: float
    shading: float
    """Spread of value across the blob (its standard deviation over its mean)."""
    centre: tuple[float, float]
    """(x, y), pixels."""


def ball_candidates(
    hsv: np.ndarray, min_area_px: int = 12, prior: ColourModel = BALL_PRIOR
) -> list[Candidate]:
    """The prior's blobs of at least `min_area_px` pixels in an HSV frame (H, W, 3) uint8, most ball-like
    first. Shading counts fully from a value spread of 0.15 (a lit sphere), from 0.4 of a flat patch."""
    prior_mask = mask_of_hsv(hsv, prior)
    prior_mask = cv2.morphologyEx(prior_mask, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(prior_mask, connectivity=8)
    out = []
    for k in range(1, count):
        if stats[k, cv2.CC_STAT_AREA] < min_area_px:
            continue
        x, y, bw, bh = (int(v) for v in stats[k, :4])
        sub = labels[y : y + bh, x : x + bw] == k
        filled = fill_holes(sub)
        hull = convex_fill(filled)
        solidity = float(filled.sum() / max(hull.sum(), 1))
        value = hsv[y : y + bh, x : x + bw, 2][filled].astype(np.float64)
        shading = float(value.std() / max(value.mean(), 1.0))
        term = 0.4 + 0.6 * min(shading / 0.15, 1.0)
        rnd = roundness(hull)
        full = np.zeros(hsv.shape[:2], bool)
        full[y : y + bh, x : x + bw] = hull
        cx, cy = centroids[k]
        out.append(
            Candidate(full, rnd * solidity * term, rnd, solidity, shading, (float(cx) + 0.5, float(cy) + 0.5))
        )
    return sorted(out, key=lambda c: -c.score)


@dataclass(frozen=True)
class DiscSettings:
    """Knobs of :func:`ball_disc`."""

    reach_px: int = 14
    """Farthest the disc's centre may lie from the point, pixels."""


def _sample(img: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Bilinear samples of a (H, W, C) image at pixel coordinates (centres at +0.5), shape xs.shape + (C,)."""
    h, w = img.shape[:2]
    fx, fy = np.clip(xs - 0.5, 0, w - 1.001), np.clip(ys - 0.5, 0, h - 1.001)
    x0, y0 = fx.astype(int), fy.astype(int)
    ax, ay = (fx - x0)[..., None], (fy - y0)[..., None]
    return (
        img[y0, x0] * (1 - ax) * (1 - ay) + img[y0, x0 + 1] * ax * (1 - ay)
        + img[y0 + 1, x0] * (1 - ax) * ay + img[y0 + 1, x0 + 1] * ax * ay
    )  # fmt: skip


def _to_linear(bgr: np.ndarray) -> np.ndarray:
    """sRGB-decoded BGR in [0, 255], float32 (H, W, 3): light mixes linearly here, so a blurred edge's
    steepest point is where the ball half covers a pixel; in sRGB it lies towards the edge's darker
    side (inside a ball darker than its surroundings, outside one brighter)."""
    c = bgr.astype(np.float32) / 255.0
    return 255.0 * np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _edge_strength(frame_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel x and y derivatives of the frame (sRGB, lightly smoothed), each (H, W, 3) float32."""
    g = cv2.GaussianBlur(np.asarray(frame_bgr, np.float32), (0, 0), 0.7)
    return cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3) / 8.0, cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3) / 8.0


def _circle_scores(gx, gy, cxs, cys, radii, rays: int, bx=None, by=None, smooth=False) -> np.ndarray:
    """Mean over `rays` directions of the colour derivative across each circle (centres cxs, cys, radii
    broadcast together), nearest-pixel samples; where the ball's colour (derivatives bx, by) grows
    outwards (the rim of a highlight, not of the ball) it counts a fifth."""
    h, w = gx.shape[:2]
    ang = np.linspace(0, 2 * np.pi, rays, endpoint=False)
    c, s = np.cos(ang), np.sin(ang)
    px = cxs[..., None] + radii[..., None] * c
    py = cys[..., None] + radii[..., None] * s
    ix = np.clip(px.astype(int), 0, w - 1)
    iy = np.clip(py.astype(int), 0, h - 1)
    inside = (px >= 0) & (px < w) & (py >= 0) & (py < h)
    if smooth:  # bilinear samples: for the fine search
        radial = _sample(gx, px, py) * c[..., None] + _sample(gy, px, py) * s[..., None]
    else:
        radial = gx[iy, ix] * c[..., None] + gy[iy, ix] * s[..., None]
    strength = np.sqrt((radial**2).sum(-1)) * inside
    if bx is not None:
        outward = bx[iy, ix] * c + by[iy, ix] * s
        strength = np.where(outward > 0, 0.2 * strength, strength)
    return strength.sum(-1) / np.maximum(inside.sum(-1), 1)


def _inside_box(cx, cy, r, box) -> np.ndarray:
    """Whether each circle lies inside the box (x, y, w, h), half a pixel's slack."""
    x, y, w, h = box
    return (cx - r >= x - 0.5) & (cx + r <= x + w + 0.5) & (cy - r >= y - 0.5) & (cy + r <= y + h + 0.5)


def circle_search(
    frame_bgr: np.ndarray, point: tuple[float, float], r_min: float = 4.0, r_max: float = 40.0,
    reach_px: int = 14, ballness: np.ndarray | None = None, box: tuple[float, float, float, float] | None = None,
) -> tuple[float, float, float]:  # fmt: skip
    """The circle (cx, cy, r) around `point` along which the frame's colour changes most, on average
    over its circumference: a ball's outline, wherever its region leaked or fell short. Centres within
    `reach_px` of the point, the point inside the circle, and the circle inside `box` (x, y, w, h; half
    a pixel's slack) when one is given: the box a user drags holds the whole ball. Found in sRGB (every
    edge counts), its radius and centre then refined in linear light (:func:`_to_linear`)."""
    gx, gy = _edge_strength(frame_bgr)
    bx = by = None
    if ballness is not None:
        b = cv2.GaussianBlur(ballness.astype(np.float32), (0, 0), 0.7)
        bx, by = cv2.Sobel(b, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(b, cv2.CV_32F, 0, 1, ksize=3)
    radii = np.arange(r_min, r_max + 1e-9, 0.5)
    off = np.arange(-reach_px, reach_px + 1, 1.0)
    cx = point[0] + off[:, None, None] + 0.0 * off[None, :, None]
    cy = point[1] + off[None, :, None] + 0.0 * off[:, None, None]
    r = radii[None, None, :] + 0.0 * cx
    cx, cy = cx + 0.0 * r, cy + 0.0 * r
    score = _circle_scores(gx, gy, cx, cy, r, 48, bx, by)
    score[np.hypot(cx - point[0], cy - point[1]) >= 0.8 * r] = -1.0
    if box is not None:
        score[~_inside_box(cx, cy, r, box)] = -1.0
    if (score < 0).all():
        return float(point[0]), float(point[1]), float(r_min)
    i = np.unravel_index(int(np.argmax(score)), score.shape)
    best_x, best_y, br = float(cx[i]), float(cy[i]), float(r[i])
    # finer around the best
    fo = np.arange(-1.0, 1.0 + 1e-9, 0.25)
    fr = np.arange(br - 1.0, br + 1.0 + 1e-9, 0.125)
    cx = best_x + fo[:, None, None] + 0.0 * fo[None, :, None] + 0.0 * fr[None, None, :]
    cy = best_y + fo[None, :, None] + 0.0 * fo[:, None, None] + 0.0 * fr[None, None, :]
    r = fr[None, None, :] + 0.0 * cx
    gx, gy = _edge_strength(_to_linear(frame_bgr))
    score = _circle_scores(gx, gy, cx, cy, r, 96, bx, by, smooth=True)
    if box is not None:
        score[~_inside_box(cx, cy, r, box)] = -1.0
    i = np.unravel_index(int(np.argmax(score)), score.shape)
    return float(cx[i]), float(cy[i]), float(r[i])


def disc_mask(
    shape: tuple[int, int], circle: tuple[float, float, float], within: np.ndarray | None = None,
    grow_px: float = 0.0,
) -> np.ndarray:  # fmt: skip
    """The pixels (H, W) bool whose centre lies inside `circle` (x, y, radius; pixels, centres at +0.5)
    with its radius grown by `grow_px` (negative: shrunk), and inside `within` when given."""
    cx, cy, r = circle
    gy, gx = np.mgrid[0 : shape[0], 0 : shape[1]]
    disc = (gx + 0.5 - cx) ** 2 + (gy + 0.5 - cy) ** 2 < max(r + grow_px, 0.0) ** 2
    return disc & within if within is not None else disc


def ball_disc(
    frame_bgr: np.ndarray, region: np.ndarray, point: tuple[float, float], within: np.ndarray | None = None,
    settings: DiscSettings = DiscSettings(),
) -> np.ndarray | None:  # fmt: skip
    """The ball's disc, (H, W) bool (pixels whose centre lies inside it), from a region grown from
    `point`, or None when the region is empty or too thin for a disc (:func:`ball_circle`)."""
    circle = ball_circle(frame_bgr, region, point, within, settings)
    return None if circle is None else disc_mask(region.shape, circle, within)


def ball_circle(
    frame_bgr: np.ndarray, region: np.ndarray, point: tuple[float, float], within: np.ndarray | None = None,
    settings: DiscSettings = DiscSettings(),
) -> tuple[float, float, float] | None:  # fmt: skip
    """The ball's circle (x, y, radius; pixels, centres at +0.5) from a region grown from `point`, or None
    when the region is empty: the circle around the point along which the colour changes most
    (:func:`circle_search`), its radius from 0.6 to 3 times the region's own (that of the disc inscribed
    in it at the point, or of its area where it is round), a highlight's rim counting a fifth. A ball is
    round, so the disc is taken over the grown region's outline: the region is off by a pixel at a
    blurred rim, and the report's figures are measured on it."""
    h, w = region.shape
    if not region.any():
        return None
    # the disc inscribed in the region at the point: a leak's neck is narrower than the ball
    dist = cv2.distanceTransform(np.pad(region.astype(np.uint8), 1), cv2.DIST_L2, 5)[1:-1, 1:-1]
    x, y = min(max(int(point[0]), 0), w - 1), min(max(int(point[1]), 0), h - 1)
    while True:
        y0, x0 = max(y - 1, 0), max(x - 1, 0)
        window = dist[y0 : y + 2, x0 : x + 2]
        dy, dx = np.unravel_index(int(np.argmax(window)), window.shape)
        if window[dy, dx] <= dist[y, x]:
            break
        y, x = y0 + dy, x0 + dx
    r = max(float(dist[y, x]) + 0.5, 2.0)
    # the region's own size where it is round (no leak): its area's radius
    r_area = float(np.sqrt(region.sum() / np.pi))
    if r_area < 1.3 * r:
        r = r_area
    hsv = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2HSV)
    angle = hsv[..., 0][region] * (2 * np.pi / HUE_UNITS)
    hue = float(np.arctan2(np.sin(angle).mean(), np.cos(angle).mean()) * HUE_UNITS / (2 * np.pi))
    closeness = np.clip(1.0 - _hue_distance(hsv[..., 0], hue % HUE_UNITS) / 15.0, 0.0, 1.0)
    ballness = hsv[..., 1] / 255.0 * hsv[..., 2] / 255.0 * closeness
    r_lo = max(4.0, 0.6 * r)
    r_hi = min(max(3.0 * r, r_lo + 8), 0.25 * min(h, w))
    box = None
    if within is not None:
        ys, xs = np.nonzero(within)
        box = (
            float(xs.min()),
            float(ys.min()),
            float(xs.max() - xs.min() + 1),
            float(ys.max() - ys.min() + 1),
        )
        r_hi = min(r_hi, 0.5 * min(box[2], box[3]) + 0.5)
        r_lo = min(r_lo, r_hi - 1)
    return circle_search(
        frame_bgr, point, r_lo, max(r_hi, r_lo + 1), reach_px=settings.reach_px, ballness=ballness, box=box
    )
