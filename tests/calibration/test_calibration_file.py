"""The calibration file: round trip, the shipped default, refusing to overwrite, and each bad file."""

from __future__ import annotations

from datetime import datetime, timezone

import pytest
import tomli_w

from snaketrack.calibration_file import (
    Calibration,
    CalibrationFileError,
    CalibrationFileNotFound,
    CameraInfo,
    Provenance,
    Separation,
    default_calibration,
    default_colour_model,
    load_calibration,
    save_calibration,
    to_toml_dict,
)
from snaketrack.colour_model import ColourModel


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
        separation=Separation(0.995, 0.0002, 0.97, 0.0008, 1234, 567890, 11, 12, 1),
    )


def test_round_trip(tmp_path):
    cal = make_calibration()
    path = save_calibration(cal, tmp_path / "cam.toml")
    assert load_calibration(path) == cal
    text = path.read_text()
    assert 'format = "snaketrack-colour-calibration"' in text and "version = 2" in text
    assert "[colour_model]\nhue_low = 172\nhue_high = 8\nmin_saturation = 120\nmin_value = 25\n" in text
    no_roi = Calibration(
        cal.colour_model, cal.camera, Provenance(cal.made.utc, 1, ("a.png",)), cal.separation
    )
    assert load_calibration(save_calibration(no_roi, tmp_path / "no_roi.toml")) == no_roi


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
        (lambda d: d.update(version=3), "version 3 is newer"),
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
