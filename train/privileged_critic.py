"""An asymmetric actor-critic: the critic also sees simulator state the robot cannot measure.

PPO's advantage is the critic's error, so a critic that knows the true distance, the target's pace and the
episode's perception bias gives the actor a less noisy signal to learn from. The actor still sees only the
policy interface's observation, the first ``actor_inputs`` values of the training observation, and export
writes only the actor: the ONNX file is unchanged, and so is every caller of it.

Training and its SB3-side evaluation wrap the env in :class:`CriticInputs`, which appends the values in
:data:`CRITIC_STATE` (see :meth:`snaketrack.train.env.SnakeTrackingEnv.critic_state`) to each observation;
:class:`AsymmetricActorCritic` is the SB3 policy whose actor network reads only the part before them.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import create_mlp

CRITIC_STATE = (
    "distance_error_m",  # true distance minus the distance to keep (m)
    "bearing_rad",  # true bearing of the target from the head's heading (rad, + left)
    "target_speed_m_s",  # the target's pace along its track now (m/s)
    "head_speed_m_s",  # the simulator's head speed along its heading (m/s)
    "missed_share",  # the episode's perception draw: the most a tick's row loses of the ball's coverage
)
"""The critic's extra inputs, in order, appended after the policy interface's observation."""


class CriticInputs(gym.ObservationWrapper):
    """A :class:`~snaketrack.train.env.SnakeTrackingEnv` whose observations end with :data:`CRITIC_STATE`."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        n = env.observation_space.shape[0] + len(CRITIC_STATE)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        state = self.env.unwrapped.critic_state()
        return np.concatenate([observation, state]).astype(np.float32)


def _mlp(inputs: int, sizes: list[int], activation) -> tuple[torch.nn.Sequential, int]:
    """SB3's hidden layers (``create_mlp`` without an output layer) and their output width."""
    return torch.nn.Sequential(*create_mlp(inputs, -1, sizes, activation)), (sizes[-1] if sizes else inputs)


class SplitMlpExtractor(torch.nn.Module):
    """SB3's MlpExtractor with the actor on the first `actor_inputs` features and the critic on all of them.

    With `actor_index` the actor reads only those of its first `actor_inputs` values. ``policy_net`` takes
    (B, actor_inputs), or (B, len(actor_index)), and ``value_net`` (B, critic_inputs), as export reads them."""

    def __init__(
        self, actor_inputs: int, critic_inputs: int, net_arch: dict, activation_fn, actor_index=None
    ):
        super().__init__()
        self.actor_inputs = actor_inputs
        # the actor reads these of its first actor_inputs values (None: all of them)
        index = None if actor_index is None else torch.as_tensor(actor_index, dtype=torch.long)
        self.register_buffer("actor_index", index, persistent=False)
        width = actor_inputs if actor_index is None else len(actor_index)
        self.policy_net, self.latent_dim_pi = _mlp(width, list(net_arch["pi"]), activation_fn)
        self.value_net, self.latent_dim_vf = _mlp(critic_inputs, list(net_arch["vf"]), activation_fn)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        x = features[..., : self.actor_inputs]
        if self.actor_index is not None:
            x = x.index_select(-1, self.actor_index)
        return self.policy_net(x)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.value_net(features)


class AsymmetricActorCritic(ActorCriticPolicy):
    """SB3's MlpPolicy with a :class:`SplitMlpExtractor`; `net_arch` must be a dict with "pi" and "vf".

    `actor_inputs`: the policy interface's observation values, first in the training observation (a
    privileged critic's follow them); `actor_index`: those of them the actor reads (None: all; the
    interface's :attr:`~snaketrack.interface.PolicyInterface.actor_index`)."""

    def __init__(self, *args, actor_inputs: int, actor_index: Sequence[int] | None = None, **kwargs):
        self.actor_inputs = actor_inputs
        self.actor_index = actor_index
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = SplitMlpExtractor(
            self.actor_inputs, self.features_dim, self.net_arch, self.activation_fn, self.actor_index
        )

    def _get_constructor_parameters(self) -> dict:
        return {
            **super()._get_constructor_parameters(),
            "actor_inputs": self.actor_inputs,
            "actor_index": self.actor_index,
        }


def critic_inputs_of(model) -> int:
    """How many :data:`CRITIC_STATE` values `model` (an SB3 PPO) expects after the actor's inputs: 0 for an
    ordinary MlpPolicy."""
    if isinstance(model.policy, AsymmetricActorCritic):
        return model.observation_space.shape[0] - model.policy.actor_inputs
    return 0
