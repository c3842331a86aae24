"""``snaketrack train``: PPO (stable-baselines3) on SnakeTracking-v0 with random tracks and randomization.

A run's folder holds everything needed to export and reproduce it (:mod:`snaketrack.train.run_folder`
says what is where); the callbacks that log and steer training are in :mod:`snaketrack.train.callbacks`.

Usage::

    snaketrack train --run-dir runs/default --total-steps 3000000 --seed 1
    snaketrack train --resume runs/default/checkpoints/ppo_1000000_steps.zip --run-dir runs/default
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import tyro

from snaketrack.task import TASK
from snaketrack.train.callbacks import (
    bc_anchor_callback,
    critic_warmup_callback,
    deterministic_eval_callback,
    set_actor_trainable,
    tracking_callback,
)
from snaketrack.train.run_folder import append_train_log, vecnormalize_beside, write_run_config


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
    """Parallel envs, each in its own subprocess."""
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
    policy (``init_policy``) meets an untrained critic whose first advantages are noise; without a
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
    eval_every: int = 50_000
    """Evaluate the deterministic policy every this many env steps (logged under eval_deterministic/)."""
    checkpoint_every: int = 200_000
    """Save a checkpoint every this many env steps."""
    resume: str | None = None
    """Checkpoint .zip to continue from (its vecnormalize .pkl must lie beside it)."""
    init_policy: str | None = None
    """A model .zip whose policy weights (and beside it, vecnormalize .pkl) start this run, e.g. from
    `snaketrack.train.pretrain`."""
    progress_bar: bool = True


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
        randomization=DomainRandomization() if cfg.randomize else None,
        reward=RewardConfig(keep_weight=cfg.keep_weight, bearing_weight=cfg.bearing_weight),
    )


def _make_env(env_cfg, rank: int, seed: int):
    def thunk():
        from stable_baselines3.common.monitor import Monitor

        from snaketrack.train.env import SnakeTrackingEnv

        env = Monitor(SnakeTrackingEnv(env_cfg))
        env.reset(seed=seed + 1000 * rank)
        return env

    return thunk


def make_vec_env(cfg: TrainConfig):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    env_cfg = env_config(cfg)
    thunks = [_make_env(env_cfg, i, cfg.seed) for i in range(cfg.n_envs)]
    if cfg.n_envs == 1:
        return DummyVecEnv(thunks)
    return SubprocVecEnv(thunks, start_method="forkserver")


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


def train(cfg: TrainConfig) -> Path:
    """Run PPO as configured; returns the run folder."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    run_dir = Path(cfg.run_dir)
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    write_run_config(run_dir, asdict(cfg))
    venv = make_vec_env(cfg)
    start_from = cfg.resume or cfg.init_policy
    if start_from:
        stats = vecnormalize_beside(Path(start_from))
        venv = VecNormalize.load(str(stats), venv)
        venv.training = True
        # the config's PPO settings apply to a resumed or warm-started run too (load sets them before setup)
        model = PPO.load(
            start_from, env=venv, device="cpu", n_steps=cfg.n_steps, batch_size=cfg.batch_size,
            n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
            clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, target_kl=cfg.target_kl, seed=cfg.seed,
        )  # fmt: skip
        if cfg.init_policy and not cfg.resume:
            model.num_timesteps = 0
            with torch.no_grad():
                model.policy.log_std.fill_(cfg.log_std_init)
    else:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=cfg.gamma, clip_obs=10.0)
        model = new_ppo(cfg, venv)
    # a resumed run that is already past the warm-up trains the actor from its first update
    set_actor_trainable(model, cfg, trainable=model.num_timesteps >= cfg.critic_warmup_steps)
    formats = ["csv", "log"]
    try:
        import tensorboard  # noqa: F401

        formats.append("tensorboard")
    except ModuleNotFoundError:
        pass
    model.set_logger(configure(str(run_dir), formats))
    callbacks = CallbackList(
        [
            CheckpointCallback(
                save_freq=max(1, cfg.checkpoint_every // cfg.n_envs),
                save_path=str(run_dir / "checkpoints"),
                name_prefix="ppo",
                save_vecnormalize=True,
            ),
            tracking_callback(),
            deterministic_eval_callback(cfg, venv),
            critic_warmup_callback(cfg),
            *([bc_anchor_callback(cfg, venv)] if cfg.bc_demonstrations else []),
        ]
    )
    t0 = time.time()
    steps0 = model.num_timesteps
    model.learn(
        total_timesteps=cfg.total_steps,
        callback=callbacks,
        reset_num_timesteps=cfg.resume is None,
        progress_bar=cfg.progress_bar,
    )
    wall = time.time() - t0
    model.save(run_dir / "model.zip")
    venv.save(str(run_dir / "vecnormalize.pkl"))
    append_train_log(run_dir, model.num_timesteps - steps0, wall, model.num_timesteps)
    venv.close()
    return run_dir


def main(argv: list[str] | None = None) -> int:
    cfg = tyro.cli(TrainConfig, args=argv, description=__doc__)
    run_dir = train(cfg)
    print(f"trained; run folder: {run_dir}")
    return 0
