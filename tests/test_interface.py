import math

import numpy as np
import pytest

from snaketrack.interface import PAPER_INTERFACE, CameraGrid, PolicyInterface


def test_layout_is_the_papers_table_1():
    i = PAPER_INTERFACE
    assert i.obs_size == 49
    assert [f.name for f in i.fields] == ["joint_pos", "joint_vel", "head_speed", "target_row"]
    assert i.obs_slice("joint_pos") == slice(0, 8)
    assert i.obs_slice("joint_vel") == slice(8, 16)
    assert i.obs_slice("head_speed") == slice(16, 17)
    assert i.obs_slice("target_row") == slice(17, 49)
    with pytest.raises(KeyError, match="no observation field"):
        i.obs_slice("pixels")


def test_action_mapping_is_linear_to_plus_minus_90_deg_and_clips():
    i = PAPER_INTERFACE
    got = i.action_to_joint_targets([-1.5, -0.75, 0.0, 0.75, 1.5, 3.0, -9.0, 0.1])
    want = np.radians([-90, -45, 0, 45, 90, 90, -90, 6])
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_control_period_is_an_integer_number_of_physics_steps():
    assert PAPER_INTERFACE.physics_substeps == 4
    with pytest.raises(ValueError, match="integer multiple"):
        PolicyInterface(physics_timestep_s=0.015).physics_substeps  # noqa: B018


def test_pack_observation_orders_parts_and_checks_sizes():
    i = PAPER_INTERFACE
    parts = {
        "joint_pos": np.arange(8),
        "joint_vel": np.arange(8) + 10,
        "head_speed": 0.5,
        "target_row": np.ones(32),
    }
    obs = i.pack_observation(parts)
    assert obs.dtype == np.float32 and obs.shape == (49,)
    assert obs[i.obs_slice("joint_vel")][0] == 10 and obs[16] == 0.5 and obs[48] == 1.0
    with pytest.raises(ValueError, match="target_row.*31 values"):
        i.pack_observation({**parts, "target_row": np.ones(31)})
    with pytest.raises(ValueError, match="missing"):
        i.pack_observation({k: v for k, v in parts.items() if k != "head_speed"})


def test_hash_changes_with_the_interface():
    assert PolicyInterface().hash == PAPER_INTERFACE.hash
    assert PolicyInterface(control_period_s=0.1, physics_timestep_s=0.0125).hash != PAPER_INTERFACE.hash
    assert PolicyInterface(camera=CameraGrid(row=10)).hash != PAPER_INTERFACE.hash


def test_sampled_row_looks_2_9_degrees_up_on_a_level_camera():
    # docs/reference.md section 10: fovy 90 on 20 rows, row 10 (index 9) is half a pixel above the axis
    assert PAPER_INTERFACE.camera.row_elevation_deg == pytest.approx(math.degrees(math.atan(0.05)), abs=1e-9)
    assert PAPER_INTERFACE.camera.row_elevation_deg == pytest.approx(2.862, abs=1e-3)
