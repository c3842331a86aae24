"""Learning-curve figure: episode lengths are read against each run's own episode limit, and the random
policy is measured in the run's own training world."""

import dataclasses
import json

import numpy as np
import pandas as pd

import curves
from snaketrack.train.train_config import TrainConfig


def _fake_run(path, limit: int | None, **recorded) -> None:
    path.mkdir()
    if limit is not None:
        (path / "config.json").write_text(json.dumps({"train": {"max_episode_steps": limit, **recorded}}))
    steps = np.arange(1, 21) * 2048
    pd.DataFrame(
        {
            "time/total_timesteps": steps,
            "rollout/ep_rew_mean": np.linspace(20, 30, 20),
            "rollout/ep_len_mean": np.full(20, float(limit or 1000)),
            "tracking/mean_distance_error_m": np.linspace(1.0, 0.6, 20),
        }
    ).to_csv(path / "progress.csv", index=False)


def test_the_world_comes_from_the_runs_config(tmp_path):
    _fake_run(tmp_path / "short", 600, keep_weight=0.1, target_speed=[0.0, 0.45], pace="constant", unknown=1)
    _fake_run(tmp_path / "old", None)
    world = curves.run_train_config(tmp_path / "short")
    assert (world.max_episode_steps, world.keep_weight, world.target_speed, world.pace) == (
        600, 0.1, (0.0, 0.45), "constant"
    )  # fmt: skip
    assert curves.run_train_config(tmp_path / "old") == TrainConfig()
    assert TrainConfig().max_episode_steps == 1000


def test_the_random_policy_runs_in_the_given_world():
    short = dataclasses.replace(TrainConfig(), max_episode_steps=30, pace="constant")
    rnd = curves.random_policy_measures(episodes=2, config=short)
    assert 0 < rnd["episode_steps"] <= 30 and rnd["distance_error_m"] >= 0


def test_the_figure_is_written_for_runs_with_different_episode_limits(tmp_path):
    _fake_run(tmp_path / "short", 600)
    _fake_run(tmp_path / "long", 1000)
    out = tmp_path / "curves.png"
    argv = [str(tmp_path / "short"), str(tmp_path / "long"), "--out", str(out), "--random-episodes", "0"]
    assert curves.main(argv) == 0
    assert out.stat().st_size > 10_000
