"""The shipped policy keeps its distance whatever the light: the rendered camera (render -> classifier ->
coverage, as on the robot) with every light scaled from 0.3x to 2x nominal. With the old red-intensity row
the same kind of policy kept 1.8 m at 0.4x and 5.0 m at 1.8x."""

import pytest

from snaketrack.onnx_policy import OnnxPolicyController
from snaketrack.policy_file import SHIPPED_POLICY
from snaketrack.train.lighting import LIGHT_SCALES, lighting_run

STEPS = 800
TRACK, SEED = "random", 3

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("scale", LIGHT_SCALES)
def test_the_kept_distance_does_not_follow_the_light(scale):
    run = lighting_run(OnnxPolicyController(SHIPPED_POLICY), scale, TRACK, SEED, STEPS, (320, 200))
    assert run["kept_to_end"] and run["in_view"] > 0.99, run
    assert run["distance_mean_m"] == pytest.approx(4.0, abs=0.2), run
