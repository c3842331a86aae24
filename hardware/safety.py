"""Host-side safety around a :class:`~snaketrack.hardware.servo_bus.ServoBus`.

* :class:`TargetFilter` (pure, no I/O): NaN/inf targets hold the last target (and trip after
  ``max_invalid_ticks`` ticks in a row), joint-range clamp, per-tick rate limit.
* :class:`SafetyGuard`: runs every tick through the filter and the command limits
  (:mod:`~snaketrack.hardware.command_limits`: kp, kd, velocity and torque feed-forward clamped per joint,
  each clamp counted and logged), checks the feedback (fault status or error code, a servo that dropped out
  of motor mode, stale replies: more than ``max_missed_replies`` exchanges in a row without a valid reply,
  and a generous wall-clock backstop, ``max_reply_age_s``; send errors, and
  :mod:`~snaketrack.hardware.feedback_checks`: position beyond the limits, torque held at its limit,
  temperature), re-reads the Damiao scaling registers between ticks (:meth:`SafetyGuard.check_registers`,
  :mod:`~snaketrack.hardware.register_watch`), keeps a host watchdog thread that turns the
  torque off when the control loop stops calling ``cycle()``, latches an emergency stop, and turns the
  torque off on every exit path: leaving the with-block normally or by exception, Ctrl-C (SIGINT), SIGTERM,
  and interpreter exit (``ServoBus`` registers its shutdown with ``atexit``).

Signals: the guard's handlers only latch the stop and raise (``KeyboardInterrupt`` for SIGINT,
``SystemExit(128 + signum)`` for SIGTERM); the torque goes off while that exception unwinds through
``__exit__``. Doing CAN I/O inside a signal handler could deadlock on a lock the interrupted code holds.
A second signal while the torque is being turned off is ignored so that it cannot cut the shutdown short.

Torque-off goes out once per stop: :meth:`SafetyGuard.torque_off`, :meth:`SafetyGuard.shutdown` and
``ServoBus.shutdown`` skip the disable frames when every servo already confirmed a torque-off since the
last enable or tick (``ServoBus.torque_off_confirmed``); one that did not confirm gets them again.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import FrameType
from typing import NoReturn

import numpy as np

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.command_limits import CommandLimits
from snaketrack.hardware.feedback_checks import FeedbackMonitor
from snaketrack.hardware.register_watch import ScalingWatch
from snaketrack.hardware.servo_bus import Feedback, ServoBus
from snaketrack.hardware.servo_config import SafetyConfig
from snaketrack.hardware.servo_errors import (
    BusSendError,
    EmergencyStop,
    InvalidCommand,
    NotEnabled,
    ServoError,
    ServoFault,
    ServoTimeout,
    StaleFeedback,
)

log = logging.getLogger(__name__)


class TargetFilter:
    """Shapes joint targets tick by tick. Arrays: shape (num_joints,), joint order, rad.

    ``apply`` order: non-finite entries are replaced by the previous target, then clamped to
    [lower, upper], then moved at most ``max_step_rad`` from the previous target.
    """

    def __init__(
        self,
        lower_rad: np.ndarray,
        upper_rad: np.ndarray,
        max_step_rad: float,
        max_invalid_ticks: int,
        joint_names: tuple[str, ...] | None = None,
    ) -> None:
        self.lower_rad = np.array(lower_rad, dtype=float)
        self.upper_rad = np.array(upper_rad, dtype=float)
        self.max_step_rad = float(max_step_rad)
        self.max_invalid_ticks = int(max_invalid_ticks)
        n = self.lower_rad.shape[0]
        self.joint_names = joint_names or tuple(f"j{i + 1}" for i in range(n))
        self._previous: np.ndarray | None = None
        self._invalid_ticks = np.zeros(n, dtype=int)
        self.last_invalid = np.zeros(n, dtype=bool)
        """Where the last ``apply`` found a NaN/inf target (and held the previous one)."""

    @property
    def previous(self) -> np.ndarray | None:
        """The last target sent (rad), or None before :meth:`reset`."""
        return None if self._previous is None else self._previous.copy()

    def reset(self, position_rad: np.ndarray) -> None:
        """Start from the measured joint positions (rad), e.g. the feedback of ``enable()``."""
        p = np.asarray(position_rad, dtype=float)
        if p.shape != self.lower_rad.shape or not np.isfinite(p).all():
            raise InvalidCommand(f"reset needs {self.lower_rad.shape[0]} finite joint positions, got {p}")
        self._previous = np.clip(p, self.lower_rad, self.upper_rad)
        self._invalid_ticks[:] = 0

    def apply(self, targets_rad: np.ndarray) -> np.ndarray:
        """The safe targets (rad) for this tick, taken as sent (:meth:`propose` then :meth:`commit`).
        Raises :class:`InvalidCommand` for a wrong shape, or when a joint's target has been NaN/inf for more
        than ``max_invalid_ticks`` ticks in a row."""
        step = self.propose(targets_rad)
        self.commit(step)
        return step.targets_rad.copy()

    def propose(self, targets_rad: np.ndarray) -> FilterStep:
        """What :meth:`apply` would send this tick, without changing the filter: nothing moves until
        :meth:`commit`, so a command refused after this (nothing sent) leaves the rate limiter and the
        NaN counts as they were. Raises as :meth:`apply` does."""
        if self._previous is None:
            raise ServoError("TargetFilter.apply() before reset(): start from the measured positions")
        try:
            t = np.array(targets_rad, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidCommand(f"targets must be {self._previous.shape[0]} numbers: {exc}") from exc
        if t.shape != self._previous.shape:
            raise InvalidCommand(f"targets must have shape {self._previous.shape}, got {t.shape}")
        bad = ~np.isfinite(t)
        invalid_ticks = np.where(bad, self._invalid_ticks + 1, 0)
        if (invalid_ticks > self.max_invalid_ticks).any():
            names = [
                n for n, c in zip(self.joint_names, invalid_ticks, strict=True) if c > self.max_invalid_ticks
            ]
            raise InvalidCommand(
                f"targets NaN/inf for more than {self.max_invalid_ticks} ticks in a row: {', '.join(names)}",
                joint=names[0],
            )
        t = np.where(bad, self._previous, t)
        t = np.clip(t, self.lower_rad, self.upper_rad)
        t = self._previous + np.clip(t - self._previous, -self.max_step_rad, self.max_step_rad)
        return FilterStep(t, bad, invalid_ticks)

    def commit(self, step: FilterStep) -> None:
        """Take ``step`` (from :meth:`propose`) as sent: it becomes the previous target."""
        self._previous = step.targets_rad.copy()
        self._invalid_ticks = step.invalid_ticks.copy()
        self.last_invalid = step.invalid.copy()


@dataclass(frozen=True)
class FilterStep:
    """One tick of :class:`TargetFilter`, proposed and not yet sent. Arrays: shape (num_joints,)."""

    targets_rad: np.ndarray
    """The safe targets (rad)."""
    invalid: np.ndarray
    """Where the requested target was NaN/inf (bool; the previous target is held there)."""
    invalid_ticks: np.ndarray
    """Ticks in a row each joint's target has been NaN/inf, this one included."""


class SafetyGuard:
    """The safe way to drive a :class:`ServoBus`; see the module docstring.

    ``config``: limits (default: the bus's ``config.safety``). ``handle_signals``: install SIGINT/SIGTERM
    handlers (main thread only; restored by :meth:`shutdown`). ``watchdog``: run the host watchdog thread.
    """

    def __init__(
        self,
        bus: ServoBus,
        config: SafetyConfig | None = None,
        *,
        handle_signals: bool = True,
        watchdog: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.bus = bus
        self.config = config or bus.config.safety
        self.filter = TargetFilter(
            bus.config.lower_rad,
            bus.config.upper_rad,
            self.config.max_step_rad,
            self.config.max_invalid_ticks,
            bus.joint_names,
        )
        self.limits = CommandLimits.from_config(bus.config)
        """The per-joint limits on kp, kd and the feed-forwards; ``limits.counts`` counts the clamps."""
        self.monitor = FeedbackMonitor(
            self.config, bus.config.lower_rad, bus.config.upper_rad, bus.config.limit_array("torque_limit_nm")
        )
        """The position / torque-saturation / temperature checks on every feedback."""
        self.scaling = ScalingWatch(bus.config, self.config.register_check_every)
        """The schedule of :meth:`check_registers` (Damiao PMAX/VMAX/TMAX re-read during a run)."""
        self._clock = clock
        self._lock = threading.Lock()
        self._estop_reason: str | None = None
        self._last_cycle = clock()
        self._shutting_down = False
        self._signal_received: str | None = None
        self._closed = False
        self._previous_handlers: dict[int, object] = {}
        if handle_signals:
            self._install_signal_handlers()
        self._stop = threading.Event()
        self._watchdog: threading.Thread | None = None
        if watchdog:
            self._watchdog = threading.Thread(target=self._watch, name="servo-host-watchdog", daemon=True)
            self._watchdog.start()

    # ---------------------------------------------------------------- public API

    @property
    def estopped(self) -> bool:
        """True while the emergency stop is latched."""
        return self._estop_reason is not None

    @property
    def estop_reason(self) -> str | None:
        return self._estop_reason

    @property
    def signal_received(self) -> str | None:
        """'SIGINT' or 'SIGTERM' once the guard's handler caught one (the first), else None. The exception
        the handler raised can be swallowed on its way (a library catching it mid-call); the latched stop
        and this name are not."""
        return self._signal_received

    @property
    def clamp_counts(self) -> dict[str, int]:
        """How many command values were clamped to their limit, per field (kp, kd, velocity_rad_s,
        torque_nm), since the guard was made."""
        return dict(self.limits.counts)

    def enable(self, timeout: float | None = None) -> Feedback:
        """Turn the torque on (after the bus's start-up handshake, the first time); the rate limiter starts
        from the measured positions. Raises :class:`EmergencyStop` while the stop is latched (see
        :meth:`reset_estop`)."""
        self._check_estop()
        fb = self.bus.enable(timeout=timeout)
        self.filter.reset(fb.position_rad)
        self.monitor.reset()
        self._last_cycle = self._clock()
        return fb

    def cycle(
        self,
        targets_rad: np.ndarray,
        *,
        kp: np.ndarray | None = None,
        kd: np.ndarray | None = None,
        velocity_rad_s: np.ndarray | None = None,
        torque_nm: np.ndarray | None = None,
        timeout: float | None = None,
    ) -> Feedback:
        """One safe control tick: filter ``targets_rad`` (shape (num_joints,), rad, joint order), limit the
        gains and feed-forwards (kp N m/rad, kd N m s/rad, velocity rad/s, torque N m; shape (num_joints,);
        None: the config's gains, no feed-forward) to each joint's limits, exchange, check. On a fault, stale
        feedback, a send error, a failed feedback check or persistent NaN targets the torque goes off, the
        stop latches, and the error is raised.

        A command refused with :class:`InvalidCommand` (a NaN/inf or wrongly shaped gain or feed-forward:
        nothing is sent) changes none of the guard's state: the rate limiter, the NaN counts, the clamp
        counts and the host watchdog are as they were before the call."""
        self._check_estop()
        fields = self.limits.check(kp=kp, kd=kd, velocity_rad_s=velocity_rad_s, torque_nm=torque_nm)
        try:
            step = self.filter.propose(targets_rad)
        except InvalidCommand as exc:
            self._trip(exc)
        limited = self.limits.apply(**fields)
        self._last_cycle = self._clock()
        try:
            fb = self.bus.cycle(step.targets_rad, timeout=timeout, **limited)
        except NotEnabled:
            self._check_estop()  # disabled by the watchdog thread since the check above: say so
            raise
        self.filter.commit(step)
        self._last_cycle = self._clock()
        self._check_estop()  # the watchdog thread may have stopped us during the exchange
        self._check_feedback(fb)
        return fb

    def check_registers(self, timeout: float | None = None) -> bool:
        """Between ticks: every ``safety.register_check_every`` calls, re-read one scaling register (PMAX,
        VMAX, TMAX in turn) of every Damiao joint (:mod:`~snaketrack.hardware.register_watch`) and stop on a
        value that differs from the joint map: torque off, the stop latches, :class:`ConfigMismatch` is
        raised naming the joint and register. ``timeout``: seconds to wait for the replies (default the
        tick's ``bus.reply_timeout_s``); a batch that misses a reply is asked again at the next check.
        Does nothing while the servos are not enabled. Returns True when a batch was read and matched."""
        if not self.scaling.due() or not self.bus.enabled:
            return False
        self._check_estop()
        wait = self.bus.config.bus.reply_timeout_s if timeout is None else timeout
        try:
            values = self.bus.read_registers(self.scaling.joint_names, self.scaling.register, timeout=wait)
        except ServoTimeout as exc:
            self.scaling.missed_reply()
            log.debug("scaling register check: %s", exc)
            return False
        problem = self.scaling.compare(values)
        if problem is not None:
            self._trip(problem)
        return True

    def estop(self, reason: str = "emergency stop requested") -> None:
        """Turn the torque off and latch the stop. Thread-safe, idempotent; never raises."""
        with self._lock:
            if self._estop_reason is None:
                self._estop_reason = reason
                log.error("emergency stop: %s", reason)
        self.torque_off()

    def reset_estop(self) -> None:
        """Unlatch the emergency stop; call :meth:`enable` to continue."""
        with self._lock:
            self._estop_reason = None

    def torque_off(self, *, force: bool = False) -> Feedback | None:
        """Disable every servo, best effort (logs, never raises). None if the bus is already closed. When
        every servo already confirmed a torque-off since the last enable or tick, nothing is sent again
        (unless ``force``) and the feedback of that confirmed torque-off is returned."""
        if self.bus.closed:
            return None
        if self.bus.torque_off_confirmed and not force:
            return self.bus.feedback
        try:
            return self.bus.disable()
        except Exception:  # noqa: BLE001 - an exit path: keep going
            log.exception("torque off failed")
            return None

    def shutdown(self) -> None:
        """Torque off, stop the watchdog, restore signal handlers. Safe to call twice."""
        if self._closed:
            return
        self._shutting_down = True
        try:
            # Stop the watchdog first so that it cannot race this torque-off (or the bus closing after it).
            self._stop.set()
            if self._watchdog is not None and self._watchdog is not threading.current_thread():
                self._watchdog.join(timeout=1.0)
            self.torque_off()  # nothing is sent if every servo already confirmed a torque-off
        finally:
            self._closed = True
            self._restore_signal_handlers()

    def __enter__(self) -> SafetyGuard:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.shutdown()

    # ---------------------------------------------------------------- internals

    def _check_estop(self) -> None:
        if self._estop_reason is not None:
            raise EmergencyStop(
                f"emergency stop latched ({self._estop_reason}); torque is off. "
                f"Fix the cause, then reset_estop() and enable()"
            )

    def _trip(self, error: ServoError) -> NoReturn:
        self.estop(f"{type(error).__name__}: {error}")
        raise error

    def _check_feedback(self, fb: Feedback) -> None:
        for err in fb.errors:
            if isinstance(err, ServoFault | BusSendError):
                self._trip(err)
        problem = self.monitor.check(fb)
        if problem is not None:
            self._trip(problem)
        for name, status, fresh in zip(fb.joint_names, fb.status, fb.fresh, strict=True):
            if fresh and status is mit.ServoStatus.DISABLED:
                self._trip(
                    ServoFault(
                        f"joint {name} left motor mode (reports DISABLED): power loss or reset?",
                        joint=name,
                        status=int(status),
                    )
                )
        # The bound: exchanges in a row without a valid reply (a stalled host misses none of them).
        limit = self.config.max_missed_replies
        if fb.missed is not None and int(fb.missed.max()) > limit:
            names = [n for n, m in zip(fb.joint_names, fb.missed, strict=True) if m > limit]
            self._trip(
                StaleFeedback(
                    f"no valid reply in {int(fb.missed.max())} exchanges in a row from {', '.join(names)} "
                    f"(safety.max_missed_replies = {limit})",
                    joint=names[0],
                )
            )
        # The backstop: seconds since the last valid reply (generous; see SafetyConfig.max_reply_age_s).
        if float(fb.age_s.max()) > self.config.max_reply_age_s:
            stale = fb.age_s > self.config.max_reply_age_s
            names = [n for n, s in zip(fb.joint_names, stale, strict=True) if s]
            self._trip(
                StaleFeedback(
                    f"no valid reply for more than {self.config.max_reply_age_s} s from {', '.join(names)} "
                    f"(safety.max_reply_age_s, the backstop)",
                    joint=names[0],
                )
            )

    def _watch(self) -> None:
        period = self.config.host_watchdog_s / 4
        while not self._stop.wait(period):
            idle = self._clock() - self._last_cycle
            if self.bus.enabled and not self.estopped and idle > self.config.host_watchdog_s:
                self.estop(
                    f"host watchdog: no cycle() for {idle:.3f} s (limit {self.config.host_watchdog_s} s)"
                )

    def _install_signal_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            log.warning("SafetyGuard created outside the main thread: SIGINT/SIGTERM handlers not installed")
            return
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous_handlers[signum] = signal.signal(signum, self._on_signal)

    def _restore_signal_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for signum, handler in self._previous_handlers.items():
            signal.signal(signum, handler)
        self._previous_handlers.clear()

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        if self._shutting_down:
            log.warning("%s ignored: the torque is being turned off", name)
            return
        with self._lock:
            if self._estop_reason is None:
                self._estop_reason = f"{name} received"
        self._shutting_down = True
        self._signal_received = name
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)
