"""The recipes' settings: one frozen config per stage, and the named recipes (:data:`RECIPES`).

:mod:`snaketrack.train.recipe` runs a :class:`Recipe`'s stages in order; ``snaketrack recipe NAME`` picks
one by name. ``docs/training.md`` describes each stage and its settings.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from snaketrack.train.pace_table import PACE_TABLE_SPEEDS
from snaketrack.train.perception_noise import PerceptionRandomization

TEST_TRACK_KINDS = ("line", "wave", "zigzag", "random")
"""The kinds of the paper's test tracks."""


@dataclass(frozen=True)
class TaskSettings:
    """The training world every stage shares."""

    target_speed: tuple[float, float] = (0.0, 0.45)
    """Target pace range (m/s)."""
    pace_segment_s: tuple[float, float] = (4.0, 12.0)
    """The target takes a new pace every U(lo, hi) s."""
    stop_share: float = 0.2
    """Share of those segments in which it stands still."""
    missed_share: tuple[float, float] = PerceptionRandomization.missed_share
    """Range of the perception randomization's missed share (``snaketrack train --missed-share``): the
    upper bound of the coverage a step's row loses. The loss is one-sided, a quarter of the bound on
    average."""
    perception_noise: bool = True
    """The perception randomization on the training row (blur, noise, false blobs, missed coverage, a frame's
    latency; ``snaketrack train --no-perception-noise``). False: a clean row, the physics and sensor
    randomization still drawn."""
    head_speed: str = "kinematic"
    """The head-speed observation: the robot's own estimate from joint motion."""
    interface: str = "paper"
    """What the policy observes: a name in :data:`snaketrack.interface.INTERFACES` ("paper": 49 inputs,
    "speed-loop": 58, the previous command and the paced speed loop's memory with a deadband)."""
    command_memory: str = "executed"
    """With an interface that observes the previous command: what that input holds in the demonstrations
    and PPO's rollouts, "executed" (the noisy action the env was stepped with) or "mean" (the clean label,
    and the policy's mean action: what the deployed policy is told)."""
    pace: str = "constant"
    """Pace rule: the target keeps its pace whatever the robot does, so falling behind loses it and ends
    the episode. (The authors' rule waits for a robot beyond 6 m, which teaches a policy to hang back.)"""
    max_episode_steps: int = 600
    keep_weight: float = 0.02
    """The per-step distance term. The paper's distance-change term sums over an episode to the change
    from the first step to the last, so it does not say where to stay; this term does."""
    bearing_weight: float = 0.02
    """The per-step bearing term."""
    hold_weight: float = 0.0
    """The per-step hold term, a Gaussian of the distance error (0: off)."""
    n_envs: int = 16
    """Envs per PPO stage; each stage's ``n_steps`` is per env, so a rollout is ``n_envs x n_steps``."""
    workers: int = 2
    """Processes the envs are spread over: the policy's forward pass is paid once per vector step, so
    many envs per process collect faster (``bench/bench_ppo.py``)."""


@dataclass(frozen=True)
class CloneStage:
    """The warm start: DART demonstrations of a gait-equation teacher and a behaviour clone of them."""

    samples: int = 150_000
    """Demonstration steps (env steps, counted in the budget)."""
    epochs: int = 10
    batch_size: int = 1024
    action_noise: float = 0.15
    """DART noise on the executed action (raw units), so the teacher is shown how to recover."""
    teacher_cos_power: float = 1.0
    """1: the baseline with the perspective-corrected distance estimate."""
    teacher_gait: str = "tuned"
    """"tuned": the paper's baseline, whose frequency loop holds 4 m at one pace only; "paced": the gait
    equation with its speed loop on the amplitude (:class:`snaketrack.controller.PacedGaitController`)."""
    teacher_spatial_freq: float | None = None
    """The paced teacher's wave (rad between neighbouring joints); None: that of
    :data:`snaketrack.controller.PACED_GAIT_PARAMS`."""


@dataclass(frozen=True)
class PPOStage:
    """A PPO stage: by default anchored to demonstrations (a behaviour-cloning step after every update);
    the learned recipe's starts from scratch with no demonstrations (``bc_steps`` unused)."""

    steps: int
    learning_rate: float = 3e-5
    log_std_init: float = -2.5
    """Exploration std exp(-2.5) = 0.08 raw action units, frozen."""
    freeze_log_std: bool = True
    """Keep the exploration std at `log_std_init` (False: PPO learns it)."""
    gamma: float = 0.99
    gae_lambda: float = 0.95
    target_kl: float | None = 0.01
    n_epochs: int = 5
    n_steps: int = 128
    """Steps per env per update: 2,048 per rollout with the task's 16 envs."""
    batch_size: int = 256
    critic_warmup_steps: int = 60_000
    bc_steps: int = 20
    checkpoint_every: int = 250_000
    eval_every: int = 50_000
    freeze_obs_norm: bool = True
    """Keep the observation statistics the stage starts with (the clone's, or the previous stage's): running
    updates change a started policy's behaviour with no gradient step (``train --freeze-obs-norm``)."""


@dataclass(frozen=True)
class DemoStage:
    """Demonstrations of the anchored stage's best policy, the refined stage's anchor."""

    samples: int = 100_000
    action_noise: float = 0.15


@dataclass(frozen=True)
class SelectStage:
    """Every candidate (the clone, every PPO checkpoint) scored on validation tracks only."""

    seeds: tuple[int, ...] = (2001, 2002, 2003, 2004)
    """Random tracks of the pace runs: the target at each constant pace in `paces` (m/s), `steps` steps."""
    paces: tuple[float, ...] = PACE_TABLE_SPEEDS
    steps: int = 3000
    """The pace table's length: shorter runs miss a slow creep towards a standing target."""
    bar_tracks: tuple[str, ...] = TEST_TRACK_KINDS
    """Track kinds of the bar runs: the test tracks' kinds, on validation seeds `bar_seeds`, in the test
    report's protocol (the authors' pace, `bar_steps` steps), each judged by the per-run bar against the
    baseline on the same track (:func:`snaketrack.train.recipe_select.meets_test_bar`)."""
    bar_seeds: tuple[int, ...] = tuple(range(2001, 2011))
    bar_steps: int = 3000
    standing_seeds: tuple[int, ...] = ()
    """More random tracks on which the target stands 4 m ahead (pace 0, `steps` steps), judged by the pace
    bar with the pace runs: four standing runs cannot tell a file that holds a standing target from one that
    rolls in. Empty: the pace runs only."""


@dataclass(frozen=True)
class EvaluateStage:
    """The chosen file on the test tracks, the pace table and validation tracks."""

    test_seeds: tuple[int, ...] = (1, 2)
    """Seeds of the four test tracks (``snaketrack eval --seeds``)."""
    pace_seeds: tuple[int, ...] = (1, 2)
    """Random-track seeds of the pace table."""
    paces: tuple[float, ...] = PACE_TABLE_SPEEDS
    steps: int = 3000
    tracks: tuple[str, ...] = TEST_TRACK_KINDS
    in_view_seeds: tuple[int, ...] = tuple(range(2001, 2021))
    """Validation "mixed" tracks on which the chosen file must keep the target in view."""


@dataclass(frozen=True)
class Recipe:
    """Every stage's config; :data:`RECIPES` holds the named ones."""

    name: str
    task: TaskSettings = field(default_factory=TaskSettings)
    clone: CloneStage = field(default_factory=CloneStage)
    anchored: PPOStage = field(default_factory=lambda: PPOStage(steps=1_500_000))
    self_demos: DemoStage = field(default_factory=DemoStage)
    refined: PPOStage = field(default_factory=lambda: PPOStage(steps=1_250_000, critic_warmup_steps=0))
    select: SelectStage = field(default_factory=SelectStage)
    evaluate: EvaluateStage = field(default_factory=EvaluateStage)
    learned: PPOStage | None = None
    """A recipe that learns from scratch: this one PPO stage, with no demonstrations, no clone and no
    hand-made controller, replaces the clone, anchored, self_demos and refined stages (then unused)."""

    @property
    def env_steps(self) -> int:
        """Environment steps that learning simulates: demonstrations and PPO, every stage."""
        if self.learned is not None:
            return self.learned.steps
        return self.clone.samples + self.anchored.steps + self.self_demos.samples + self.refined.steps


def _smoke_ppo(critic_warmup_steps: int) -> PPOStage:
    return PPOStage(steps=512, n_steps=256, batch_size=64, n_epochs=1, critic_warmup_steps=critic_warmup_steps,
                    bc_steps=1, checkpoint_every=256, eval_every=256)  # fmt: skip


LEARNED_PPO = PPOStage(
    steps=3_000_000, learning_rate=3e-4, log_std_init=-1.0, freeze_log_std=False, gamma=0.999, gae_lambda=0.98,
    target_kl=None, n_epochs=5, n_steps=128, batch_size=256, critic_warmup_steps=0, bc_steps=0,
    checkpoint_every=250_000, eval_every=100_000, freeze_obs_norm=False,
)  # fmt: skip
"""The learned recipe's PPO: from scratch, through the gait generator. gamma 0.999 (a 50 s horizon at 20 Hz,
where the body needs 10-15 s to reach speed) and lambda 0.98, as the RL Zoo's Swimmer; the exploration std
starts at exp(-1) = 0.37 of the actions' half range and is learned."""

RECIPES = {
    "default": Recipe(
        "default",
        task=TaskSettings(interface="speed-loop", command_memory="mean"),
        clone=CloneStage(teacher_gait="paced", epochs=30, teacher_spatial_freq=0.55),
        anchored=PPOStage(steps=1_000_000),
        refined=PPOStage(steps=500_000, critic_warmup_steps=0),
        select=SelectStage(standing_seeds=tuple(range(2005, 2021))),
    ),
    "learned": Recipe(
        "learned",
        task=TaskSettings(
            interface="gait",
            keep_weight=0.3,
            bearing_weight=0.1,
            pace_segment_s=(30.0, 60.0),  # steady paces: the body needs 10-15 s to reach speed
            perception_noise=False,  # a clean row (docs/learned_policy.md)
        ),
        learned=LEARNED_PPO,
        select=SelectStage(standing_seeds=tuple(range(2005, 2021))),
    ),
    "smoke": Recipe(
        "smoke",
        task=TaskSettings(max_episode_steps=100, n_envs=1, workers=1),
        clone=CloneStage(samples=600, epochs=1, batch_size=128),
        anchored=_smoke_ppo(critic_warmup_steps=256),
        self_demos=DemoStage(samples=300),
        refined=_smoke_ppo(critic_warmup_steps=0),
        select=SelectStage(
            seeds=(2001,), paces=(0.0, 0.3), steps=60, bar_tracks=("line",), bar_seeds=(2001,), bar_steps=60
        ),
        evaluate=EvaluateStage(
            test_seeds=(1,),
            pace_seeds=(1,),
            paces=(0.0, 0.3),
            steps=60,
            tracks=("line",),
            in_view_seeds=(2001, 2002),
        ),  # fmt: skip
    ),
}
RECIPES["learned-smoke"] = Recipe(
    "learned-smoke",
    task=replace(RECIPES["learned"].task, max_episode_steps=100, n_envs=1, workers=1),
    learned=_smoke_ppo(critic_warmup_steps=0),
    select=RECIPES["smoke"].select,
    evaluate=RECIPES["smoke"].evaluate,
)  # fmt: skip
"""``default``: the shipped policy's (1.75M env steps): a behaviour clone of the paced gait-equation
teacher with its wave at 0.55 rad, the speed-loop interface (58 inputs, the rollouts feeding back the
policy's mean action), anchored PPO stages of 1.0M and 0.5M steps, and a selection that holds a standing
target on 20 validation tracks. ``learned``: PPO from scratch through the gait generator (the gait
interface, 85 inputs and 2 actions; 3M env steps), no demonstrations, no clone, no hand-made controller,
in a world with the physics and sensors randomized, a clean row and a new pace every 30-60 s, with the same
selection. ``smoke`` and ``learned-smoke``: the two pipelines on a few thousand steps, to
check that they run end to end (tests, a new machine); their policies do not track."""
