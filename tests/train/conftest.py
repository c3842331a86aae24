"""Fixtures of the training tests."""

import numpy as np
import onnx
import pytest


@pytest.fixture
def exported_policy(policy_file, tmp_path):
    """A policy file of the exporter's graph (normalisation, 2 x 128 tanh MLP, clip, scale) from a random PPO
    model with non-trivial normalisation, carrying valid metadata; returns its path."""
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from snaketrack.train.export import policy_module
    from snaketrack.train.ppo import make_vec_env, new_ppo
    from snaketrack.train.train_config import TrainConfig

    cfg = TrainConfig(n_envs=1, run_dir=str(tmp_path))
    venv = VecNormalize(make_vec_env(cfg), norm_obs=True, norm_reward=True, clip_obs=10.0)
    source = new_ppo(cfg, venv)
    venv.obs_rms.mean = np.linspace(-1, 1, 49)
    venv.obs_rms.var = np.linspace(0.5, 2, 49)
    path = tmp_path / "exported.onnx"
    torch.onnx.export(policy_module(source, venv), (torch.zeros(1, 49),), str(path), input_names=["obs"],
                      output_names=["actions"], dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}},
                      opset_version=17, dynamo=False)  # fmt: skip
    venv.close()
    proto = onnx.load(str(path))
    for prop in onnx.load(str(policy_file)).metadata_props:
        proto.metadata_props.add(key=prop.key, value=prop.value)
    onnx.save(proto, str(path))
    return path
