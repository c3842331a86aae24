"""The joint map: the packaged snake config, mapping between joint and servo space, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.robot_description import joint_names
from snaketrack.hardware.servo_config import load_servo_config, parse_servo_config
from snaketrack.hardware.servo_errors import ConfigError
from snaketrack.task import TASK


def _minimal(**joint) -> dict:
    return {"joints": [{"name": "j1", "can_id": 1, **joint}, {"name": "j2", "can_id": 2}]}


def test_packaged_snake_config() -> None:
    cfg = load_servo_config()
    assert cfg.joint_names == tuple(joint_names()) == tuple(f"j{i}" for i in range(1, 9))
    assert [j.can_id for j in cfg.joints] == list(range(1, 9))
    assert list(cfg.reply_ids) == list(range(0x11, 0x19))  # one reply id per servo, not master id 0
    assert cfg.safety.servo_timeout_s == 0.1 and cfg.safety.temperature_stop_c == 75.0
    assert np.allclose(cfg.lower_rad, -math.pi / 2) and np.allclose(cfg.upper_rad, math.pi / 2)
    assert {j.model.name for j in cfg.joints} == {"DM8009"}
    assert cfg.bus.interface == "virtual"
    assert cfg.bus.reply_timeout_s < 0.01  # below the 100 Hz tick
    # stale: more than 2 exchanges in a row without a reply; the wall-clock bound is a generous backstop
    assert cfg.safety.max_missed_replies == 2 and cfg.safety.max_reply_age_s == 1.0


def test_sign_and_offset_map_both_ways() -> None:
    cfg = parse_servo_config(_minimal(sign=-1, offset_rad=0.3))
    q = np.array([0.5, -0.2])
    servo = cfg.joint_to_servo(q)
    assert np.allclose(servo, [-0.5 + 0.3, -0.2])
    assert np.allclose(cfg.servo_to_joint(servo), q)


def test_model_override_and_defaults() -> None:
    data = {
        "models": {"DM4310": {"v_max": 45.0}},
        "defaults": {"kp": 5.0},
        "joints": [{"name": "a", "can_id": 1}, {"name": "b", "can_id": 2, "model": "AK80-6", "kp": 7.0}],
    }
    cfg = parse_servo_config(data)
    assert cfg.joints[0].model.v_max == 45.0 and cfg.joints[0].model.p_max == 12.5
    assert cfg.joints[0].kp == 5.0 and cfg.joints[1].kp == 7.0
    assert cfg.joints[1].model.name == "AK80-6"


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"joints": []}, "no joints"),
        ({"joints": [{"name": "j1", "can_id": 1}, {"name": "j2", "can_id": 1}]}, "CAN ids must be unique"),
        ({"joints": [{"name": "j1", "can_id": 1}, {"name": "j1", "can_id": 2}]}, "names must be unique"),
        (_minimal(sign=2), "sign must be 1 or -1"),
        (_minimal(lower_rad=1.0, upper_rad=0.5), "must be below"),
        (_minimal(upper_rad=20.0), "outside"),
        (_minimal(offset_rad=12.0), "outside"),
        (_minimal(model="XYZ"), "unknown servo model"),
        (_minimal(kp=1e4), "kp/kd"),
        (_minimal(kpp=1.0), "unknown keys"),
        ({"bus": {"interface": "pcan"}, **_minimal()}, "bus.interface"),
        ({"bus": {"host_id": 1}, **_minimal()}, "host_id"),
        ({"joints": [{"name": "a", "can_id": 1}, {"name": "b", "can_id": 17}]}, "low 4 bits"),
        ({"bus": {"reply_timeout_s": 0.1}, "safety": {"max_reply_age_s": 0.05}, **_minimal()}, "must exceed"),
        (
            {
                "bus": {"reply_timeout_s": 0.2},
                "safety": {"max_reply_age_s": 0.5, "servo_timeout_s": 0.1},
                **_minimal(),
            },
            "servo_timeout_s",
        ),
        (
            {"safety": {"temperature_warn_c": 80.0, "temperature_stop_c": 70.0}, **_minimal()},
            "temperature_warn_c",
        ),
        (_minimal(kp_limit=600.0), "kp_limit must be in"),
        (_minimal(torque_limit_nm=-1.0), "torque_limit_nm must be in"),
        (_minimal(kp=30.0, kp_limit=25.0), "exceed kp_limit"),
        ({"models": {"DM4310": {"t_limit": 11.0}}, **_minimal()}, "t_limit"),
        ({"safety": {"max_missed_replies": 2.5}, **_minimal()}, "max_missed_replies must be a whole number"),
        ({"safety": {"max_missed_replies": -1}, **_minimal()}, r"max_missed_replies must be in 0\.\.1000"),
        ({"safety": {"max_missed_replies": 5000}, **_minimal()}, r"max_missed_replies must be in 0\.\.1000"),
        ({"safety": {"max_reply_age_s": math.nan}, **_minimal()}, "must be positive"),
    ],
)
def test_invalid_configs_are_rejected_with_the_field_named(data: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_servo_config(data)


def test_limits_default_from_the_model_and_can_be_set_per_joint() -> None:
    cfg = parse_servo_config(_minimal(torque_limit_nm=3.0, model="DM4310"))
    a, b = cfg.joints
    assert (a.kp_limit, a.kd_limit, a.velocity_limit_rad_s, a.torque_limit_nm) == (100.0, 2.5, 10.0, 3.0)
    assert b.torque_limit_nm == mit.SERVO_MODELS["DM4310"].t_limit == 7.0
    assert cfg.limit_array("torque_limit_nm").tolist() == [3.0, 7.0]
    assert cfg.lower_rad.tolist() == [-TASK.joint_limit_rad] * 2  # the task's joint limit by default


def test_load_from_file(tmp_path) -> None:
    path = tmp_path / "two.toml"
    path.write_text('[bus]\nchannel = "x"\n[[joints]]\nname = "j1"\ncan_id = 3\n')
    cfg = load_servo_config(path)
    assert cfg.bus.channel == "x" and cfg.joints[0].can_id == 3
    path.write_text("[[joints]\n")
    with pytest.raises(ConfigError):
        load_servo_config(path)


@pytest.mark.parametrize(
    "section,key,value",
    [
        ("bus", "reply_timeout_s", "fast"),
        ("joint", "can_id", "four"),
        ("joint", "kp", True),
        ("bus", "interface", 3),
        ("safety", "max_missed_replies", True),
        ("safety", "max_missed_replies", "2"),
    ],
)
def test_a_value_of_the_wrong_type_names_the_field(section, key, value):
    import copy
    from importlib import resources

    import tomllib

    from snaketrack.hardware.servo_config import parse_servo_config
    from snaketrack.hardware.servo_errors import ConfigError

    data = tomllib.loads(resources.files("snaketrack.hardware").joinpath("servos.toml").read_text())
    data = copy.deepcopy(data)
    (data[section] if section in ("bus", "safety") else data["joints"][0])[key] = value
    with pytest.raises(ConfigError, match=f"{key} = {value!r} should be"):
        parse_servo_config(data)
