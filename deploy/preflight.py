"""Checks that run before the torque goes on; each failure is a :class:`PreflightError` (exit code 2).

- :func:`check_arguments`: every command-line value in its range (rate, duration, sizes, track, ...), and
  the output files (:func:`check_outputs`: no existing file is replaced without ``--overwrite``).
- :func:`check_servo_map`: the joint map drives exactly the policy's joints, by count and by name.
- :func:`check_controller`: the controller, run once on a real observation (a camera frame and the servos'
  answer to a torque-off command, which moves nothing), returns ``num_joints`` finite joint targets.
- :func:`calibration_camera_warning`: the calibration file was made for another camera (size or name).

Nothing here enables a servo: a run that fails any check has sent no enable frame.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from snaketrack.controller import Sensed
from snaketrack.interface import PAPER_INTERFACE
from snaketrack.usage import UsageError


class PreflightError(UsageError):
    """Bad input found before the servos were enabled; the message says what to fix."""


def _finite_positive(name: str, value: float | None, unit: str) -> None:
    if value is None:
        return
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise PreflightError(f"{name} must be a finite number > 0 {unit}, got {value!r}")


def check_arguments(args, known_tracks: tuple[str, ...] | None = None) -> None:
    """Range-check a :class:`~snaketrack.deploy.deploy_cli.DeployArgs`. `known_tracks`: the simulated
    tracks (None: not checked, e.g. without MuJoCo)."""
    d = args.duration
    if not (isinstance(d, int | float) and (d == math.inf or (math.isfinite(d) and d > 0))):
        raise PreflightError(f"--duration must be > 0 seconds, or inf to run until Ctrl-C; got {d!r}")
    _finite_positive("--rate", args.rate, "(Hz)")
    if args.rate is not None and args.rate > 1000:
        raise PreflightError(f"--rate {args.rate} Hz is above 1000 Hz; the policy runs at "
                             f"{1 / PAPER_INTERFACE.control_period_s:.0f} Hz")  # fmt: skip
    w, h = args.camera_size
    if not (16 <= w <= 8192 and 10 <= h <= 8192):
        raise PreflightError(f"--camera-size must be WIDTH HEIGHT in px, 16-8192 x 10-8192; got {w} {h}")
    _finite_positive("--camera-fps", args.camera_fps, "(Hz)")
    if not (math.isfinite(args.ramp_s) and 0 <= args.ramp_s <= 30):
        raise PreflightError(f"--ramp-s must be 0-30 seconds, got {args.ramp_s!r}")
    _finite_positive("--max-joint-speed", args.max_joint_speed, "(rad/s)")
    _finite_positive("--search-after-s", args.search_after_s, "(s)")
    if not (
        args.search_timeout_s == math.inf
        or (math.isfinite(args.search_timeout_s) and args.search_timeout_s > 0)
    ):
        raise PreflightError(f"--search-timeout-s must be > 0 seconds or inf, got {args.search_timeout_s!r}")
    check_outputs(args)
    viewer = getattr(args, "viewer", None)
    if viewer is not None:
        from snaketrack.deploy.recording import viewer_url

        if not args.record:
            raise PreflightError("--viewer streams the recording: drop --no-record to use it")
        if viewer != "spawn":
            from snaketrack.deploy.recording import viewer_listening

            try:
                viewer_url(viewer)
            except ValueError as err:
                raise PreflightError(str(err)) from None
            if not viewer_listening(viewer, 3.0):
                raise PreflightError(
                    f"--viewer {viewer}: nothing listens there; start a viewer first (`rerun`, or `rerun "
                    "--serve-web` for a browser) or drop --viewer"
                )
    if args.bus == "sim" and known_tracks is not None and args.track not in known_tracks:
        raise PreflightError(
            f"unknown --track {args.track!r}; choose one of {', '.join(sorted(known_tracks))}"
        )


def check_outputs(args) -> None:
    """--recording and --can-log: writable, of a known type, and not an existing file unless --overwrite.
    Checked before anything is opened or sent; nothing is created here."""
    from snaketrack.deploy.output_paths import check_output_path
    from snaketrack.hardware.can_log import SUFFIXES

    overwrite = bool(getattr(args, "overwrite", False))
    if args.record and args.recording is not None:
        check_output_path(args.recording, "--recording", overwrite=overwrite, suffixes=(".rrd",))
    if args.can_log is not None:
        check_output_path(args.can_log, "--can-log", overwrite=overwrite, suffixes=SUFFIXES)
    if args.record and args.recording is not None and args.can_log is not None:
        if Path(args.recording).resolve() == Path(args.can_log).resolve():
            raise PreflightError("--recording and --can-log name the same file; give each its own")


def check_servo_map(joint_names: tuple[str, ...], expected: tuple[str, ...], source: str) -> None:
    """The servo map's joints (head to tail) must be the policy's, in count and by name."""
    names, expected = tuple(joint_names), tuple(expected)
    if len(names) != len(expected):
        raise PreflightError(
            f"the servo map {source} has {len(names)} joints ({', '.join(names)}); the policy drives "
            f"{len(expected)} ({', '.join(expected)}): fix [[joints]] in the servo map"
        )
    if names != expected:
        wrong = [
            f"{got!r} where {want!r} is expected"
            for got, want in zip(names, expected, strict=True)
            if got != want
        ]
        raise PreflightError(
            f"the servo map {source} names its joints differently from the policy's: {'; '.join(wrong)}. "
            f"The joints must be {', '.join(expected)}, head to tail"
        )


def check_controller(
    controller, frame: np.ndarray, position_rad, velocity_rad_s, head_speed: float
) -> np.ndarray:
    """Run `controller` once on a real observation; return its targets (rad, shape (num_joints,)) or raise.

    The controller is reset afterwards, so the run starts from a clean state."""
    n = PAPER_INTERFACE.num_joints
    sensed = Sensed(0.0, np.asarray(position_rad, dtype=float), np.asarray(velocity_rad_s, dtype=float),
                    float(head_speed), frame)  # fmt: skip
    try:
        out = np.asarray(controller.act(sensed), dtype=np.float64)
    except Exception as exc:  # noqa: BLE001 - any failure here is the controller's, found before torque on
        raise PreflightError(f"the controller {controller.name} failed on the first observation: "
                             f"{type(exc).__name__}: {exc}") from exc  # fmt: skip
    finally:
        controller.reset()
    if out.shape != (n,):
        raise PreflightError(f"the controller {controller.name} returned shape {out.shape} on the first "
                             f"observation; expected ({n},) joint targets (rad)")  # fmt: skip
    if not np.isfinite(out).all():
        raise PreflightError(f"the controller {controller.name} returned non-finite joint targets {out} on the "
                             "first observation (a broken policy file?); nothing was enabled")  # fmt: skip
    return out


def calibration_camera_warning(calibration, camera_name: str, frame_size: tuple[int, int]) -> str | None:
    """A warning when the calibration file was made for another camera than the one in use, else None.

    Compares the file's ``[camera]`` table (name, device, width, height) with the camera's name (e.g.
    "sim 640x400", "opencv 0") and the (width, height) (px) of the frames it delivers: a simulated
    calibration (device "mujoco:...") on a real camera or the other way round, and another frame size."""
    cam = getattr(calibration, "camera", None)
    if cam is None:
        return None
    problems = []
    w, h = frame_size
    if (cam.width, cam.height) != (w, h):
        same_shape = abs(cam.width / cam.height - w / h) < 0.02
        problems.append(f"made at {cam.width}x{cam.height} px, the camera delivers {w}x{h}"
                        + ("" if same_shape else " (another aspect ratio: the view differs)"))  # fmt: skip
    sim_file = str(getattr(cam, "device", "")).startswith("mujoco")
    if sim_file != camera_name.startswith("sim"):
        problems.append(f"made on {cam.name!r} ({getattr(cam, 'device', '?')}), running on {camera_name!r}")
    if not problems:
        return None
    return ("the calibration file was made for another camera: " + "; ".join(problems) +
            ". Check the colour model with `snaketrack calibrate` on this camera")  # fmt: skip
