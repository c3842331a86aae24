"""Env speed, measured side by side in one run (this machine is noisy: compare the ratios).

Prints env steps/s with each camera source, the same physics as raw ``mj_step`` calls (the limit for
this model), the env's overhead over raw physics, the cost of cylinder vs sphere wheels, and Gymnasium's
Swimmer-v5 as a familiar yardstick. Single process, single thread.

    python bench/bench_env.py [--steps 3000]
"""

from __future__ import annotations

import argparse
import time

import snaketrack.sim  # noqa: F401 - chooses MuJoCo's OpenGL platform (EGL) before mujoco is imported

# isort: split
import gymnasium as gym
import mujoco
import numpy as np

import snaketrack.train  # noqa: F401 - registers SnakeTracking-v0
from snaketrack.hardware.robot_description import SnakeSpec
from snaketrack.sim.cameras import RayCastRowCamera
from snaketrack.sim.scene import build_model
from snaketrack.train.env import EnvConfig, SnakeTrackingEnv
from snaketrack.train.randomization import DomainRandomization


def env_rate(config: EnvConfig, steps: int) -> float:
    env = SnakeTrackingEnv(config)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, (steps, 8)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def raw_physics_rate(snake: SnakeSpec, steps: int) -> float:
    """Control steps/s of bare mj_step calls (4 substeps each) with the same gait-like controls."""
    model = build_model(snake)
    data = mujoco.MjData(model)
    t0 = time.perf_counter()
    for k in range(steps):
        data.ctrl[:] = 0.4 * np.sin(0.157 * k - 0.5 * np.arange(8))
        mujoco.mj_step(model, data, nstep=4)
    return steps / (time.perf_counter() - t0)


def raycast_rate(steps: int) -> float:
    model = build_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = RayCastRowCamera(model)
    t0 = time.perf_counter()
    for _ in range(steps):
        cam.frame(data)
    return steps / (time.perf_counter() - t0)


def swimmer_rate(steps: int) -> float:
    env = gym.make("Swimmer-v5")
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=3000)
    n = parser.parse_args().steps
    raw = raw_physics_rate(SnakeSpec(), n)
    raw_cyl = raw_physics_rate(SnakeSpec(wheel_shape="cylinder"), n)
    ray_env = env_rate(EnvConfig(camera="raycast"), n)
    ray_env_dr = env_rate(EnvConfig(camera="raycast", randomization=DomainRandomization()), n)
    render_env = env_rate(EnvConfig(camera="render"), max(200, n // 5))
    ray_only = raycast_rate(n)
    swimmer = swimmer_rate(n)
    print(f"{'what':<52}{'steps/s':>10}{'us/step':>10}")
    rows = [
        ("raw physics, sphere wheels (4 x mj_step)", raw),
        ("raw physics, cylinder wheels (4 x mj_step)", raw_cyl),
        ("ray-cast coverage row alone (32 x 96 analytic rays)", ray_only),
        ("SnakeTracking-v0, ray-cast row", ray_env),
        ("SnakeTracking-v0, ray-cast row, randomization on", ray_env_dr),
        ("SnakeTracking-v0, rendered 128x80 frame", render_env),
        ("Gymnasium Swimmer-v5", swimmer),
    ]
    for name, rate in rows:
        print(f"{name:<52}{rate:>10.0f}{1e6 / rate:>10.0f}")
    print()
    print(f"cylinder / sphere wheel physics cost:        {raw / raw_cyl:5.2f}x")
    print(f"env (ray-cast) overhead over raw physics:    {raw / ray_env - 1:6.0%}  (goal <= 30%)")
    print(f"env (ray-cast) steps/s vs goal of 1500:      {ray_env / 1500:5.2f}x")
    print(f"rendered / ray-cast env cost:                {ray_env / render_env:5.2f}x")
    print(f"env (ray-cast) vs Swimmer-v5 steps/s:        {ray_env / swimmer:5.2f}x")


if __name__ == "__main__":
    main()
