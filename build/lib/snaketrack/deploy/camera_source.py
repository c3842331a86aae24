"""Camera sources behind one interface: BGR uint8 frames of shape (H, W, 3), as OpenCV delivers them.

- :class:`OpenCVCamera`: ``cv2.VideoCapture`` on a device index, a video file or a stream URL.
- :class:`SimCamera`: the MuJoCo head camera of the simulated robot, rendered at a real camera's resolution
  (default 640 x 400, 16:10 like the policy's 32 x 20 grid) so that the deploy path runs the same area
  resize and colour extraction as on the robot.

Every read has a timeout and raises :class:`CameraError` (or its subclass :class:`CameraLost`) with what
to check; the control loop turns that into a safe stop.
"""

from __future__ import annotations

import threading
import time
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


def parse_camera_spec(spec: str) -> int | str:
    """ "0" -> device index 0; anything else (a path or URL) is passed to OpenCV as is."""
    return int(spec) if spec.strip().isdigit() else spec


class OpenCVCamera:
    """A camera, video file or stream through ``cv2.VideoCapture``.

    Args:
        source: device index (0 = /dev/video0), a video file path, or a stream URL (rtsp://, http://).
        width, height: requested resolution (px); None keeps the device's. Devices may ignore it: the
            delivered size is in :attr:`frame_size` after the first read.
        fps: requested frame rate (Hz); None keeps the device's.
        read_timeout_s: longest wait for one frame (s); a grab thread keeps only the newest frame, so a
            read never returns a frame older than the last one delivered.
        open_timeout_s: longest wait for the device to open (s).
    """

    def __init__(
        self,
        source: int | str,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
        read_timeout_s: float = 0.5,
        open_timeout_s: float = 5.0,
    ):
        import cv2

        self.source = source
        self.name = f"opencv {source}"
        self.read_timeout_s = read_timeout_s
        params: list[int] = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(open_timeout_s * 1000)]
        params += [cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(read_timeout_s * 1000)]
        self._cap = cv2.VideoCapture(source, cv2.CAP_ANY, params)
        if not self._cap.isOpened():
            what = (
                f"device {source} (is it plugged in? ls /dev/video*)"
                if isinstance(source, int)
                else f"{source!r}"
            )
            raise CameraError(
                f"cannot open camera {what}; check the path/URL and that no other program holds it"
            )
        if width is not None:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        if height is not None:
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        if fps is not None:
            self._cap.set(cv2.CAP_PROP_FPS, fps)
        self._is_file = isinstance(source, str) and "://" not in source
        self._cond = threading.Condition()
        self._frame: np.ndarray | None = None
        self._seq = 0
        self._read_seq = 0
        self._ended = False
        self._closed = False
        self._thread: threading.Thread | None = None
        self.frame_size: tuple[int, int] | None = None
        """(width, height) of the delivered frames, known after the first read."""
        if not self._is_file:
            self._thread = threading.Thread(target=self._grab_loop, name="camera-grab", daemon=True)
            self._thread.start()

    def _grab_loop(self) -> None:
        while not self._closed:
            ok, frame = self._cap.read()
            with self._cond:
                if not ok:
                    self._ended = True
                    self._cond.notify_all()
                    return
                self._frame, self._seq = frame, self._seq + 1
                self._cond.notify_all()

    def read(self) -> np.ndarray:
        """The next frame (a file: the next frame in order; a device: the newest one not yet read)."""
        if self._closed:
            raise CameraError(f"{self.name}: read after close()")
        if self._is_file:
            ok, frame = self._cap.read()
            if not ok:
                raise CameraLost(f"{self.name}: no more frames (end of the video file)")
        else:
            deadline = time.monotonic() + self.read_timeout_s
            with self._cond:
                while self._seq == self._read_seq and not self._ended:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0 or not self._cond.wait(remaining):
                        break
                if self._seq == self._read_seq:
                    why = (
                        "the stream ended" if self._ended else f"no new frame within {self.read_timeout_s} s"
                    )
                    raise CameraLost(f"{self.name}: {why}; check the cable/stream")
                frame, self._read_seq = self._frame, self._seq
        frame = check_frame(frame, self.name)
        self.frame_size = (frame.shape[1], frame.shape[0])
        return frame

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._thread is not None:
            self._thread.join(timeout=self.read_timeout_s + 0.5)
        self._cap.release()

    def __enter__(self) -> OpenCVCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SimCamera:
    """The simulated robot's head camera, rendered offscreen by MuJoCo.

    Args:
        backend: a :class:`snaketrack.deploy.sim_backend.SimBackend` (its model, data and lock).
        width, height: frame size (px); keep 16:10 so square pixels map onto the 32 x 20 grid.
    """

    def __init__(self, backend, width: int = 640, height: int = 400):
        from snaketrack.train.camera import RenderedCamera

        self.backend = backend
        self.name = f"sim {width}x{height}"
        with backend.lock:
            self._camera = RenderedCamera(backend.robot.model, width, height)
        self._closed = False

    def read(self) -> np.ndarray:
        if self._closed:
            raise CameraError(f"{self.name}: read after close()")
        with self.backend.lock:
            frame = self._camera.frame(self.backend.robot.data)
        return check_frame(frame, self.name)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._camera.close()
