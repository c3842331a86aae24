"""PPO throughput on this machine, the vector-env layouts side by side in one run (compare the ratios).

Every layout trains the same PPO update (the recipe's: 2,048 steps per rollout, 5 epochs of 256-sample
minibatches, 128-128 MLP, torch on one thread), so only the collection differs:

- ``subproc x2``: two envs, each in its own subprocess (``snaketrack train --n-envs 2``, the old default);
- ``subproc x4``, ``x8``: more envs than cores, one per subprocess;
- ``dummy x1``, ``x8``: the envs in the main process, stepped in turn (no inter-process traffic at all);
- ``grouped x8/2``, ``x16/2``: 8 or 16 envs over 2 worker processes, each stepping its group in turn
  (``snaketrack.train.vec_env.GroupedSubprocVecEnv``, what ``snaketrack train --workers`` uses).

For each it prints steps/s over the whole ``learn`` call, and the share of the time spent collecting
rollouts (the rest is the gradient update).

    python bench/bench_ppo.py [--steps 16384] [--layouts subproc:2 dummy:8 grouped:8:2 grouped:16:2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace

ROLLOUT = 2048
"""Steps per PPO update in every layout (the recipe's n_steps 1024 x 2 envs)."""


def measure(kind: str, n_envs: int, n_workers: int, steps: int) -> tuple[float, float]:
    """(steps/s, share of the time in rollouts) of one layout, over `steps` PPO steps after one warm-up
    rollout."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    from snaketrack.train.ppo import _make_env, new_ppo
    from snaketrack.train.train_config import TrainConfig, env_config
    from snaketrack.train.vec_env import GroupedSubprocVecEnv

    torch.set_num_threads(1)

    class Clock(BaseCallback):
        def __init__(self):
            super().__init__()
            self.rollout_s = 0.0
            self._t = 0.0

        def _on_rollout_start(self):
            self._t = time.perf_counter()

        def _on_rollout_end(self):
            self.rollout_s += time.perf_counter() - self._t

        def _on_step(self):
            return True

    with tempfile.TemporaryDirectory() as tmp:
        cfg = replace(TrainConfig(run_dir=tmp), n_envs=n_envs, n_steps=ROLLOUT // n_envs, n_epochs=5,
                      pace="constant", target_speed=(0.0, 0.45), head_speed="kinematic")  # fmt: skip
        thunks = [_make_env(env_config(cfg), i, cfg.seed) for i in range(n_envs)]
        if kind == "dummy":
            venv = DummyVecEnv(thunks)
        elif kind == "grouped":
            venv = GroupedSubprocVecEnv(thunks, n_workers)
        else:
            venv = SubprocVecEnv(thunks, start_method="forkserver")
        venv = VecNormalize(venv, gamma=cfg.gamma)
        model = new_ppo(cfg, venv)
        model.learn(ROLLOUT)  # warm-up: worker start, first allocations
        clock = Clock()
        t0 = time.perf_counter()
        model.learn(steps, callback=clock, reset_num_timesteps=False)
        wall = time.perf_counter() - t0
        venv.close()
    return steps / wall, clock.rollout_s / wall


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=8 * ROLLOUT)
    p.add_argument("--layouts", nargs="+", default=["subproc:2", "dummy:8", "grouped:8:2", "grouped:16:2"],
                   help="KIND:N_ENVS[:WORKERS] with KIND subproc, dummy or grouped")  # fmt: skip
    args = p.parse_args()
    rows = []
    for layout in args.layouts:
        kind, n, *w = layout.split(":")
        workers = int(w[0]) if w else int(n)
        rate, share = measure(kind, int(n), workers, args.steps)
        rows.append((layout, rate, share))
        name = f"{kind} x{n}" + (f"/{workers}" if kind == "grouped" else "")
        print(f"{name:<16} {rate:7.0f} steps/s   rollouts {100 * share:3.0f}% of the time", flush=True)
    base = rows[0][1]
    print()
    for layout, rate, _ in rows:
        print(f"{layout:<12} {rate / base:5.2f}x {rows[0][0]}")


if __name__ == "__main__":
    main()
