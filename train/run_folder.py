"""A training run's folder: what is saved where, and how to find a checkpoint's normalization.

::

    runs/NAME/
      config.json            the TrainConfig (and the policy interface it was trained against)
      progress.csv           reward, episode length, tracking measures and losses per update
      checkpoints/           ppo_<steps>_steps.zip + ppo_vecnormalize_<steps>_steps.pkl
      model.zip, vecnormalize.pkl   the final policy and its observation normalization
      train.log              wall time and steps/s
"""

from __future__ import annotations

import json
from pathlib import Path

from snaketrack.interface import POLICY_INTERFACE


def write_run_config(run_dir: Path, train_config: dict) -> Path:
    """Write ``config.json``: the training config and the policy interface it trains against."""
    path = Path(run_dir) / "config.json"
    path.write_text(
        json.dumps(
            {
                "train": train_config,
                "interface": POLICY_INTERFACE.to_dict(),
                "interface_hash": POLICY_INTERFACE.hash,
            },
            indent=2,
        )
    )
    return path


def append_train_log(run_dir: Path, steps: int, wall_s: float, total_steps: int) -> None:
    """Add one line (JSON) with a training session's steps, wall time and rate to ``train.log``."""
    with open(Path(run_dir) / "train.log", "a") as f:
        record = {"steps": int(steps), "wall_s": round(wall_s, 1), "steps_per_s": round(steps / wall_s, 1),
                  "total_steps": int(total_steps)}  # fmt: skip
        f.write(json.dumps(record) + "\n")


def vecnormalize_beside(model_zip: Path) -> Path:
    """The VecNormalize stats saved with a model: ppo_vecnormalize_<N>_steps.pkl or vecnormalize.pkl."""
    name = model_zip.name
    candidates = [model_zip.with_name("vecnormalize.pkl")]
    if name.startswith("ppo_") and name.endswith("_steps.zip"):
        candidates.insert(
            0, model_zip.with_name(name.replace("ppo_", "ppo_vecnormalize_").replace(".zip", ".pkl"))
        )
    for c in candidates:
        if c.exists():
            return c
    raise FileNotFoundError(
        f"no observation normalization found beside {model_zip} (looked for {', '.join(c.name for c in candidates)}); "
        "a checkpoint needs its vecnormalize .pkl"
    )
