"""The paced teacher's gain search: its sampler gives the shipped loop 2, and a candidate is scored on
validation tracks only."""

from __future__ import annotations

import numpy as np
import pytest

from snaketrack.controller import PACED_GAIT_PARAMS, PacedSpeedLoop
from paced_search import (
    CENTRE,
    PacedSearchConfig,
    rank,
    sample_setting,
    score_setting,
    teacher_of,
)
from snaketrack.train.select_policy import REPORT_SEEDS


def test_candidate_11_of_seed_1_is_paced_loop_2_and_its_steering():
    rng = np.random.default_rng(PacedSearchConfig().seed)
    chosen = [sample_setting(rng) for _ in range(11)][-1]
    loop, params = PacedSpeedLoop(), PACED_GAIT_PARAMS
    shipped = {k: getattr(loop, k) for k in ("amplitude_kd", "rate_filter_s", "amplitude_kp", "amplitude_ki",
                                              "amplitude_at_desired")}  # fmt: skip
    shipped |= {"steer_kp": params.steer_kp, "steer_ki": params.steer_ki}
    for name, value in shipped.items():  # the defaults are the candidate rounded to 3 significant digits
        assert value == pytest.approx(chosen[name], rel=5e-3), name
    assert teacher_of(chosen).loop.omega == loop.omega and teacher_of(CENTRE).loop.amplitude_kd == 1.0


def test_the_search_scores_on_validation_tracks_and_ranks_by_the_bars_then_the_ate():
    cfg = PacedSearchConfig()
    assert not set(cfg.mixed_seeds + cfg.pace_seeds) & REPORT_SEEDS
    small = PacedSearchConfig(
        mixed_seeds=(2001,), pace_seeds=(2001,), paces=(0.0,), mixed_steps=40, pace_steps=40
    )
    row = score_setting(CENTRE, small)
    assert row["runs"] == 2 and len(row["mixed"]) == 1 and row["mixed"][0]["kept"]
    m = row["mixed"][0]
    assert row["within_bar"] == int(abs(m["mean_m"] - 4.0) <= 0.15 and m["std_m"] <= 0.25)
    a = {"within_bar": 3, "pace_within": 3, "mean_ate": 0.009}  # the most runs within a bar wins ...
    b = {"within_bar": 4, "pace_within": 1, "mean_ate": 0.005}
    c = {"within_bar": 1, "pace_within": 4, "mean_ate": 0.004}  # ... then, with b, the lowest ATE
    assert rank([b, c, a]) == [a, c, b]
