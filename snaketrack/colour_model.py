"""Frame to the policy's target row: the one path the simulated and the real camera both go through.

1. :func:`target_mask` classifies every pixel: is this the target? Both classifiers decide in HSV, which
   separates hue from brightness. The :class:`ColourModel` (the HSV box) takes a hue window around red
   (wrapping through 0/180), a minimum saturation and a minimum value: a dim red ball keeps its hue and
   saturation, so it stays the target however the scene is lit; an orange box, a wooden floor or skin
   differ in hue or saturation. The :class:`ColourLut` (a colour lookup table) takes, inside such a box,
   only the (hue, saturation, value) cells it learned as the target's: it can keep a ball's pale
   highlights while leaving out skin of a nearby hue, which no single box does. Calibration
   (``snaketrack calibrate``) chooses the classifier and its values for a camera.
2. :func:`coverage_row` area-averages the mask onto the policy's grid and returns the sampled row: each of
   its cells holds the share of the cell's area that the target covers, in [0, 1]. Light does not enter;
   a nearer target covers more of each cell, so distance stays observable.

:func:`extract_target_row` is the two in one (a BGR frame in, the row out). The simulator's ray-cast
camera (:class:`snaketrack.sim.cameras.RayCastRowCamera`) computes the coverage of the row's cells
directly, as a (1, grid.width) mask that :func:`coverage_row` passes through.

OpenCV's HSV for 8-bit images: hue in [0, 180) (2 degrees a unit), saturation and value in [0, 255].
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from snaketrack.interface import PAPER_INTERFACE, CameraGrid

HUE_UNITS = 180
"""OpenCV's 8-bit hue range: [0, 180), 2 degrees a unit."""


@dataclass(frozen=True)
class ColourModel:
    """The per-pixel target classifier: hue window, minimum saturation, minimum value (OpenCV HSV units).

    A pixel is the target when its hue h is inside [hue_low, hue_high] (when hue_low > hue_high the window
    wraps through 0, e.g. [170, 8] is red), its saturation is at least min_saturation and its value at
    least min_value.
    """

    hue_low: int = 170
    """First hue of the window, in [0, 180)."""
    hue_high: int = 10
    """Last hue of the window, in [0, 180); below hue_low when the window wraps through 0."""
    min_saturation: int = 110
    """Saturation (0-255) below which a pixel is not the target: greys, whites, pale skin, a grey floor."""
    min_value: int = 20
    """Value (0-255) below which a pixel is not the target: black, where hue means nothing."""

    def __post_init__(self):
        for name in ("hue_low", "hue_high"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 0 <= v < HUE_UNITS:
                raise ValueError(
                    f"colour model {name} must be a whole number in [0, {HUE_UNITS}), got {v!r}; "
                    "recalibrate with `snaketrack calibrate`"
                )
        for name in ("min_saturation", "min_value"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 0 <= v <= 255:
                raise ValueError(
                    f"colour model {name} must be a whole number in [0, 255], got {v!r}; "
                    "recalibrate with `snaketrack calibrate`"
                )

    @property
    def hue_width(self) -> int:
        """Number of hue units inside the window."""
        return (self.hue_high - self.hue_low) % HUE_UNITS + 1

    def hue_ranges(self) -> list[tuple[int, int]]:
        """The window as one or two inclusive [lo, hi] hue ranges without wrap."""
        if self.hue_low <= self.hue_high:
            return [(self.hue_low, self.hue_high)]
        return [(self.hue_low, HUE_UNITS - 1), (0, self.hue_high)]


@dataclass(frozen=True, eq=False)
class ColourLut:
    """The per-pixel target classifier as a lookup table over HSV cells, inside an HSV box (the gate).

    A pixel (h, s, v) is the target when the gate takes it and
    ``table[(h - gate.hue_low) % 180, s // sv_step, v // sv_step]`` is True. The gate's saturation and
    value bounds are multiples of sv_step, so the decision is one lookup per pixel in a table over every
    hue (180 x (256 // sv_step) ** 2 bytes, 184 kB at sv_step 8) with the gate folded in: its cost does not
    depend on what the frame shows. Made by :func:`snaketrack.calibration.lut_fit.fit_lut` from labelled
    target and background pixels (the Bayes colour classifier: a cell is the target's where the target's
    colour density there outweighs the background's, with a margin).
    """

    gate: ColourModel
    """The box every target pixel lies in (OpenCV HSV units)."""
    table: np.ndarray
    """Target cells, bool, shape (gate.hue_width, 256 // sv_step, 256 // sv_step): hue offset from
    gate.hue_low (1 unit, 2 deg, a cell), saturation bin, value bin."""
    sv_step: int = 8
    """Saturation and value units per cell (a power of two dividing 256)."""

    def __post_init__(self):
        if self.sv_step not in (1, 2, 4, 8, 16, 32):
            raise ValueError(f"colour table sv_step must be a power of two up to 32, got {self.sv_step!r}")
        bins = 256 // self.sv_step
        shape = (self.gate.hue_width, bins, bins)
        table = np.asarray(self.table)
        if table.shape != shape or table.dtype != bool:
            raise ValueError(
                f"colour table must be bool of shape {shape} (hue window x saturation x value cells), got "
                f"{table.dtype} {table.shape}; recalibrate with `snaketrack calibrate`"
            )
        g = self.gate
        if g.min_saturation % self.sv_step or g.min_value % self.sv_step:
            raise ValueError(
                f"colour table gate bounds must be multiples of sv_step {self.sv_step}, got saturation "
                f"{g.min_saturation} and value {g.min_value}; recalibrate with `snaketrack calibrate`"
            )
        table = table.copy()
        table.setflags(write=False)
        object.__setattr__(self, "table", table)
        every_hue = np.zeros((HUE_UNITS, bins, bins), np.uint8)
        gated = table.copy()
        gated[:, : g.min_saturation // self.sv_step] = False
        gated[:, :, : g.min_value // self.sv_step] = False
        every_hue[(g.hue_low + np.arange(g.hue_width)) % HUE_UNITS] = gated
        object.__setattr__(self, "_flat", every_hue.reshape(-1))

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, ColourLut)
            and self.gate == other.gate
            and self.sv_step == other.sv_step
            and np.array_equal(self.table, other.table)
        )

    __hash__ = None

    @property
    def cells(self) -> int:
        """Number of target cells."""
        return int(self.table.sum())


Classifier = ColourModel | ColourLut
"""Either per-pixel target classifier: what a calibration file holds and :func:`target_mask` takes."""


def check_frame_bgr(frame_bgr: np.ndarray) -> None:
    """Raise ValueError unless `frame_bgr` is a uint8 (H, W, 3) array with H, W >= 1."""
    if not isinstance(frame_bgr, np.ndarray) or frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3:
        shape = getattr(frame_bgr, "shape", None)
        raise ValueError(
            f"expected a BGR frame of shape (H, W, 3), got {type(frame_bgr).__name__} of shape {shape}"
        )
    if frame_bgr.dtype != np.uint8:
        raise ValueError(
            f"expected a uint8 frame, got dtype {frame_bgr.dtype}; convert with frame.astype(np.uint8)"
        )
    if frame_bgr.shape[0] == 0 or frame_bgr.shape[1] == 0:
        raise ValueError(f"expected a non-empty frame, got shape {frame_bgr.shape}")


def hsv_of(frame_bgr: np.ndarray) -> np.ndarray:
    """OpenCV HSV of a uint8 BGR frame, shape (H, W, 3) uint8."""
    check_frame_bgr(frame_bgr)
    return cv2.cvtColor(np.ascontiguousarray(frame_bgr), cv2.COLOR_BGR2HSV)


def mask_of_hsv(hsv: np.ndarray, model: Classifier) -> np.ndarray:
    """The classifier on an HSV image (H, W, 3) uint8: 1 where the target is, else 0, shape (H, W) uint8."""
    if isinstance(model, ColourLut):
        return _mask_of_lut(hsv, model)
    out = None
    for lo, hi in model.hue_ranges():
        part = cv2.inRange(hsv, (lo, model.min_saturation, model.min_value), (hi, 255, 255))
        out = part if out is None else cv2.bitwise_or(out, part)
    return (out > 0).astype(np.uint8)


def _mask_of_lut(hsv: np.ndarray, lut: ColourLut) -> np.ndarray:
    """The table's decision: one lookup per pixel in the every-hue table (the gate folded in)."""
    shift = lut.sv_step.bit_length() - 1
    bits = 8 - shift  # bits of a saturation or value bin
    cell = hsv[..., 0].astype(np.int32) << (2 * bits)
    cell |= (hsv[..., 1] >> shift).astype(np.int32) << bits
    cell |= hsv[..., 2] >> shift
    return lut._flat.take(cell, mode="wrap")


def target_mask(frame_bgr: np.ndarray, model: Classifier) -> np.ndarray:
    """Which pixels of a BGR uint8 frame (H, W, 3) are the target: shape (H, W) uint8, 1 = target."""
    return mask_of_hsv(hsv_of(frame_bgr), model)


def coverage_row(mask: np.ndarray, grid: CameraGrid = PAPER_INTERFACE.camera) -> np.ndarray:
    """The sampled row of a target mask on the policy's grid: the share of each cell the target covers.

    Args:
        mask: target coverage per pixel in [0, 1], shape (H, W) (a classifier's 0/1 mask, any frame size at
            least grid.width x grid.height, area-averaged to the grid with ``cv2.INTER_AREA``), or shape
            (1, grid.width): the row's cells already (what the ray-cast camera computes), passed through.
    Returns:
        float32, shape (grid.width,), in [0, 1].
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"expected a 2-D target mask (H, W), got shape {m.shape}")
    h, w = m.shape
    if (h, w) == (1, grid.width):
        return m[0].astype(np.float32, copy=False)
    if h < grid.height or w < grid.width:
        raise ValueError(f"frame {w}x{h} is smaller than the policy's {grid.width}x{grid.height} grid")
    m = m.astype(np.float32)
    if (h, w) != (grid.height, grid.width):
        m = cv2.resize(m, (grid.width, grid.height), interpolation=cv2.INTER_AREA)
    return np.clip(m[grid.row], 0.0, 1.0)


def extract_target_row(
    frame_bgr: np.ndarray, model: Classifier, grid: CameraGrid = PAPER_INTERFACE.camera
) -> np.ndarray:
    """Frame to the policy's target row: (H, W, 3) uint8 BGR -> (grid.width,) float32 coverage in [0, 1].

    Equal to ``coverage_row(target_mask(frame_bgr, model), grid)``, but only the pixel rows under the
    sampled row are classified (1/20 of a frame): ``INTER_AREA`` averages each cell over exactly those rows,
    the ones at the band's ends weighted by the share of them inside it.
    """
    check_frame_bgr(frame_bgr)
    h, w = frame_bgr.shape[:2]
    if h < grid.height or w < grid.width:
        raise ValueError(f"frame {w}x{h} is smaller than the policy's {grid.width}x{grid.height} grid")
    top, bottom = grid.row * h / grid.height, (grid.row + 1) * h / grid.height
    first, last = int(np.floor(top)), int(np.ceil(bottom))
    rows = np.arange(first, last)
    weights = np.minimum(rows + 1, bottom) - np.maximum(rows, top)  # share of each pixel row in the band
    band = target_mask(frame_bgr[first:last], model).astype(np.float32)
    line = (weights[:, None] * band).sum(axis=0, keepdims=True) / weights.sum()
    if w != grid.width:
        line = cv2.resize(line, (grid.width, 1), interpolation=cv2.INTER_AREA)
    return np.clip(line[0], 0.0, 1.0).astype(np.float32)
