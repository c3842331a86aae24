"""The policy's interface: observation layout, action mapping and timing, defined once.

The training env builds its observation from :data:`PAPER_INTERFACE`, the exporter writes it into the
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

The shipped policy observes more (:data:`SPEED_LOOP_INTERFACE`, 58 values): after the row, its own
previous command (the raw action sent at the previous tick, zeros at the start) and the paced gait's
speed-loop memory run on the row (:class:`snaketrack.controller.PacedLoopIntegral`); its joint targets pass a
deadband that sends a shape too small to be a gait as its mean. A network of the current observation alone
cannot carry a gait's phase and amplitude from tick to tick once the body is still; with its previous command
and the loop's memory it can. The env applies the deadband in
:meth:`PolicyInterface.action_to_joint_targets` and the exporter writes it into the ONNX graph, so the ONNX
runner and the deploy loop run it with the network.

The learned recipe's policy (:data:`GAIT_INTERFACE`, 85 values) does not set the joint targets itself: its 2
actions drive a gait generator (:class:`GaitGenerator`, the serpenoid gait equation at a fixed frequency),
and it observes the row's exponential average, the gait's phase and its own previous level and bias.
:data:`GAIT_INTEGRAL_INTERFACE` gives the level an integral part, observed in place of the previous level,
so that holding a pace needs no distance error (an option; the learned recipe does not use it). That state
is the runner's (:class:`GaitRunner`, :class:`RowAverage`), kept alike by the env, the ONNX runner and the
deploy loop; the generator itself is inside the exported graph.

A policy file says in its metadata which of the :data:`SUPPORTED_INTERFACES` it speaks, and whoever runs it
(the env, the ONNX runner, the deploy loop) supplies that interface's inputs. ``snaketrack train
--interface`` picks one by its name in :data:`INTERFACES`. A file of an interface this version no longer
speaks is refused with the reason (:data:`RETIRED_INTERFACES`).

The row is target coverage, decided per pixel by the calibrated classifier (:mod:`snaketrack.colour_model`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from dataclasses import asdict, dataclass, field


@dataclass(frozen=True)
class ObservationField:
    """One named slice of the observation vector."""

    name: str
    size: int
    unit: str
    description: str


LOOP_INPUT_DESCRIPTION = "the paced speed loop's memory (integral + rate term), run on the row"
"""The ``loop_integral`` field's description (part of the hash)."""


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
class GaitGenerator:
    """The serpenoid gait a gait-interface policy drives, instead of setting 8 joint targets itself.

    The policy's action is 2 values in [-1, 1]: ``u_level`` sets the gait's amplitude *level* l (in [-1, 1],
    -1 a still body, +1 :attr:`amplitude_max`), or with an :attr:`amplitude_rate` moves it by up to that share
    of its range per second, and ``u_bias`` sets the steering bias C = :attr:`bias_max` * u_bias (rad). The
    joint targets are the gait equation

        alpha_m = (m / M x + y) A sin(phi - lambda m) + C,    A = amplitude_max (l + 1) / 2,    m = 0..M-1

    clipped to the joint limit, with a phase phi that advances by :attr:`omega` every second. With a rate the
    level is an integrator in the action; with an :attr:`integral_rate` it is the action plus the action's
    integral (l = clip(I + u_level, -1, 1)), which holds any pace with the action back at 0. No tracking gain
    is in here: how fast, where and when to move is the policy's.

    The runner state (phase, level state and bias) is :class:`GaitRunner`'s, used alike by the training env,
    the ONNX runner and the deploy loop; the exported graph computes the joint targets from the observation's
    phase and previous level (:meth:`command` and :meth:`joint_targets` in torch).
    """

    omega: float = 4.268
    """Temporal frequency of the wave (rad/s): the paced gait's."""
    spatial_freq: float = 0.55
    """lambda: phase lag between neighbouring joints (rad)."""
    amplitude_max: float = 0.5
    """A at level +1 (rad). The gait's speed rises steeply with its amplitude (straight line, 4.27 rad/s:
    0.28 rad 0.18 m/s, 0.42 rad 0.58 m/s, 0.56 rad 1.7 m/s), so a range much past what the fastest target
    needs spends the action's resolution, and its exploration, on speeds no run asks for."""
    bias_max: float = 0.5
    """|C| at u_bias = +-1 (rad)."""
    amplitude_rate: float = 0.0
    """Share of the level's range (2) crossed per second at u_level = +-1 (0.5: 2 s from still to full
    amplitude); 0: u_level is the level itself."""
    integral_rate: float = 0.0
    """With a rate > 0 the level has two parts, l = clip(I + u_level, -1, 1), the action itself and its
    integral I, which moves by up to this share of its range (2) per second at u_level = +-1 and is the
    runner state fed back (started at 0). The policy acts at once through u_level, as with the level set
    directly, and holds a pace with u_level back at 0 on average: a steady state has no distance error that
    grows with the pace. 0: no integral part (the field is then left out of the interface's hash)."""
    shape_x: float = -0.2274
    """x: amplitude growth along the body (the gait equation's envelope, the tuned baseline's)."""
    shape_y: float = 1.0
    """y: the envelope's constant factor."""

    def envelope(self, num_joints: int):
        """(m / M x + y) for m = 0..M-1, float64 (num_joints,)."""
        import numpy as np

        m = np.arange(num_joints)
        return (m + 1) / num_joints * self.shape_x + self.shape_y

    def __post_init__(self):
        if self.amplitude_rate < 0 or self.integral_rate < 0:
            raise ValueError("the gait's amplitude_rate and integral_rate must be >= 0")
        if self.amplitude_rate > 0 and self.integral_rate > 0:
            raise ValueError("the gait's level integrates its action (amplitude_rate) or has an integral part "
                             "(integral_rate), not both")  # fmt: skip

    @property
    def initial_state(self) -> float:
        """The fed-back level state at a reset: -1 (a still body) for the level, 0 for an integral part."""
        return 0.0 if self.integral_rate > 0 else -1.0

    def command(self, level_prev: float, action, dt: float) -> tuple[float, float]:
        """(level state, bias), each in [-1, 1], after `action` (u_level, u_bias; each clipped to [-1, 1]) over
        one control period `dt` (s) from level state `level_prev`. The level state is what the runner feeds
        back: the level itself, or with an :attr:`integral_rate` the level's integral part
        (:meth:`level`)."""
        u_level = min(max(float(action[0]), -1.0), 1.0)
        u_bias = min(max(float(action[1]), -1.0), 1.0)
        rate = self.amplitude_rate or self.integral_rate
        if rate == 0:
            return u_level, u_bias
        return min(max(level_prev + 2.0 * rate * dt * u_level, -1.0), 1.0), u_bias

    def level(self, state: float, action) -> float:
        """The level in [-1, 1] the joints take, from the new level state (:meth:`command`) and `action`."""
        if self.integral_rate == 0:
            return state
        return min(max(state + min(max(float(action[0]), -1.0), 1.0), -1.0), 1.0)

    def joint_targets(self, phase: float, level: float, bias: float, num_joints: int, limit_rad: float):
        """The gait equation's joint targets (rad), float64 (num_joints,), head to tail."""
        import numpy as np

        amplitude = self.amplitude_max * (level + 1.0) / 2.0
        m = np.arange(num_joints)
        wave = self.envelope(num_joints) * amplitude * np.sin(phase - self.spatial_freq * m)
        return np.clip(wave + self.bias_max * bias, -limit_rad, limit_rad)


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
    Left out of :meth:`to_dict` when False, so the paper's interface keeps its hash."""
    loop_integral: bool = False
    """Observe the paced gait's speed-loop memory (integral plus rate term), run on the target row
    (:class:`snaketrack.controller.PacedLoopIntegral`; one value, rad, after the previous command). Left out
    of :meth:`to_dict` when False."""
    speed_loop: int = 1
    """Which paced speed loop the ``loop_integral`` input runs: 2, the loop with a rate term, whose gains
    a test pins (loop 1 is retired). Written to :meth:`to_dict` only when not 1, so the hash holds the
    loop's number; a retuned loop is a new number."""
    row_average_s: float = 0.0
    """Also observe an exponential average of the target row with this time constant (s), after the row's other
    followers (:class:`RowAverage`): the per-tick row of a real camera flickers (missed pixels, blur, false
    blobs), and its average says how far the ball is better than one tick's row. Left out of :meth:`to_dict`
    when 0."""
    row_trend_s: float = 0.0
    """With a row average: also observe a slower exponential average of the row with this time constant
    (s), field ``row_average_slow`` after ``row_average``. The two averages lag a growing or shrinking ball
    by different times, so their difference is the ball's trend: whether the target pulls away or comes
    closer, which one tick's distance does not say. Left out of :meth:`to_dict` when 0."""
    actor_fields: tuple[str, ...] = ()
    """The observation fields the actor network reads, in the layout's order (empty: all of them). The rest
    still reach the file: a gait's fed-back level state and bias are read by the gait in the graph, the
    others by no one. A policy that cannot read what reveals its own speed (the joints' motion, the head
    speed, its level) nor an integral part of its level cannot cancel that part, so a steady pace needs its
    mean action at 0. Left out of the hash when empty."""
    gait: GaitGenerator | None = None
    """The policy drives this gait generator (2 actions) instead of setting the joint targets itself, and
    observes the gait's phase and its previous level and bias after the row (:class:`GaitRunner`). Left out
    of :meth:`to_dict` when None."""
    wave_deadband_rad: float = 0.0
    """Joint targets whose shape, their std about their mean across the joints, is below this (rad) are sent
    as that mean alone: the straight body, bent only by the steering. A behaviour clone of the paced gait
    leaves a residual shape of about 0.01 rad where the gait is halted, and on wheels that creeps the body in
    on a standing target. Applied by :meth:`action_to_joint_targets` (the env) and inside the exported ONNX
    graph (the ONNX runner, the deploy loop). Left out of :meth:`to_dict` when 0."""

    def __post_init__(self):
        if self.wave_deadband_rad < 0:
            raise ValueError(f"wave_deadband_rad must be >= 0, got {self.wave_deadband_rad!r}")
        if self.loop_integral and not self.previous_command:
            raise ValueError("the loop integral is observed only together with the previous command")
        if self.loop_integral and self.speed_loop != 2:
            raise ValueError(
                f"the loop integral runs speed loop 2 (loop 1 is retired), got {self.speed_loop!r}"
            )
        if self.speed_loop != 1 and not self.loop_integral:
            raise ValueError("a speed loop is named only together with the loop integral")
        if self.row_average_s < 0:
            raise ValueError(f"row_average_s must be >= 0 s, got {self.row_average_s!r}")
        if self.row_trend_s and not self.row_trend_s > self.row_average_s > 0:
            raise ValueError(
                f"row_trend_s ({self.row_trend_s!r} s) needs a row average and must be longer than it "
                f"({self.row_average_s!r} s)"
            )
        if self.gait is not None and (self.previous_command or self.wave_deadband_rad > 0):
            raise ValueError(
                "a gait interface carries its own memory; it takes no previous command or deadband"
            )
        names = [f.name for f in self.fields]
        if self.actor_fields and [n for n in names if n in self.actor_fields] != list(self.actor_fields):
            raise ValueError(
                f"actor_fields {self.actor_fields!r} must be observation fields in the layout's order {names!r}"
            )

    @property
    def _gait_command_description(self) -> str:
        if self.gait is not None and self.gait.integral_rate > 0:
            return "the integral part of the gait's level and its steering bias last tick"
        return "the gait's level and steering bias last tick"

    @property
    def row_average_time_constants(self) -> dict[str, float]:
        """The row averages observed, field name to time constant (s), in the layout's order."""
        pairs = (("row_average", self.row_average_s), ("row_average_slow", self.row_trend_s))
        return {name: tau for name, tau in pairs if tau > 0}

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
                (ObservationField("loop_integral", 1, "rad", LOOP_INPUT_DESCRIPTION),)
                if self.loop_integral
                else ()
            )
            + tuple(
                ObservationField(
                    name,
                    self.camera.width,
                    "1",
                    f"the target row's exponential average, time constant {tau} s",
                )
                for name, tau in self.row_average_time_constants.items()
            )
            + (
                (
                    ObservationField("gait_phase", 2, "1", "sin and cos of the gait's phase this tick"),
                    ObservationField("gait_command", 2, "1", self._gait_command_description),
                )
                if self.gait is not None
                else ()
            )
        )

    @functools.cached_property
    def obs_size(self) -> int:
        return sum(f.size for f in self.fields)

    @functools.cached_property
    def actor_index(self) -> tuple[int, ...] | None:
        """Indices into the observation of the values the actor network reads, in the layout's order: those
        of :attr:`actor_fields`, or None when the actor reads every value (the training policy and the
        exported graph then select nothing)."""
        if not self.actor_fields:
            return None
        return tuple(i for name in self.actor_fields for i in range(self.obs_size)[self.obs_slice(name)])

    @property
    def actor_obs_size(self) -> int:
        """How many observation values the actor network reads (:attr:`actor_fields`)."""
        return self.obs_size if self.actor_index is None else len(self.actor_index)

    def obs_slice(self, name: str) -> slice:
        """The slice of the observation vector that holds field `name`."""
        start = 0
        for f in self.fields:
            if f.name == name:
                return slice(start, start + f.size)
            start += f.size
        raise KeyError(f"no observation field {name!r}; fields are {[f.name for f in self.fields]}")

    @property
    def action_size(self) -> int:
        """Values in the policy's raw action: 2 for a gait interface (rate and bias), else num_joints."""
        return 2 if self.gait is not None else self.num_joints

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

        if self.gait is not None:
            raise ValueError("a gait interface's action needs the gait's runner state; use GaitRunner.act")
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
        if d["gait"] is None:
            del d["gait"]
        elif not d["gait"]["integral_rate"]:
            del d["gait"]["integral_rate"]
        if not d["row_average_s"]:
            del d["row_average_s"]
        if not d["row_trend_s"]:
            del d["row_trend_s"]
        if not d["actor_fields"]:
            del d["actor_fields"]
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


PAPER_INTERFACE = PolicyInterface()
"""The paper's 49 observations (Table 1): what ``snaketrack train`` trains by default."""

WAVE_DEADBAND_RAD = 0.04
"""The deadband of :data:`SPEED_LOOP_INTERFACE` (rad): half the paced gait's smallest moving shape (0.081 rad
std with the recipe's 0.55-rad wave), four times a clone's residual shape where the gait is halted."""

SPEED_LOOP_INTERFACE = PolicyInterface(
    previous_command=True, loop_integral=True, speed_loop=2, wave_deadband_rad=WAVE_DEADBAND_RAD
)
"""The shipped policy's: the paper's 49 observations, the previous command and the paced speed loop's
memory (58 observations), with the :data:`WAVE_DEADBAND_RAD` on its joint targets."""

ROW_AVERAGE_S = 0.5
"""The learned policy's row average time constant (s): 10 ticks, about a 4.5x smaller flicker on a still row."""

GAIT_INTERFACE = PolicyInterface(gait=GaitGenerator(), row_average_s=ROW_AVERAGE_S)
"""The learned policy's: the paper's 49 observations, the row's average, the gait's phase (sin, cos) and its
previous level and bias (85 observations); 2 actions, the gait's amplitude level and its steering bias,
through :class:`GaitGenerator`."""

GAIT_INTEGRAL_RATE = 0.2
"""The integral part's rate of :data:`GAIT_INTEGRAL_INTERFACE` (share of the level's range per second at
u_level = 1): 5 s from a still body's integral to full amplitude, an integral time of 1 / (2 x 0.2) = 2.5 s
against the proportional part."""

GAIT_INTEGRAL_INTERFACE = PolicyInterface(
    gait=GaitGenerator(integral_rate=GAIT_INTEGRAL_RATE), row_average_s=ROW_AVERAGE_S
)
""":data:`GAIT_INTERFACE` with an integral part in the gait's level (85 observations, the last two the
integral part and the bias; 2 actions). An option of ``snaketrack train --interface gait-integral``: the
learned recipe uses :data:`GAIT_INTERFACE`, which held the target better (``docs/learned_policy.md``)."""

GAIT_INTEGRAL_SLOW_RATE = 0.03
"""The integral part's rate of :data:`GAIT_INTEGRAL_SLOW_INTERFACE`: an integral time of 1 / (2 x 0.03) =
17 s against the proportional part (:data:`GAIT_INTEGRAL_RATE`: 2.5 s). The paced controller's gains put
its integral time at kp / ki = 0.478 / 0.0122 = 39 s."""

GAIT_INTEGRAL_SLOW_INTERFACE = PolicyInterface(
    gait=GaitGenerator(integral_rate=GAIT_INTEGRAL_SLOW_RATE), row_average_s=ROW_AVERAGE_S
)
""":data:`GAIT_INTEGRAL_INTERFACE` with an integral part 7 times slower (85 observations; 2 actions): a
policy that needs a distance error to hold a pace builds the level that pace needs over tens of seconds,
as the paced controller's small integral gain does, while its exploration noise hardly moves the
integral. An option of ``snaketrack train --interface gait-integral-slow``: the learned recipe uses
:data:`GAIT_INTERFACE`, which kept fast targets better (``docs/learned_policy.md``)."""

GAIT_INTEGRAL_HIDDEN_RATE = 0.1
"""The integral part's rate of :data:`GAIT_INTEGRAL_HIDDEN_INTERFACE`: an integral time of 1 / (2 x 0.1) =
5 s, 10 s from a still body's integral to full amplitude at u_level = 1."""

GAIT_INTEGRAL_HIDDEN_INTERFACE = PolicyInterface(
    gait=GaitGenerator(integral_rate=GAIT_INTEGRAL_HIDDEN_RATE),
    row_average_s=ROW_AVERAGE_S,
    actor_fields=("joint_pos", "joint_vel", "head_speed", "target_row", "row_average", "gait_phase"),
)
""":data:`GAIT_INTEGRAL_INTERFACE` at a 5-s integral time, with the integral part and the bias fed to the
gait but not to the actor (85 observations, 83 of them the actor's; 2 actions). A policy that reads its
integral can cancel it and act as a proportional one again; this one cannot read it. An option of
``snaketrack train --interface gait-integral-hidden``."""

GAIT_ROW_INTEGRAL_INTERFACE = PolicyInterface(
    gait=GaitGenerator(integral_rate=GAIT_INTEGRAL_HIDDEN_RATE),
    row_average_s=ROW_AVERAGE_S,
    actor_fields=("target_row", "row_average", "gait_phase"),
)
""":data:`GAIT_INTEGRAL_HIDDEN_INTERFACE` whose actor reads only the camera: the row, its average and the
gait's phase (85 observations, 66 of them the actor's; 2 actions). With the joints' motion and the head
speed hidden too, nothing the actor reads says how fast the robot goes, so the action cannot depend on
the pace except through the row: a steady pace needs the mean action at 0, and the distance at which the
row gives 0 is the same at every pace. An option of ``snaketrack train --interface gait-row-integral``."""

ROW_TREND_S = 2.0
"""The slower row average's time constant (s) of :data:`GAIT_TREND_INTERFACE`: 40 ticks, lagging a ball
that grows or shrinks 1.5 s more than the 0.5-s average."""

GAIT_TREND_INTERFACE = PolicyInterface(
    gait=GaitGenerator(), row_average_s=ROW_AVERAGE_S, row_trend_s=ROW_TREND_S
)
""":data:`GAIT_INTERFACE` with a second, slower row average (117 observations): the difference of the two
averages tells a target that pulls away from one that stands, the pace the policy must match. An option of
``snaketrack train --interface gait-trend``."""

ROW_SLOW_S = 10.0
"""The slower row average's time constant (s) of :data:`GAIT_SLOW_INTERFACE`: 200 ticks, about one pace of
the learned recipe's target (10-30 s)."""

GAIT_SLOW_INTERFACE = PolicyInterface(
    gait=GaitGenerator(), row_average_s=ROW_AVERAGE_S, row_trend_s=ROW_SLOW_S
)
""":data:`GAIT_INTERFACE` with a second row average 20 times slower than the first (117 observations): the
distance kept over the last seconds, which a policy can weigh more than the last half second's without
reacting to its noise. A proportional policy needs a distance error to hold a pace; one that also reads
this slow average could hold the pace with a smaller error, as a lag compensator does. An option of
``snaketrack train --interface gait-slow``: the learned recipe uses :data:`GAIT_INTERFACE`, which did not
oscillate (``docs/learned_policy.md``)."""

INTERFACES: dict[str, PolicyInterface] = {
    "paper": PAPER_INTERFACE,
    "speed-loop": SPEED_LOOP_INTERFACE,
    "gait": GAIT_INTERFACE,
    "gait-integral": GAIT_INTEGRAL_INTERFACE,
    "gait-trend": GAIT_TREND_INTERFACE,
    "gait-slow": GAIT_SLOW_INTERFACE,
    "gait-integral-slow": GAIT_INTEGRAL_SLOW_INTERFACE,
    "gait-integral-hidden": GAIT_INTEGRAL_HIDDEN_INTERFACE,
    "gait-row-integral": GAIT_ROW_INTEGRAL_INTERFACE,
}
"""The supported interfaces by the name ``snaketrack train --interface`` takes."""

SUPPORTED_INTERFACES: dict[str, PolicyInterface] = {i.hash: i for i in INTERFACES.values()}
"""The interfaces this version of the code speaks, by hash: a policy file for one of them runs."""


RETIRED_INTERFACES: dict[str, str] = {
    "9b51e9948cc61453": (
        "its camera row is red intensity (redness times light), which this version replaced with target "
        "coverage (the share of each cell the calibrated colour classifier marks as the target), so the same "
        "49 numbers now mean something else; retrain or fine-tune it on the coverage row "
        "(`make policy`)"
    ),
    "eaa99ad8361f6fd7": (
        "it observes its previous command without the paced speed loop's memory (57 inputs), an interface "
        "this version no longer trains or runs; retrain it with `snaketrack train --interface speed-loop` "
        "or use the shipped policy"
    ),
    "e4dfb3fe81f6dd60": (
        "it observes the integral of paced speed loop 1, which this version retired for loop 2 (the "
        "integral plus a rate term); retrain it with `snaketrack train --interface speed-loop`"
    ),
    "5ec8276a2203aa6c": (
        "it observes paced speed loop 2 but sends its joint targets without the wave deadband that this "
        "version's speed-loop interface applies; retrain it with `snaketrack train --interface speed-loop`"
    ),
}
"""Interface hashes of earlier versions, and why a policy made for one cannot run on this one."""


class GaitRunner:
    """The runner state of a :class:`GaitGenerator` policy: the gait's phase, level state (the level, or its
    integral part with :attr:`GaitGenerator.integral_rate`) and bias.

    One tick, alike in the training env, the ONNX runner and the deploy loop: the observation takes
    :meth:`observation_parts` (this tick's phase, the previous level and bias); the joint targets come from
    :meth:`act` (the env, from the raw action) or the exported graph (which records its level and bias with
    :meth:`commanded`); then :meth:`advance` moves the phase on by one control period. :meth:`reset` is a
    still body at phase 0.
    """

    def __init__(self, interface: PolicyInterface):
        if interface.gait is None:
            raise ValueError(f"interface {interface.hash} drives no gait generator")
        self.gait = interface.gait
        self.dt = interface.control_period_s
        self.num_joints = interface.num_joints
        self.limit_rad = interface.joint_limit_rad
        self.reset()

    def reset(self) -> None:
        """Phase 0, bias 0 and the generator's initial level state: a still body (level -1), or an integral
        part at 0 (:attr:`GaitGenerator.initial_state`)."""
        self.phase, self.level, self.bias = 0.0, self.gait.initial_state, 0.0

    def observation_parts(self) -> dict:
        """The observation's ``gait_phase`` (sin, cos of this tick's phase) and ``gait_command`` (the previous
        level and bias), float32 (2,) each."""
        import numpy as np

        return {
            "gait_phase": np.array([math.sin(self.phase), math.cos(self.phase)], np.float32),
            "gait_command": np.array([self.level, self.bias], np.float32),
        }

    def act(self, action):
        """Joint targets (rad), float64 (num_joints,), for the raw action (u_level, u_bias) at this tick's
        phase; records the new level state and bias."""
        self.level, self.bias = self.gait.command(self.level, action, self.dt)
        level = self.gait.level(self.level, action)
        return self.gait.joint_targets(self.phase, level, self.bias, self.num_joints, self.limit_rad)

    def commanded(self, level: float, bias: float) -> None:
        """Record the level and bias the exported graph computed this tick."""
        self.level, self.bias = float(level), float(bias)

    def advance(self) -> None:
        """Move the phase on by one control period."""
        self.phase = (self.phase + self.gait.omega * self.dt) % (2.0 * math.pi)


class RowAverage:
    """The runner state of a :attr:`PolicyInterface.row_average_s` input: the target row's exponential
    average, a = a + (1 - exp(-dt / tau)) (row - a), started at the first row after :meth:`reset`. The env, the
    ONNX runner and the deploy loop each call :meth:`update` once a tick with the row the policy sees."""

    def __init__(self, interface: PolicyInterface, time_constant_s: float | None = None):
        """The interface's row average, or with `time_constant_s` (s) another it observes (its
        :attr:`PolicyInterface.row_trend_s`)."""
        tau = interface.row_average_s if time_constant_s is None else time_constant_s
        if interface.row_average_s <= 0 or tau <= 0:
            raise ValueError(f"interface {interface.hash} observes no row average")
        self.alpha = 1.0 - math.exp(-interface.control_period_s / tau)
        self.value = None
        """The latest average, float32 (camera width,), None before the first row."""

    def reset(self) -> None:
        self.value = None

    def update(self, row):
        """The average after this tick's `row` (coverage, (camera width,)), float32."""
        import numpy as np

        row = np.asarray(row, np.float32).reshape(-1)
        self.value = (
            row.copy() if self.value is None else self.value + np.float32(self.alpha) * (row - self.value)
        )
        return self.value


class RowAverages:
    """The runner state of every row average an interface observes
    (:attr:`PolicyInterface.row_average_time_constants`): one :class:`RowAverage` per field. The env, the
    ONNX runner and the deploy loop each keep one."""

    def __init__(self, interface: PolicyInterface):
        self.averages = {
            name: RowAverage(interface, tau) for name, tau in interface.row_average_time_constants.items()
        }
        """Field name to its :class:`RowAverage` (empty for an interface that observes none)."""

    def reset(self) -> None:
        for average in self.averages.values():
            average.reset()

    def update(self, row) -> dict:
        """Each average after this tick's `row` (coverage, (camera width,)), by field name."""
        return {name: average.update(row) for name, average in self.averages.items()}

    def latest(self, row) -> dict:
        """Each average as of the last row it was updated with (`row` for one not updated yet), by field
        name, without updating: for a tick the policy did not act on."""
        return {name: row if a.value is None else a.value for name, a in self.averages.items()}
