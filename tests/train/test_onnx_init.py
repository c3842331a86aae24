"""A PPO run started from an exported policy file acts exactly as the file does."""

import numpy as np
import onnxruntime as ort
import pytest

from snaketrack.train.export import policy_module
from snaketrack.train.onnx_init import load_into, policy_weights
from snaketrack.train.train_cli import TrainConfig, make_vec_env, new_ppo


def test_the_started_model_equals_the_file(policy_file, tmp_path):
    import onnx
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from snaketrack.train.export import export_onnx  # noqa: F401 - the exporter this inverts

    # a file the exporter's graph shape: normalisation + 2 x 128 tanh MLP, from a random PPO model
    cfg = TrainConfig(n_envs=1, run_dir=str(tmp_path))
    venv = VecNormalize(make_vec_env(cfg), norm_obs=True, norm_reward=True, clip_obs=10.0)
    source = new_ppo(cfg, venv)
    venv.obs_rms.mean = np.linspace(-1, 1, 49)
    venv.obs_rms.var = np.linspace(0.5, 2, 49)
    module = policy_module(source, venv)
    path = tmp_path / "exported.onnx"
    torch.onnx.export(module, (torch.zeros(1, 49),), str(path), input_names=["obs"], output_names=["actions"],
                      dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}}, opset_version=17, dynamo=False)  # fmt: skip
    proto = onnx.load(str(path))
    meta = {p.key: p.value for p in onnx.load(str(policy_file)).metadata_props}
    for k, v in meta.items():
        proto.metadata_props.add(key=k, value=v)
    onnx.save(proto, str(path))

    venv2 = VecNormalize(make_vec_env(cfg), norm_obs=True, norm_reward=True, clip_obs=10.0)
    started = new_ppo(TrainConfig(n_envs=1, run_dir=str(tmp_path), seed=9), venv2)
    load_into(started, venv2, policy_weights(path))
    obs = np.random.default_rng(0).normal(0, 1, (32, 49)).astype(np.float32)
    want = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"obs": obs})[0]
    got = policy_module(started, venv2)(torch.as_tensor(obs)).detach().numpy()
    np.testing.assert_allclose(got, want, atol=1e-5)
    venv.close()
    venv2.close()


def test_a_file_that_is_not_an_exported_graph_is_refused(policy_file):
    from snaketrack.policy_file import PolicyFileError

    with pytest.raises(PolicyFileError, match="not a graph written by `snaketrack export`"):
        policy_weights(policy_file)
