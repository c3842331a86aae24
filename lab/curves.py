"""Learning curves of tracking measures, set against the random policy's (docs/reference.md section 10).

A return proves little on this task: a near-motionless random policy can score the paper's ~2.4. So the
figure shows, per training run, the episode return, the episode length as a share of the run's episode
limit (time with the target in view), the mean |d - 4 m| over each episode, and that of the deterministic
policy (what export ships) on a fixed track at constant pace, next to the same measures for a random
policy (Gaussian actions, std 0.2 raw units, the runs' initial exploration) in the first run's training
env (its pace, episode limit and reward terms, from its config.json).

Usage::

    python -m snaketrack.train.curves runs/ppo_plain runs/ppo_bc --out reports/policy/training_curves.png
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from snaketrack.task import TASK
from snaketrack.train.run_folder import CONFIG_NAME
from snaketrack.train.train_config import TrainConfig


def random_policy_measures(
    episodes: int = 6, std: float = 0.2, seed: int = 0, config: TrainConfig | None = None
) -> dict[str, float]:
    """Mean return, episode steps and mean |d - 4| of Gaussian random actions in the training env of
    ``config`` (default: ``snaketrack train``'s defaults): its pace, episode limit and reward terms."""
    from snaketrack.train.env import SnakeTrackingEnv
    from snaketrack.train.train_config import env_config

    env = SnakeTrackingEnv(env_config(config or TrainConfig()))
    rng = np.random.default_rng(seed)
    returns, lengths, errors = [], [], []
    for ep in range(episodes):
        env.reset(seed=seed + ep)
        total, err, n = 0.0, [], 0
        while True:
            _, r, term, trunc, info = env.step(np.clip(rng.normal(0, std, 8), -1.5, 1.5).astype(np.float32))
            total += r
            err.append(abs(info["distance"] - TASK.desired_distance_m))
            n += 1
            if term or trunc:
                break
        returns.append(total)
        lengths.append(n)
        errors.append(float(np.mean(err)))
    return {
        "return": float(np.mean(returns)),
        "episode_steps": float(np.mean(lengths)),
        "distance_error_m": float(np.mean(errors)),
    }


def smooth(values: np.ndarray, window: int = 10) -> np.ndarray:
    """Trailing mean over `window` points, ignoring NaNs."""
    out = np.full(len(values), np.nan)
    for i in range(len(values)):
        chunk = values[max(0, i - window + 1) : i + 1]
        chunk = chunk[np.isfinite(chunk)]
        if len(chunk):
            out[i] = chunk.mean()
    return out


def run_train_config(run_dir: Path) -> TrainConfig:
    """The config a run trained with (the ``train`` table of its config.json; the defaults for what it does
    not record, or for a folder without one)."""
    path = run_dir / CONFIG_NAME
    if not path.is_file():
        return TrainConfig()
    saved = json.loads(path.read_text())["train"]
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    recorded = {k: tuple(v) if isinstance(v, list) else v for k, v in saved.items() if k in known}
    return dataclasses.replace(TrainConfig(), **recorded)


@dataclass(frozen=True)
class CurvesArgs:
    """Plot learning curves of training runs."""

    runs: tyro.conf.Positional[tuple[str, ...]]
    """Run folders made by `snaketrack train` (each with progress.csv)."""
    out: str = "reports/policy/training_curves.png"
    random_episodes: int = 6
    """Episodes of the random policy to measure (0: leave it out)."""


def main(argv: list[str] | None = None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    args = tyro.cli(CurvesArgs, args=argv, description=__doc__)
    panels = [
        ("rollout/ep_rew_mean", "return", "episode return"),
        ("rollout/ep_len_mean", "episode_share", "episode length / limit\n(target in view)"),
        ("tracking/mean_distance_error_m", "distance_error_m", "mean |d - 4 m| per episode (m)"),
        ("eval_deterministic/mean_distance_error_m", None, "deterministic policy:\nmean |d - 4 m| (m)"),
    ]
    world = run_train_config(Path(args.runs[0]))  # the random policy in the (first) run's own world
    rnd = random_policy_measures(args.random_episodes, config=world) if args.random_episodes else None
    if rnd is not None:
        rnd["episode_share"] = rnd["episode_steps"] / world.max_episode_steps
    fig, axes = plt.subplots(len(panels), 1, figsize=(12, 12), sharex=True)
    for index, run in enumerate(args.runs):
        colour = plt.cm.tab20(index % 20) if len(args.runs) > 10 else f"C{index}"  # one colour per run
        style = "-" if index < 20 else "--"  # past 20 runs the colours repeat: dashed
        df = pd.read_csv(Path(run) / "progress.csv")
        limit = run_train_config(Path(run)).max_episode_steps
        steps = df["time/total_timesteps"].to_numpy() / 1e6
        for ax, (col, _, _) in zip(axes, panels, strict=True):
            if col in df:
                values = df[col].to_numpy(dtype=float)
                if col == "rollout/ep_len_mean":
                    values = values / limit
                keep = np.isfinite(values)  # the deterministic evaluation is logged every few updates
                ax.plot(
                    steps[keep],
                    smooth(values[keep], 10 if keep.all() else 1),
                    color=colour,
                    linestyle=style,
                    label=Path(run).name,
                )
    for ax, (_, key, label) in zip(axes, panels, strict=True):
        if rnd is not None and key is not None:
            ax.axhline(rnd[key], color="grey", linestyle="--", label="random policy (std 0.2)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    # one legend for all panels, beside them, so that many runs do not cover the curves
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center right", fontsize=8)
    axes[-1].set_xlabel("environment steps (millions)")
    fig.suptitle(
        "Training on random tracks, domain randomization on (10-update trailing mean)\n"
        "returns include each run's own reward terms: compare tracking measures, not returns"
    )
    fig.tight_layout(rect=(0, 0, 0.82, 1))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    if rnd is not None:
        out.with_suffix(".random_policy.json").write_text(json.dumps(rnd, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
