"""The MIT codec: exact bytes, round trips within resolution, and no wild input yields a wrapped frame."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.servo_errors import InvalidCommand, MalformedFrame

DM4310 = mit.SERVO_MODELS["DM4310"]
AK80_6 = mit.SERVO_MODELS["AK80-6"]
MINI_CHEETAH = mit.ServoModel("mini-cheetah", p_max=12.5, v_max=65.0, t_max=18.0, reply_format="classic")


def test_mid_scale_zero_command_bytes() -> None:
    # pos 32767.5 -> 0x7FFF, vel/torque 2047.5 -> 0x7FF (truncated like the firmware), kp = kd = 0.
    for model in (DM4310, AK80_6):
        assert mit.encode_command(mit.MitCommand(), model).hex(" ") == "7f ff 7f f0 00 00 07 ff"


def test_known_command_bytes() -> None:
    # Worked by hand for DM4310 (p +-12.5, v +-30, t +-10, kp 0..500, kd 0..5):
    # p (1+12.5)*65535/25 = 35388.9 -> 0x8A3C; v (27.5)*4095/60 = 1876.9 -> 0x754;
    # kp 20*4095/500 = 163.8 -> 0x0A3; kd 0.5*4095/5 = 409.5 -> 0x199; t 11.5*4095/20 = 2354.6 -> 0x932.
    cmd = mit.MitCommand(position=1.0, velocity=-2.5, kp=20.0, kd=0.5, torque=1.5)
    assert mit.encode_command(cmd, DM4310).hex(" ") == "8a 3c 75 40 a3 19 99 32"


def test_full_scale_and_clamped_command_bytes() -> None:
    low = mit.MitCommand(position=-100.0, velocity=-1e9, kp=-5.0, kd=-1.0, torque=-1e30)
    assert mit.encode_command(low, DM4310).hex(" ") == "00 00 00 00 00 00 00 00"
    high = mit.MitCommand(position=100.0, velocity=1e9, kp=1e4, kd=99.0, torque=1e30)
    # kd is capped one code below full scale (0xFFE) so a command never spells a special frame.
    assert mit.encode_command(high, DM4310).hex(" ") == "ff ff ff ff ff ff ef ff"


def test_special_frames() -> None:
    assert mit.ENABLE_FRAME.hex(" ") == "ff ff ff ff ff ff ff fc"
    assert mit.DISABLE_FRAME.hex(" ") == "ff ff ff ff ff ff ff fd"
    assert mit.SET_ZERO_FRAME.hex(" ") == "ff ff ff ff ff ff ff fe"
    assert mit.CLEAR_FAULT_FRAME.hex(" ") == "ff ff ff ff ff ff ff fb"
    assert mit.classify_frame(mit.ENABLE_FRAME) is mit.FrameKind.ENABLE
    assert mit.classify_frame(mit.DISABLE_FRAME) is mit.FrameKind.DISABLE
    assert mit.classify_frame(mit.SET_ZERO_FRAME) is mit.FrameKind.SET_ZERO
    assert mit.classify_frame(mit.CLEAR_FAULT_FRAME) is mit.FrameKind.CLEAR_FAULT
    assert mit.classify_frame(bytes(8)) is mit.FrameKind.COMMAND
    with pytest.raises(MalformedFrame):
        mit.classify_frame(b"\xff" * 7)


def test_known_damiao_reply_decodes() -> None:
    # id 3 enabled; pos code 0x8000, vel 0x800, torque 0x7FF; 30 degC MOSFET, 40 degC rotor.
    reply = mit.decode_reply(bytes.fromhex("13 80 00 80 07 ff 1e 28"), DM4310)
    assert reply.servo_id == 3
    assert reply.status is mit.ServoStatus.ENABLED
    assert reply.position == pytest.approx(0x8000 * 25 / 65535 - 12.5, abs=1e-12)
    assert reply.velocity == pytest.approx(0x800 * 60 / 4095 - 30, abs=1e-12)
    assert reply.torque == pytest.approx(0x7FF * 20 / 4095 - 10, abs=1e-12)
    assert (reply.t_mos, reply.t_rotor) == (30.0, 40.0)


def test_known_damiao_reply_encodes() -> None:
    reply = mit.MitReply(
        servo_id=8, position=0.0, velocity=0.0, torque=0.0, status=mit.ServoStatus.COMMS_LOST
    )
    assert mit.encode_reply(reply, DM4310).hex(" ") == "d8 7f ff 7f f7 ff 00 00"


def test_classic_reply_layout() -> None:
    data = bytes.fromhex("05 7f ff 7f f7 ff")
    reply = mit.decode_reply(data, MINI_CHEETAH)
    assert reply.servo_id == 5
    assert reply.status is mit.ServoStatus.UNKNOWN
    assert reply.t_mos is None and reply.t_rotor is None and reply.error_code is None
    assert abs(reply.position) < MINI_CHEETAH.position.resolution
    assert mit.encode_reply(reply, MINI_CHEETAH) == data


def test_cubemars_reply_bytes() -> None:
    # AK manual V1.0.8: [id, pos 16, vel 12, current 12, temperature, error code]. Worked by hand for the
    # AK80-6 (p +-12.5, v +-76, t +-12): pos 0x9000 -> 36864 * 25 / 65535 - 12.5 = 1.5627 rad;
    # vel 0x700 -> 1792 * 152 / 4095 - 76 = -9.4837 rad/s; current 0x900 -> 2304 * 24 / 4095 - 12 = 1.5033 N m.
    data = bytes.fromhex("2a 90 00 70 09 00 2d 02")
    reply = mit.decode_reply(data, AK80_6)
    assert reply.servo_id == 0x2A
    assert reply.position == pytest.approx(36864 * 25 / 65535 - 12.5, abs=1e-12)
    assert reply.velocity == pytest.approx(1792 * 152 / 4095 - 76, abs=1e-12)
    assert reply.torque == pytest.approx(2304 * 24 / 4095 - 12, abs=1e-12)
    assert reply.t_rotor == 45.0 and reply.t_mos is None
    assert reply.error_code == 2 and mit.AkFault.describe(2) == "OVER_CURRENT"
    assert reply.status is mit.ServoStatus.UNKNOWN
    assert mit.encode_reply(reply, AK80_6) == data
    assert mit.AkFault.describe(0x77) == "UNKNOWN_0x77"


def test_reply_names_its_servo_by_full_id_byte_or_damiao_nibble() -> None:
    ak = mit.encode_reply(mit.MitReply(0x13, 0.0, 0.0, 0.0, t_rotor=30.0), AK80_6)
    dm = mit.encode_reply(mit.MitReply(3, 0.0, 0.0, 0.0, status=mit.ServoStatus.ENABLED), DM4310)
    assert mit.names_servo(ak, AK80_6, 0x13)
    assert not mit.names_servo(ak, AK80_6, 0x03) and not mit.names_servo(ak, AK80_6, 0x23)
    assert mit.names_servo(dm, DM4310, 3) and mit.names_servo(dm, DM4310, 0x13)  # all the nibble holds
    # "enabled, id 3" in Damiao bytes is also "id 0x13" in AK bytes: only the reply id (the CAN id) tells
    # them apart, which is why the bus routes on both and the config refuses mixed layouts on one reply id.
    assert mit.names_servo(dm, AK80_6, 0x13)
    assert not mit.names_servo(ak[:6], AK80_6, 0x13)  # wrong length


def test_model_limits_default_from_ranges_and_stay_inside_them() -> None:
    custom = mit.ServoModel("X", p_max=10.0, v_max=30.0, t_max=9.0)
    assert (custom.kp_limit, custom.kd_limit, custom.v_limit, custom.t_limit) == (100.0, 2.5, 10.0, 9.0)
    with pytest.raises(ValueError, match="t_limit"):
        mit.ServoModel("Y", p_max=10.0, v_max=30.0, t_max=9.0, t_limit=10.0)


@pytest.mark.parametrize("length", [0, 1, 5, 7, 9])
def test_wrong_length_reply_is_malformed(length: int) -> None:
    with pytest.raises(MalformedFrame):
        mit.decode_reply(bytes(length), DM4310)
    with pytest.raises(MalformedFrame):
        mit.decode_command(bytes(length), DM4310)


def test_unused_status_code_is_malformed() -> None:
    with pytest.raises(MalformedFrame, match="status code 0x5"):
        mit.decode_reply(bytes.fromhex("51 7f ff 7f f7 ff 00 00"), DM4310)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command_is_rejected(bad: float) -> None:
    for field in ("position", "velocity", "kp", "kd", "torque"):
        with pytest.raises(InvalidCommand):
            mit.encode_command(mit.MitCommand(**{field: bad}), DM4310)


def test_status_faults() -> None:
    assert not mit.ServoStatus.ENABLED.is_fault
    assert not mit.ServoStatus.DISABLED.is_fault
    assert all(mit.ServoStatus(c).is_fault for c in range(0x8, 0xF))


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
wild = st.floats(allow_nan=True, allow_infinity=True, width=64)
models = st.sampled_from([DM4310, AK80_6, MINI_CHEETAH])


def _fields(model: mit.ServoModel) -> tuple[mit.FieldRange, ...]:
    return (model.position, model.velocity, model.kp, model.kd, model.torque)


@given(model=models, p=finite, v=finite, kp=finite, kd=finite, t=finite)
def test_round_trip_within_resolution(model, p, v, kp, kd, t) -> None:
    cmd = mit.MitCommand(p, v, kp, kd, t)
    decoded = mit.decode_command(mit.encode_command(cmd, model), model)
    for field, sent, got, name in zip(
        _fields(model),
        (p, v, kp, kd, t),
        (decoded.position, decoded.velocity, decoded.kp, decoded.kd, decoded.torque),
        ("position", "velocity", "kp", "kd", "torque"),
        strict=True,
    ):
        # Truncation loses at most one step; kd's top code is withheld, which costs one more.
        tolerance = field.resolution * (2.0 if name == "kd" else 1.0) * (1 + 1e-9)
        assert abs(got - field.clamp(sent)) <= tolerance
        assert field.lo <= got <= field.hi


@given(model=models, p=wild, v=wild, kp=wild, kd=wild, t=wild)
def test_no_wild_input_yields_a_wrapped_or_special_frame(model, p, v, kp, kd, t) -> None:
    cmd = mit.MitCommand(p, v, kp, kd, t)
    if not all(math.isfinite(x) for x in (p, v, kp, kd, t)):
        with pytest.raises(InvalidCommand):
            mit.encode_command(cmd, model)
        return
    data = mit.encode_command(cmd, model)
    assert len(data) == 8
    assert mit.classify_frame(data) is mit.FrameKind.COMMAND
    decoded = mit.decode_command(data, model)
    # No wrap: the decoded value is on the same side of mid-scale as the clamped input.
    for field, sent, got in zip(
        _fields(model),
        (p, v, kp, kd, t),
        (decoded.position, decoded.velocity, decoded.kp, decoded.kd, decoded.torque),
        strict=True,
    ):
        assert field.lo <= got <= field.hi
        assert abs(got - field.clamp(sent)) <= 2 * field.resolution * (1 + 1e-9)


@given(model=models, a=wild, b=wild)
def test_position_code_is_monotonic(model, a, b) -> None:
    if not (math.isfinite(a) and math.isfinite(b)):
        return
    lo, hi = sorted((a, b))
    assert mit.float_to_uint(lo, model.position) <= mit.float_to_uint(hi, model.position)


@given(
    servo_id=st.integers(1, 15),
    status=st.sampled_from([s for s in mit.ServoStatus if s is not mit.ServoStatus.UNKNOWN]),
    p=finite,
    v=finite,
    t=finite,
)
def test_damiao_reply_round_trip(servo_id, status, p, v, t) -> None:
    reply = mit.MitReply(servo_id, p, v, t, status=status, t_mos=45.0, t_rotor=50.0)
    back = mit.decode_reply(mit.encode_reply(reply, DM4310), DM4310)
    assert back.servo_id == servo_id and back.status is status
    assert abs(back.position - DM4310.position.clamp(p)) <= DM4310.position.resolution * (1 + 1e-9)
    assert abs(back.velocity - DM4310.velocity.clamp(v)) <= DM4310.velocity.resolution * (1 + 1e-9)
    assert abs(back.torque - DM4310.torque.clamp(t)) <= DM4310.torque.resolution * (1 + 1e-9)
    assert (back.t_mos, back.t_rotor) == (45.0, 50.0)


@given(
    servo_id=st.integers(0, 0xFF),
    p=finite,
    v=finite,
    t=finite,
    temp=st.integers(0, 255),
    code=st.integers(0, 6),
)
def test_cubemars_reply_round_trip(servo_id, p, v, t, temp, code) -> None:
    reply = mit.MitReply(servo_id, p, v, t, t_rotor=float(temp), error_code=code)
    back = mit.decode_reply(mit.encode_reply(reply, AK80_6), AK80_6)
    assert back.servo_id == servo_id and back.error_code == code and back.t_rotor == float(temp)
    assert abs(back.position - AK80_6.position.clamp(p)) <= AK80_6.position.resolution * (1 + 1e-9)
    assert abs(back.torque - AK80_6.torque.clamp(t)) <= AK80_6.torque.resolution * (1 + 1e-9)
