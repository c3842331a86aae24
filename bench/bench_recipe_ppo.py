"""Training throughput of the recipes' PPO stages, side by side in one run (compare the ratio).

- ``anchored``: the default recipe's anchored stage, today's layout: the speed-loop interface (58 inputs,
  8 joint targets), 16 envs over 2 workers, 2,048 steps a rollout, 5 epochs, and after every update the
  behaviour-cloning anchor's 20 Adam steps of 512 demonstrations (a 150,000-sample file of the right shape;
  its content does not change the cost);
- ``learned``: the learned recipe's stage: the gait interface (85 inputs, 2 actions through the gait
  generator), the same envs, rollout and epochs, no anchor.

Each runs the product's ``snaketrack.train.ppo.train`` on the stage's own config (evaluation and checkpoints
pushed past the end, so that only collection and updates are timed), alternating A B A B. It prints env
steps per second of each run, the medians and their ratio, the goal being the learned stage at 1.5x or more.

    python bench/bench_recipe_ppo.py [--steps 16384] [--rounds 2]
"""

from __future__ import annotations

import argparse
import io
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def stage_config(which: str, run_dir: Path, steps: int):
    """The TrainConfig of `which` stage ("anchored" or "learned"), `steps` long, in `run_dir`."""
    import numpy as np

    from snaketrack.interface import INTERFACES
    from snaketrack.train.recipe_config import RECIPES
    from snaketrack.train.recipe_learn import train_config

    if which == "learned":
        recipe = RECIPES["learned"]
        stage, extra = recipe.learned, {}
    else:
        recipe = RECIPES["default"]
        interface = INTERFACES[recipe.task.interface]
        demos = run_dir.parent / "demonstrations.npz"
        if not demos.is_file():
            rng = np.random.default_rng(0)
            np.savez(demos, obs=rng.normal(size=(150_000, interface.obs_size)).astype(np.float32),
                     actions=rng.normal(size=(150_000, interface.num_joints)).astype(np.float32))  # fmt: skip
        stage, extra = replace(recipe.anchored, critic_warmup_steps=0), {"bc_demonstrations": str(demos)}
    never = 10 * steps
    stage = replace(stage, steps=steps, eval_every=never, checkpoint_every=never)
    return train_config(recipe, stage, run_dir, seed=1, **extra)


def measure(which: str, steps: int, tmp: Path, k: int) -> float:
    """Env steps per second of one `steps`-step run of `which` stage (worker start-up included)."""
    from snaketrack.train.ppo import train

    cfg = stage_config(which, tmp / f"{which}_{k}", steps)
    t0 = time.perf_counter()
    train(cfg, progress_stream=io.StringIO())
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=16_384, help="env steps per run (8 rollouts of 2,048)")
    p.add_argument("--rounds", type=int, default=2, help="runs of each stage, alternating")
    args = p.parse_args()
    rates: dict[str, list[float]] = {"anchored": [], "learned": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.rounds):
            for which in rates:
                rate = measure(which, args.steps, Path(tmp), k)
                rates[which].append(rate)
                print(f"round {k + 1}  {which:<9} {rate:6.0f} env steps/s", flush=True)
    a, b = (statistics.median(rates[w]) for w in ("anchored", "learned"))
    print(f"\nmedian: anchored (today's layout) {a:.0f} steps/s, learned {b:.0f} steps/s")
    print(f"learned / anchored: {b / a:.2f}x (goal >= 1.5x)")


if __name__ == "__main__":
    main()
