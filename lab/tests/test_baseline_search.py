"""The committed search result is what GaitParams defaults to; the search's parameter mapping round-trips."""

import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from snaketrack.controller import GaitParams
from snaketrack.interface import PAPER_INTERFACE
import baseline_search

RESULT = Path(__file__).resolve().parents[1] / "reports" / "baseline_search.json"


def test_gait_params_defaults_are_the_committed_search_winner():
    chosen = json.loads(RESULT.read_text())["chosen"]
    p = GaitParams()
    for f in fields(GaitParams):
        if f.name == "speed_filter_s":  # below one control period the filter is off: same controller
            assert chosen[f.name] < PAPER_INTERFACE.control_period_s and p.speed_filter_s == 0.0
        elif f.name == "coverage_cos_power":  # not searched: the baseline runs without the correction
            assert f.name not in chosen and p.coverage_cos_power == 0.0
        else:
            assert getattr(p, f.name) == pytest.approx(chosen[f.name], rel=1e-3), f.name


def test_search_space_round_trips_and_samples_stay_in_bounds():
    rng = np.random.default_rng(0)
    x = baseline_search._sample(rng)
    assert baseline_search._from_params(baseline_search._to_params(x)) == pytest.approx(x)
    for k, (lo, hi, _) in baseline_search.SPACE.items():
        assert lo <= x[k] <= hi
        assert lo <= baseline_search._perturb(rng, x)[k] <= hi
