"""The asymmetric critic: what it sees, that the actor ignores it, and that export ships the actor alone."""

import math

import numpy as np
import onnxruntime as ort
import pytest
import torch

from snaketrack.interface import GAIT_INTERFACE
from snaketrack.sim.tracks import PaceRule
from snaketrack.train.env import EnvConfig, SnakeTrackingEnv
from snaketrack.train.export import export_onnx
from snaketrack.train.privileged_critic import CRITIC_STATE, CriticInputs
from snaketrack.train.train_config import TrainConfig, check_config
from snaketrack.usage import UsageError


def test_the_critic_state_is_the_true_distance_bearing_pace_and_head_speed():
    env = CriticInputs(SnakeTrackingEnv(EnvConfig(track="line", track_seed=1, interface=GAIT_INTERFACE,
                                                  pace=PaceRule(mode="constant", speed=0.3))))  # fmt: skip
    obs, _ = env.reset(seed=0)
    assert obs.shape == (GAIT_INTERFACE.obs_size + len(CRITIC_STATE),) == env.observation_space.shape
    state = obs[GAIT_INTERFACE.obs_size :]
    # the target starts 4 m dead ahead, at the rule's pace, on a camera that misses nothing
    np.testing.assert_allclose(state[[0, 1, 2, 4]], [0.0, 0.0, 0.3, 0.0], atol=1e-4)
    for _ in range(40):  # a still body: the target pulls away at 0.3 m/s
        obs, _, _, _, info = env.step(np.array([-1.0, 0.0], np.float32))
    state = obs[GAIT_INTERFACE.obs_size :]
    assert state[0] == pytest.approx(info["distance"] - 4.0, abs=1e-5)
    assert state[0] == pytest.approx(0.3 * 40 * 0.05, abs=0.1)  # 0.6 m further
    assert state[1] == pytest.approx(info["bearing_error"], abs=1e-6)
    assert abs(state[3]) < 0.05  # the head stands still
    env.close()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from snaketrack.train.ppo import train

    run_dir = tmp_path_factory.mktemp("asym")
    cfg = TrainConfig(
        run_dir=str(run_dir), total_steps=1024, n_envs=2, workers=1, n_steps=256, batch_size=128, n_epochs=2,
        hidden_sizes=(16, 16), max_episode_steps=200, checkpoint_every=1024, progress_bar=False,
        interface="gait", privileged_critic=True, pace="constant", target_speed=(0.0, 0.45),
        final_eval_seeds=(2001,), eval_every=1024,
    )  # fmt: skip
    result = train(cfg)
    return run_dir, result


def test_training_with_it_keeps_the_actor_on_the_interface_and_evaluates(trained):
    from stable_baselines3 import PPO

    run_dir, result = trained
    model = PPO.load(str(run_dir / "model.zip"), device="cpu")
    n = GAIT_INTERFACE.obs_size
    assert model.observation_space.shape == (n + len(CRITIC_STATE),)
    extractor = model.policy.mlp_extractor
    assert extractor.policy_net[0].in_features == n
    assert extractor.value_net[0].in_features == n + len(CRITIC_STATE)
    # the end-of-run evaluation on a validation track ran through the wrapped env
    assert result.best_eval["mean"]["steps_kept"] in (0, 1)
    obs = torch.as_tensor(
        np.random.default_rng(0).normal(size=(8, n + len(CRITIC_STATE))), dtype=torch.float32
    )
    other = obs.clone()
    other[:, n:] += 3.0
    with torch.no_grad():
        a, b = (
            model.policy.get_distribution(obs).distribution.mean,
            model.policy.get_distribution(other).distribution.mean,
        )
        va, vb = model.policy.predict_values(obs), model.policy.predict_values(other)
    torch.testing.assert_close(a, b)  # the actor does not read the critic's inputs
    assert (va - vb).abs().max() > 1e-4  # the critic does


def test_export_writes_the_actor_alone_on_the_interface_inputs(trained, tmp_path):
    import pickle

    from stable_baselines3 import PPO

    run_dir, _ = trained
    out = export_onnx(run_dir / "model.zip", tmp_path / "asym.onnx")
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    n = GAIT_INTERFACE.obs_size
    assert session.get_inputs()[0].shape[1] == n
    model = PPO.load(str(run_dir / "model.zip"), device="cpu")
    with open(run_dir / "vecnormalize.pkl", "rb") as f:
        norm = pickle.load(f)
    rng = np.random.default_rng(1)
    full = rng.normal(size=(16, n + len(CRITIC_STATE))).astype(np.float32)
    phase = GAIT_INTERFACE.obs_slice("gait_phase")
    angle = rng.uniform(0, 2 * math.pi, 16)
    full[:, phase.start], full[:, phase.start + 1] = np.sin(angle), np.cos(angle)
    _, command = session.run(None, {"obs": full[:, :n]})
    action, _ = model.predict(norm.normalize_obs(full), deterministic=True)
    # the graph's fed-back level and bias are the clipped mean action of the direct-level gait
    np.testing.assert_allclose(command, np.clip(action, -1, 1), atol=1e-5)


@pytest.mark.parametrize("option", [{"init_onnx": "x.onnx"}, {"bc_demonstrations": "d.npz"}])
def test_options_that_bring_another_critic_are_refused(tmp_path, option):
    path = tmp_path / next(iter(option.values()))
    path.write_bytes(b"x")
    key = next(iter(option))
    cfg = TrainConfig(
        run_dir=str(tmp_path / "run"), interface="paper", privileged_critic=True, **{key: str(path)}
    )
    with pytest.raises(UsageError, match="privileged-critic"):
        check_config(cfg)
