"""Training: the Gymnasium env, domain randomization, PPO, evaluation with the paper's metrics, export.

``SnakeTracking-v0`` is registered with Gymnasium by ``import snaketrack`` (the core), when Gymnasium is
installed. Submodules import torch and stable-baselines3 only where they need them; MuJoCo comes through
:mod:`snaketrack.sim`, imported first here so that its OpenGL platform is chosen before MuJoCo loads.
"""

import snaketrack.sim  # noqa: F401 - sets MUJOCO_GL before any submodule imports MuJoCo
