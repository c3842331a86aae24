"""MeanCommandMemory: PPO's rollouts observe the policy's mean action as the previous command."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from snaketrack.train.mean_command import MeanCommandMemory

MEMORY = slice(1, 3)
EPISODE_STEPS = 3
RESET_COMMAND = np.array([0.25, -0.25], np.float32)


class EchoEnv(gym.Env):
    """obs = [step count, the 2 raw actions it was last stepped with]; episodes of EPISODE_STEPS steps."""

    observation_space = gym.spaces.Box(-10, 10, (3,), np.float32)
    action_space = gym.spaces.Box(-1.5, 1.5, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.r_[0.0, RESET_COMMAND].astype(np.float32), {}

    def step(self, action):
        self.t += 1
        obs = np.r_[float(self.t), np.clip(action, -1.5, 1.5)].astype(np.float32)
        return obs, 0.0, False, self.t >= EPISODE_STEPS, {}


def _setup(n_envs=3):
    norm = VecNormalize(DummyVecEnv([EchoEnv] * n_envs), norm_obs=True, norm_reward=False, clip_obs=10.0)
    norm.obs_rms.mean = np.array([1.0, 0.1, -0.2])
    norm.obs_rms.var = np.array([2.0, 0.5, 4.0])
    norm.training = False  # the statistics above stay as set
    wrapped = MeanCommandMemory(norm, MEMORY, -1.5, 1.5)
    model = PPO(
        "MlpPolicy",
        wrapped,
        n_steps=8,
        batch_size=8,
        seed=0,
        device="cpu",
        policy_kwargs=dict(log_std_init=1.0),
    )
    with torch.no_grad():  # a mean far from zero, so that it differs from any sample and is clipped
        model.policy.action_net.bias.copy_(torch.tensor([0.4, 3.0]))
    wrapped.attach(model.policy)
    return norm, wrapped, model


def _normalized(raw, norm):
    return (raw - norm.obs_rms.mean[MEMORY]) / np.sqrt(norm.obs_rms.var[MEMORY] + norm.epsilon)


def test_the_memory_slots_hold_the_clipped_mean_for_the_last_observation_not_the_executed_sample():
    norm, wrapped, model = _setup()
    obs = wrapped.reset()
    mean = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0]).mode().detach().numpy()
    sampled = mean + np.random.default_rng(0).normal(0, 2.7, mean.shape)  # far from the mean
    new_obs, _, dones, _ = wrapped.step(sampled.astype(np.float32))
    assert not dones.any()
    expected = _normalized(np.clip(mean, -1.5, 1.5), norm)
    np.testing.assert_allclose(new_obs[:, MEMORY], expected, rtol=1e-5, atol=1e-6)
    assert np.clip(mean[:, 1], -1.5, 1.5) == pytest.approx([1.5] * 3)  # the clip was exercised
    # the inner env did execute the sample: what it reports, normalized, is not what the wrapper returned
    executed = _normalized(np.clip(sampled, -1.5, 1.5), norm)
    assert np.abs(executed - expected).max() > 0.5
    # the other slots are VecNormalize's
    np.testing.assert_allclose(new_obs[:, 0], (1.0 - 1.0) / np.sqrt(2.0 + norm.epsilon), atol=1e-6)


def test_a_reset_keeps_its_first_observation_and_the_episode_end_gets_the_mean():
    norm, wrapped, model = _setup(n_envs=2)
    obs = wrapped.reset()
    for _ in range(EPISODE_STEPS):
        mean = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0]).mode().detach().numpy()
        obs, _, dones, infos = wrapped.step(np.zeros((2, 2), np.float32))
    assert dones.all()
    np.testing.assert_allclose(obs[:, MEMORY], np.tile(_normalized(RESET_COMMAND, norm), (2, 1)), rtol=1e-5)
    for info, m in zip(infos, mean, strict=True):
        np.testing.assert_allclose(info["terminal_observation"][MEMORY], _normalized(np.clip(m, -1.5, 1.5), norm),
                                   rtol=1e-5, atol=1e-6)  # fmt: skip


def test_ppo_learns_through_it_and_stepping_without_a_policy_is_refused():
    _, wrapped, model = _setup()
    model.learn(16)
    assert model.num_timesteps >= 16
    bare = MeanCommandMemory(wrapped.venv, MEMORY, -1.5, 1.5)
    bare.reset()
    with pytest.raises(RuntimeError, match=r"attach\(policy\)"):
        bare.step(np.zeros((3, 2), np.float32))
    with pytest.raises(TypeError, match="VecNormalize"):
        MeanCommandMemory(DummyVecEnv([EchoEnv]), MEMORY, -1.5, 1.5).normalized_command(np.zeros((1, 2)))
