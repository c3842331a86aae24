"""The photographic calibration set (``data/photo/``, made by ``make_photo_set.py``) and its scene-by-scene
evaluation: calibrate on some frames of a scene as a user does, test on the others against the truth.

Each scene's even frames (f0, f2, ...) are the calibration frames, its odd frames the test frames. The
tool calibrates on the calibration frames with the true masks as ``--masks`` labels, with a point per
frame (the true mask's centre moved by (2, -1) pixels, as a click lands) as ``--labels``, or without
labels; it accepts (a classifier within the bar against its labels and on its held-back frames) or
refuses. The truth then scores what it wrote on the test frames. Beside it, the best single HSV box chosen
with the test frames' own true masks: the most any box can do on them.

Run as a script for the table in docs/calibration.md::

    .venv/bin/python tests/calibration/photo_set.py
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from calibration_scenes import grow, shrink  # noqa: E402

from snaketrack.calibration.bounds_search import pooled_histograms, score_candidates  # noqa: E402
from snaketrack.calibration.errors import FitError  # noqa: E402
from snaketrack.calibration.fit import FitResult, FitSettings, fit_colour_model  # noqa: E402
from snaketrack.calibration.labels import Label  # noqa: E402
from snaketrack.colour_model import hsv_of, mask_of_hsv  # noqa: E402

PHOTO = Path(__file__).resolve().parent / "data" / "photo"
BAR = (0.95, 0.001)
"""(least share of the ball's inner pixels found, most share of the background taken)."""
CLICK_OFFSET = (2.0, -1.0)
"""Where a point label lands from the ball's centre (x, y), pixels."""


@dataclass(frozen=True)
class Frame:
    name: str
    bgr: np.ndarray
    """(H, W, 3) uint8, as the JPEG file decodes."""
    mask: np.ndarray
    """True ball pixels (centre on the disc), (H, W) bool."""


@functools.cache
def scenes() -> dict[str, tuple[Frame, ...]]:
    """Scene name -> its frames in order (f0, f1, ...)."""
    out = {}
    for folder in sorted(p for p in PHOTO.iterdir() if p.is_dir()):
        frames = []
        for path in sorted(folder.glob("f*.jpg"), key=lambda p: int(p.stem[1:])):
            mask = cv2.imread(str(path.with_name(f"{path.stem}_mask.png")), cv2.IMREAD_GRAYSCALE) > 127
            frames.append(Frame(f"{folder.name}/{path.name}", cv2.imread(str(path), cv2.IMREAD_COLOR), mask))
        out[folder.name] = tuple(frames)
    return out


def split(frames):
    """(calibration frames, test frames): even and odd."""
    return frames[0::2], frames[1::2]


def truth_scores(masks, frames) -> tuple[float, float]:
    """(pooled share of true inner pixels taken, pooled share of true background taken) of classifier
    masks (H, W), one per frame."""
    found = inner = taken = background = 0
    for m, f in zip(masks, frames, strict=True):
        m = m.astype(bool)
        core, clear = shrink(f.mask, 1), ~grow(f.mask, 2)
        found, inner = found + int(m[core].sum()), inner + int(core.sum())
        taken, background = taken + int(m[clear].sum()), background + int(clear.sum())
    return found / max(inner, 1), taken / max(background, 1)


def meets(scores) -> bool:
    return scores[0] >= BAR[0] and scores[1] <= BAR[1]


def point_label(f: Frame) -> Label:
    ys, xs = np.nonzero(f.mask)
    return Label(
        f"{f.name} point", point=(xs.mean() + 0.5 + CLICK_OFFSET[0], ys.mean() + 0.5 + CLICK_OFFSET[1])
    )


def box_label(f: Frame, margin: int = 4) -> Label:
    """The true mask's bounding box widened by `margin` pixels each side (inside the frame), as a user
    drags a box around the ball."""
    ys, xs = np.nonzero(f.mask)
    h, w = f.mask.shape
    x0, y0 = max(int(xs.min()) - margin, 0), max(int(ys.min()) - margin, 0)
    x1, y1 = min(int(xs.max()) + margin + 1, w), min(int(ys.max()) + margin + 1, h)
    return Label(f"{f.name} box", box=(x0, y0, x1 - x0, y1 - y0))


def labels_for(mode: str, frames) -> list[Label | None] | None:
    if mode == "masks":
        return [Label(f"{f.name} mask", mask=f.mask) for f in frames]
    if mode == "points":
        return [point_label(f) for f in frames]
    if mode == "boxes":
        return [box_label(f) for f in frames]
    return None


@dataclass(frozen=True)
class SceneResult:
    scene: str
    mode: str
    accepted: bool
    refusal: str
    """The refusal's first words, when refused."""
    kind: str
    """Classifier kind written (or that --accept-below-bar would write)."""
    reported: tuple[float, float]
    """The tool's figures on the calibration frames (against its labels or detection)."""
    reported_held: tuple[float, float]
    """The tool's cross-validation figures."""
    true_calibration: tuple[float, float]
    """Truth on the calibration frames."""
    true_test: tuple[float, float]
    """Truth on the test frames."""
    reported_band: tuple[float, float] = (float("nan"), float("nan"))
    """The tool's found share with every fitted disc half a pixel smaller or larger (NaN with masks)."""
    disc_warned: tuple[str, ...] = ()
    """Calibration frames warned about for a disc that disagrees with the region grown from the label."""

    @property
    def separated(self) -> bool:
        return self.accepted and meets(self.true_test)


DEFAULT = FitSettings()


def evaluate(scene: str, mode: str, settings: FitSettings = DEFAULT) -> SceneResult:
    cal, test = split(scenes()[scene])
    kw = dict(names=[f.name for f in cal], labels=labels_for(mode, cal), settings=settings)
    accepted, refusal = True, ""
    try:
        result: FitResult = fit_colour_model([f.bgr for f in cal], **kw)
    except FitError as err:
        accepted, refusal = False, str(err)[:60]
        try:
            result = fit_colour_model([f.bgr for f in cal], accept_below_bar=True, **kw)
        except FitError:
            nan = (float("nan"),) * 2
            return SceneResult(scene, mode, False, refusal, "none", nan, nan, nan, nan)
    sep = result.separation
    masks_cal = [mask_of_hsv(hsv_of(f.bgr), result.model) for f in cal]
    masks_test = [mask_of_hsv(hsv_of(f.bgr), result.model) for f in test]
    return SceneResult(
        scene, mode, accepted and result.meets_bar, refusal, result.choice.kind,
        (sep.target_found, sep.background_taken), (sep.held_out_target_found, sep.held_out_background_taken),
        truth_scores(masks_cal, cal), truth_scores(masks_test, test),
        (sep.disc_band_low, sep.disc_band_high),
        tuple(cal[r.index].name for r in result.frames if any("disc fitted" in w for w in r.warnings)),
    )  # fmt: skip


def best_box_separates(frames) -> tuple[bool, float]:
    """(whether some HSV box meets the bar on these frames' true masks, the most of the ball any box
    finds within the background budget). Every box of the search's grid (hue window within 30 units of
    the ball's hue, saturation and value bounds in steps of 4) is scored at once."""
    hsvs = [hsv_of(f.bgr) for f in frames]
    target = np.concatenate([h[shrink(f.mask, 1)] for h, f in zip(hsvs, frames, strict=True)])
    background = np.concatenate([h[~grow(f.mask, 2)] for h, f in zip(hsvs, frames, strict=True)])
    c = score_candidates(pooled_histograms(target, background), 30)
    within = c.taken <= BAR[1] * c.background_total
    best = float((c.found / c.target_total)[within].max()) if within.any() else 0.0
    return best >= BAR[0], best


def table(modes=("masks", "points", "none")) -> str:
    lines = [
        "| scene | best box (test truth) | " + " | ".join(f"tool, {m}: model, reported / true (calibration), "
                                                          f"held back, test truth" for m in modes) + " |",
        "|---|---|" + "---|" * len(modes),
    ]  # fmt: skip
    counts = {m: 0 for m in modes}
    wrong_accepts = {m: 0 for m in modes}
    box_count = 0
    for scene in scenes():
        ok, best = best_box_separates(split(scenes()[scene])[1])
        box_count += ok
        cells = [f"{'yes' if ok else 'no'} ({best:.1%})"]
        for m in modes:
            r = evaluate(scene, m)
            counts[m] += r.separated
            wrong_accepts[m] += r.accepted and not meets(r.true_test)
            verdict = "accepted" if r.accepted else "refused"
            mark = "**separated**" if r.separated else ("MISSES" if r.accepted else "")
            cells.append(
                f"{verdict} {r.kind}: {r.reported[0]:.1%}/{r.reported[1]:.3%} vs {r.true_calibration[0]:.1%}/"
                f"{r.true_calibration[1]:.3%}; {r.reported_held[0]:.1%}/{r.reported_held[1]:.3%}; "
                f"{r.true_test[0]:.1%}/{r.true_test[1]:.3%} {mark}"
            )
        lines.append(f"| {scene} | " + " | ".join(cells) + " |")
    lines.append(
        f"| separated | {box_count} of {len(scenes())} | "
        + " | ".join(
            f"{counts[m]} of {len(scenes())} (accepted but missing on test: {wrong_accepts[m]})"
            for m in modes
        )
        + " |"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    print(table(tuple(sys.argv[1:]) or ("masks", "points", "none")))
