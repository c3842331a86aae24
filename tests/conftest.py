"""Fixtures every test folder shares. ``tests/`` is on sys.path through this file, so shared helpers live
in ``testkit.py`` beside it."""

import pytest
from testkit import make_policy_file

# Headless rendering for every test that imports MuJoCo: snaketrack.sim chooses the OpenGL platform, which
# must happen before mujoco is first imported (it does not import MuJoCo itself).
import snaketrack.sim  # noqa: F401


@pytest.fixture
def policy_file(tmp_path):
    """A random-weight ONNX policy file with the exporter's metadata (see testkit.make_policy_file)."""
    return make_policy_file(tmp_path / "policy.onnx")
