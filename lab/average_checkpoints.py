"""Average the weights of several checkpoints of one run (stochastic weight averaging, Izmailov et al. 2018).

A PPO run with a small constant learning rate wanders around a good region: in `runs/ft_long2` the
validation ATE of consecutive 100k checkpoints spread from 0.0142 to 0.0248. The mean of their weights
usually sits nearer the middle of that region than any one checkpoint does.

Each checkpoint normalizes the observations with its own running statistics, so its first layer is
averaged in raw-observation units: ``W (obs - mu) / sigma + b`` is ``W' obs + b'`` with ``W' = W / sigma``
and ``b' = b - W' mu``. The mean ``W'``, ``b'`` are then put back into the last checkpoint's
normalization, which the averaged model keeps. (VecNormalize's clip at +-10 sigma, which this ignores,
binds on almost no observation.) The other layers are averaged as they are.

    python -m snaketrack.train.average_checkpoints runs/ft_long2/checkpoints/ppo_3001536_steps.zip \\
        runs/ft_long2/checkpoints/ppo_3101536_steps.zip --out-dir runs/ft_long2_avg

writes ``model.zip``, ``vecnormalize.pkl`` and ``config.json`` (the run's, with the sources recorded
under ``average``), which ``snaketrack export`` reads like any run folder.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

FIRST_LAYERS = ("mlp_extractor.policy_net.0", "mlp_extractor.value_net.0")
"""The layers that read the normalized observation (the actor's and the critic's)."""


def fold_normalization(weight, bias, mean, inv_std):
    """(W', b') with W' x + b' == W ((x - mean) * inv_std) + b. weight (H, N), bias (H,), mean/inv_std (N,)."""
    folded = weight * inv_std[None, :]
    return folded, bias - folded @ mean


def unfold_normalization(folded, folded_bias, mean, inv_std):
    """Inverse of `fold_normalization`: the (W, b) that read ((x - mean) * inv_std)."""
    weight = folded / inv_std[None, :]
    return weight, folded_bias + folded @ mean


def average_checkpoints(checkpoints: list[Path]):
    """(PPO model, path of the VecNormalize .pkl it reads with): the model's weights are the mean of
    `checkpoints`' (all from one run); the normalization is the last checkpoint's."""
    import torch

    from snaketrack.train.export import load_checkpoint, normalization_inv_std
    from snaketrack.train.run_folder import vecnormalize_beside

    if len(checkpoints) < 2:
        raise ValueError("averaging needs at least two checkpoints")
    loaded = [load_checkpoint(path) for path in checkpoints]
    models, norms = [m for m, _, _ in loaded], [n for _, n, _ in loaded]
    reference_norm, reference_path = norms[-1], vecnormalize_beside(checkpoints[-1])
    ref_mean = reference_norm.obs_rms.mean.astype(np.float64)
    ref_inv_std = normalization_inv_std(reference_norm)
    states = [{k: v.double().numpy() for k, v in m.policy.state_dict().items()} for m in models]
    averaged = {}
    for key in states[0]:
        layer = key.rsplit(".", 1)[0]
        if layer in FIRST_LAYERS:
            continue
        averaged[key] = np.mean([s[key] for s in states], axis=0)
    for layer in FIRST_LAYERS:
        folded = [
            fold_normalization(
                s[f"{layer}.weight"],
                s[f"{layer}.bias"],
                n.obs_rms.mean.astype(np.float64),
                normalization_inv_std(n),
            )
            for s, n in zip(states, norms, strict=True)
        ]
        weight, bias = unfold_normalization(
            np.mean([w for w, _ in folded], axis=0),
            np.mean([b for _, b in folded], axis=0),
            ref_mean,
            ref_inv_std,
        )
        averaged[f"{layer}.weight"], averaged[f"{layer}.bias"] = weight, bias
    model = models[-1]
    template = model.policy.state_dict()
    model.policy.load_state_dict(
        {k: torch.as_tensor(v, dtype=template[k].dtype) for k, v in averaged.items()}
    )
    return model, reference_path


@dataclass(frozen=True)
class AverageArgs:
    """Average checkpoints of one run into a new run folder."""

    checkpoints: tyro.conf.Positional[tuple[Path, ...]]
    """Checkpoint .zips of one run (each with its vecnormalize .pkl); the last one's normalization is kept."""
    out_dir: Path = Path("runs/averaged")
    """Folder for model.zip, vecnormalize.pkl and config.json."""


def main(argv: list[str] | None = None) -> int:
    from snaketrack.policy_file import PolicyInterfaceMismatch
    from snaketrack.train.export import run_config_for

    args = tyro.cli(AverageArgs, args=argv, description=__doc__)
    try:
        run_config = run_config_for(args.checkpoints[-1])
        model, normalization = average_checkpoints(list(args.checkpoints))
    except (FileNotFoundError, ValueError, PolicyInterfaceMismatch) as err:
        print(f"average_checkpoints: {err}")
        return 2
    args.out_dir.mkdir(parents=True, exist_ok=True)
    model.save(args.out_dir / "model.zip")
    shutil.copyfile(normalization, args.out_dir / "vecnormalize.pkl")
    run_config["average"] = {"checkpoints": [str(p) for p in args.checkpoints]}
    (args.out_dir / "config.json").write_text(json.dumps(run_config, indent=2))
    print(f"averaged {len(args.checkpoints)} checkpoints into {args.out_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
