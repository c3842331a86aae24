"""The perfect-sensing comparison runs and measures what it says."""

import numpy as np

from sensing_bound import baseline_estimate_error, perfect_sensing_run


def test_perfect_sensing_run_tracks_and_reports_finite_measures():
    r = perfect_sensing_run(seed=11, steps=200, speed_gain=2.0, steer_gain=1.0)
    assert r["steps"] == 200
    assert np.isfinite([r["ate"], r["distance_error_m"], r["bearing_error_deg"]]).all()
    assert r["distance_error_m"] < 2.0 and r["bearing_error_deg"] < 30.0


def test_the_baselines_row_estimate_is_close_but_noisy():
    r = baseline_estimate_error(seed=11, steps=200)
    assert r["steps"] == 200
    assert abs(r["estimate_bias"]) < 0.15 and 0.01 < r["estimate_std"] < 0.3


def test_holding_the_head_joint_steadies_the_head_and_slows_the_snake():
    from sensing_bound import open_loop_speed

    v_free, swing_free = open_loop_speed(False, steps=120)
    v_held, swing_held = open_loop_speed(True, steps=120)
    assert swing_held < 0.5 * swing_free
    assert v_held < 0.5 * v_free and v_free > 0.2
