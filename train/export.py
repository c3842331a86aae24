"""``snaketrack export``: write a trained checkpoint as one ONNX file that is the complete policy.

Inside the graph: the observation normalization with the run's VecNormalize statistics, the deterministic
action (the Gaussian's mean), clipping to the action range, scaling to joint radians, and the interface's
deadband where it has one. Input ``obs`` (batch x the interface's observation count: 49 for the paper's,
58 for the speed-loop one), output ``actions`` (batch x 8 joint targets, rad). The metadata
(:mod:`snaketrack.policy_file`) carries the interface and its hash, the env id, the control period, the
action mapping, the training config, the steps trained and the code version; ``snaketrack deploy`` refuses
a file whose interface it does not speak.

Usage::

    snaketrack export runs/ppo/model.zip --out policies/ppo.onnx
    snaketrack export runs/ppo/best/model.zip --out policies/ppo.onnx --overwrite

Exit codes: 0 written; 2 a missing or mismatched checkpoint, or an --out that exists without --overwrite.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from snaketrack.interface import INTERFACES, PAPER_INTERFACE, SUPPORTED_INTERFACES, PolicyInterface
from snaketrack.policy_file import (
    INPUT_NAME,
    OUTPUT_NAME,
    PolicyInterfaceMismatch,
    attach_metadata,
    policy_metadata,
)
from snaketrack.usage import wrapped_help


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


def policy_module(model, vecnormalize, interface: PolicyInterface = PAPER_INTERFACE):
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
    # a behaviour-cloned run also records how it was cloned (demonstration samples, teacher, noise)
    train_config = dict(run_config.get("train", {}))
    if "pretrain" in run_config:
        train_config["pretrain"] = run_config["pretrain"]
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
    overwrite: bool = False
    """Replace --out if it exists (without it, an existing file is refused and left as it is)."""


def describe(path: Path) -> str:
    """What an exported file holds, for the terminal: its interface, inputs, outputs and action range."""
    from snaketrack.policy_file import load_policy_metadata, supported_interface

    I = supported_interface(load_policy_metadata(path))  # noqa: E741 - the interface, as elsewhere
    inputs = ", ".join(f"{f.name} {f.size} ({f.unit})" for f in I.fields)
    names = {v: k for k, v in INTERFACES.items()}
    deadband = f", deadband {I.wave_deadband_rad} rad" if I.wave_deadband_rad else ""
    return (
        f"wrote {path}\n"
        f"  interface  {names.get(I, '?')} ({I.hash}), {I.obs_size} inputs: {inputs}\n"
        f"  output     actions: {I.num_joints} joint targets (rad), raw action clipped to "
        f"[{I.action_low}, {I.action_high}] x {I.action_scale:.4f} rad{deadband}\n"
        f"  normalizer the run's VecNormalize mean and std, inside the graph (no .pkl needed beside it)\n"
        f"  run it     snaketrack deploy --bus sim --policy {path}"
    )


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``snaketrack export``: 0 written, 2 refused."""
    try:
        args = tyro.cli(ExportArgs, args=argv, description=wrapped_help(__doc__), prog="snaketrack export")
    except SystemExit as exc:
        return int(exc.code or 0)
    out = Path(args.out)
    if out.is_dir():
        print(
            f"snaketrack export: --out {out} is a folder; give a file name ending in .onnx", file=sys.stderr
        )
        return 2
    if out.exists() and not args.overwrite:
        print(f"snaketrack export: {out} exists; pass --overwrite to replace it, or another --out",
              file=sys.stderr)  # fmt: skip
        return 2
    try:
        path = export_onnx(args.checkpoint, args.out)
    except (FileNotFoundError, PolicyInterfaceMismatch) as err:
        print(f"snaketrack export: {err}", file=sys.stderr)
        return 2
    print(describe(path))
    return 0
