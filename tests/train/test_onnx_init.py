"""A PPO run started from an exported policy file acts exactly as the file does; a row gain is exact."""

import numpy as np
import onnxruntime as ort
import pytest

from snaketrack.interface import PAPER_INTERFACE
from snaketrack.train.export import policy_module
from snaketrack.train.onnx_init import load_into, policy_weights
from snaketrack.train.ppo import make_vec_env, new_ppo
from snaketrack.train.train_config import TrainConfig


def run(path, obs):
    return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"obs": obs})[0]


def observations(n=32):
    obs = np.random.default_rng(0).normal(0, 1, (n, 49)).astype(np.float32)
    obs[:, PAPER_INTERFACE.obs_slice("target_row")] = np.abs(obs[:, 17:]) * 0.2
    return obs


def test_the_started_model_equals_the_file(exported_policy, tmp_path):
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    cfg = TrainConfig(n_envs=1, run_dir=str(tmp_path), seed=9)
    venv = VecNormalize(make_vec_env(cfg), norm_obs=True, norm_reward=True, clip_obs=10.0)
    started = new_ppo(cfg, venv)
    load_into(started, venv, policy_weights(exported_policy))
    obs = observations()
    got = policy_module(started, venv)(torch.as_tensor(obs)).detach().numpy()
    np.testing.assert_allclose(got, run(exported_policy, obs), atol=1e-5)
    venv.close()


def test_a_file_that_is_not_an_exported_graph_is_refused(policy_file):
    from snaketrack.policy_file import PolicyFileError

    with pytest.raises(PolicyFileError, match="not a graph written by `snaketrack export`"):
        policy_weights(policy_file)


@pytest.mark.parametrize("frozen", [True, False])
def test_freeze_obs_norm_keeps_the_files_statistics_through_training(exported_policy, tmp_path, frozen):
    import pickle

    from snaketrack.train import train_cli

    run_dir = tmp_path / "run"
    argv = ["--init-onnx", str(exported_policy), "--run-dir", str(run_dir), "--total-steps", "128",
            "--n-envs", "1", "--n-steps", "64", "--batch-size", "32", "--n-epochs", "1", "--max-episode-steps", "30",
            "--eval-every", "1000", "--checkpoint-every", "100000", "--final-eval-seeds", "--no-progress-bar",
            *(["--freeze-obs-norm"] if frozen else [])]  # fmt: skip
    assert train_cli.main(argv) == 0
    with open(run_dir / "vecnormalize.pkl", "rb") as f:
        saved = pickle.load(f).obs_rms
    file_stats = policy_weights(exported_policy)
    want_std = 1.0 / file_stats["inv_std"].astype(np.float64)
    got_std = np.sqrt(saved.var + 1e-8)
    if frozen:
        np.testing.assert_allclose(saved.mean, file_stats["mean"], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(got_std, want_std, rtol=1e-5)
    else:  # 128 steps against the file's 1e4: the running update moves them, a little
        assert np.abs(saved.mean - file_stats["mean"]).max() > 1e-4
