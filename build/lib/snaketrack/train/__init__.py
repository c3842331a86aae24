"""Simulation and training: the MuJoCo snake, tracks, camera, env, evaluation and export.

Importing this package registers ``SnakeTracking-v0`` with Gymnasium when Gymnasium is installed.
Submodules import MuJoCo, torch and stable-baselines3 only where they need them.
"""

import os

# MuJoCo picks its OpenGL platform when it is first imported: headless EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")

try:
    import gymnasium as _gym
except ModuleNotFoundError:  # the simulation extra is not installed
    _gym = None

if _gym is not None and "SnakeTracking-v0" not in _gym.registry:
    _gym.register(id="SnakeTracking-v0", entry_point="snaketrack.train.env:SnakeTrackingEnv")
