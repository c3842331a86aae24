"""The ONNX policy runner: runs the file's graph, refuses a mismatched or corrupt file."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from testkit import make_policy_file

from snaketrack.controller import Sensed
from snaketrack.interface import PAPER_INTERFACE, RETIRED_INTERFACES
from snaketrack.onnx_policy import OnnxPolicyController
from snaketrack.policy_file import PolicyFileError, PolicyInterfaceMismatch


def _sensed(frame):
    return Sensed(0.0, np.full(8, 0.1), np.zeros(8), 0.2, frame)


def test_runs_and_returns_radians(policy_file):
    pol = OnnxPolicyController(policy_file)
    frame = np.zeros((400, 640, 3), np.uint8)
    frame[170:200, 300:340] = (0, 0, 230)  # red patch on the sampled row
    out = pol.act(_sensed(frame))
    assert out.shape == (8,) and np.all(np.abs(out) <= PAPER_INTERFACE.joint_limit_rad + 1e-6)
    row = pol.last_obs[PAPER_INTERFACE.obs_slice("target_row")]
    assert row.max() > 0.3 and row[:10].max() == 0.0
    # the ray-cast row's coverage as the evaluation passes it: taken as the row itself
    coverage = np.zeros((1, 32), np.float32)
    coverage[0, 20] = 0.4
    assert pol.act(Sensed(0.0, np.zeros(8), np.zeros(8), 0.0, None, coverage)).shape == (8,)
    np.testing.assert_array_equal(pol.last_obs[PAPER_INTERFACE.obs_slice("target_row")], coverage[0])


def test_refuses_a_policy_of_the_retired_red_intensity_row_and_says_why(tmp_path, policy_file):
    import onnx

    model = onnx.load(str(policy_file))
    for prop in model.metadata_props:
        if prop.key == "interface_hash":
            prop.value = next(iter(RETIRED_INTERFACES))
    old = tmp_path / "red_intensity.onnx"
    onnx.save(model, str(old))
    with pytest.raises(PolicyInterfaceMismatch, match="red intensity.*target coverage.*retrain"):
        OnnxPolicyController(old)
    # a demonstrator for fine-tuning may run it, explicitly
    teacher = OnnxPolicyController(old, allow_retired_interface=True)
    assert teacher.act(_sensed(np.zeros((400, 640, 3), np.uint8))).shape == (8,)


def test_refuses_interface_mismatch(tmp_path):
    other = dataclasses.replace(PAPER_INTERFACE, control_period_s=0.02, physics_timestep_s=0.01)
    path = make_policy_file(tmp_path / "other.onnx", interface=other)
    with pytest.raises(PolicyInterfaceMismatch, match="control_period_s"):
        OnnxPolicyController(path)


def test_refuses_corrupt_and_wrong_shape(tmp_path, policy_file):
    bad = tmp_path / "corrupt.onnx"
    bad.write_bytes(policy_file.read_bytes()[:200])
    with pytest.raises(PolicyFileError, match="not a readable ONNX"):
        OnnxPolicyController(bad)
    wrong = make_policy_file(tmp_path / "wrong.onnx", n_obs=40)
    with pytest.raises(PolicyFileError, match="expected float32"):
        OnnxPolicyController(wrong)
    with pytest.raises(PolicyFileError, match="does not exist"):
        OnnxPolicyController(tmp_path / "missing.onnx")
