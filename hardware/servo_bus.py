"""The servo bus: all joints' MIT servos behind one object, one batched CAN exchange per control tick.

Usage (the deploy loop; on the robot set ``[bus] interface = "socketcan"``, ``channel = "can0"``)::

    from snaketrack.hardware.servo_config import load_servo_config
    from snaketrack.hardware.servo_bus import ServoBus
    from snaketrack.hardware.safety import SafetyGuard
    from snaketrack.hardware.sim_servos import SimServos   # only without a robot

    config = load_servo_config()                          # hardware/servos.toml: j1..j8, head to tail
    with SimServos(config) as sim, ServoBus(config, log_path="run.log") as bus, SafetyGuard(bus) as guard:
        feedback = guard.enable()                         # torque on; feedback.position_rad: (8,) rad
        while running:
            feedback = guard.cycle(targets_rad)           # (8,) rad in joint order -> Feedback
            q, dq = feedback.position_rad, feedback.velocity_rad_s
    # leaving the with-block (normally, by exception, Ctrl-C or SIGTERM) turns the torque off

:class:`ServoBus` alone maps joint space to servo space, clamps to the joint limits and reports per-joint
problems in :attr:`Feedback.errors`; :class:`~snaketrack.hardware.safety.SafetyGuard` adds the rate limit,
NaN handling, stale-feedback checks, the host watchdog and the emergency stop, and raises.

Every wait has a timeout: one tick waits at most ``reply_timeout_s`` for replies; enable/disable/set_zero
take a ``timeout`` (s). ``shutdown()`` turns the torque off, may be called any number of times, and runs at
interpreter exit if it was not called.
"""

from __future__ import annotations

import atexit
import logging
import math
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.can_backend import open_bus
from snaketrack.hardware.servo_config import JointConfig, ServoConfig
from snaketrack.hardware.servo_errors import (
    BusClosed,
    BusSendError,
    InvalidCommand,
    MalformedFrame,
    NotEnabled,
    ServoError,
    ServoFault,
    ServoTimeout,
    UnknownServoId,
)

log = logging.getLogger(__name__)

_MAX_DRAIN = 1024
"""Most stale frames read (and dropped) before one exchange, so a flooded bus cannot stall a tick."""


@dataclass(frozen=True)
class Feedback:
    """All joints' state after one exchange, in joint order (head to tail). Arrays: shape (num_joints,),
    read-only. Position, velocity and torque are in joint space (sign and offset removed) and hold the last
    valid reply's values for a joint that did not answer this time (see ``fresh`` and ``age_s``)."""

    joint_names: tuple[str, ...]
    position_rad: np.ndarray
    """Joint positions (rad)."""
    velocity_rad_s: np.ndarray
    """Joint velocities (rad/s)."""
    torque_nm: np.ndarray
    """Joint torques the servos report (N m)."""
    status: tuple[mit.ServoStatus, ...]
    """Each servo's last reported status (``UNKNOWN`` for layouts without one, or before any reply)."""
    age_s: np.ndarray
    """Seconds since each joint's last valid reply (inf if it never answered)."""
    fresh: np.ndarray
    """True where the joint answered during this exchange (bool)."""
    errors: tuple[ServoError, ...]
    """What went wrong during this exchange: ServoTimeout, MalformedFrame, UnknownServoId, ServoFault,
    BusSendError. Empty on a clean exchange."""
    timestamp_s: float
    """``time.monotonic()`` when the exchange ended (s)."""
    reply_wait_s: float = 0.0
    """Seconds from the last command frame sent to the end of the exchange: the wait for the replies."""

    @property
    def ok(self) -> bool:
        """Every joint answered, no error was seen."""
        return bool(self.fresh.all()) and not self.errors

    @property
    def missing(self) -> tuple[str, ...]:
        """Names of the joints that did not answer during this exchange."""
        return tuple(n for n, f in zip(self.joint_names, self.fresh, strict=True) if not f)


@dataclass(frozen=True)
class BusStats:
    """Counters since the bus was opened."""

    exchanges: int = 0
    """Exchanges (ticks, enable/disable/set_zero) run."""
    frames_sent: int = 0
    replies: int = 0
    """Valid replies received in time."""
    missing_replies: int = 0
    """Expected replies that did not arrive before the timeout."""
    late_frames: int = 0
    """Frames found waiting at the start of an exchange (late replies of an earlier one); dropped."""
    malformed: int = 0
    """Frames that could not be decoded or named an unknown servo."""
    send_errors: int = 0


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


class ServoBus:
    """The joints' servos on one CAN bus. Thread-safe: one lock serialises every exchange.

    ``bus``: an already-open python-can bus to use instead of opening ``config.bus`` (tests pass wrappers
    with injected faults); the ServoBus then does not shut it down. ``log_path``: write every frame sent and
    received to this file, in the format of its suffix (``.log`` candump, ``.asc``, ``.blf``, ...; see
    ``can.Logger``).
    """

    def __init__(
        self,
        config: ServoConfig,
        *,
        bus: can.BusABC | None = None,
        log_path: str | Path | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self._joints: tuple[JointConfig, ...] = config.joints
        self._n = len(self._joints)
        self._clock = clock
        self._lock = threading.RLock()
        self._owns_bus = bus is None
        self._bus = open_bus(config.bus) if bus is None else bus
        self._writer: can.io.generic.MessageWriter | None = None
        if log_path is not None:
            try:
                self._writer = can.Logger(str(log_path))
            except Exception:
                if self._owns_bus:
                    self._bus.shutdown()
                raise
        self._closed = False
        self._enabled = False
        self._by_damiao_id = {
            j.can_id & 0xF: i
            for i, j in enumerate(self._joints)
            if j.model.reply_format is mit.ReplyFormat.DAMIAO
        }
        self._by_classic_id = {
            j.can_id: i for i, j in enumerate(self._joints) if j.model.reply_format is mit.ReplyFormat.CLASSIC
        }
        self._signs = config.signs
        self._offsets = config.offsets_rad
        self._lower = config.lower_rad
        self._upper = config.upper_rad
        self._kp = np.array([j.kp for j in self._joints])
        self._kd = np.array([j.kd for j in self._joints])
        # Servo-space state of the last valid reply per joint.
        self._pos = np.zeros(self._n)
        self._vel = np.zeros(self._n)
        self._tau = np.zeros(self._n)
        self._status = [mit.ServoStatus.UNKNOWN] * self._n
        self._last_reply = np.full(self._n, -math.inf)
        self._stats = BusStats()
        self._feedback = self._make_feedback(np.zeros(self._n, dtype=bool), [], self._clock())
        # A weak reference, so that registering for interpreter exit does not keep the bus alive.
        self._atexit = _weak_method(self.shutdown)
        atexit.register(self._atexit)

    # ---------------------------------------------------------------- public API

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.config.joint_names

    @property
    def enabled(self) -> bool:
        """True between a successful :meth:`enable` and the next :meth:`disable`."""
        return self._enabled

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def feedback(self) -> Feedback:
        """The feedback of the last exchange."""
        return self._feedback

    @property
    def stats(self) -> BusStats:
        return self._stats

    def enable(self, timeout: float = 0.1) -> Feedback:
        """Turn every servo's torque on and wait (at most ``timeout`` s) until each confirms.

        Raises :class:`ServoTimeout` naming the joints that did not answer, or :class:`ServoFault` for one
        that reports a fault or stays disabled; in both cases every servo is disabled again first.
        """
        with self._lock:
            self._check_open()
            self._last_reply[:] = -math.inf
            fb = self._exchange([mit.ENABLE_FRAME] * self._n, timeout)
            problem: ServoError | None = None
            if fb.missing:
                problem = ServoTimeout(
                    f"no reply to enable from {', '.join(fb.missing)} within {timeout} s; check power and "
                    f"wiring, and that the CAN ids match servos.toml",
                    joint=fb.missing[0],
                )
            else:
                for name, status in zip(self.joint_names, fb.status, strict=True):
                    if status.is_fault or status is mit.ServoStatus.DISABLED:
                        problem = ServoFault(
                            f"joint {name} did not enable: status {status.name}; clear_faults() once the "
                            f"cause is fixed",
                            joint=name,
                            status=int(status),
                        )
                        break
            if problem is not None:
                self.disable(timeout=timeout)
                raise problem
            self._enabled = True
            return fb

    def disable(self, timeout: float = 0.05) -> Feedback:
        """Turn every servo's torque off (limp). Never raises for a servo that does not answer: this runs on
        exit paths; look at the returned feedback's ``errors``. Safe to call when already disabled."""
        with self._lock:
            self._check_open()
            self._enabled = False
            return self._exchange([mit.DISABLE_FRAME] * self._n, timeout)

    def set_zero(self, timeout: float = 0.1) -> Feedback:
        """Make every servo's current position its zero (servo space). Servos must be disabled."""
        with self._lock:
            self._check_open()
            if self._enabled:
                raise ServoError("set_zero() while enabled would jump the joints; call disable() first")
            return self._exchange([mit.SET_ZERO_FRAME] * self._n, timeout)

    def clear_faults(self, timeout: float = 0.1) -> Feedback:
        """Clear latched faults (Damiao); servos stay disabled until :meth:`enable`."""
        with self._lock:
            self._check_open()
            self._enabled = False
            return self._exchange([mit.CLEAR_FAULT_FRAME] * self._n, timeout)

    def cycle(
        self,
        targets_rad: Sequence[float] | np.ndarray,
        *,
        velocity_rad_s: Sequence[float] | np.ndarray | None = None,
        torque_nm: Sequence[float] | np.ndarray | None = None,
        kp: Sequence[float] | np.ndarray | None = None,
        kd: Sequence[float] | np.ndarray | None = None,
        timeout: float | None = None,
    ) -> Feedback:
        """One control tick: send every joint its command, collect every reply, return the feedback.

        ``targets_rad``: joint positions (rad), shape (num_joints,), joint order; clamped to the joint limits.
        ``velocity_rad_s`` / ``torque_nm``: optional feed-forward (rad/s, N m); default 0.
        ``kp`` (N m/rad) / ``kd`` (N m s/rad): optional gains; default from the config.
        ``timeout``: seconds to wait for the replies; default ``config.bus.reply_timeout_s``.

        Raises :class:`InvalidCommand` (wrong shape, NaN/inf: nothing is sent), :class:`NotEnabled`,
        :class:`BusClosed`. Per-joint problems are reported in ``Feedback.errors``, not raised.
        """
        q = self._joint_array(targets_rad, "targets_rad")
        dq = self._joint_array(velocity_rad_s, "velocity_rad_s", default=0.0)
        tau = self._joint_array(torque_nm, "torque_nm", default=0.0)
        gains_p = self._kp if kp is None else self._joint_array(kp, "kp")
        gains_d = self._kd if kd is None else self._joint_array(kd, "kd")
        q = np.clip(q, self._lower, self._upper)
        servo_q = self._signs * q + self._offsets
        servo_dq = self._signs * dq
        servo_tau = self._signs * tau
        frames = [
            mit.encode_command(
                mit.MitCommand(
                    float(servo_q[i]),
                    float(servo_dq[i]),
                    float(gains_p[i]),
                    float(gains_d[i]),
                    float(servo_tau[i]),
                ),
                joint.model,
            )
            for i, joint in enumerate(self._joints)
        ]
        with self._lock:
            self._check_open()
            if not self._enabled:
                raise NotEnabled("cycle() while the servos are disabled; call enable() first")
            return self._exchange(frames, self.config.bus.reply_timeout_s if timeout is None else timeout)

    def shutdown(self) -> None:
        """Turn the torque off (if on), close the log and the bus. Safe to call any number of times."""
        with self._lock:
            if self._closed:
                return
            try:
                if self._enabled:
                    fb = self.disable()
                    if fb.missing:
                        log.warning("shutdown: no disable confirmation from %s", ", ".join(fb.missing))
            except Exception:  # noqa: BLE001 - an exit path: close everything regardless
                log.exception("shutdown: disabling the servos failed")
            finally:
                self._closed = True
                atexit.unregister(self._atexit)
                if self._writer is not None:
                    try:
                        self._writer.stop()
                    except Exception:  # noqa: BLE001
                        log.exception("shutdown: closing the CAN log failed")
                if self._owns_bus:
                    self._bus.shutdown()

    def __enter__(self) -> ServoBus:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.shutdown()

    # ---------------------------------------------------------------- internals

    def _check_open(self) -> None:
        if self._closed:
            raise BusClosed("the servo bus is shut down; open a new ServoBus")

    def _joint_array(self, values, name: str, default: float | None = None) -> np.ndarray:
        if values is None:
            return np.full(self._n, default)
        try:
            a = np.asarray(values, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidCommand(f"{name} must be {self._n} numbers in joint order: {exc}") from exc
        if a.shape != (self._n,):
            raise InvalidCommand(
                f"{name} must have shape ({self._n},) in joint order {self.joint_names}, got {a.shape}"
            )
        if not np.isfinite(a).all():
            bad = [n for n, ok in zip(self.joint_names, np.isfinite(a), strict=True) if not ok]
            raise InvalidCommand(f"{name} is NaN or inf for {', '.join(bad)}; nothing was sent")
        return a

    def _log_frame(self, msg: can.Message) -> None:
        if self._writer is not None:
            try:
                self._writer.on_message_received(msg)
            except Exception:  # noqa: BLE001 - logging must never stop control
                log.exception("writing the CAN log failed; logging stops")
                self._writer = None

    def _exchange(self, payloads: list[bytes], timeout: float) -> Feedback:
        """Send ``payloads[i]`` to joint i, then collect replies until all came or ``timeout`` s passed."""
        stats = self._stats
        late = self._drain()
        errors: list[ServoError] = []
        fresh = np.zeros(self._n, dtype=bool)
        expected = np.zeros(self._n, dtype=bool)
        sent = send_errors = 0
        for i, (joint, data) in enumerate(zip(self._joints, payloads, strict=True)):
            msg = can.Message(
                arbitration_id=joint.can_id,
                is_extended_id=False,
                data=data,
                is_rx=False,
                timestamp=time.time(),
            )
            try:
                self._bus.send(msg, timeout=timeout)
            except can.CanError as exc:
                send_errors += 1
                errors.append(
                    BusSendError(
                        f"sending to joint {joint.name} (id {joint.can_id}) failed: {exc}", joint=joint.name
                    )
                )
                continue
            sent += 1
            expected[i] = True
            self._log_frame(msg)
        replies = malformed = 0
        frames_out = time.perf_counter()  # a wall-clock duration, whatever clock the bus was given
        deadline = self._clock() + timeout
        while (expected & ~fresh).any():
            remaining = deadline - self._clock()
            if remaining <= 0:
                break
            try:
                msg = self._bus.recv(timeout=remaining)
            except can.CanError as exc:
                errors.append(ServoError(f"receiving failed: {exc}"))
                break
            if msg is None:
                break
            self._log_frame(msg)
            try:
                i = self._handle_reply(msg, fresh, errors)
            except MalformedFrame as exc:
                malformed += 1
                errors.append(exc)
                continue
            if i is not None:
                replies += 1
        missing = expected & ~fresh
        for i in np.flatnonzero(missing):
            j = self._joints[i]
            errors.append(
                ServoTimeout(
                    f"joint {j.name} (id {j.can_id}) did not answer within {timeout} s", joint=j.name
                )
            )
        now = self._clock()
        self._stats = BusStats(
            exchanges=stats.exchanges + 1,
            frames_sent=stats.frames_sent + sent,
            replies=stats.replies + replies,
            missing_replies=stats.missing_replies + int(missing.sum()),
            late_frames=stats.late_frames + late,
            malformed=stats.malformed + malformed,
            send_errors=stats.send_errors + send_errors,
        )
        self._feedback = self._make_feedback(
            fresh, errors, now, reply_wait_s=time.perf_counter() - frames_out
        )
        return self._feedback

    def _drain(self) -> int:
        """Read and drop frames that arrived between exchanges (late replies): they would otherwise be
        taken for answers to this exchange. Returns how many."""
        n = 0
        while n < _MAX_DRAIN:
            try:
                msg = self._bus.recv(timeout=0.0)
            except can.CanError:
                break
            if msg is None:
                break
            self._log_frame(msg)
            n += 1
        return n

    def _handle_reply(self, msg: can.Message, fresh: np.ndarray, errors: list[ServoError]) -> int | None:
        """Decode one frame into the per-joint state. Returns the joint index, or None if not a reply."""
        if msg.is_error_frame or msg.is_remote_frame:
            raise MalformedFrame(
                f"unexpected {'error' if msg.is_error_frame else 'remote'} frame id 0x{msg.arbitration_id:X}"
            )
        if msg.arbitration_id != self.config.bus.host_id:
            raise UnknownServoId(
                f"frame on CAN id 0x{msg.arbitration_id:X}, not the host id "
                f"0x{self.config.bus.host_id:X}: another node on the bus, or a mis-set MST_ID"
            )
        data = bytes(msg.data)
        if len(data) == 8 and self._by_damiao_id:
            table, key = self._by_damiao_id, data[0] & 0xF
        elif len(data) == 6 and self._by_classic_id:
            table, key = self._by_classic_id, data[0]
        else:
            raise MalformedFrame(
                f"reply of {len(data)} bytes ({data.hex(' ')}) matches no configured servo layout"
            )
        i = table.get(key)
        if i is None:
            raise UnknownServoId(f"reply names servo id {key}, which is not in the joint map")
        joint = self._joints[i]
        try:
            reply = mit.decode_reply(data, joint.model)
        except MalformedFrame as exc:
            raise MalformedFrame(f"joint {joint.name}: {exc}", joint=joint.name) from exc
        self._pos[i] = reply.position
        self._vel[i] = reply.velocity
        self._tau[i] = reply.torque
        self._status[i] = reply.status
        self._last_reply[i] = self._clock()
        if reply.status.is_fault and not fresh[i]:
            errors.append(
                ServoFault(
                    f"joint {joint.name} reports {reply.status.name}",
                    joint=joint.name,
                    status=int(reply.status),
                )
            )
        fresh[i] = True
        return i

    def _make_feedback(
        self, fresh: np.ndarray, errors: list[ServoError], now: float, reply_wait_s: float = 0.0
    ) -> Feedback:
        return Feedback(
            joint_names=self.joint_names,
            position_rad=_readonly(self._signs * (self._pos - self._offsets)),
            velocity_rad_s=_readonly(self._signs * self._vel),
            torque_nm=_readonly(self._signs * self._tau),
            status=tuple(self._status),
            age_s=_readonly(now - self._last_reply),
            fresh=_readonly(fresh),
            errors=tuple(errors),
            timestamp_s=now,
            reply_wait_s=reply_wait_s,
        )


def _weak_method(method: Callable[[], None]) -> Callable[[], None]:
    ref = weakref.WeakMethod(method)

    def call() -> None:
        bound = ref()
        if bound is not None:
            bound()

    return call
