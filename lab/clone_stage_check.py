"""Check that the default recipe's clone stage still makes the shipped policy: run the stage for seed 1,
export it, and compare its ONNX graph with ``snaketrack/policies/default.onnx`` (byte for byte) and its
outputs on a fixed batch of observations. The shipped file is seed 1's clone (its selection kept it), so
this is `make policy` without the PPO stages, in about 4 minutes.

    .venv/bin/python lab/clone_stage_check.py /tmp/clone_check
"""

import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort

from snaketrack.policy_file import SHIPPED_POLICY
from snaketrack.train.export import export_onnx
from snaketrack.train.recipe_config import RECIPES
from snaketrack.train.recipe_learn import demonstrations


def main(out: Path) -> int:
    recipe = RECIPES["default"]
    c = recipe.clone
    demonstrations(recipe, out, 1, c.samples, c.action_noise, teacher_cos_power=c.teacher_cos_power,
                   teacher_gait=c.teacher_gait, teacher_spatial_freq=c.teacher_spatial_freq)  # fmt: skip
    made = export_onnx(out / "model.zip", out / "clone.onnx")
    same_graph = onnx.load(made).graph.SerializeToString() == onnx.load(SHIPPED_POLICY).graph.SerializeToString()
    rng = np.random.default_rng(0)
    a, b = ort.InferenceSession(str(made)), ort.InferenceSession(str(SHIPPED_POLICY))
    x = rng.normal(size=(256, a.get_inputs()[0].shape[-1])).astype(np.float32)
    x[:, 17:49] = rng.uniform(size=(256, 32))
    diff = float(np.abs(a.run(None, {"obs": x})[0] - b.run(None, {"obs": x})[0]).max())
    print(f"graph bytes identical: {same_graph}; max |diff| of the actions on 256 observations: {diff}")
    return 0 if same_graph and diff == 0.0 else 1


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/clone_check")))
