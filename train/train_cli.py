"""``snaketrack train``: PPO (stable-baselines3) on SnakeTracking-v0 with random tracks and randomization.

A run's folder holds everything needed to export and reproduce it (:mod:`snaketrack.train.run_folder`
says what is where); the callbacks that log and steer training are in :mod:`snaketrack.train.callbacks`.

Usage::

    snaketrack train --run-dir runs/default --total-steps 3000000 --seed 1
    snaketrack train --resume runs/default/checkpoints/ppo_1000000_steps.zip --run-dir runs/default
    snaketrack train --recipe default --seeds 1               # the whole pipeline, RUN_DIR/seed_1
    snaketrack train --recipe default --seeds 1 2 3           # one Ray trial per seed (--address: a cluster)

Budgets on this 2-core machine (README "Measured figures", reports/policy/TRAINING.md):

- Speed: 517-1,100 env steps/s with the 2 default envs alone (517 on 2026-12-18, 1,000-1,100 on an
  earlier day: the machine varies), 640-750 steps/s each when two runs shared the faster machine: 100k
  steps take 2-3 min, 1M steps 15-32 min, the default 3M 45-100 min. More envs than processes pay the
  policy's forward pass once for many env steps: --n-envs 16 --workers 2 --n-steps 128 (the same 2,048-step
  rollout) ran at 713-921 steps/s on 2026-12-18, where 2 envs ran at 517 (bench/bench_ppo.py: 2.8x).

- From scratch (these defaults, the paper's recipe): in this project's runs the deterministic (exported)
  policy did not learn to follow: after 400k-580k steps it barely moves and the pace rule parks the
  target at 6 m (TRAINING.md, ppo_plain). Longer runs from scratch were not tried.

- The one-command recipe (``snaketrack train --recipe default``, :mod:`snaketrack.train.recipe`): a clone
  of the paced gait-equation teacher (loop 2, its wave at 0.55 rad), anchored PPO stages of 1.0M and 0.5M
  steps (16 envs over 2 workers), selection on validation tracks (72 runs a candidate) and evaluation,
  1.75M env steps; the policy observes its previous command and the paced loop's memory (58 inputs), and
  its joint targets pass a 0.04-rad deadband. Seeds 1-3 (TRAINING.md, attempt 14; 2026-12-23): 36.9, 56.8
  (PPO beside other work) and 36.0 min, with the baseline's validation runs that the selection compares
  with already cached (about 14 min more the first time). **Each seed's file met issue 15's whole bar**:
  all 8 test-track runs (mean 3.94-4.01 m, std 0.13-0.17 m, ATE 0.16-0.34x the baseline's), the pace
  table on 8 of 8, 20 of 20 validation tracks in view. Seed 1's is the shipped file (the selection kept
  its behaviour clone).

- ``--recipe attempt12`` (TRAINING.md, attempt 12): the shipped file's recipe before, with the teacher's
  wave at 0.4708 rad, no deadband and four standing runs in the selection: 32.4 min alone on 2026-12-21,
  seed 1, whose file met the whole bar; seeds 2 and 3 each missed one run of 16.

- Earlier recipes, 3.0M env steps each: with the tuned baseline as the teacher and 49 inputs
  (``--recipe tuned``, attempt 4) 74.9 min alone on 2026-12-18, seed 1; its file kept the target in view
  on all four test tracks, mean 4.09-4.22 m, std 0.20-0.37 m, ATE 0.40-0.91x the baseline's, 3 of 8
  pace-table runs within 4.0 +- 0.2 m. With 2.35M env steps it took 44-58 min, and gave worse files (ATE
  0.72-2.91x the baseline's). With paced loop 1 and its integral as an input (attempt 11) 47.0 min: std
  0.24-0.31 m, ATE 0.35-0.64x, 7 of 8 pace-table runs.

- ``make policy`` is the recipe for seed 1 and the shipped file's reports.

On the terminal: steps, steps/s and ETA, and every --eval-every steps the deterministic policy on a
validation track (mean |d - 4 m|, time in view, ATE). The best evaluation's checkpoint is kept in
RUN_DIR/best/ and evaluated at the end on other validation tracks. Ctrl-C saves a checkpoint (model,
normalization; config.json is written at the start) in RUN_DIR/checkpoints/ and exits 130, the shell's
code for an interrupted command, so that a script or make stops instead of exporting an unfinished run.
A folder that holds a run is refused unless --resume or --overwrite is given; bad arguments exit 2.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import tyro

from snaketrack.usage import UsageError, plain_help
from snaketrack.task import TASK
from snaketrack.train.callbacks import (
    InterruptRequest,
    TerminalProgress,
    bc_anchor_callback,
    critic_warmup_callback,
    deterministic_eval_callback,
    evaluate_saved,
    format_figures,
    progress_callback,
    set_actor_trainable,
    stop_on_interrupt_callback,
    tracking_callback,
)
from snaketrack.train.run_folder import (
    BEST_FOLDER,
    append_train_log,
    checkpoint_paths,
    clear_run,
    holds_run,
    vecnormalize_beside,
    write_run_config,
)
from snaketrack.train.select_policy import VALIDATION_SEEDS

INTERRUPTED_EXIT = 130
"""Exit code after Ctrl-C (128 + SIGINT, as a shell reports an interrupted command): the checkpoint is
saved, but a script or make that runs later stages (export, selection) should stop, not go on."""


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
    all in the main process). More envs than cores pay the policy's forward pass once for many env steps:
    on this 2-core machine 16 envs over 2 workers collect 2.8x faster than 2 envs over 2
    (bench/bench_ppo.py)."""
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
    head_speed: str = "velocimeter"
    """The head-speed observation: "kinematic" (the robot's own estimate from joint motion, what deploy
    computes on hardware) or "velocimeter" (the simulator's sensor, which the robot does not have)."""
    previous_command: bool = False
    """The policy also observes its previous action (57 observations: snaketrack.interface's
    COMMAND_MEMORY_INTERFACE); the exported file says so, and the deploy loop supplies it."""
    command_memory: str = "executed"
    """With --previous-command, what that input holds in PPO's rollouts: "executed" (the sampled action
    the env was stepped with, exploration noise included) or "mean" (the policy's mean action, what the
    deployed policy is told; snaketrack.train.mean_command)."""
    loop_integral: bool = False
    """With --previous-command: also observe the paced gait's speed-loop memory (paced loop 2's integral
    plus rate term), run on the target row (58 observations: snaketrack.interface's LOOP_STATE_INTERFACE),
    the state a clone of the paced teacher cannot carry itself."""
    wave_deadband_rad: float = 0.0
    """With --loop-integral: joint targets whose shape (std across the joints) is below this (rad) are sent
    as their mean, in the env and in the exported file (snaketrack.interface's WAVE_DEADBAND_RAD, 0.04, the
    one supported value; 0: none)."""
    eval_every: int = 50_000
    """Evaluate the deterministic policy every this many env steps (logged under eval_deterministic/)."""
    checkpoint_every: int = 200_000
    """Save a checkpoint every this many env steps."""
    resume: str | None = None
    """Checkpoint .zip to continue from (its vecnormalize .pkl must lie beside it); trains --total-steps
    more steps, into --run-dir (which may be the folder the checkpoint came from)."""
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
            target_speed=cfg.target_speed, pace_segment_s=cfg.pace_segment_s, stop_share=cfg.stop_share
        )
        if cfg.randomize
        else None,
        reward=RewardConfig(keep_weight=cfg.keep_weight, bearing_weight=cfg.bearing_weight),
        head_speed=cfg.head_speed,
        previous_command=cfg.previous_command,
        loop_integral=cfg.loop_integral,
        wave_deadband_rad=cfg.wave_deadband_rad,
    )


def policy_interface(cfg: TrainConfig):
    """The :class:`snaketrack.interface.PolicyInterface` that `cfg` trains a policy of."""
    from snaketrack.interface import interface_with

    return interface_with(cfg.previous_command, cfg.loop_integral, cfg.wave_deadband_rad)


def _make_env(env_cfg, rank: int, seed: int):
    def thunk():
        import multiprocessing
        import signal

        from stable_baselines3.common.monitor import Monitor

        from snaketrack.train.env import SnakeTrackingEnv

        if multiprocessing.parent_process() is not None:
            # a worker: Ctrl-C reaches the whole process group, and the main process handles it (it saves)
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        env = Monitor(SnakeTrackingEnv(env_cfg))
        env.reset(seed=seed + 1000 * rank)
        return env

    return thunk


COMMAND_MEMORIES = ("executed", "mean")
"""--command-memory: what the previous-command input holds in PPO's rollouts, the sampled action the env
executed, or the policy's mean action (what the deployed, deterministic policy is told)."""


def worker_count(cfg: TrainConfig) -> int:
    """The processes that step `cfg`'s envs: --workers, else one per env up to the machine's cores."""
    if cfg.workers is not None:
        return min(cfg.workers, cfg.n_envs)
    return max(1, min(cfg.n_envs, os.cpu_count() or 1))


def make_vec_env(cfg: TrainConfig):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from snaketrack.train.vec_env import GroupedSubprocVecEnv

    env_cfg = env_config(cfg)
    thunks = [_make_env(env_cfg, i, cfg.seed) for i in range(cfg.n_envs)]
    workers = worker_count(cfg)
    if workers == 1:
        return DummyVecEnv(thunks)
    return GroupedSubprocVecEnv(thunks, workers, start_method="forkserver")


def new_ppo(cfg: TrainConfig, venv):
    """A fresh PPO model with the config's hyperparameters and network on `venv`."""
    import torch
    from stable_baselines3 import PPO

    return PPO(
        "MlpPolicy", venv, n_steps=cfg.n_steps, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs,
        learning_rate=cfg.learning_rate, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range,
        ent_coef=cfg.ent_coef, target_kl=cfg.target_kl, seed=cfg.seed, device="cpu", verbose=0,
        policy_kwargs=dict(net_arch=dict(pi=list(cfg.hidden_sizes), vf=list(cfg.hidden_sizes)),
                           log_std_init=cfg.log_std_init, activation_fn=torch.nn.Tanh),
    )  # fmt: skip


def _check_checkpoint(option: str, path: Path, interface) -> None:
    """A model .zip from `snaketrack train` with its vecnormalize .pkl beside it, both readable, for a run on
    `interface` (a PolicyInterface)."""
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
    if shape != (interface.obs_size,):
        raise UsageError(f"{option}: {stats} normalizes {shape} observations, this run's policy has "
                         f"({interface.obs_size},)" + _memory_hint(interface))  # fmt: skip


def _memory_hint(interface) -> str:
    """What to pass when a file's observation count is another supported interface's (49 plain, 57 with
    --previous-command, 58 with --loop-integral too)."""
    if interface.loop_integral:
        return "; drop --loop-integral (a 57-input file) or both options (49)"
    if interface.previous_command:
        return "; drop --previous-command (or add --loop-integral for a 58-input file)"
    return "; is it a --previous-command run?"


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
        raise UsageError(f"--bc-demonstrations {str(path)!r} holds obs {obs} and actions {actions}; "
                         f"expected (N, {I.obs_size}) and (N, {I.num_joints})" + _memory_hint(I))  # fmt: skip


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
    if cfg.command_memory not in COMMAND_MEMORIES:
        raise UsageError(
            f"unknown --command-memory {cfg.command_memory!r}; known: {', '.join(COMMAND_MEMORIES)}"
        )
    if cfg.command_memory != "executed" and not cfg.previous_command:
        raise UsageError("--command-memory applies only with --previous-command")
    if cfg.loop_integral and not cfg.previous_command:
        raise UsageError("--loop-integral needs --previous-command (the 58-input interface has both)")
    if cfg.wave_deadband_rad:
        from snaketrack.interface import WAVE_DEADBAND_RAD

        if not cfg.loop_integral or cfg.wave_deadband_rad != WAVE_DEADBAND_RAD:
            raise UsageError(
                f"--wave-deadband-rad is {WAVE_DEADBAND_RAD} (the one supported value) or 0, and needs "
                f"--loop-integral; got {cfg.wave_deadband_rad}"
            )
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
    if not 0 <= cfg.stop_share <= 1:
        raise UsageError(f"--stop-share must be in [0, 1], got {cfg.stop_share}")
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
    for option in ("--resume", "--init-policy"):
        if files[option]:
            _check_checkpoint(option, Path(files[option]), interface)
    if cfg.init_onnx:
        from snaketrack.policy_file import PolicyFileError
        from snaketrack.train.onnx_init import policy_weights

        try:
            policy_weights(cfg.init_onnx, interface)
        except PolicyFileError as err:
            raise UsageError(f"--init-onnx: {err}") from err
    if cfg.bc_demonstrations:
        _check_demonstrations(Path(cfg.bc_demonstrations), interface)


def _load_start(cfg: TrainConfig, venv):
    """(model, venv) continued from --resume or warm-started from --init-policy; load errors as UsageError."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    start_from = cfg.resume or cfg.init_policy
    option = "--resume" if cfg.resume else "--init-policy"
    try:
        venv = VecNormalize.load(str(vecnormalize_beside(Path(start_from))), venv)
        venv.training = True
        # the config's PPO settings apply to a resumed or warm-started run too (load sets them before setup)
        model = PPO.load(
            start_from, env=venv, device="cpu", n_steps=cfg.n_steps, batch_size=cfg.batch_size,
            n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
            clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, target_kl=cfg.target_kl, seed=cfg.seed,
        )  # fmt: skip
    except Exception as err:  # SB3 raises ValueError on other spaces, KeyError/RuntimeError on odd files
        venv.close()
        raise UsageError(
            f"{option} {start_from!r} cannot start this run: {type(err).__name__}: {err}"
        ) from err
    return model, venv


def _logger_formats(run_dir: Path, say) -> list[str]:
    formats = ["csv", "log"]
    try:
        import tensorboard  # noqa: F401
    except ModuleNotFoundError:
        say(
            "TensorBoard: off (the tensorboard package is not installed; `pip install tensorboard` turns it on)"
        )
        return formats
    say(f"TensorBoard: on (`tensorboard --logdir {run_dir}`)")
    return [*formats, "tensorboard"]


@dataclass(frozen=True)
class TrainResult:
    """What a call of :func:`train` did."""

    run_dir: Path
    steps: int
    """The model's env step count at the end (a resumed run counts the steps before it too)."""
    interrupted: bool
    """Stopped by Ctrl-C; the last checkpoint is ``checkpoint``, and no final model.zip was written."""
    checkpoint: Path
    """The model .zip saved last (``run_dir/model.zip`` after a full run)."""
    best_eval: dict | None = None
    """The best checkpoint's evaluation on ``final_eval_seeds`` (see callbacks.evaluate_saved)."""


def train(cfg: TrainConfig, progress_stream=None) -> TrainResult:
    """Run PPO as configured; raises UsageError for a bad config (before config.json is written).

    A first SIGINT (Ctrl-C) while stepping stops training at the next env step and saves a checkpoint
    and its normalization; `progress_stream` (default stdout) gets the progress and evaluation lines.
    """
    import torch

    def say(text: str) -> None:
        print(text, file=progress_stream or sys.stdout, flush=True)

    check_config(cfg)
    torch.set_num_threads(1)
    run_dir = Path(cfg.run_dir)
    if cfg.overwrite and holds_run(run_dir):
        say(f"--overwrite: removed the previous run's {', '.join(clear_run(run_dir))} from {run_dir}")
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    request = InterruptRequest()
    with request:  # from here a first Ctrl-C stops at the first step it can and saves a checkpoint
        result = _train(cfg, run_dir, request, say, progress_stream)
    best = run_dir / BEST_FOLDER / "model.zip"
    if result.interrupted or not cfg.final_eval_seeds or not best.is_file():
        return result
    import json

    best_eval = evaluate_saved(best, cfg.final_eval_seeds, cfg.max_episode_steps, cfg.head_speed,
                               policy_interface(cfg))  # fmt: skip
    best_eval["checkpoint_steps"] = json.loads((best.parent / "best.json").read_text())["steps"]
    (best.parent / "final_eval.json").write_text(json.dumps(best_eval, indent=1))
    seeds = cfg.final_eval_seeds
    kept = f"{best_eval['mean']['steps_kept']}/{len(seeds)} runs kept the target to the end"
    say(f"best checkpoint ({best}, from step {best_eval['checkpoint_steps']:,}) on validation tracks "
        f"{', '.join(map(str, seeds))}: {format_figures(best_eval['mean'], kept)} (means over runs)")  # fmt: skip
    return replace(result, best_eval=best_eval)


def _train(cfg: TrainConfig, run_dir: Path, request: InterruptRequest, say, progress_stream) -> TrainResult:
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    venv = make_vec_env(cfg)
    if cfg.resume or cfg.init_policy:
        model, venv = _load_start(cfg, venv)
        if cfg.init_policy:
            model.num_timesteps = 0
            with torch.no_grad():
                model.policy.log_std.fill_(cfg.log_std_init)
    else:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=cfg.gamma, clip_obs=10.0)
        model = new_ppo(cfg, venv)
        if cfg.init_onnx:
            from snaketrack.train.onnx_init import load_into, policy_weights

            load_into(
                model,
                venv,
                policy_weights(cfg.init_onnx, policy_interface(cfg)),
            )
    from snaketrack.train.frozen_norm import set_observation_statistics_frozen

    set_observation_statistics_frozen(venv, cfg.freeze_obs_norm)
    if cfg.command_memory == "mean":
        venv = _with_mean_command_memory(cfg, model, venv)
    # a resumed run that is already past the warm-up trains the actor from its first update
    set_actor_trainable(model, cfg, trainable=model.num_timesteps >= cfg.critic_warmup_steps)
    write_run_config(run_dir, asdict(cfg))  # only now: a start that fails to load leaves no run behind
    model.set_logger(configure(str(run_dir), _logger_formats(run_dir, say)))
    start = model.num_timesteps if cfg.resume else 0
    end = start + cfg.total_steps
    rollout = cfg.n_steps * cfg.n_envs
    workers = worker_count(cfg)
    say(f"training {run_dir}: steps {start:,} to {end:,} with {cfg.n_envs} env{'s' if cfg.n_envs > 1 else ''} "
        f"in {workers} process{'es' if workers > 1 else ''} "
        f"({rollout:,} steps per update); Ctrl-C saves a checkpoint and stops")  # fmt: skip
    progress = TerminalProgress(start, end, live=cfg.progress_bar and sys.stderr.isatty(),
                                every=max(rollout, cfg.total_steps // 50), stream=progress_stream)  # fmt: skip
    callbacks = CallbackList(
        [
            stop_on_interrupt_callback(request, progress),
            CheckpointCallback(
                save_freq=max(1, cfg.checkpoint_every // cfg.n_envs),
                save_path=str(run_dir / "checkpoints"),
                name_prefix="ppo",
                save_vecnormalize=True,
            ),
            tracking_callback(),
            deterministic_eval_callback(cfg, venv, progress, best_dir=run_dir / BEST_FOLDER),
            critic_warmup_callback(cfg),
            *([bc_anchor_callback(cfg, venv)] if cfg.bc_demonstrations else []),
            progress_callback(progress),
        ]
    )
    t0 = time.monotonic()
    try:
        model.learn(total_timesteps=cfg.total_steps, callback=callbacks,
                    reset_num_timesteps=cfg.resume is None, progress_bar=False)  # fmt: skip
    finally:
        progress.close()
    wall = time.monotonic() - t0
    with request.ignored():  # a Ctrl-C now would leave half-written files
        if request.requested:
            model_zip, stats = checkpoint_paths(run_dir, model.num_timesteps)
        else:
            model_zip, stats = run_dir / "model.zip", run_dir / "vecnormalize.pkl"
        model.save(model_zip)
        venv.save(str(stats))
        append_train_log(run_dir, model.num_timesteps - start, wall, model.num_timesteps, request.requested)
    venv.close()
    if request.requested:
        left = end - model.num_timesteps
        say(f"interrupted at {model.num_timesteps:,} steps; saved {model_zip} and {stats.name} "
            f"(config: {run_dir / 'config.json'}). Go on with: snaketrack train --resume {model_zip} "
            f"--run-dir {run_dir} --total-steps {left} (and this run's other options)")  # fmt: skip
    return TrainResult(run_dir, int(model.num_timesteps), request.requested, model_zip)


def _with_mean_command_memory(cfg: TrainConfig, model, venv):
    """`venv` wrapped so that the rollouts' previous-command input is `model`'s mean action."""
    from snaketrack.train.mean_command import MeanCommandMemory

    I = policy_interface(cfg)  # noqa: E741 - the interface, as elsewhere
    # with the deadband, the memory holds what the env is told: the deadband's output
    to_command = I.sent_action if I.wave_deadband_rad else None
    wrapped = MeanCommandMemory(
        venv, I.obs_slice("previous_command"), I.action_low, I.action_high, to_command=to_command
    )
    wrapped.attach(model.policy)
    model.set_env(wrapped)
    return wrapped


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``snaketrack train``: 0 when trained, 2 for bad arguments, 130 after Ctrl-C."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a == "--recipe" or a.startswith("--recipe=") for a in argv):
        from snaketrack.train.recipe import main as recipe_main

        return recipe_main(argv)
    try:
        cfg = tyro.cli(TrainConfig, args=argv, description=plain_help(__doc__), prog="snaketrack train")
    except SystemExit as exc:  # tyro exits 2 on a parse error and 0 on --help
        return int(exc.code or 0)
    try:
        result = train(cfg)
    except UsageError as err:
        print(f"snaketrack train: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("snaketrack train: interrupted (Ctrl-C twice, or during the final evaluation); the checkpoints "
              f"saved so far are in {cfg.run_dir}/checkpoints/", file=sys.stderr)  # fmt: skip
        return INTERRUPTED_EXIT
    if result.interrupted:
        return INTERRUPTED_EXIT
    print(f"trained {result.steps:,} steps; run folder: {result.run_dir} (final policy: {result.checkpoint})")
    return 0
