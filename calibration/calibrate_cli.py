"""``snaketrack calibrate``: fit the camera's colour classifier to frames of the red ball.

Frames come from image files, a video file, or a live camera (OpenCV). Say where the ball is with
``--masks DIR`` (a mask image per frame: ``DIR/<frame>_mask.png``; ``--masks beside`` for masks next
to the frames) or ``--labels FILE`` (CSV ``frame,x,y``: a point on the ball, or ``frame,x,y,w,h``: a
box around it; or TOML ``["a.jpg"] point = [x, y]`` or ``box = [x, y, w, h]``): from a point or a box
the tool grows the ball's region. The figures are then measured against your labels. Without labels
the tool takes the most ball-like red blob (round, solid, shaded) in each frame, leaves out a frame
where two blobs are nearly as ball-like, and says that its figures are measured against its own
detection, which the overlay shows. Everything beyond a thin ring around the ball is background.

The command fits an HSV box (hue window, minimum saturation, minimum value) to the ball's pixels and,
if the box misses the bar (at least 95% of the ball's inner pixels, at most 0.1% of the background,
pooled over the frames), a colour lookup table; each is also checked on frames held back from its
fit (cross-validation). It keeps the box when the box meets the bar on both, else the table when it
does, and says which and why. When neither does, it refuses, naming the frames, their figures and
the colours in the way, unless ``--accept-below-bar``. Writes the calibration file (see
``calibration_file.py``) and the overlay PNG, 16 frames a page (``<stem>_overlay.png``,
``<stem>_overlay_2.png``, ...): every frame, named; green where the classifier takes the ball,
magenta where it wrongly takes background; the ball outlined in yellow where the tool found it, in
cyan where you labelled it; frames without a target framed in red, ambiguous ones in orange.

Usage::

    snaketrack calibrate 'shots/*.jpg' --labels shots/ball.csv --out cam0.toml
    snaketrack calibrate 'shots/*.jpg' --masks beside --out cam0.toml
    snaketrack calibrate --video target.mp4 --frames 40 --step 5 --out cam0.toml
    snaketrack calibrate --camera 0 --frames 30 --camera-name "head cam" --out cam0.toml

Exit codes: 0 the file and the overlay are written; 2 bad input, or no classifier meets the bar (not
written unless --accept-below-bar), or an output file exists (pass --overwrite).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
import tyro

from snaketrack.calibration.fit import TABLE, FitError, FitResult, Roi, fit_colour_model
from snaketrack.calibration.frame_sources import FrameSourceError, read_camera, read_images, read_video
from snaketrack.calibration.labels import Label, LabelError, match_labels, read_labels_file, read_mask_folder
from snaketrack.calibration.overlay import TILES_PER_PAGE, page_paths, pages
from snaketrack.calibration_file import (
    Calibration,
    CameraInfo,
    Provenance,
    now_utc,
    save_calibration,
)
from snaketrack.colour_model import ColourLut
from snaketrack.usage import UsageError, wrapped_help


@dataclass(frozen=True)
class CalibrateConfig:
    """Calibrate the colour model for the red target. Give exactly one source: images, --video or --camera."""

    images: Annotated[tuple[str, ...], tyro.conf.Positional] = ()
    """Image files or glob patterns (quote globs to let this command expand them)."""
    video: str | None = None
    """A video file to take frames from."""
    camera: int | None = None
    """A live camera's OpenCV index (0 for /dev/video0)."""
    frames: int = 30
    """Most frames to take from the video or the camera."""
    step: int = 1
    """Take every step-th frame of the video."""
    timeout_s: float = 10.0
    """Seconds to wait for the camera's frames."""
    warmup_frames: int = 5
    """Camera frames dropped first, while exposure settles."""
    masks: str | None = None
    """Folder of mask images, one per frame (<frame>_mask.png or <frame>.png, ball brighter than 127), or
    'beside' for masks next to the frames. The figures are then measured against them."""
    labels: str | None = None
    """Labels file: CSV 'frame,x,y' (a point on the ball) or 'frame,x,y,w,h' (a box around it), or TOML
    '["a.jpg"] point = [x, y]' or 'box = [x, y, w, h]'. The figures are then measured against them."""
    accept_below_bar: bool = False
    """Write the closer classifier even when none meets the bar (the report and file say so)."""
    roi: str | None = None
    """Region holding the target in every frame, 'x,y,w,h' in pixels from the top left."""
    out: str = "calibration.toml"
    """Calibration file to write."""
    overlay: str | None = None
    """Overlay PNG to write (default: next to --out, named <stem>_overlay.png)."""
    overwrite: bool = False
    """Replace existing output files (otherwise the command refuses)."""
    camera_name: str | None = None
    """Name of the camera to record in the file (default: from the source)."""
    camera_device: str | None = None
    """Device to record in the file, e.g. /dev/video0 for pictures taken with it (default: from the source)."""


def parse_roi(text: str) -> Roi:
    """'x,y,w,h' (pixels) -> (x, y, w, h)."""
    try:
        x, y, w, h = (int(v) for v in text.split(","))
    except ValueError:
        raise UsageError(
            f"--roi {text!r}: expected four whole numbers x,y,w,h, e.g. --roi 40,20,60,50"
        ) from None
    if x < 0 or y < 0 or w <= 0 or h <= 0:
        raise UsageError(f"--roi {text!r}: x and y must be >= 0, w and h > 0")
    return (x, y, w, h)


def overlay_path(cfg: CalibrateConfig) -> Path:
    out = Path(cfg.out)
    return Path(cfg.overlay) if cfg.overlay else out.with_name(f"{out.stem}_overlay.png")


def load_frames(cfg: CalibrateConfig) -> tuple[list[np.ndarray], list[str], str, str, list[str]]:
    """(frames, per-frame names, camera name, device, sources) from the one source in `cfg`."""
    given = [bool(cfg.images), cfg.video is not None, cfg.camera is not None]
    if sum(given) != 1:
        raise UsageError("give exactly one source: image paths/globs, --video PATH or --camera INDEX")
    if cfg.images:
        frames, names = read_images(cfg.images)
        keep = [i for i, n in enumerate(names) if not is_mask_of_another(n, names)]
        frames, names = [frames[i] for i in keep], [names[i] for i in keep]
        return frames, names, cfg.camera_name or "images", "images", list(cfg.images)
    if cfg.video is not None:
        frames, names = read_video(cfg.video, cfg.frames, cfg.step)
        return frames, names, cfg.camera_name or Path(cfg.video).name, f"video:{cfg.video}", [cfg.video]
    frames, names = read_camera(cfg.camera, cfg.frames, cfg.timeout_s, cfg.warmup_frames)
    return (
        frames,
        names,
        cfg.camera_name or f"camera {cfg.camera}",
        f"cv2:{cfg.camera}",
        [f"cv2:{cfg.camera}"],
    )


def is_mask_of_another(name: str, names: list[str]) -> bool:
    """Whether image `name` is the mask of another frame given (a.jpg's a_mask.png): a glob such as
    'shots/*' matches both when the masks lie beside the frames."""
    p = Path(name)
    if not p.stem.endswith("_mask"):
        return False
    base = p.stem[: -len("_mask")]
    return any(Path(n).parent == p.parent and Path(n).stem == base for n in names if n != name)


def read_labels(cfg: CalibrateConfig, names: list[str]) -> tuple[list[Label | None] | None, str | None]:
    """(per-frame labels or None, where they came from) from --masks and --labels."""
    if cfg.masks is not None and cfg.labels is not None:
        raise UsageError("give --masks or --labels, not both")
    if cfg.masks is None and cfg.labels is None:
        return None, None
    if not cfg.images:
        raise UsageError(
            "--masks and --labels name frames by file: give image files, not --video or --camera"
        )
    if cfg.masks is not None:
        found = read_mask_folder(cfg.masks, names)
        if not found:
            raise LabelError(
                f"--masks {cfg.masks}: no mask for any of the {len(names)} frames; name them <frame>_mask.png "
                f"(e.g. {Path(names[0]).stem}_mask.png)"
            )
        return [found.get(n) for n in names], f"masks:{cfg.masks}"
    return match_labels(read_labels_file(cfg.labels), names, "--labels"), f"labels:{cfg.labels}"


def describe_model(m) -> str:
    """The classifier's bounds in OpenCV units and in degrees / shares (a colour table: its gate)."""
    if isinstance(m, ColourLut):
        return (
            f"colour table of {m.cells} HSV cells ({m.sv_step} units of saturation and value each) inside "
            + describe_model(m.gate)
        )
    return (
        f"hue {m.hue_low}-{m.hue_high} ({m.hue_low * 2}-{m.hue_high * 2} deg), saturation >= "
        f"{m.min_saturation} ({m.min_saturation / 255:.2f}), value >= {m.min_value} ({m.min_value / 255:.2f})"
    )


AGAINST = {
    "labels": "your labels",
    "detection": "the tool's own detection of the ball, not the truth: check the overlay, or give --labels/--masks",
    "labels and detection": "your labels where given, else the tool's own detection (check the overlay)",
}


def report(result: FitResult, names: list[str]) -> str:
    """The separation report, frame by frame, and the warnings, as printed."""
    m, s = result.model, result.separation
    width = max(len(n) for n in names)
    lines = [
        f"colour model: {describe_model(m)}",
        f"chosen: {'colour table' if result.choice.kind == TABLE else 'HSV box'} ({result.choice.reason})",
        f"figures measured against {AGAINST[s.measured_against]}",
        "per frame (target: its inner pixels found; background: taken; held back: by the fit without it):",
    ]
    for r in result.frames:
        det = result.detections[r.index]
        source = "" if det is None else f"  [{det.source}]"
        if det is not None and det.source == "detection":  # which blob it took: the overlay outlines it
            source = f"  [detection at ({det.centroid[0]:.0f}, {det.centroid[1]:.0f})]"
        if not r.target_found:
            lines.append(f"  {names[r.index]:<{width}}  {'ambiguous' if det is not None else 'no target'}")
            continue
        found = "   n/a" if r.found != r.found else f"{r.found:6.1%}"
        held = (
            ""
            if r.held_out_found != r.held_out_found
            else (f"   held back {r.held_out_found:6.1%} / {r.held_out_taken:6.3%}")
        )
        lines.append(
            f"  {names[r.index]:<{width}}  target {found} of {r.inner_pixels:5d}   "
            f"background {r.taken:6.3%} of {r.background_pixels}{held}{source}"
        )
    lines += [
        f"target found in {s.frames_used} of {s.frames_total} frames",
        f"target pixels found:         {s.target_found:7.2%} of {s.target_pixels} "
        f"(worst frame {s.worst_frame_target_found:.2%})",
        f"background wrongly taken:    {s.background_taken:7.3%} of {s.background_pixels} "
        f"(worst frame {s.worst_frame_background_taken:.3%})",
    ]
    if s.disc_band_low == s.disc_band_low:  # not NaN: some figures are measured on discs fitted to labels
        lines.append(
            f"  on the ball's discs fitted to the points or boxes; with every disc half a pixel smaller or "
            f"larger: {s.disc_band_low:.2%} to {s.disc_band_high:.2%} (masks measure it exactly)"
        )
    if s.held_out_frames:
        lines.append(
            f"held back (cross-validation, {s.held_out_frames} frames): target {s.held_out_target_found:.2%}, "
            f"background {s.held_out_background_taken:.3%}"
        )
    if not result.meets_bar:
        lines.append("BELOW THE BAR: written only because of --accept-below-bar")
    frame_warnings = [f"  {names[r.index]}: {w}" for r in result.frames for w in r.warnings]
    set_warnings = [f"  {w}" for w in result.warnings]
    if frame_warnings or set_warnings:
        lines.append("warnings:")
        lines += frame_warnings + set_warnings
    return "\n".join(lines)


def captions(result: FitResult, names: list[str]) -> list[str]:
    """Each frame's overlay caption: its file name, then its figures or why it was left out."""
    out = []
    for r in result.frames:
        det = result.detections[r.index]
        text = Path(names[r.index]).name
        if not r.target_found:
            text += "\nambiguous: label it" if det is not None else "\nno target"
        else:
            found = "n/a" if r.found != r.found else f"{r.found:.1%}"
            text += f"\n{det.source}: ball {found}, bg {r.taken:.2%}"
        out.append(text)
    return out


def check_writable(path: Path, flag: str) -> None:
    """Raise UsageError unless `path` could be created: its nearest existing folder must be a writable one."""
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if path.is_dir() or not parent.is_dir() or not os.access(parent, os.W_OK):
        raise UsageError(
            f"{flag} {path}: cannot write there ({parent} is not a writable folder); choose another path"
        )


def calibrate(cfg: CalibrateConfig) -> tuple[FitResult, Calibration, list[str]]:
    """Load the frames, fit, write the calibration file and the overlay. Returns what was written."""
    out, overlay = Path(cfg.out), overlay_path(cfg)
    for path, flag in ((out, "--out"), (overlay, "--overlay")):  # refuse before any work is done
        check_writable(path, flag)
        if path.exists():
            if not cfg.overwrite:
                raise FileExistsError(
                    f"{path} already exists; not overwriting it. Pass --overwrite to replace it"
                )
            print(f"--overwrite: replacing the existing {path}")
    roi = parse_roi(cfg.roi) if cfg.roi else None
    if (cfg.masks is not None or cfg.labels is not None) and not cfg.images:
        raise UsageError(
            "--masks and --labels name frames by file: give image files, not --video or --camera"
        )
    frames, names, camera_name, device, sources = load_frames(cfg)
    labels, label_source = read_labels(cfg, names)
    sizes = sorted({f.shape[:2] for f in frames})
    if len(sizes) > 1:
        raise UsageError(
            f"the frames have different sizes {[f'{w}x{h}' for h, w in sizes]}; a calibration belongs to one "
            "camera at one resolution: calibrate each separately"
        )
    height, width = sizes[0]
    try:
        result = fit_colour_model(
            frames, None if roi is None else [roi] * len(frames), names=names, labels=labels,
            accept_below_bar=cfg.accept_below_bar,
        )  # fmt: skip
    except ValueError as err:
        if isinstance(err, FitError | LabelError):
            raise
        raise UsageError(f"--roi: {err}") from None
    cal = Calibration(
        colour_model=result.model,
        camera=CameraInfo(camera_name, cfg.camera_device or device, int(width), int(height)),
        made=Provenance(
            utc=now_utc(), frame_count=len(frames), sources=tuple(sources), roi=roi, labels=label_source
        ),
        separation=result.separation,
        choice=result.choice,
    )
    save_calibration(cal, out, overwrite=cfg.overwrite)
    sheets = pages(frames, result.detections, result.model, captions(result, names))
    overlay.parent.mkdir(parents=True, exist_ok=True)
    for path, sheet in zip(page_paths(str(overlay), len(sheets)), sheets, strict=True):
        if not cv2.imwrite(path, sheet):
            raise OSError(f"{path}: could not write the overlay image")
    return result, cal, names


def main(argv: list[str] | None = None) -> int:
    cfg = tyro.cli(CalibrateConfig, args=argv, description=wrapped_help(__doc__))
    try:
        result, cal, names = calibrate(cfg)
    except (UsageError, FrameSourceError, FitError, LabelError, FileExistsError) as err:
        print(f"snaketrack calibrate: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a write that failed after the checks (disk full, permissions changed)
        print(f"snaketrack calibrate: error: cannot write {err.filename or cfg.out}: {err.strerror or err}",
              file=sys.stderr)  # fmt: skip
        return 2
    print(
        f"calibrated camera {cal.camera.name!r} ({cal.camera.width}x{cal.camera.height}) from {len(names)} frames"
    )
    print(report(result, names))
    sheets = -(-len(result.frames) // TILES_PER_PAGE)
    more = (
        f" (and {sheets - 1} more pages: {page_paths(str(overlay_path(cfg)), sheets)[-1]})"
        if sheets > 1
        else ""
    )
    print(f"wrote {cfg.out} and {overlay_path(cfg)}{more}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
