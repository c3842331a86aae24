"""The policy's interface: observation layout, action mapping and timing, defined once.

The training env builds its observation from :data:`POLICY_INTERFACE`, the exporter writes it into the
ONNX file's metadata, and the deploy loop builds the same vector from servo feedback and the real camera,
refusing a policy file whose interface hash differs from this one's.

Observation (49 values, the paper's Table 1), in this order:

==========  =====  ======  ==================================================
field       size   unit    what
==========  =====  ======  ==================================================
joint_pos   8      rad     joint angles alpha_1..8, head to tail
joint_vel   8      rad/s   joint angular velocities
head_speed  1      m/s     head module's velocity along its heading
target_row  32     1       share of each cell of the sampled camera row covered by the target, [0, 1]
==========  =====  ======  ==================================================

Action: 8 values in [-1.5, 1.5], mapped linearly to joint targets in [-90 deg, +90 deg].

A policy may also observe its own previous command (:data:`COMMAND_MEMORY_INTERFACE`, 57 values): the
raw action sent at the previous tick (zeros at the start), after the row. A network of the current
observation alone cannot carry a gait's phase and amplitude from tick to tick once the body is still, nor
copy a teacher whose speed loop has state; with its previous command it can (behaviour clones of the paced
gait: validation MSE 0.0176 -> 0.0022 raw units^2, pace bar 0 -> 3 of 8 runs; reports/policy/TRAINING.md).
With it, a policy may also observe the paced gait's speed-loop memory, run on the row (58 values): the
state a clone of that teacher cannot carry itself (:class:`snaketrack.controller.PacedLoopIntegral`); of
loop 1, its integral (:data:`LOOP_INTEGRAL_INTERFACE`), of loop 2, the integral plus the rate term
(:data:`LOOP_STATE_INTERFACE`).
A policy file says in its metadata which of the :data:`SUPPORTED_INTERFACES` it speaks, and whoever runs it
(the env, the ONNX runner, the deploy loop) supplies that interface's inputs.

A policy may also send its joint targets through a deadband (:data:`DEADBAND_INTERFACE`, the recipe's since
attempt 13 and the shipped file's since attempt 14): a shape too small to be a gait is sent as its mean,
the straight body bent by the steering alone, so that a clone's residual shape does not creep the body in
on a standing target. The env applies it in :meth:`PolicyInterface.action_to_joint_targets` and the
exporter writes it into the ONNX graph, so the ONNX runner and the deploy loop run it with the network.

The row was red intensity (redness times light) until interface ``9b51e9948cc61453``; it is now target
coverage, decided per pixel by the calibrated classifier (:mod:`snaketrack.colour_model`), so policies
made for the old row are refused (:data:`RETIRED_INTERFACES` says why).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, replace


@dataclass(frozen=True)
class ObservationField:
    """One named slice of the observation vector."""

    name: str
    size: int
    unit: str
    description: str


LOOP_INPUT_DESCRIPTIONS = {
    1: "the paced speed loop's integral, run on the row",
    2: "the paced speed loop's memory (integral + rate term), run on the row",
}
"""The ``loop_integral`` field's description per ``PolicyInterface.speed_loop`` (part of the hash)."""


@dataclass(frozen=True)
class CameraGrid:
    """The low-resolution camera image the policy sees one row of."""

    width: int = 32
    """Pixels across (columns)."""
    height: int = 20
    """Pixels down (rows)."""
    row: int = 9
    """0-based index of the sampled row (the paper's 1-based row 10)."""
    fovy_deg: float = 90.0
    """Vertical field of view of the head camera (deg), as in the authors' model."""

    @property
    def fovx_deg(self) -> float:
        """Horizontal field of view (deg), from fovy and the aspect ratio (square pixels)."""
        half = math.tan(math.radians(self.fovy_deg) / 2) * self.width / self.height
        return math.degrees(2 * math.atan(half))

    @property
    def row_elevation_deg(self) -> float:
        """Angle (deg) of the sampled row's centre above the optical axis; positive is up."""
        offset_px = self.height / 2 - (self.row + 0.5)
        return math.degrees(
            math.atan(offset_px * math.tan(math.radians(self.fovy_deg) / 2) / (self.height / 2))
        )


@dataclass(frozen=True)
class PolicyInterface:
    """Everything a policy and the code around it must agree on."""

    env_id: str = "SnakeTracking-v0"
    num_joints: int = 8
    camera: CameraGrid = field(default_factory=CameraGrid)
    action_low: float = -1.5
    """Lower bound of the policy's raw action."""
    action_high: float = 1.5
    """Upper bound of the policy's raw action."""
    joint_limit_rad: float = math.pi / 2
    """Joint targets span [-joint_limit_rad, +joint_limit_rad]; action_high maps to +joint_limit_rad."""
    control_period_s: float = 0.05
    """Seconds between policy actions (20 Hz)."""
    physics_timestep_s: float = 0.0125
    """MuJoCo timestep (s) used in simulation; control_period_s must be an integer multiple."""
    previous_command: bool = False
    """Observe the policy's previous raw action (``num_joints`` values after the row; zeros at the start).
    Left out of :meth:`to_dict` when False, so the interface of every file made before it keeps its hash."""
    loop_integral: bool = False
    """Observe the paced gait's speed-loop memory (the integral; in loop 2 plus the rate term), run on the
    target row (:class:`snaketrack.controller.PacedLoopIntegral`; one value, rad, after the previous
    command). Left out of :meth:`to_dict` when False."""
    speed_loop: int = 1
    """Which paced loop the ``loop_integral`` input runs (``snaketrack.controller.PACED_LOOPS``): 1 the
    integral of the loop without a rate term, 2 the memory (integral plus rate term) of the loop with one.
    Left out of :meth:`to_dict` when 1, so the loop-integral interface made before it keeps its hash. The
    hash holds the loop's number, not its gains: a loop, once named here, keeps its gains (a test pins them),
    and a retuned teacher is a new number."""

    wave_deadband_rad: float = 0.0
    """Joint targets whose shape, their std about their mean across the joints, is below this (rad) are sent
    as that mean alone: the straight body, bent only by the steering. The paced teacher never commands a
    wave that small (it halts instead: its smallest moving wave, at ``amplitude_stop`` 0.186 rad, has a std
    of 0.065-0.124 rad with the 0.4708-rad wave and 0.081-0.127 rad with the 0.55-rad one, whatever its
    phase), but a clone of it leaves a residual shape of about 0.01 rad
    where the teacher is halted, and on wheels that creeps the body in on a standing target; the nearer it
    gets, the further it is from anything it was shown, and the shape grows (seed 3's clone of the 0.55-rad
    teacher on validation track 2001: 0.010 rad and 3.85 m at step 500, 0.05 rad and 3.07 m at step 3000;
    with this deadband, 3.97 m). Applied by :meth:`action_to_joint_targets` (the env) and inside
    the exported ONNX graph (the ONNX runner, the deploy loop). Left out of :meth:`to_dict` when 0."""

    def __post_init__(self):
        if self.wave_deadband_rad < 0:
            raise ValueError(f"wave_deadband_rad must be >= 0, got {self.wave_deadband_rad!r}")
        if self.loop_integral and not self.previous_command:
            raise ValueError("the loop integral is observed only together with the previous command")
        if self.speed_loop != 1 and not self.loop_integral:
            raise ValueError("a speed loop other than 1 is named only together with the loop integral")
        if self.speed_loop not in LOOP_INPUT_DESCRIPTIONS:
            raise ValueError(
                f"speed_loop is one of {sorted(LOOP_INPUT_DESCRIPTIONS)}, got {self.speed_loop!r}"
            )

    @functools.cached_property
    def fields(self) -> tuple[ObservationField, ...]:
        n = self.num_joints
        return (
            (
                ObservationField("joint_pos", n, "rad", "joint angles, head to tail"),
                ObservationField("joint_vel", n, "rad/s", "joint angular velocities, head to tail"),
                ObservationField("head_speed", 1, "m/s", "head module velocity along its heading"),
                ObservationField(
                    "target_row", self.camera.width, "1", "share of each sampled-row cell the target covers"
                ),
            )
            + (
                (ObservationField("previous_command", n, "1", "the raw action sent at the previous tick"),)
                if self.previous_command
                else ()
            )
            + (
                (ObservationField("loop_integral", 1, "rad", LOOP_INPUT_DESCRIPTIONS[self.speed_loop]),)
                if self.loop_integral
                else ()
            )
        )

    @functools.cached_property
    def obs_size(self) -> int:
        return sum(f.size for f in self.fields)

    def obs_slice(self, name: str) -> slice:
        """The slice of the observation vector that holds field `name`."""
        start = 0
        for f in self.fields:
            if f.name == name:
                return slice(start, start + f.size)
            start += f.size
        raise KeyError(f"no observation field {name!r}; fields are {[f.name for f in self.fields]}")

    @property
    def action_scale(self) -> float:
        """Radians per unit of raw action: joint target = action_scale * clip(action)."""
        return self.joint_limit_rad / self.action_high

    @property
    def physics_substeps(self) -> int:
        """Physics steps per control period; raises if the period is not an integer multiple."""
        ratio = self.control_period_s / self.physics_timestep_s
        substeps = round(ratio)
        if substeps < 1 or abs(ratio - substeps) > 1e-9:
            raise ValueError(
                f"control period {self.control_period_s} s is not an integer multiple of the physics "
                f"timestep {self.physics_timestep_s} s; choose a timestep that divides it"
            )
        return substeps

    def action_to_joint_targets(self, action):
        """Map raw actions (..., num_joints) to joint targets in radians, clipping to the action range (and
        with a :attr:`wave_deadband_rad`, sending a shape below it as its mean)."""
        import numpy as np

        targets = (
            np.asarray(action, dtype=np.float64).clip(self.action_low, self.action_high) * self.action_scale
        )
        if self.wave_deadband_rad > 0:
            mean = targets.mean(axis=-1, keepdims=True)
            spread = np.sqrt(((targets - mean) ** 2).mean(axis=-1, keepdims=True))
            targets = np.where(spread < self.wave_deadband_rad, mean, targets)
        return targets

    def sent_action(self, action):
        """The raw action (..., num_joints) that the joint targets of `action` amount to: clipped to the action
        range and, with a :attr:`wave_deadband_rad`, through it. What a previous-command input holds."""
        return self.joint_targets_to_action(self.action_to_joint_targets(action))

    def joint_targets_to_action(self, targets_rad):
        """The inverse of :meth:`action_to_joint_targets`: joint targets (rad, (..., num_joints)) as raw
        actions, clipped to the action range (what the previous-command input holds)."""
        import numpy as np

        raw = np.asarray(targets_rad, dtype=np.float64) / self.action_scale
        return raw.clip(self.action_low, self.action_high)

    def pack_observation(self, parts: dict):
        """Concatenate named parts into one float32 observation of shape (obs_size,), in the layout's order.

        Raises ValueError naming the field whose size is wrong or that is missing.
        """
        import numpy as np

        values = []
        for f in self.fields:
            if f.name not in parts:
                raise ValueError(
                    f"observation part {f.name!r} is missing; expected parts {[g.name for g in self.fields]}"
                )
            value = parts[f.name]
            if type(value) is not np.ndarray:  # a number, a list, an array subclass
                value = np.asarray(value, dtype=np.float32)
            if value.size != f.size:
                raise ValueError(
                    f"observation part {f.name!r} has {value.size} values, expected {f.size} ({f.unit})"
                )
            values.append(value if value.ndim == 1 else value.reshape(-1))
        # arrays of another dtype are cast to float32 as they are copied in, as astype(np.float32) would
        return np.concatenate(values, dtype=np.float32, casting="unsafe")

    def to_dict(self) -> dict:
        d = asdict(self)
        for optional in ("previous_command", "loop_integral"):
            if not d[optional]:
                del d[optional]
        if d["speed_loop"] == 1:
            del d["speed_loop"]
        if not d["wave_deadband_rad"]:
            del d["wave_deadband_rad"]
        d["fields"] = [asdict(f) for f in self.fields]
        d["action_scale"] = self.action_scale
        return d

    def to_json(self) -> str:
        """Canonical JSON (sorted keys, no whitespace); what the hash is taken over."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @property
    def hash(self) -> str:
        """First 16 hex digits of the SHA-256 of :meth:`to_json`."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]


POLICY_INTERFACE = PolicyInterface()
"""The interface of the paper's 49 observations: the default (the shipped policy observes
DEADBAND_INTERFACE)."""

COMMAND_MEMORY_INTERFACE = PolicyInterface(previous_command=True)
""":data:`POLICY_INTERFACE` plus the policy's previous command (57 observations)."""

LOOP_INTEGRAL_INTERFACE = PolicyInterface(previous_command=True, loop_integral=True)
""":data:`COMMAND_MEMORY_INTERFACE` plus the integral of paced loop 1, without a rate term (58
observations; attempt 11's file)."""

LOOP_STATE_INTERFACE = PolicyInterface(previous_command=True, loop_integral=True, speed_loop=2)
""":data:`COMMAND_MEMORY_INTERFACE` plus the memory of paced loop 2, the integral plus the rate term (58
observations): what ``train --loop-integral`` trains on now."""

WAVE_DEADBAND_RAD = 0.04
"""The deadband a new policy with the loop's memory is trained with (rad): half the paced teacher's
smallest moving shape (0.081 rad std with the recipe's 0.55-rad wave), four times a clone's residual
shape where the teacher is halted."""

DEADBAND_INTERFACE = replace(LOOP_STATE_INTERFACE, wave_deadband_rad=WAVE_DEADBAND_RAD)
""":data:`LOOP_STATE_INTERFACE` with the :data:`WAVE_DEADBAND_RAD` on its joint targets (58 observations):
the shipped policy's since attempt 14."""

SUPPORTED_INTERFACES: dict[str, PolicyInterface] = {
    i.hash: i
    for i in (
        POLICY_INTERFACE,
        COMMAND_MEMORY_INTERFACE,
        LOOP_INTEGRAL_INTERFACE,
        LOOP_STATE_INTERFACE,
        DEADBAND_INTERFACE,
    )
}
"""The interfaces this version of the code speaks, by hash: a policy file for one of them runs."""

LATEST_SPEED_LOOP = 2
"""The paced loop a new policy that observes the loop's memory is trained on."""


def interface_with(
    previous_command: bool, loop_integral: bool = False, wave_deadband_rad: float = 0.0
) -> PolicyInterface:
    """The supported interface with or without the previous command (and the loop's memory, which comes
    only with it, from the :data:`LATEST_SPEED_LOOP`) among its observations, and with the deadband
    `wave_deadband_rad` (rad) on its joint targets. Raises ValueError for a combination no supported
    interface has."""
    wanted = PolicyInterface(
        previous_command=previous_command,
        loop_integral=loop_integral,
        speed_loop=LATEST_SPEED_LOOP if loop_integral else 1,
        wave_deadband_rad=wave_deadband_rad,
    )
    found = next((i for i in SUPPORTED_INTERFACES.values() if i == wanted), None)
    if found is None:
        raise ValueError(
            f"no supported policy interface has previous_command={previous_command}, "
            f"loop_integral={loop_integral} and wave_deadband_rad={wave_deadband_rad}; the deadband comes "
            f"with the loop's memory, at {WAVE_DEADBAND_RAD} rad"
        )
    return found


RETIRED_INTERFACES: dict[str, str] = {
    "9b51e9948cc61453": (
        "its camera row is red intensity (redness times light), which this version replaced with target "
        "coverage (the share of each cell the calibrated colour classifier marks as the target), so the same "
        "49 numbers now mean something else; retrain or fine-tune it on the coverage row "
        "(`make policy`)"
    ),
}
"""Interface hashes of earlier versions, and why a policy made for one cannot run on this one."""
