"""The calibration file: round trip (HSV box and colour table), version 2 files still read, the shipped
default, refusing to overwrite, and each bad file."""

from __future__ import annotations

from datetime import datetime, timezone

import numpy as np
import pytest
import tomli_w

from snaketrack.calibration_file import (
    Calibration,
    CalibrationFileError,
    CalibrationFileNotFound,
    CameraInfo,
    ModelChoice,
    Provenance,
    Separation,
    default_calibration,
    default_colour_model,
    load_calibration,
    save_calibration,
    to_toml_dict,
)
from snaketrack.colour_model import ColourLut, ColourModel, target_mask


def make_calibration(**model) -> Calibration:
    return Calibration(
        colour_model=ColourModel(**model) if model else ColourModel(172, 8, 120, 25),
        camera=CameraInfo("head cam", "cv2:0", 640, 480),
        made=Provenance(
            utc=datetime(2025, 3, 4, 5, 6, 7, tzinfo=timezone.utc),
            frame_count=12,
            sources=("shots/*.png", "more.png"),
            roi=(10, 20, 30, 40),
        ),
        separation=Separation(
            0.995, 0.0002, 0.97, 0.0008, 1234, 567890, 11, 12, 1, "labels", 0.99, 0.0003, 11, 0.981, 0.997
        ),
        choice=ModelChoice("hsv-box", "the HSV box is enough"),
    )


def make_table() -> ColourLut:
    """A colour table: hue 170-10, a staircase in saturation and value (no box can hold it)."""
    gate = ColourModel(170, 10, 64, 32)
    table = np.zeros((gate.hue_width, 32, 32), bool)
    s, v = np.mgrid[0:32, 0:32]
    table[:, (s >= 8) & (v >= 4) & (s + v >= 30)] = True
    table[3] = False  # one hue left out
    return ColourLut(gate, table, 8)


def test_round_trip(tmp_path):
    cal = make_calibration()
    path = save_calibration(cal, tmp_path / "cam.toml")
    assert load_calibration(path) == cal
    text = path.read_text()
    assert 'format = "snaketrack-colour-calibration"' in text and "version = 4" in text
    assert (
        '[colour_model]\nkind = "hsv-box"\nhue_low = 172\nhue_high = 8\nmin_saturation = 120\nmin_value = 25\n'
        in text
    )
    assert 'measured_against = "labels"' in text and "held_out_target_found = 0.99" in text
    no_roi = Calibration(
        cal.colour_model, cal.camera, Provenance(cal.made.utc, 1, ("a.png",)), cal.separation
    )
    assert load_calibration(save_calibration(no_roi, tmp_path / "no_roi.toml")) == no_roi


def test_colour_table_round_trip_classifies_the_same(tmp_path):
    lut = make_table()
    cal = make_calibration()
    cal = Calibration(lut, cal.camera, cal.made, cal.separation, choice=ModelChoice("colour-table", "why"))
    path = save_calibration(cal, tmp_path / "lut.toml")
    text = path.read_text()
    assert 'kind = "colour-table"' in text and "[colour_table]\nsv_step = 8\ncells = " in text
    assert len(text) < 4000  # the table compresses: measured about 1 kB
    back = load_calibration(path)
    assert back == cal and isinstance(back.colour_model, ColourLut) and back.choice.kind == "colour-table"
    rng = np.random.default_rng(3)
    frame = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    assert np.array_equal(target_mask(frame, back.colour_model), target_mask(frame, lut))


def test_version_3_files_are_read_without_the_disc_band(tmp_path):
    doc = good_doc()
    doc["version"] = 3
    for key in ("disc_band_low", "disc_band_high"):
        doc["separation"].pop(key)
    sep = load_calibration(write_doc(tmp_path, doc)).separation
    assert sep.held_out_frames == 11 and np.isnan(sep.disc_band_low) and np.isnan(sep.disc_band_high)
    doc["separation"]["disc_band_low"] = 0.9  # a version 4 field in a version 3 file
    with pytest.raises(CalibrationFileError, match=r"'separation' has unknown fields \['disc_band_low'\]"):
        load_calibration(write_doc(tmp_path, doc))


def test_version_2_files_are_read(tmp_path):
    doc = good_doc()
    doc["version"] = 2
    doc["colour_model"].pop("kind")
    doc.pop("choice")
    for key in ("measured_against", "held_out_target_found", "held_out_background_taken", "held_out_frames",
                "disc_band_low", "disc_band_high"):  # fmt: skip
        doc["separation"].pop(key)
    cal = load_calibration(write_doc(tmp_path, doc))
    assert cal.version == 2 and cal.colour_model == ColourModel(172, 8, 120, 25) and cal.choice is None
    assert cal.separation.measured_against == "detection" and cal.separation.held_out_frames == 0
    doc["colour_model"]["kind"] = "hsv-box"  # a version 3 field in a version 2 file
    with pytest.raises(CalibrationFileError, match=r"'colour_model' has unknown fields \['kind'\]"):
        load_calibration(write_doc(tmp_path, doc))


def test_never_overwrites_silently(tmp_path):
    path = save_calibration(make_calibration(), tmp_path / "cam.toml")
    before = path.read_text()
    with pytest.raises(FileExistsError, match="overwrite"):
        save_calibration(make_calibration(hue_low=0, hue_high=9), path)
    assert path.read_text() == before
    save_calibration(make_calibration(hue_low=0, hue_high=9), path, overwrite=True)
    assert load_calibration(path).colour_model == ColourModel(0, 9)


def test_shipped_default_for_the_simulated_camera():
    cal = default_calibration()
    assert default_colour_model() == cal.colour_model
    m = cal.colour_model
    # made by snaketrack.sim.make_default_calibration from 72 frames spanning lights 0.3x-2x and the
    # training env's colour jitter: hue 162-16 (324-32 deg), value >= 12 (0.05); the search's saturation bound
    # 128 (0.50) lowered to 100 (0.39), where the rendered coverage is closest to the exact one (1.005)
    assert (m.hue_low, m.hue_high, m.min_saturation, m.min_value) == (162, 16, 100, 12)
    assert (cal.camera.width, cal.camera.height) == (160, 100)
    assert cal.separation.target_found == 1.0 and cal.separation.background_taken == 0.0
    assert cal.separation.frames_below_bar == 0
    assert cal.made.frame_count == cal.separation.frames_used == 72


def write_doc(tmp_path, doc: dict, name="bad.toml"):
    path = tmp_path / name
    path.write_text(tomli_w.dumps(doc))
    return path


def good_doc() -> dict:
    return to_toml_dict(make_calibration())


def test_missing_file(tmp_path):
    with pytest.raises(CalibrationFileNotFound, match=r"nothere\.toml.*snaketrack calibrate"):
        load_calibration(tmp_path / "nothere.toml")
    with pytest.raises(FileNotFoundError):  # also an ordinary FileNotFoundError
        load_calibration(tmp_path / "nothere.toml")


def test_malformed_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("format = 'snaketrack-colour-calibration'\n[colour_model\nthreshold = ")
    with pytest.raises(CalibrationFileError, match=r"broken\.toml: not valid TOML"):
        load_calibration(path)
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(CalibrationFileError, match="not valid TOML"):
        load_calibration(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(format="something-else"), "not a snaketrack colour calibration file"),
        (lambda d: d.update(version=5), "version 5 is newer"),
        (lambda d: d["colour_model"].update(kind="neural-net"), r"'colour_model.kind' should be one of"),
        (lambda d: d["colour_model"].update(kind="colour-table"), "'colour_table' is missing"),
        (
            lambda d: d["separation"].update(measured_against=1),
            "'separation.measured_against' should be a string",
        ),
        (lambda d: d.update(version=0), "version 0 is not supported"),
        (lambda d: d.pop("version"), "'version' should be a whole number"),
        (lambda d: d.update(extra={"a": 1}), r"unknown top-level fields \['extra'\]"),
        (lambda d: d.pop("colour_model"), "'colour_model' is missing"),
        (lambda d: d["colour_model"].pop("min_value"), "'colour_model.min_value' is missing"),
        (
            lambda d: d["colour_model"].update(hue_low="red"),
            "'colour_model.hue_low' should be a whole number",
        ),
        (lambda d: d["colour_model"].update(hue_low=True), "'colour_model.hue_low' should be a whole number"),
        (
            lambda d: d["colour_model"].update(hue_high=4.5),
            "'colour_model.hue_high' should be a whole number",
        ),
        (lambda d: d["colour_model"].update(hue_high=180), r"hue_high must be a whole number in \[0, 180\)"),
        (
            lambda d: d["colour_model"].update(min_saturation=300),
            r"min_saturation must be a whole number in \[0, 255\]",
        ),
        (
            lambda d: d["colour_model"].update(threshold=0.02),
            r"'colour_model' has unknown fields \['threshold'\]",
        ),
        (lambda d: d["camera"].update(width=0), "'camera.width' should be at least 1"),
        (lambda d: d["camera"].update(height=4.5), "'camera.height' should be a whole number"),
        (lambda d: d["made"].update(utc="yesterday"), "'made.utc' should be an ISO date-time"),
        (lambda d: d["made"].update(utc=datetime(2025, 1, 1)), "'made.utc' has no time zone"),
        (lambda d: d["made"].update(sources=[1, 2]), "'made.sources' should be a list of strings"),
        (lambda d: d["made"].update(roi=[1, 2, 3]), "'made.roi' should be a list of 4 whole numbers"),
        (
            lambda d: d["separation"].update(target_found=1.2),
            r"'separation.target_found' should be in \[0, 1\]",
        ),
        (lambda d: d["separation"].pop("frames_used"), "'separation.frames_used' is missing"),
        (
            lambda d: d["separation"].update(background_redness_quantile=0.2),
            r"'separation' has unknown fields \['background_redness_quantile'\]",
        ),
    ],
)
def test_bad_values_name_the_file_and_field(tmp_path, change, message):
    doc = good_doc()
    change(doc)
    path = write_doc(tmp_path, doc)
    with pytest.raises(CalibrationFileError, match=message) as err:
        load_calibration(path)
    assert str(path) in str(err.value)


def table_doc() -> dict:
    cal = make_calibration()
    return to_toml_dict(Calibration(make_table(), cal.camera, cal.made, cal.separation))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["colour_table"].update(data="not base64!"), "'colour_table.data' is not base64"),
        (lambda d: d["colour_table"].update(cells=7), r"'colour_table.cells' says 7 target cells"),
        (lambda d: d["colour_table"].update(sv_step=3), "'colour_table.sv_step' should be a power of two"),
        (lambda d: d["colour_model"].update(hue_high=12), r"'colour_table.data' holds \d+ bits, the table"),
        (lambda d: d["colour_model"].update(kind="hsv-box"), r"a \[colour_table\] with kind = 'hsv-box'"),
    ],
)
def test_bad_colour_tables_name_the_field(tmp_path, change, message):
    doc = table_doc()
    change(doc)
    path = write_doc(tmp_path, doc)
    with pytest.raises(CalibrationFileError, match=message) as err:
        load_calibration(path)
    assert str(path) in str(err.value)


def test_utc_as_iso_string_is_accepted(tmp_path):
    doc = good_doc()
    doc["made"]["utc"] = "2025-03-04T05:06:07Z"
    assert load_calibration(write_doc(tmp_path, doc)) == make_calibration()


def test_version_1_files_are_refused_with_how_to_recalibrate(tmp_path):
    """A file of the old redness model (format version 1) says why it is no longer read and what to run."""
    path = tmp_path / "head_cam.toml"
    path.write_text(
        'format = "snaketrack-colour-calibration"\nversion = 1\n\n[colour_model]\nthreshold = 0.03\n'
        "full_scale = 0.59\n"
    )
    with pytest.raises(CalibrationFileError) as err:
        load_calibration(path)
    message = str(err.value)
    assert message.startswith(f"{path}: calibration format version 1")
    assert "no longer read" in message and "share of each cell the target covers" in message
    assert "snaketrack calibrate 'shots/*.png' --out head_cam.toml --overwrite" in message
