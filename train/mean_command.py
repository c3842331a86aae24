"""PPO's rollouts with the policy's mean action in the previous-command input (``snaketrack train
--interface speed-loop --command-memory mean``; the recipe's ``TaskSettings.command_memory``).

A policy on the speed-loop interface observes the raw action sent at the previous tick. On the robot, and
in every deterministic evaluation, that is the policy's own mean action (after the clip to the action
range). In PPO's rollouts the env is stepped with a sampled action, the mean plus the exploration noise,
so without this wrapper the input holds that noise, which the deployed policy never sees.

:class:`MeanCommandMemory` sits outermost, over ``VecNormalize``: on each step it computes the policy's
mean action for the observation it handed out last, clips it to the action range, and writes it,
normalized with the same statistics ``VecNormalize`` applies, into the previous-command slots of the
observations it returns (and of ``terminal_observation``). Slots of an env that has just reset keep the
reset value (the initial pose as an action). The env still executes the sampled action: only what the
policy is told changes.

Measured: from the same clean-label clone, seed and config, the
deterministic policy's mean |d - 4 m| on the fixed validation track stayed within 0.39-0.67 m over the
first 250k steps with the mean fed back, and grew to 2.45-3.16 m from 150k steps on with the sample fed
back.

Cost: one extra forward pass of the actor per vector step (about 0.1 ms for 16 envs), against the 13 ms a
vector step of 16 envs takes.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize


def _vecnormalize_below(venv) -> VecNormalize:
    """`venv` itself, or the VecNormalize it wraps."""
    while not isinstance(venv, VecNormalize):
        if not hasattr(venv, "venv"):
            raise TypeError("MeanCommandMemory needs a VecNormalize below it")
        venv = venv.venv
    return venv


class MeanCommandMemory(VecEnvWrapper):
    """Overwrite the previous-command slots `memory_slice` of `venv`'s (normalized) observations with the
    policy's clipped mean action. `venv` is a ``VecNormalize`` (or wraps one); attach the policy with
    :meth:`attach` before stepping."""

    def __init__(self, venv, memory_slice: slice, action_low: float, action_high: float, to_command=None):
        """`to_command` (raw actions (n_envs, num_joints) -> raw actions): what the env is told of a clipped
        mean action, when that is not the action itself (the interface's deadband); None: the action."""
        super().__init__(venv)
        self.to_command = to_command
        self._norm = _vecnormalize_below(venv)
        self.memory_slice = memory_slice
        self.action_low = action_low
        self.action_high = action_high
        self.policy = None
        self._last_obs: np.ndarray | None = None
        self._mean: np.ndarray | None = None

    def attach(self, policy) -> None:
        """Use `policy` (an SB3 ``ActorCriticPolicy``) for the mean actions."""
        self.policy = policy

    def normalized_command(self, command: np.ndarray) -> np.ndarray:
        """Raw actions (n_envs, num_joints) as VecNormalize would present them in the memory slots."""
        norm = self._norm
        if not norm.norm_obs:
            return command.astype(np.float32)
        s = self.memory_slice
        mean, var = norm.obs_rms.mean[s], norm.obs_rms.var[s]
        scaled = (command - mean) / np.sqrt(var + norm.epsilon)
        return np.clip(scaled, -norm.clip_obs, norm.clip_obs).astype(np.float32)

    def reset(self):
        self._last_obs = self.venv.reset()
        return self._last_obs

    def step_async(self, actions: np.ndarray) -> None:
        if self.policy is None:
            raise RuntimeError("MeanCommandMemory.attach(policy) was not called before stepping")
        self._mean = self._mean_action(self._last_obs)
        self.venv.step_async(actions)

    def _mean_action(self, obs: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            mean = self.policy.get_distribution(self.policy.obs_to_tensor(obs)[0]).mode()
        clipped = np.clip(mean.cpu().numpy(), self.action_low, self.action_high)
        return clipped if self.to_command is None else self.to_command(clipped)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        memory = self.normalized_command(self._mean)
        for i, done in enumerate(dones):
            if done:  # obs[i] is the next episode's first observation; the episode's last is in the info
                terminal = infos[i].get("terminal_observation")
                if terminal is not None:
                    terminal[self.memory_slice] = memory[i]
            else:
                obs[i, self.memory_slice] = memory[i]
        self._last_obs = obs
        return obs, rewards, dones, infos
