"""Probe: PPO from scratch, no demonstrations, no teacher, acting through the gait equation.

The policy does not output 8 joint targets. It outputs two numbers a step, the serpentine wave's amplitude
and its steering bias, and the gait equation (the paper's alpha(m, t) = envelope(m) A sin(phi - lambda m) + C)
turns them into the 8 joint targets, with a phase phi that advances at a fixed frequency. It observes the
paper's 49 inputs, sin and cos of the phase, and its own previous action (53). Nothing hand-tuned for
tracking enters: no speed loop, no steering gains, no clone.

    .venv/bin/python lab/gait_ppo_probe.py --run-dir runs/gait_probe --steps 500000 --seed 1

Prints and writes (RUN_DIR/curve.jsonl) the deterministic policy's tracking figures on validation random
tracks 2001-2003 (constant pace 0.3 m/s) every --eval-every steps: mean distance, |d - 4 m|, std, time in
view, ATE. It does not export a policy file; a product version needs the gait generator inside the ONNX
graph (or its phase as runner state in snaketrack.interface).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np

from snaketrack.controller import PACED_GAIT_PARAMS, serpentine_wave
from snaketrack.interface import PAPER_INTERFACE

OMEGA = 4.268
"""The wave's fixed temporal frequency (rad/s), the paced gait's."""
SPATIAL_FREQ = 0.55
"""Phase lag between neighbouring joints (rad)."""
AMPLITUDE_MAX = 0.7
"""Amplitude (rad) at action +1; action -1 is a still body."""
BIAS_MAX = 0.5
"""Steering bias (rad) at action +-1."""


class GaitAction(gym.Wrapper):
    """The env driven through the gait equation: action (2,) in [-1, 1] -> (amplitude, bias) -> 8 joint
    targets; observation the env's 49 plus sin/cos of the phase and the previous action (53)."""

    def __init__(self, env: gym.Env, amplitude_rate: float = 0.0, row_average_s: float = 0.0):
        super().__init__(env)
        self._rate = amplitude_rate
        self._row_alpha = 1.0 - math.exp(-PAPER_INTERFACE.control_period_s / row_average_s) if row_average_s > 0 else 0.0
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        n = env.observation_space.shape[0] + 4 + (PAPER_INTERFACE.camera.width if row_average_s > 0 else 0)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self._params = replace(PACED_GAIT_PARAMS, spatial_freq=SPATIAL_FREQ)
        self._dt = PAPER_INTERFACE.control_period_s

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        extra = np.array([math.sin(self._phase), math.cos(self._phase), *self._previous], np.float32)
        parts = [obs.astype(np.float32), extra]
        if self._row_alpha > 0:  # an exponential average of the row: the coverage's noise averaged out
            row = obs[PAPER_INTERFACE.obs_slice("target_row")]
            self._row_avg = row.copy() if self._row_avg is None else self._row_avg + self._row_alpha * (row - self._row_avg)
            parts.append(self._row_avg.astype(np.float32))
        return np.concatenate(parts)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._phase = 0.0
        self._previous = np.array([-1.0, 0.0], np.float32)
        self._amp = -1.0
        self._row_avg = None
        return self._obs(obs), info

    def joint_targets(self, action: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
        if self._rate > 0:  # action 0 is the amplitude's rate of change: an integrator in the action
            self._amp = float(np.clip(self._amp + 2.0 * self._rate * self._dt * a[0], -1.0, 1.0))
            a = np.array([self._amp, a[1]])
        amplitude = AMPLITUDE_MAX * (a[0] + 1.0) / 2.0
        wave = serpentine_wave(self._params, self._phase, PAPER_INTERFACE.num_joints, amplitude)
        lim = PAPER_INTERFACE.joint_limit_rad
        return np.clip(wave + BIAS_MAX * a[1], -lim, lim)

    def step(self, action):
        targets = self.joint_targets(action)
        raw = PAPER_INTERFACE.joint_targets_to_action(targets).astype(np.float32)
        obs, reward, terminated, truncated, info = self.env.step(raw)
        self._phase = (self._phase + OMEGA * self._dt) % (2 * math.pi)
        self._previous = np.clip(np.asarray(action, np.float32), -1.0, 1.0)
        if self._rate > 0:
            self._previous[0] = self._amp
        return self._obs(obs), reward, terminated, truncated, info


def make_env(seed: int, rank: int, keep: float, bearing: float, randomize: bool, rate: float = 0.0,
             row_average_s: float = 0.0):
    def thunk():
        import multiprocessing
        import signal

        from stable_baselines3.common.monitor import Monitor

        from snaketrack.sim.tracks import PaceRule
        from snaketrack.train.env import EnvConfig, RewardConfig, SnakeTrackingEnv
        from snaketrack.train.randomization import DomainRandomization

        if multiprocessing.parent_process() is not None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        cfg = EnvConfig(
            track="random", track_seed=None, pace=PaceRule(mode="constant"), max_steps=600,
            randomization=DomainRandomization(target_speed=(0.0, 0.45), pace_segment_s=(4.0, 12.0),
                                              stop_share=0.2) if randomize else None,
            reward=RewardConfig(keep_weight=keep, bearing_weight=bearing), head_speed="kinematic",
        )  # fmt: skip
        env = Monitor(GaitAction(SnakeTrackingEnv(cfg), rate, row_average_s))
        env.reset(seed=seed + 1000 * rank)
        return env

    return thunk


def evaluate(model, norm, seeds=(2001, 2002, 2003), steps=1200, rate: float = 0.0, row_average_s: float = 0.0) -> dict:
    """The deterministic policy on validation random tracks at constant pace 0.3 m/s."""
    from snaketrack.metrics import ate
    from snaketrack.sim.tracks import PaceRule
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    runs = []
    for seed in seeds:
        env = GaitAction(SnakeTrackingEnv(EnvConfig(track="random", track_seed=seed, max_steps=steps,
                                                    pace=PaceRule(mode="constant"), head_speed="kinematic")), rate, row_average_s)  # fmt: skip
        obs, _ = env.reset(seed=seed)
        d, b, v = [], [], []
        while True:
            action, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            d.append(info["distance"])
            b.append(info["bearing_error"])
            v.append(info["target_visible"])
            if term or trunc:
                break
        d, b = np.array(d), np.array(b)
        after = d[300:] if len(d) > 300 else d
        runs.append({"seed": seed, "run_steps": len(d), "mean_m": float(after.mean()), "std_m": float(after.std()),
                     "abs_error_m": float(np.abs(d - 4.0).mean()), "in_view": float(np.mean(v)),
                     "ate": float(ate(d, b))})  # fmt: skip
    keys = ("run_steps", "mean_m", "std_m", "abs_error_m", "in_view", "ate")
    return {"runs": runs, "mean": {k: float(np.mean([r[k] for r in runs])) for k in keys}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run-dir", default="runs/gait_probe")
    ap.add_argument("--steps", type=int, default=500_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--gamma", type=float, default=0.999)
    ap.add_argument("--gae-lambda", type=float, default=0.98)
    ap.add_argument("--keep", type=float, default=0.1, help="weight of the distance-keeping term")
    ap.add_argument("--bearing", type=float, default=0.05, help="weight of the bearing term")
    ap.add_argument("--n-envs", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--eval-every", type=int, default=50_000)
    ap.add_argument("--no-randomize", action="store_true")
    ap.add_argument("--amplitude-rate", type=float, default=0.0,
                    help="> 0: action 0 changes the amplitude at up to this share of its range per second")
    ap.add_argument("--row-average-s", type=float, default=0.0,
                    help="> 0: also observe an exponential average of the row with this time constant (s)")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from snaketrack.train.vec_env import GroupedSubprocVecEnv

    torch.set_num_threads(1)
    run_dir = Path(args.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "args.json").write_text(json.dumps(vars(args), indent=1))
    thunks = [make_env(args.seed, i, args.keep, args.bearing, not args.no_randomize, args.amplitude_rate, args.row_average_s) for i in range(args.n_envs)]
    venv = VecNormalize(GroupedSubprocVecEnv(thunks, args.workers, start_method="forkserver"),
                        gamma=args.gamma, clip_obs=10.0)  # fmt: skip
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=256, n_epochs=5, learning_rate=3e-4,
                gamma=args.gamma, gae_lambda=args.gae_lambda, clip_range=0.2, ent_coef=0.0, seed=args.seed,
                device="cpu", verbose=0,
                policy_kwargs=dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-0.5,
                                   activation_fn=torch.nn.Tanh))  # fmt: skip
    curve = run_dir / "curve.jsonl"
    t0 = time.monotonic()

    class Eval(BaseCallback):
        def _init_callback(self):
            self._next = 0

        def _on_step(self):
            if self.num_timesteps >= self._next:
                self._next = self.num_timesteps + args.eval_every
                fig = evaluate(self.model, venv, rate=args.amplitude_rate, row_average_s=args.row_average_s)
                rec = {"steps": int(self.num_timesteps), "wall_s": round(time.monotonic() - t0, 1), **fig["mean"]}
                with open(curve, "a") as f:
                    f.write(json.dumps(rec) + "\n")
                m = fig["mean"]
                print(f"step {rec['steps']:>8,}  {rec['wall_s']:7.0f} s  mean {m['mean_m']:.2f} m  std "
                      f"{m['std_m']:.2f}  |d-4| {m['abs_error_m']:.2f}  in view {m['in_view']:.0%}  "
                      f"ATE {m['ate']:.4f}", flush=True)  # fmt: skip
                self.model.save(run_dir / f"model_{self.num_timesteps}.zip")
                venv.save(str(run_dir / f"vecnormalize_{self.num_timesteps}.pkl"))
            return True

    model.learn(total_timesteps=args.steps, callback=Eval())
    model.save(run_dir / "model.zip")
    venv.save(str(run_dir / "vecnormalize.pkl"))
    print(f"done: {args.steps:,} steps in {time.monotonic() - t0:.0f} s")
    venv.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
