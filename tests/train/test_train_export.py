"""A short training run, its export to ONNX, and the exported graph's parity with the trained policy."""

import json
import math
import pickle

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from testkit import make_foreign_onnx

from snaketrack.interface import PAPER_INTERFACE
from snaketrack.policy_file import (
    PolicyFileError,
    PolicyInterfaceMismatch,
    check_policy_interface,
    load_policy_metadata,
)
from snaketrack.train.export import export_onnx
from snaketrack.train.ppo import train
from snaketrack.train.train_config import TrainConfig


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    cfg = TrainConfig(
        run_dir=str(run_dir), total_steps=2048, n_envs=1, n_steps=512, batch_size=128, n_epochs=2,
        hidden_sizes=(32, 32), max_episode_steps=200, checkpoint_every=1024, progress_bar=False,
    )  # fmt: skip
    train(cfg)
    return run_dir


def test_training_writes_everything_needed_to_export_and_reproduce(trained):
    for name in ("config.json", "progress.csv", "model.zip", "vecnormalize.pkl", "train.log"):
        assert (trained / name).is_file(), name
    assert sorted(p.name for p in (trained / "checkpoints").iterdir()) == [
        "ppo_1024_steps.zip", "ppo_2048_steps.zip",
        "ppo_vecnormalize_1024_steps.pkl", "ppo_vecnormalize_2048_steps.pkl",
    ]  # fmt: skip
    config = json.loads((trained / "config.json").read_text())
    assert config["interface_hash"] == PAPER_INTERFACE.hash and config["train"]["total_steps"] == 2048
    log = json.loads((trained / "train.log").read_text().splitlines()[-1])
    assert log["steps"] == 2048 and log["steps_per_s"] > 0


def test_onnx_equals_the_trained_deterministic_action_in_radians(trained, tmp_path):
    from stable_baselines3 import PPO

    out = export_onnx(trained / "model.zip", tmp_path / "policy.onnx")
    onnx.checker.check_model(onnx.load(str(out)))
    model = PPO.load(str(trained / "model.zip"), device="cpu")
    with open(trained / "vecnormalize.pkl", "rb") as f:
        vecnormalize = pickle.load(f)
    # the statistics are not trivial: normalization matters for the comparison
    assert np.abs(vecnormalize.obs_rms.mean).max() > 0.01
    assert np.abs(vecnormalize.obs_rms.var - 1).max() > 0.1
    rng = np.random.default_rng(0)
    obs = (rng.normal(size=(64, 49)) * np.sqrt(vecnormalize.obs_rms.var) + vecnormalize.obs_rms.mean).astype(
        np.float32
    )
    obs[:5] *= 50  # far outside the data: clipping of observations and actions is exercised too
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["obs"] and [o.name for o in session.get_outputs()] == [
        "actions"
    ]
    got = session.run(None, {"obs": obs})[0]
    action, _ = model.predict(vecnormalize.normalize_obs(obs), deterministic=True)
    want = np.clip(action, -1.5, 1.5) * (math.pi / 2) / 1.5
    assert got.shape == (64, 8)
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.abs(got).max() <= math.pi / 2 + 1e-6


def test_metadata_carries_the_interface_and_the_run(trained, tmp_path):
    out = export_onnx(trained / "checkpoints" / "ppo_1024_steps.zip", tmp_path / "p.onnx")
    meta = load_policy_metadata(out)
    check_policy_interface(meta)
    assert meta["env_id"] == "SnakeTracking-v0" and float(meta["control_period_s"]) == 0.05
    assert meta["steps_trained"] == "1024"
    assert json.loads(meta["train_config"])["n_steps"] == 512
    assert json.loads(meta["action_mapping"])["scale_rad_per_unit"] == pytest.approx(math.pi / 3)
    assert meta["code_version"].startswith("0.1.0") and meta["exported_at"].endswith("+00:00")


def test_export_refuses_a_checkpoint_of_another_interface(trained, tmp_path):
    config = json.loads((trained / "config.json").read_text())
    other = tmp_path / "other"
    other.mkdir()
    (other / "model.zip").write_bytes((trained / "model.zip").read_bytes())
    (other / "vecnormalize.pkl").write_bytes((trained / "vecnormalize.pkl").read_bytes())
    config["interface_hash"] = "0000000000000000"
    (other / "config.json").write_text(json.dumps(config))
    with pytest.raises(PolicyInterfaceMismatch, match="trained against policy interface 0000000000000000"):
        export_onnx(other / "model.zip", tmp_path / "x.onnx")


def test_missing_checkpoint_and_missing_normalization_are_named(trained, tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        export_onnx(tmp_path / "nope.zip", tmp_path / "x.onnx")
    lonely = tmp_path / "lonely"
    lonely.mkdir()
    (lonely / "model.zip").write_bytes((trained / "model.zip").read_bytes())
    (lonely / "config.json").write_text((trained / "config.json").read_text())
    with pytest.raises(FileNotFoundError, match="no observation normalization"):
        export_onnx(lonely / "model.zip", tmp_path / "x.onnx")


def test_corrupt_or_foreign_onnx_files_give_clear_errors(tmp_path):
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"\x08\x07garbage that is not a protobuf" * 10)
    with pytest.raises(PolicyFileError, match="not a readable ONNX file"):
        load_policy_metadata(corrupt)
    foreign = make_foreign_onnx(tmp_path / "foreign.onnx")
    with pytest.raises(PolicyFileError, match="lacks snaketrack metadata"):
        load_policy_metadata(foreign)
    with pytest.raises(PolicyFileError, match="does not exist"):
        load_policy_metadata(tmp_path / "missing.onnx")


def test_resuming_past_the_critic_warmup_trains_the_actor_with_the_anchor(trained, tmp_path):
    import csv

    import torch
    from stable_baselines3 import PPO

    rng = np.random.default_rng(0)
    demos = tmp_path / "demonstrations.npz"
    np.savez(demos, obs=rng.normal(size=(600, PAPER_INTERFACE.obs_size)).astype(np.float32),
             actions=rng.uniform(-1, 1, (600, PAPER_INTERFACE.num_joints)).astype(np.float32))  # fmt: skip
    cfg = TrainConfig(
        run_dir=str(tmp_path / "resumed"), resume=str(trained / "model.zip"), total_steps=1024, n_envs=1,
        n_steps=512, batch_size=128, n_epochs=2, hidden_sizes=(32, 32), max_episode_steps=200,
        checkpoint_every=100_000, progress_bar=False, critic_warmup_steps=1024,
        bc_demonstrations=str(demos), bc_steps=5, bc_batch_size=64,
    )  # fmt: skip
    train(cfg)  # the 2048 steps already trained are past the 1024-step warm-up
    before = PPO.load(trained / "model.zip", device="cpu").policy.action_net.weight
    after = PPO.load(tmp_path / "resumed" / "model.zip", device="cpu").policy.action_net.weight
    assert not torch.allclose(before, after)
    with open(tmp_path / "resumed" / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    assert int(rows[-1]["time/total_timesteps"]) == 2048 + 1024
    assert all(float(r["train/actor_trainable"]) == 1.0 for r in rows if r["train/actor_trainable"])
    assert any(r["train/bc_anchor_mse"] for r in rows)


def _first_layer_and_action(model_zip, vecnormalize_pkl, obs):
    """(actor first-layer pre-activation (B, H) at raw `obs`, deterministic raw action (B, 8))."""
    import torch
    from stable_baselines3 import PPO

    model = PPO.load(str(model_zip), device="cpu")
    with open(vecnormalize_pkl, "rb") as f:
        norm = pickle.load(f)
    x = torch.as_tensor(norm.normalize_obs(obs), dtype=torch.float32)
    with torch.no_grad():
        pre = model.policy.mlp_extractor.policy_net[0](x).numpy()
    action, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
    return pre, action


def test_the_export_command_says_what_the_file_holds_and_keeps_an_existing_file(trained, tmp_path, capsys):
    from snaketrack.train.export import main as export_main

    out = tmp_path / "policy.onnx"
    assert export_main([str(trained / "model.zip"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed
    assert "interface  paper (a98a7788d53a0970), 49 inputs: joint_pos 8 (rad), joint_vel 8 (rad/s)" in printed
    assert (
        "output     actions: 8 joint targets (rad), raw action clipped to [-1.5, 1.5] x 1.0472 rad" in printed
    )
    assert "normalizer" in printed and "inside the graph" in printed
    before = out.read_bytes()
    assert export_main([str(trained / "model.zip"), "--out", str(out)]) == 2
    assert "exists; pass --overwrite to replace it" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert export_main([str(trained / "model.zip"), "--out", str(out), "--overwrite"]) == 0
    assert export_main([str(trained / "model.zip"), "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
