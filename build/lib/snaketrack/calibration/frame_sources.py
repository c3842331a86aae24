"""Frames for calibration from image files, a video file or a live camera (OpenCV), as BGR uint8 arrays.

Each reader returns ``(frames, names)``: frames of shape (H, W, 3) uint8 BGR, and one name per frame for
reports. Every failure is a :class:`FrameSourceError` whose message says what to do.
"""

from __future__ import annotations

import glob
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np


class FrameSourceError(ValueError):
    """No usable frames: nothing matches, a file is unreadable, the camera does not open or deliver."""


def expand_paths(patterns: Sequence[str]) -> list[Path]:
    """Image paths from paths and glob patterns (``*``, ``?``, ``[...]``, ``**``), in the order given, each sorted."""
    paths: list[Path] = []
    for pattern in patterns:
        if any(c in pattern for c in "*?["):
            matches = sorted(glob.glob(pattern, recursive=True))
            if not matches:
                raise FrameSourceError(
                    f"no files match {pattern!r}; check the path (quote globs for the shell)"
                )
            paths += [Path(m) for m in matches]
        else:
            paths.append(Path(pattern))
    return paths


def read_images(patterns: Sequence[str]) -> tuple[list[np.ndarray], list[str]]:
    """Read image files (any format cv2.imread reads) named by paths or globs."""
    paths = expand_paths(patterns)
    if not paths:
        raise FrameSourceError("no images given; pass image paths or globs, --video PATH or --camera INDEX")
    frames = []
    for path in paths:
        if not path.is_file():
            raise FrameSourceError(f"{path}: no such file")
        frame = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if frame is None:
            raise FrameSourceError(
                f"{path}: cannot read it as an image (not an image, or a format OpenCV lacks)"
            )
        frames.append(frame)
    return frames, [str(p) for p in paths]


def read_video(path: str | Path, max_frames: int = 30, step: int = 1) -> tuple[list[np.ndarray], list[str]]:
    """Every `step`-th frame of a video file, at most `max_frames` of them."""
    path = Path(path)
    if not path.is_file():
        raise FrameSourceError(f"{path}: no such video file")
    if max_frames < 1 or step < 1:
        raise FrameSourceError(f"need max_frames >= 1 and step >= 1, got {max_frames} and {step}")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise FrameSourceError(f"{path}: OpenCV cannot open it as a video (unknown container or codec)")
        frames, names, index = [], [], 0
        while len(frames) < max_frames:
            ok, frame = cap.read()
            if not ok:
                break
            if index % step == 0:
                frames.append(frame)
                names.append(f"{path}#{index}")
            index += 1
    finally:
        cap.release()
    if not frames:
        raise FrameSourceError(f"{path}: the video has no frames OpenCV can decode")
    return frames, names


def read_camera(
    index: int,
    max_frames: int = 30,
    timeout_s: float = 10.0,
    warmup_frames: int = 5,
    open_capture: Callable[[int], cv2.VideoCapture] = cv2.VideoCapture,
    clock: Callable[[], float] = time.monotonic,
) -> tuple[list[np.ndarray], list[str]]:
    """Grab frames from a live camera (cv2.VideoCapture index), dropping the first `warmup_frames`.

    Stops after `max_frames` kept frames or `timeout_s` seconds, whichever comes first; raises
    FrameSourceError if the camera does not open or delivers no frame in that time. `open_capture` and
    `clock` are there for tests.
    """
    if max_frames < 1 or timeout_s <= 0:
        raise FrameSourceError(f"need max_frames >= 1 and timeout_s > 0, got {max_frames} and {timeout_s}")
    cap = open_capture(index)
    try:
        if not cap.isOpened():
            raise FrameSourceError(
                f"camera {index} does not open; check that it is connected, not in use, and the index "
                "(e.g. 0 for /dev/video0)"
            )
        deadline = clock() + timeout_s
        frames, names, seen = [], [], 0
        while len(frames) < max_frames and clock() < deadline:
            ok, frame = cap.read()
            if not ok or frame is None:
                time.sleep(0.005)  # a camera that fails fast must not spin a core until the deadline
                continue
            seen += 1
            if seen > warmup_frames:
                frames.append(frame)
                names.append(f"camera {index} frame {seen - 1}")
    finally:
        cap.release()
    if not frames:
        raise FrameSourceError(
            f"camera {index} delivered no frame within {timeout_s:g} s (after {warmup_frames} warm-up frames); "
            "check the camera or raise --timeout-s"
        )
    return frames, names
