"""The eval report cannot be fooled: beside the ATE it shows mean |d - 4 m|, the share within 3.5-4.5 m and
the time in view, and a run outside 2-6 m for more than 20% of its steps is marked not tracking, with no
ATE reduction claimed for it."""

import json
import math
import re

import numpy as np
import pytest

from snaketrack.task import TASK
from snaketrack.train.evaluation import END_STEPS, Trajectory
from snaketrack.train.report import (
    MAX_SHARE_OUTSIDE_PACE_BAND,
    NEAR_BAND_M,
    ate_reduction,
    summarize_run,
    terminal_report,
    tracking_measures,
    write_report,
)


def synthetic_run(controller: str, distance, bearing_deg, visible=None, track: str = "line") -> Trajectory:
    """A recorded run with the head at the origin heading +x and the target `distance` (m) away at the
    bearing `bearing_deg`; one body snapshot at step 0."""
    d = np.asarray(distance, float)
    b = np.radians(np.broadcast_to(np.asarray(bearing_deg, float), d.shape))
    n = d.size
    target = np.stack([d * np.cos(b), d * np.sin(b)], axis=1)
    return Trajectory(
        controller=controller, track=track, seed=1, pace="authors", camera="raycast", steps_requested=n,
        time=np.arange(1, n + 1) * 0.05, head_xy=np.zeros((n, 2)), target_xy=target, heading=np.zeros(n),
        distance=d, bearing=b, visible=np.ones(n, bool) if visible is None else np.asarray(visible, bool),
        snapshot_steps=np.array([0]), body_xy=np.zeros((1, 9, 2)), snapshot_target_xy=target[:1],
        end_reason=END_STEPS,
    )  # fmt: skip


def test_the_bands_come_from_the_task():
    assert TASK.desired_distance_m == 4.0 and TASK.pace_band_m == (2.0, 6.0)
    assert NEAR_BAND_M == (3.5, 4.5) and MAX_SHARE_OUTSIDE_PACE_BAND == 0.2


def test_the_new_columns_equal_hand_computed_values():
    d = [3.4, 3.5, 4.0, 4.5, 4.6, 6.5, 1.5, 4.2, 3.8, 4.0]
    visible = [1, 1, 1, 0, 1, 1, 1, 1, 0, 1]
    m = tracking_measures(np.array(d), np.array(visible, bool))
    # |d - 4|: 0.6 0.5 0 0.5 0.6 2.5 2.5 0.2 0.2 0 -> 7.6 / 10
    assert m["mean_abs_distance_error_m"] == pytest.approx(0.76)
    assert m["share_near_d_t"] == pytest.approx(0.6)  # 3.5 4.0 4.5 4.2 3.8 4.0 (both ends inside)
    assert m["time_in_view"] == pytest.approx(0.8)
    assert m["share_outside_pace_band"] == pytest.approx(0.2)  # 6.5 and 1.5
    assert m["tracking"] is True  # 20% is not more than 20%

    s = summarize_run(synthetic_run("c", d, 30.0, visible))
    assert s["mean_abs_distance_error_m"] == pytest.approx(0.76) and s["share_near_d_t"] == pytest.approx(0.6)
    assert s["time_in_view"] == pytest.approx(0.8) and s["steps_outside_2_6m"] == 2
    assert s["ate"] == pytest.approx(0.76 / 4 * 0.5)  # phi 30 deg of 60 throughout


def test_an_empty_run_is_not_tracking():
    m = tracking_measures(np.array([]), np.array([], bool))
    assert m["tracking"] is False and math.isnan(m["mean_abs_distance_error_m"])


def test_a_run_parked_at_6m_facing_the_target_is_not_tracking_and_gets_no_reduction(tmp_path):
    n = 600
    # 120 steps of approach at 4-5 m, then 480 steps parked just beyond 6 m, facing the target (phi = 0)
    parked = synthetic_run("policy:parked", np.r_[np.linspace(4.0, 5.0, 120), np.full(480, 6.05)], 0.0)
    baseline = synthetic_run("gait_equation", np.full(n, 4.3), 10.0)
    p, b = summarize_run(parked), summarize_run(baseline)
    assert p["ate"] == 0.0 < b["ate"] == pytest.approx(0.3 / 4 * 10 / 60)  # the ATE alone: "-100%"
    assert p["share_outside_pace_band"] == pytest.approx(0.8) and p["tracking"] is False
    assert p["mean_abs_distance_error_m"] == pytest.approx((0.5 * 120 + 2.05 * 480) / 600)
    assert p["share_near_d_t"] == pytest.approx(60 / 600)  # 4 + k / 119 <= 4.5 for k = 0..59
    assert b["tracking"] is True and b["share_near_d_t"] == 1.0
    assert ate_reduction(p, b) == "not tracking"
    assert ate_reduction(b, p) == "baseline not tracking"

    text = terminal_report([b, p])
    assert "+100%" not in text and "-100%" not in text
    ate_table = text.split("Averaged tracking error")[1].split("Beside the ATE")[0]
    last_row = re.split(r"\s{2,}", ate_table.strip().splitlines()[-1].strip())
    assert last_row == [
        "authors",
        "line",
        "1",
        "0.0125",
        "0.0000 (not tracking)",
        "not tracking",
        "RL ~50% lower",
    ]
    assert "NOT TRACKING (80% outside 2-6 m)" in text.split("Averaged tracking error")[0]  # Table 2 too

    doc = write_report([baseline, parked], tmp_path)
    md = (tmp_path / "report.md").read_text()
    assert "+100%" not in md and "| not tracking | RL ~50% lower |" in md
    assert "Not tracking: policy:parked on line (seed 1, pace authors): 80% of its steps outside 2-6 m." in md
    assert "| mean \\|d - 4 m\\| |" in md  # the bar is escaped, the table keeps its columns
    row = [line for line in md.splitlines() if line.startswith("| authors | policy:parked | line |")][-1]
    assert row.count(" | ") == 10  # 11 cells, as many as the header
    # (0.5 x 120 + 2.05 x 480) / 600 = 1.74 m; 60 of the approach's 120 steps are within 4.5 m: 10%
    assert row.endswith("| 600 | 1.74 m | 10% | 100% | 80% | 0.0000 | NOT TRACKING (80% outside 2-6 m) |")
    runs = json.loads((tmp_path / "report.json").read_text())["runs"]
    assert [r["tracking"] for r in runs] == [True, False] == [r["tracking"] for r in doc["runs"]]
    assert runs[1]["share_outside_pace_band"] == pytest.approx(0.8)
    assert doc["metric"]["near_band_m"] == [3.5, 4.5] and doc["metric"]["pace_band_m"] == [2.0, 6.0]


def test_a_tracking_run_keeps_its_reduction():
    baseline = summarize_run(synthetic_run("gait_equation", np.full(100, 4.4), 10.0))
    policy = summarize_run(synthetic_run("policy:good", np.full(100, 4.2), 10.0))
    assert ate_reduction(policy, baseline) == "-50%"  # 0.2 against 0.4 m at the same bearing
    assert ate_reduction(baseline, policy) == "+100%"


def test_the_short_summary_gives_the_ate_change_per_track():
    baseline = summarize_run(synthetic_run("gait_equation", np.full(600, 4.4), 10.0))
    policy = summarize_run(synthetic_run("policy:p", np.full(600, 4.1), 10.0))
    text = terminal_report([baseline, policy])
    summary = text.split("In short, per track")[1]
    row = next(ln for ln in summary.splitlines() if ln.startswith("policy:p"))
    # |d - 4| 0.1 against 0.4 m at the same bearing: the ATE is 75% lower
    assert re.split(r"\s{2,}", row.strip()) == ["policy:p", "line", "1", "4.10", "0.00", f"{policy['ate']:.4f}",
                                                "-75%", "0/1"]  # fmt: skip
