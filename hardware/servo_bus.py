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
the command limits, NaN handling, the feedback checks, the host watchdog and the emergency stop, and raises.

Routing: a reply is credited to a joint only if it arrives on the joint's reply id (``servos.toml``:
``reply_id``, Damiao MST_ID; CubeMars: 0x00 + drive id) *and* names the joint's servo id (the id byte;
Damiao: its low nibble). Anything else is reported (UnknownServoId / MalformedFrame) and never credited.

Late replies: the MIT protocol has no sequence number. Frames waiting before an exchange are dropped; after
a joint missed its reply, none of its replies is trusted until ``BusConfig.late_reply_s`` after that
deadline (each dropped one counts in ``BusStats.late_replies``), so a reply to an earlier command is not
taken as fresh. At the deadline the exchange still reads, without waiting, the frames already there: a
host that was descheduled around the deadline (a loaded machine) finds its replies waiting, and those of
joints that owed no earlier reply are credited (``BusStats.read_late``); for a joint that still might
owe one, a reply read after the deadline is dropped.

Start-up: the first :meth:`ServoBus.enable` runs :meth:`ServoBus.start_up`
(:mod:`~snaketrack.hardware.startup_check`): the servo-side watchdog is written (Damiao TIMEOUT) and the
servos' settings read back; a mismatch refuses to enable, naming the register.

Every wait has a timeout: one tick waits at most ``reply_timeout_s`` for replies; enable/disable/set_zero
and register access take a ``timeout`` (s; default the larger of 0.1 s and ``reply_timeout_s``).
``shutdown()`` turns the torque off unless every servo already confirmed it off, may be called any number
of times, and runs at interpreter exit if it was not called. The ``log_path`` CAN log is written in time
order (:mod:`~snaketrack.hardware.can_log`).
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

from snaketrack.hardware import damiao_registers as regs
from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.can_backend import open_bus
from snaketrack.hardware.can_log import FrameLog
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
from snaketrack.hardware.startup_check import run_start_up

log = logging.getLogger(__name__)

_MAX_DRAIN = 1024
"""Most stale frames read (and dropped) before one exchange, so a flooded bus cannot stall a tick."""

MIN_COMMAND_TIMEOUT_S = 0.1
"""Shortest default wait (s) of enable/disable/set_zero/clear_faults and register access."""

JointSelection = Sequence[str | int] | None
"""Joints by name ("j3") or index, or None for all."""


@dataclass(frozen=True)
class Feedback:
    """All joints' state after one exchange, in joint order (head to tail). Arrays: shape (num_joints,),
    read-only. Position, velocity, torque and temperatures are in joint space (sign and offset removed) and
    hold the last valid reply's values for a joint that did not answer this time (see ``fresh`` and
    ``age_s``)."""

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
    """Seconds since each joint's last valid state reply (inf if it never answered; register replies do not
    count)."""
    fresh: np.ndarray
    """True where the joint answered the command of this exchange (bool). A reply presumed to answer an
    earlier command (see ``BusConfig.late_reply_s``) does not count."""
    errors: tuple[ServoError, ...]
    """What went wrong during this exchange: ServoTimeout, MalformedFrame, UnknownServoId, ServoFault,
    BusSendError. Empty on a clean exchange."""
    timestamp_s: float
    """``time.monotonic()`` (or the bus's clock) when the exchange ended (s)."""
    reply_wait_s: float = 0.0
    """Seconds from the last command frame sent to the end of the exchange: the wait for the replies."""
    t_mos_c: np.ndarray | None = None
    """MOSFET temperature (degC), NaN where the layout has none (CubeMars, classic) or before any reply."""
    t_rotor_c: np.ndarray | None = None
    """Rotor / motor temperature (degC), NaN where the layout has none (classic) or before any reply."""
    error_code: tuple[int | None, ...] = ()
    """Each CubeMars servo's last error code (``mit_protocol.AkFault``; 0 = none); None for other layouts."""
    missed: np.ndarray | None = None
    """Per joint: how many exchanges in a row, up to and including this one, asked the joint and got no
    valid reply from it (0 where it answered this one). Counted in exchanges, not seconds, so a host that
    stalls between ticks does not look like a silent servo (the safety guard's stale check,
    ``SafetyConfig.max_missed_replies``). Exchanges that did not ask the joint, and register exchanges
    (which ask for no state), leave its count as it was.
    None in a Feedback not made by a :class:`ServoBus`."""

    @property
    def ok(self) -> bool:
        """Every joint answered, no error was seen."""
        return bool(self.fresh.all()) and not self.errors

    @property
    def missing(self) -> tuple[str, ...]:
        """Names of the joints that did not answer during this exchange."""
        return tuple(n for n, f in zip(self.joint_names, self.fresh, strict=True) if not f)

    @property
    def temperature_c(self) -> np.ndarray:
        """The hotter of each servo's MOSFET and rotor temperatures (degC), NaN where neither is known."""
        n = len(self.joint_names)
        mos = np.full(n, np.nan) if self.t_mos_c is None else self.t_mos_c
        rotor = np.full(n, np.nan) if self.t_rotor_c is None else self.t_rotor_c
        return np.fmax(mos, rotor)


@dataclass(frozen=True)
class BusStats:
    """Counters since the bus was opened."""

    exchanges: int = 0
    """Exchanges (ticks, enable/disable/set_zero, register batches) run."""
    frames_sent: int = 0
    replies: int = 0
    """Valid replies received in time and credited to their command."""
    missing_replies: int = 0
    """Expected replies that did not arrive before the timeout."""
    late_frames: int = 0
    """Frames found waiting at the start of an exchange (late replies of an earlier one); dropped."""
    late_replies: int = 0
    """Replies dropped because they answered an earlier command: found waiting before a send, or the first
    reply of a joint that still owed one (``BusConfig.late_reply_s``), also when read after the deadline."""
    malformed: int = 0
    """Frames that could not be decoded or named an unknown servo."""
    send_errors: int = 0
    read_late: int = 0
    """Valid replies (counted in ``replies`` too) that the host read only after the exchange's deadline, from
    joints that owed no earlier reply: a host descheduled around the deadline finds them waiting, and they
    answer this exchange's command, so they are credited rather than missed."""


@dataclass(frozen=True)
class _Exchange:
    """What one exchange saw, before it becomes a :class:`Feedback`."""

    fresh: np.ndarray
    errors: list[ServoError]
    reply_wait_s: float
    registers: dict[int, regs.RegisterFrame]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


class ServoBus:
    """The joints' servos on one CAN bus. Thread-safe: one lock serialises every exchange.

    ``bus``: an already-open python-can bus to use instead of opening ``config.bus`` (tests pass wrappers
    with injected faults); the ServoBus then does not shut it down. ``log_path``: write every frame sent and
    received to this file, in time order, in the format of its suffix (``.log`` candump, ``.asc``, ``.blf``,
    ...; see :mod:`~snaketrack.hardware.can_log`). ``clock``: seconds, monotonic (reply ages, deadlines).
    ``real_wait_s``: bound each exchange's wait for replies by this many wall-clock seconds instead of by
    ``clock``: for a lockstep simulation, whose clock stands still during an exchange (deadlines, ages and
    late-reply windows stay on ``clock``). Generous there, so that simulated servos starved of CPU on a
    loaded machine are not taken for silent ones; None (the robot): the exchange's own timeout on ``clock``.
    ``defer_log``: create the ``log_path`` file only at :meth:`start_log` (the frames before it are kept and
    written then); a bus shut down before that leaves no file (a run refused in its pre-flight).
    """

    def __init__(
        self,
        config: ServoConfig,
        *,
        bus: can.BusABC | None = None,
        log_path: str | Path | None = None,
        clock: Callable[[], float] = time.monotonic,
        real_wait_s: float | None = None,
        defer_log: bool = False,
    ) -> None:
        if real_wait_s is not None and not (math.isfinite(real_wait_s) and real_wait_s > 0):
            raise ServoError(f"real_wait_s must be a positive number of seconds or None, got {real_wait_s!r}")
        self.config = config
        self._real_wait_s = real_wait_s
        self._joints: tuple[JointConfig, ...] = config.joints
        self._n = len(self._joints)
        self._clock = clock
        self._lock = threading.RLock()
        self._owns_bus = bus is None
        self._bus = open_bus(config.bus) if bus is None else bus
        try:
            self._log = FrameLog(log_path, deferred=defer_log)
        except Exception:
            if self._owns_bus:
                self._bus.shutdown()
            raise
        self._closed = False
        self._enabled = False
        self._needs_disable = False
        self._started: set[int] = set()  # joints whose start-up handshake passed
        self._reply_ids = config.reply_ids
        routes: dict[int, list[int]] = {}
        for i, rid in enumerate(self._reply_ids):
            routes.setdefault(rid, []).append(i)
        self._routes = {rid: tuple(v) for rid, v in routes.items()}
        self._signs = config.signs
        self._offsets = config.offsets_rad
        self._lower = config.lower_rad
        self._upper = config.upper_rad
        self._kp = np.array([j.kp for j in self._joints])
        self._kd = np.array([j.kd for j in self._joints])
        self._zeros = _readonly(np.zeros(self._n))  # the default feed-forwards, never written
        # Servo-space state of the last valid reply per joint.
        self._pos = np.zeros(self._n)
        self._vel = np.zeros(self._n)
        self._tau = np.zeros(self._n)
        self._t_mos = np.full(self._n, np.nan)
        self._t_rotor = np.full(self._n, np.nan)
        self._status = [mit.ServoStatus.UNKNOWN] * self._n
        self._error_code: list[int | None] = [None] * self._n
        self._last_reply = np.full(self._n, -math.inf)
        self._missed = np.zeros(self._n, dtype=np.int64)  # exchanges in a row without a valid reply
        # Until when (clock s) a joint that missed its reply may still send it late (-inf: it owes none).
        self._owed_until = np.full(self._n, -math.inf)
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
        """True between a successful :meth:`enable` of all joints and the next :meth:`disable`."""
        return self._enabled

    @property
    def torque_off_confirmed(self) -> bool:
        """True when no servo may be enabled: nothing was enabled since the bus opened, or every servo
        confirmed the last full :meth:`disable`. Exit paths skip a second torque-off when this is True."""
        return not self._needs_disable

    @property
    def started_up(self) -> bool:
        """True once :meth:`start_up` passed for every joint (servo-side watchdogs set, settings match)."""
        return len(self._started) == self._n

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

    def joint_index(self, joint: str | int) -> int:
        """Index of a joint given by name ("j3"), or by index; raises :class:`ServoError` naming the joints."""
        if isinstance(joint, str):
            try:
                return self.joint_names.index(joint)
            except ValueError:
                raise ServoError(
                    f"no joint {joint!r}; the joints are {', '.join(self.joint_names)}"
                ) from None
        if not 0 <= joint < self._n:
            raise ServoError(f"joint index {joint} out of range 0..{self._n - 1}")
        return int(joint)

    def start_log(self) -> None:
        """Create the deferred CAN log file (``defer_log``) and write the frames so far. Raises OSError when
        the file cannot be created."""
        with self._lock:
            self._log.start()

    def default_timeout(self, timeout: float | None) -> float:
        """``timeout``, or the default wait of commands and register access: the larger of
        :data:`MIN_COMMAND_TIMEOUT_S` and the tick's reply timeout (s)."""
        return max(MIN_COMMAND_TIMEOUT_S, self.config.bus.reply_timeout_s) if timeout is None else timeout

    def start_up(
        self, timeout: float | None = None, *, joints: JointSelection = None
    ) -> dict[str, dict[str, float | int]]:
        """The start-up handshake (:mod:`~snaketrack.hardware.startup_check`) of all joints or ``joints``:
        write the servo-side watchdog and read back each servo's settings. Raises
        :class:`~snaketrack.hardware.servo_errors.ConfigMismatch` naming the joint and register that differ
        (the servos are disabled first). Returns what was read, by joint name and register name."""
        with self._lock:
            self._check_open()
            chosen = self._select(joints)
            report = run_start_up(self, self.default_timeout(timeout), chosen)
            self._started.update(chosen)
            return report

    def enable(
        self, timeout: float | None = None, *, joints: JointSelection = None, start_up: bool = True
    ) -> Feedback:
        """Turn the servos' torque on (all, or ``joints``) and wait (at most ``timeout`` s) until each
        confirms. The first call runs :meth:`start_up` first unless ``start_up`` is False.

        Raises :class:`ServoTimeout` naming the joints that did not answer, :class:`ServoFault` for one
        that reports a fault or stays disabled, or ``ConfigMismatch`` from the start-up; in each case every
        servo is disabled again first. Only enabling all joints allows :meth:`cycle`.
        """
        timeout = self.default_timeout(timeout)
        with self._lock:
            self._check_open()
            chosen = self._select(joints)
            if start_up and not self._started.issuperset(chosen):
                self.start_up(timeout, joints=chosen)
            self._last_reply[chosen] = -math.inf
            self._needs_disable = True
            fb = self._exchange([(i, mit.ENABLE_FRAME) for i in chosen], timeout)
            problem: ServoError | None = None
            missing = [self.joint_names[i] for i in chosen if not fb.fresh[i]]
            if missing:
                problem = ServoTimeout(
                    f"no reply to enable from {', '.join(missing)} within {timeout} s; check power and "
                    f"wiring, and that the CAN ids and reply ids match servos.toml (`snaketrack servos scan`)",
                    joint=missing[0],
                )
            else:
                for i in chosen:
                    name, status, code = self.joint_names[i], fb.status[i], fb.error_code[i]
                    if status.is_fault or status is mit.ServoStatus.DISABLED:
                        problem = ServoFault(
                            f"joint {name} did not enable: status {status.name}; clear_faults() "
                            f"(`snaketrack servos clear-faults {name}`) once the cause is fixed",
                            joint=name,
                            status=int(status),
                        )
                        break
                    if code:
                        problem = ServoFault(
                            f"joint {name} did not enable: error {mit.AkFault.describe(code)}; fix the cause "
                            f"and power-cycle the servo",
                            joint=name,
                            error_code=code,
                        )
                        break
            if problem is not None:
                self.disable(timeout=timeout)
                raise problem
            self._enabled = len(chosen) == self._n
            return fb

    def disable(self, timeout: float | None = None, *, joints: JointSelection = None) -> Feedback:
        """Turn the servos' torque off (limp; all, or ``joints``). Never raises for a servo that does not
        answer: this runs on exit paths; look at the returned feedback's ``errors``. Safe to call when
        already disabled."""
        timeout = self.default_timeout(timeout)
        with self._lock:
            self._check_open()
            chosen = self._select(joints)
            self._enabled = False
            fb = self._exchange([(i, mit.DISABLE_FRAME) for i in chosen], timeout)
            if len(chosen) == self._n and fb.fresh.all():
                self._needs_disable = False
            return fb

    def set_zero(self, timeout: float | None = None, *, joints: JointSelection = None) -> Feedback:
        """Make the servos' current position their zero (servo space). Servos must be disabled."""
        timeout = self.default_timeout(timeout)
        with self._lock:
            self._check_open()
            if self._enabled:
                raise ServoError("set_zero() while enabled would jump the joints; call disable() first")
            return self._exchange([(i, mit.SET_ZERO_FRAME) for i in self._select(joints)], timeout)

    def clear_faults(self, timeout: float | None = None, *, joints: JointSelection = None) -> Feedback:
        """Clear latched faults of the Damiao servos (all, or ``joints``); they stay disabled until
        :meth:`enable`. Never sent to CubeMars or classic servos: their firmware knows no clear-fault frame
        and would read ``FF*7 FB`` as a full-scale command (power-cycle them instead)."""
        timeout = self.default_timeout(timeout)
        with self._lock:
            self._check_open()
            chosen = self._damiao(joints)
            self._enabled = False
            return self._exchange([(i, mit.CLEAR_FAULT_FRAME) for i in chosen], timeout)

    def read_registers(
        self, joints: JointSelection, register: int, timeout: float | None = None
    ) -> dict[str, int | float]:
        """Read Damiao register ``register`` (a :class:`~snaketrack.hardware.damiao_registers.Register`) of
        ``joints`` (None: every Damiao joint) in one batch. Returns values by joint name. Raises
        :class:`ServoTimeout` naming the joints that did not answer, ServoError for a non-Damiao joint."""
        requests = [(i, regs.encode_read(self._joints[i].can_id, register)) for i in self._damiao(joints)]
        return self._register_batch(requests, regs.RegisterOp.READ, register, timeout)

    def write_registers(
        self, joints: JointSelection, register: int, value: int | float, timeout: float | None = None
    ) -> dict[str, int | float]:
        """Write ``value`` into Damiao register ``register`` (RAM) of ``joints``; returns the value each
        servo echoes. The servos must be disabled."""
        if self._enabled:
            raise ServoError("register writes while enabled are refused; call disable() first")
        requests = [
            (i, regs.encode_write(self._joints[i].can_id, register, value)) for i in self._damiao(joints)
        ]
        return self._register_batch(requests, regs.RegisterOp.WRITE, register, timeout)

    def save_registers(self, joints: JointSelection, timeout: float | None = None) -> dict[str, int | float]:
        """Store every register of ``joints`` in flash (Damiao 0xAA); returns each servo's answer (1: saved).
        The servos must be disabled. Flash has limited write cycles: save once after a change, not at every
        start."""
        if self._enabled:
            raise ServoError("saving registers while enabled is refused; call disable() first")
        requests = [(i, regs.encode_save(self._joints[i].can_id)) for i in self._damiao(joints)]
        return self._register_batch(requests, regs.RegisterOp.SAVE, None, timeout)

    def send_and_collect(
        self, frames: Sequence[can.Message], timeout: float | None = None
    ) -> list[can.Message]:
        """Bench tools only (``snaketrack servos scan``): send ``frames`` as they are, then return every frame
        received within ``timeout`` s, unrouted (logged like any exchange). Nothing is credited to a joint."""
        timeout = self.default_timeout(timeout)
        with self._lock:
            self._check_open()
            self._drain()
            for msg in frames:
                msg.timestamp = time.time()
                self._bus.send(msg, timeout=timeout)
                self._log.add(msg)
            got: list[can.Message] = []
            deadline = self._clock() + timeout
            while (remaining := deadline - self._clock()) > 0:
                msg = self._bus.recv(timeout=remaining)
                if msg is None:
                    break
                self._log.add(msg)
                got.append(msg)
            self._log.flush()
            return got

    def describe_frame(self, msg: can.Message) -> str:
        """What a received frame is, in words: the joint it would be credited to and its decoded state, or
        why it would not be (bench tools)."""
        try:
            i, reply = self._route(msg)
        except MalformedFrame as exc:
            data = bytes(msg.data)
            if regs.is_register_frame(data):
                frame = regs.decode(data)
                return f"register {frame.op.name} reply of servo id {frame.can_id}: {_register_name(frame.rid)} = {frame.value}"
            return f"not credited: {exc}"
        joint = self._joints[i]
        q = joint.to_joint(reply.position)
        parts = [
            f"{joint.name} ({joint.model.name}, id {joint.can_id})",
            f"{q:+.3f} rad",
            f"{reply.torque:+.2f} N m",
        ]
        if reply.status is not mit.ServoStatus.UNKNOWN:
            parts.append(f"status {reply.status.name}")
        temps = [f"{t:.0f}" for t in (reply.t_mos, reply.t_rotor) if t is not None]
        if temps:
            parts.append("/".join(temps) + " degC")
        if reply.error_code is not None:
            parts.append(f"error {mit.AkFault.describe(reply.error_code)}")
        return ", ".join(parts)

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
        The per-joint command limits (kp, kd, feed-forward) are the safety guard's job; this layer only keeps
        each field inside the servo's range.

        Raises :class:`InvalidCommand` (wrong shape, NaN/inf: nothing is sent), :class:`NotEnabled`,
        :class:`BusClosed`. Per-joint problems are reported in ``Feedback.errors``, not raised.
        """
        q = self._joint_array(targets_rad, "targets_rad")
        dq = self._joint_array(velocity_rad_s, "velocity_rad_s", default=0.0)
        tau = self._joint_array(torque_nm, "torque_nm", default=0.0)
        gains_p = self._kp if kp is None else self._joint_array(kp, "kp")
        gains_d = self._kd if kd is None else self._joint_array(kd, "kd")
        q = np.clip(q, self._lower, self._upper)
        servo_q = (self._signs * q + self._offsets).tolist()
        servo_dq = (self._signs * dq).tolist()
        servo_tau = (self._signs * tau).tolist()
        kps, kds = gains_p.tolist(), gains_d.tolist()
        frames = [
            (i, mit.encode_command_values(servo_q[i], servo_dq[i], kps[i], kds[i], servo_tau[i], joint.model))
            for i, joint in enumerate(self._joints)
        ]
        with self._lock:
            self._check_open()
            if not self._enabled:
                raise NotEnabled("cycle() while the servos are disabled; call enable() first")
            self._needs_disable = True
            return self._exchange(frames, self.config.bus.reply_timeout_s if timeout is None else timeout)

    def shutdown(self) -> None:
        """Turn the torque off (unless already confirmed off), close the log and the bus. Safe to call any
        number of times."""
        with self._lock:
            if self._closed:
                return
            try:
                if self._needs_disable:
                    fb = self.disable()
                    if fb.missing:
                        log.warning("shutdown: no disable confirmation from %s", ", ".join(fb.missing))
            except Exception:  # noqa: BLE001 - an exit path: close everything regardless
                log.exception("shutdown: disabling the servos failed")
            finally:
                self._closed = True
                atexit.unregister(self._atexit)
                self._log.close()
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

    def _select(self, joints: JointSelection) -> list[int]:
        if joints is None:
            return list(range(self._n))
        return sorted({self.joint_index(j) for j in joints})

    def _damiao(self, joints: JointSelection) -> list[int]:
        if joints is None:
            return [i for i, j in enumerate(self._joints) if j.model.reply_format is mit.ReplyFormat.DAMIAO]
        chosen = self._select(joints)
        for i in chosen:
            j = self._joints[i]
            if j.model.reply_format is not mit.ReplyFormat.DAMIAO:
                raise ServoError(
                    f"joint {j.name} is a {j.model.name} ({j.model.reply_format.value} layout): only Damiao "
                    f"servos have the register protocol and the clear-fault frame; set a CubeMars servo up "
                    f"with CubeMars' R-Link tool, and power-cycle it to clear a fault"
                )
        return chosen

    def _joint_array(self, values, name: str, default: float | None = None) -> np.ndarray:
        if values is None:
            return self._zeros if default == 0.0 else np.full(self._n, default)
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

    def _register_batch(
        self,
        requests: list[tuple[int, bytes]],
        op: regs.RegisterOp,
        register: int | None,
        timeout: float | None,
    ) -> dict[str, int | float]:
        timeout = self.default_timeout(timeout)
        with self._lock:
            self._check_open()
            if not requests:
                return {}
            ex = self._run_exchange(
                requests, timeout, arbitration_id=regs.REGISTER_FRAME_ID, register=(op, register)
            )
            self._feedback = self._make_feedback(ex.fresh, ex.errors, self._clock(), ex.reply_wait_s)
            missing = [self.joint_names[i] for i, _ in requests if i not in ex.registers]
            if missing:
                what = "save" if op is regs.RegisterOp.SAVE else f"register {_register_name(register)}"
                seen = [str(e) for e in ex.errors if not isinstance(e, ServoTimeout)][:3]
                raise ServoTimeout(
                    f"no reply to the {what} request from {', '.join(missing)} within {timeout} s; check power, "
                    f"that the servo is a Damiao, and its ESC_ID/MST_ID (`snaketrack servos scan`)"
                    + (f". Seen instead: {'; '.join(seen)}" if seen else ""),
                    joint=missing[0],
                )
            if op is regs.RegisterOp.SAVE:
                return {self.joint_names[i]: ex.registers[i].rid for i, _ in requests}  # 1: saved
            return {self.joint_names[i]: ex.registers[i].value for i, _ in requests}

    def _exchange(self, payloads: list[tuple[int, bytes]], timeout: float) -> Feedback:
        """Send ``payload`` to joint i for each ``(i, payload)``, then collect replies until all came or
        ``timeout`` s passed."""
        ex = self._run_exchange(payloads, timeout)
        self._feedback = self._make_feedback(ex.fresh, ex.errors, self._clock(), ex.reply_wait_s)
        return self._feedback

    def _run_exchange(
        self,
        payloads: list[tuple[int, bytes]],
        timeout: float,
        *,
        arbitration_id: int | None = None,
        register: tuple[regs.RegisterOp, int | None] | None = None,
    ) -> _Exchange:
        stats = self._stats
        late_frames, late_replies = self._drain()
        errors: list[ServoError] = []
        # Per-joint flags as Python lists (indexed once per frame, twice a tick: numpy's per-element access
        # costs more than the work), arrays again at the end.
        fresh = [False] * self._n
        expected = [False] * self._n
        paid = [False] * self._n  # consumed a presumed-late reply during this exchange
        registers: dict[int, regs.RegisterFrame] = {}
        sent = send_errors = 0
        asked = [False] * self._n
        for i, data in payloads:
            joint = self._joints[i]
            asked[i] = True
            msg = can.Message(
                arbitration_id=joint.can_id if arbitration_id is None else arbitration_id,
                is_extended_id=False,
                data=data,
                is_rx=False,
            )
            msg.timestamp = time.time()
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
            self._log.add(msg)
        replies = malformed = read_late = swept = 0
        frames_out = time.perf_counter()  # a wall-clock duration, whatever clock the bus was given
        deadline = self._clock() + timeout
        real_deadline = None if self._real_wait_s is None else time.monotonic() + self._real_wait_s
        # Joints whose late-reply window closed before this exchange: any reply of theirs from now on
        # answers this exchange's command, however late the host reads it.
        owes_nothing = (self._owed_until < deadline - timeout).tolist()
        owed_until = self._owed_until.tolist()
        pending = sent  # joints sent a command and not yet answered
        while pending:
            if real_deadline is None:
                remaining = deadline - self._clock()
            else:
                remaining = real_deadline - time.monotonic()
            if remaining <= 0:
                # Past the deadline: still read what is already waiting, without waiting for more. A host
                # that was descheduled around the deadline finds its replies there; they are not missed.
                if swept >= _MAX_DRAIN:
                    break
                swept += 1
            try:
                msg = self._bus.recv(timeout=max(0.0, remaining))
            except can.CanError as exc:
                errors.append(ServoError(f"receiving failed: {exc}"))
                break
            if msg is None:
                break
            self._log.add(msg)
            now = self._clock()
            try:
                if register is not None:
                    i = self._handle_register_reply(msg, register, expected, registers)
                    if i is not None:
                        fresh[i] = True
                        replies += 1
                        pending -= 1
                    continue
                i, reply = self._route(msg)
            except MalformedFrame as exc:
                malformed += 1
                errors.append(exc)
                owners = self._routes.get(msg.arbitration_id, ())
                if len(owners) == 1:
                    paid[owners[0]] = True  # its own reply id: it answered, badly; no late reply to expect
                continue
            if now > deadline:
                if not owes_nothing[i]:
                    # Read after the deadline from a joint that may still send an earlier, late reply: it
                    # cannot be told from that one (no sequence number); consumed, not trusted.
                    late_replies += 1
                    paid[i] = True
                    self._owed_until[i] = owed_until[i] = -math.inf
                    continue
                read_late += 1  # the host read it late (it was waiting): it answers this command
            if now <= owed_until[i]:
                # The joint missed a reply and that reply may still be on its way. The MIT protocol carries
                # no sequence number, so no reply of this joint is trusted until the window has passed.
                late_replies += 1
                paid[i] = True
                continue
            if fresh[i] or not expected[i]:
                late_replies += 1  # a second reply in one exchange, or one nobody asked for
                continue
            self._store(i, reply, errors)
            fresh[i] = True
            replies += 1
            pending -= 1
        fresh_joints = np.array(fresh)
        missing = np.array(expected) & ~fresh_joints
        owe_until = deadline + self.config.bus.late_reply_window_s
        for i in np.flatnonzero(missing):
            j = self._joints[i]
            # A register reply missed while enabled (the scaling re-read between ticks) may still come,
            # on the reply id the state replies use: no reply of that joint is trusted until the window
            # has passed, as after a missed state reply.
            if (register is None or self._enabled) and not paid[i]:
                self._owed_until[i] = owe_until
            errors.append(
                ServoTimeout(
                    f"joint {j.name} (id {j.can_id}) did not answer within {timeout} s", joint=j.name
                )
            )
        # A joint asked and not answered (no reply, a late or malformed one, a failed send) misses one more.
        # Register exchanges ask for no state: a servo that answers them says nothing about its state
        # replies, so they leave the count (and the reply ages) as they were.
        if register is None:
            self._missed = np.where(fresh_joints, 0, self._missed + np.array(asked))
        self._log.flush()
        self._stats = BusStats(
            exchanges=stats.exchanges + 1,
            frames_sent=stats.frames_sent + sent,
            replies=stats.replies + replies,
            missing_replies=stats.missing_replies + int(missing.sum()),
            late_frames=stats.late_frames + late_frames,
            late_replies=stats.late_replies + late_replies,
            malformed=stats.malformed + malformed,
            send_errors=stats.send_errors + send_errors,
            read_late=stats.read_late + read_late,
        )
        return _Exchange(fresh_joints, errors, time.perf_counter() - frames_out, registers)

    def _drain(self) -> tuple[int, int]:
        """Read and drop frames that arrived between exchanges (late replies): they would otherwise be
        taken for answers to this exchange. A drained reply of a joint pays what that joint owed. Returns
        (frames drained, of which replies credited to a joint)."""
        n = credited = 0
        while n < _MAX_DRAIN:
            try:
                msg = self._bus.recv(timeout=0.0)
            except can.CanError:
                break
            if msg is None:
                break
            self._log.add(msg)
            n += 1
            for i in self._routes.get(msg.arbitration_id, ()):
                if mit.names_servo(bytes(msg.data), self._joints[i].model, self._joints[i].can_id):
                    self._owed_until[i] = -math.inf
                    credited += 1
                    break
        return n, credited

    def _route(self, msg: can.Message) -> tuple[int, mit.MitReply]:
        """The joint a state reply belongs to and its decoded content. A reply is credited only if it came
        on the joint's reply id *and* names the joint's servo id. Raises :class:`MalformedFrame` /
        :class:`UnknownServoId` otherwise."""
        if msg.is_error_frame or msg.is_remote_frame:
            raise MalformedFrame(
                f"unexpected {'error' if msg.is_error_frame else 'remote'} frame id 0x{msg.arbitration_id:X}"
            )
        data = bytes(msg.data)
        candidates = self._routes.get(msg.arbitration_id)
        if not candidates:
            raise UnknownServoId(
                f"frame on CAN id 0x{msg.arbitration_id:X} ({data.hex(' ')}), which is no joint's reply id "
                f"(reply ids {sorted(self._routes)}): another node on the bus, or a servo whose reply id "
                f"(Damiao MST_ID) differs from servos.toml; `snaketrack servos scan` lists who answers"
            )
        for i in candidates:
            joint = self._joints[i]
            if mit.names_servo(data, joint.model, joint.can_id):
                break
        else:
            lengths = {self._joints[i].model.reply_length for i in candidates}
            names = ", ".join(f"{self._joints[i].name} (id {self._joints[i].can_id})" for i in candidates)
            if len(data) not in lengths:
                raise MalformedFrame(
                    f"reply of {len(data)} bytes ({data.hex(' ')}) on 0x{msg.arbitration_id:X}, where {names} "
                    f"reply with {sorted(lengths)} bytes"
                )
            raise UnknownServoId(
                f"reply on 0x{msg.arbitration_id:X} ({data.hex(' ')}) names a servo id that does not reply "
                f"there (expected {names}): a servo with a mis-set id or reply id"
            )
        try:
            return i, mit.decode_reply(data, joint.model)
        except MalformedFrame as exc:
            raise MalformedFrame(f"joint {joint.name}: {exc}", joint=joint.name) from exc

    def _handle_register_reply(
        self,
        msg: can.Message,
        request: tuple[regs.RegisterOp, int | None],
        expected: list[bool],
        registers: dict[int, regs.RegisterFrame],
    ) -> int | None:
        """Credit a register reply to the joint that asked; other frames (state replies) are ignored."""
        data = bytes(msg.data)
        if msg.is_error_frame or msg.is_remote_frame or not regs.is_register_frame(data):
            return None
        op, rid = request
        frame = regs.decode(data)
        for i in self._routes.get(msg.arbitration_id, ()):
            joint = self._joints[i]
            if frame.can_id == joint.can_id and expected[i] and i not in registers:
                if frame.op is not op or (rid is not None and frame.rid != rid):
                    raise MalformedFrame(
                        f"joint {joint.name}: register reply {data.hex(' ')} does not answer the "
                        f"{op.name} of {_register_name(rid)}",
                        joint=joint.name,
                    )
                registers[i] = frame
                return i
        raise UnknownServoId(
            f"register reply for servo id {frame.can_id} on 0x{msg.arbitration_id:X}, which no joint that asked "
            f"replies on; check the servo's MST_ID"
        )

    def _store(self, i: int, reply: mit.MitReply, errors: list[ServoError]) -> None:
        joint = self._joints[i]
        self._pos[i] = reply.position
        self._vel[i] = reply.velocity
        self._tau[i] = reply.torque
        self._status[i] = reply.status
        self._t_mos[i] = np.nan if reply.t_mos is None else reply.t_mos
        self._t_rotor[i] = np.nan if reply.t_rotor is None else reply.t_rotor
        self._error_code[i] = reply.error_code
        self._last_reply[i] = self._clock()
        if reply.status.is_fault:
            errors.append(
                ServoFault(
                    f"joint {joint.name} reports {reply.status.name}",
                    joint=joint.name,
                    status=int(reply.status),
                )
            )
        if reply.error_code:
            errors.append(
                ServoFault(
                    f"joint {joint.name} reports error {mit.AkFault.describe(reply.error_code)}",
                    joint=joint.name,
                    error_code=reply.error_code,
                )
            )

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
            t_mos_c=_readonly(self._t_mos),
            t_rotor_c=_readonly(self._t_rotor),
            error_code=tuple(self._error_code),
            missed=_readonly(self._missed),
        )


def _register_name(rid: int | None) -> str:
    if rid is None:
        return "(save)"
    try:
        return regs.Register(rid).name
    except ValueError:
        return str(rid)


def _weak_method(method: Callable[[], None]) -> Callable[[], None]:
    ref = weakref.WeakMethod(method)

    def call() -> None:
        bound = ref()
        if bound is not None:
            bound()

    return call
