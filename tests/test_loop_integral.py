"""The paced speed loop's memory as a policy input (58 observations): loop 1's integral
(LOOP_INTEGRAL_INTERFACE) and loop 2's integral plus rate term (LOOP_STATE_INTERFACE)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from snaketrack.controller import PACED_LOOPS, PacedGaitController, PacedLoopIntegral, Sensed
from snaketrack.interface import (
    COMMAND_MEMORY_INTERFACE,
    DEADBAND_INTERFACE,
    LOOP_INTEGRAL_INTERFACE,
    LOOP_STATE_INTERFACE,
    POLICY_INTERFACE,
    SUPPORTED_INTERFACES,
    interface_with,
)
from snaketrack.sim.tracks import PaceRule
from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

I = LOOP_INTEGRAL_INTERFACE  # noqa: E741 - the interface, as elsewhere
ROW = I.obs_slice("target_row")


def test_the_integral_comes_last_and_the_other_interfaces_keep_their_hashes():
    assert [f.name for f in I.fields][-3:] == ["target_row", "previous_command", "loop_integral"]
    assert I.obs_size == 58 and I.obs_slice("loop_integral") == slice(57, 58)
    assert POLICY_INTERFACE.hash == "a98a7788d53a0970" and COMMAND_MEMORY_INTERFACE.hash == "eaa99ad8361f6fd7"
    assert I.hash == "e4dfb3fe81f6dd60"  # attempt 11's file
    S = LOOP_STATE_INTERFACE  # noqa: N806
    assert S.obs_size == 58 and S.fields[-1].name == "loop_integral" and S.hash != I.hash
    assert set(SUPPORTED_INTERFACES) == {POLICY_INTERFACE.hash, COMMAND_MEMORY_INTERFACE.hash, I.hash, S.hash,
                                         DEADBAND_INTERFACE.hash}  # fmt: skip
    assert interface_with(True, True) is S and interface_with(True) is COMMAND_MEMORY_INTERFACE
    with pytest.raises(ValueError, match="only together with the previous command"):
        interface_with(False, True)
    with pytest.raises(ValueError, match="only together with the loop integral"):
        replace(COMMAND_MEMORY_INTERFACE, speed_loop=2)


def test_the_paced_teacher_runs_the_loop_that_new_policies_observe():
    from snaketrack.interface import LATEST_SPEED_LOOP

    assert PacedGaitController().loop == PACED_LOOPS[LATEST_SPEED_LOOP]
    assert interface_with(True, True).speed_loop == LATEST_SPEED_LOOP


def test_the_loops_a_file_may_name_keep_their_gains():
    """A policy file names its loop by number, and the hash does not hold the gains: they must not move."""
    from snaketrack.controller import PacedSpeedLoop

    assert PACED_LOOPS[1] == PacedSpeedLoop(4.268, 0.121, 0.429, 0.013, 0.641, 0.186, 0.3, 0.0, 0.963)
    assert PACED_LOOPS[2] == PacedSpeedLoop(4.268, 0.123, 0.478, 0.0122, 0.641, 0.186, 0.35, 0.836, 0.963)


def test_loop_1_is_the_loop_without_a_rate_term_and_its_memory_is_its_integral():
    assert PACED_LOOPS[1].amplitude_kd == 0.0 and PACED_LOOPS[2].amplitude_kd > 0.0
    one, two = PacedLoopIntegral(I), PacedLoopIntegral(LOOP_STATE_INTERFACE)
    teacher = PacedGaitController(PACED_LOOPS[1])
    far = np.zeros(32, np.float32)
    far[15:17] = 0.3
    for _ in range(10):
        teacher.sense(far.reshape(1, -1), 0.05)
        assert one.update(far) == teacher.integral_amplitude == teacher.memory_amplitude
        two.update(far)
    # a ball that shrinks (draws away) raises loop 2's rate term above its integral
    for width in np.linspace(0.3, 0.15, 20):
        far[15:17] = width
        two.update(far)
    assert two.value > two._controller.integral_amplitude + 0.1


def _teacher_rollout(pace: float, steps: int):
    """The paced teacher driving the env that observes the integral: (observed, teacher's) integrals."""
    env = SnakeTrackingEnv(
        EnvConfig(
            track="random",
            track_seed=2001,
            pace=PaceRule("constant", speed=pace),
            max_steps=steps,
            previous_command=True,
            loop_integral=True,
        )  # fmt: skip
    )
    teacher = PacedGaitController()
    obs, _ = env.reset(seed=0)
    teacher.reset()
    observed, own = [], []
    for k in range(steps):
        sensed = Sensed(k * env.dt, obs[:8], obs[8:16], float(obs[16]), env.last_frame, env.last_mask)
        targets = teacher.act(sensed)
        observed.append(obs[-1])
        own.append(teacher.memory_amplitude)
        obs, _, term, trunc, _ = env.step(env.interface.joint_targets_to_action(targets))
        if term or trunc:
            break
    env.close()
    return np.array(observed), np.array(own)


def test_the_env_observes_the_teachers_own_integral_along_its_rollout():
    observed, own = _teacher_rollout(pace=0.45, steps=300)
    np.testing.assert_allclose(observed, own, atol=1e-6)  # float32 observation of the teacher's float
    assert own[-1] > 0.02  # a target at 0.45 m/s pulls away: the integral builds up


def test_the_integral_is_held_while_no_target_is_seen_and_reset_with_the_episode():
    loop = PacedLoopIntegral()
    far = np.zeros(32, np.float32)
    far[15:17] = 0.3  # a small ball: far away, the error is positive
    values = [loop.update(far) for _ in range(20)]
    assert np.all(np.diff(values) > 0)
    assert loop.update(np.zeros(32, np.float32)) == values[-1]  # no target: nothing changes
    loop.reset()
    assert loop.update(np.zeros(32, np.float32)) == 0.0


def test_the_runner_computes_the_integral_from_the_rows_it_is_given(tmp_path):
    from testkit import make_policy_file

    from snaketrack.onnx_policy import OnnxPolicyController

    runner = OnnxPolicyController(make_policy_file(tmp_path / "p.onnx", I))
    assert runner.interface == I
    reference = PacedLoopIntegral()
    far = np.zeros((1, 32), np.float32)
    far[0, 15:17] = 0.3
    for k in range(5):
        runner.act(Sensed(k * 0.05, np.zeros(8), np.zeros(8), 0.0, None, far))
        assert runner.last_obs[-1] == pytest.approx(reference.update(far[0]), abs=1e-7)
    assert runner.loop_integral > 0
    runner.reset()
    assert runner.loop_integral == 0.0
    runner.act(Sensed(0.0, np.zeros(8), np.zeros(8), 0.0, None, np.zeros((1, 32), np.float32)))
    assert runner.last_obs[-1] == 0.0


@pytest.mark.parametrize(
    "path, interface",
    [
        ("reports/policy/attempt11/policy.onnx", I),
        ("reports/policy/recipe12/seed_1/policy.onnx", LOOP_STATE_INTERFACE),
        ("snaketrack/policies/default.onnx", DEADBAND_INTERFACE),
    ],
)
def test_the_committed_loop_files_speak_their_loops_interface_and_act(path, interface):
    """Attempt 11's file observes loop 1's integral; attempt 12's loop 2's memory; the shipped one (attempt
    14) loop 2's memory too, and its joint targets pass the deadband."""
    from snaketrack.onnx_policy import OnnxPolicyController

    policy = OnnxPolicyController(path)
    assert policy.interface == interface and policy.head_speed_source == "kinematic"
    row = np.zeros((1, 32), np.float32)
    row[0, 14:18] = 0.5  # a ball ahead
    targets = policy.act(Sensed(0.0, np.zeros(8), np.zeros(8), 0.0, None, row))
    assert targets.shape == (8,) and np.isfinite(targets).all() and np.abs(targets).max() <= np.pi / 2
