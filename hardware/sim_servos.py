"""Simulated MIT servos that answer on a CAN bus like real ones, with fault injection.

:class:`SimServos` opens its own bus on the configured channel (normally ``virtual``) and runs one thread
that plays every servo of the joint map: it replies to every frame addressed to a servo, on the joint's
reply id and in its family's layout (Damiao 8 bytes with status and temperatures, CubeMars AK 8 bytes with
temperature and error code, classic 6 bytes), follows enable/disable/set-zero/clear-fault, runs each
servo's firmware watchdog (no command for the watchdog time while enabled: the servo goes limp and latches
``COMMS_LOST`` until enabled again), reports Damiao status codes, and moves the servos with a dynamics
model.

Damiao servos also answer the register protocol (:mod:`~snaketrack.hardware.damiao_registers`) on 0x7FF:
read, write (RAM) and save (flash, counted in ``flash_writes``). Their registers start as the joint map
expects (ESC_ID, MST_ID, CTRL_MODE 1, PMAX/VMAX/TMAX of the model); :meth:`SimServos.set_register` changes
one as a vendor tool would. PMAX/VMAX/TMAX are the ranges the servo encodes its replies and decodes
commands with, so a mismatch mis-scales frames as on a real servo; TIMEOUT (x 50 us, 0 = off) is its
firmware watchdog once written.

The dynamics hook
-----------------
The servos' physics is any object with this contract (:class:`ServoDynamics`)::

    dt_s: float                                   # simulated seconds one step() advances
    def state(self) -> ServoStates: ...           # current state, without advancing
    def step(self, commands: ServoCommands) -> ServoStates: ...   # advance dt_s seconds, return new state

* Arrays have shape (num_servos,) in the joint map's order (j1..j8, head to tail).
* Everything is in **servo space** (the servo's output shaft, after the joint map's sign and offset; see
  ``ServoConfig.servo_to_joint``/``joint_to_servo`` for converting to MuJoCo joint space) and in the servo's
  own zero (``set_zero`` is handled by :class:`SimServos`, not by the hook).
* ``commands`` holds the MIT command each servo's controller is executing (position rad, velocity rad/s,
  kp N m/rad, kd N m s/rad, feed-forward torque N m) and ``t_max_nm``, the servo's torque limit. A limp
  servo (disabled, watchdog tripped, faulted) has kp = kd = torque = 0. The hook applies the MIT law
  ``tau = clip(kp (p - q) + kd (v - dq) + torque, -t_max, t_max)`` itself, at whatever rate its physics runs
  (:func:`mit_torque` does it), and returns the torque it applied.
* :class:`SimServos` calls ``step`` from its own thread only, as often as needed to keep simulated time
  level with the wall clock (at most ``max_catch_up_s`` of lag is made up at once; beyond that the lag is
  dropped and counted in ``SimServos.overruns``). ``step`` must return within a few milliseconds and must
  not touch the CAN bus. If it raises, the simulated servos stop answering (like dead servos) and
  :meth:`SimServos.check` re-raises the error.

:class:`PDInertiaDynamics` is the default: each servo a rotor inertia with viscous damping under the MIT law.
A MuJoCo-backed hook (deploy issue) puts the returned torques into ``data.ctrl`` of torque actuators (or
sets position actuators' gains), calls ``mj_step`` and reads ``qpos``/``qvel`` back, converting with the
joint map's sign and offset.

Fault injection
---------------
Methods of :class:`SimServos` (each takes the servo's CAN id): :meth:`drop_replies`,
:meth:`delay_replies`, :meth:`send_malformed`, :meth:`silence`, :meth:`inject_fault` (Damiao status),
:meth:`inject_error_code` (CubeMars), :meth:`set_temperature`, :meth:`reply_on` (a mis-set reply id),
:meth:`set_register`; and :class:`FlakyBus`, a wrapper around the host's bus whose ``send`` fails on demand.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, Protocol

import can
import numpy as np
from can.interfaces.virtual import channels_lock as virtual_channels_lock

from snaketrack.hardware import damiao_registers as regs
from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.can_backend import open_bus
from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.servo_errors import MalformedFrame, ServoError

log = logging.getLogger(__name__)

MalformedKind = Literal["short", "long", "unknown_id", "bad_status", "foreign_id"]
"""How :meth:`SimServos.send_malformed` spoils a reply: ``short`` 3 bytes; ``long`` a wrong length for the
layout (7 bytes for damiao, 8 for classic); ``unknown_id`` names a servo id not in the joint map;
``bad_status`` an unused status nibble (0x5); ``foreign_id`` a frame on a CAN id that is no joint's reply id."""


_MAX_BURST = 64
"""Most frames the servo thread handles in one pass (a flooded bus cannot keep it from its physics)."""

COMMANDS_LOG_LENGTH = 2_000
"""Latest command frames the simulated servos keep for inspection (tests read them): 250 ticks of 8 servos,
about 0.5 MiB. A longer log is memory a long run does not give back (100,000 entries were 28 MiB)."""


@dataclass(frozen=True)
class ServoCommands:
    """What each servo's controller executes during one step. Servo space; shape (num_servos,)."""

    position_rad: np.ndarray
    velocity_rad_s: np.ndarray
    kp: np.ndarray
    """N m/rad; 0 for a limp servo."""
    kd: np.ndarray
    """N m s/rad; 0 for a limp servo."""
    torque_nm: np.ndarray
    """Feed-forward torque (N m); 0 for a limp servo."""
    t_max_nm: np.ndarray
    """Torque limit of each servo (N m)."""


@dataclass(frozen=True)
class ServoStates:
    """Each servo's state. Servo space; shape (num_servos,)."""

    position_rad: np.ndarray
    velocity_rad_s: np.ndarray
    torque_nm: np.ndarray
    """Torque applied during the last step (N m)."""


class ServoDynamics(Protocol):
    """The pluggable physics behind :class:`SimServos`; see the module docstring for the full contract."""

    dt_s: float

    def state(self) -> ServoStates: ...

    def step(self, commands: ServoCommands) -> ServoStates: ...


def mit_torque(commands: ServoCommands, position_rad: np.ndarray, velocity_rad_s: np.ndarray) -> np.ndarray:
    """The MIT control law a servo applies (N m), clipped to its torque limit. Shapes (num_servos,)."""
    tau = (
        commands.kp * (commands.position_rad - position_rad)
        + commands.kd * (commands.velocity_rad_s - velocity_rad_s)
        + commands.torque_nm
    )
    return np.clip(tau, -commands.t_max_nm, commands.t_max_nm)


DEFAULT_DAMPING_RATIO = 0.8
"""Damping ratio of the default mock servos under the joint map's kp and kd: no ringing (5% overshoot is
zeta 0.69), close to the simulated snake's joints, which its body and floor damp heavily."""


class PDInertiaDynamics:
    """Each servo a rotor of inertia ``inertia`` (kg m^2) with viscous damping ``damping`` (N m s/rad;
    a number or shape (num_servos,)) under the MIT law; semi-implicit Euler with step ``dt_s`` (s).

    Under gains kp, kd the rotor is a second-order system with natural frequency sqrt(kp / inertia) and
    damping ratio (damping + kd) / (2 sqrt(kp inertia)) (:meth:`damping_ratio`). :meth:`for_config`
    picks the damping for a given ratio; it is :class:`SimServos`' default, so that ``--bus virtual``
    does not ring with the shipped kd 0 (0.05 N m s/rad gave a ratio of 0.06 and a 2x overshoot)."""

    def __init__(
        self,
        num_servos: int,
        *,
        inertia: float = 0.01,
        damping: float | np.ndarray = 0.05,
        dt_s: float = 0.001,
        initial_position_rad: np.ndarray | None = None,
    ) -> None:
        self.dt_s = dt_s
        self.inertia = inertia
        self.damping = np.broadcast_to(np.asarray(damping, dtype=float), (num_servos,)).copy()
        self._q = (
            np.zeros(num_servos) if initial_position_rad is None else np.array(initial_position_rad, float)
        )
        self._dq = np.zeros(num_servos)
        self._tau = np.zeros(num_servos)

    @classmethod
    def for_config(
        cls,
        config: ServoConfig,
        *,
        damping_ratio: float = DEFAULT_DAMPING_RATIO,
        inertia: float = 0.01,
        dt_s: float = 0.001,
        initial_position_rad: np.ndarray | None = None,
    ) -> PDInertiaDynamics:
        """Rotors whose viscous damping gives ``damping_ratio`` under each joint's configured kp and kd
        (a joint with kp 0 gets the damping of kp 1 N m/rad)."""
        kp = np.array([max(j.kp, 1.0) for j in config.joints])
        kd = np.array([j.kd for j in config.joints])
        damping = np.maximum(0.0, 2 * damping_ratio * np.sqrt(kp * inertia) - kd)
        return cls(
            config.num_joints,
            inertia=inertia,
            damping=damping,
            dt_s=dt_s,
            initial_position_rad=initial_position_rad,
        )

    def damping_ratio(self, kp: np.ndarray | float, kd: np.ndarray | float) -> np.ndarray:
        """The damping ratio of each servo under gains ``kp`` (N m/rad) and ``kd`` (N m s/rad)."""
        return (self.damping + np.asarray(kd, dtype=float)) / (
            2 * np.sqrt(np.asarray(kp, dtype=float) * self.inertia)
        )

    def state(self) -> ServoStates:
        return ServoStates(self._q.copy(), self._dq.copy(), self._tau.copy())

    def step(self, commands: ServoCommands) -> ServoStates:
        self._tau = mit_torque(commands, self._q, self._dq)
        self._dq = self._dq + self.dt_s * (self._tau - self.damping * self._dq) / self.inertia
        self._q = self._q + self.dt_s * self._dq
        return self.state()


@dataclass
class _Node:
    """One simulated servo's firmware state."""

    can_id: int
    model: mit.ServoModel
    """The ranges the servo encodes and decodes with (Damiao: from its PMAX/VMAX/TMAX registers)."""
    reply_id: int
    enabled: bool = False
    comms_lost: bool = False
    fault: mit.ServoStatus | None = None
    fault_injected: bool = False
    command: mit.MitCommand = field(default_factory=mit.MitCommand)
    last_command_s: float = 0.0
    zero_rad: float = 0.0
    # Fault injection.
    silent: bool = False
    drop: int = 0
    delay_s: float = 0.0
    delay_count: int = 0
    malformed: MalformedKind | None = None
    malformed_count: int = 0
    reply_on: int | None = None
    error_code: int = 0
    t_mos: float = 35.0
    t_rotor: float = 40.0
    registers: dict[int, int | float] = field(default_factory=dict)
    """Damiao registers by RID (empty for other families)."""

    @property
    def is_damiao(self) -> bool:
        return self.model.reply_format is mit.ReplyFormat.DAMIAO

    @property
    def active(self) -> bool:
        return self.enabled and not self.comms_lost and self.fault is None

    @property
    def status(self) -> mit.ServoStatus:
        if self.fault is not None:
            return self.fault
        if self.comms_lost:
            return mit.ServoStatus.COMMS_LOST
        return mit.ServoStatus.ENABLED if self.enabled else mit.ServoStatus.DISABLED


class SimServos:
    """Every servo of ``config`` simulated on its own bus (``config.bus``), answered from one thread.

    ``dynamics``: the physics hook (default :meth:`PDInertiaDynamics.for_config`: damping ratio 0.8 under the
    configured gains). ``watchdog_timeout_s``: the firmware watchdog (s) until the host writes a Damiao
    servo's TIMEOUT register (the start-up does), which then rules; None: off, whatever is written.
    ``clock``: seconds, monotonic; pass a fake one to run the physics in lockstep with something else.
    ``threaded``: True (default), a thread answers the bus as real servos would, asynchronously; it starts
    on construction. False (lockstep runs on a stepped clock, where nothing happens between the host's
    calls): every frame is answered inside the host's ``send`` by the thread that sent it, and
    :meth:`poll` does the thread's periodic work (physics up to the clock, watchdog, delayed replies). The
    replies are the same; the thread hand-offs and their scheduling delays are gone. Needs a python-can
    virtual bus. :meth:`shutdown` (or the with-block) stops either.
    """

    def __init__(
        self,
        config: ServoConfig,
        *,
        dynamics: ServoDynamics | None = None,
        watchdog_timeout_s: float | None = 0.1,
        poll_s: float = 0.005,
        max_catch_up_s: float = 0.05,
        bus: can.BusABC | None = None,
        clock: Callable[[], float] = time.monotonic,
        threaded: bool = True,
    ) -> None:
        self.config = config
        self.can_ids = tuple(j.can_id for j in config.joints)
        """The simulated servos' CAN ids, in the order of the dynamics arrays."""
        self._nodes = [_Node(j.can_id, j.model, config.reply_id_of(j)) for j in config.joints]
        self._index = {j.can_id: i for i, j in enumerate(config.joints)}
        self.dynamics: ServoDynamics = dynamics or PDInertiaDynamics.for_config(config)
        self._t_max = np.array([j.model.t_max for j in config.joints])
        self.watchdog_timeout_s = watchdog_timeout_s
        """The firmware watchdog before the host writes one (Damiao TIMEOUT); None: off, whatever is written."""
        for node in self._nodes:
            if node.is_damiao:
                node.registers = self._factory_registers(node, watchdog_timeout_s)
        self._poll_s = poll_s
        self._max_catch_up_s = max_catch_up_s
        self._clock = clock
        self._lock = threading.Lock()
        self._owns_bus = bus is None
        self._bus = open_bus(config.bus) if bus is None else bus
        self._states = self.dynamics.state()
        self._sim_time = self._clock()
        self._delayed: list[tuple[float, can.Message]] = []
        self._watchdog_at = -math.inf
        self.overruns = 0
        """How many times the physics fell more than ``max_catch_up_s`` behind the wall clock."""
        self.frames_received = 0
        self.replies_sent = 0
        self.flash_writes = 0
        """Register saves (0xAA) the simulated servos executed."""
        self.commands_log: deque[tuple[int, mit.MitCommand]] = deque(maxlen=COMMANDS_LOG_LENGTH)
        """(can_id, command as the servo decoded it, servo space) for the latest command frames received."""
        self._error: BaseException | None = None
        self._stop = threading.Event()
        self._closed = False
        self._thread: threading.Thread | None = None
        if threaded:
            self._thread = threading.Thread(target=self._run, name="sim-servos", daemon=True)
            self._thread.start()
        else:
            self._answer_inline()

    # ---------------------------------------------------------------- inspection

    @property
    def states(self) -> ServoStates:
        """Latest simulated state (servo space, the physics' zero)."""
        return self._states

    def status(self, can_id: int) -> mit.ServoStatus:
        """The status servo ``can_id`` would report now."""
        return self._nodes[self._index[can_id]].status

    def is_enabled(self, can_id: int) -> bool:
        return self._nodes[self._index[can_id]].active

    def check(self) -> None:
        """Re-raise an error the simulation thread died of (e.g. from the dynamics hook)."""
        if self._error is not None:
            raise ServoError(f"simulated servos stopped: {self._error!r}") from self._error

    # ---------------------------------------------------------------- fault injection

    def drop_replies(self, can_id: int, count: int = 1) -> None:
        """Servo ``can_id`` receives but does not answer its next ``count`` frames (a lost reply)."""
        with self._lock:
            self._nodes[self._index[can_id]].drop += count

    def delay_replies(self, can_id: int, delay_s: float, count: int = 1) -> None:
        """Servo ``can_id`` answers its next ``count`` frames ``delay_s`` seconds late."""
        with self._lock:
            node = self._nodes[self._index[can_id]]
            node.delay_s, node.delay_count = delay_s, count

    def send_malformed(self, can_id: int, kind: MalformedKind, count: int = 1) -> None:
        """Servo ``can_id`` answers its next ``count`` frames with a malformed reply of ``kind``."""
        with self._lock:
            node = self._nodes[self._index[can_id]]
            node.malformed, node.malformed_count = kind, count

    def silence(self, can_id: int, silent: bool = True) -> None:
        """Servo ``can_id`` stops answering (and stops receiving) until ``silence(can_id, False)``."""
        with self._lock:
            self._nodes[self._index[can_id]].silent = silent

    def inject_fault(
        self, can_id: int, status: mit.ServoStatus | None = mit.ServoStatus.OVER_CURRENT
    ) -> None:
        """Servo ``can_id`` latches fault ``status`` and goes limp; a clear-fault frame clears it once
        the fault is no longer injected (``inject_fault(can_id, None)``)."""
        if status is not None and not status.is_fault:
            raise ValueError(f"{status!r} is not a fault status")
        with self._lock:
            node = self._nodes[self._index[can_id]]
            node.fault_injected = status is not None
            if status is not None:
                node.fault = status

    def inject_error_code(self, can_id: int, code: int) -> None:
        """CubeMars servo ``can_id`` reports error ``code`` (``mit_protocol.AkFault``) from now on (0 clears it)
        and goes limp while it is not 0."""
        with self._lock:
            node = self._nodes[self._index[can_id]]
            node.error_code = int(code)
            if code:
                node.enabled = False
                node.command = mit.MitCommand()

    def set_temperature(self, can_id: int, t_mos: float | None = None, t_rotor: float | None = None) -> None:
        """Servo ``can_id`` reports these temperatures (degC) from now on (None: unchanged)."""
        with self._lock:
            node = self._nodes[self._index[can_id]]
            node.t_mos = node.t_mos if t_mos is None else float(t_mos)
            node.t_rotor = node.t_rotor if t_rotor is None else float(t_rotor)

    def reply_on(self, can_id: int, arbitration_id: int | None) -> None:
        """Servo ``can_id`` sends its replies on ``arbitration_id`` (a mis-set MST_ID; None: its own)."""
        with self._lock:
            self._nodes[self._index[can_id]].reply_on = arbitration_id

    def set_register(self, can_id: int, rid: int, value: int | float) -> None:
        """Damiao servo ``can_id``'s register ``rid`` holds ``value``, as if set with Damiao's tool (takes
        effect at once, PMAX/VMAX/TMAX included)."""
        with self._lock:
            node = self._nodes[self._index[can_id]]
            if not node.is_damiao:
                raise ValueError(f"servo {can_id} is a {node.model.name}: no registers")
            self._store_register(node, int(rid), value)

    def register(self, can_id: int, rid: int) -> int | float:
        """The value of Damiao servo ``can_id``'s register ``rid``."""
        return self._nodes[self._index[can_id]].registers[int(rid)]

    # ---------------------------------------------------------------- life cycle

    def shutdown(self, timeout: float = 1.0) -> None:
        """Stop the thread (waiting at most ``timeout`` s) and close the bus. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                log.warning("sim-servos thread did not stop within %s s", timeout)
        if self._owns_bus:
            self._bus.shutdown()

    def __enter__(self) -> SimServos:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.shutdown()

    # ---------------------------------------------------------------- answering the bus

    def poll(self) -> None:
        """Unthreaded servos only: what the thread does between frames, now: step the physics up to the
        clock, run the firmware watchdog, send the delayed replies that are due."""
        if self._thread is not None:
            raise RuntimeError("poll() is for SimServos(threaded=False); a thread polls these servos")
        self._serve(None)

    def _run(self) -> None:
        while not self._stop.is_set() and self._error is None:
            timeout = self._poll_s
            if self._delayed:
                timeout = max(0.0, min(timeout, min(t for t, _ in self._delayed) - self._clock()))
            try:
                self._serve(self._bus.recv(timeout=timeout))
            except BaseException as exc:  # noqa: BLE001 - surface through check(), like a dead servo
                self._died(exc)
                return

    def _serve(self, msg: can.Message | None) -> None:
        """Physics up to now, answer ``msg`` (and, threaded, every frame already waiting: a tick's commands
        come in a burst, and the last servo of a tick should not wait for the others' passes), watchdog,
        due delayed replies. An error stops the servos for good (:meth:`check` re-raises it). Unthreaded,
        this runs in the loop's thread, where a signal handler's SystemExit or a KeyboardInterrupt may arrive
        mid-frame: those are the loop's, and pass through (the frame goes unanswered, as a lost reply)."""
        if self._error is not None or (self._thread is None and self._stop.is_set()):
            return
        try:
            now = self._clock()
            with self._lock:
                self._advance(now)
                handled = 0
                while msg is not None:
                    self._handle(msg, now)
                    handled += 1
                    more = self._thread is not None and handled < _MAX_BURST
                    msg = self._bus.recv(timeout=0.0) if more else None
                self._watchdog(now)
            self._send_due(now)
        except Exception as exc:  # noqa: BLE001 - surface through check(), like a dead servo
            self._died(exc)

    def _died(self, exc: BaseException) -> None:
        log.error("simulated servos stopped", exc_info=exc)
        self._error = exc

    def _answer_inline(self) -> None:
        """Put an inbox that answers each frame at once in place of this bus's receive queue on its
        virtual channel (python-can's VirtualBus delivers a frame by ``put`` on each receiver's queue)."""
        bus = self._bus
        if not (hasattr(bus, "channel") and hasattr(bus, "queue")):
            raise ValueError(
                f"SimServos(threaded=False) needs a python-can virtual bus, not {type(bus).__name__}"
            )
        inbox = _InlineInbox(self._serve)
        with virtual_channels_lock:
            bus.channel[bus.channel.index(bus.queue)] = inbox
            bus.queue = inbox  # so that the servos' own replies are not delivered back to them

    def _advance(self, now: float) -> None:
        """Step the physics until simulated time reaches ``now``."""
        dt = self.dynamics.dt_s
        lag = now - self._sim_time
        if lag > self._max_catch_up_s:
            self.overruns += 1
            self._sim_time = now - self._max_catch_up_s
            lag = self._max_catch_up_s
        steps = int(lag / dt)
        if steps <= 0:
            return
        commands = self._servo_commands()
        for _ in range(steps):
            self._states = self.dynamics.step(commands)
        self._sim_time += steps * dt

    def _servo_commands(self) -> ServoCommands:
        n = len(self._nodes)
        p, v, kp, kd, t = (np.zeros(n) for _ in range(5))
        for i, node in enumerate(self._nodes):
            c = node.command
            p[i] = c.position + node.zero_rad
            if node.active:
                v[i], kp[i], kd[i], t[i] = c.velocity, c.kp, c.kd, c.torque
        return ServoCommands(p, v, kp, kd, t, self._t_max)

    def _watchdog_s(self, node: _Node) -> float | None:
        if self.watchdog_timeout_s is None:
            return None
        if node.is_damiao:
            counts = int(node.registers[regs.Register.TIMEOUT])
            return None if counts == 0 else counts * regs.TIMEOUT_UNIT_S
        return self.watchdog_timeout_s

    def _watchdog(self, now: float) -> None:
        # Once per clock value: unthreaded servos on a stepped clock are served once per frame, all at the
        # same time, and a second pass at the same time finds nothing new (a commanded joint is not late).
        if self.watchdog_timeout_s is None or now == self._watchdog_at:
            return
        self._watchdog_at = now
        for node in self._nodes:
            limit = self._watchdog_s(node)
            if limit is not None and node.active and now - node.last_command_s > limit:
                # Firmware behaviour: commands zeroed (limp), "comms lost" latched until enabled again.
                node.comms_lost = True
                node.command = mit.MitCommand()

    def _handle(self, msg: can.Message, now: float) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            return
        if msg.arbitration_id == regs.REGISTER_FRAME_ID:
            self._handle_register(bytes(msg.data), now)
            return
        i = self._index.get(msg.arbitration_id)
        if i is None:
            return
        node = self._nodes[i]
        if node.silent:
            return
        self.frames_received += 1
        try:
            kind = mit.classify_frame(msg.data)
        except MalformedFrame:
            return  # firmware ignores frames of the wrong length
        if kind is mit.FrameKind.CLEAR_FAULT and not node.is_damiao:
            kind = mit.FrameKind.COMMAND  # MIT firmware knows FC/FD/FE only: FF*7 FB is a full-scale command
        if kind is mit.FrameKind.ENABLE:
            if node.fault is None and not node.error_code:
                node.enabled, node.comms_lost = True, False
                node.command = mit.MitCommand(position=self._states.position_rad[i] - node.zero_rad)
            node.last_command_s = now
        elif kind is mit.FrameKind.DISABLE:
            node.enabled = False
            node.command = mit.MitCommand()
        elif kind is mit.FrameKind.SET_ZERO:
            if not node.enabled:
                node.zero_rad = float(self._states.position_rad[i])
        elif kind is mit.FrameKind.CLEAR_FAULT:
            if not node.fault_injected:
                node.fault = None
            node.comms_lost = False
            node.enabled = False
        else:
            command = mit.decode_command(msg.data, node.model)
            self.commands_log.append((node.can_id, command))
            if node.active:
                node.command = command
                node.last_command_s = now
        self._reply(i, now)

    def _reply(self, i: int, now: float) -> None:
        node = self._nodes[i]
        if node.drop > 0:
            node.drop -= 1
            return
        states = self._states
        data = mit.encode_reply_values(
            node.can_id if node.is_damiao else node.can_id & 0xFF,
            float(states.position_rad[i]) - node.zero_rad,
            float(states.velocity_rad_s[i]),
            float(states.torque_nm[i]),
            node.status,
            node.t_mos,
            node.t_rotor,
            node.error_code,
            node.model,
        )
        arbitration_id = node.reply_id if node.reply_on is None else node.reply_on
        if node.malformed is not None and node.malformed_count > 0:
            node.malformed_count -= 1
            data, arbitration_id = self._spoil(node, data, arbitration_id)
        self._queue_reply(
            node, can.Message(arbitration_id=arbitration_id, is_extended_id=False, data=data), now
        )

    def _queue_reply(self, node: _Node, msg: can.Message, now: float) -> None:
        if node.delay_count > 0:
            node.delay_count -= 1
            self._delayed.append((now + node.delay_s, msg))
            return
        self._send(msg)

    @staticmethod
    def _factory_registers(node: _Node, watchdog_timeout_s: float | None) -> dict[int, int | float]:
        f32 = regs.decode_value(regs.Register.PMAX, regs.encode_value(regs.Register.PMAX, node.model.p_max))
        return {
            regs.Register.MST_ID: node.reply_id,
            regs.Register.ESC_ID: node.can_id,
            regs.Register.TIMEOUT: regs.timeout_counts(watchdog_timeout_s or 0.0),
            regs.Register.CTRL_MODE: regs.CTRL_MODE_MIT,
            regs.Register.PMAX: f32,
            regs.Register.VMAX: regs.decode_value(22, regs.encode_value(22, node.model.v_max)),
            regs.Register.TMAX: regs.decode_value(23, regs.encode_value(23, node.model.t_max)),
            regs.Register.sw_ver: 5,
            regs.Register.OT_Value: 100.0,
        }

    def _store_register(self, node: _Node, rid: int, value: int | float) -> None:
        node.registers[rid] = int(value) if regs.is_integer_register(rid) else float(value)
        if rid in (regs.Register.PMAX, regs.Register.VMAX, regs.Register.TMAX):
            r = node.registers
            p, v, t = float(r[regs.Register.PMAX]), float(r[regs.Register.VMAX]), float(r[regs.Register.TMAX])
            if all(math.isfinite(x) and x > 0 for x in (p, v, t)):
                m = node.model
                node.model = dataclasses.replace(
                    m, p_max=p, v_max=v, t_max=t, v_limit=min(m.v_limit, v), t_limit=min(m.t_limit, t)
                )

    def _handle_register(self, data: bytes, now: float) -> None:
        try:
            frame = regs.decode(data)
        except MalformedFrame:
            return
        node = next((n for n in self._nodes if n.can_id == frame.can_id and n.is_damiao), None)
        if node is None or node.silent:
            return
        self.frames_received += 1
        if frame.op is regs.RegisterOp.SAVE:
            if node.enabled:
                return  # the firmware saves only while disabled
            self.flash_writes += 1
            reply = regs.RegisterFrame(node.can_id, regs.RegisterOp.SAVE, 1, 0)
        else:
            if frame.rid not in node.registers:
                return  # registers this simulation does not hold: no answer, like an unknown RID
            if frame.op is regs.RegisterOp.WRITE and not node.enabled:
                self._store_register(node, frame.rid, frame.value)
            reply = regs.RegisterFrame(node.can_id, frame.op, frame.rid, node.registers[frame.rid])
        if node.drop > 0:
            node.drop -= 1
            return
        arbitration_id = node.reply_id if node.reply_on is None else node.reply_on
        msg = can.Message(arbitration_id=arbitration_id, is_extended_id=False, data=regs.encode_reply(reply))
        self._queue_reply(node, msg, now)

    def _spoil(self, node: _Node, data: bytes, arbitration_id: int) -> tuple[bytes, int]:
        kind = node.malformed
        if kind == "short":
            return data[:3], arbitration_id
        if kind == "long":
            return (data + b"\x00\x00")[: 7 if len(data) == 8 else 8], arbitration_id
        if kind == "unknown_id":
            known = {i & 0xF for i in self.can_ids} | set(self.can_ids)
            stranger = next(i for i in range(1, 16) if i not in known)
            head = data[0] & 0xF0 | stranger if node.is_damiao else stranger
            return bytes((head, *data[1:])), arbitration_id
        if kind == "bad_status":
            return bytes((0x50 | (data[0] & 0xF), *data[1:])), arbitration_id
        if kind == "foreign_id":
            return data, 0x7F0
        raise ValueError(f"unknown malformed kind {kind!r}")

    def _send_due(self, now: float) -> None:
        if not self._delayed:
            return
        due = [m for t, m in self._delayed if t <= now]
        self._delayed = [(t, m) for t, m in self._delayed if t > now]
        for msg in due:
            self._send(msg)

    def _send(self, msg: can.Message) -> None:
        try:
            self._bus.send(msg, timeout=0.01)
            self.replies_sent += 1
        except can.CanError as exc:
            log.warning("simulated servo could not reply: %s", exc)


class _InlineInbox:
    """Stands in a virtual channel's list of receive queues for unthreaded :class:`SimServos`: a frame put
    on it is answered before ``put`` returns, in the sender's thread."""

    def __init__(self, answer: Callable[[can.Message], None]) -> None:
        self._answer = answer

    def put(self, msg: can.Message, block: bool = True, timeout: float | None = None) -> None:
        self._answer(msg)

    def get(self, block: bool = True, timeout: float | None = None) -> can.Message:
        raise queue.Empty  # everything was answered on arrival: there is nothing to read


class FlakyBus:
    """Wraps the host's python-can bus; :meth:`fail_sends` makes its next ``send`` calls raise, as a real
    interface does when bus-off or its TX queue is full. Everything else is passed through."""

    def __init__(self, inner: can.BusABC) -> None:
        self.inner = inner
        self._failures = 0
        self._only_ids: frozenset[int] | None = None
        self.failed_sends = 0

    def fail_sends(self, count: int, can_ids: set[int] | None = None) -> None:
        """The next ``count`` sends (to ``can_ids`` only, if given) raise ``can.CanOperationError``."""
        self._failures = count
        self._only_ids = None if can_ids is None else frozenset(can_ids)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._failures > 0 and (self._only_ids is None or msg.arbitration_id in self._only_ids):
            self._failures -= 1
            self.failed_sends += 1
            raise can.CanOperationError("injected send failure (simulated bus-off)")
        self.inner.send(msg, timeout=timeout)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self.inner.recv(timeout=timeout)

    def shutdown(self) -> None:
        self.inner.shutdown()

    def __getattr__(self, name: str):
        return getattr(self.inner, name)
