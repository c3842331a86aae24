"""The model's locomotion, checked before anything trains on it (docs/reference.md section 10).

An open-loop serpentine gait alpha_m(t) = A sin(2 pi f t - lag * m) + C, m = 0 (head) .. 7 (tail), sends
a wave from head to tail, which must drive the snake forward (head first) at a plausible speed; the
reversed wave must drive it backward about as fast; a constant bias C must turn it.
"""

import math

import mujoco
import numpy as np
import pytest

from snaketrack.hardware.robot_description import module_names
from snaketrack.sim.robot import SimRobot, wrap_angle


def run_gait(amplitude, freq, lag, bias=0.0, direction=+1, seconds=20.0, settle=5.0):
    robot = SimRobot()
    robot.reset()
    m, d = robot.model, robot.data
    ids = [m.body(b).id for b in module_names()]
    steps = int(seconds / 0.05)
    start = None
    heading_change = 0.0
    last_heading = None
    lateral, forward, heights = [], [], []
    for k in range(steps):
        t = k * 0.05
        robot.set_joint_targets(
            amplitude * np.sin(2 * math.pi * freq * t - direction * lag * np.arange(8)) + bias
        )
        robot.step()
        if t < settle:
            continue
        if start is None:
            start = d.xpos[ids].mean(axis=0)[:2].copy(), robot.head_heading()
            last_heading = start[1]
        h = robot.head_heading()
        heading_change += float(wrap_angle(h - last_heading))
        last_heading = h
        for i in ids:
            vel = np.zeros(6)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, i, vel, 0)
            local = d.xmat[i].reshape(3, 3).T @ vel[3:]
            forward.append(local[0])
            lateral.append(local[1])
        heights.append(d.xpos[ids, 2].copy())
    centre0, heading0 = start
    displacement = d.xpos[ids].mean(axis=0)[:2] - centre0
    duration = seconds - settle
    along = displacement @ np.array([math.cos(heading0), math.sin(heading0)])
    return {
        "speed": along / duration,
        "turn_rate": heading_change / duration,
        "median_lateral_slip": float(np.median(np.abs(lateral))),
        "median_forward": float(np.median(np.abs(forward))),
        "heights": np.array(heights),
    }


GAITS = [(0.4, 0.5, 0.5), (0.5, 0.5, 0.8), (0.5, 1.0, 0.6)]


@pytest.fixture(scope="module")
def gait_runs():
    return {(g, direction): run_gait(*g, direction=direction) for g in GAITS for direction in (+1, -1)}


@pytest.mark.parametrize("gait", GAITS)
def test_head_to_tail_wave_moves_forward_at_a_plausible_speed(gait_runs, gait):
    speed = gait_runs[(gait, +1)]["speed"]
    assert 0.1 <= speed <= 1.0, speed


def test_slow_gait_is_in_the_wheeled_snake_range(gait_runs):
    assert 0.1 <= gait_runs[(GAITS[0], +1)]["speed"] <= 0.6


@pytest.mark.parametrize("gait", GAITS)
def test_reversed_wave_moves_backward_about_as_fast(gait_runs, gait):
    fwd, back = gait_runs[(gait, +1)]["speed"], gait_runs[(gait, -1)]["speed"]
    assert back < -0.1
    assert abs(back) == pytest.approx(fwd, rel=0.25)


@pytest.mark.parametrize("gait", GAITS)
def test_wheels_roll_without_sideways_slip_or_bouncing(gait_runs, gait):
    run = gait_runs[(gait, +1)]
    assert run["median_lateral_slip"] < 0.1 * run["median_forward"]
    heights = run["heights"]  # module centres ride on the wheel axle, 0.05 m up
    assert np.all(np.abs(heights - 0.05) < 0.005)


def test_constant_bias_turns_the_snake_and_its_sign_sets_the_direction():
    right = run_gait(0.4, 0.5, 0.5, bias=0.15)
    left = run_gait(0.4, 0.5, 0.5, bias=-0.15)
    straight = run_gait(0.4, 0.5, 0.5)
    assert right["turn_rate"] < -0.05  # rad/s, clockwise
    assert left["turn_rate"] > 0.05
    assert abs(straight["turn_rate"]) < 0.5 * min(abs(right["turn_rate"]), abs(left["turn_rate"]))
