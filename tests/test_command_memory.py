"""The interface with the previous command: its layout and hash, the env that supplies it, the ONNX runner
that feeds its own output back, and files of either supported interface accepted, any other refused."""

from __future__ import annotations

import numpy as np
import pytest
from testkit import make_policy_file

from snaketrack.controller import Sensed
from snaketrack.interface import (
    COMMAND_MEMORY_INTERFACE,
    POLICY_INTERFACE,
    SUPPORTED_INTERFACES,
    interface_with,
)
from snaketrack.onnx_policy import OnnxPolicyController
from snaketrack.policy_file import PolicyInterfaceMismatch, load_policy_metadata, supported_interface

PLAIN_HASH = "a98a7788d53a0970"
"""The 49-input interface's hash (the shipped file's until attempt 12): adding the option must not change it."""


def test_the_default_interface_keeps_its_hash_and_the_memory_one_adds_eight_inputs_after_the_row():
    assert POLICY_INTERFACE.hash == PLAIN_HASH
    assert COMMAND_MEMORY_INTERFACE.hash != PLAIN_HASH
    assert [f.name for f in COMMAND_MEMORY_INTERFACE.fields] == [
        "joint_pos", "joint_vel", "head_speed", "target_row", "previous_command"
    ]  # fmt: skip
    assert COMMAND_MEMORY_INTERFACE.obs_size == 57
    assert COMMAND_MEMORY_INTERFACE.obs_slice("previous_command") == slice(49, 57)
    assert COMMAND_MEMORY_INTERFACE.obs_slice("target_row") == POLICY_INTERFACE.obs_slice("target_row")
    assert {POLICY_INTERFACE.hash, COMMAND_MEMORY_INTERFACE.hash} <= set(SUPPORTED_INTERFACES)
    assert interface_with(True) is COMMAND_MEMORY_INTERFACE and interface_with(False) is POLICY_INTERFACE


def test_the_env_observes_the_clipped_action_it_was_stepped_with():
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    env = SnakeTrackingEnv(EnvConfig(camera="raycast", previous_command=True, initial_joint_noise=0.05))
    memory = COMMAND_MEMORY_INTERFACE.obs_slice("previous_command")
    obs, _ = env.reset(seed=4)
    assert obs.shape == (57,) and env.observation_space.shape == (57,)
    # at reset: the command the servos hold, the initial joint angles (raw units)
    q0 = env.robot.joint_pos()
    np.testing.assert_allclose(obs[memory], q0 / POLICY_INTERFACE.action_scale, atol=2e-3)
    action = np.array([0.3, -0.2, 2.0, -3.0, 0.0, 0.1, 1.5, -1.5], np.float32)
    obs, *_ = env.step(action)
    np.testing.assert_allclose(obs[memory], np.clip(action, -1.5, 1.5), atol=1e-6)
    plain, _ = SnakeTrackingEnv(EnvConfig(camera="raycast", initial_joint_noise=0.05)).reset(seed=4)
    np.testing.assert_array_equal(plain, env.reset(seed=4)[0][:49])  # the first 49 are the same
    env.close()


def _sensed(k: int) -> Sensed:
    n = POLICY_INTERFACE.num_joints
    row = np.zeros((1, 32), np.float32)
    row[0, 14:18] = 0.5
    return Sensed(0.05 * k, np.full(n, 0.1 * k), np.zeros(n), 0.2, None, row)


def test_the_runner_feeds_back_its_own_previous_output_and_forgets_it_at_reset(tmp_path):
    policy = OnnxPolicyController(make_policy_file(tmp_path / "m.onnx", COMMAND_MEMORY_INTERFACE))
    assert policy.interface is COMMAND_MEMORY_INTERFACE  # taken from the file
    memory = COMMAND_MEMORY_INTERFACE.obs_slice("previous_command")
    first = policy.act(_sensed(0))
    np.testing.assert_array_equal(policy.last_obs[memory], 0.0)
    policy.act(_sensed(1))
    np.testing.assert_allclose(policy.last_obs[memory], first / POLICY_INTERFACE.action_scale, atol=1e-6)
    policy.commanded(np.full(8, np.pi))  # the deploy loop's search sent something else: clipped to 1.5
    policy.act(_sensed(2))
    np.testing.assert_allclose(policy.last_obs[memory], 1.5)
    policy.reset()
    again = policy.act(_sensed(0))
    np.testing.assert_array_equal(policy.last_obs[memory], 0.0)
    np.testing.assert_allclose(again, first)


def test_a_file_of_either_supported_interface_runs_and_an_unknown_one_is_refused(tmp_path):
    from dataclasses import replace

    for interface in (POLICY_INTERFACE, COMMAND_MEMORY_INTERFACE):
        path = make_policy_file(tmp_path / f"{interface.hash}.onnx", interface)
        assert supported_interface(load_policy_metadata(path)) is interface
        assert OnnxPolicyController(path).interface is interface
    other = make_policy_file(tmp_path / "other.onnx", replace(POLICY_INTERFACE, control_period_s=0.1))
    with pytest.raises(PolicyInterfaceMismatch, match="control_period_s"):
        OnnxPolicyController(other)
    # asked for one interface, a file of the other is refused
    with pytest.raises(PolicyInterfaceMismatch, match="previous_command"):
        OnnxPolicyController(tmp_path / f"{COMMAND_MEMORY_INTERFACE.hash}.onnx", interface=POLICY_INTERFACE)
