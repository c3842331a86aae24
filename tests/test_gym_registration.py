"""``import snaketrack`` alone makes ``gym.make("SnakeTracking-v0")`` work, with the time limit in the spec."""

import subprocess
import sys

import pytest

pytest.importorskip("gymnasium")


def test_gym_make_after_importing_the_core_only():
    code = ("import gymnasium as gym, snaketrack, sys; assert 'snaketrack.train' not in sys.modules; "
            "env = gym.make('SnakeTracking-v0'); env.reset(seed=0); print(env.spec.max_episode_steps)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "1000"
