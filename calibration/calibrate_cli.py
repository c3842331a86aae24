"""``snaketrack calibrate``: fit the camera's colour classifier to frames of the red target, write the file.

Frames come from image files, a video file, or a live camera (OpenCV). The target is found automatically
(the largest blob of clearly red pixels) or searched for only inside ``--roi x,y,w,h``; everything beyond
a thin ring around it is background. The command chooses the hue window, minimum saturation and minimum
value that find at least 95% of the target's inner pixels while taking at most 0.1% of the background
(pooled over the frames), with margin on every side; prints what it reached on each frame and warns on
frames that miss the bar; and refuses (exit code 2) when no bounds separate the target, naming the
colours in the way. Writes the calibration file (see ``calibration_file.py``) and an overlay PNG: green
where the classifier sees the target, magenta where it wrongly takes background, the detected target
outlined in yellow, frames without a target framed in red. Exit code 2 on bad input.

Usage::

    snaketrack calibrate 'shots/*.png' --out cam0.toml
    snaketrack calibrate --video target.mp4 --frames 40 --step 5 --out cam0.toml
    snaketrack calibrate --camera 0 --frames 30 --timeout-s 10 --camera-name "head cam" --out cam0.toml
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

from snaketrack.calibration.fit import FitError, FitResult, Roi, fit_colour_model
from snaketrack.calibration.frame_sources import FrameSourceError, read_camera, read_images, read_video
from snaketrack.calibration.overlay import contact_sheet, overlay_image
from snaketrack.calibration_file import (
    Calibration,
    CameraInfo,
    Provenance,
    now_utc,
    save_calibration,
)
from snaketrack.usage import UsageError, plain_help

MAX_OVERLAY_TILES = 16
"""Most frames drawn in the overlay: those that miss the bar or show no target first, then evenly spread."""


def overlay_picks(result: FitResult, most: int = MAX_OVERLAY_TILES) -> list[int]:
    """Indices of the frames to draw, in input order: every troubled frame (no target, a bar missed) up
    to `most`, the rest of the places taken by frames spread evenly over the set."""
    count = len(result.frames)
    troubled = [r.index for r in result.frames if not r.target_found or r.missed_bar]
    picks = set(troubled[:most])
    others = [i for i in range(count) if i not in picks]
    room = min(most - len(picks), len(others))
    if room > 0:
        picks |= {others[round(k * (len(others) - 1) / max(room - 1, 1))] for k in range(room)}
    return sorted(picks)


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


def describe_model(m) -> str:
    """The classifier's bounds in OpenCV units and in degrees / shares."""
    return (
        f"hue {m.hue_low}-{m.hue_high} ({m.hue_low * 2}-{m.hue_high * 2} deg), saturation >= "
        f"{m.min_saturation} ({m.min_saturation / 255:.2f}), value >= {m.min_value} ({m.min_value / 255:.2f})"
    )


def report(result: FitResult, names: list[str]) -> str:
    """The separation report, frame by frame, and the warnings, as printed."""
    m, s = result.model, result.separation
    width = max(len(n) for n in names)
    lines = [
        f"colour model: {describe_model(m)}",
        "per frame (target: its inner pixels found; background: taken):",
    ]
    for r in result.frames:
        if not r.target_found:
            lines.append(f"  {names[r.index]:<{width}}  no target")
            continue
        found = "   n/a" if r.found != r.found else f"{r.found:6.1%}"
        lines.append(
            f"  {names[r.index]:<{width}}  target {found} of {r.inner_pixels:5d}   "
            f"background {r.taken:6.3%} of {r.background_pixels}"
        )
    lines += [
        f"target found in {s.frames_used} of {s.frames_total} frames",
        f"target pixels found:         {s.target_found:7.2%} of {s.target_pixels} "
        f"(worst frame {s.worst_frame_target_found:.2%})",
        f"background wrongly taken:    {s.background_taken:7.3%} of {s.background_pixels} "
        f"(worst frame {s.worst_frame_background_taken:.3%})",
    ]
    frame_warnings = [f"  {names[r.index]}: {w}" for r in result.frames for w in r.warnings]
    set_warnings = [f"  {w}" for w in result.warnings]
    if frame_warnings or set_warnings:
        lines.append("warnings:")
        lines += frame_warnings + set_warnings
    return "\n".join(lines)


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
    frames, names, camera_name, device, sources = load_frames(cfg)
    sizes = sorted({f.shape[:2] for f in frames})
    if len(sizes) > 1:
        raise UsageError(
            f"the frames have different sizes {[f'{w}x{h}' for h, w in sizes]}; a calibration belongs to one "
            "camera at one resolution: calibrate each separately"
        )
    height, width = sizes[0]
    try:
        result = fit_colour_model(frames, None if roi is None else [roi] * len(frames), names=names)
    except ValueError as err:
        if isinstance(err, FitError):
            raise
        raise UsageError(f"--roi: {err}") from None
    cal = Calibration(
        colour_model=result.model,
        camera=CameraInfo(camera_name, cfg.camera_device or device, int(width), int(height)),
        made=Provenance(utc=now_utc(), frame_count=len(frames), sources=tuple(sources), roi=roi),
        separation=result.separation,
    )
    save_calibration(cal, out, overwrite=cfg.overwrite)
    tiles = [overlay_image(frames[i], result.detections[i], result.model) for i in overlay_picks(result)]
    overlay.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(overlay), contact_sheet(tiles)):
        raise OSError(f"{overlay}: could not write the overlay image")
    return result, cal, names


def main(argv: list[str] | None = None) -> int:
    cfg = tyro.cli(CalibrateConfig, args=argv, description=plain_help(__doc__))
    try:
        result, cal, names = calibrate(cfg)
    except (UsageError, FrameSourceError, FitError, FileExistsError) as err:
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
    print(f"wrote {cfg.out} and {overlay_path(cfg)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
