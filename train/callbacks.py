"""The stable-baselines3 callbacks of ``snaketrack train``: tracking measures, the critic warm-up, the
behaviour-cloning anchor and the periodic deterministic evaluation.

Each ``*_callback`` function returns a fresh callback; stable-baselines3 is imported inside them so that
importing this module needs no training stack.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from snaketrack.task import TASK

if TYPE_CHECKING:
    from snaketrack.train.train_cli import TrainConfig


def tracking_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class TrackingMetrics(BaseCallback):
        """Logs tracking measures per finished episode: steps in view, mean |d - 4|, share truncated."""

        def _on_training_start(self):
            n = self.training_env.num_envs
            self._err = [[] for _ in range(n)]
            self._done = []

        def _on_step(self):
            for i, info in enumerate(self.locals["infos"]):
                self._err[i].append(abs(info["distance"] - TASK.desired_distance_m))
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


def set_actor_trainable(model, cfg: TrainConfig, trainable: bool) -> None:
    """Let PPO change the policy (mean network, and the std unless frozen) or only the value function."""
    policy = model.policy
    for p in list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters()):
        p.requires_grad_(trainable)
    policy.log_std.requires_grad_(trainable and not cfg.freeze_log_std)


def critic_warmup_callback(cfg: TrainConfig):
    from stable_baselines3.common.callbacks import BaseCallback

    class CriticWarmup(BaseCallback):
        """Unfreezes the policy once `critic_warmup_steps` env steps have trained the value function."""

        def _on_step(self):
            return True

        def _on_rollout_end(self):
            warm = self.num_timesteps >= cfg.critic_warmup_steps
            set_actor_trainable(self.model, cfg, trainable=warm)
            self.logger.record("train/actor_trainable", float(warm))

    return CriticWarmup()


def bc_anchor_callback(cfg: TrainConfig, venv):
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


def deterministic_eval_callback(cfg: TrainConfig, venv):
    """Every `eval_every` steps: the deterministic policy (what export ships) on a fixed random track with
    the target at constant pace, no randomization; logs steps kept, mean |d - 4| and distance std."""
    from stable_baselines3.common.callbacks import BaseCallback

    from snaketrack.sim.tracks import PaceRule
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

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
            self.logger.record(
                "eval_deterministic/mean_distance_error_m", float(np.abs(d - TASK.desired_distance_m).mean())
            )
            self.logger.record("eval_deterministic/distance_std_m", float(d.std()))
            return True

    return DeterministicTracking()
