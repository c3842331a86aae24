"""The gait interface (``GAIT_INTERFACE``, 85 observations, 2 actions): the gait generator's numbers, its
runner state (phase, level, bias, the row's average) in the env and in the ONNX runner alike, the exported graph that holds the generator, and the
refusals of what such a policy cannot be given."""

from __future__ import annotations

import math

import numpy as np
import pytest
from testkit import make_policy_file

from snaketrack.controller import Sensed
from snaketrack.interface import (
    GAIT_INTEGRAL_INTERFACE,
    GAIT_INTERFACE,
    INTERFACES,
    PAPER_INTERFACE,
    SPEED_LOOP_INTERFACE,
    SUPPORTED_INTERFACES,
    GaitGenerator,
    GaitRunner,
    PolicyInterface,
    RowAverage,
)
from snaketrack.policy_file import PolicyFileError

I = GAIT_INTERFACE  # noqa: E741 - the interface, as elsewhere
G = I.gait
DT = I.control_period_s

# -- layout and hash --------------------------------------------------------------------------------------


PHASE, COMMAND, AVERAGE = (I.obs_slice(n) for n in ("gait_phase", "gait_command", "row_average"))
ROW = I.obs_slice("target_row")


def test_the_layout_adds_the_row_average_the_phase_and_the_gait_command_after_the_row():
    assert [f.name for f in I.fields][-3:] == ["row_average", "gait_phase", "gait_command"]
    assert I.obs_size == 85 and I.action_size == 2 and PAPER_INTERFACE.action_size == 8
    assert AVERAGE == slice(49, 81) and PHASE == slice(81, 83) and COMMAND == slice(83, 85)
    assert I.row_average_s == 0.5 and G.amplitude_rate == 0.0
    assert I.obs_slice("target_row") == PAPER_INTERFACE.obs_slice("target_row")
    assert INTERFACES["gait"] is I and SUPPORTED_INTERFACES[I.hash] is I
    # the other two keep their hashes; the gait's constants are part of this one's
    assert PAPER_INTERFACE.hash == "a98a7788d53a0970" and SPEED_LOOP_INTERFACE.hash == "6bbe40dfae66ed29"
    assert "gait" not in PAPER_INTERFACE.to_dict() and I.to_dict()["gait"]["omega"] == G.omega
    assert PolicyInterface(gait=GaitGenerator(omega=4.0)).hash != I.hash


def test_a_gait_interface_takes_no_previous_command_or_deadband_and_no_stateless_mapping():
    with pytest.raises(ValueError, match="carries its own memory"):
        PolicyInterface(gait=GaitGenerator(), previous_command=True)
    with pytest.raises(ValueError, match="carries its own memory"):
        PolicyInterface(gait=GaitGenerator(), wave_deadband_rad=0.04)
    with pytest.raises(ValueError, match="GaitRunner"):
        I.action_to_joint_targets(np.zeros(2))
    with pytest.raises(ValueError, match="drives no gait"):
        GaitRunner(PAPER_INTERFACE)


# -- the generator's numbers ------------------------------------------------------------------------------


def test_the_level_is_the_action_or_with_a_rate_integrates_it_and_both_are_clipped():
    assert G.command(0.3, [0.25, -7.0], DT) == (0.25, -1.0)  # the level is the action itself
    assert G.command(0.3, [4.0, 0.5], DT) == (1.0, 0.5)
    rate = GaitGenerator(amplitude_rate=0.5)
    # 2 x 0.5 x 0.05 = 0.05 of level per tick at u_level = 1: 40 ticks from still to full
    level = -1.0
    for _ in range(20):
        level, _ = rate.command(level, [1.0, 0.0], DT)
    assert level == pytest.approx(0.0)
    for _ in range(30):
        level, _ = rate.command(level, [3.0, 0.0], DT)  # clipped to 1 per tick, then to the level's range
    assert level == 1.0
    assert rate.command(0.3, [0.0, -7.0], DT) == (0.3, -1.0)


def test_an_integral_part_moves_at_its_rate_and_the_level_adds_the_action_to_it():
    g = GAIT_INTEGRAL_INTERFACE.gait
    assert g.integral_rate == 0.2 and g.initial_state == 0.0 and G.initial_state == -1.0
    # the state moves by 2 x 0.2 x 0.05 = 0.02 a tick at u_level = 1; the level is that state plus u_level
    state, bias = g.command(0.0, [1.0, 0.3], DT)
    assert (state, bias) == (pytest.approx(0.02), 0.3)
    assert g.level(state, [1.0, 0.3]) == 1.0  # clipped to the level's range
    assert g.level(0.5, [-0.25, 0.0]) == pytest.approx(0.25)
    state = 0.0
    for _ in range(25):
        state, _ = g.command(state, [-4.0, 0.0], DT)  # u clipped to -1: 25 ticks = half the range
    assert state == pytest.approx(-0.5)
    for _ in range(100):
        state, _ = g.command(state, [-1.0, 0.0], DT)
    assert state == -1.0 and g.level(state, [-1.0, 0.0]) == -1.0
    # a steady state holds any level with the action back at 0: no offset that grows with the pace
    assert g.command(0.37, [0.0, 0.0], DT)[0] == 0.37 and g.level(0.37, [0.0, 0.0]) == 0.37
    with pytest.raises(ValueError, match="not both"):
        GaitGenerator(amplitude_rate=0.5, integral_rate=0.2)
    with pytest.raises(ValueError, match=">= 0"):
        GaitGenerator(integral_rate=-0.1)


def test_the_integral_part_is_in_its_interface_hash_and_out_of_the_plain_gait_one():
    # the plain gait interface keeps the hash its committed file was made with
    assert I.hash == "57e065edb847e019" and "integral_rate" not in I.to_dict()["gait"]
    J = GAIT_INTEGRAL_INTERFACE
    assert J.to_dict()["gait"]["integral_rate"] == 0.2 and J.hash != I.hash
    assert INTERFACES["gait-integral"] is J and SUPPORTED_INTERFACES[J.hash] is J
    assert J.obs_size == 85 and J.action_size == 2
    assert "integral part" in J.fields[-1].description and "integral" not in I.fields[-1].description
    r = GaitRunner(J)
    np.testing.assert_array_equal(r.observation_parts()["gait_command"], [0.0, 0.0])
    targets = r.act([0.5, 0.0])  # level 0.02 x 0.5 + 0.5 at once, the state only 0.01
    assert r.level == pytest.approx(0.01)
    np.testing.assert_allclose(targets, J.gait.joint_targets(0.0, 0.51, 0.0, 8, J.joint_limit_rad))
    # the slow integral: the same fields, 2 x 0.03 x 0.05 = 0.003 a tick at u_level = 1, its own hash
    K = INTERFACES["gait-integral-slow"]
    assert K.gait.integral_rate == 0.03 and K.hash not in (I.hash, J.hash) and K.obs_size == 85
    assert K.gait.command(0.0, [1.0, 0.0], DT)[0] == pytest.approx(0.003)
    # the hidden integral: 0.01 a tick, the same 85 inputs of which the actor reads the first 83
    H = INTERFACES["gait-integral-hidden"]
    assert H.gait.integral_rate == 0.1 and H.gait.command(0.0, [1.0, 0.0], DT)[0] == pytest.approx(0.01)
    assert H.obs_size == 85 and H.actor_obs_size == 83 and H.fields[-1].name == "gait_command"
    assert "gait_command" not in H.to_dict()["actor_fields"] and H.hash not in (I.hash, J.hash, K.hash)
    assert H.actor_index == tuple(range(83))
    # the camera-only actor: the row, its average and the phase, 66 of the 85
    R = INTERFACES["gait-row-integral"]
    assert R.actor_fields == ("target_row", "row_average", "gait_phase") and R.gait == H.gait
    assert R.actor_index == tuple(range(17, 83)) and R.actor_obs_size == 66 and R.hash != H.hash
    others = [i for i in INTERFACES.values() if i not in (H, R)]
    assert all(i.actor_obs_size == i.obs_size and "actor_fields" not in i.to_dict() for i in others)
    with pytest.raises(ValueError, match="layout's order"):
        PolicyInterface(gait=GaitGenerator(), row_average_s=0.5, actor_fields=("target_row", "joint_pos"))
    with pytest.raises(ValueError, match="observation fields"):
        PolicyInterface(actor_fields=("row_average",))  # the paper's interface has no average


def test_the_row_average_starts_at_the_first_row_and_follows_with_its_time_constant():
    avg = RowAverage(I)
    alpha = 1 - math.exp(-0.05 / 0.5)
    first = np.zeros(32, np.float32)
    first[10] = 0.5
    np.testing.assert_array_equal(avg.update(first), first)
    out = avg.update(np.zeros(32))
    assert out[10] == pytest.approx(0.5 * (1 - alpha))
    for _ in range(9):
        out = avg.update(np.zeros(32))
    assert out[10] == pytest.approx(0.5 * math.exp(-1.0), rel=1e-5)  # ten ticks = one time constant
    avg.reset()
    assert avg.value is None
    with pytest.raises(ValueError, match="no row average"):
        RowAverage(PAPER_INTERFACE)


def test_the_trend_interface_adds_a_slower_row_average_that_the_runners_keep():
    from snaketrack.interface import GAIT_TREND_INTERFACE as T

    assert [f.name for f in T.fields][-4:] == [
        "row_average",
        "row_average_slow",
        "gait_phase",
        "gait_command",
    ]
    assert T.obs_size == 117 and T.to_dict()["row_trend_s"] == 2.0 and "row_trend_s" not in I.to_dict()
    assert INTERFACES["gait-trend"] is T and SUPPORTED_INTERFACES[T.hash] is T
    slow, fast = RowAverage(T, T.row_trend_s), RowAverage(T)
    ramp = [np.full(32, 0.01 * k, np.float32) for k in range(200)]  # coverage growing 0.2 a second
    for row in ramp:
        a, b = fast.update(row), slow.update(row)
    # on a ramp an exponential average lags by its time constant: the difference is the rate x 1.5 s
    assert float(a[0] - b[0]) == pytest.approx(0.2 * 1.5, rel=0.05)
    # the slow interface: the same fields, a 10-s second average (20 times the first's), its own hash
    S = INTERFACES["gait-slow"]
    assert [f.name for f in S.fields] == [f.name for f in T.fields] and S.obs_size == 117
    assert (
        S.to_dict()["row_trend_s"] == 10.0
        and S.hash not in (T.hash, I.hash)
        and SUPPORTED_INTERFACES[S.hash] is S
    )
    for bad in ({"row_trend_s": 2.0}, {"row_average_s": 0.5, "row_trend_s": 0.4}):
        with pytest.raises(ValueError, match="row_trend_s"):
            PolicyInterface(gait=GaitGenerator(), **bad)


def test_the_joint_targets_are_the_gait_equation():
    n, lim = I.num_joints, I.joint_limit_rad
    # still: the bias alone, a bent body
    np.testing.assert_allclose(G.joint_targets(1.3, -1.0, 0.4, n, lim), np.full(n, 0.2))
    # full level: envelope (m+1)/8 x + y times 0.5 sin(phi - 0.55 m)
    m = np.arange(n)
    want = ((m + 1) / 8 * -0.2274 + 1.0) * 0.5 * np.sin(0.9 - 0.55 * m)
    np.testing.assert_allclose(G.joint_targets(0.9, 1.0, 0.0, n, lim), want)
    assert np.abs(G.joint_targets(0.9, 1.0, 1.0, n, lim)).max() <= lim


def test_the_runner_starts_still_and_moves_its_phase_on_by_omega_each_tick():
    r = GaitRunner(I)
    parts = r.observation_parts()
    np.testing.assert_array_equal(parts["gait_phase"], [0.0, 1.0])
    np.testing.assert_array_equal(parts["gait_command"], [-1.0, 0.0])
    targets = r.act([0.4, 0.5])
    np.testing.assert_allclose(targets, G.joint_targets(0.0, 0.4, 0.5, 8, I.joint_limit_rad))
    for _ in range(10):
        r.advance()
    assert r.phase == pytest.approx((10 * 4.268 * 0.05) % (2 * math.pi))
    r.reset()
    assert (r.phase, r.level, r.bias) == (0.0, -1.0, 0.0)


def test_the_env_steps_through_the_runner_and_observes_its_state():
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    env = SnakeTrackingEnv(EnvConfig(interface=I, max_steps=20, track_seed=5))
    assert env.action_space.shape == (2,) and env.observation_space.shape == (85,)
    obs, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs[PHASE], [0.0, 1.0])
    np.testing.assert_array_equal(obs[COMMAND], [-1.0, 0.0])
    average = RowAverage(I)
    np.testing.assert_allclose(obs[AVERAGE], average.update(obs[ROW]))
    assert obs[ROW].sum() > 0.3  # the ball 4 m ahead
    for k in range(1, 6):
        level = 0.1 * k
        obs, *_ = env.step(np.array([level, -0.2], np.float32))
        phase = k * G.omega * DT
        np.testing.assert_allclose(obs[PHASE], [math.sin(phase), math.cos(phase)], atol=1e-6)
        np.testing.assert_allclose(obs[COMMAND], [level, -0.2], atol=1e-6)
        np.testing.assert_allclose(obs[AVERAGE], average.update(obs[ROW]), atol=1e-6)
    env.reset(seed=6)
    assert env._gait.level == -1.0 and env._gait.phase == 0.0


# -- the exported file -------------------------------------------------------------------------------------


@pytest.fixture(
    scope="module",
    params=["gait", "gait-integral", "gait-trend", "gait-integral-hidden", "gait-row-integral"],
)
def gait_run(request, tmp_path_factory):
    """A 256-step run of each gait interface (its model, vecnormalize and config), its exported file and its
    interface."""
    import io

    from snaketrack.train.export import export_onnx
    from snaketrack.train.ppo import train
    from snaketrack.train.train_config import TrainConfig

    run = tmp_path_factory.mktemp("gait_run")
    train(TrainConfig(run_dir=str(run), interface=request.param, total_steps=256, n_envs=2, workers=1,
                      n_steps=128, max_episode_steps=60, eval_every=10_000, final_eval_seeds=(),
                      progress_bar=False),
          progress_stream=io.StringIO())  # fmt: skip
    return run, export_onnx(run / "model.zip", run / "policy.onnx"), INTERFACES[request.param]


def test_the_onnx_runner_and_the_env_agree_along_a_rollout(gait_run):
    """The file run by the ONNX runner, fed what the env senses, makes the observation the env makes and the
    joint targets the env's runner makes from the model's own action, tick after tick."""
    import pickle

    from stable_baselines3 import PPO

    from snaketrack.onnx_policy import OnnxPolicyController
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    run, path, interface = gait_run
    model = PPO.load(str(run / "model.zip"), device="cpu")
    with open(run / "vecnormalize.pkl", "rb") as f:
        norm = pickle.load(f)
    policy = OnnxPolicyController(path)
    assert policy.interface is interface and policy.gait is not None
    env = SnakeTrackingEnv(EnvConfig(interface=interface, max_steps=80, track_seed=3, head_speed="kinematic"))
    obs, _ = env.reset(seed=3)
    policy.reset()
    moved = 0.0
    for k in range(80):
        sensed = Sensed(k * DT, obs[0:8].astype(np.float64), obs[8:16].astype(np.float64), float(obs[16]),
                        None, env.last_mask)  # fmt: skip
        targets = policy.act(sensed)
        np.testing.assert_allclose(policy.last_obs, obs, atol=1e-5)
        action, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
        expected = GaitRunner(interface)
        expected.phase, expected.level, expected.bias = env._gait.phase, env._gait.level, env._gait.bias
        np.testing.assert_allclose(targets, expected.act(action), atol=1e-5)
        moved = max(moved, float(np.ptp(targets)))
        obs, *_ = env.step(action)
    assert moved > 0.0  # not a still body all the way: the comparison saw the wave


def test_an_actor_that_reads_some_fields_ignores_the_others_in_the_file(gait_run):
    """A file whose actor reads only its ``actor_fields``: other values in the hidden fields leave its
    action as it is (the bias out is the same), and the gait adds that same action to whatever integral
    part the observation holds."""
    import onnxruntime as ort

    run, path, interface = gait_run
    if not interface.actor_fields:
        pytest.skip("this interface's actor reads the whole observation")
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    rng = np.random.default_rng(0)
    obs = rng.uniform(0.0, 0.5, (1, interface.obs_size)).astype(np.float32)
    at = interface.obs_slice("gait_command")
    step = 2.0 * interface.gait.integral_rate * DT
    hidden = [f.name for f in interface.fields if f.name not in interface.actor_fields]
    _, command0 = session.run(None, {name: obs})
    u_level = (command0[0, 0] - obs[0, at][0]) / step
    for _ in range(3):
        x = obs.copy()
        for field in hidden:
            at_field = interface.obs_slice(field)
            x[0, at_field] = rng.uniform(-1.0, 1.0, x[0, at_field].shape)
        _, command = session.run(None, {name: x})
        assert command[0, 1] == pytest.approx(command0[0, 1], abs=1e-5)  # the bias: the same action
        assert command[0, 0] == pytest.approx(np.clip(x[0, at][0] + step * u_level, -1, 1), abs=1e-5)
    x = obs.copy()
    x[0, interface.obs_slice("target_row")] += 0.3  # what the actor does read moves its action
    assert not np.allclose(session.run(None, {name: x})[1], command0)


def test_gsde_holds_its_noise_for_its_sample_period_and_the_file_is_the_mean(tmp_path):
    """With --sde-sample-freq the exploration noise is gSDE's: the same observation gets the same noisy
    action until the noise is drawn again; the exported file computes the deterministic (mean) action."""
    import io
    import pickle

    import onnxruntime as ort
    import torch
    from stable_baselines3 import PPO

    from snaketrack.train.export import export_onnx
    from snaketrack.train.ppo import train
    from snaketrack.train.train_config import TrainConfig

    run = tmp_path / "run"
    train(TrainConfig(run_dir=str(run), interface="gait", total_steps=256, n_envs=2, workers=1, n_steps=128,
                      max_episode_steps=60, eval_every=10_000, final_eval_seeds=(), progress_bar=False,
                      sde_sample_freq=8, log_std_init=-3.0),
          progress_stream=io.StringIO())  # fmt: skip
    model = PPO.load(str(run / "model.zip"), device="cpu")
    assert model.use_sde and model.sde_sample_freq == 8
    with open(run / "vecnormalize.pkl", "rb") as f:
        norm = pickle.load(f)
    obs = np.random.default_rng(1).uniform(0.0, 0.5, (1, I.obs_size)).astype(np.float32)
    x = torch.as_tensor(norm.normalize_obs(obs))
    with torch.no_grad():
        model.policy.reset_noise(1)
        first, again = model.policy(x)[0], model.policy(x)[0]
        model.policy.reset_noise(1)
        redrawn = model.policy(x)[0]
    np.testing.assert_allclose(first.numpy(), again.numpy())  # the same noise until it is drawn again
    assert not np.allclose(first.numpy(), redrawn.numpy())
    mean, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
    assert not np.allclose(first.numpy(), mean)  # the noise is there
    session = ort.InferenceSession(str(export_onnx(run / "model.zip", run / "p.onnx")))
    _, command = session.run(None, {session.get_inputs()[0].name: obs})
    np.testing.assert_allclose(command[0], np.clip(mean[0], -1, 1), atol=1e-5)  # level and bias: the mean


def test_a_gait_file_without_its_gait_output_is_refused(tmp_path):
    from snaketrack.onnx_policy import OnnxPolicyController

    path = make_policy_file(tmp_path / "p.onnx", interface=I)  # one output, actions
    with pytest.raises(PolicyFileError, match="gait_command"):
        OnnxPolicyController(path)


def test_training_a_gait_policy_refuses_demonstrations_and_onnx_starts(tmp_path):
    from snaketrack.train.train_config import TrainConfig, check_config
    from snaketrack.usage import UsageError

    demo = tmp_path / "demo.npz"
    np.savez(demo, obs=np.zeros((2, 85)), actions=np.zeros((2, 2)))
    onnx_file = make_policy_file(tmp_path / "p.onnx")
    for option in ({"bc_demonstrations": str(demo)}, {"init_onnx": str(onnx_file)}):
        with pytest.raises(UsageError, match="gait generator"):
            check_config(TrainConfig(run_dir=str(tmp_path / "run"), interface="gait", **option))
