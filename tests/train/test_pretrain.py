"""Demonstration collection for behaviour cloning: the baseline or a trained policy file as the teacher."""

from dataclasses import replace

import numpy as np
import pytest

from snaketrack.hardware.head_speed import KinematicHeadSpeed
from snaketrack.interface import PAPER_INTERFACE
from snaketrack.onnx_policy import OnnxPolicyController
from snaketrack.train.pretrain import HEAD_SPEED, JOINT_POS, JOINT_VEL, PretrainConfig, _Expert, collect
from snaketrack.train.train_config import TrainConfig


@pytest.fixture
def teacher_49(tmp_path):
    """A 49-input policy file (random weights) to be the teacher."""
    from testkit import make_policy_file

    return str(make_policy_file(tmp_path / "teacher.onnx", seed=5))


def _config(**kw) -> PretrainConfig:
    return PretrainConfig(samples=120, seed=3, train=TrainConfig(max_episode_steps=50), **kw)


def test_a_policy_teacher_labels_each_observation_with_its_own_action(teacher_49):
    # the env observes the head speed the teacher trained on, so the teacher acts on the observation itself
    source = OnnxPolicyController(teacher_49).head_speed_source
    cfg = _config(teacher_policy=teacher_49)
    obs, actions, stats = collect(replace(cfg, train=replace(cfg.train, head_speed=source)))
    assert obs.shape == (120, PAPER_INTERFACE.obs_size) and actions.shape == (
        120,
        PAPER_INTERFACE.num_joints,
    )
    assert stats["episodes"] == 3  # 50-step episodes
    policy = OnnxPolicyController(teacher_49)
    want = np.stack([policy.act_on_observation(o) for o in obs]) / PAPER_INTERFACE.action_scale
    np.testing.assert_allclose(actions, want, atol=1e-6)
    assert 0.1 < np.abs(actions).max() <= 1.5  # raw action units, as the anchor's MSE compares them


def test_the_baseline_and_a_policy_teacher_give_different_demonstrations(teacher_49):
    _, baseline_actions, _ = collect(_config())
    _, policy_actions, _ = collect(_config(teacher_policy=teacher_49))
    assert np.abs(baseline_actions - policy_actions).mean() > 0.01


class _RecordingPolicy:
    """Stands in for a teacher policy file: records the observation it is given."""

    interface = PAPER_INTERFACE

    def __init__(self, head_speed_source: str):
        self.head_speed_source = head_speed_source
        self.seen: list[np.ndarray] = []

    def act_on_observation(self, obs: np.ndarray) -> np.ndarray:
        self.seen.append(np.array(obs))
        return np.zeros(PAPER_INTERFACE.num_joints)


class _StubRobot:
    def head_speed(self) -> float:
        return 0.123


def _stub_env(head_speed: str):
    from types import SimpleNamespace

    from snaketrack.hardware.robot_description import SnakeSpec

    return SimpleNamespace(
        config=SimpleNamespace(head_speed=head_speed, snake=SnakeSpec()),
        robot=_StubRobot(),
        interface=PAPER_INTERFACE,
    )


def _expert_with(policy: _RecordingPolicy, env_head_speed: str, tmp_path) -> _Expert:
    from testkit import make_policy_file

    expert = _Expert(_config(teacher_policy=str(make_policy_file(tmp_path / "teacher.onnx"))))
    expert.policy = policy
    expert.reset(_stub_env(env_head_speed))
    return expert


def _observation(rng: np.random.Generator) -> np.ndarray:
    return rng.normal(0, 0.5, PAPER_INTERFACE.obs_size).astype(np.float32)


def test_a_velocimeter_teacher_in_a_kinematic_env_is_given_the_velocimeter(tmp_path):
    policy = _RecordingPolicy("velocimeter")
    expert = _expert_with(policy, "kinematic", tmp_path)
    obs = _observation(np.random.default_rng(0))
    expert.act(obs, sensed=None)
    given = policy.seen[0]
    assert given[HEAD_SPEED] == np.float32(0.123)
    mask = np.arange(len(obs)) != HEAD_SPEED
    np.testing.assert_array_equal(given[mask], obs[mask])  # nothing else changed
    assert obs[HEAD_SPEED] != np.float32(0.123)  # and the env's observation itself is untouched


def test_a_kinematic_teacher_in_a_velocimeter_env_is_given_the_estimate_from_the_same_joints(tmp_path):
    from snaketrack.hardware.robot_description import SnakeSpec

    policy = _RecordingPolicy("kinematic")
    expert = _expert_with(policy, "velocimeter", tmp_path)
    reference = KinematicHeadSpeed(SnakeSpec())
    rng = np.random.default_rng(1)
    for _ in range(5):
        obs = _observation(rng)
        expert.act(obs, sensed=None)
        want = reference.update(obs[JOINT_POS], obs[JOINT_VEL])
        assert policy.seen[-1][HEAD_SPEED] == pytest.approx(want, abs=1e-6)
        assert abs(want - obs[HEAD_SPEED]) > 1e-3


def test_a_teacher_on_the_env_s_own_source_is_given_the_env_s_observation(tmp_path):
    policy = _RecordingPolicy("kinematic")
    expert = _expert_with(policy, "kinematic", tmp_path)
    obs = _observation(np.random.default_rng(2))
    expert.act(obs, sensed=None)
    np.testing.assert_array_equal(policy.seen[0], obs)


def test_the_paced_teacher_labels_each_observation_with_the_paced_gaits_targets():
    from snaketrack.controller import PacedGaitController
    from snaketrack.train.pretrain import teacher_gait

    assert isinstance(teacher_gait("paced", 0.0), PacedGaitController)
    _, tuned, _ = collect(_config())
    _, paced, _ = collect(_config(teacher_gait="paced"))
    # same seeds, same starts: the paced wave (4.27 rad/s, amplitude from the loop) is another gait
    assert np.abs(tuned - paced).mean() > 0.01


def test_an_unknown_teacher_gait_is_refused_naming_the_choices():
    from snaketrack.train.pretrain import teacher_gait

    with pytest.raises(ValueError, match="'tuned', 'paced'"):
        teacher_gait("fast", 1.0)


def test_with_the_previous_command_observed_each_sample_holds_the_action_the_env_executed():
    cfg = _config(teacher_gait="paced")
    obs, actions, stats = collect(replace(cfg, train=replace(cfg.train, interface="speed-loop")))
    assert obs.shape == (120, 58) and stats["episodes"] == 3
    for start in (0, 50, 100):  # 50-step episodes
        episode_obs, episode_labels = obs[start : start + 20], actions[start : start + 20]
        executed = episode_obs[1:, 49:57]
        # the label plus the DART noise (std 0.15 raw units), clipped: what PPO's rollouts hold too
        noise = executed - np.clip(episode_labels[:-1], -1.5, 1.5)
        assert 0.1 < noise.std() < 0.2
        assert np.abs(episode_obs[0, 49:57]).max() < 0.1  # at reset: the near-straight start


def test_with_the_mean_command_memory_each_sample_holds_the_teachers_previous_clean_label():
    cfg = _config(teacher_gait="paced")
    train = replace(cfg.train, interface="speed-loop", command_memory="mean")
    obs, actions, _ = collect(replace(cfg, train=train))
    for start in (0, 50, 100):  # 50-step episodes
        episode_obs, episode_labels = obs[start : start + 50], actions[start : start + 50]
        # what PPO's rollouts hold with --command-memory mean, and the deployed policy is told
        np.testing.assert_allclose(episode_obs[1:, 49:57], np.clip(episode_labels[:-1], -1.5, 1.5), atol=1e-6)
        assert np.abs(episode_obs[0, 49:57]).max() < 0.1  # at reset: the near-straight start, as before


def test_the_paced_teachers_spatial_frequency_sets_the_lag_between_joints_of_its_wave():
    from snaketrack.controller import PACED_GAIT_PARAMS
    from snaketrack.train.pretrain import teacher_gait

    assert teacher_gait("paced", 1.0).params == PACED_GAIT_PARAMS
    assert teacher_gait("paced", 1.0, 0.55).params.spatial_freq == 0.55
    _, default_wave, _ = collect(_config(teacher_gait="paced"))
    _, wider, _ = collect(_config(teacher_gait="paced", teacher_spatial_freq=0.55))
    assert np.abs(default_wave - wider).mean() > 1e-3
