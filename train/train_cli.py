"""``snaketrack train``: PPO (stable-baselines3) on SnakeTracking-v0 with random tracks and randomization.

A run's folder holds everything needed to export and reproduce it::

    runs/NAME/
      config.json            the TrainConfig (and the policy interface it was trained against)
      progress.csv           reward, episode length, tracking measures and losses per update
      checkpoints/           ppo_<steps>_steps.zip + ppo_vecnormalize_<steps>_steps.pkl
      model.zip, vecnormalize.pkl   the final policy and its observation normalization
      train.log              wall time and steps/s

Usage::

    snaketrack train --run-dir runs/default --total-steps 3000000 --seed 1
    snaketrack train --resume runs/default/checkpoints/ppo_1000000_steps.zip --run-dir runs/default
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import tyro

from snaketrack.interface import POLICY_INTERFACE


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
    lost_after_s: float = 1.0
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
    from snaketrack.train.env import EnvConfig, RewardConfig
    from snaketrack.train.randomization import DomainRandomization
    from snaketrack.train.tracks import PaceRule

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


def _tracking_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class TrackingMetrics(BaseCallback):
        """Logs tracking measures per finished episode: steps in view, mean |d - 4|, share truncated."""

        def _on_training_start(self):
            n = self.training_env.num_envs
            self._err = [[] for _ in range(n)]
            self._done = []

        def _on_step(self):
            for i, info in enumerate(self.locals["infos"]):
                self._err[i].append(abs(info["distance"] - 4.0))
                if self.locals["dones"][i]:
                    # SB3's vec envs mark an episode that ended at the step limit (not by losing the target)
                    kept = bool(info.get("TimeLimit.truncated", False))
                    self._done.append((len(self._err[i]), float(np.mean(self._err[i])), kept))
                    self._err[i] = []
            return True

        def _on_rollout_end(self):
            if self._done:
                arr = np.array(self._done, dtype=float)
                self.logger.record("tracking/episode_steps", float(arr[:, 0].mean()))
                self.logger.record("tracking/mean_distance_error_m", float(arr[:, 1].mean()))
                self.logger.record("tracking/share_kept_to_limit", float(arr[:, 2].mean()))
                self._done = []

    return TrackingMetrics()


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


def _set_actor_trainable(model, cfg: TrainConfig, trainable: bool) -> None:
    """Let PPO change the policy (mean network, and the std unless frozen) or only the value function."""
    policy = model.policy
    for p in list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters()):
        p.requires_grad_(trainable)
    policy.log_std.requires_grad_(trainable and not cfg.freeze_log_std)


def _critic_warmup_callback(cfg: TrainConfig):
    from stable_baselines3.common.callbacks import BaseCallback

    class CriticWarmup(BaseCallback):
        """Unfreezes the policy once `critic_warmup_steps` env steps have trained the value function."""

        def _on_step(self):
            return True

        def _on_rollout_end(self):
            warm = self.num_timesteps >= cfg.critic_warmup_steps
            _set_actor_trainable(self.model, cfg, trainable=warm)
            self.logger.record("train/actor_trainable", float(warm))

    return CriticWarmup()


def _bc_anchor_callback(cfg: TrainConfig, venv):
    """After each PPO update, `bc_steps` Adam steps of mean-action MSE toward the demonstrations."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    data = np.load(cfg.bc_demonstrations)
    obs_raw, actions = data["obs"], torch.as_tensor(data["actions"], dtype=torch.float32)
    rng = np.random.default_rng(cfg.seed)

    class BehaviourCloningAnchor(BaseCallback):
        def _on_step(self):
            return True

        def _on_rollout_start(self):  # runs right after each PPO update (and once before the first)
            if self.num_timesteps < cfg.critic_warmup_steps:
                return
            policy = self.model.policy
            losses = []
            for _ in range(cfg.bc_steps):
                idx = rng.integers(len(obs_raw), size=cfg.bc_batch_size)
                x = torch.as_tensor(venv.normalize_obs(obs_raw[idx]), dtype=torch.float32)
                loss = torch.mean((policy.action_net(policy.mlp_extractor.policy_net(x)) - actions[idx]) ** 2)
                policy.optimizer.zero_grad()
                loss.backward()
                policy.optimizer.step()
                losses.append(loss.item())
            self.logger.record("train/bc_anchor_mse", float(np.mean(losses)))

    return BehaviourCloningAnchor()


def _deterministic_eval_callback(cfg: TrainConfig, venv):
    """Every `eval_every` steps: the deterministic policy (what export ships) on a fixed random track with
    the target at constant pace, no randomization; logs steps kept, mean |d - 4| and distance std."""
    from stable_baselines3.common.callbacks import BaseCallback

    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv
    from snaketrack.train.tracks import PaceRule

    class DeterministicTracking(BaseCallback):
        def _init_callback(self):
            self._env = SnakeTrackingEnv(
                EnvConfig(
                    track="random",
                    track_seed=10_001,
                    pace=PaceRule(mode="constant"),
                    max_steps=cfg.max_episode_steps,
                )
            )
            self._next = 0

        def _on_step(self):
            if self.num_timesteps < self._next:
                return True
            self._next = self.num_timesteps + cfg.eval_every
            obs, _ = self._env.reset(seed=10_001)
            distances = []
            while True:
                action, _ = self.model.predict(venv.normalize_obs(obs), deterministic=True)
                obs, _, term, trunc, info = self._env.step(action)
                distances.append(info["distance"])
                if term or trunc:
                    break
            d = np.array(distances)
            self.logger.record("eval_deterministic/steps_kept", len(d))
            self.logger.record("eval_deterministic/mean_distance_error_m", float(np.abs(d - 4.0).mean()))
            self.logger.record("eval_deterministic/distance_std_m", float(d.std()))
            return True

    return DeterministicTracking()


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
    (run_dir / "config.json").write_text(
        json.dumps(
            {
                "train": asdict(cfg),
                "interface": POLICY_INTERFACE.to_dict(),
                "interface_hash": POLICY_INTERFACE.hash,
            },
            indent=2,
        )
    )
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
    _set_actor_trainable(model, cfg, trainable=model.num_timesteps >= cfg.critic_warmup_steps)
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
            _tracking_callback(),
            _deterministic_eval_callback(cfg, venv),
            _critic_warmup_callback(cfg),
            *([_bc_anchor_callback(cfg, venv)] if cfg.bc_demonstrations else []),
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
    steps = model.num_timesteps - steps0
    with open(run_dir / "train.log", "a") as f:
        f.write(
            json.dumps(
                {
                    "steps": int(steps),
                    "wall_s": round(wall, 1),
                    "steps_per_s": round(steps / wall, 1),
                    "total_steps": int(model.num_timesteps),
                }
            )
            + "\n"
        )
    venv.close()
    return run_dir


def vecnormalize_beside(model_zip: Path) -> Path:
    """The VecNormalize stats saved with a model: ppo_vecnormalize_<N>_steps.pkl or vecnormalize.pkl."""
    name = model_zip.name
    candidates = [model_zip.with_name("vecnormalize.pkl")]
    if name.startswith("ppo_") and name.endswith("_steps.zip"):
        candidates.insert(
            0, model_zip.with_name(name.replace("ppo_", "ppo_vecnormalize_").replace(".zip", ".pkl"))
        )
    for c in candidates:
        if c.exists():
            return c
    raise FileNotFoundError(
        f"no observation normalization found beside {model_zip} (looked for {', '.join(c.name for c in candidates)}); "
        "a checkpoint needs its vecnormalize .pkl"
    )


def main(argv: list[str] | None = None) -> int:
    cfg = tyro.cli(TrainConfig, args=argv, description=__doc__)
    run_dir = train(cfg)
    print(f"trained; run folder: {run_dir}")
    return 0
