"""hardware/mit_servo.dbc (DM4310 ranges, replies on the host id) and mit_servo_dm8009.dbc (the shipped
joint map: DM8009, replies on 0x11..0x18, the classic 6-byte layout on 0x000) describe the same frames as
the codec: cantools decodes our bytes to our values. damiao_registers.dbc describes the register protocol;
the committed capture of a start-up (tests/hardware/data/startup_handshake.log) decodes with them.

cantools is a dev dependency only (the robot install does not need it); the test skips without it.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snaketrack.hardware import damiao_registers as regs
from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.servo_config import load_servo_config

cantools = pytest.importorskip("cantools")

DBC_FILES = {"DM4310": "mit_servo.dbc", "DM8009": "mit_servo_dm8009.dbc"}
REPLY_IDS = {"DM4310": [0] * 8, "DM8009": list(range(0x11, 0x19))}
CAPTURE = Path(__file__).parent / "data" / "startup_handshake.log"


def _load(name: str):
    text = resources.files("snaketrack.hardware").joinpath(name).read_text()
    return cantools.database.load_string(text, database_format="dbc")


@pytest.fixture(scope="module", params=sorted(DBC_FILES))
def servo(request):
    return _load(DBC_FILES[request.param]), mit.SERVO_MODELS[request.param], REPLY_IDS[request.param]


@pytest.fixture(scope="module")
def db(servo):
    return servo[0]


@pytest.fixture(scope="module")
def model(servo):
    return servo[1]


@pytest.fixture(scope="module")
def reply_ids(servo):
    return servo[2]


@pytest.fixture(scope="module")
def registers_db():
    return _load("damiao_registers.dbc")


def test_dbc_lists_every_joint_and_the_replies(db, model, reply_ids) -> None:
    ids = {m.frame_id for m in db.messages}
    assert set(range(1, 9)) | set(reply_ids) <= ids
    for rid in set(reply_ids):
        reply = db.get_message_by_frame_id(rid)
        assert reply.get_signal_by_name("position").maximum == model.p_max
        assert reply.get_signal_by_name("velocity").maximum == model.v_max
        assert reply.get_signal_by_name("torque").maximum == model.t_max


def test_shipped_dbc_matches_the_shipped_joint_map(registers_db) -> None:
    cfg = load_servo_config()
    assert list(cfg.reply_ids) == REPLY_IDS["DM8009"]
    text = resources.files("snaketrack.hardware").joinpath("mit_servo_dm8009.dbc").read_text()
    assert "DM4310" not in text and "DM8009 field ranges" in text
    assert {m.frame_id for m in registers_db.messages} == {0x7FF, *range(0x11, 0x19)}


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
@given(p=finite, v=finite, t=finite, servo_id=st.integers(1, 8), status=st.sampled_from([0, 1, 8, 0xA, 0xD]))
def test_dbc_decodes_replies_like_the_codec(db, model, reply_ids, p, v, t, servo_id, status) -> None:
    reply = mit.MitReply(servo_id, p, v, t, status=mit.ServoStatus(status), t_mos=33.0, t_rotor=44.0)
    data = mit.encode_reply(reply, model)
    ours = mit.decode_reply(data, model)
    theirs = db.get_message_by_frame_id(reply_ids[servo_id - 1]).decode(data, decode_choices=False)
    assert theirs["servo_id"] == ours.servo_id and theirs["status"] == int(ours.status)
    for name in ("position", "velocity", "torque", "t_mos", "t_rotor"):
        assert theirs[name] == pytest.approx(getattr(ours, name), abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(p=finite, v=finite, t=finite, servo_id=st.integers(0, 0xFF))
def test_dbc_decodes_the_classic_layout_like_the_codec(p, v, t, servo_id) -> None:
    db = _load("mit_servo_dm8009.dbc")
    classic = mit.ServoModel("classic-dm8009", p_max=12.5, v_max=45.0, t_max=54.0, reply_format="classic")
    data = mit.encode_reply(mit.MitReply(servo_id, p, v, t), classic)
    ours = mit.decode_reply(data, classic)
    theirs = db.get_message_by_frame_id(0).decode(data)
    assert len(data) == 6 and theirs["servo_id"] == servo_id
    for name in ("position", "velocity", "torque"):
        assert theirs[name] == pytest.approx(getattr(ours, name), abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    rid=st.sampled_from(list(regs.Register)),
    value=st.floats(-1e6, 1e6, width=32),
    counts=st.integers(0, 2**32 - 1),
)
def test_register_dbc_decodes_like_the_codec(registers_db, rid, value, counts) -> None:
    v = counts if rid.is_integer else value
    data = regs.encode_write(3, rid, v)
    theirs = registers_db.get_message_by_frame_id(0x7FF).decode(data, decode_choices=False)
    assert theirs["servo_id"] == 3 and theirs["op"] == 0x55 and theirs["rid"] == int(rid)
    assert theirs[rid.name] == regs.decode(data).value


def test_captured_start_up_decodes_with_the_dbc(registers_db) -> None:
    mit_db = _load("mit_servo_dm8009.dbc")
    frames = list(can.LogReader(CAPTURE))
    stamps = [m.timestamp for m in frames]
    assert stamps == sorted(stamps) and len(frames) == 176
    decoded = []
    for m in frames:
        data = bytes(m.data)
        if m.arbitration_id == 0x7FF or (
            m.arbitration_id in range(0x11, 0x19) and regs.is_register_frame(data)
        ):
            msg = registers_db.get_message_by_frame_id(m.arbitration_id)
        else:
            msg = mit_db.get_message_by_frame_id(m.arbitration_id)
        if msg.name.startswith("Command_") and data[:7] == b"\xff" * 7:
            decoded.append((msg.name, {"special": data[7]}))
            continue
        decoded.append((msg.name, msg.decode(data)))
    names = [n for n, _ in decoded]
    # 1. every servo goes limp first and answers DISABLED
    assert names[:8] == [f"Command_j{i}" for i in range(1, 9)] and all(
        d["special"] == 0xFD for _, d in decoded[:8]
    )
    states = [d for n, d in decoded if n.startswith("Reply_j")]
    assert states[0]["status"] == "disabled" and states[0]["t_mos"] == 35 and states[0]["t_rotor"] == 40
    # 2. TIMEOUT written (0.1 s = 2000 x 50 us) and echoed, 3. the settings read back
    requests = [d for n, d in decoded if n == "Register_request"]
    answers = [d for n, d in decoded if n.startswith("Register_reply_")]
    assert len(requests) == len(answers) == 7 * 8
    assert [d["TIMEOUT"] for d in requests[:8]] == [2000] * 8 and all(
        d["op"] == "write" for d in requests[:8]
    )
    by_register: dict[int, list] = {}
    for d in answers:
        by_register.setdefault(d["rid"], []).append(d)
    assert [d["TIMEOUT"] for d in by_register[9]] == [2000] * 8
    assert sorted(d["ESC_ID"] for d in by_register[8]) == list(range(1, 9))
    assert sorted(d["MST_ID"] for d in by_register[7]) == list(range(0x11, 0x19))
    assert {d["CTRL_MODE"] for d in by_register[10]} == {1}
    assert {d["PMAX"] for d in by_register[21]} == {12.5}
    assert {d["VMAX"] for d in by_register[22]} == {45.0}
    assert {d["TMAX"] for d in by_register[23]} == {54.0}
    # 4. enable, one tick at zero, torque off: each servo's replies say enabled, then disabled
    specials = [d["special"] for n, d in decoded if "special" in d]
    assert specials == [0xFD] * 8 + [0xFC] * 8 + [0xFD] * 8
    ticks = [d for n, d in decoded if n.startswith("Command_") and "special" not in d]
    assert len(ticks) == 8 and all(
        abs(d["position"]) < 0.001 and d["kp"] == pytest.approx(20.0, abs=0.13) for d in ticks
    )
    assert [d["status"] for d in states[-8:]] == ["disabled"] * 8
    assert [d["status"] for d in states[8:24]] == ["enabled"] * 16
