"""The paced gait: the amplitude speed loop's arithmetic, its halt and restart, and what it holds in the sim."""

from __future__ import annotations

import numpy as np
import pytest

from snaketrack.controller import (
    GaitEquationController,
    PacedGaitController,
    PacedSpeedLoop,
    Sensed,
    serpentine_wave,
)
from snaketrack.interface import PAPER_INTERFACE

LOOP = PacedSpeedLoop(
    omega=4.0,
    amplitude_at_desired=0.2,
    amplitude_kp=0.5,
    amplitude_ki=0.1,
    amplitude_max=0.6,
    amplitude_stop=0.15,
    amplitude_start=0.3,
    amplitude_kd=0.0,
)
DT = 0.05


def test_the_amplitude_is_a0_plus_kp_e_plus_the_integral_and_is_clipped():
    c = PacedGaitController(LOOP)
    assert c._amplitude() == pytest.approx(0.2)
    c._update_speed(0.4, DT)  # integral 0.1 * 0.4 * 0.05 = 0.002
    assert c._amplitude() == pytest.approx(0.2 + 0.5 * 0.4 + 0.002)
    assert c._omega == 4.0
    c._update_speed(10.0, DT)
    assert c._amplitude() == pytest.approx(0.6)


def test_the_rate_term_adds_kd_times_the_filtered_rate_of_the_error_to_the_amplitude():
    from dataclasses import replace

    unfiltered = PacedGaitController(replace(LOOP, amplitude_kd=0.05, rate_filter_s=DT))  # filter gain 1
    unfiltered._update_speed(0.0, DT)
    unfiltered._update_speed(0.1, DT)  # rate 0.1 m / 0.05 s = 2 m/s; integral 0.1 * 0.1 * 0.05 = 0.0005
    assert unfiltered.memory_amplitude == pytest.approx(0.0005 + 0.05 * 2.0)
    assert unfiltered._amplitude() == pytest.approx(0.2 + 0.5 * 0.1 + 0.0005 + 0.1)
    filtered = PacedGaitController(replace(LOOP, amplitude_kd=0.05, rate_filter_s=2 * DT))  # gain 0.5
    filtered._update_speed(0.0, DT)
    filtered._update_speed(0.1, DT)  # error low-passed to 0.05: rate 1 m/s, low-passed to 0.5 m/s
    assert filtered.memory_amplitude == pytest.approx(0.0005 + 0.05 * 0.5)
    assert PacedGaitController(LOOP).memory_amplitude == 0.0  # kd 0: the memory is the integral alone


def test_a_small_wave_halts_holds_its_integral_and_restarts_only_above_the_start_amplitude():
    c = PacedGaitController(LOOP)
    c._update_speed(0.4, DT)  # integral 0.002
    c._update_speed(-0.2, DT)  # integral 0.001, amplitude 0.2 - 0.1 + 0.001 = 0.101 < 0.15: halt
    assert (c._amplitude(), c._omega, c._phase) == (0.0, 0.0, 0.0)
    c._update_speed(0.1, DT)  # 0.2 + 0.05 + 0.001 = 0.251: above the stop, below the start
    assert c._amplitude() == 0.0
    assert c._integral_amplitude == pytest.approx(0.001)  # held while halted
    c._update_speed(0.25, DT)  # 0.2 + 0.125 + 0.001 = 0.326 >= 0.3: the wave starts again
    assert c._amplitude() == pytest.approx(0.326)
    assert c._omega == 4.0


def _row_with_ball(width_px: int) -> np.ndarray:
    """A (1, 32, 3) BGR row, pure red over `width_px` columns centred on the optical axis, grey elsewhere."""
    row = np.full((1, 32, 3), 90, np.uint8)
    first = 16 - width_px // 2
    row[0, first : first + width_px] = (0, 0, 230)
    return row


def test_after_a_halt_the_wave_restarts_from_phase_zero_as_at_the_start_of_a_run():
    n = PAPER_INTERFACE.num_joints
    c = PacedGaitController(LOOP)
    near, nothing = _row_with_ball(8), np.full((1, 32, 3), 90, np.uint8)  # coverage 0.25: about 0.34 m
    for k in range(3):  # the wave runs (no target seen: the loop keeps the amplitude 0.2)
        c.act(Sensed(k * DT, np.zeros(n), np.zeros(n), 0.0, nothing))
    assert c._phase == pytest.approx(3 * LOOP.omega * DT)
    for k in range(3, 8):  # far too near: halted, every joint at the steering bias alone
        targets = c.act(Sensed(k * DT, np.zeros(n), np.zeros(n), 0.0, near))
        assert c._amplitude() == 0.0 and c._phase == 0.0
        assert np.ptp(targets) == pytest.approx(0.0, abs=1e-12)
    c.act(Sensed(8 * DT, np.zeros(n), np.zeros(n), 0.0, nothing))  # no target: the loop keeps its state
    assert c._phase == 0.0
    c._update_speed(1.0, DT)  # 0.2 + 0.5 + held integral >= 0.3: the wave starts again
    bias, amplitude = c._bias, c._amplitude()
    targets = c.act(Sensed(9 * DT, np.zeros(n), np.zeros(n), 0.0, nothing))
    expected = serpentine_wave(c.params, LOOP.omega * DT, n, amplitude) + bias
    np.testing.assert_allclose(targets, expected, atol=1e-12)


def test_the_paced_gait_holds_a_standing_and_a_walking_target_where_the_tuned_baseline_runs_at_the_first():
    from snaketrack.train.pace_table import pace_runs

    rows = pace_runs(PacedGaitController, (2001,), (0.0, 0.3), 1500)
    tuned = pace_runs(lambda: GaitEquationController(camera="raycast"), (2001,), (0.0,), 1500)
    standing, walking = rows
    assert standing["kept"] and walking["kept"]
    assert abs(standing["mean_after_settle_m"] - 4.0) <= 0.2 and standing["std_after_settle_m"] <= 0.3
    assert abs(walking["mean_after_settle_m"] - 4.0) <= 0.2
    # the frequency loop runs at nominal speed at 4 m, so it closes in on a standing target
    assert tuned[0]["mean_after_settle_m"] < 3.3
