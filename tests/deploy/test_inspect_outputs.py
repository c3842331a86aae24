"""inspect's outputs: a normal stop is an event, not a fault; CSV names carry units; nothing is overwritten."""

from __future__ import annotations

from pathlib import Path

import pytest
from deploykit import fast_args

from snaketrack.deploy import inspect_cli
from snaketrack.deploy.deploy_cli import build_and_run


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    args = fast_args(tmp_path_factory.mktemp("inspect"), policy="baseline", duration=1.0)
    _, code = build_and_run(args)
    assert code == 0
    return args.recording


def test_a_normal_stop_is_an_event_and_a_fault_stays_a_fault(recording) -> None:
    info, cols, faults, stored = inspect_cli.read_recording(recording)
    s = inspect_cli.summarize_recording(info, cols, faults, stored)
    assert s["faults"] == []
    assert s["events"][0].endswith("stop: duration reached") and "torque off" in s["events"][1]
    faulty = [*faults, (30, "ERROR", "stop: servos: StaleFeedback: j3")]
    s = inspect_cli.summarize_recording(info, cols, faulty, stored)
    assert s["faults"] == ["tick 30 ERROR: stop: servos: StaleFeedback: j3"] and len(s["events"]) == 2
    text = inspect_cli.format_report(s, recording)
    assert "faults     tick 30 ERROR" in text and "events     tick" in text


def test_csv_columns_say_their_units_and_an_existing_csv_is_kept(recording, tmp_path, capsys) -> None:
    out = tmp_path / "run.csv"
    assert inspect_cli.main([str(recording), "--csv", str(out), "--plot", str(tmp_path / "run.png")]) == 0
    header = out.read_text().splitlines()[0].split(",")
    for name in ("time_s", "joints_measured_j1_rad", "joints_velocity_j8_rad_s", "joints_temperature_c_j1",
                 "loop_compute_ms", "sim_distance_m", "sim_bearing_deg", "obs_joint_pos_1_rad",
                 "obs_head_speed_m_s", "obs_target_row_1", "policy_action_j3_rad"):  # fmt: skip
        assert name in header, name
    assert (tmp_path / "run.png").stat().st_size > 10_000
    before = out.read_bytes()
    assert inspect_cli.main([str(recording), "--csv", str(out)]) == 2
    assert "already exists; not overwriting it. Pass --overwrite" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert inspect_cli.main([str(recording), "--csv", str(out), "--overwrite"]) == 0
