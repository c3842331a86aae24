"""Demonstration collection for behaviour cloning: the baseline or a trained policy file as the teacher."""

import numpy as np

from snaketrack.interface import POLICY_INTERFACE
from snaketrack.onnx_policy import OnnxPolicyController
from snaketrack.train.pretrain import PretrainConfig, collect
from snaketrack.train.train_cli import TrainConfig

SHIPPED = "snaketrack/policies/default.onnx"


def _config(**kw) -> PretrainConfig:
    return PretrainConfig(samples=120, seed=3, train=TrainConfig(max_episode_steps=50), **kw)


def test_a_policy_teacher_labels_each_observation_with_its_own_action():
    obs, actions, stats = collect(_config(teacher_policy=SHIPPED))
    assert obs.shape == (120, POLICY_INTERFACE.obs_size) and actions.shape == (
        120,
        POLICY_INTERFACE.num_joints,
    )
    assert stats["episodes"] == 3  # 50-step episodes
    policy = OnnxPolicyController(SHIPPED)
    want = np.stack([policy.act_on_observation(o) for o in obs]) / POLICY_INTERFACE.action_scale
    np.testing.assert_allclose(actions, want, atol=1e-6)
    assert 0.1 < np.abs(actions).max() <= 1.5  # raw action units, as the anchor's MSE compares them


def test_the_baseline_and_a_policy_teacher_give_different_demonstrations():
    _, baseline_actions, _ = collect(_config())
    _, policy_actions, _ = collect(_config(teacher_policy=SHIPPED))
    assert np.abs(baseline_actions - policy_actions).mean() > 0.01
