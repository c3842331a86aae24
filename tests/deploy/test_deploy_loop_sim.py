"""The deploy loop on the simulated robot through the virtual CAN bus (lockstep, faster than real time):
a run matches its recording; faults stop within two ticks with exit code 1."""

from __future__ import annotations

import numpy as np
import pytest
from deploykit import disable_ids, fast_args

from snaketrack.deploy.deploy_cli import build_and_run
from snaketrack.deploy.inspect_cli import read_recording, summarize_recording


@pytest.mark.parametrize("policy", ["baseline", "onnx"])
def test_runs_hundreds_of_ticks_and_recording_matches(tmp_path, policy_file, policy):
    # the random-weight policy jumps between its limits; at the default 10 rad/s rate limit the servos' measured
    # speed passes the safety layer's 20 rad/s (JointOverspeed), so it runs at 5 rad/s (the gait needs ~3.5)
    speed = 10.0 if policy == "baseline" else 5.0
    args = fast_args(
        tmp_path,
        policy="baseline" if policy == "baseline" else str(policy_file),
        duration=12.0,
        max_joint_speed=speed,
    )
    summary, code = build_and_run(args)
    assert code == 0 and summary["stop_reason"] == "duration reached" and not summary["fault"]
    assert summary["ticks"] == 240 and summary["ramp_ticks"] == 10
    assert summary["torque_off_tick"] - summary["stop_tick"] <= 2
    assert disable_ids(args.can_log) == set(range(1, 9))
    info, cols, faults, stored = read_recording(args.recording)
    s = summarize_recording(info, cols, faults, stored)
    assert stored is not None and s["ticks"] == 240 and s["ramp_ticks"] == 10
    assert s["latency_ms_p50"] == pytest.approx(summary["compute_ms_p50"], rel=1e-6)
    assert s["tracking"]["ate"] == pytest.approx(summary["tracking"]["ate"], rel=1e-6)
    assert cols["/policy/obs"].shape[1] == 49 and cols["/policy/action"].shape[1] == 8
    run = cols["/loop/phase"][:, 0] == 1
    assert np.isfinite(cols["/joints/measured"][run]).all()
    # the simulated Damiao servos report MOSFET 35 and rotor 40 degC; the hotter is recorded and inspected
    np.testing.assert_allclose(cols["/joints/temperature_c"][run], 40.0)
    assert s["temperature_c_max"] == pytest.approx(40.0)
    assert cols["tick"].min() >= 0  # no warm-up row
    if policy == "baseline":
        # the servos followed the smooth gait: the reply of tick k+1 shows the command of tick k
        err = np.abs(cols["/joints/measured"][run][1:] - cols["/joints/commanded"][run][:-1])
        assert np.median(err) < 0.5
        assert s["tracking"]["distance_min"] > 2.0 and s["tracking"]["ate"] < 0.1


def test_closed_camera_is_a_fault_within_two_ticks(tmp_path):
    def on_tick(loop, k, phase):
        if phase == 1 and k == 30:
            loop.camera.close()

    args = fast_args(tmp_path, policy="baseline", duration=10.0)
    summary, code = build_and_run(args, on_tick=on_tick)
    assert code == 1 and summary["fault"] and "camera" in summary["stop_reason"]
    assert summary["stop_tick"] == 30 and summary["torque_off_tick"] - summary["stop_tick"] <= 2
    assert disable_ids(args.can_log) == set(range(1, 9))
    _, _, faults, _ = read_recording(args.recording)
    assert any("camera" in t for _, _, t in faults)


def test_silent_servo_stops_within_two_ticks(tmp_path):
    silenced = {}

    def on_tick(loop, k, phase):
        if phase == 1 and k == 40:
            loop.sim.servos.silence(3)
            silenced["tick"] = k

    args = fast_args(tmp_path, policy="baseline", duration=10.0)
    summary, code = build_and_run(args, on_tick=on_tick)
    assert code == 1 and "StaleFeedback" in summary["stop_reason"] and "j3" in summary["stop_reason"]
    assert "exchanges in a row" in summary["stop_reason"]  # the count tripped, not the wall-clock backstop
    assert summary["stop_tick"] - silenced["tick"] <= 2
    assert disable_ids(args.can_log) >= set(range(1, 9)) - {3}
    _, _, faults, _ = read_recording(args.recording)
    assert any("StaleFeedback" in t for _, _, t in faults)


def test_one_lost_reply_costs_two_exchanges_and_does_not_stop(tmp_path):
    # The tick's second exchange follows the first within the late-reply window, so after a lost reply the
    # next reply of that servo is not trusted either: one lost reply is two missed exchanges, which the
    # bound (safety.max_missed_replies = 2) tolerates; the next tick's replies are fresh again.
    def on_tick(loop, k, phase):
        if phase == 1 and k in (40, 80):
            loop.sim.servos.drop_replies(3, count=1)

    args = fast_args(tmp_path, policy="baseline", duration=6.0)
    summary, code = build_and_run(args, on_tick=on_tick)
    assert code == 0 and summary["stop_reason"] == "duration reached", summary["stop_reason"]
    assert summary["missed_replies_max"] == 2 and summary["max_missed_replies"] == 2


def test_non_finite_output_stops(tmp_path, monkeypatch):
    from snaketrack.controller import GaitEquationController

    real_act = GaitEquationController.act
    monkeypatch.setattr(
        GaitEquationController, "act", lambda self, s: real_act(self, s) * (np.nan if s.time_s > 1.0 else 1)
    )
    args = fast_args(tmp_path, policy="baseline", duration=5.0)
    summary, code = build_and_run(args)
    assert code == 1 and "controller" in summary["stop_reason"] and summary["ticks"] == 21
    assert disable_ids(args.can_log) == set(range(1, 9))


def test_target_bearing_starts_the_simulated_target_off_the_heading(tmp_path):
    """--target-bearing 0.2: at the first tick the target is 4 m away, 0.2 rad left of the straight robot
    (where the training env's target_start_bearing puts it)."""
    seen = {}

    def first_tick(loop, tick, phase):
        if not seen:
            s = loop.sim.state()
            offset = s.target_xy - s.head_xy
            seen.update(distance=float(np.hypot(*offset)), angle=float(np.arctan2(offset[1], offset[0])))

    summary, code = build_and_run(fast_args(tmp_path, duration=0.2, target_bearing=0.2), on_tick=first_tick)
    assert code == 0, summary
    assert seen["distance"] == pytest.approx(4.0, abs=1e-3)
    assert seen["angle"] == pytest.approx(0.2, abs=1e-3)


def test_a_policy_that_observes_its_previous_command_is_given_what_the_servos_were_last_sent(tmp_path):
    from testkit import make_policy_file

    from snaketrack.interface import SPEED_LOOP_INTERFACE as MEMORY

    path = make_policy_file(tmp_path / "memory.onnx", MEMORY, seed=3)
    args = fast_args(tmp_path, policy=str(path), duration=3.0, max_joint_speed=5.0)
    summary, code = build_and_run(args)
    assert code == 0 and summary["interface_hash"] == MEMORY.hash
    assert summary["obs_names"][-9:-1] == [f"previous_command_{i}" for i in range(1, 9)]
    info, cols, _, _ = read_recording(args.recording)
    run = cols["/loop/phase"][:, 0] == 1
    obs, commanded = cols["/policy/obs"][run], cols["/joints/commanded"][run]
    assert obs.shape[1] == 58
    memory = MEMORY.obs_slice("previous_command")
    assert memory == slice(49, 57)
    # each tick's observation holds the previous tick's command after the rate limit, in raw action units
    np.testing.assert_allclose(obs[1:, memory], commanded[:-1] / MEMORY.action_scale, atol=1e-5)
    assert np.abs(obs[1:, memory]).max() > 0.05  # the random policy moved


def test_a_policy_that_observes_the_loop_integral_is_given_the_loop_run_on_each_ticks_row(tmp_path):
    from testkit import make_policy_file

    from snaketrack.controller import PacedLoopIntegral
    from snaketrack.interface import SPEED_LOOP_INTERFACE as I  # noqa: E741 - the interface, as elsewhere

    path = make_policy_file(tmp_path / "integral.onnx", I, seed=3)
    args = fast_args(tmp_path, policy=str(path), duration=3.0, max_joint_speed=5.0)
    summary, code = build_and_run(args)
    assert code == 0 and summary["interface_hash"] == I.hash
    assert summary["obs_names"][-1] == "loop_integral"
    _, cols, _, _ = read_recording(args.recording)
    obs = cols["/policy/obs"][cols["/loop/phase"][:, 0] == 1]
    assert obs.shape[1] == 58
    # the recorded input is the paced loop replayed on the recorded rows, tick by tick, from a reset
    replay = PacedLoopIntegral(I)
    want = [replay.update(row) for row in obs[:, I.obs_slice("target_row")]]
    np.testing.assert_allclose(obs[:, -1], want, atol=1e-6)
    assert obs[-1, -1] > 0.01  # the target drew away from the random policy: the memory built up


def test_a_gait_policy_runs_its_gait_with_the_phase_and_command_it_keeps(tmp_path):
    from testkit import make_gait_policy_file

    from snaketrack.interface import GAIT_INTERFACE as I  # noqa: E741 - the interface, as elsewhere
    from snaketrack.interface import RowAverage

    path = make_gait_policy_file(tmp_path / "gait.onnx", seed=2)
    args = fast_args(tmp_path, policy=str(path), duration=3.0, max_joint_speed=5.0)
    summary, code = build_and_run(args)
    assert code == 0 and summary["interface_hash"] == I.hash
    assert summary["obs_names"][-4:] == ["gait_phase_1", "gait_phase_2", "gait_command_1", "gait_command_2"]
    _, cols, _, _ = read_recording(args.recording)
    obs = cols["/policy/obs"][cols["/loop/phase"][:, 0] == 1]
    assert obs.shape == (60, 85)
    phase_at, command_at = I.obs_slice("gait_phase").start, I.obs_slice("gait_command").start
    # the phase starts at 0 with the run and moves on omega x 0.05 s a tick
    phase = np.arange(len(obs)) * I.gait.omega * I.control_period_s
    np.testing.assert_allclose(obs[:, phase_at], np.sin(phase), atol=1e-5)
    np.testing.assert_allclose(obs[:, phase_at + 1], np.cos(phase), atol=1e-5)
    # the level and bias start still and stay in [-1, 1]; the random policy moved the level
    level, bias = obs[:, command_at], obs[:, command_at + 1]
    assert level[0] == -1.0 and bias[0] == 0.0
    assert np.abs(level).max() <= 1.0 and np.abs(bias).max() <= 1.0 and np.ptp(level) > 0.0
    # the row average replayed on the recorded rows, from the run's first row
    average = RowAverage(I)
    want = [average.update(r) for r in obs[:, I.obs_slice("target_row")]]
    np.testing.assert_allclose(obs[:, I.obs_slice("row_average")], want, atol=1e-5)


@pytest.mark.parametrize("register", ["PMAX", "VMAX", "TMAX"])
def test_a_scaling_register_changed_mid_run_stops_within_three_ticks(tmp_path, register):
    # A Damiao PMAX/VMAX/TMAX changed after the start-up check mis-scales every command and reply alike;
    # the guard re-reads one of the three on every joint after each tick's command, so the change is read
    # within 3 ticks (safety.register_check_every = 1) and the run stops with the register named.
    from snaketrack.hardware import damiao_registers as regs

    changed = {}

    def on_tick(loop, k, phase):
        if phase == 1 and k == 40:
            loop.sim.servos.set_register(
                5, regs.Register[register], 2 * loop.sim.servos.register(5, regs.Register[register])
            )
            changed["tick"] = k

    args = fast_args(tmp_path, policy="baseline", duration=10.0)
    summary, code = build_and_run(args, on_tick=on_tick)
    assert code == 1 and summary["fault"]
    assert f"ConfigMismatch: joint j5: register {register} changed during the run" in summary["stop_reason"]
    assert 0 <= summary["stop_tick"] - changed["tick"] <= 3
    assert summary["torque_off_tick"] - summary["stop_tick"] <= 1
    assert disable_ids(args.can_log) == set(range(1, 9))
