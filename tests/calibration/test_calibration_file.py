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
        colour_model=ColourModel(**model) if model else ColourModel(0.031, 0.587),
        camera=CameraInfo("head cam", "cv2:0", 640, 480),
        made=Provenance(
            utc=datetime(2025, 3, 4, 5, 6, 7, tzinfo=timezone.utc),
            frame_count=12,
            sources=("shots/*.png", "more.png"),
            roi=(10, 20, 30, 40),
        ),
        separation=Separation(0.995, 0.0002, 0.97, 1234, 567890, 11, 12, 0.011, 0.587),
    )


def test_round_trip(tmp_path):
    cal = make_calibration()
    path = save_calibration(cal, tmp_path / "cam.toml")
    assert load_calibration(path) == cal
    text = path.read_text()
    assert 'format = "snaketrack-colour-calibration"' in text and "version = 1" in text
    no_roi = Calibration(
        cal.colour_model, cal.camera, Provenance(cal.made.utc, 1, ("a.png",)), cal.separation
    )
    assert load_calibration(save_calibration(no_roi, tmp_path / "no_roi.toml")) == no_roi


def test_never_overwrites_silently(tmp_path):
    path = save_calibration(make_calibration(), tmp_path / "cam.toml")
    before = path.read_text()
    with pytest.raises(FileExistsError, match="overwrite"):
        save_calibration(make_calibration(threshold=0.05, full_scale=0.5), path)
    assert path.read_text() == before
    save_calibration(make_calibration(threshold=0.05, full_scale=0.5), path, overwrite=True)
    assert load_calibration(path).colour_model == ColourModel(0.05, 0.5)


def test_shipped_default_for_the_simulated_camera():
    cal = default_calibration()
    assert default_colour_model() == cal.colour_model
    # close to the ColourModel() defaults training uses (0.02, 0.6)
    assert cal.colour_model.threshold == pytest.approx(ColourModel().threshold, abs=0.01)
    assert cal.colour_model.full_scale == pytest.approx(ColourModel().full_scale, abs=0.05)
    assert (cal.camera.width, cal.camera.height) == (160, 100)
    assert cal.separation.target_found >= 0.99 and cal.separation.background_taken <= 0.001
    assert cal.made.frame_count == cal.separation.frames_used == 30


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
        (lambda d: d.update(version=2), "version 2 is newer"),
        (lambda d: d.update(version=0), "version 0 is not supported"),
        (lambda d: d.pop("version"), "'version' should be a whole number"),
        (lambda d: d.update(extra={"a": 1}), r"unknown top-level fields \['extra'\]"),
        (lambda d: d.pop("colour_model"), "'colour_model' is missing"),
        (lambda d: d["colour_model"].pop("full_scale"), "'colour_model.full_scale' is missing"),
        (lambda d: d["colour_model"].update(threshold="low"), "'colour_model.threshold' should be a number"),
        (lambda d: d["colour_model"].update(threshold=True), "'colour_model.threshold' should be a number"),
        (
            lambda d: d["colour_model"].update(full_scale=1.5),
            r"'colour_model.full_scale' should be in \[0, 1\]",
        ),
        (lambda d: d["colour_model"].update(threshold=0.7), "threshold < full_scale"),
        (lambda d: d["colour_model"].update(gain=2.0), r"'colour_model' has unknown fields \['gain'\]"),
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
