"""``snaketrack export``: a trained checkpoint to one ONNX file that is the complete policy.

Inside the graph (rsl_rl's pattern, with what SB3's export guide leaves out): observation normalization
with the run's VecNormalize statistics, the deterministic action (the Gaussian's mean), clipping to
[-1.5, 1.5] and scaling to joint radians. Input ``obs`` (batch x 49; 57 for a ``--previous-command``
run), output ``actions`` (batch x 8, rad).
The metadata (``snaketrack.policy_file``) carries the interface and its hash, the env id, the control
period, the action mapping, the training config, the steps trained, the code version and the date.

Usage::

    snaketrack export runs/default/model.zip --out snaketrack/policies/default.onnx
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from snaketrack.usage import plain_help
from snaketrack.interface import POLICY_INTERFACE, SUPPORTED_INTERFACES, PolicyInterface
from snaketrack.policy_file import (
    INPUT_NAME,
    OUTPUT_NAME,
    PolicyInterfaceMismatch,
    attach_metadata,
    policy_metadata,
)


def run_config_for(checkpoint: Path) -> dict:
    """The run's config.json: beside the checkpoint, or one folder up (checkpoints/)."""
    for folder in (checkpoint.parent, checkpoint.parent.parent):
        path = folder / "config.json"
        if path.is_file():
            return json.loads(path.read_text())
    raise FileNotFoundError(
        f"no config.json found beside {checkpoint} or in its parent folder; export needs the run folder that "
        "`snaketrack train` made"
    )


def check_run_interface(run_config: dict) -> PolicyInterface:
    """The supported policy interface the run was trained against; refuses any other."""
    theirs = run_config.get("interface_hash")
    interface = SUPPORTED_INTERFACES.get(theirs)
    if interface is None:
        raise PolicyInterfaceMismatch(
            f"the checkpoint was trained against policy interface {theirs}, this code speaks "
            f"{', '.join(SUPPORTED_INTERFACES)}; export it with the snaketrack version it was trained with, "
            "or retrain"
        )
    return interface


def normalization_inv_std(vecnormalize) -> np.ndarray:
    """1 / sigma (N,) of VecNormalize's observation statistics, as its normalize_obs divides by."""
    return 1.0 / np.sqrt(vecnormalize.obs_rms.var + vecnormalize.epsilon)


def policy_module(model, vecnormalize, interface: PolicyInterface = POLICY_INTERFACE):
    """A torch module obs (B, 49) -> joint targets (B, 8) in rad: normalize, mean action, clip, scale."""
    import torch

    class CompletePolicy(torch.nn.Module):
        def __init__(self):
            super().__init__()
            policy = model.policy
            self.features = policy.mlp_extractor.policy_net
            self.action_net = policy.action_net
            rms = vecnormalize.obs_rms
            self.register_buffer("mean", torch.as_tensor(rms.mean, dtype=torch.float32))
            self.register_buffer(
                "inv_std", torch.as_tensor(normalization_inv_std(vecnormalize), dtype=torch.float32)
            )
            self.clip_obs = float(vecnormalize.clip_obs)
            self.low, self.high, self.scale = (
                interface.action_low,
                interface.action_high,
                interface.action_scale,
            )
            self.deadband = interface.wave_deadband_rad

        def forward(self, obs):
            x = torch.clamp((obs - self.mean) * self.inv_std, -self.clip_obs, self.clip_obs)
            mean_action = self.action_net(self.features(x))
            targets = torch.clamp(mean_action, self.low, self.high) * self.scale
            if self.deadband > 0:  # as PolicyInterface.action_to_joint_targets does
                mean = targets.mean(dim=-1, keepdim=True)
                spread = torch.sqrt(((targets - mean) ** 2).mean(dim=-1, keepdim=True))
                targets = torch.where(spread < self.deadband, mean.expand_as(targets), targets)
            return targets

    return CompletePolicy().eval()


def load_checkpoint(checkpoint: Path):
    """(PPO model, VecNormalize stats, run config) for a checkpoint .zip."""
    import pickle

    from stable_baselines3 import PPO

    from snaketrack.train.run_folder import vecnormalize_beside

    if not checkpoint.is_file():
        raise FileNotFoundError(f"checkpoint {checkpoint} does not exist")
    run_config = run_config_for(checkpoint)
    interface = check_run_interface(run_config)
    model = PPO.load(str(checkpoint), device="cpu")
    n_obs = model.observation_space.shape[0]
    if n_obs != interface.obs_size:
        raise PolicyInterfaceMismatch(
            f"checkpoint takes {n_obs} observations, the interface has {interface.obs_size}"
        )
    with open(vecnormalize_beside(checkpoint), "rb") as f:
        vecnormalize = pickle.load(f)
    return model, vecnormalize, run_config


def export_onnx(checkpoint: str | Path, out: str | Path) -> Path:
    """Write the complete policy of `checkpoint` to `out` (.onnx), checked with onnx.checker."""
    import onnx
    import torch

    checkpoint, out = Path(checkpoint), Path(out)
    model, vecnormalize, run_config = load_checkpoint(checkpoint)
    interface = check_run_interface(run_config)
    module = policy_module(model, vecnormalize, interface)
    out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(1, interface.obs_size, dtype=torch.float32)
    torch.onnx.export(
        module, (dummy,), str(out), input_names=[INPUT_NAME], output_names=[OUTPUT_NAME],
        dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}}, opset_version=17, dynamo=False,
    )  # fmt: skip
    proto = onnx.load(str(out))
    # a behaviour-cloned run also records how it was cloned (demonstration samples, teacher, noise), and
    # an averaged one which checkpoints it averaged
    train_config = dict(run_config.get("train", {}))
    for extra in ("pretrain", "average"):
        if extra in run_config:
            train_config[extra] = run_config[extra]
    attach_metadata(proto, policy_metadata(interface, train_config, model.num_timesteps))
    onnx.checker.check_model(proto)
    onnx.save(proto, str(out))
    return out


@dataclass(frozen=True)
class ExportArgs:
    """Export a checkpoint to ONNX."""

    checkpoint: tyro.conf.Positional[str]
    """A model .zip from `snaketrack train` (its vecnormalize .pkl and the run's config.json beside it)."""
    out: str = "policy.onnx"
    """Where to write the ONNX file."""


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(ExportArgs, args=argv, description=plain_help(__doc__))
    try:
        path = export_onnx(args.checkpoint, args.out)
    except (FileNotFoundError, PolicyInterfaceMismatch) as err:
        print(f"snaketrack export: {err}")
        return 2
    print(f"wrote {path}")
    return 0
