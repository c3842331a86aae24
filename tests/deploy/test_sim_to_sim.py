"""Sim-to-sim: the shipped policy tracks as well through the deploy loop as in the training env.

The deploy path adds everything the training env leaves out: a 640 x 400 render area-averaged to the
policy's row instead of the ray-cast row, the MIT frames on the (virtual) CAN bus, the simulated servos'
command/reply timing, the safety layer and the start-up ramp.

The issue's bound: ATE within 20% of the training env's. Measured with the shipped policy (4.3M steps),
1200 steps, authors' pace: random seed 1 0.00435 (env) vs 0.00502 (deploy, +15%; this test), seed 2
0.00742 vs 0.00661 (-11%), seed 3 0.00560 vs 0.00590 (+5%), line 0.00459 vs 0.00523 (+14%); the loop
keeps the head about 0.08 m nearer (4.03 vs 3.96 m here). With MuJoCo's default sphere tessellation the
rendered ball gave 3-4% less red than the ray-cast one, and this test measured 0.00578 (+33%): see
``snaketrack.train.scene``. (The previous 3.0M file: random 0.0072 vs 0.0084, line 0.0062 vs 0.0072.)
(With one-period-old joint feedback, before the loop re-read the joints each tick, an earlier policy's
deploy ATE was twice its env ATE.)
"""

import pytest

from snaketrack.deploy.deploy_cli import DEFAULT_POLICY, DeployArgs, build_and_run
from snaketrack.deploy.policy_runner import OnnxPolicyController
from snaketrack.train.evaluation import run_episode
from snaketrack.train.metrics import ate

STEPS = 1200


@pytest.mark.skipif(
    not DEFAULT_POLICY.is_file(), reason="no shipped policy (snaketrack/policies/default.onnx)"
)
def test_shipped_policy_tracks_within_20_percent_of_its_env_ate_through_the_deploy_loop():
    trajectory = run_episode(OnnxPolicyController(DEFAULT_POLICY), "random", 1, pace="authors", steps=STEPS)
    assert trajectory.end_reason == "steps"
    env_ate = ate(trajectory.distance, trajectory.bearing)
    summary, code = build_and_run(
        DeployArgs(bus="sim", realtime=False, policy=str(DEFAULT_POLICY), track="random", track_seed=1,
                   pace="authors", duration=STEPS * 0.05, no_record=True)
    )  # fmt: skip
    assert code == 0 and summary["stop_reason"] == "duration reached" and summary["ticks"] == STEPS
    deploy_ate = summary["tracking"]["ate"]
    assert deploy_ate == pytest.approx(env_ate, rel=0.2), (env_ate, deploy_ate)
    assert summary["tracking"]["distance_mean"] == pytest.approx(float(trajectory.distance.mean()), abs=0.2)
    assert summary["tracking"]["distance_min"] > 2.0 and summary["tracking"]["distance_max"] < 6.5
