"""Make the photographic calibration set ``tests/calibration/data/photo/``: real photographs with a shaded
red ball composited in, through the effects of a real camera, with the ball's true masks.

Backgrounds are the colour photographs that scikit-image ships inside its wheel (``skimage/data``:
astronaut, cat, coffee cup, Hubble deep field, stained tissue, motorcycle workshop, retina, rocket) and
matplotlib's ``grace_hopper.jpg``: skin, wood, cardboard, flags, an orange suit, a red cup and saucer.
Nothing is downloaded. Each of the :data:`SCENES` is one crop of one photograph, some with distractors of
colours close to the ball's painted on (orange, skin, dark red, pink, red-orange, or the ball's own red).
Every frame of a scene (:data:`FRAMES_PER_SCENE`, 320 x 200 pixels) moves the crop a little and puts the
ball somewhere else, then goes through, in this order (linear light unless said):

1. the ball (one per scene, sRGB about (200, 30, 30) varied by +-10): a sphere of radius 7-26 px, Lambert shading from a random light above, ambient 0.15-0.35,
   a Blinn-Phong specular highlight (exponent 20-80, strength 0.15-0.6) in the light's colour, 4 x 4
   supersampled edge;
2. blur: none, defocus (Gaussian, sigma 0.5-1.2 px) or motion (a line 3-5 px long at any angle);
3. exposure: the scene's (0.4x-1.6x) +-15% per frame, as a camera's auto exposure wanders, and the
   scene's white balance (red and blue gains 0.85-1.18, +-3% per frame), clipped at full scale
   (over-exposure);
4. sRGB gamma, sensor noise (Gaussian, sigma 1.5-5 of 255 per channel), 8 bits;
5. JPEG at quality 70-90 (OpenCV's default 4:2:0 chroma subsampling): the committed ``.jpg`` file is
   what the camera delivered.

The true mask (``<frame>_mask.png``, 255 where a pixel's centre lies on the ball's disc) is written beside
each frame. Run from the repository root (needs scikit-image, which only this script uses; the tests read
the committed files)::

    .venv/bin/pip install scikit-image
    .venv/bin/python tests/calibration/make_photo_set.py            # refuses to replace the folder
    .venv/bin/python tests/calibration/make_photo_set.py --overwrite
"""

from __future__ import annotations

import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

OUT = Path(__file__).resolve().parent / "data" / "photo"
SEED = 33
WIDTH, HEIGHT = 320, 200
"""Frame size (pixels)."""
FRAMES_PER_SCENE = 12
"""Frames of each scene: the evaluation calibrates on the even ones and tests on the odd ones."""
MARGIN = (16, 10)
"""How far (pixels) the crop moves between frames of a scene, right and down."""


@dataclass(frozen=True)
class Scene:
    """One background and what is painted on it."""

    name: str
    photo: str
    """File name in skimage/data, or "grace_hopper.jpg" (matplotlib's sample data)."""
    crop: tuple[int, int, int]
    """(x, y, width) in the photo's pixels; the height is width / 1.6."""
    distractors: tuple[str, ...] = ()
    """Kinds from :data:`DISTRACTORS`, painted at random places."""


DISTRACTORS = {
    # kind: (hue deg range, saturation range, value range) in sRGB HSV
    "orange": ((14.0, 24.0), (0.75, 0.95), (0.7, 0.95)),
    "skin": ((15.0, 28.0), (0.3, 0.5), (0.6, 0.9)),
    "dark_red": ((350.0, 358.0), (0.7, 0.9), (0.22, 0.38)),
    "pink": ((335.0, 350.0), (0.35, 0.55), (0.75, 0.95)),
    "red_orange": ((8.0, 12.0), (0.8, 0.92), (0.7, 0.9)),
    "ball_red": ((0.0, 4.0), (0.85, 0.9), (0.7, 0.8)),
}
"""Distractor colours: close to the ball's (hue 0-8 deg, saturation about 0.8-0.9) from every side; the
last is the ball's own red, which no colour classifier can tell from it."""

SCENES = (
    Scene("astronaut", "astronaut.png", (140, 0, 372)),
    Scene("astronaut_suit", "astronaut.png", (20, 250, 300)),
    Scene("cat", "chelsea.png", (0, 0, 451)),
    Scene("cat_skin", "chelsea.png", (60, 40, 330), ("skin", "pink")),
    Scene("coffee", "coffee.png", (0, 0, 600)),
    Scene("coffee_wood", "coffee.png", (420, 0, 180), ("orange",)),
    Scene("hubble", "hubble_deep_field.jpg", (100, 100, 700), ("dark_red", "orange")),
    Scene("tissue", "ihc.png", (0, 0, 512)),
    Scene("workshop", "motorcycle_left.png", (0, 0, 741)),
    Scene("workshop_shelves", "motorcycle_left.png", (0, 0, 330), ("skin",)),
    Scene("retina", "retina.jpg", (150, 300, 1100)),
    Scene("rocket", "rocket.jpg", (0, 0, 640), ("orange",)),
    Scene("hopper", "grace_hopper.jpg", (150, 120, 362)),
    Scene("hopper_flag", "grace_hopper.jpg", (0, 0, 300), ("dark_red", "skin")),
    Scene("tissue_pink", "ihc.png", (100, 150, 380), ("pink", "skin")),
    Scene("astronaut_red", "astronaut.png", (200, 0, 312), ("ball_red",)),
)


def photo_path(name: str) -> Path:
    if name == "grace_hopper.jpg":
        import matplotlib

        return Path(matplotlib.get_data_path()) / "sample_data" / name
    import skimage.data

    return Path(skimage.data.__file__).resolve().parent / name


def to_linear(bgr8: np.ndarray) -> np.ndarray:
    return (bgr8.astype(np.float64) / 255.0) ** 2.2


def to_srgb8(linear: np.ndarray) -> np.ndarray:
    return np.clip(linear, 0.0, 1.0) ** (1 / 2.2) * 255.0


def hsv_to_linear_bgr(hue_deg: float, sat: float, val: float) -> np.ndarray:
    px = np.array([[[hue_deg / 2.0, sat * 255.0, val * 255.0]]], np.float32)
    bgr = cv2.cvtColor(np.clip(px, 0, 255).astype(np.uint8), cv2.COLOR_HSV2BGR)[0, 0]
    return to_linear(bgr)


def supersampled(draw, shape: tuple[int, int], factor: int = 4) -> np.ndarray:
    """Coverage in [0, 1], shape (H, W), of a shape drawn by `draw(mask, factor)` at `factor` x resolution."""
    big = np.zeros((shape[0] * factor, shape[1] * factor), np.uint8)
    draw(big, factor)
    return cv2.resize(big.astype(np.float32) / 255.0, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)


def paint_distractors(base: np.ndarray, kinds, rng) -> tuple[np.ndarray, np.ndarray]:
    """The base (linear BGR) with shaded shapes of the given kinds; and where they are, (H, W) bool."""
    out, where = base.copy(), np.zeros(base.shape[:2], bool)
    h, w = base.shape[:2]
    for kind in kinds:
        for _ in range(2):
            (h0, h1), (s0, s1), (v0, v1) = DISTRACTORS[kind]
            colour = hsv_to_linear_bgr(rng.uniform(h0, h1) % 360, rng.uniform(s0, s1), rng.uniform(v0, v1))
            cx, cy = rng.uniform(0.1, 0.9) * w, rng.uniform(0.15, 0.85) * h
            ax, ay, angle = rng.uniform(10, 34), rng.uniform(8, 26), rng.uniform(0, 180)
            ellipse = rng.random() < 0.5

            def draw(m, f, cx=cx, cy=cy, ax=ax, ay=ay, angle=angle, ellipse=ellipse):
                if ellipse:
                    cv2.ellipse(m, (round(cx * f), round(cy * f)), (round(ax * f), round(ay * f)), angle, 0, 360,
                                255, -1)  # fmt: skip
                else:
                    box = cv2.boxPoints(((cx * f, cy * f), (2 * ax * f, 2 * ay * f), angle))
                    cv2.fillPoly(m, [np.round(box).astype(np.int32)], 255)

            cov = supersampled(draw, (h, w))
            ys, xs = np.mgrid[0:h, 0:w]
            shade = 0.65 + 0.45 * np.clip(
                1 - ((xs - cx + ax) ** 2 + (ys - cy + ay) ** 2) ** 0.5 / (3 * ax), 0, 1
            )
            out = out * (1 - cov[..., None]) + cov[..., None] * colour * shade[..., None]
            where |= cov > 0
    return out, where


def render_ball(shape, centre, radius, albedo, rng) -> tuple[np.ndarray, np.ndarray]:
    """(coverage (H, W) in [0, 1], linear BGR radiance (H, W, 3)) of a shaded ball of linear `albedo`."""
    h, w = shape
    f = 4
    ys, xs = np.mgrid[0 : h * f, 0 : w * f]
    dx = ((xs + 0.5) / f - centre[0]) / radius
    dy = ((ys + 0.5) / f - centre[1]) / radius
    r2 = dx**2 + dy**2
    inside = r2 < 1.0
    nz = np.sqrt(np.clip(1.0 - r2, 0.0, 1.0))
    elevation, azimuth = rng.uniform(0.3, 1.2), rng.uniform(-2.6, -0.5)  # light from above, left or right
    light = np.array(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
    )
    lambert = np.clip(dx * light[0] + dy * light[1] + nz * light[2], 0.0, 1.0)
    half = light + np.array([0.0, 0.0, 1.0])
    half /= np.linalg.norm(half)
    spec = np.clip(dx * half[0] + dy * half[1] + nz * half[2], 0.0, 1.0) ** rng.uniform(20, 80)
    ambient, strength = rng.uniform(0.15, 0.35), rng.uniform(0.15, 0.6)
    radiance = albedo * (ambient + (1 - ambient) * lambert)[..., None] + strength * spec[..., None]
    radiance = np.where(inside[..., None], radiance, 0.0)
    cov = cv2.resize(inside.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    colour = cv2.resize(radiance.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    colour = colour / np.maximum(cov, 1e-6)[..., None]
    return cov, colour


def true_mask(shape, centre, radius) -> np.ndarray:
    """Pixels whose centre lies on the ball's disc, (H, W) bool."""
    ys, xs = np.mgrid[0 : shape[0], 0 : shape[1]]
    return (xs + 0.5 - centre[0]) ** 2 + (ys + 0.5 - centre[1]) ** 2 < radius**2


def blurred(img: np.ndarray, rng) -> np.ndarray:
    kind = rng.choice(["none", "defocus", "motion"])
    if kind == "defocus":
        return cv2.GaussianBlur(img, (0, 0), rng.uniform(0.5, 1.2))
    if kind == "motion":
        length = int(rng.integers(3, 6))
        k = np.zeros((length, length), np.float32)
        k[length // 2, :] = 1.0
        rot = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), rng.uniform(0, 180), 1.0)
        k = cv2.warpAffine(k, rot, (length, length))
        return cv2.filter2D(img, -1, k / k.sum())
    return img


def scene_frames(scene: Scene, rng) -> list[tuple[bytes, np.ndarray]]:
    """(JPEG bytes, true mask (H, W) bool) of every frame of `scene`."""
    photo = cv2.imread(str(photo_path(scene.photo)), cv2.IMREAD_COLOR)
    if photo is None:
        raise SystemExit(
            f"cannot read {photo_path(scene.photo)}; install scikit-image (pip install scikit-image)"
        )
    x, y, cw = scene.crop
    ch = round(cw / 1.6)
    crop = photo[y : y + ch, x : x + cw]
    big = (WIDTH + MARGIN[0], HEIGHT + MARGIN[1])
    base = to_linear(cv2.resize(crop, big, interpolation=cv2.INTER_AREA))
    base, painted = paint_distractors(base, scene.distractors, rng)
    gains = np.array([rng.uniform(0.85, 1.18), 1.0, rng.uniform(0.85, 1.18)])  # B, G, R
    scene_exposure = rng.uniform(0.4, 1.6)
    albedo = to_linear(np.array([rng.uniform(20, 40), rng.uniform(22, 40), rng.uniform(190, 210)]))  # B, G, R
    out = []
    for _ in range(FRAMES_PER_SCENE):
        ox, oy = int(rng.integers(0, MARGIN[0] + 1)), int(rng.integers(0, MARGIN[1] + 1))
        frame = base[oy : oy + HEIGHT, ox : ox + WIDTH]
        taken = painted[oy : oy + HEIGHT, ox : ox + WIDTH]
        for _ in range(200):  # a place clear of the distractors, wholly inside the frame
            radius = rng.uniform(7, 26)
            centre = (
                rng.uniform(radius + 2, WIDTH - radius - 2),
                rng.uniform(radius + 2, HEIGHT - radius - 2),
            )
            if not (true_mask((HEIGHT, WIDTH), centre, radius + 4) & taken).any():
                break
        cov, colour = render_ball((HEIGHT, WIDTH), centre, radius, albedo, rng)
        linear = frame * (1 - cov[..., None]) + colour * cov[..., None]
        linear = blurred(linear.astype(np.float32), rng).astype(np.float64)
        exposure = scene_exposure * rng.uniform(0.85, 1.15)
        linear = linear * exposure * gains * rng.uniform(0.97, 1.03, 3)
        srgb = to_srgb8(linear) + rng.normal(0.0, rng.uniform(1.5, 5.0), linear.shape)
        img = np.clip(np.round(srgb), 0, 255).astype(np.uint8)
        ok, jpeg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(70, 91))])
        assert ok
        out.append((jpeg.tobytes(), true_mask((HEIGHT, WIDTH), centre, radius)))
    return out


def write_set(folder: Path = OUT, overwrite: bool = False) -> None:
    if folder.exists():
        if not overwrite:
            raise SystemExit(f"{folder} exists; pass --overwrite to replace it")
        shutil.rmtree(folder)
    rng = np.random.default_rng(SEED)
    for scene in SCENES:
        sub = folder / scene.name
        sub.mkdir(parents=True)
        for i, (jpeg, mask) in enumerate(scene_frames(scene, rng)):
            (sub / f"f{i}.jpg").write_bytes(jpeg)
            cv2.imwrite(
                str(sub / f"f{i}_mask.png"), mask.astype(np.uint8) * 255, [cv2.IMWRITE_PNG_BILEVEL, 1]
            )
    total = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    print(f"wrote {len(SCENES)} scenes x {FRAMES_PER_SCENE} frames to {folder} ({total / 1e6:.2f} MB)")


if __name__ == "__main__":
    write_set(overwrite="--overwrite" in sys.argv[1:])
