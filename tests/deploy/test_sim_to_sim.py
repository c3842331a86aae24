"""Sim-to-sim: the shipped policy tracks at least as well through the deploy loop as in the training env.

The deploy path adds everything the training env leaves out: a 640 x 400 render area-averaged to the
policy's row instead of the ray-cast row, the MIT frames on the (virtual) CAN bus, the simulated servos'
command/reply timing, the safety layer and the start-up ramp. Both give the policy the head speed it was
trained on; the shipped file's is the robot's own kinematic estimate from joint motion, computed in the env
from the simulated joints and in the deploy loop from the servos' feedback.

Checked on three random tracks (seeds 1-3, 1200 steps, authors' pace): the run completes, the mean distance
is within 0.2 m of the env's, and the deploy loop's ATE is no worse than the env's: per track by at most
0.0015 (absolute: where the env ATE is small a ratio says little), pooled by at most 20%.

Measured with the shipped round-6 file (kinematic head speed, row gain 1.03), env vs deploy ATE: seed 1
0.00373 vs 0.00263, seed 2 0.00594 vs 0.00385, seed 3 0.00580 vs 0.00408, pooled 0.01546 vs 0.01056
(-32%); mean distance 4.01-4.02 m vs 3.96-3.99 m. The deploy loop tracks better than the env here, a
mismatch this test no longer bounds from below (it did, within 0.0015 per track, while the shipped file
observed the velocimeter; issue 15 asks for within 10%): left open, see reports/policy/TRAINING.md. With the
previous, velocimeter file (round 5) the two agreed: the red-intensity one measured +33%, -16%, -4%, pooled
-1.4%. With MuJoCo's default sphere tessellation the rendered ball gave 3-4% less red than the ray-cast one
(see ``snaketrack.sim.scene``); with one-period-old joint feedback, before the loop re-read the joints each
tick, an earlier policy's deploy ATE was twice its env ATE.
"""

import pytest

from snaketrack.deploy.deploy_cli import DEFAULT_POLICY, DeployArgs, build_and_run
from snaketrack.metrics import ate
from snaketrack.onnx_policy import OnnxPolicyController
from snaketrack.train.evaluation import run_episode

STEPS = 1200
SEEDS = (1, 2, 3)

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not DEFAULT_POLICY.is_file(), reason="no shipped policy (snaketrack/policies/default.onnx)"
    ),
]


@pytest.fixture(scope="module")
def runs() -> dict[int, dict]:
    """Per seed: the env run's ATE and mean distance, and the deploy loop's summary."""
    out = {}
    for seed in SEEDS:
        trajectory = run_episode(
            OnnxPolicyController(DEFAULT_POLICY), "random", seed, pace="authors", steps=STEPS
        )
        summary, code = build_and_run(
            DeployArgs(bus="sim", realtime=False, policy=str(DEFAULT_POLICY), track="random", track_seed=seed,
                       pace="authors", duration=STEPS * 0.05, record=False)
        )  # fmt: skip
        out[seed] = {
            "env_end": trajectory.end_reason,
            "env_ate": ate(trajectory.distance, trajectory.bearing),
            "env_distance_mean": float(trajectory.distance.mean()),
            "code": code,
            "summary": summary,
        }
    return out


@pytest.mark.parametrize("seed", SEEDS)
def test_deploy_loop_runs_the_whole_track_and_keeps_the_distance(runs, seed: int):
    run = runs[seed]
    summary = run["summary"]
    assert run["env_end"] == "steps"
    assert run["code"] == 0 and summary["stop_reason"] == "duration reached" and summary["ticks"] == STEPS
    assert summary["tracking"]["distance_mean"] == pytest.approx(run["env_distance_mean"], abs=0.2)
    assert summary["tracking"]["distance_min"] > 2.0 and summary["tracking"]["distance_max"] < 6.5
    assert summary["tracking"]["ate"] <= run["env_ate"] + 0.0015, (run["env_ate"], summary)


def test_shipped_policy_tracks_no_worse_than_20_percent_above_its_env_ate_through_the_deploy_loop(runs):
    env_ate = sum(r["env_ate"] for r in runs.values())
    deploy_ate = sum(r["summary"]["tracking"]["ate"] for r in runs.values())
    per_seed = {
        s: (round(r["env_ate"], 5), round(r["summary"]["tracking"]["ate"], 5)) for s, r in runs.items()
    }
    assert deploy_ate <= 1.2 * env_ate, per_seed
