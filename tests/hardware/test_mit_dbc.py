"""hardware/mit_servo.dbc (DM4310 ranges) and mit_servo_dm8009.dbc (DM8009, the shipped joint map's servo)
describe the same frames as the codec: cantools decodes our bytes to our values.

cantools is a dev dependency only (the robot install does not need it); the test skips without it.
"""

from __future__ import annotations

from importlib import resources

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snaketrack.hardware import mit_protocol as mit

cantools = pytest.importorskip("cantools")

DBC_FILES = {"DM4310": "mit_servo.dbc", "DM8009": "mit_servo_dm8009.dbc"}


@pytest.fixture(scope="module", params=sorted(DBC_FILES))
def servo(request):
    text = resources.files("snaketrack.hardware").joinpath(DBC_FILES[request.param]).read_text()
    return cantools.database.load_string(text, database_format="dbc"), mit.SERVO_MODELS[request.param]


@pytest.fixture(scope="module")
def db(servo):
    return servo[0]


@pytest.fixture(scope="module")
def model(servo):
    return servo[1]


def test_dbc_lists_every_joint_and_the_reply(db, model) -> None:
    assert {m.frame_id for m in db.messages} == set(range(0, 9))
    reply = db.get_message_by_frame_id(0)
    assert reply.get_signal_by_name("position").maximum == model.p_max
    assert reply.get_signal_by_name("velocity").maximum == model.v_max
    assert reply.get_signal_by_name("torque").maximum == model.t_max


finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(p=finite, v=finite, kp=finite, kd=finite, t=finite, joint=st.integers(1, 8))
def test_dbc_decodes_commands_like_the_codec(db, model, p, v, kp, kd, t, joint) -> None:
    data = mit.encode_command(mit.MitCommand(p, v, kp, kd, t), model)
    ours = mit.decode_command(data, model)
    theirs = db.get_message_by_frame_id(joint).decode(data, scaling=True, decode_choices=False)
    for name in ("position", "velocity", "kp", "kd", "torque"):
        assert theirs[name] == pytest.approx(getattr(ours, name), abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(p=finite, v=finite, t=finite, servo_id=st.integers(1, 15), status=st.sampled_from([0, 1, 8, 0xA, 0xD]))
def test_dbc_decodes_replies_like_the_codec(db, model, p, v, t, servo_id, status) -> None:
    reply = mit.MitReply(servo_id, p, v, t, status=mit.ServoStatus(status), t_mos=33.0, t_rotor=44.0)
    data = mit.encode_reply(reply, model)
    ours = mit.decode_reply(data, model)
    theirs = db.get_message_by_frame_id(0).decode(data, decode_choices=False)
    assert theirs["servo_id"] == ours.servo_id and theirs["status"] == int(ours.status)
    for name in ("position", "velocity", "torque", "t_mos", "t_rotor"):
        assert theirs[name] == pytest.approx(getattr(ours, name), abs=1e-9)
