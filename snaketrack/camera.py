"""What every camera source shares: the interface, its errors and the frame check.

A camera source delivers the head camera's frames as BGR uint8 arrays of shape (H, W, 3), as OpenCV does:
the robot's camera (:class:`snaketrack.deploy.camera_source.OpenCVCamera`) and the simulated one
(:class:`snaketrack.sim.backend.SimCamera`) alike. Every read has a timeout and raises
:class:`CameraError` (or its subclass :class:`CameraLost`) with what to check; the control loop turns that
into a safe stop.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class CameraError(RuntimeError):
    """The camera cannot be opened, or delivered a malformed frame."""


class CameraLost(CameraError):
    """No frame arrived within the read timeout, or the stream ended."""


class CameraSource(Protocol):
    """Anything that delivers the head camera's frames."""

    name: str
    """What the source is, for logs and recordings (e.g. "sim 640x400", "opencv /dev/video0")."""

    def read(self) -> np.ndarray:
        """The newest frame, uint8 BGR, shape (H, W, 3). Raises CameraLost / CameraError."""

    def close(self) -> None:
        """Release the device; safe to call twice."""


def check_frame(frame: object, source: str) -> np.ndarray:
    """Return `frame` if it is a uint8 (H, W, 3) array, else raise CameraError naming what is wrong."""
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[2] != 3 or frame.size == 0:
        shape = getattr(frame, "shape", None)
        raise CameraError(
            f"{source}: malformed frame {type(frame).__name__} of shape {shape}; expected (H, W, 3) BGR"
        )
    if frame.dtype != np.uint8:
        raise CameraError(f"{source}: frame dtype {frame.dtype}, expected uint8 (8-bit BGR)")
    return frame
