"""The shipped policy's interface (``SPEED_LOOP_INTERFACE``, 58 observations): its layout and hash beside the
paper's, the env and the ONNX runner that supply its previous command and the paced speed loop's memory, the
deadband on its joint targets in the env and in the exported ONNX graph alike, the pinned gains of the loop it
runs, and files of the retired interfaces refused with the reason."""

from __future__ import annotations

import json
import re
from dataclasses import replace

import numpy as np
import onnx
import pytest
from testkit import make_policy_file

from snaketrack.controller import PacedGaitController, PacedLoopIntegral, PacedSpeedLoop, Sensed
from snaketrack.interface import (
    INTERFACES,
    PAPER_INTERFACE,
    RETIRED_INTERFACES,
    SPEED_LOOP_INTERFACE,
    SUPPORTED_INTERFACES,
    WAVE_DEADBAND_RAD,
    PolicyInterface,
)
from snaketrack.onnx_policy import OnnxPolicyController
from snaketrack.policy_file import PolicyInterfaceMismatch, load_policy_metadata, supported_interface

I = SPEED_LOOP_INTERFACE  # noqa: E741 - the interface, as elsewhere
PAPER_HASH = "a98a7788d53a0970"
"""The paper's 49 inputs."""
SPEED_LOOP_HASH = "6bbe40dfae66ed29"
"""The shipped file's: the previous command, loop 2's memory and the 0.04-rad deadband."""

SMALL = np.array([0.10, 0.11, 0.09, 0.105, 0.095, 0.10, 0.10, 0.10])
"""Raw action units: a shape of std 0.0057 rad about a 0.105-rad bend, a clone's residual."""
WAVE = 0.2 * np.sin(0.3 - 0.55 * np.arange(8))
"""Raw action units: a wave of std 0.15 rad (the teacher's smallest moving shape is 0.081 rad)."""

# -- layout and hash --------------------------------------------------------------------------------------


def test_the_layout_adds_the_previous_command_and_the_loop_memory_after_the_row():
    assert [f.name for f in I.fields] == [
        "joint_pos", "joint_vel", "head_speed", "target_row", "previous_command", "loop_integral"
    ]  # fmt: skip
    assert [f.size for f in I.fields] == [8, 8, 1, 32, 8, 1] and I.obs_size == 58
    assert I.obs_slice("target_row") == PAPER_INTERFACE.obs_slice("target_row") == slice(17, 49)
    assert I.obs_slice("previous_command") == slice(49, 57)
    assert I.obs_slice("loop_integral") == slice(57, 58)
    assert I.fields[-1].unit == "rad" and I.fields[-2].unit == "1"
    assert (I.previous_command, I.loop_integral, I.speed_loop) == (True, True, 2)
    assert I.wave_deadband_rad == WAVE_DEADBAND_RAD == 0.04
    # everything else is the paper's
    assert replace(I, previous_command=False, loop_integral=False, speed_loop=1, wave_deadband_rad=0.0) == (
        PAPER_INTERFACE
    )


def test_the_interfaces_keep_their_hashes_and_are_the_only_ones_supported():
    from snaketrack.interface import (
        GAIT_INTEGRAL_HIDDEN_INTERFACE,
        GAIT_INTEGRAL_INTERFACE,
        GAIT_INTEGRAL_SLOW_INTERFACE,
        GAIT_INTERFACE,
        GAIT_ROW_INTEGRAL_INTERFACE,
        GAIT_SLOW_INTERFACE,
        GAIT_TREND_INTERFACE,
    )

    assert PAPER_INTERFACE.hash == PAPER_HASH and PAPER_INTERFACE.obs_size == 49
    assert I.hash == SPEED_LOOP_HASH
    assert INTERFACES == {"paper": PAPER_INTERFACE, "speed-loop": I, "gait": GAIT_INTERFACE,
                          "gait-integral": GAIT_INTEGRAL_INTERFACE, "gait-trend": GAIT_TREND_INTERFACE,
                          "gait-slow": GAIT_SLOW_INTERFACE,
                          "gait-integral-slow": GAIT_INTEGRAL_SLOW_INTERFACE,
                          "gait-integral-hidden": GAIT_INTEGRAL_HIDDEN_INTERFACE,
                          "gait-row-integral": GAIT_ROW_INTEGRAL_INTERFACE}  # fmt: skip
    assert SUPPORTED_INTERFACES == {PAPER_HASH: PAPER_INTERFACE, SPEED_LOOP_HASH: I,
                                    GAIT_INTERFACE.hash: GAIT_INTERFACE,
                                    GAIT_INTEGRAL_INTERFACE.hash: GAIT_INTEGRAL_INTERFACE,
                                    GAIT_TREND_INTERFACE.hash: GAIT_TREND_INTERFACE,
                                    GAIT_SLOW_INTERFACE.hash: GAIT_SLOW_INTERFACE,
                                    GAIT_INTEGRAL_SLOW_INTERFACE.hash: GAIT_INTEGRAL_SLOW_INTERFACE,
                                    GAIT_INTEGRAL_HIDDEN_INTERFACE.hash: GAIT_INTEGRAL_HIDDEN_INTERFACE,
                                    GAIT_ROW_INTEGRAL_INTERFACE.hash: GAIT_ROW_INTEGRAL_INTERFACE}  # fmt: skip
    d = I.to_dict()
    assert d["speed_loop"] == 2 and d["wave_deadband_rad"] == WAVE_DEADBAND_RAD
    assert d["previous_command"] is True and d["loop_integral"] is True
    assert not {"previous_command", "loop_integral", "speed_loop", "wave_deadband_rad"} & set(
        PAPER_INTERFACE.to_dict()
    )
    assert not set(SUPPORTED_INTERFACES) & set(RETIRED_INTERFACES)


def test_combinations_no_loop_runs_are_refused():
    with pytest.raises(ValueError, match="only together with the previous command"):
        PolicyInterface(loop_integral=True, speed_loop=2)
    with pytest.raises(ValueError, match="loop 1 is retired"):
        PolicyInterface(previous_command=True, loop_integral=True)  # speed_loop 1
    with pytest.raises(ValueError, match="loop 1 is retired"):
        replace(I, speed_loop=3)
    with pytest.raises(ValueError, match="only together with the loop integral"):
        PolicyInterface(previous_command=True, speed_loop=2)
    with pytest.raises(ValueError, match="must be >= 0"):
        replace(I, wave_deadband_rad=-0.1)


# -- the deadband ------------------------------------------------------------------------------------------


def test_a_shape_below_the_deadband_is_sent_as_its_mean_and_a_wave_unchanged():
    small = I.action_to_joint_targets(SMALL)
    np.testing.assert_allclose(small, np.full(8, SMALL.mean() * I.action_scale))
    assert SMALL.mean() == pytest.approx(0.1)
    assert SMALL.mean() * I.action_scale == pytest.approx(0.1047198, abs=1e-6)  # 0.1 x pi/3
    np.testing.assert_allclose(I.action_to_joint_targets(WAVE), WAVE * I.action_scale)
    # without the deadband (the paper's interface), the small shape is sent as it is
    np.testing.assert_allclose(PAPER_INTERFACE.action_to_joint_targets(SMALL), SMALL * I.action_scale)
    # a shape just either side of 0.04 rad std
    unit = np.array([1.0, -1.0] * 4)  # std 1
    for std, squashed in ((0.039, True), (0.041, False)):
        action = (0.2 + std * unit) / I.action_scale
        want = np.full(8, 0.2) if squashed else 0.2 + std * unit
        np.testing.assert_allclose(I.action_to_joint_targets(action), want, atol=1e-12)
    # what a previous-command input holds: the raw action of the targets sent
    np.testing.assert_allclose(I.sent_action(SMALL), np.full(8, SMALL.mean()))
    np.testing.assert_allclose(I.sent_action(np.append(WAVE[:7], 2.0)), np.append(WAVE[:7], 1.5))
    # batches: row by row
    both = I.action_to_joint_targets(np.stack([SMALL, WAVE]))
    np.testing.assert_allclose(both, np.stack([small, WAVE * I.action_scale]))


def test_the_exported_graph_applies_the_deadband_as_the_interface_does(tmp_path):
    import torch
    from stable_baselines3 import PPO

    from snaketrack.train.export import export_onnx
    from snaketrack.train.pretrain import PretrainConfig, pretrain
    from snaketrack.train.train_config import TrainConfig

    train = TrainConfig(max_episode_steps=50, interface="speed-loop", command_memory="mean")
    record = pretrain(PretrainConfig(run_dir=str(tmp_path), samples=100, epochs=1, batch_size=50,
                                     teacher_gait="paced", train=train))  # fmt: skip
    assert record["interface_hash"] == SPEED_LOOP_HASH
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(5, I.obs_size)).astype(np.float32)
    for action in (SMALL, WAVE):  # a policy whose mean action is `action` whatever it observes
        model = PPO.load(str(tmp_path / "model.zip"), device="cpu")
        with torch.no_grad():
            model.policy.action_net.weight.zero_()
            model.policy.action_net.bias.copy_(torch.as_tensor(action))
        model.save(tmp_path / "model.zip")
        path = export_onnx(tmp_path / "model.zip", tmp_path / "policy.onnx")
        policy = OnnxPolicyController(path)
        assert policy.interface is I
        for o in obs:
            np.testing.assert_allclose(
                policy.act_on_observation(o), I.action_to_joint_targets(action), atol=1e-6
            )
    # the small shape came out flat, the wave as it went in
    np.testing.assert_allclose(policy.act_on_observation(obs[0]), WAVE * I.action_scale, atol=1e-6)


def test_the_mean_command_memory_holds_what_the_deadband_sends():
    from snaketrack.train.mean_command import MeanCommandMemory

    class _Policy:
        def __init__(self, mean):
            self.mean = mean

        def obs_to_tensor(self, obs):
            return (obs,)

        def get_distribution(self, obs):
            import torch

            mean = torch.as_tensor(np.tile(self.mean, (len(obs), 1)))
            return type("D", (), {"mode": lambda self: mean})()

    wrapper = MeanCommandMemory.__new__(MeanCommandMemory)
    wrapper.action_low, wrapper.action_high, wrapper.to_command = -1.5, 1.5, I.sent_action
    wrapper.policy = _Policy(SMALL)
    np.testing.assert_allclose(wrapper._mean_action(np.zeros((2, 58))), np.full((2, 8), SMALL.mean()))
    wrapper.policy = _Policy(WAVE)
    np.testing.assert_allclose(wrapper._mean_action(np.zeros((2, 58))), np.tile(WAVE, (2, 1)), atol=1e-9)


# -- the env -----------------------------------------------------------------------------------------------


def test_the_env_observes_the_clipped_and_deadbanded_action_it_was_stepped_with():
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    env = SnakeTrackingEnv(EnvConfig(camera="raycast", initial_joint_noise=0.05, interface=I))
    assert env.interface is I
    memory = I.obs_slice("previous_command")
    obs, _ = env.reset(seed=4)
    assert obs.shape == (58,) and env.observation_space.shape == (58,)
    # at reset: the command the servos hold, the initial joint angles (raw units)
    q0 = env.robot.joint_pos()
    np.testing.assert_allclose(obs[memory], q0 / I.action_scale, atol=2e-3)
    action = np.array([0.3, -0.2, 2.0, -3.0, 0.0, 0.1, 1.5, -1.5], np.float32)
    obs, *_ = env.step(action)
    np.testing.assert_allclose(obs[memory], np.clip(action, -1.5, 1.5), atol=1e-6)
    obs, *_ = env.step(SMALL.astype(np.float32))  # below the deadband: the env sent its mean
    np.testing.assert_allclose(obs[memory], SMALL.mean(), atol=1e-6)
    obs, *_ = env.step(WAVE.astype(np.float32))
    np.testing.assert_allclose(obs[memory], WAVE, atol=1e-6)
    plain_env = SnakeTrackingEnv(EnvConfig(camera="raycast", initial_joint_noise=0.05))
    plain, _ = plain_env.reset(seed=4)
    assert plain.shape == (49,)
    np.testing.assert_array_equal(plain, env.reset(seed=4)[0][:49])  # the first 49 are the same
    plain_env.close()
    env.close()


def _teacher_rollout(pace: float, steps: int):
    """The paced teacher driving the env that observes the loop's memory: (observed, teacher's) memories."""
    from snaketrack.sim.tracks import PaceRule
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    env = SnakeTrackingEnv(
        EnvConfig(
            track="random",
            track_seed=2001,
            pace=PaceRule("constant", speed=pace),
            max_steps=steps,
            interface=I,
        )
    )
    teacher = PacedGaitController()
    obs, _ = env.reset(seed=0)
    teacher.reset()
    observed, own = [], []
    for k in range(steps):
        sensed = Sensed(k * env.dt, obs[:8], obs[8:16], float(obs[16]), env.last_frame, env.last_mask)
        targets = teacher.act(sensed)
        observed.append(obs[I.obs_slice("loop_integral")][0])
        own.append(teacher.memory_amplitude)
        obs, _, term, trunc, _ = env.step(env.interface.joint_targets_to_action(targets))
        if term or trunc:
            break
    env.close()
    return np.array(observed), np.array(own)


def test_the_env_observes_the_teachers_own_loop_memory_along_its_rollout():
    observed, own = _teacher_rollout(pace=0.45, steps=300)
    assert len(observed) == 300
    np.testing.assert_allclose(observed, own, atol=1e-6)  # float32 observation of the teacher's float
    assert own[-1] > 0.02  # a target at 0.45 m/s pulls away: the memory builds up


# -- the loop ----------------------------------------------------------------------------------------------


def test_the_loop_keeps_its_pinned_gains_and_is_the_one_the_teacher_and_the_input_run():
    """A policy file names its loop by number (2), and the hash does not hold the gains: they must not move."""
    loop = PacedSpeedLoop(4.268, 0.123, 0.478, 0.0122, 0.641, 0.186, 0.35, 0.836, 0.963)
    assert PacedSpeedLoop() == loop
    assert PacedGaitController().loop == loop
    assert PacedLoopIntegral(I)._controller.loop == loop
    assert PacedLoopIntegral()._controller.loop == loop


def test_the_memory_is_held_while_no_target_is_seen_and_reset_with_the_episode():
    loop = PacedLoopIntegral(I)
    far = np.zeros(32, np.float32)
    far[15:17] = 0.3  # a small ball: far away, the error is positive
    values = [loop.update(far) for _ in range(20)]
    assert np.all(np.diff(values) > 0) and values[-1] > 0.0
    assert loop.update(np.zeros(32, np.float32)) == values[-1]  # no target: nothing changes
    loop.reset()
    assert loop.value == 0.0 and loop.update(np.zeros(32, np.float32)) == 0.0


def test_the_memory_is_the_integral_plus_the_rate_term():
    loop = PacedLoopIntegral(I)
    teacher = PacedGaitController()
    far = np.zeros(32, np.float32)
    far[15:17] = 0.3
    for _ in range(10):  # a steady ball: the rate term decays, the memory is the teacher's own
        teacher.sense(far.reshape(1, -1), 0.05)
        assert loop.update(far) == pytest.approx(teacher.memory_amplitude, abs=1e-12)
    # a ball that shrinks (draws away) raises the rate term: the memory rises above the integral
    for width in np.linspace(0.3, 0.15, 20):
        far[15:17] = width
        loop.update(far)
    assert loop.value > loop._controller.integral_amplitude + 0.1


# -- the ONNX runner ---------------------------------------------------------------------------------------


def _sensed(k: int, row=None) -> Sensed:
    n = I.num_joints
    if row is None:
        row = np.zeros((1, 32), np.float32)
        row[0, 14:18] = 0.5
    return Sensed(0.05 * k, np.full(n, 0.1 * k), np.zeros(n), 0.2, None, row)


def test_the_runner_feeds_back_its_own_output_and_the_loop_memory_and_forgets_them_at_reset(tmp_path):
    policy = OnnxPolicyController(make_policy_file(tmp_path / "m.onnx", I))
    assert policy.interface is I  # taken from the file
    memory, integral = I.obs_slice("previous_command"), I.obs_slice("loop_integral")
    far = np.zeros((1, 32), np.float32)
    far[0, 15:17] = 0.3
    reference = PacedLoopIntegral(I)
    first = policy.act(_sensed(0, far))
    np.testing.assert_array_equal(policy.last_obs[memory], 0.0)
    assert policy.last_obs[integral][0] == pytest.approx(reference.update(far[0]), abs=1e-7)
    outputs = [first]
    for k in range(1, 5):
        outputs.append(policy.act(_sensed(k, far)))
        np.testing.assert_allclose(policy.last_obs[memory], outputs[-2] / I.action_scale, atol=1e-6)
        assert policy.last_obs[integral][0] == pytest.approx(reference.update(far[0]), abs=1e-7)
    assert policy.loop_integral == pytest.approx(reference.value) and policy.loop_integral > 0
    policy.commanded(np.full(8, np.pi))  # the deploy loop's search sent something else: clipped to 1.5
    policy.act(_sensed(5, far))
    np.testing.assert_allclose(policy.last_obs[memory], 1.5)
    policy.reset()
    assert policy.loop_integral == 0.0
    again = policy.act(_sensed(0, far))
    np.testing.assert_array_equal(policy.last_obs[memory], 0.0)
    np.testing.assert_allclose(again, first)
    policy.reset()
    policy.act(_sensed(0, np.zeros((1, 32), np.float32)))  # no target: the memory stays at 0
    assert policy.last_obs[integral][0] == 0.0


def test_the_shipped_file_speaks_the_speed_loop_interface_and_acts():
    policy = OnnxPolicyController("snaketrack/policies/default.onnx")
    assert policy.interface is I and policy.head_speed_source == "kinematic"
    targets = policy.act(_sensed(0))  # a ball ahead
    assert targets.shape == (8,) and np.isfinite(targets).all() and np.abs(targets).max() <= np.pi / 2
    assert policy.last_obs.shape == (58,)
    # its graph ends in the deadband: whatever it sends has a shape of 0 or of at least 0.04 rad
    rng = np.random.default_rng(1)
    spreads = np.array([policy.act_on_observation(o).std() for o in rng.normal(0, 0.5, size=(20, 58))])
    flat = spreads < 1e-6
    assert np.all(flat | (spreads >= WAVE_DEADBAND_RAD - 1e-6))
    assert 0 < flat.sum() < len(flat)  # both sides of the deadband (2 of these 20 come out flat)


def test_a_file_of_either_supported_interface_runs_and_asked_for_the_other_is_refused(tmp_path):
    for interface in (PAPER_INTERFACE, I):
        path = make_policy_file(tmp_path / f"{interface.hash}.onnx", interface)
        assert supported_interface(load_policy_metadata(path)) is interface
        assert OnnxPolicyController(path).interface is interface
    with pytest.raises(PolicyInterfaceMismatch, match="previous_command"):
        OnnxPolicyController(tmp_path / f"{I.hash}.onnx", interface=PAPER_INTERFACE)
    with pytest.raises(PolicyInterfaceMismatch, match="previous_command"):
        OnnxPolicyController(tmp_path / f"{PAPER_HASH}.onnx", interface=I)


# -- the retired interfaces --------------------------------------------------------------------------------

COMMAND_MEMORY = PolicyInterface(previous_command=True)
"""The retired 57-input interface (previous command, no loop memory)."""
LOOP_STATE = PolicyInterface(previous_command=True, loop_integral=True, speed_loop=2)
"""The retired loop-2 interface without the deadband (retired)."""


def _loop_1_metadata() -> tuple[str, str]:
    """Loop 1's interface JSON and hash (retired), which this code can no longer construct: loop 2's
    without its ``speed_loop`` and with loop 1's input description."""
    d = LOOP_STATE.to_dict()
    del d["speed_loop"]
    d["fields"][-1]["description"] = "the paced speed loop's integral, run on the row"
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    import hashlib

    return text, hashlib.sha256(text.encode()).hexdigest()[:16]


def _retired_file(tmp_path, which: str):
    if which == "command-memory":
        return make_policy_file(tmp_path / f"{which}.onnx", COMMAND_MEMORY), COMMAND_MEMORY.hash
    if which == "loop-state":
        return make_policy_file(tmp_path / f"{which}.onnx", LOOP_STATE), LOOP_STATE.hash
    path = make_policy_file(tmp_path / f"{which}.onnx", LOOP_STATE)  # 58 inputs, as loop 1's files had
    text, digest = _loop_1_metadata()
    model = onnx.load(str(path))
    for prop in model.metadata_props:
        if prop.key == "interface":
            prop.value = text
        elif prop.key == "interface_hash":
            prop.value = digest
    onnx.save(model, str(path))
    return path, digest


@pytest.mark.parametrize(
    "which, pinned, why",
    [
        ("command-memory", "eaa99ad8361f6fd7", r"without the paced speed loop's memory \(57 inputs"),
        ("loop-1", "e4dfb3fe81f6dd60", r"integral of paced speed loop 1"),
        ("loop-state", "5ec8276a2203aa6c", r"without the wave deadband"),
    ],
)
def test_a_file_of_a_retired_interface_is_refused_by_hash_with_its_reason(tmp_path, which, pinned, why):
    path, digest = _retired_file(tmp_path, which)
    assert digest == pinned and pinned in RETIRED_INTERFACES and pinned not in SUPPORTED_INTERFACES
    reason = RETIRED_INTERFACES[pinned]
    assert re.search(why, reason) and "--interface speed-loop" in reason
    message = re.escape(f"policy made for the retired interface {pinned}") + r".*" + re.escape(reason)
    with pytest.raises(PolicyInterfaceMismatch, match=message):
        supported_interface(load_policy_metadata(path))
    with pytest.raises(PolicyInterfaceMismatch, match=message):
        OnnxPolicyController(path)
    with pytest.raises(PolicyInterfaceMismatch, match=message):  # asked for the speed-loop interface too
        OnnxPolicyController(path, interface=I)
