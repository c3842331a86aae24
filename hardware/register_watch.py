"""Re-reading the scaling registers during a run, so that one changed mid-run stops it (pure, no I/O).

A Damiao servo scales the commands it receives and the replies it sends with its PMAX, VMAX and TMAX
registers (the mapping ranges); the host scales with the joint map's model. The start-up handshake
(:mod:`~snaketrack.hardware.startup_check`) checks that they agree. A register changed afterwards (a vendor
tool on the same bus, a servo that reset to other flash settings) mis-scales every command and every reply
consistently, which no feedback check can see: positions read back as commanded.

:class:`ScalingWatch` is the schedule and the comparison; :meth:`SafetyGuard.check_registers
<snaketrack.hardware.safety.SafetyGuard.check_registers>` does the reading. Each check reads *one* of the
three registers of every Damiao joint in one batch (a request and a reply per joint: 16 frames for 8
joints, as many as one control exchange), cycling PMAX, VMAX, TMAX. The deploy loop asks for a check after
every tick's command, in the slack before the next tick, and one is run every ``every`` of those asks
(``SafetyConfig.register_check_every``). With 1 at 20 Hz a changed register is read within 3 ticks
(0.15 s), and the bus carries 48 frames a tick instead of 32: at 1 Mbit/s, about 6 kbit a tick, 12% of
the bus. A batch that misses a reply is asked again at the next check (the stale-feedback checks deal with
a silent servo); after ``GIVE_UP_AFTER`` missed batches in a row (servos whose firmware does not answer
register reads while enabled) the checks stop, with a warning, so that they do not cost a reply timeout
every tick. A value that differs from the joint map raises :class:`ConfigMismatch`.
"""

from __future__ import annotations

import logging

from snaketrack.hardware import damiao_registers as regs
from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.servo_errors import ConfigMismatch
from snaketrack.hardware.startup_check import expected_registers, fix_hint, matches

log = logging.getLogger(__name__)

GIVE_UP_AFTER = 10
"""Missed batches in a row after which the checks stop (the servos do not answer them while enabled)."""

SCALING_REGISTERS = (regs.Register.PMAX, regs.Register.VMAX, regs.Register.TMAX)
"""The registers every frame is scaled with, in the order the checks read them."""


class ScalingWatch:
    """Which scaling register to read next, and whether what was read matches the joint map.

    ``every``: run a check every this many calls of :meth:`due` (0: never)."""

    def __init__(self, config: ServoConfig, every: int) -> None:
        if isinstance(every, bool) or not isinstance(every, int) or every < 0:
            raise ValueError(f"every must be a whole number of ticks >= 0 (0: off), got {every!r}")
        self.every = every
        damiao = [i for i, j in enumerate(config.joints) if j.model.reply_format is mit.ReplyFormat.DAMIAO]
        self.joint_names = tuple(config.joints[i].name for i in damiao)
        """The joints checked: the Damiao ones (the other families have no register access)."""
        self._expected = {
            config.joints[i].name: (config.joints[i].model.name, expected_registers(config, i))
            for i in damiao
        }
        self._calls = 0
        self._next = 0
        self.checks = 0
        """Batches read and compared."""
        self.missed = 0
        """Batches in which a joint did not answer (asked again at the next check)."""
        self.missed_in_a_row = 0
        self.gave_up = False
        """True once ``GIVE_UP_AFTER`` batches in a row were missed: no more checks."""

    @property
    def active(self) -> bool:
        """True when there is something to check (a Damiao joint, ``every`` > 0)."""
        return self.every > 0 and bool(self.joint_names) and not self.gave_up

    def due(self) -> bool:
        """Count one ask; True when a check should run now."""
        if not self.active:
            return False
        self._calls += 1
        return self._calls % self.every == 0

    @property
    def register(self) -> regs.Register:
        """The register the next check reads."""
        return SCALING_REGISTERS[self._next]

    def missed_reply(self) -> None:
        """The last check's batch missed a reply: read the same register again next time (or give up after
        ``GIVE_UP_AFTER`` in a row, with a warning)."""
        self.missed += 1
        self.missed_in_a_row += 1
        if self.missed_in_a_row >= GIVE_UP_AFTER and not self.gave_up:
            self.gave_up = True
            log.warning(
                "no answer to %d scaling-register reads in a row while enabled: the servos' firmware may not "
                "answer register reads while enabled; the mid-run PMAX/VMAX/TMAX check is off for this run "
                "(safety.register_check_every = 0 turns it off for good)",
                self.missed_in_a_row,
            )

    def compare(self, values: dict[str, int | float]) -> ConfigMismatch | None:
        """Compare the values of :attr:`register` read from the joints (by name) with the joint map and move
        on to the next register. Returns the mismatch (naming the joint and the register) or None."""
        register = self.register
        self.missed_in_a_row = 0
        self._next = (self._next + 1) % len(SCALING_REGISTERS)
        self.checks += 1
        for name, got in values.items():
            model, expected = self._expected[name]
            if not matches(expected[register], got):
                return ConfigMismatch(
                    f"joint {name}: register {register.name} changed during the run: {got} in the servo, "
                    f"{expected[register]} in the joint map ({model}); every command and reply is mis-scaled, "
                    f"so the run stopped: {fix_hint(register, name, expected[register])}",
                    joint=name,
                    register=register.name,
                )
        return None
