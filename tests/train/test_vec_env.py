"""GroupedSubprocVecEnv: several envs per worker process, with SB3's VecEnv semantics."""

import os
import signal

import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from snaketrack.train.ppo import _make_env
from snaketrack.train.train_config import TrainConfig, env_config, worker_count
from snaketrack.train.vec_env import GroupedSubprocVecEnv, split_evenly


def test_split_evenly_gives_groups_within_one_of_each_other():
    assert split_evenly(16, 2) == [range(0, 8), range(8, 16)]
    assert split_evenly(5, 2) == [range(0, 3), range(3, 5)]
    assert split_evenly(3, 8) == [range(0, 1), range(1, 2), range(2, 3)]  # never an empty worker
    with pytest.raises(ValueError, match="at least one env"):
        split_evenly(0, 2)


def test_worker_count_defaults_to_one_per_env_up_to_the_cores():
    assert worker_count(TrainConfig(n_envs=16, workers=2)) == 2
    assert worker_count(TrainConfig(n_envs=1, workers=2)) == 1
    assert worker_count(TrainConfig(n_envs=64)) == min(64, os.cpu_count() or 1)


@pytest.fixture
def thunks():
    """Three envs with 25-step episodes, so that 40 steps pass through an auto-reset."""
    cfg = TrainConfig(run_dir="unused", max_episode_steps=25)
    return [_make_env(env_config(cfg), rank, seed=3) for rank in range(3)]


def test_grouped_envs_step_exactly_as_envs_in_one_process(thunks):
    """3 envs over 2 workers (groups of 2 and 1) give the same observations, rewards, dones and terminal
    observations as the same 3 envs stepped in the main process."""
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, (40, 3, 8)).astype(np.float32)
    reference = DummyVecEnv(thunks)
    grouped = GroupedSubprocVecEnv(thunks, n_workers=2)
    try:
        assert grouped.num_envs == 3 and [len(g) for g in grouped.groups] == [2, 1]
        np.testing.assert_array_equal(grouped.reset(), reference.reset())
        resets = 0
        for a in actions:
            obs, rewards, dones, infos = grouped.step(a)
            ref_obs, ref_rewards, ref_dones, ref_infos = reference.step(a)
            np.testing.assert_array_equal(obs, ref_obs)
            np.testing.assert_array_equal(rewards, ref_rewards)
            np.testing.assert_array_equal(dones, ref_dones)
            for info, ref in zip(infos, ref_infos, strict=True):
                assert info["distance"] == ref["distance"]
                if "terminal_observation" in ref:
                    resets += 1
                    np.testing.assert_array_equal(info["terminal_observation"], ref["terminal_observation"])
        assert resets == 3  # each env ended one 25-step episode
    finally:
        grouped.close()
        reference.close()


def test_attributes_and_methods_reach_the_env_of_each_global_index(thunks):
    grouped = GroupedSubprocVecEnv(thunks, n_workers=2)
    try:
        grouped.set_attr("probe", 7, indices=[2])
        grouped.set_attr("probe", 1, indices=[0, 1])
        assert grouped.get_attr("probe") == [1, 1, 7]
        assert grouped.get_attr("probe", indices=[1, 2]) == [1, 7]
        assert grouped.env_is_wrapped(Monitor) == [True, True, True]
        assert grouped.has_attr("probe") and not grouped.has_attr("no_such_attribute")
        lengths = grouped.env_method("get_episode_lengths", indices=[0, 2])
        assert lengths == [[], []]
    finally:
        grouped.close()


def test_a_dead_worker_is_an_error_that_names_it_not_a_hang(thunks):
    grouped = GroupedSubprocVecEnv(thunks, n_workers=2)
    grouped.reset()
    os.kill(grouped.processes[1].pid, signal.SIGKILL)
    grouped.processes[1].join(10)
    with pytest.raises(RuntimeError, match=r"worker 1 \(envs 2-2\) died with exit code -9"):
        grouped.step(np.zeros((3, 8), np.float32))
    grouped.close()  # does not hang on the dead one
    assert not any(p.is_alive() for p in grouped.processes)
