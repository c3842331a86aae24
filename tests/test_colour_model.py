"""The frame-to-row path: the HSV classifier (hue window wrapping through red) and the coverage row."""

import cv2
import numpy as np
import pytest

from snaketrack.colour_model import ColourModel, coverage_row, extract_target_row, target_mask
from snaketrack.interface import PAPER_INTERFACE


def bgr_of_hsv(h, s, v):
    return cv2.cvtColor(np.array([[[h, s, v]]], np.uint8), cv2.COLOR_HSV2BGR)[0, 0]


@pytest.mark.parametrize(
    "hsv,is_target",
    [
        ((0, 220, 200), True),  # red
        ((178, 220, 200), True),  # red from the other side of the wrap
        ((5, 200, 35), True),  # a dimly lit red ball: low value, same hue and saturation
        ((15, 220, 230), False),  # orange
        ((165, 120, 230), False),  # pink
        ((0, 60, 200), False),  # pale skin-like pink, low saturation
        ((0, 220, 10), False),  # black: hue means nothing
        ((60, 220, 200), False),  # green
    ],
)
def test_the_classifier_decides_on_hue_saturation_and_value_not_on_brightness(hsv, is_target):
    model = ColourModel(hue_low=172, hue_high=8, min_saturation=150, min_value=25)
    frame = np.tile(bgr_of_hsv(*hsv), (4, 4, 1))
    assert bool(target_mask(frame, model).all()) is is_target


def test_a_window_without_wrap_and_its_width():
    m = ColourModel(hue_low=100, hue_high=120, min_saturation=0, min_value=0)
    assert m.hue_ranges() == [(100, 120)] and m.hue_width == 21
    assert ColourModel(hue_low=170, hue_high=9).hue_width == 20


def test_coverage_is_the_area_share_of_each_cell_on_the_sampled_row():
    grid = PAPER_INTERFACE.camera
    frame = np.full((400, 640, 3), 128, np.uint8)  # 20 x 20 px per cell
    row_top = grid.row * 20
    frame[row_top : row_top + 20, 100:110] = (0, 0, 230)  # half of cell 5 (px 100-119)
    frame[row_top : row_top + 5, 300:320] = (0, 0, 230)  # a quarter of cell 15, top rows only
    row = extract_target_row(frame, ColourModel())
    assert row.shape == (grid.width,) and row.dtype == np.float32
    assert row[5] == pytest.approx(0.5) and row[15] == pytest.approx(0.25)
    assert row.sum() == pytest.approx(0.75)


def test_the_row_does_not_change_with_the_light_on_the_target():
    frame = np.full((400, 640, 3), 128, np.uint8)
    rows = []
    for value in (40, 120, 250):  # a dim, a normal and a bright ball
        f = frame.copy()
        f[180:200, 300:340] = bgr_of_hsv(2, 230, value)
        rows.append(extract_target_row(f, ColourModel()))
    np.testing.assert_array_equal(rows[0], rows[1])
    np.testing.assert_array_equal(rows[1], rows[2])


def test_a_coverage_row_passes_through_and_bad_masks_are_refused():
    cells = np.linspace(0, 1, 32, dtype=np.float32)[None, :]
    np.testing.assert_array_equal(coverage_row(cells), cells[0])
    with pytest.raises(ValueError, match="smaller than the policy's 32x20 grid"):
        coverage_row(np.zeros((10, 16)))
    with pytest.raises(ValueError, match="2-D target mask"):
        coverage_row(np.zeros((20, 32, 3)))
    with pytest.raises(ValueError, match="uint8"):
        target_mask(np.zeros((20, 32, 3), np.float32), ColourModel())


def test_a_bad_model_names_the_field():
    with pytest.raises(ValueError, match="hue_low must be a whole number in \\[0, 180\\)"):
        ColourModel(hue_low=180)
    with pytest.raises(ValueError, match="min_saturation"):
        ColourModel(min_saturation=300)


@pytest.mark.parametrize("size", [(640, 400), (320, 200), (128, 80), (333, 217), (1280, 720), (32, 20)])
def test_the_row_from_the_band_equals_the_row_of_the_whole_mask(size):
    w, h = size
    rng = np.random.default_rng(w * h)
    frame = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    frame[rng.random((h, w)) < 0.3] = (10, 10, 230)  # red speckle over the whole frame
    model = ColourModel()
    np.testing.assert_allclose(
        extract_target_row(frame, model), coverage_row(target_mask(frame, model)), atol=2e-6
    )


def random_table(seed: int = 7):
    from snaketrack.colour_model import ColourLut

    rng = np.random.default_rng(seed)
    gate = ColourModel(hue_low=170, hue_high=12, min_saturation=40, min_value=24)
    table = rng.random((gate.hue_width, 32, 32)) < 0.4
    return ColourLut(gate, table, 8)


def test_a_colour_table_takes_exactly_its_cells_inside_its_gate():
    lut = random_table()
    rng = np.random.default_rng(8)
    frame = rng.integers(0, 256, (50, 70, 3), dtype=np.uint8)
    frame[:25] = cv2.cvtColor(  # half the frame inside the gate's hues
        np.stack([rng.integers(170, 193, (25, 70)) % 180, rng.integers(0, 256, (25, 70)),
                  rng.integers(0, 256, (25, 70))], axis=-1).astype(np.uint8), cv2.COLOR_HSV2BGR)  # fmt: skip
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV).reshape(-1, 3).astype(int)
    expected = []
    for h, s, v in hsv:
        offset = (h - 170) % 180
        inside = offset < lut.gate.hue_width and s >= 40 and v >= 24
        expected.append(inside and bool(lut.table[offset, s // 8, v // 8]))
    got = target_mask(frame, lut).reshape(-1).astype(bool)
    assert got.sum() > 100 and np.array_equal(got, np.array(expected))


@pytest.mark.parametrize("size", [(640, 400), (333, 217), (32, 20)])
def test_the_row_of_a_colour_table_from_the_band_equals_the_row_of_the_whole_mask(size):
    w, h = size
    rng = np.random.default_rng(w)
    frame = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    frame[rng.random((h, w)) < 0.3] = (10, 10, 230)
    lut = random_table()
    np.testing.assert_allclose(
        extract_target_row(frame, lut), coverage_row(target_mask(frame, lut)), atol=2e-6
    )


def test_a_bad_colour_table_is_refused_with_how_to_recalibrate():
    from snaketrack.colour_model import ColourLut

    gate = ColourModel(hue_low=170, hue_high=12, min_saturation=40, min_value=24)
    with pytest.raises(
        ValueError, match=r"colour table must be bool of shape \(23, 32, 32\).*snaketrack calibrate"
    ):
        ColourLut(gate, np.zeros((22, 32, 32), bool), 8)
    with pytest.raises(ValueError, match="sv_step must be a power of two"):
        ColourLut(gate, np.zeros((23, 32, 32), bool), 3)
    lut = ColourLut(gate, np.ones((23, 32, 32), bool), 8)
    assert lut.cells == 23 * 32 * 32 and lut == ColourLut(gate, np.ones((23, 32, 32), bool), 8)
    assert lut != ColourLut(gate, np.zeros((23, 32, 32), bool), 8)
