"""Sim-to-sim: the shipped policy tracks no worse through the deploy loop than in the training env.

The deploy path adds everything the training env leaves out: a 640 x 400 render area-averaged to the
policy's row instead of the ray-cast row, the MIT frames on the (virtual) CAN bus with their quantised
feedback, the simulated servos' command/reply timing, the safety layer and the start-up ramp. Both give
the policy the head speed it was trained on: the robot's own kinematic estimate from joint motion, computed
in the env from the simulated joints and in the deploy loop from the servos' feedback.

One run says little about the other. From the same state the two paths part within three ticks:
feedback quantised to 7e-5 rad grows to 0.007 rad and 0.6 rad/s by tick 3, because contact makes the
snake chaotic. One track's env ATE also varies with the initial joint angles alone, by 1.6-1.9x between
the best and worst start on tracks 1-3 (4.7x on track 12). So the env side of each comparison is its mean
over :data:`STARTS` initial joint-angle draws (:func:`snaketrack.train.evaluation.start_seeds`) on the
same track.

Checked on random tracks 1-3 (1200 steps, authors' pace): the run completes; the mean distance is within
0.2 m of the env's; on each track the deploy ATE is below the worst of the env's starts; pooled, it is at
most 10% above the env's mean over starts (the bound, from the side that matters on a robot) and
above half of it (both paths measure the same task: a loop that tracks twice as well as the env it was
trained in would mean a broken comparison).

Measured with the shipped file (58 inputs: the runner computes its previous command and the paced loop's
memory on both paths, and the graph holds the deadband): env mean over 8 starts 0.00444, 0.00516, 0.00491
(pooled 0.01451; worst starts 0.00475, 0.00577, 0.00538); deploy 0.00455, 0.00501, 0.00518 (pooled
0.01474, +1.6%); mean distance within 0.02 m of the env's on each track. The many-track comparison from
several starts is ``scripts/sim_to_sim.py`` (``reports/policy/sim_to_sim.md``); this test keeps the cheaper
one (3 loop runs).
"""

import numpy as np
import pytest

from snaketrack.deploy.deploy_cli import DEFAULT_POLICY, DeployArgs, build_and_run
from snaketrack.metrics import ate
from snaketrack.onnx_policy import OnnxPolicyController
from snaketrack.train.evaluation import run_episode, start_seeds

STEPS = 1200
SEEDS = (1, 2, 3)
STARTS = 8

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not DEFAULT_POLICY.is_file(), reason="no shipped policy (snaketrack/policies/default.onnx)"
    ),
]


@pytest.fixture(scope="module")
def runs() -> dict[int, dict]:
    """Per seed: the env's ATE from each start and its mean distance, and the deploy loop's summary."""
    out = {}
    for seed in SEEDS:
        env_ates, env_distance = [], None
        for start in start_seeds(seed, STARTS):
            trajectory = run_episode(
                OnnxPolicyController(DEFAULT_POLICY),
                "random",
                seed,
                pace="authors",
                steps=STEPS,
                start_seed=start,
            )
            assert trajectory.end_reason == "steps", (seed, start)
            env_ates.append(ate(trajectory.distance, trajectory.bearing))
            if start == seed:
                env_distance = float(trajectory.distance.mean())
        summary, code = build_and_run(
            DeployArgs(bus="sim", realtime=False, policy=str(DEFAULT_POLICY), track="random", track_seed=seed,
                       pace="authors", duration=STEPS * 0.05, record=False)
        )  # fmt: skip
        out[seed] = {
            "env_ates": env_ates,
            "env_distance_mean": env_distance,
            "code": code,
            "summary": summary,
        }
    return out


@pytest.mark.parametrize("seed", SEEDS)
def test_deploy_loop_runs_the_whole_track_and_keeps_the_distance(runs, seed: int):
    run = runs[seed]
    summary = run["summary"]
    assert run["code"] == 0 and summary["stop_reason"] == "duration reached" and summary["ticks"] == STEPS
    assert summary["tracking"]["distance_mean"] == pytest.approx(run["env_distance_mean"], abs=0.2)
    assert summary["tracking"]["distance_min"] > 2.0 and summary["tracking"]["distance_max"] < 6.5
    assert summary["tracking"]["ate"] <= max(run["env_ates"]), (run["env_ates"], summary["tracking"])


def test_shipped_policy_tracks_within_10_percent_above_its_env_ate_through_the_deploy_loop(runs):
    env_ate = sum(float(np.mean(r["env_ates"])) for r in runs.values())
    deploy_ate = sum(r["summary"]["tracking"]["ate"] for r in runs.values())
    per_seed = {
        s: (round(float(np.mean(r["env_ates"])), 5), round(r["summary"]["tracking"]["ate"], 5))
        for s, r in runs.items()
    }
    assert 0.5 * env_ate <= deploy_ate <= 1.1 * env_ate, per_seed
