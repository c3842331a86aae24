"""The deploy loop: camera -> controller -> CAN servos, at the policy's fixed rate, with a safe stop.

Sequence (:meth:`DeployLoop.run`):

1. **pre-flight** (:meth:`DeployLoop.preflight`, :mod:`snaketrack.deploy.preflight`): the camera and the
   servo bus are open already (the caller owns them); one camera frame and the servos' answer to a
   torque-off command (a real observation that moves nothing) go through the controller once, which must
   return ``num_joints`` finite targets; a failure raises :class:`PreflightError` and nothing is enabled;
2. **enable**: torque on through :class:`~snaketrack.hardware.safety.SafetyGuard` (which installs the
   SIGINT/SIGTERM handlers and the host watchdog);
3. **ramp**: move from the measured pose to the straight pose (all joints 0 rad) over ``ramp_s`` seconds,
   cosine-shaped, one command per tick;
4. **run**: every ``period_s`` (PAPER_INTERFACE.control_period_s): read the camera, build
   :class:`~snaketrack.controller.Sensed` from the last servo feedback and the head-speed source, ask the
   controller (or, while the target is lost, the search gait of :mod:`snaketrack.deploy.search`), check its
   output is finite, send it through the safety guard, log the tick, then (in the slack before the next
   tick) let the guard re-read a scaling register (:meth:`SafetyGuard.check_registers`);
5. **stop**, on every exit path: hold the measured pose for ``hold_ticks``
   ticks (``stop_mode="hold"``, only when the bus is still healthy) or go limp at once (``"limp"``), then
   torque off; the reason is logged to the recording's /faults and returned in the summary. *Normal* stops
   (``fault`` False, exit code 0): duration reached, Ctrl-C (SIGINT), SIGTERM, the end of a video file used
   as the camera, a search that timed out. *Faults* (``fault`` True, exit code 1): camera lost, servo
   silent, stale or faulted, non-finite controller output, bus error, any other exception.

Deadlines: tick k is due at ``t0 + k * period_s``; a tick that starts more than ``late_tolerance_s`` after its
deadline is *late*. A tick's *compute* runs from the camera frame to the command's CAN frames out (the
fresh-feedback exchange, the controller, the send, and the previous tick's logging hand-off); its *tick*
time adds the wait for the servos' replies, and a tick time over the period is an *overrun*. A late
loop does not try to catch up with a burst of ticks: a deadline more than a period behind is dropped (a
*skipped period*; :mod:`snaketrack.deploy.status_line` says the words once for every report). With the
simulated robot and ``realtime=False`` the clock is simulated and the loop runs as fast as the CPU allows.
"""

from __future__ import annotations

import logging
import math
import time
from array import array
from dataclasses import asdict, dataclass, field

import numpy as np

from snaketrack.controller import Controller, Sensed
from snaketrack.deploy.camera_source import CameraError, CameraSource, EndOfVideo
from snaketrack.deploy.collector import CollectorConfig, PacedCollector
from snaketrack.deploy.preflight import PreflightError, check_controller
from snaketrack.deploy.search import MODE_POLICY, MODE_SEARCH, SearchConfig, SearchTimedOut, TargetSearch
from snaketrack.hardware.servo_errors import EmergencyStop, ServoError
from snaketrack.interface import PAPER_INTERFACE
from snaketrack.metrics import tracking_summary

log = logging.getLogger(__name__)

PHASE_RAMP, PHASE_RUN, PHASE_STOP = 0, 1, 2
ROW_FIELD = next(f.name for f in PAPER_INTERFACE.fields if f.name.endswith("_row"))
"""The observation field holding the camera row (32 values in [0, 1])."""
LATE_TOLERANCE_S = 0.005
"""A tick that starts more than this after its deadline counts as late (the summary's and inspect's)."""
_SIGNAL_STOPS = {"SIGINT": "SIGINT (Ctrl-C) received", "SIGTERM": "SIGTERM received"}
"""The stop reason of a signal the safety guard caught: a request to stop, not a fault."""


class NonFiniteOutput(RuntimeError):
    """The controller returned NaN/inf or the wrong shape."""


@dataclass(frozen=True)
class LoopConfig:
    """How the loop runs."""

    duration_s: float = 60.0
    """Run phase length (s), after the ramp. inf runs until stopped."""
    period_s: float = PAPER_INTERFACE.control_period_s
    """Control period (s); the policy's, 0.05 s (20 Hz)."""
    ramp_s: float = 1.0
    """Time (s) to move from the measured pose to the straight pose before running."""
    stop_mode: str = "hold"
    """"hold": hold the measured pose for hold_ticks, then torque off; "limp": torque off at once."""
    hold_ticks: int = 1
    """Ticks to hold before torque off (stop_mode "hold")."""
    late_tolerance_s: float = LATE_TOLERANCE_S
    """A tick starting later than this after its deadline (s) counts as late."""
    log_every: int = 1
    """Log the camera image every this many ticks (scalars are logged every tick)."""
    search: SearchConfig = SearchConfig()
    """What to do when the target is out of view (:mod:`snaketrack.deploy.search`)."""
    fresh_feedback: bool = True
    """Re-send the last command at the start of each tick to read the joints as they are now. MIT servos
    answer only to commands, so without it the controller sees the state of one period ago, while the
    training env observes the state at the moment it acts (sim-to-sim, 600 steps: deploy ATE 0.037 stale
    vs 0.018 in the env)."""
    collector: CollectorConfig | None = CollectorConfig()
    """Garbage collection in each run tick's slack instead of wherever allocations trigger it
    (:mod:`snaketrack.deploy.collector`); None leaves Python's automatic collection on."""

    def __post_init__(self):
        if self.stop_mode not in ("hold", "limp"):
            raise ValueError(f"stop_mode must be 'hold' or 'limp', got {self.stop_mode!r}")
        if not (self.period_s > 0 and math.isfinite(self.period_s)):
            raise ValueError(f"period_s must be positive and finite, got {self.period_s}")
        if not (self.duration_s > 0 and not math.isnan(self.duration_s)):
            raise ValueError(f"duration_s must be > 0 (inf: until stopped), got {self.duration_s}")


@dataclass
class LoopStats:
    """What happened during a run; :meth:`summary` is what the CLI prints and the recording stores."""

    ticks: int = 0
    """Run-phase ticks."""
    ramp_ticks: int = 0
    late_ticks: int = 0
    """Run ticks that started more than ``late_tolerance_s`` after their deadline."""
    overruns: int = 0
    """Run ticks whose work (compute and the reply wait) took longer than the period."""
    skipped_periods: int = 0
    """Deadlines dropped because the loop was more than a whole period late (no catch-up burst)."""
    stop_reason: str = ""
    fault: bool = False
    stop_tick: int = -1
    """Global tick index at which the stop began."""
    torque_off_tick: int = -1
    """Global tick index at which the torque went off."""
    compute_s: array = field(default_factory=lambda: array("d"))
    """Per run tick (s): from the camera frame to the command's CAN frames out (camera wait excluded).
    8 bytes a tick (36,000 ticks, 30 min at 20 Hz: 0.3 MB)."""
    tick_s: array = field(default_factory=lambda: array("d"))
    """Per run tick (s): compute plus the wait for the servos' replies to the command."""
    reply_age_s: array = field(default_factory=lambda: array("d"))
    """Per run tick (s): the oldest joint reply the safety guard checked this tick (both exchanges)."""
    missed_replies: array = field(default_factory=lambda: array("H"))
    """Per run tick: the most exchanges in a row any joint had gone without a valid reply, over this tick's
    exchanges (the stale-feedback bound's count, ``SafetyConfig.max_missed_replies``). 2 bytes a tick."""
    late_s: array = field(default_factory=lambda: array("d"))
    """Per run tick (s): how long after its deadline the tick started."""
    searches: int = 0
    """Times the target was lost long enough to search for it."""
    recoveries: int = 0
    """Searches that found the target again."""
    search_ticks: int = 0
    """Run ticks driven by the search gait instead of the controller."""
    wall_s: float = 0.0
    sim_s: float = 0.0
    tracking: dict = field(default_factory=dict)

    def summary(self) -> dict:
        c, t = np.asarray(self.compute_s) * 1e3, np.asarray(self.tick_s) * 1e3
        age = np.asarray(self.reply_age_s) * 1e3
        d = {
            k: v
            for k, v in asdict(self).items()
            if k not in ("compute_s", "tick_s", "reply_age_s", "late_s", "missed_replies")
        }
        if c.size:
            d.update(compute_ms_p50=float(np.percentile(c, 50)), compute_ms_p99=float(np.percentile(c, 99)),
                     compute_ms_max=float(c.max()), tick_ms_p99=float(np.percentile(t, 99)),
                     reply_age_ms_p99=float(np.percentile(age, 99)), reply_age_ms_max=float(age.max()),
                     missed_replies_max=int(max(self.missed_replies, default=0)))  # fmt: skip
        d["rate_hz"] = self.ticks / self.sim_s if self.sim_s > 0 else 0.0
        return d


class DeployLoop:
    """Runs `controller` on the servos behind `guard` (a SafetyGuard over a ServoBus) with frames from `camera`.

    Args:
        head_speed: a :mod:`snaketrack.hardware.head_speed` source.
        clock: ``now() -> s`` and ``sleep_until(s)``; RealClock on the robot, SteppedClock in lockstep sim.
        recorder: a :class:`snaketrack.deploy.recording.Recorder` or None.
        sim: the :class:`snaketrack.sim.backend.SimBackend` when the robot is simulated (its hooks run
            before each camera read; its world state is logged).
        on_tick: optional ``f(loop, tick, phase)`` called at the start of each tick (tests inject faults with it).
        status: optional :class:`~snaketrack.deploy.status_line.StatusLine` (or anything with
            ``update(loop)``) told after every run tick, in the slack.
    """

    def __init__(self, controller: Controller, camera: CameraSource, guard, head_speed, clock, config: LoopConfig,
                 recorder=None, sim=None, on_tick=None, status=None):  # fmt: skip
        self.controller = controller
        self.camera = camera
        self.guard = guard
        self.bus = guard.bus
        self.head_speed = head_speed
        self.clock = clock
        self.config = config
        self.recorder = recorder
        self.sim = sim
        self.on_tick = on_tick
        self.status = status
        self.stats = LoopStats()
        self._k = 0
        self._t0 = 0.0
        self._feedback = None
        self._last_cmd = np.zeros(PAPER_INTERFACE.num_joints)
        self.interface = getattr(controller, "interface", PAPER_INTERFACE)
        """The controller's policy interface (a policy file's own; :data:`PAPER_INTERFACE` for others)."""
        self._preflight_done = False
        self.search = TargetSearch(config.search)
        self.mode = MODE_POLICY
        """MODE_POLICY or MODE_SEARCH (:mod:`snaketrack.deploy.search`) at the last run tick."""
        self._collector = None if config.collector is None else PacedCollector(config.collector)

    # -- timing ------------------------------------------------------------------------------------------
    def _wait_tick(self) -> float:
        """Sleep until the current tick's deadline; returns lateness (s). Skips deadlines already missed."""
        cfg = self.config
        deadline = self._t0 + self._k * cfg.period_s
        self.clock.sleep_until(deadline)
        late = self.clock.now() - deadline
        if late > cfg.period_s:  # do not burst to catch up: move the schedule
            missed = int(late // cfg.period_s)
            self.stats.skipped_periods += missed
            self._t0 += missed * cfg.period_s
            late -= missed * cfg.period_s
        return late

    def _now(self) -> float:
        return self._k * self.config.period_s

    # -- phases ------------------------------------------------------------------------------------------
    def preflight(self) -> np.ndarray:
        """Run the controller once on a real observation before any torque: a camera frame, the servos'
        answer to a torque-off command (their measured state; nothing moves) and the head speed from it.
        Returns the controller's targets (rad); raises :class:`PreflightError` (nothing was enabled)."""
        frame = self.camera.read()
        fb = self.bus.disable()
        if fb.missing:
            raise PreflightError(
                f"no answer from {', '.join(fb.missing)} before torque on; check power and wiring, and the CAN "
                "ids in the servo map; nothing was enabled"
            )
        v = self.head_speed.update(fb.position_rad, fb.velocity_rad_s)
        self.head_speed.reset()
        targets = check_controller(self.controller, frame, fb.position_rad, fb.velocity_rad_s, v)
        self._preflight_done = True
        return targets

    def run(self) -> LoopStats:
        """Pre-flight (unless done), enable, ramp, run, stop. Never leaves the torque on; returns the stats
        (stop_reason set). Raises :class:`PreflightError` before anything is enabled."""
        cfg, st = self.config, self.stats
        wall0 = time.perf_counter()
        if not self._preflight_done:
            self.preflight()
        try:
            self._feedback = self.guard.enable()
            self._t0 = self.clock.now()
            self._ramp()
            try:
                if self._collector is not None:
                    self._collector.start()
                self._run()
            finally:
                if self._collector is not None:
                    self._collector.stop()
            self._stop("duration reached", fault=False)
        except KeyboardInterrupt:
            self._stop(_SIGNAL_STOPS["SIGINT"], fault=False, healthy=False)
        except SystemExit as exc:
            if self.guard.signal_received == "SIGTERM":  # the guard's handler: a request to stop, not a fault
                self._stop(_SIGNAL_STOPS["SIGTERM"], fault=False, healthy=False)
            else:
                reason = self.guard.estop_reason or "exit"
                self._stop(f"{reason} (exit code {exc.code})", fault=True, healthy=False)
                raise
        except EndOfVideo as exc:
            self._stop(f"camera: {exc}", fault=False)
        except SearchTimedOut as exc:
            self._stop(f"search: {exc}", fault=False)
        except CameraError as exc:
            self._stop(f"camera: {exc}", fault=True)
        except NonFiniteOutput as exc:
            self._stop(f"controller: {exc}", fault=True)
        except ServoError as exc:
            if isinstance(exc, EmergencyStop) and self.guard.signal_received:
                # the guard latched the stop for a signal whose KeyboardInterrupt or SystemExit a library
                # swallowed on its way: the stop that signal asked for
                self._stop(_SIGNAL_STOPS[self.guard.signal_received], fault=False, healthy=False)
            else:
                self._stop(f"servos: {type(exc).__name__}: {exc}", fault=True, healthy=False)
        except BaseException as exc:
            self._stop(f"unexpected {type(exc).__name__}: {exc}", fault=True, healthy=False)
            raise
        finally:
            st.wall_s = time.perf_counter() - wall0
            st.sim_s = st.ticks * cfg.period_s
            st.searches, st.recoveries = self.search.searches, self.search.recoveries
        return st

    def _ramp(self) -> None:
        cfg = self.config
        start = np.array(self._feedback.position_rad, dtype=float)
        n = max(1, round(cfg.ramp_s / cfg.period_s))
        for i in range(1, n + 1):
            self._wait_tick()
            if self.on_tick:
                self.on_tick(self, self._k, PHASE_RAMP)
            if self.sim is not None:
                self.sim.before_tick(self.clock.now(), move_target=False)
            s = 0.5 - 0.5 * math.cos(math.pi * i / n)
            cmd = (1 - s) * start
            self._feedback = self.guard.cycle(cmd)
            self._last_cmd = self.guard.filter.previous
            if self.recorder is not None:
                self.recorder.log_tick(self._k, self._now(), {"/loop/phase": PHASE_RAMP,
                                                              "/joints/commanded": self._last_cmd,
                                                              "/joints/measured": self._feedback.position_rad})  # fmt: skip
            self.stats.ramp_ticks += 1
            self._k += 1
        self.controller.reset()
        self.head_speed.reset()

    def _run(self) -> None:
        cfg, st, rec = self.config, self.stats, self.recorder
        if rec is not None and rec.classifier is None:  # the recording logs the classified mask too
            from snaketrack.calibration_file import default_colour_model

            rec.classifier = getattr(self.controller, "colour_model", None) or default_colour_model()
        n_ticks = math.inf if math.isinf(cfg.duration_s) else round(cfg.duration_s / cfg.period_s)
        run_k = 0
        log_s = gc_s = 0.0
        n = PAPER_INTERFACE.num_joints
        while run_k < n_ticks:
            late = self._wait_tick()
            st.late_s.append(late)
            if late > cfg.late_tolerance_s:
                st.late_ticks += 1
            if self.on_tick:
                self.on_tick(self, self._k, PHASE_RUN)
            if self.sim is not None:
                self.sim.before_tick(self.clock.now(), move_target=run_k > 0)
            frame = self.camera.read()
            # The simulated world as the camera saw it (recording and tracking; the robot has none): read
            # once, outside the compute window it would otherwise be charged to through the log hand-off.
            world = self.sim.state() if self.sim is not None else None
            if rec is not None:
                rec.hold()  # the writer thread waits until the commands are out
            t_start = time.perf_counter()
            fb = self.guard.cycle(self._last_cmd) if cfg.fresh_feedback else self._feedback
            t_fb = time.perf_counter()
            v = self.head_speed.update(fb.position_rad, fb.velocity_rad_s)
            t_run = run_k * cfg.period_s
            sensed = Sensed(t_run, np.asarray(fb.position_rad), np.asarray(fb.velocity_rad_s), v, frame)
            was = self.search.mode
            targets, row = self._act(sensed) if was == MODE_POLICY else (None, _row(frame, self.controller))
            mode, event = self.search.update(row, t_run)
            if mode == MODE_SEARCH:
                targets = self.search.act(t_run)
                st.search_ticks += 1
            elif was == MODE_SEARCH:  # found again: the controller starts afresh on this frame
                self.controller.reset()
                self._tell_controller()  # a policy that observes its previous command: the search's last
                targets, row = self._act(sensed)
            self.mode = mode
            t_act = time.perf_counter()
            if targets.shape != (n,) or not np.isfinite(targets).all():
                raise NonFiniteOutput(
                    f"{self.controller.name} returned {targets!r}; expected {n} finite joint targets (rad)"
                )
            self._feedback = self.guard.cycle(targets)
            self._last_cmd = self.guard.filter.previous
            self._tell_controller()
            t_bus = time.perf_counter()
            if rec is not None:
                rec.release()
            t_out = t_bus - self._feedback.reply_wait_s  # the command frames are out
            compute = t_out - t_start + log_s  # frame to CAN frames out (what the benchmark's goal is on)
            tick = t_bus - t_start + log_s  # ... plus the wait for the servos' replies
            age = max(float(np.max(fb.age_s)), float(np.max(self._feedback.age_s)))
            st.compute_s.append(compute)
            st.tick_s.append(tick)
            st.reply_age_s.append(age)
            st.missed_replies.append(min(0xFFFF, _most_missed(fb, self._feedback)))
            if tick > cfg.period_s:
                st.overruns += 1
            if event is not None:
                log.warning("%s", event) if mode == MODE_SEARCH else log.info("%s", event)
            if rec is not None:
                if event is not None:
                    rec.fault(self._k, self._now(), event, level="WARN" if mode == MODE_SEARCH else "INFO")
                pre, inf = getattr(self.controller, "last_timing", (t_act - t_start, 0.0))
                obs = getattr(self.controller, "last_obs", None) if mode == MODE_POLICY else None
                if obs is None:
                    obs = self._observation_for_the_record(fb, v, row)
                scalars = {
                    "/loop/phase": PHASE_RUN, "/loop/mode": float(mode), "/policy/obs": obs, "/policy/action": targets,
                    "/joints/commanded": self._last_cmd, "/joints/measured": self._feedback.position_rad,
                    "/joints/velocity": self._feedback.velocity_rad_s,
                    "/joints/temperature_c": self._feedback.temperature_c,
                    "/loop/compute_ms": compute * 1e3, "/loop/preprocess_ms": pre * 1e3,
                    "/loop/inference_ms": inf * 1e3, "/loop/bus_ms": (t_fb - t_start + t_out - t_act) * 1e3,
                    "/loop/reply_wait_ms": self._feedback.reply_wait_s * 1e3, "/loop/tick_ms": tick * 1e3,
                    "/loop/log_ms": log_s * 1e3, "/loop/late_ms": late * 1e3, "/loop/overrun": float(tick > cfg.period_s),
                    "/loop/reply_age_ms": age * 1e3, "/loop/log_queue": float(rec.pending),
                    "/loop/gc_ms": gc_s * 1e3,
                }  # fmt: skip
                image = run_k % cfg.log_every == 0
                rec.log_tick(self._k, self._now(), scalars, frame if image else None, row if image else None,
                             world)  # fmt: skip
                log_s = time.perf_counter() - t_bus  # charged to the next tick's compute
            if self.sim is not None:
                self._track(world)
            # In the slack before the next tick: a Damiao scaling register changed mid-run stops the run.
            self.guard.check_registers()
            st.ticks += 1
            run_k += 1
            self._k += 1
            if self.status is not None:
                self.status.update(self)
            if self._collector is not None:  # in the slack before the next tick; logged with the next tick
                gc_s = self._collector.collect()

    def _tell_controller(self) -> None:
        """Give a controller that keeps the previous command (:meth:`OnnxPolicyController.commanded`) the
        joint targets the servos were last sent: after the command filter, and the search's while it runs."""
        commanded = getattr(self.controller, "commanded", None)
        if commanded is not None:
            commanded(self._last_cmd)

    def _observation_for_the_record(self, fb, head_speed: float, row: np.ndarray) -> np.ndarray:
        """The observation of a tick the policy did not act on (the search), laid out as the policy's."""
        parts = {
            "joint_pos": fb.position_rad,
            "joint_vel": fb.velocity_rad_s,
            "head_speed": head_speed,
            ROW_FIELD: row,
        }
        if self.interface.previous_command:
            parts["previous_command"] = self.interface.joint_targets_to_action(self._last_cmd)
        if self.interface.loop_integral:
            # the policy's, as of the last row it saw (the search runs while the target is out of view)
            parts["loop_integral"] = self.controller.loop_integral
        if self.interface.row_average_time_constants:  # the averages as of the last row the policy saw
            parts.update(self.controller.row_averages.latest(row))
        if self.interface.gait is not None:  # the gait's state as the policy left it
            parts.update(self.controller.gait.observation_parts())
        return self.interface.pack_observation(parts)

    def _act(self, sensed: Sensed) -> tuple[np.ndarray, np.ndarray]:
        """The controller's targets (rad, (num_joints,)) and the row it saw (from its observation when it
        keeps one, else extracted here)."""
        targets = np.asarray(self.controller.act(sensed), dtype=np.float64)
        obs = getattr(self.controller, "last_obs", None)
        row = (
            obs[self.interface.obs_slice(ROW_FIELD)]
            if obs is not None
            else _row(sensed.frame_bgr, self.controller)
        )
        return targets, row

    def _track(self, s) -> None:
        tr = self.stats.tracking
        tr.setdefault("distance", array("d")).append(s.distance)
        tr.setdefault("bearing", array("d")).append(s.bearing)

    def _stop(self, reason: str, fault: bool, healthy: bool = True) -> None:
        """Hold (if the bus is healthy and stop_mode is "hold") or go limp, then torque off. Never raises."""
        st, cfg = self.stats, self.config
        st.stop_reason, st.fault, st.stop_tick = reason, fault, self._k
        level = "ERROR" if fault else "INFO"
        log.log(logging.ERROR if fault else logging.INFO, "stopping: %s", reason)
        if self.recorder is not None:
            self.recorder.release()  # a tick that failed inside its compute window
            try:
                self.recorder.fault(self._k, self._now(), f"stop: {reason}", level=level)
            except Exception:  # noqa: BLE001 - an exit path
                log.exception("logging the stop failed")
        try:
            if healthy and cfg.stop_mode == "hold" and self.bus.enabled and not self.guard.estopped:
                hold = np.array(self._feedback.position_rad if self._feedback is not None else self._last_cmd)
                for _ in range(cfg.hold_ticks):
                    self._wait_tick()
                    self._feedback = self.guard.cycle(hold)
                    self._k += 1
        except Exception as exc:  # noqa: BLE001 - go limp below regardless
            log.warning("hold before torque off failed: %s", exc)
        fb = self.guard.torque_off()
        st.torque_off_tick = self._k
        text = f"torque off at tick {self._k} ({self._k - st.stop_tick} ticks after the stop began)"
        if fb is not None and fb.missing:
            text += f"; no disable confirmation from {', '.join(fb.missing)}"
        if self.recorder is not None:
            try:
                self.recorder.fault(
                    self._k, self._now(), text, level=level if fb is None or not fb.missing else "ERROR"
                )
            except Exception:  # noqa: BLE001
                log.exception("logging the torque off failed")
        tr = st.tracking
        if "distance" in tr:
            st.tracking = tracking_summary(np.asarray(tr.pop("distance")), np.asarray(tr.pop("bearing")))


def _most_missed(*feedbacks) -> int:
    """The largest per-joint missed-exchange count of these feedbacks (0 where the bus keeps none)."""
    return max((int(fb.missed.max()) for fb in feedbacks if fb.missed is not None), default=0)


def _row(frame: np.ndarray, controller) -> np.ndarray:
    from snaketrack.calibration_file import default_colour_model
    from snaketrack.colour_model import extract_target_row

    return extract_target_row(frame, getattr(controller, "colour_model", None) or default_colour_model())
