"""The deadband on the policy's joint targets (``PolicyInterface.wave_deadband_rad``): a shape too small to be
a gait is sent as its mean, in the env, in the exported ONNX graph and so in the deploy loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from snaketrack.interface import (
    DEADBAND_INTERFACE,
    LOOP_STATE_INTERFACE,
    SUPPORTED_INTERFACES,
    WAVE_DEADBAND_RAD,
    interface_with,
)

D = DEADBAND_INTERFACE  # noqa: N816
SMALL = np.array([0.10, 0.11, 0.09, 0.105, 0.095, 0.10, 0.10, 0.10])
"""Raw action units: a shape of std 0.0057 rad about a 0.105-rad bend, a clone's residual."""
WAVE = 0.2 * np.sin(0.3 - 0.55 * np.arange(8))
"""Raw action units: a wave of std 0.15 rad (the teacher's smallest moving shape is 0.081 rad)."""


def test_a_shape_below_the_deadband_is_sent_as_its_mean_and_a_wave_unchanged():
    assert D.obs_size == LOOP_STATE_INTERFACE.obs_size == 58 and D.wave_deadband_rad == WAVE_DEADBAND_RAD
    small = D.action_to_joint_targets(SMALL)
    np.testing.assert_allclose(small, np.full(8, SMALL.mean() * D.action_scale))
    np.testing.assert_allclose(D.action_to_joint_targets(WAVE), WAVE * D.action_scale)
    # without the deadband, the small shape is sent as it is
    np.testing.assert_allclose(LOOP_STATE_INTERFACE.action_to_joint_targets(SMALL), SMALL * D.action_scale)
    # what a previous-command input holds: the raw action of the targets sent
    np.testing.assert_allclose(D.sent_action(SMALL), np.full(8, SMALL.mean()))
    np.testing.assert_allclose(D.sent_action(np.append(WAVE[:7], 2.0)), np.append(WAVE[:7], 1.5))
    # batches: row by row
    both = D.action_to_joint_targets(np.stack([SMALL, WAVE]))
    np.testing.assert_allclose(both, np.stack([small, WAVE * D.action_scale]))


def test_the_deadband_is_its_own_supported_interface_and_the_others_keep_their_hashes():
    assert LOOP_STATE_INTERFACE.hash == "5ec8276a2203aa6c"  # attempt 12's file (the deadband left out at 0)
    assert D.hash != LOOP_STATE_INTERFACE.hash and D.hash in SUPPORTED_INTERFACES
    assert D.to_dict()["wave_deadband_rad"] == WAVE_DEADBAND_RAD
    assert (
        interface_with(True, True, WAVE_DEADBAND_RAD) is D
        and interface_with(True, True) is LOOP_STATE_INTERFACE
    )
    with pytest.raises(ValueError, match="no supported policy interface"):
        interface_with(True, False, WAVE_DEADBAND_RAD)
    with pytest.raises(ValueError, match="must be >= 0"):
        replace(D, wave_deadband_rad=-0.1)


def test_the_env_sends_the_deadbands_output_and_remembers_it_as_the_previous_command():
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    env = SnakeTrackingEnv(
        EnvConfig(previous_command=True, loop_integral=True, wave_deadband_rad=WAVE_DEADBAND_RAD)
    )
    assert env.interface == D
    env.reset(seed=1)
    obs, *_ = env.step(SMALL.astype(np.float32))
    np.testing.assert_allclose(obs[D.obs_slice("previous_command")], SMALL.mean(), atol=1e-6)
    obs, *_ = env.step(WAVE.astype(np.float32))
    np.testing.assert_allclose(obs[D.obs_slice("previous_command")], WAVE, atol=1e-6)
    env.close()


def test_the_exported_graph_applies_the_deadband_as_the_interface_does(tmp_path):
    import torch
    from stable_baselines3 import PPO

    from snaketrack.onnx_policy import OnnxPolicyController
    from snaketrack.train.export import export_onnx
    from snaketrack.train.pretrain import PretrainConfig, pretrain
    from snaketrack.train.train_cli import TrainConfig

    train = TrainConfig(max_episode_steps=50, previous_command=True, command_memory="mean", loop_integral=True,
                        wave_deadband_rad=WAVE_DEADBAND_RAD)  # fmt: skip
    record = pretrain(PretrainConfig(run_dir=str(tmp_path), samples=100, epochs=1, batch_size=50,
                                     teacher_gait="paced", train=train))  # fmt: skip
    assert record["interface_hash"] == D.hash
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(5, D.obs_size)).astype(np.float32)
    for action in (SMALL, WAVE):  # a policy whose mean action is `action` whatever it observes
        model = PPO.load(str(tmp_path / "model.zip"), device="cpu")
        with torch.no_grad():
            model.policy.action_net.weight.zero_()
            model.policy.action_net.bias.copy_(torch.as_tensor(action))
        model.save(tmp_path / "model.zip")
        onnx = export_onnx(tmp_path / "model.zip", tmp_path / "policy.onnx")
        policy = OnnxPolicyController(onnx)
        assert policy.interface == D
        for o in obs:
            np.testing.assert_allclose(
                policy.act_on_observation(o), D.action_to_joint_targets(action), atol=1e-6
            )


def test_the_mean_command_memory_holds_what_the_deadband_sends():
    from snaketrack.train.mean_command import MeanCommandMemory

    class _Policy:
        def __init__(self, mean):
            self.mean = mean

        def obs_to_tensor(self, obs):
            return (obs,)

        def get_distribution(self, obs):
            import torch

            mean = torch.as_tensor(np.tile(self.mean, (len(obs), 1)))
            return type("D", (), {"mode": lambda self: mean})()

    wrapper = MeanCommandMemory.__new__(MeanCommandMemory)
    wrapper.action_low, wrapper.action_high, wrapper.to_command = -1.5, 1.5, D.sent_action
    wrapper.policy = _Policy(SMALL)
    np.testing.assert_allclose(wrapper._mean_action(np.zeros((2, 58))), np.full((2, 8), SMALL.mean()))
    wrapper.policy = _Policy(WAVE)
    np.testing.assert_allclose(wrapper._mean_action(np.zeros((2, 58))), np.tile(WAVE, (2, 1)), atol=1e-9)
