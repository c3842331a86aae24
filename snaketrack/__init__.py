"""snaketrack: vision-guided snake robot target tracking, from MuJoCo RL to a real robot over CAN.

Importing it registers ``SnakeTracking-v0`` with Gymnasium when Gymnasium is installed (the simulation
extra), by a string entry point, so ``gym.make("SnakeTracking-v0")`` works after ``import snaketrack``
without importing MuJoCo until the env is made.
"""

from snaketrack.interface import PAPER_INTERFACE, PolicyInterface

__version__ = "0.1.0"
__all__ = ["ENV_ID", "PAPER_INTERFACE", "PolicyInterface", "__version__"]

ENV_ID = PAPER_INTERFACE.env_id
ENV_MAX_EPISODE_STEPS = 1000
"""The registered time limit (steps of 0.05 s: 50 s), reported as ``truncated``."""


def _register_env() -> None:
    try:
        import gymnasium
    except ModuleNotFoundError:  # the robot-side install: no simulation extra
        return
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="snaketrack.train.env:SnakeTrackingEnv",
                           max_episode_steps=ENV_MAX_EPISODE_STEPS)  # fmt: skip


_register_env()
