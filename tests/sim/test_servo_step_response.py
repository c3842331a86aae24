"""`--bus virtual` is a fair stand-in for `--bus sim`: the same MIT command (joint 4 stepped by 0.27 rad,
the shipped kp 20 N m/rad, kd 0) through the mock servo physics and through the MuJoCo snake.

Neither rings: the mock servo is damped to a ratio of 0.8 for the config's gains (it overshot by 84%
before, a damping ratio near 0.06). They differ where they should: the mock rotor is unloaded and settles
on its command; the snake's joint drives modules whose wheels do not slip sideways, so it settles short
of it under the same stiffness.
"""

import threading

import numpy as np
import pytest

from snaketrack.hardware.servo_config import load_servo_config
from snaketrack.hardware.sim_servos import PDInertiaDynamics, ServoCommands
from snaketrack.sim.robot import SimRobot
from snaketrack.sim.servo_dynamics import MuJoCoServoDynamics

STEP_RAD = 0.27
JOINT = 3
DURATION_S = 1.5


def step_response(dynamics, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(time s, joint position rad) of joint 4 after the step, one sample per dynamics step."""
    target = np.zeros(n)
    target[JOINT] = STEP_RAD
    zeros = np.zeros(n)
    command = ServoCommands(target, zeros, np.full(n, 20.0), zeros, zeros, np.full(n, 20.0))
    steps = int(round(DURATION_S / dynamics.dt_s))
    q = np.array([dynamics.step(command).position_rad[JOINT] for _ in range(steps)])
    return dynamics.dt_s * np.arange(1, steps + 1), q


@pytest.fixture(scope="module")
def responses():
    config = load_servo_config()
    n = len(config.joints)
    robot = SimRobot()
    robot.reset()
    return {
        "virtual": step_response(PDInertiaDynamics.for_config(config), n),
        "sim": step_response(MuJoCoServoDynamics(robot, config, threading.RLock()), n),
    }


def test_neither_servo_rings_and_neither_passes_its_command(responses):
    for name, (_, q) in responses.items():
        peak, final = q.max(), q[-1]
        assert peak <= 1.10 * max(final, 1e-9), f"{name}: peak {peak:.3f} rad over final {final:.3f} rad"
        assert peak <= STEP_RAD * 1.02, f"{name}: peak {peak:.3f} rad past the {STEP_RAD} rad command"


def test_the_mock_settles_on_its_command_and_the_loaded_joint_short_of_it(responses):
    t, q = responses["virtual"]
    assert q[-1] == pytest.approx(STEP_RAD, abs=0.005)
    assert t[np.argmax(q >= 0.9 * STEP_RAD)] < 0.2  # kp 20 on a 0.01 kg m^2 rotor: fast
    _, q_sim = responses["sim"]
    assert 0.2 * STEP_RAD < q_sim[-1] < 0.9 * STEP_RAD
