"""snaketrack: vision-guided snake robot target tracking, from MuJoCo RL to a real robot over CAN."""

from snaketrack.interface import POLICY_INTERFACE, PolicyInterface

__version__ = "0.1.0"
__all__ = ["POLICY_INTERFACE", "PolicyInterface", "__version__"]
