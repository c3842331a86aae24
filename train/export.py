"""``snaketrack export``: write a trained checkpoint as one ONNX file that is the complete policy.

Inside the graph: the observation normalization with the run's VecNormalize statistics, the deterministic
action (the Gaussian's mean), clipping to the action range, scaling to joint radians, and the interface's
deadband where it has one; for the gait interface, the gait generator instead of the scaling. Input ``obs``
(batch x the interface's observation count: 49 for the paper's, 58 for the speed-loop one, 85 for the gait
one), output ``actions`` (batch x 8 joint targets, rad); the gait interface's graph also outputs
``gait_command`` (batch x 2, the gait's new level and bias), which the runner feeds back. The metadata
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
    GAIT_OUTPUT_NAME,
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


def gait_module(interface: PolicyInterface):
    """A torch module (obs (B, 85), mean action (B, 2)) -> (joint targets (B, 8) rad, level and bias (B, 2)):
    :meth:`snaketrack.interface.GaitGenerator.command` and ``joint_targets`` on the observation's phase
    (sin, cos) and previous level, as :class:`snaketrack.interface.GaitRunner` runs them in the env."""
    import torch

    g, n = interface.gait, interface.num_joints

    class Gait(torch.nn.Module):
        def __init__(self):
            super().__init__()
            m = np.arange(n)
            # sin(phi - lambda m) = sin(phi) cos(lambda m) - cos(phi) sin(lambda m)
            self.register_buffer("envelope", torch.as_tensor(g.envelope(n), dtype=torch.float32))
            self.register_buffer("cos_lag", torch.as_tensor(np.cos(g.spatial_freq * m), dtype=torch.float32))
            self.register_buffer("sin_lag", torch.as_tensor(np.sin(g.spatial_freq * m), dtype=torch.float32))
            phase, command = interface.obs_slice("gait_phase"), interface.obs_slice("gait_command")
            self.sin_at, self.cos_at, self.level_at = phase.start, phase.start + 1, command.start
            self.step = 2.0 * (g.amplitude_rate or g.integral_rate) * interface.control_period_s
            self.integral_part = g.integral_rate > 0
            self.limit = interface.joint_limit_rad

        def forward(self, obs, mean_action):
            u = torch.clamp(mean_action, -1.0, 1.0)
            if self.step > 0:  # the level state integrates the action
                state = torch.clamp(
                    obs[:, self.level_at : self.level_at + 1] + self.step * u[:, 0:1], -1.0, 1.0
                )
            else:
                state = u[:, 0:1]
            # with an integral part the level is that part plus the action; otherwise the state itself
            level = torch.clamp(state + u[:, 0:1], -1.0, 1.0) if self.integral_part else state
            bias = u[:, 1:2]
            amplitude = g.amplitude_max * (level + 1.0) / 2.0
            s, c = obs[:, self.sin_at : self.sin_at + 1], obs[:, self.cos_at : self.cos_at + 1]
            wave = self.envelope * amplitude * (s * self.cos_lag - c * self.sin_lag)
            targets = torch.clamp(wave + g.bias_max * bias, -self.limit, self.limit)
            return targets, torch.cat([state, bias], dim=-1)

    return Gait()


def policy_module(model, vecnormalize, interface: PolicyInterface = PAPER_INTERFACE):
    """A torch module obs (B, obs_size) -> joint targets (B, 8) in rad: normalize, mean action, clip, scale
    (a gait interface's: also the gait's level and bias (B, 2), :func:`gait_module`)."""
    import torch

    class CompletePolicy(torch.nn.Module):
        def __init__(self):
            super().__init__()
            policy = model.policy
            self.features = policy.mlp_extractor.policy_net
            self.action_net = policy.action_net
            rms, n = vecnormalize.obs_rms, interface.obs_size
            # a privileged critic's inputs follow the interface's; the actor, all that is exported, reads
            # only the interface's, and of those its actor_fields (snaketrack.train.privileged_critic)
            self.register_buffer("mean", torch.as_tensor(rms.mean[:n], dtype=torch.float32))
            self.register_buffer(
                "inv_std", torch.as_tensor(normalization_inv_std(vecnormalize)[:n], dtype=torch.float32)
            )
            self.clip_obs = float(vecnormalize.clip_obs)
            self.low, self.high, self.scale = (
                interface.action_low,
                interface.action_high,
                interface.action_scale,
            )
            self.deadband = interface.wave_deadband_rad
            # an interface whose actor reads some of its fields (actor_fields): their indices
            index = interface.actor_index
            self.register_buffer(
                "actor_index", None if index is None else torch.as_tensor(index, dtype=torch.long)
            )
            self.gait = gait_module(interface) if interface.gait is not None else None

        def forward(self, obs):
            x = torch.clamp((obs - self.mean) * self.inv_std, -self.clip_obs, self.clip_obs)
            if self.actor_index is not None:
                x = x.index_select(1, self.actor_index)
            mean_action = self.action_net(self.features(x))
            if self.gait is not None:
                return self.gait(obs, mean_action)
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
    from snaketrack.train.privileged_critic import critic_inputs_of

    model = PPO.load(str(checkpoint), device="cpu")
    n_obs = model.observation_space.shape[0] - critic_inputs_of(model)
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
    outputs = [OUTPUT_NAME] + ([GAIT_OUTPUT_NAME] if interface.gait is not None else [])
    torch.onnx.export(
        module, (dummy,), str(out), input_names=[INPUT_NAME], output_names=outputs,
        dynamic_axes={name: {0: "batch"} for name in [INPUT_NAME, *outputs]}, opset_version=17, dynamo=False,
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
    mapping = (
        f"raw action clipped to [{I.action_low}, {I.action_high}] x {I.action_scale:.4f} rad{deadband}"
        if I.gait is None
        else f"the gait generator driven by 2 actions (level rate, bias); also outputs {GAIT_OUTPUT_NAME} (2)"
    )
    return (
        f"wrote {path}\n"
        f"  interface  {names.get(I, '?')} ({I.hash}), {I.obs_size} inputs: {inputs}\n"
        f"  output     actions: {I.num_joints} joint targets (rad), {mapping}\n"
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
