"""The configuration of one PPO run (:class:`TrainConfig`), the env it trains in, and its checks.

:mod:`snaketrack.train.ppo` runs it; ``snaketrack train`` (:mod:`snaketrack.train.train_cli`) reads it
from the command line; the callbacks, pretraining and the recipe build on it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from snaketrack.interface import INTERFACES
from snaketrack.task import TASK
from snaketrack.train.perception_noise import NO_PERCEPTION_NOISE, PerceptionRandomization
from snaketrack.train.run_folder import holds_run, vecnormalize_beside
from snaketrack.train.select_policy import VALIDATION_SEEDS
from snaketrack.usage import UsageError

InterfaceName = Literal[tuple(INTERFACES)]
"""The names ``--interface`` takes: those of :data:`snaketrack.interface.INTERFACES`."""


@dataclass(frozen=True)
class TrainConfig:
    """PPO training of the tracking policy."""

    run_dir: str = "runs/default"
    """Folder for checkpoints, logs and the final model."""
    total_steps: int = 3_000_000
    """Environment steps to train for (the paper used 3 million)."""
    seed: int = 1
    """Seeds PPO, the envs and their random tracks."""
    n_envs: int = 2
    """Parallel envs, spread over --workers subprocesses."""
    workers: int | None = None
    """Processes that step the envs, each its share in turn (None: one per env, at most one per core; 1:
    all in the main process). More envs than cores pay the policy's forward pass once for many env steps
    (bench/bench_ppo.py measures it)."""
    n_steps: int = 1024
    """Steps per env per update (the paper: 1024 steps per update)."""
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    critic_warmup_steps: int = 0
    """Train only the value function for this many env steps before the policy may change. A warm-started
    policy (--init-policy) meets an untrained critic whose first advantages are noise; without a
    warm-up the first updates undo the cloned gait."""
    bc_demonstrations: str | None = None
    """demonstrations.npz from `snaketrack.train.pretrain`: after every PPO update the policy's mean also
    takes `bc_steps` gradient steps toward these expert actions (a behaviour-cloning anchor, DAPG-like)."""
    bc_steps: int = 20
    bc_batch_size: int = 512
    freeze_log_std: bool = False
    """Keep the exploration std at log_std_init instead of learning it. A learned std on this task can grow
    into the gait itself: the noisy policy slithers while its mean (the deployed, deterministic policy)
    stands still."""
    sde_sample_freq: int = 0
    """0: the exploration noise is drawn anew every tick (SB3's Gaussian policy). N > 0: generalized
    state-dependent exploration (gSDE, SB3's use_sde): the noise is a linear function of the actor's
    last hidden layer whose weights are drawn anew every N ticks, so it stays correlated over N ticks. The
    body takes seconds to answer a change of the gait's level; noise drawn every tick (50 ms) averages out
    before it moves the body. With gSDE, --log-std-init is the log std of those weights, not of the
    action."""
    target_kl: float | None = None
    """Stop an update's epochs early when the policy's KL divergence exceeds this (None: never)."""
    log_std_init: float = -1.6
    """Initial log std of the Gaussian policy (raw action units; -1.6 is std 0.2, about 0.2 rad)."""
    hidden_sizes: tuple[int, ...] = (128, 128)
    """Two hidden layers, as in the paper."""
    track: str = "random"
    """Training track (a new seed every episode): "random" as in the paper, or "mixed" (random polylines,
    sine waves and zigzags of other sizes than the test tracks')."""
    max_episode_steps: int = 1000
    lost_after_s: float = TASK.lost_after_s
    """Seconds without the target in view before an episode ends."""
    keep_weight: float = 0.0
    """Weight of the distance-keeping shaping term (0: the paper's reward)."""
    bearing_weight: float = 0.0
    """Weight of the bearing shaping term (0: the paper's reward)."""
    hold_weight: float = 0.0
    """Weight of the hold term, a Gaussian of the distance error of width --hold-width-m (0: off)."""
    hold_width_m: float = 0.25
    """Width (sigma, m) of the hold term."""
    randomize: bool = True
    """Domain randomization on (the default DomainRandomization ranges)."""
    pace: str = "authors"
    """Target pace during training: "authors" (2-to-6 m rule) or "constant"."""
    target_speed: tuple[float, float] = (0.25, 0.35)
    """Range (m/s) the target's speed is drawn from under randomization."""
    pace_segment_s: tuple[float, float] | None = None
    """The target changes pace every U(lo, hi) seconds within an episode, a new speed from
    --target-speed each time (None: one speed per episode)."""
    stop_share: float = 0.0
    """With --pace-segment-s: the share of segments in which the target stops."""
    missed_share: tuple[float, float] = PerceptionRandomization.missed_share
    """Under randomization, the range the episode's missed share is drawn from: each step the target's
    covered cells lose a share U(0, missed share) of their coverage (snaketrack.train.perception_noise). The
    loss is one-sided, so a policy trained with it sees the target smaller on average, by a quarter of the
    upper bound (7.5% at 0.3), than a camera that misses nothing."""
    perception_noise: bool = True
    """Under randomization, also randomize what the camera and classifier do to the row (missed coverage,
    blur, noise, false blobs, a frame's latency; snaketrack.train.perception_noise). --no-perception-noise
    keeps the physics and sensor randomization and gives the policy the clean ray-cast row."""
    head_speed: Literal["kinematic", "velocimeter"] = "kinematic"
    """The head-speed observation: "kinematic" (the robot's own estimate from joint motion, what deploy
    computes on hardware) or "velocimeter" (the simulator's sensor, which the robot does not have)."""
    interface: InterfaceName = "paper"
    """What the policy observes and does (snaketrack.interface's INTERFACES): "paper", the paper's 49 inputs
    and 8 joint targets; "speed-loop", 58 inputs: those, its previous command and the paced speed loop's
    memory, with a deadband on its joint targets; or "gait", 85 inputs: the 49, the row's average, the
    gait's phase and its previous level and bias, and 2 actions that drive the gait generator; or
    "gait-integral", the same with an integral part in the gait's level (its state observed in place of the
    previous level); "gait-integral-slow", with a slower integral part; "gait-integral-hidden", with an
    integral part (5 s) that the actor does not read (83 of the 85 are its inputs); "gait-row-integral",
    the same with an actor that reads only the row, its average and the phase; or "gait-trend", the gait's with a
    second, slower row average (117 inputs, 2 s); or "gait-slow", the same with a 10-s second average. The
    exported file says which, and deploy supplies it."""
    privileged_critic: bool = False
    """An asymmetric critic (snaketrack.train.privileged_critic): the value network also sees the true
    distance, bearing, target pace, head speed and the episode's missed share. The actor, and so the exported
    file, sees only the interface's inputs."""
    command_memory: Literal["executed", "mean"] = "executed"
    """With an interface that observes the previous command, what that input holds in PPO's rollouts:
    "executed" (the sampled action the env was stepped with, exploration noise included) or "mean" (the
    policy's mean action, what the deployed policy is told; snaketrack.train.mean_command)."""
    eval_every: int = 50_000
    """Evaluate the deterministic policy every this many env steps (logged under eval_deterministic/)."""
    checkpoint_every: int = 200_000
    """Save a checkpoint every this many env steps."""
    resume: str | None = None
    """A run folder to go on with (its saved settings, from where it stands; --total-steps then means that
    many more), or a checkpoint .zip to continue from (its vecnormalize .pkl beside it) with the options
    given, --total-steps more steps into --run-dir (which may be the folder the checkpoint came from)."""
    init_policy: str | None = None
    """A model .zip whose policy weights (and beside it, vecnormalize .pkl) start this run, e.g. from
    `snaketrack.train.pretrain`."""
    freeze_obs_norm: bool = False
    """Keep the observation normalization's mean and std as the run starts with them instead of updating
    them while training. For fine-tunes (--init-onnx, --init-policy): new statistics change what the
    started policy sees, and so its behaviour, before any gradient step (snaketrack.train.frozen_norm)."""
    init_onnx: str | None = None
    """An exported policy file (.onnx) whose actor weights and observation normalization start this run
    (snaketrack.train.onnx_init); the critic starts fresh, so give --critic-warmup-steps."""
    overwrite: bool = False
    """Replace the run already in --run-dir (its config, logs, checkpoints/, best/, final model)."""
    final_eval_seeds: tuple[int, ...] = VALIDATION_SEEDS[:3]
    """Random validation tracks on which the best checkpoint is evaluated at the end (constant pace,
    --max-episode-steps each; never the report's tracks). Give none to skip."""
    progress_bar: bool = True
    """A live progress bar on a terminal; without it (or when stderr is not a terminal) plain progress
    lines, for a log file. Evaluation lines print either way."""


def env_config(cfg: TrainConfig):
    """The training env's :class:`snaketrack.train.env.EnvConfig` for `cfg` (a new random track every
    episode)."""
    from snaketrack.sim.tracks import PaceRule
    from snaketrack.train.env import EnvConfig, RewardConfig
    from snaketrack.train.randomization import DomainRandomization

    return EnvConfig(
        track=cfg.track,
        track_seed=None,
        pace=PaceRule(mode=cfg.pace),
        max_steps=cfg.max_episode_steps,
        lost_after_s=cfg.lost_after_s,
        randomization=DomainRandomization(
            target_speed=cfg.target_speed,
            pace_segment_s=cfg.pace_segment_s,
            stop_share=cfg.stop_share,
            perception=PerceptionRandomization(missed_share=cfg.missed_share)
            if cfg.perception_noise
            else NO_PERCEPTION_NOISE,
        )
        if cfg.randomize
        else None,
        reward=RewardConfig(
            keep_weight=cfg.keep_weight,
            bearing_weight=cfg.bearing_weight,
            hold_weight=cfg.hold_weight,
            hold_width_m=cfg.hold_width_m,
        ),
        head_speed=cfg.head_speed,
        interface=policy_interface(cfg),
    )


def policy_interface(cfg: TrainConfig):
    """The :class:`snaketrack.interface.PolicyInterface` that `cfg` trains a policy of."""
    return INTERFACES[cfg.interface]


COMMAND_MEMORIES = ("executed", "mean")
"""--command-memory: what the previous-command input holds in PPO's rollouts, the sampled action the env
executed, or the policy's mean action (what the deployed, deterministic policy is told)."""


def worker_count(cfg: TrainConfig) -> int:
    """The processes that step `cfg`'s envs: --workers, else one per env up to the machine's cores."""
    if cfg.workers is not None:
        return min(cfg.workers, cfg.n_envs)
    return max(1, min(cfg.n_envs, os.cpu_count() or 1))


def observation_size(cfg: TrainConfig) -> int:
    """Values in the training observation: the interface's, then the critic's own with --privileged-critic."""
    from snaketrack.train.privileged_critic import CRITIC_STATE

    return policy_interface(cfg).obs_size + (len(CRITIC_STATE) if cfg.privileged_critic else 0)


def _check_checkpoint(option: str, path: Path, interface, size: int) -> None:
    """A model .zip from `snaketrack train` with its vecnormalize .pkl beside it, both readable, for a run on
    `interface` (a PolicyInterface) whose observations hold `size` values."""
    import pickle
    import zipfile

    if not zipfile.is_zipfile(path):
        raise UsageError(f"{option} {str(path)!r} is not a stable-baselines3 checkpoint (not a zip file)")
    with zipfile.ZipFile(path) as z:
        missing = [m for m in ("data", "policy.pth") if m not in z.namelist()]
    if missing:
        raise UsageError(
            f"{option} {str(path)!r} is not a stable-baselines3 checkpoint (no {', '.join(missing)})"
        )
    try:
        stats = vecnormalize_beside(path)
    except FileNotFoundError as err:
        raise UsageError(f"{option}: {err}") from err
    try:
        with open(stats, "rb") as f:
            shape = tuple(pickle.load(f).obs_rms.mean.shape)
    except Exception as err:  # a truncated or foreign pickle raises anything from EOFError to AttributeError
        raise UsageError(
            f"{option}: {stats} is not a readable VecNormalize file ({type(err).__name__})"
        ) from err
    if shape != (size,):
        critic = " (with the privileged critic's inputs)" if size != interface.obs_size else ""
        raise UsageError(f"{option}: {stats} normalizes {shape} observations, this run's has ({size},)"
                         + critic + _interface_hint(interface))  # fmt: skip


def _interface_hint(interface, joint_actions: bool = False) -> str:
    """What to pass when a file's observation count is another supported interface's (with `joint_actions`,
    only those whose actions are joint targets: a demonstrations file's)."""
    others = [f"--interface {name} ({i.obs_size} inputs)" for name, i in INTERFACES.items()
              if i != interface and not (joint_actions and i.gait is not None)]  # fmt: skip
    return "; is it a run of " + " or ".join(others) + "?"


def _check_demonstrations(path: Path, I) -> None:  # noqa: E741 - the interface, as elsewhere
    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in ("obs", "actions") if k not in data.files]
            if missing:
                raise UsageError(f"--bc-demonstrations {str(path)!r} lacks the array(s) {', '.join(missing)}; "
                                 "it needs obs and actions")  # fmt: skip
            obs, actions = data["obs"].shape, data["actions"].shape
    except UsageError:
        raise
    except Exception as err:  # not a zip, truncated, ...
        raise UsageError(
            f"--bc-demonstrations {str(path)!r} is not a readable .npz ({type(err).__name__}); "
            "make one with `python -m snaketrack.train.pretrain`"
        ) from err
    if len(obs) != 2 or obs[1] != I.obs_size or actions != (obs[0], I.num_joints):
        hint = _interface_hint(I, joint_actions=True)
        raise UsageError(f"--bc-demonstrations {str(path)!r} holds obs {obs} and actions {actions}; "
                         f"expected (N, {I.obs_size}) and (N, {I.num_joints})" + hint)  # fmt: skip


def check_config(cfg: TrainConfig) -> None:
    """Raise UsageError, saying what to do, for a config that cannot train (before anything is written)."""
    from snaketrack.sim.tracks import PACES, TRACKS
    from snaketrack.train.env import HEAD_SPEED_SOURCES

    positive = {"--total-steps": cfg.total_steps, "--n-envs": cfg.n_envs, "--n-steps": cfg.n_steps,
                "--batch-size": cfg.batch_size, "--n-epochs": cfg.n_epochs, "--eval-every": cfg.eval_every,
                "--checkpoint-every": cfg.checkpoint_every, "--max-episode-steps": cfg.max_episode_steps}  # fmt: skip
    for option, value in positive.items():
        if value < 1:
            raise UsageError(f"{option} must be >= 1, got {value}")
    if cfg.workers is not None and cfg.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {cfg.workers} (1 steps every env in the main process)")
    if cfg.n_steps * cfg.n_envs < 2:
        raise UsageError("--n-steps x --n-envs must be >= 2 (PPO normalizes advantages over a rollout)")
    if not cfg.learning_rate > 0 or not math.isfinite(cfg.learning_rate):
        raise UsageError(f"--learning-rate must be > 0, got {cfg.learning_rate}")
    if cfg.interface not in INTERFACES:
        raise UsageError(f"unknown --interface {cfg.interface!r}; choose one of {', '.join(INTERFACES)}")
    if cfg.command_memory not in COMMAND_MEMORIES:
        raise UsageError(
            f"unknown --command-memory {cfg.command_memory!r}; known: {', '.join(COMMAND_MEMORIES)}"
        )
    if cfg.command_memory != "executed" and not INTERFACES[cfg.interface].previous_command:
        raise UsageError("--command-memory applies only to an --interface that observes the previous command "
                         "(speed-loop)")  # fmt: skip
    if cfg.track not in TRACKS:
        raise UsageError(f"unknown --track {cfg.track!r}; known tracks: {', '.join(sorted(TRACKS))}")
    if cfg.pace not in PACES:
        raise UsageError(f"unknown --pace {cfg.pace!r}; choose one of {', '.join(PACES)}")
    lo, hi = cfg.target_speed
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
        raise UsageError(f"--target-speed LOW HIGH must satisfy 0 <= LOW <= HIGH (m/s), got {lo} {hi}")
    if cfg.pace_segment_s is not None:
        lo, hi = cfg.pace_segment_s
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise UsageError(f"--pace-segment-s LOW HIGH must satisfy 0 < LOW <= HIGH (s), got {lo} {hi}")
    if not cfg.perception_noise and not cfg.randomize:
        raise UsageError("--no-perception-noise applies only with --randomize (without it the row is clean)")
    if not cfg.perception_noise and tuple(cfg.missed_share) != PerceptionRandomization.missed_share:
        raise UsageError("--missed-share is a perception noise; it cannot be set with --no-perception-noise")
    if cfg.sde_sample_freq < 0:
        raise UsageError(
            f"--sde-sample-freq must be >= 0 ticks (0: noise drawn every tick), got {cfg.sde_sample_freq}"
        )
    if not 0 <= cfg.stop_share <= 1:
        raise UsageError(f"--stop-share must be in [0, 1], got {cfg.stop_share}")
    lo, hi = cfg.missed_share
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi < 1):
        raise UsageError(f"--missed-share LOW HIGH must satisfy 0 <= LOW <= HIGH < 1, got {lo} {hi}")
    if cfg.head_speed not in HEAD_SPEED_SOURCES:
        raise UsageError(
            f"unknown --head-speed {cfg.head_speed!r}; choose one of {', '.join(HEAD_SPEED_SOURCES)}"
        )
    starts = [o for o, v in (("--resume", cfg.resume), ("--init-policy", cfg.init_policy),
                             ("--init-onnx", cfg.init_onnx)) if v]  # fmt: skip
    if len(starts) > 1:
        raise UsageError(f"give at most one of {', '.join(starts)}: each one sets the starting weights")
    run_dir = Path(cfg.run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise UsageError(f"--run-dir {cfg.run_dir!r} is a file, not a folder")
    if cfg.overwrite and cfg.resume:
        raise UsageError(
            "give --resume (continue the run in --run-dir) or --overwrite (replace it), not both"
        )
    if holds_run(run_dir) and not (cfg.resume or cfg.overwrite):
        raise UsageError(
            f"{cfg.run_dir} already holds a run (config.json); pass --resume CHECKPOINT.zip to continue it, "
            "--overwrite to replace it, or another --run-dir"
        )
    files = {"--resume": cfg.resume, "--init-policy": cfg.init_policy, "--init-onnx": cfg.init_onnx,
             "--bc-demonstrations": cfg.bc_demonstrations}  # fmt: skip
    for option, value in files.items():
        if value is None:
            continue
        path = Path(value)
        if not path.is_file():
            raise UsageError(f"{option} {value!r}: no such file")
        if cfg.overwrite and path.resolve().is_relative_to(run_dir.resolve()):
            raise UsageError(f"{option} {value!r} lies in --run-dir, which --overwrite would clear")
    interface = policy_interface(cfg)
    if interface.gait is not None:
        for option in ("--bc-demonstrations", "--init-onnx"):
            if files[option]:
                raise UsageError(f"{option} gives joint-target actions; a --interface gait policy acts through "
                                 "the gait generator and trains from scratch (or --resume / --init-policy)")  # fmt: skip
    if cfg.privileged_critic:
        for option in ("--bc-demonstrations", "--init-onnx"):
            if files[option]:
                raise UsageError(f"{option} does not go with --privileged-critic: it starts or anchors a "
                                 "critic of the interface's inputs alone")  # fmt: skip
        if cfg.command_memory != "executed":
            raise UsageError("--command-memory mean does not go with --privileged-critic")
    for option in ("--resume", "--init-policy"):
        if files[option]:
            _check_checkpoint(option, Path(files[option]), interface, observation_size(cfg))
    if cfg.init_onnx:
        from snaketrack.policy_file import PolicyFileError
        from snaketrack.train.onnx_init import policy_weights

        try:
            policy_weights(cfg.init_onnx, interface)
        except PolicyFileError as err:
            raise UsageError(f"--init-onnx: {err}") from err
    if cfg.bc_demonstrations:
        _check_demonstrations(Path(cfg.bc_demonstrations), interface)


def resumed_config(run_dir: Path, total_steps: int | None = None) -> TrainConfig:
    """The config that goes on with the run in `run_dir` with its saved settings (config.json), from where
    it stands (its final model, else its latest checkpoint): to the step count its last session aimed at,
    or `total_steps` more. Raises UsageError, saying what to do, when there is nothing to go on from."""
    import dataclasses
    import json

    from snaketrack.train.run_folder import CONFIG_NAME, latest_model

    run_dir = Path(run_dir)
    if not holds_run(run_dir):
        raise UsageError(f"--resume {str(run_dir)!r}: no run there (no {CONFIG_NAME}); give a run folder of "
                         "`snaketrack train` or a checkpoint .zip")  # fmt: skip
    try:
        saved = json.loads((run_dir / CONFIG_NAME).read_text())
        fields = {f.name for f in dataclasses.fields(TrainConfig)}
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in saved["train"].items() if k in fields}
        cfg = TrainConfig(**values)
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise UsageError(f"--resume {str(run_dir)!r}: its {CONFIG_NAME} is not readable ({err}); resume a "
                         "checkpoint .zip with the run's options instead") from err  # fmt: skip
    where = latest_model(run_dir)
    if where is None:
        raise UsageError(f"--resume {str(run_dir)!r}: the run saved no checkpoint yet; start it again with "
                         "--overwrite")  # fmt: skip
    model_zip, steps = where
    if total_steps is None:
        end = saved.get("end_steps", cfg.total_steps if cfg.resume is None else None)
        if end is None or end <= steps:
            raise UsageError(f"--resume {str(run_dir)!r}: the run is done at {steps:,} steps; give "
                             "--total-steps N to train N more")  # fmt: skip
        total_steps = int(end) - steps
    return dataclasses.replace(cfg, run_dir=str(run_dir), resume=str(model_zip), total_steps=total_steps,
                               overwrite=False, init_policy=None, init_onnx=None)  # fmt: skip
