"""rerun traces of the deploy loop: one ``.rrd`` file per run, with its blueprint stored inside.

Entities (timelines ``tick`` (sequence) and ``time`` (duration since the loop started)):

================================  ======================================================================
/run/info, /run/summary           static JSON text: what ran (controller, bus, camera, track, ...), result
/camera/image                     the head camera, downscaled to 80 x 50 and JPEG-compressed (every tick)
/perception/row                   the policy's 32-value camera row as a bar chart (values in [0, 1])
/policy/obs, /policy/action       observation (49, series named by the interface's fields) and controller
                                  output (8, rad, series named by joint)
/joints/commanded, /joints/...    commanded (after the safety filter) vs measured angles (rad), velocity
                                  (rad/s); series named by joint
/loop/*_ms                        compute (frame to CAN frames out) and its parts: preprocessing, inference,
                                  bus (feedback exchange and send), logging hand-off; the reply wait, the
                                  whole tick, lateness, the oldest servo reply (ms)
/loop/phase, /loop/mode, ...      phase (0 ramp, 1 run), mode (0 policy, 1 search), overrun flag, items
                                  waiting for the writer thread
/faults                           TextLog: every fault, search event and the stop reason
/world/*, /sim/*                  simulated robot only: body line strip, target, head and target paths (one
                                  entity each, re-sent every PATH_EVERY ticks with at most MAX_PATH_POINTS
                                  points); distance (m), bearing error (deg), running ATE
================================  ======================================================================

Cost: the loop only hands each tick to :meth:`Recorder.log_tick`, which copies the tick's values into a
queue (tens of microseconds); a writer thread does the work (image resize and JPEG, the 3D scene, rerun
calls) in the time the loop sleeps until its next deadline, so logging neither delays a command nor adds
to a tick's compute. Scalars are buffered and sent with ``send_columns`` every ``batch_ticks`` ticks (about
1 us a row instead of 40 us a call). The first log happens in :meth:`Recorder.__init__`, before the loop.
Memory stays flat in long runs: the recorder keeps one batch of scalars and a bounded path, and rerun's
stream writes to the file without keeping what it wrote: the file is streamed without rerun's footer (a
per-chunk manifest it would keep in memory until the end of the run). :meth:`Recorder.close` then writes
the footer on every stop that reaches it (normal stops and faults): ``rerun rrd optimize`` rewrites the
closed file with its index in a child process (:func:`add_footer`; the loop's memory is not involved), so
that rerun's own tools (``rerun rrd verify``, the viewer's random access) accept the file. A fault is
written and flushed to disk in order with the ticks before it; :meth:`Recorder.close` waits (with a
timeout) until the writer has sent everything queued.

A run that is killed (SIGKILL, a power cut of the computer aside) keeps the recording up to its last flush
(every ``batch_ticks`` ticks and ``BATCH_FLUSH_S``), and every tick handed to :meth:`Recorder.log_tick`
in ``<recording>.journal`` (:mod:`~snaketrack.deploy.tick_journal`, written ahead in the loop's thread),
which ``snaketrack inspect`` reads beside it: the loss is bounded by about one tick. The journal is deleted
when the recording is closed.
"""

from __future__ import annotations

import datetime
import json
import logging
import os
import queue
import re
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from snaketrack.deploy.tick_journal import TickJournal, journal_path

TIMING_ENTITIES = (
    "/loop/compute_ms", "/loop/preprocess_ms", "/loop/inference_ms", "/loop/bus_ms", "/loop/log_ms",
    "/loop/reply_wait_ms", "/loop/tick_ms", "/loop/late_ms", "/loop/reply_age_ms", "/loop/gc_ms",
)  # fmt: skip
"""The per-tick timings (ms); gc_ms is the garbage collection in the previous tick's slack."""
SCALAR_ENTITIES = (
    "/policy/obs", "/policy/action", "/joints/commanded", "/joints/measured", "/joints/velocity",
    "/joints/temperature_c", *TIMING_ENTITIES, "/loop/overrun", "/loop/log_queue", "/loop/phase", "/loop/mode",
    "/sim/distance", "/sim/bearing_deg", "/sim/ate",
)  # fmt: skip
"""Every per-tick scalar entity the recorder may write."""

APPLICATION_ID = "snaketrack_deploy"
HOLD_MAX_S = 0.1
"""Longest (s) the writer waits for the loop's :meth:`Recorder.release` before writing anyway."""

log = logging.getLogger(__name__)

VIEWER_PORT = 9876
"""The port a spawned viewer listens on (rerun's default)."""


VIEWER_WAIT_S = 20.0
"""Longest wait (s) for a viewer to listen: one spawned by ``--viewer spawn``, or the check of a URL."""


def viewer_url(viewer: str, port: int = VIEWER_PORT, recording=None) -> str:
    """The gRPC URL to stream to for ``--viewer``: "spawn" starts rerun's native viewer on this machine
    (``rr.spawn`` for ``recording``; one already listening on ``port`` is used as it is) and waits until it
    listens; a URL is returned as it is. Raises ValueError for anything else, or for a viewer that does not
    listen (within ``VIEWER_WAIT_S``)."""
    if viewer == "spawn":
        import shutil

        import rerun as rr

        url = f"rerun+http://127.0.0.1:{port}/proxy"
        if not viewer_listening(url, 0.5):
            beside = Path(sys.executable).with_name("rerun")  # the viewer of this environment's rerun-sdk
            executable = str(beside) if beside.exists() else shutil.which("rerun")
            rr.spawn(port=port, connect=False, recording=recording, executable_path=executable)
            if not viewer_listening(url, VIEWER_WAIT_S):
                raise ValueError(
                    f"--viewer spawn: the viewer did not start listening on port {port} within {VIEWER_WAIT_S:.0f} s "
                    "(no display? run `rerun --serve-web` and give its URL instead)"
                )
        return url
    if viewer.startswith(("rerun://", "rerun+http://", "rerun+https://")) and viewer.rstrip("/").endswith(
        "/proxy"
    ):
        return viewer
    raise ValueError(
        f"--viewer {viewer!r}: use 'spawn' or a running viewer's gRPC URL, e.g. rerun+http://127.0.0.1:9876/proxy "
        "(start one with `rerun`, or `rerun --serve-web` for a browser)"
    )


def viewer_listening(url: str, timeout_s: float) -> bool:
    """True when something accepts a TCP connection at the host and port of the gRPC ``url`` within
    ``timeout_s`` seconds (tried every 0.1 s)."""
    import socket
    import time
    from urllib.parse import urlsplit

    parts = urlsplit(url.replace("rerun+", "", 1).replace("rerun://", "http://", 1))
    host = parts.hostname or "127.0.0.1"
    port = parts.port or (443 if parts.scheme == "https" else VIEWER_PORT)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection((host, port), timeout=min(1.0, max(0.1, timeout_s))):
                return True
        except OSError:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.1)


FOOTER_TIMEOUT_S = 600.0
"""Longest wait (s) for ``rerun rrd optimize`` to add the footer at close (about 10 s per 20,000 ticks)."""


def add_footer(path: str | Path, timeout_s: float = FOOTER_TIMEOUT_S) -> str | None:
    """Rewrite the closed recording at ``path`` with rerun's footer (``rerun rrd optimize``, a child
    process; also compacts the chunks, data unchanged), replacing the file only once the new one is
    complete. Returns None on success, else why not (the streamed file is kept as it was)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.footer")
    cmd = [sys.executable, "-m", "rerun", "rrd", "optimize", str(path), "-o", str(tmp)]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        tmp.unlink(missing_ok=True)
        return f"{type(exc).__name__}: {exc}"
    if done.returncode != 0 or not tmp.is_file() or tmp.stat().st_size == 0:
        tmp.unlink(missing_ok=True)
        return f"rerun rrd optimize exited {done.returncode}: {done.stderr.strip()[-300:]}"
    os.replace(tmp, path)
    return None


def default_recording_path(
    controller: str, bus: str, track: str | None, logs_dir: str | Path = "logs"
) -> Path:
    """logs/deploy_<bus>_<track>_<controller>_<UTC time>.rrd, e.g. logs/deploy_sim_random_gait_equation_20261213T120000.rrd."""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%S")
    parts = ["deploy", bus] + ([track] if track else []) + [controller]
    name = "_".join(re.sub(r"[^A-Za-z0-9.-]+", "-", p) for p in parts)
    return Path(logs_dir) / f"{name}_{stamp}.rrd"


@dataclass(frozen=True)
class ViewSpec:
    """One view of the stored blueprint: its kind (a rerun.blueprint view class name), title, origin and
    contents (whole entity paths or ``/**`` subtrees; rerun 0.41 matches no other pattern)."""

    kind: str
    name: str
    origin: str
    contents: tuple[str, ...]


def views(simulated: bool) -> tuple[ViewSpec, ...]:
    """The blueprint's views, left column then right column; one unit per plot."""
    left = [ViewSpec("Spatial2DView", "camera", "/camera", ("/camera/**",)),
            ViewSpec("BarChartView", "camera row (what the policy sees, 0-1)", "/perception/row",
                     ("/perception/row",))]  # fmt: skip
    if simulated:
        left.insert(0, ViewSpec("Spatial3DView", "world", "/world", ("/world/**",)))
    right = [
        ViewSpec("TimeSeriesView", "joints commanded vs measured (rad)", "/joints",
                 ("/joints/commanded", "/joints/measured")),
        ViewSpec("TimeSeriesView", "action (rad)", "/policy/action", ("/policy/action",)),
        ViewSpec("TimeSeriesView", "servo temperature (degC)", "/joints/temperature_c", ("/joints/temperature_c",)),
        ViewSpec("TimeSeriesView", "loop timing (ms)", "/loop", TIMING_ENTITIES),
        ViewSpec("TimeSeriesView", "phase (0 ramp, 1 run) and mode (0 policy, 1 search)", "/loop",
                 ("/loop/phase", "/loop/mode")),
    ]  # fmt: skip
    if simulated:
        right += [ViewSpec("TimeSeriesView", "distance to the target (m)", "/sim/distance", ("/sim/distance",)),
                  ViewSpec("TimeSeriesView", "bearing error (deg)", "/sim/bearing_deg", ("/sim/bearing_deg",)),
                  ViewSpec("TimeSeriesView", "running ATE (unitless)", "/sim/ate", ("/sim/ate",))]  # fmt: skip
    right.append(ViewSpec("TextLogView", "faults and events", "/faults", ("/faults",)))
    return (*left, *right)


def blueprint(simulated: bool):
    """The stored blueprint: :func:`views` in two columns."""
    import rerun.blueprint as rrb

    def make(v: ViewSpec):
        return getattr(rrb, v.kind)(name=v.name, origin=v.origin, contents=list(v.contents))

    specs = views(simulated)
    n_left = 3 if simulated else 2
    left, right = [make(v) for v in specs[:n_left]], [make(v) for v in specs[n_left:]]
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(*left), rrb.Vertical(*right), column_shares=[2, 3]),
                         collapse_panels=True)  # fmt: skip


BATCH_FLUSH_S = 1.0
"""rerun's batcher sends a chunk per entity at most this often (s); faults and close flush at once."""
PATH_EVERY = 20
"""Ticks between two sends of the head and target paths (1 s at 20 Hz)."""
MAX_PATH_POINTS = 400
"""Most points a path holds: past this, every other point is dropped (older parts get coarser), so each
send costs the same however long the run."""


class Recorder:
    """Writes one run to ``path``. ``info``: JSON-able description of the run (stored as /run/info)."""

    def __init__(
        self,
        path: str | Path,
        info: dict,
        simulated: bool,
        batch_ticks: int = 20,
        image_size=(80, 50),
        background: bool = True,
        drain_timeout_s: float = 2.0,
        write_footer: bool = True,
        viewer: str | None = None,
    ):
        """
        Args:
            batch_ticks: scalar rows sent per ``send_columns`` call.
            image_size: (width, height) (px) the camera image is downscaled to.
            background: write from a thread (the loop's default); False writes in the caller's thread.
            drain_timeout_s: longest wait (s) in :meth:`close` for the writer to catch up.
            write_footer: add rerun's footer at :meth:`close` (:func:`add_footer`).
            viewer: also stream to a live viewer, beside the file: "spawn" (start one on this machine,
                :func:`viewer_url`) or the gRPC URL of a running one (``rerun+http://HOST:9876/proxy``).
        """
        # rerun warns on every footer-less file (see save() below); that is this recorder's choice, not a fault.
        os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd::file_sink=error")
        import rerun as rr

        self.rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.simulated = simulated
        self.batch_ticks = batch_ticks
        self.image_size = image_size
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%S%f")
        # Larger chunks: rerun keeps about 0.5-1 KiB per chunk written for the whole run (RSS grew ~5 KiB a
        # tick with 8 ms batches, about 6 chunks a tick); 1 s batches make that about one chunk a tick.
        batcher = rr.ChunkBatcherConfig(flush_tick=BATCH_FLUSH_S)
        self.rec = rr.RecordingStream(
            APPLICATION_ID, recording_id=f"{self.path.stem}-{stamp}", batcher_config=batcher
        )
        # No footer: with one, rerun keeps a manifest entry for every chunk written (about 3.5 KiB a tick
        # here) until the file is closed, so RSS grows for the whole run. Without it the file is streamed and
        # nothing is kept; it is still a complete recording (every reader here streams it, as it does a killed
        # run's file). close() adds the manifest afterwards (add_footer: `rerun rrd optimize`, a child process).
        if viewer is None:
            self.rec.save(str(self.path), default_blueprint=blueprint(simulated), write_footer=False)
        else:  # the file and the viewer: one stream, two sinks
            self.viewer_url = viewer_url(viewer, recording=self.rec)
            self.rec.set_sinks(rr.FileSink(str(self.path), write_footer=False), rr.GrpcSink(self.viewer_url),
                               default_blueprint=blueprint(simulated))  # fmt: skip
        self.journal = TickJournal(journal_path(self.path), SCALAR_ENTITIES)
        """Every tick's scalars written ahead (:mod:`~snaketrack.deploy.tick_journal`); deleted at close."""
        self.footer_error: str | None = None
        """Why the footer could not be added at close (None: it was, or close has not run)."""
        self.rec.log("/run/info", rr.TextDocument(json.dumps(info, indent=1, default=str)), static=True)
        self._buf: dict[str, tuple[list, list, list]] = {}
        """Per entity: (ticks, times (s), values) not yet sent."""
        self._ticks: list[int] = []
        self._head_path: list[np.ndarray] = []
        self._target_path: list[np.ndarray] = []
        self._path_ticks = 0
        self._ate_sum = 0.0
        self._ate_n = 0
        self._closed = False
        self._faults = 0
        self._log_series_names(info)
        # Pay rerun's lazy set-up of each archetype (about 230 ms) here, not in the first tick, on a stream
        # that writes nowhere: the recording itself starts at tick 0.
        warm = rr.RecordingStream(f"{APPLICATION_ID}_warmup")
        sink = warm.memory_recording()
        warm.set_time("tick", sequence=0)
        warm.send_columns(
            "/s", indexes=[rr.TimeColumn("tick", sequence=[0])], columns=rr.Scalars.columns(scalars=[0.0])
        )
        for archetype in (
            rr.LineStrips3D([[[0, 0, 0], [0, 0, 0]]]),
            rr.Points3D([[0, 0, 0]]),
            rr.TextLog("warm-up"),
            rr.BarChart(np.zeros(32, np.float32)),
            rr.EncodedImage(contents=b"", media_type="image/jpeg"),
        ):
            warm.log("/w", archetype)  # fmt: skip
        warm.flush()
        sink.drain_as_bytes()  # discard (rerun warns about a memory sink dropped with data in it)
        warm.disconnect()
        self.rec.flush()
        self.drain_timeout_s = drain_timeout_s
        self.write_footer = write_footer
        self.write_errors = 0
        """Items the writer failed to log (each also logged as an exception)."""
        self._queue: queue.SimpleQueue | None = None
        self._writer: threading.Thread | None = None
        self._may_write = threading.Event()
        self._may_write.set()
        if background:
            self._queue = queue.SimpleQueue()
            self._writer = threading.Thread(target=self._write_loop, name="rerun-writer", daemon=True)
            self._writer.start()

    def _log_series_names(self, info: dict) -> None:
        """Legends: joint names on the joint and action plots, the interface's field names on the
        observation (static SeriesLines)."""
        rr = self.rr
        joints = list(info.get("joint_names") or [])
        if joints:
            for entity, suffix in (("/joints/commanded", " commanded"), ("/joints/measured", " measured"),
                                   ("/joints/velocity", " (rad/s)"), ("/joints/temperature_c", " (degC)"),
                                   ("/policy/action", "")):  # fmt: skip
                self.rec.log(entity, rr.SeriesLines(names=[j + suffix for j in joints]), static=True)
        if info.get("obs_names"):
            self.rec.log("/policy/obs", rr.SeriesLines(names=list(info["obs_names"])), static=True)
        for entity in TIMING_ENTITIES:
            self.rec.log(entity, rr.SeriesLines(names=[entity.rsplit("/", 1)[1]]), static=True)

    # -- the writer thread --------------------------------------------------------------------------------
    @property
    def pending(self) -> int:
        """Items queued for the writer and not yet written (0 without a writer thread)."""
        return 0 if self._queue is None else self._queue.qsize()

    def hold(self) -> None:
        """The loop's compute window begins: the writer thread starts no new item until :meth:`release`
        (or for at most ``HOLD_MAX_S``). Python runs one thread at a time, so a writer busy in a tick's
        window takes the interpreter from the loop: in lockstep runs that was most of the compute p99."""
        self._may_write.clear()

    def release(self) -> None:
        """The compute window is over (the commands are out): the writer may go on. Safe to call twice."""
        self._may_write.set()

    def _write_loop(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=0.5)
            except queue.Empty:
                continue
            if item is None:
                return
            self._may_write.wait(HOLD_MAX_S)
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
        # Arrays are copied (the caller may reuse them); numbers are immutable and go as they are.
        copied = {
            name: value if isinstance(value, float | int) else np.array(value, dtype=np.float64).reshape(-1)
            for name, value in scalars.items()
        }
        row = None if red_row is None else np.array(red_row, dtype=np.float32)
        ahead = copied
        if world is not None:  # what log_world records for this tick (the running ATE is recomputed)
            import math

            ahead = {**copied, "/sim/distance": float(world.distance),
                     "/sim/bearing_deg": math.degrees(world.bearing)}  # fmt: skip
        self.journal.append(k, t, ahead)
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
        """Buffer this tick's scalars (entity -> value or (n,) array); sends every ``batch_ticks`` ticks.
        Each entity keeps its own ticks, so one logged on some ticks only (the ramp's few) loses nothing."""
        self._ticks.append(k)
        for name, value in scalars.items():
            ticks, times, rows = self._buf.setdefault(name, ([], [], []))
            ticks.append(k)
            times.append(t)
            rows.append(np.asarray(value, dtype=np.float64).reshape(-1))
        if len(self._ticks) >= self.batch_ticks:
            self.flush_scalars()

    def flush_scalars(self) -> None:
        for name, (ticks, times, rows) in self._buf.items():
            width = {r.size for r in rows}
            if len(width) != 1:  # the width changed within the batch: send row by row
                for k, t, r in zip(ticks, times, rows, strict=True):
                    self._send(name, [k], [t], r[None, :])
                continue
            self._send(name, ticks, times, np.stack(rows))
        self._buf.clear()
        self._ticks = []

    def _send(self, name: str, ticks: list, times: list, values: np.ndarray) -> None:
        rr = self.rr
        indexes = [rr.TimeColumn("tick", sequence=ticks), rr.TimeColumn("time", duration=times)]
        self.rec.send_columns(name, indexes=indexes, columns=rr.Scalars.columns(scalars=values))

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
        self.rec.log("/perception/row", rr.BarChart(np.clip(np.asarray(red_row, dtype=np.float32), 0, 1)))
        if self.classifier is not None and frame_bgr.shape[0] > 1:
            self.log_mask(frame_bgr)

    classifier = None
    """The calibrated per-pixel classifier (a ColourModel or ColourLut) whose mask :meth:`log_mask` logs
    with each camera image; the loop sets it, None logs no mask."""

    def log_mask(self, frame_bgr: np.ndarray) -> None:
        """What the classifier takes of the frame, as /camera/mask: a segmentation image (1 = target,
        green) of the logged image's size, a pixel taken where the target covers a quarter of it; it lies
        over the camera image in the camera view, so a wrong calibration shows in the recording."""
        import cv2

        from snaketrack.colour_model import target_mask

        rr = self.rr
        if not getattr(self, "_mask_context", False):
            self.rec.log("/camera/mask", rr.AnnotationContext([(1, "target", (0, 255, 0))]), static=True)
            self._mask_context = True
        cover = cv2.resize(target_mask(frame_bgr, self.classifier).astype(np.float32), self.image_size,
                           interpolation=cv2.INTER_AREA)  # fmt: skip
        self.rec.log("/camera/mask", rr.SegmentationImage((cover >= 0.25).astype(np.uint8)))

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
        if len(self._head_path) > MAX_PATH_POINTS:  # coarser, not longer: a send costs the same all run
            self._head_path, self._target_path = self._head_path[::2], self._target_path[::2]
        self._path_ticks += 1
        if self._path_ticks % PATH_EVERY == 0:
            # one entity per path, re-sent whole: the latest send is the whole path so far
            self.rec.log("/world/head_path",
                         rr.LineStrips3D([np.array(self._head_path)], radii=0.01, colors=[(40, 90, 200)]))  # fmt: skip
            self.rec.log("/world/target_path",
                         rr.LineStrips3D([np.array(self._target_path)], radii=0.01, colors=[(200, 60, 60)]))  # fmt: skip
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
        """Send what is buffered and the summary, flush and close the file. Safe to call twice."""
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
        try:
            self.rec.flush()
        except RuntimeError as exc:  # a live viewer that went away; the file sink was flushed all the same
            log.warning("recording %s: the live viewer did not take the last data: %s", self.path, exc)
        self.rec.disconnect()
        self.journal.close()
        if self.write_footer:
            self.footer_error = add_footer(self.path)
            if self.footer_error:
                log.warning("recording %s: no footer added (%s); the file is complete, `rerun rrd optimize -o "
                            "indexed.rrd %s` adds one", self.path, self.footer_error, self.path)  # fmt: skip
        self.journal.remove()  # everything is in the recording
