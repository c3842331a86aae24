"""SnakeTracking-v0 conformance (dm_control suite_test style) and the paper's reward."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import snaketrack.train  # noqa: F401  (registers the env)
from snaketrack.interface import PAPER_INTERFACE
from snaketrack.sim.tracks import PaceRule
from snaketrack.train.env import EnvConfig, RewardConfig, SnakeTrackingEnv, reward_terms
from snaketrack.train.randomization import DomainRandomization

ENV_IDS = [env_id for env_id in gym.registry if env_id.startswith("SnakeTracking")]


def rollout(env, seed, steps=60, action_seed=0):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    out = [obs]
    rewards = []
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-0.5, 0.5, 8).astype(np.float32))
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id):
    env = gym.make(env_id).unwrapped
    check_env(env, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("randomization", [None, DomainRandomization()])
def test_same_seed_same_rollout(randomization):
    a = rollout(SnakeTrackingEnv(EnvConfig(randomization=randomization)), seed=7)
    b = rollout(SnakeTrackingEnv(EnvConfig(randomization=randomization)), seed=7)
    c = rollout(SnakeTrackingEnv(EnvConfig(randomization=randomization)), seed=8)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_observations_are_finite_not_constant_and_not_shared():
    env = SnakeTrackingEnv(EnvConfig(randomization=DomainRandomization()))
    obs, _ = rollout(env, seed=1, steps=100, action_seed=3)
    assert np.all(np.isfinite(obs))
    varying = obs[:, :17].std(axis=0) > 0
    assert varying.all(), f"constant entries: {np.nonzero(~varying)[0]}"
    row = obs[:, PAPER_INTERFACE.obs_slice("target_row")]
    assert row.max() > 0 and row.min() >= 0 and row.max() <= 1
    o1, _ = env.reset(seed=1)
    o2, *_ = env.step(np.zeros(8, np.float32))
    assert not np.shares_memory(o1, o2)


def test_observation_layout_matches_the_interface():
    env = SnakeTrackingEnv(EnvConfig(initial_joint_noise=0.0))
    env.reset(seed=0)
    obs, *_ = env.step(np.full(8, 0.75, np.float32))
    i = PAPER_INTERFACE
    np.testing.assert_allclose(obs[i.obs_slice("joint_pos")], env.robot.joint_pos(), atol=1e-6)
    np.testing.assert_allclose(obs[i.obs_slice("joint_vel")], env.robot.joint_vel(), atol=1e-5)
    assert obs[i.obs_slice("head_speed")][0] == pytest.approx(env.robot.head_speed(), abs=1e-6)
    assert env.observation_space.shape == (i.obs_size,)
    assert env.action_space.low.min() == -1.5 and env.action_space.high.max() == 1.5


def test_reward_is_the_sum_of_its_terms_and_the_papers_formula():
    # hand-computed: d_t = 4, d_r = 2; from 5.0 m to 4.6 m the error shrinks by 0.4 m -> 0.2
    paper = reward_terms(5.0, 4.6, 0.3, RewardConfig())
    assert paper == {
        "reward_distance": pytest.approx(0.2),
        "reward_keep": 0.0,
        "reward_bearing": 0.0,
        "reward_hold": 0.0,
    }
    # overshooting from 4.2 to 3.6 grows the error from 0.2 to 0.4 -> -0.1
    assert reward_terms(4.2, 3.6, 0.0, RewardConfig())["reward_distance"] == pytest.approx(-0.1)
    # shaping: 0.6 m off at weight 0.1 -> 0.1 * (1 - 0.6 / 2); 30 deg off at weight 0.2 -> 0.2 * (1 - 0.5)
    shaped = reward_terms(4.2, 3.4, -math.radians(30), RewardConfig(keep_weight=0.1, bearing_weight=0.2))
    assert shaped["reward_keep"] == pytest.approx(0.07) and shaped["reward_bearing"] == pytest.approx(0.1)
    # hold: weight 0.5, sigma 0.25 m; at d_t the whole weight, 0.25 m off exp(-1/2), 0.5 m off exp(-2)
    hold = RewardConfig(hold_weight=0.5, hold_width_m=0.25)
    assert reward_terms(4.2, 4.0, 0.0, hold)["reward_hold"] == pytest.approx(0.5)
    assert reward_terms(4.2, 4.25, 0.0, hold)["reward_hold"] == pytest.approx(0.5 * math.exp(-0.5))
    assert reward_terms(4.2, 3.5, 0.0, hold)["reward_hold"] == pytest.approx(0.5 * math.exp(-2.0))
    with pytest.raises(ValueError, match="hold_width_m"):
        RewardConfig(hold_weight=0.5, hold_width_m=0.0)
    env = SnakeTrackingEnv(EnvConfig(reward=RewardConfig(keep_weight=0.01, bearing_weight=0.01)))
    env.reset(seed=2)
    for _ in range(30):
        _, r, _, _, info = env.step(env.action_space.sample())
        terms = {k: v for k, v in info.items() if k.startswith("reward_")}
        assert r == pytest.approx(sum(terms.values()))
        paper_term = (abs(4 - info["d_before"]) - abs(4 - info["d_after"])) / 2
        assert info["reward_distance"] == pytest.approx(paper_term)
        assert info["reward_keep"] == pytest.approx(0.01 * (1 - abs(info["d_after"] - 4) / 2))
        assert info["reward_bearing"] == pytest.approx(
            0.01 * (1 - abs(info["bearing_error"]) / math.radians(60))
        )
        assert info["d_after"] == pytest.approx(info["distance"])


def test_d_before_is_taken_after_the_target_moves():
    env = SnakeTrackingEnv(EnvConfig(track="line"))
    env.reset(seed=0)
    d0 = env.robot.distance_and_bearing()[0]
    _, _, _, _, info = env.step(np.zeros(8, np.float32))
    # the target moved 0.015 m ahead before d_before was measured
    assert info["d_before"] == pytest.approx(d0 + 0.3 * 0.05, abs=2e-3)


def test_truncated_at_the_step_limit_not_terminated():
    env = SnakeTrackingEnv(EnvConfig(max_steps=25))
    env.reset(seed=0)
    for _ in range(25):
        _, _, term, trunc, _ = env.step(np.zeros(8, np.float32))
    assert trunc and not term


def test_terminated_after_one_second_without_the_target_in_view():
    env = SnakeTrackingEnv(EnvConfig(track="line", lost_after_s=1.0))
    env.reset(seed=0)
    env.pacer.s = 1e4  # teleport the target far away: nothing red in view from now on
    steps = 0
    term = False
    while not term and steps < 40:
        _, _, term, _, info = env.step(np.zeros(8, np.float32))
        steps += 1
    assert term and steps == 20 and not info["target_visible"]


def test_randomization_is_drawn_seeded_recorded_and_applied():
    cfg = EnvConfig(randomization=DomainRandomization())
    env = SnakeTrackingEnv(cfg)
    _, info_a = env.reset(seed=11)
    friction = env.robot.model.geom_friction[env.robot.model.geom("w0l").id, 0]
    _, info_b = SnakeTrackingEnv(cfg).reset(seed=11)
    _, info_c = env.reset(seed=12)
    draw = info_a["randomization"]
    assert draw == info_b["randomization"] and draw != info_c["randomization"]
    assert friction == pytest.approx(draw["wheel_friction"])
    assert 0.6 <= draw["wheel_friction"] <= 1.2 and draw["latency_steps"] in (0, 1, 2)
    assert 0.25 <= draw["target_speed"] <= 0.35
    _, info_off = SnakeTrackingEnv().reset(seed=11)
    assert (
        info_off["randomization"]["latency_steps"] == 0 and info_off["randomization"]["joint_pos_noise"] == 0
    )


def test_latency_delays_the_action_by_whole_steps():
    env = SnakeTrackingEnv(EnvConfig(initial_joint_noise=0.0))
    env.reset(seed=0)
    env.draw = type(env.draw)(**{**env.draw.__dict__, "latency_steps": 2})
    from collections import deque

    env._pending = deque([np.zeros(8)] * 2, maxlen=3)
    applied = []
    for a in (0.3, 0.6, 0.9):
        env.step(np.full(8, a, np.float32))
        applied.append(env.robot.data.ctrl[0])
    np.testing.assert_allclose(applied, [0.0, 0.0, 0.3 * PAPER_INTERFACE.action_scale])


def test_rendered_camera_source_gives_the_same_kind_of_observation():
    env = SnakeTrackingEnv(EnvConfig(camera="render", track="line"))
    obs, _ = env.reset(seed=0)
    row = obs[PAPER_INTERFACE.obs_slice("target_row")]
    assert row.max() > 0 and abs(int(row.argmax()) - 15.5) <= 1.5
    env.close()


def test_bad_config_names_the_problem():
    with pytest.raises(ValueError, match="unknown camera source"):
        EnvConfig(camera="lidar")
    with pytest.raises(ValueError, match="unknown track"):
        SnakeTrackingEnv(EnvConfig(track="spiral")).reset(seed=0)
    env = SnakeTrackingEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.full(8, np.nan, np.float32))
    with pytest.raises(ValueError, match="unknown head-speed source"):
        EnvConfig(head_speed="gps")
    with pytest.raises(ValueError, match="settle_s must be >= 0 s"):
        EnvConfig(settle_s=-1.0)


def test_settle_holds_the_initial_pose_before_the_first_observation():
    """settle_s: the robot holds its initial joints with the target standing (the deploy loop's ramp), so
    the episode starts from a settled robot at rest, the target still at its start distance."""
    iface = PAPER_INTERFACE
    placed, settled = (
        SnakeTrackingEnv(EnvConfig(track="line", initial_joint_noise=0.0, settle_s=s)) for s in (0.0, 1.0)
    )
    (_, info0), (obs1, info1) = placed.reset(seed=3), settled.reset(seed=3)
    assert settled.robot.time == pytest.approx(1.0) and placed.robot.time == 0.0
    z0, z1 = placed.robot.data.qpos[2], settled.robot.data.qpos[2]
    assert z1 < z0  # it came down onto its wheels
    np.testing.assert_allclose(obs1[iface.obs_slice("joint_pos")], 0.0, atol=1e-3)  # held straight
    np.testing.assert_allclose(obs1[iface.obs_slice("joint_vel")], 0.0, atol=1e-2)  # at rest
    assert info1["distance"] == pytest.approx(4.0, abs=1e-3) and info0["distance"] == pytest.approx(
        4.0, abs=1e-3
    )
    np.testing.assert_array_equal(info0["target_xy"], info1["target_xy"])
    # the settled start is the start the deploy loop has: the first step from it differs from a placed one
    a = np.zeros(8, np.float32)
    a[0] = 0.5
    step0, step1 = placed.step(a)[0], settled.step(a)[0]
    assert np.abs(step1[iface.obs_slice("joint_vel")] - step0[iface.obs_slice("joint_vel")]).max() > 0.1


def test_kinematic_head_speed_is_the_deploy_estimate_of_the_observed_joints():
    """With head_speed="kinematic" entry 16 is KinematicHeadSpeed run on the observation's own (noisy)
    joint angles and velocities, tick by tick, as the deploy loop runs it on servo feedback."""
    from snaketrack.hardware.head_speed import KinematicHeadSpeed

    env = SnakeTrackingEnv(EnvConfig(head_speed="kinematic", randomization=DomainRandomization()))
    obs_seq, _ = rollout(env, seed=3, steps=80)
    est = KinematicHeadSpeed()
    q, qd, v = (PAPER_INTERFACE.obs_slice(n) for n in ("joint_pos", "joint_vel", "head_speed"))
    expected = [est.update(o[q].astype(np.float64), o[qd].astype(np.float64)) for o in obs_seq]
    # float32 observations feed the reference, float64 the env: agreement to float32 precision
    np.testing.assert_allclose(obs_seq[:, v][:, 0], expected, atol=2e-3)
    assert np.ptp(obs_seq[:, v]) > 0.05


def test_target_pace_changes_within_an_episode_under_randomization():
    r = DomainRandomization(target_speed=(0.0, 0.45), pace_segment_s=(4.0, 12.0), stop_share=0.3)
    env = SnakeTrackingEnv(EnvConfig(randomization=r, max_steps=600, pace=PaceRule(mode="constant")))
    env.reset(seed=5)
    profile = env.draw.speed_profile
    assert profile is not None and profile.starts_s[-1] < 600 * env.dt <= profile.starts_s[-1] + 12.0
    s0 = env.pacer.s
    for _ in range(200):
        env.step(np.zeros(8, np.float32))
    expected = sum(profile.speed_at(k * env.dt) * env.dt for k in range(200))
    assert env.pacer.s - s0 == pytest.approx(expected, rel=1e-6)
    assert (
        SnakeTrackingEnv(EnvConfig(randomization=DomainRandomization())).reset(seed=5)[1]["randomization"][
            "speed_profile"
        ]
        is None
    )


def test_the_target_starts_at_the_configured_distance_and_bearing():
    """target_start_bearing turns the start point about the head; the env and the deploy loop's simulated
    robot (SimBackend) place it with the same function."""
    from snaketrack.sim.tracks import start_point
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    env = SnakeTrackingEnv(EnvConfig(initial_joint_noise=0.0, target_start_bearing=0.2))
    _, info = env.reset(seed=1)
    offset = np.asarray(info["target_xy"]) - np.asarray(info["head_xy"])
    assert np.hypot(*offset) == pytest.approx(4.0, abs=1e-6)
    assert np.arctan2(offset[1], offset[0]) == pytest.approx(0.2, abs=1e-6)
    np.testing.assert_allclose(start_point([1.0, 2.0], 4.0, np.pi / 2), [1.0, 6.0], atol=1e-12)
    env.close()
