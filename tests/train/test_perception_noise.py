"""Perception randomization: each named term does what its docstring says to the row, with numbers."""

import numpy as np
import pytest

from snaketrack.train.perception_noise import (
    PerceptionDraw,
    PerceptionRandomization,
    RowCorruptor,
    sample_perception,
)


def ball_row(centre: int = 15, cover: float = 0.4) -> np.ndarray:
    row = np.zeros(32)
    row[centre : centre + 2] = cover
    return row


def corrupt(draw: PerceptionDraw, rows, seed: int = 0):
    c = RowCorruptor(draw, np.random.default_rng(seed))
    return [c(r) for r in rows]


def test_no_draw_changes_nothing():
    row = ball_row()
    (out,) = corrupt(PerceptionDraw(), [row])
    assert out is row


def test_frame_latency_delays_the_row_by_whole_steps():
    rows = [ball_row(c) for c in (5, 10, 15, 20)]
    out = corrupt(PerceptionDraw(frame_latency_steps=1), rows)
    np.testing.assert_allclose(out[0], rows[0])  # nothing older yet
    for k in (1, 2, 3):
        np.testing.assert_allclose(out[k], rows[k - 1])


def test_missed_pixels_only_ever_lower_the_coverage_by_at_most_the_share():
    rows = [ball_row()] * 200
    out = np.array(corrupt(PerceptionDraw(missed_share=0.3), rows))
    ratio = out[:, 15] / 0.4
    assert ratio.min() >= 0.7 - 1e-6 and ratio.max() <= 1.0
    assert ratio.mean() == pytest.approx(0.85, abs=0.03)
    assert (out[:, :15] == 0).all()


def test_blur_spreads_coverage_to_the_neighbours_and_keeps_the_total():
    (out,) = corrupt(PerceptionDraw(blur=0.4), [ball_row()])
    np.testing.assert_allclose(out[14], 0.2 * 0.4)
    np.testing.assert_allclose(out[15], 0.6 * 0.4 + 0.2 * 0.4)
    assert out.sum() == pytest.approx(0.8)


def test_blur_at_the_rows_ends_loses_what_spreads_beyond_them():
    (out,) = corrupt(PerceptionDraw(blur=0.4), [ball_row(centre=0)])
    np.testing.assert_allclose(out[:3], [0.6 * 0.4 + 0.2 * 0.4, 0.6 * 0.4 + 0.2 * 0.4, 0.2 * 0.4])
    assert out.sum() == pytest.approx(0.8 - 0.2 * 0.4)  # a fifth of cell 0's share went beyond the edge
    (out,) = corrupt(PerceptionDraw(blur=0.4), [ball_row(centre=30)])
    np.testing.assert_allclose(out[29:], [0.2 * 0.4, 0.6 * 0.4 + 0.2 * 0.4, 0.6 * 0.4 + 0.2 * 0.4])


def test_noise_touches_covered_cells_only():
    out = np.array(corrupt(PerceptionDraw(coverage_noise_std=0.03), [ball_row()] * 300))
    assert (out[:, :15] == 0).all() and (out[:, 17:] == 0).all()
    assert out[:, 15].std() == pytest.approx(0.03, rel=0.2)


def test_spurious_blobs_appear_at_their_rate_with_one_or_two_cells():
    empty = [np.zeros(32)] * 2000
    out = np.array(corrupt(PerceptionDraw(spurious_blob_rate=0.05), empty))
    with_blob = out.max(axis=1) > 0
    assert with_blob.mean() == pytest.approx(0.05, abs=0.015)
    widths = (out[with_blob] > 0).sum(axis=1)
    assert set(widths) <= {1, 2} and out[with_blob].max() <= 0.3


def test_draws_stay_in_their_ranges():
    cfg = PerceptionRandomization()
    rng = np.random.default_rng(1)
    draws = [sample_perception(cfg, rng) for _ in range(200)]
    assert {d.frame_latency_steps for d in draws} == {0, 1}
    assert all(0 <= d.missed_share <= 0.3 and 0 <= d.blur <= 0.4 for d in draws)
    assert all(0 <= d.coverage_noise_std <= 0.03 and 0 <= d.spurious_blob_rate <= 0.03 for d in draws)


def test_training_without_perception_noise_draws_the_clean_row_and_keeps_the_physics():
    from snaketrack.train.perception_noise import NO_PERCEPTION_NOISE
    from snaketrack.train.train_config import TrainConfig, env_config

    randomization = env_config(TrainConfig(randomize=True, perception_noise=False)).randomization
    assert randomization.perception == NO_PERCEPTION_NOISE
    assert randomization.wheel_friction[0] < randomization.wheel_friction[1]  # the physics still drawn
    rng = np.random.default_rng(2)
    rows = [ball_row(centre=c) for c in (3, 15, 28)] * 20
    for _ in range(5):
        draw = sample_perception(NO_PERCEPTION_NOISE, rng)
        assert draw == PerceptionDraw()
        np.testing.assert_array_equal(np.stack(corrupt(draw, rows)), np.stack(rows))
    default = env_config(TrainConfig(randomize=True)).randomization.perception
    assert default.missed_share == (0.0, 0.3) and default.spurious_blob_rate[1] > 0
