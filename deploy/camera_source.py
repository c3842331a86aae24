"""Camera sources behind one interface: BGR uint8 frames of shape (H, W, 3), as OpenCV delivers them.

- :class:`OpenCVCamera`: ``cv2.VideoCapture`` on a device index, a video file or a stream URL.
- The simulated robot's head camera is :class:`snaketrack.sim.backend.SimCamera`, behind the same
  :class:`~snaketrack.camera.CameraSource` interface.

Every read has a timeout and raises :class:`CameraError` (or its subclass :class:`CameraLost`) with what
to check; the control loop turns that into a safe stop. The end of a video file raises
:class:`EndOfVideo` (a :class:`CameraLost`), which the loop treats as a normal stop.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from snaketrack.camera import CameraError, CameraLost, CameraSource, check_frame

__all__ = [
    "CameraError",
    "CameraLost",
    "CameraSource",
    "EndOfVideo",
    "OpenCVCamera",
    "check_frame",
    "parse_camera_spec",
]


class EndOfVideo(CameraLost):
    """A video file used as the camera has no more frames: the run's normal end, not a fault."""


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
                raise EndOfVideo(f"{self.name}: end of the video file")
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
