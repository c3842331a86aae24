"""Training: the Gymnasium env, domain randomization, PPO, evaluation with the paper's metrics, export.

Importing this package registers ``SnakeTracking-v0`` with Gymnasium when Gymnasium is installed.
Submodules import torch and stable-baselines3 only where they need them; MuJoCo comes through
:mod:`snaketrack.sim`, imported first here so that its OpenGL platform is chosen before MuJoCo loads.
"""

import snaketrack.sim  # noqa: F401 - sets MUJOCO_GL before any submodule imports MuJoCo

try:
    import gymnasium as _gym
except ModuleNotFoundError:  # the simulation extra is not installed
    _gym = None

if _gym is not None and "SnakeTracking-v0" not in _gym.registry:
    _gym.register(id="SnakeTracking-v0", entry_point="snaketrack.train.env:SnakeTrackingEnv")
