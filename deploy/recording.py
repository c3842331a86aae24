"""rerun traces of the deploy loop: one ``.rrd`` file per run, with its blueprint stored inside.

Entities (timelines ``tick`` (sequence) and ``time`` (duration since the loop started)):

================================  ======================================================================
/run/info, /run/summary           static JSON text: what ran (controller, bus, camera, track, ...), result
/camera/image                     the head camera, downscaled to 80 x 50 and JPEG-compressed (every tick)
/perception/red_row               the 32 red intensities as a 1 x 32 image
/policy/obs, /policy/action       observation (49) and controller output (8, rad)
/joints/commanded, /joints/...    commanded (after the safety filter) vs measured angles (rad), velocity
/loop/*                           compute (frame to CAN frames out) and its parts: preprocessing, inference,
                                  bus (feedback exchange and send), logging hand-off; the reply wait and the
                                  whole tick (ms); lateness (ms),
                                  overrun flag, items waiting for the writer thread, phase (0 ramp, 1 run,
                                  2 stop)
/faults                           TextLog: every fault and the stop reason
/world/*, /sim/*                  simulated robot only: body line strip, target, paths; distance (m),
                                  bearing error (deg), running ATE
================================  ======================================================================

Cost: the loop only hands each tick to :meth:`Recorder.log_tick`, which copies the tick's values into a
queue (tens of microseconds); a writer thread does the work (image resize and JPEG, the 3D scene, rerun
calls) in the time the loop sleeps until its next deadline, so logging neither delays a command nor adds
to a tick's compute. Scalars are buffered and sent with ``send_columns`` every ``batch_ticks`` ticks (about
1 us a row instead of 40 us a call). The first log happens in :meth:`Recorder.__init__`, before the loop.
A fault is written and flushed to disk in order with the ticks before it; :meth:`Recorder.close` waits
(with a timeout) until the writer has sent everything queued. A run that is killed keeps everything up to
the last flush (every ``batch_ticks`` ticks).
"""

from __future__ import annotations

import datetime
import json
import logging
import queue
import re
import threading
from pathlib import Path

import numpy as np

SCALAR_ENTITIES = (
    "/policy/obs", "/policy/action", "/joints/commanded", "/joints/measured", "/joints/velocity",
    "/loop/compute_ms", "/loop/preprocess_ms", "/loop/inference_ms", "/loop/bus_ms", "/loop/log_ms",
    "/loop/reply_wait_ms", "/loop/tick_ms",
    "/loop/late_ms", "/loop/overrun", "/loop/log_queue", "/loop/phase", "/sim/distance", "/sim/bearing_deg", "/sim/ate",
)  # fmt: skip
"""Every per-tick scalar entity the recorder may write."""

APPLICATION_ID = "snaketrack_deploy"

log = logging.getLogger(__name__)


def default_recording_path(
    controller: str, bus: str, track: str | None, logs_dir: str | Path = "logs"
) -> Path:
    """logs/deploy_<bus>_<track>_<controller>_<UTC time>.rrd, e.g. logs/deploy_sim_random_gait_equation_20261213T120000.rrd."""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%S")
    parts = ["deploy", bus] + ([track] if track else []) + [controller]
    name = "_".join(re.sub(r"[^A-Za-z0-9.-]+", "-", p) for p in parts)
    return Path(logs_dir) / f"{name}_{stamp}.rrd"


def blueprint(simulated: bool):
    """The views: camera and row, joints, policy, timing, faults; the 3D scene and tracking when simulated."""
    import rerun.blueprint as rrb

    left = [
        rrb.Spatial2DView(name="camera", origin="/camera"),
        rrb.Spatial2DView(name="red row", origin="/perception"),
    ]
    if simulated:
        left.insert(0, rrb.Spatial3DView(name="world", origin="/world"))
    right = [
        rrb.TimeSeriesView(
            name="joints commanded vs measured (rad)",
            origin="/joints",
            contents=["/joints/commanded", "/joints/measured"],
        ),
        rrb.TimeSeriesView(name="action (rad)", origin="/policy/action"),
        rrb.TimeSeriesView(name="loop timing (ms)", origin="/loop", contents=["/loop/*_ms"]),
    ]
    if simulated:
        right.append(rrb.TimeSeriesView(name="tracking", origin="/sim"))
    right.append(rrb.TextLogView(name="faults", origin="/faults"))
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(*left), rrb.Vertical(*right), column_shares=[2, 3]),
                         collapse_panels=True)  # fmt: skip


PATH_CHUNK = 20
"""Ticks of head and target path sent as one line-strip piece."""


class Recorder:
    """Writes one run to ``path``. ``info``: JSON-able description of the run (stored as /run/info)."""

    def __init__(
        self,
        path: str | Path,
        info: dict,
        simulated: bool,
        batch_ticks: int = 10,
        image_size=(80, 50),
        background: bool = True,
        drain_timeout_s: float = 2.0,
    ):
        """
        Args:
            batch_ticks: scalar rows sent per ``send_columns`` call.
            image_size: (width, height) (px) the camera image is downscaled to.
            background: write from a thread (the loop's default); False writes in the caller's thread.
            drain_timeout_s: longest wait (s) in :meth:`close` for the writer to catch up.
        """
        import rerun as rr

        self.rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.simulated = simulated
        self.batch_ticks = batch_ticks
        self.image_size = image_size
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%S%f")
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{self.path.stem}-{stamp}")
        self.rec.save(str(self.path), default_blueprint=blueprint(simulated))
        self.rec.log("/run/info", rr.TextDocument(json.dumps(info, indent=1, default=str)), static=True)
        self._buf: dict[str, list] = {}
        self._ticks: list[int] = []
        self._times: list[float] = []
        self._head_path: list[np.ndarray] = []
        self._target_path: list[np.ndarray] = []
        self._path_pieces: list[int] = []
        self._ate_sum = 0.0
        self._ate_n = 0
        self._closed = False
        self._faults = 0
        # Pay rerun's lazy set-up (about 230 ms) here, not in the first tick.
        self.rec.set_time("tick", sequence=-1)
        self.rec.send_columns(
            "/loop/phase",
            indexes=[rr.TimeColumn("tick", sequence=[-1])],
            columns=rr.Scalars.columns(scalars=[0.0]),
        )
        self.log_image(np.zeros((50, 80, 3), np.uint8), np.zeros(32, np.float32))
        for archetype in (
            rr.LineStrips3D([[[0, 0, 0], [0, 0, 0]]]),
            rr.Points3D([[0, 0, 0]]),
            rr.TextLog("recording started"),
        ):
            self.rec.log("/warmup", archetype)
        self.rec.flush()
        self.drain_timeout_s = drain_timeout_s
        self.write_errors = 0
        """Items the writer failed to log (each also logged as an exception)."""
        self._queue: queue.SimpleQueue | None = None
        self._writer: threading.Thread | None = None
        if background:
            self._queue = queue.SimpleQueue()
            self._writer = threading.Thread(target=self._write_loop, name="rerun-writer", daemon=True)
            self._writer.start()

    # -- the writer thread --------------------------------------------------------------------------------
    @property
    def pending(self) -> int:
        """Items queued for the writer and not yet written (0 without a writer thread)."""
        return 0 if self._queue is None else self._queue.qsize()

    def _write_loop(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=0.5)
            except queue.Empty:
                continue
            if item is None:
                return
            fn, args = item
            try:
                fn(*args)
            except Exception:  # noqa: BLE001 - a logging failure must not stop the writer or the robot
                self.write_errors += 1
                log.exception("recording %s: writing %s failed", self.path, getattr(fn, "__name__", fn))

    def _submit(self, fn, *args) -> None:
        if self._queue is None or self._writer is None or not self._writer.is_alive():
            fn(*args)
        else:
            self._queue.put((fn, args))

    def _drain(self) -> bool:
        """Wait until the writer has done everything queued so far; False if it did not within the timeout."""
        if self._queue is None or self._writer is None or not self._writer.is_alive():
            return True
        done = threading.Event()
        self._queue.put((done.set, ()))
        if not done.wait(self.drain_timeout_s):
            log.error("recording %s: the writer did not catch up within %.1f s (%d items queued)",
                      self.path, self.drain_timeout_s, self.pending)  # fmt: skip
            return False
        return True

    def log_tick(
        self,
        k: int,
        t: float,
        scalars: dict[str, np.ndarray | float],
        frame_bgr: np.ndarray | None = None,
        red_row: np.ndarray | None = None,
        world=None,
    ) -> None:
        """Record tick `k` at loop time `t` (s): its scalars, the camera frame and red row when given, and the
        simulated world state (a ``SimTickState``) when given, which adds the tracking scalars. The scalars
        and the row are copied here, so the caller may reuse those arrays; the frame is not (every camera
        source returns a new array per read) and must not be written to afterwards. The writing happens on
        the writer thread."""
        copied = {name: np.array(value, dtype=np.float64).reshape(-1) for name, value in scalars.items()}
        row = None if red_row is None else np.array(red_row, dtype=np.float32)
        self._submit(self._write_tick, k, t, copied, frame_bgr, row, world)

    def _write_tick(self, k, t, scalars, frame_bgr, red_row, world) -> None:
        if frame_bgr is not None or world is not None:
            self.set_time(k, t)
        if frame_bgr is not None:
            self.log_image(frame_bgr, red_row if red_row is not None else np.zeros(32, np.float32))
        if world is not None:
            scalars.update(self.log_world(k, world))
        self.buffer_scalars(k, t, scalars)

    # -- per tick -----------------------------------------------------------------------------------------
    def buffer_scalars(self, k: int, t: float, scalars: dict[str, np.ndarray | float]) -> None:
        """Buffer this tick's scalars (entity -> value or (n,) array); sends every ``batch_ticks`` ticks."""
        self._ticks.append(k)
        self._times.append(t)
        for name, value in scalars.items():
            self._buf.setdefault(name, []).append(np.asarray(value, dtype=np.float64).reshape(-1))
        if len(self._ticks) >= self.batch_ticks:
            self.flush_scalars()

    def flush_scalars(self) -> None:
        rr = self.rr
        if not self._ticks:
            return
        n = len(self._ticks)
        indexes = [rr.TimeColumn("tick", sequence=self._ticks), rr.TimeColumn("time", duration=self._times)]
        for name, rows in self._buf.items():
            if len(rows) != n:  # an entity not logged every tick of this batch: send it alone
                continue
            self.rec.send_columns(name, indexes=indexes, columns=rr.Scalars.columns(scalars=np.stack(rows)))
        self._buf.clear()
        self._ticks, self._times = [], []

    def set_time(self, k: int, t: float) -> None:
        self.rec.set_time("tick", sequence=k)
        self.rec.set_time("time", duration=t)

    def log_image(self, frame_bgr: np.ndarray, red_row: np.ndarray) -> None:
        """The camera frame (downscaled, JPEG) and the red row; call after ``set_time``."""
        import cv2

        rr = self.rr
        small = (
            cv2.resize(frame_bgr, self.image_size, interpolation=cv2.INTER_AREA)
            if frame_bgr.shape[0] > 1
            else frame_bgr
        )
        ok, jpeg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 80])
        if ok:
            self.rec.log("/camera/image", rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg"))
        row = np.clip(np.asarray(red_row, dtype=np.float32) * 255, 0, 255).astype(np.uint8)[None, :]
        self.rec.log("/perception/red_row", rr.Image(row, color_model="L"))

    def log_world(self, k: int, state) -> dict[str, float]:
        """The simulated scene at this tick; returns the tracking scalars (distance, bearing, running ATE)."""
        import math

        from snaketrack.metrics import step_errors  # the paper's equation 2 (sim path only)

        rr = self.rr
        z = 0.05
        body = np.column_stack([state.module_xy, np.full(len(state.module_xy), z)])
        self.rec.log("/world/body", rr.LineStrips3D([body], radii=0.03, colors=[(60, 160, 60)]))
        target = np.array([[*state.target_xy, 0.2]])
        self.rec.log("/world/target", rr.Points3D(target, radii=0.2, colors=[(220, 30, 30)]))
        self._head_path.append(np.array([*state.head_xy, z]))
        self._target_path.append(target[0])
        if len(self._head_path) > PATH_CHUNK:
            # the paths go out in pieces of PATH_CHUNK ticks, each its own entity that stays in view: the
            # cost per tick stays constant instead of growing with the run (a whole-path strip every 20
            # ticks was a p99 spike of several ms late in long runs)
            piece = len(self._path_pieces)
            self.rec.log(f"/world/head_path/{piece}",
                         rr.LineStrips3D([np.array(self._head_path)], radii=0.01, colors=[(40, 90, 200)]))  # fmt: skip
            self.rec.log(f"/world/target_path/{piece}",
                         rr.LineStrips3D([np.array(self._target_path)], radii=0.01, colors=[(200, 60, 60)]))  # fmt: skip
            self._path_pieces.append(piece)
            self._head_path, self._target_path = self._head_path[-1:], self._target_path[-1:]
        self._ate_sum += float(step_errors(np.array([state.distance]), np.array([state.bearing]))[0])
        self._ate_n += 1
        return {"/sim/distance": state.distance, "/sim/bearing_deg": math.degrees(state.bearing),
                "/sim/ate": self._ate_sum / self._ate_n}  # fmt: skip

    def fault(self, k: int, t: float, text: str, level: str = "ERROR") -> None:
        """Log a fault or the stop reason after everything queued before it, then flush to disk. Does not
        wait for the writer: a stop must not wait on logging (:meth:`close` waits)."""
        self._submit(self._write_fault, k, t, text, level)

    def _write_fault(self, k: int, t: float, text: str, level: str) -> None:
        self.set_time(k, t)
        self._faults += 1  # its own timeline: two faults in one tick stay two rows when read back
        self.rec.set_time("fault", sequence=self._faults)
        self.rec.log("/faults", self.rr.TextLog(text, level=level))
        self.rec.disable_timeline("fault")
        self.flush_scalars()
        self.rec.flush()

    def close(self, summary: dict | None = None) -> None:
        """Send what is buffered, the summary, and finish the file (its footer). Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        if self._writer is not None and self._drain():
            self._queue.put(None)
            self._writer.join(timeout=self.drain_timeout_s)
        self._queue = None  # anything after this (and a writer that hung) is written by the caller
        self.flush_scalars()
        if summary is not None:
            self.rec.log(
                "/run/summary", self.rr.TextDocument(json.dumps(summary, indent=1, default=str)), static=True
            )
        self.rec.flush()
        self.rec.disconnect()
