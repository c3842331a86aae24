"""``snaketrack deploy``: run the control loop on the robot, the mock bus or the simulated robot.

The main job (simulated robot behind the mock CAN bus, the shipped policy or the baseline, random track)::

    snaketrack deploy --bus sim --track random --duration 60 --no-realtime

writes ``logs/deploy_sim_random_<controller>_<time>.rrd`` and prints the run's summary. On the robot::

    snaketrack deploy --bus socketcan --channel can0 --camera 0 --policy snaketrack/policies/default.onnx \
        --calibration calibration.toml --duration 120
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import signal
import sys
import threading
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

DEFAULT_POLICY = Path(str(resources.files("snaketrack") / "policies" / "default.onnx"))
"""The shipped policy; the baseline runs when it does not exist."""


EXAMPLES = """examples:
  snaketrack deploy --bus sim --track random --duration 60 --no-realtime  # simulated, lockstep
  snaketrack deploy --bus sim --track zigzag --duration inf   # until Ctrl-C (a normal stop)
  snaketrack deploy --bus sim --viewer spawn                  # also watch it live in rerun's viewer
  snaketrack deploy --bus virtual --camera clip.mp4 --no-record   # simulated servos, a video
  snaketrack deploy --bus socketcan --channel can0 --camera 0 --calibration cam.toml --duration 120

exit codes:
  0  normal stop (duration reached, Ctrl-C or SIGTERM, end of the video file, search timed out)
  1  fault (servo, camera, controller output; the torque went off)
  2  bad input (nothing was enabled, no file was written or replaced)"""


@dataclass(frozen=True)
class DeployArgs:
    """Run the control loop: camera -> policy -> CAN servos at the policy's rate, with a safe stop."""

    bus: Literal["sim", "virtual", "socketcan"] = "sim"
    """sim: the MuJoCo snake behind simulated CAN servos; virtual: simulated servos without MuJoCo (a
    camera device or file is needed); socketcan: the real robot."""
    channel: str | None = None
    """CAN channel; unset: can0 for socketcan, a per-process name for sim and virtual."""
    servo_config: Path | None = None
    """Joint map TOML; unset: the packaged hardware/servos.toml."""
    camera: str = "sim"
    """sim (the rendered head camera; --bus sim only), a device index (0), a video file or a stream URL."""
    camera_size: tuple[int, int] = (640, 400)
    """Camera resolution WIDTH HEIGHT (px); keep 16:10 for the 32 x 20 grid."""
    camera_fps: float | None = None
    """Frame rate to request from a real camera (Hz); unset: the device's."""
    policy: str = "default"
    """An exported .onnx policy, 'baseline' (gait equation), or 'default' (the shipped
    snaketrack/policies/default.onnx if it exists, else the baseline)."""
    calibration: Path | None = None
    """Colour calibration TOML from `snaketrack calibrate`; unset: the packaged model of the simulated camera."""
    track: str = "random"
    """Target track of the simulated robot: random, line, wave, zigzag."""
    track_seed: int = 1
    """Seed of the random track."""
    target_bearing: float = 0.0
    """Where the simulated target starts: this far (rad, + left) off the robot's heading, 4 m away (another
    start on the same track; sim-to-sim compares the loop and the env over several)."""
    pace: Literal["authors", "constant"] = "authors"
    """Target pace: authors (moves only while 2-6 m away) or constant (always 0.3 m/s)."""
    duration: float = 60.0
    """Run time (s) after the start-up ramp; inf runs until Ctrl-C or SIGTERM."""
    rate: float | None = None
    """Control rate (Hz); unset and strongly recommended: the policy's 20 Hz."""
    realtime: bool = True
    """Pace the loop by the wall clock; --no-realtime (simulated robot only) runs as fast as the CPU allows."""
    record: bool = True
    """Write a rerun recording (--no-record: none)."""
    recording: Path | None = None
    """Recording path (.rrd); unset: logs/deploy_<bus>_<track>_<controller>_<UTC time>.rrd (with -2, -3, ...
    added when that name is taken)."""
    can_log: Path | None = None
    """Also log every CAN frame to this file (candump .log, .asc, .blf, .csv, .trc); created once the
    pre-flight passed, so a refused run leaves no file."""
    viewer: str | None = None
    """Also stream the recording to a live rerun viewer: 'spawn' starts one on this machine, or give the
    gRPC URL of a running one (rerun+http://HOST:9876/proxy: `rerun` on a desktop, `rerun --serve-web` for
    a browser). The file is written as well."""
    overwrite: bool = False
    """Replace an existing --recording or --can-log file; without it an existing file is refused (exit 2)
    and left as it was."""
    ramp_s: float = 1.0
    """Seconds to move slowly to the straight pose before running."""
    stop_mode: Literal["hold", "limp"] = "hold"
    """On stop: hold the measured pose one tick, then torque off; or torque off at once."""
    max_joint_speed: float = 10.0
    """Rate limit on joint targets (rad/s), enforced by the safety guard."""
    head_speed: Literal["auto", "sim", "kinematic"] = "auto"
    """Head speed source: the kinematic estimate from joint motion (the robot's), or the sim's velocimeter.
    auto: kinematic, except with --bus sim for a policy trained on the velocimeter."""
    search: bool = True
    """Search for a lost target (a slow turn toward where it was last seen); --no-search: the policy acts
    on an empty row."""
    search_after_s: float = 1.0
    """Seconds without the target in view before the search starts."""
    search_timeout_s: float = 30.0
    """Seconds of searching before the loop stops (a normal stop); inf searches until stopped."""
    json: bool = False
    """Print the summary as JSON instead of text."""
    quiet: bool = False
    """Log warnings and errors only, print one summary line, and no live status line."""


def resolve_policy(spec: str, colour_model):
    """A Controller for --policy `spec` (see DeployArgs.policy)."""
    from snaketrack.controller import GaitEquationController

    if spec == "default":
        spec = str(DEFAULT_POLICY) if DEFAULT_POLICY.is_file() else "baseline"
    if spec == "baseline":
        return GaitEquationController(colour_model=colour_model)
    from snaketrack.onnx_policy import OnnxPolicyController

    return OnnxPolicyController(spec, colour_model=colour_model)


def load_calibration_file(path: Path | None):
    """(colour model, calibration or None): from a calibration file, or the packaged default model."""
    from snaketrack.calibration_file import default_colour_model, load_calibration

    if path is None:
        return default_colour_model(), None
    cal = load_calibration(path)
    return cal.colour_model, cal


def load_colour_model(path: Path | None):
    """The colour model from a calibration file, or the packaged default for the simulated camera."""
    return load_calibration_file(path)[0]


def load_servo_map(path: Path | None):
    """The joint map, checked against the policy's joints; bad values become a PreflightError."""
    from snaketrack.deploy.preflight import PreflightError, check_servo_map
    from snaketrack.hardware.robot_description import joint_names
    from snaketrack.hardware.servo_config import load_servo_config
    from snaketrack.hardware.servo_errors import ServoError

    source = str(path) if path is not None else "(packaged servos.toml)"
    try:
        config = load_servo_config(path)
    except ServoError:
        raise
    except FileNotFoundError as err:
        raise PreflightError(f"servo map {source} does not exist: {err}") from err
    except (TypeError, ValueError, KeyError, AttributeError) as err:
        # the servo layer's loader does not type-check every field (e.g. can_id = "four")
        where = _string_numbers(path) if path is not None else []
        what = (
            ("; ".join(where) + ": write numbers without quotes") if where else f"{type(err).__name__}: {err}"
        )
        raise PreflightError(f"servo map {source}: {what}") from err
    check_servo_map(config.joint_names, tuple(joint_names()), source)
    return config


def _string_numbers(path: Path) -> list[str]:
    """Fields of a joint map TOML that hold a string where the packaged map holds a number."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    packaged = tomllib.loads(resources.files("snaketrack.hardware").joinpath("servos.toml").read_text())
    numeric = {key for table in packaged.values() for entry in (table if isinstance(table, list) else [table])
               if isinstance(entry, dict) for key, v in entry.items() if isinstance(v, int | float)}  # fmt: skip
    try:
        doc = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return []
    found = []
    for name, table in doc.items():
        entries = table if isinstance(table, list) else [table]
        for i, entry in enumerate(entries):
            if not isinstance(entry, dict):
                continue
            label = f"[[{name}]] #{i + 1}" if isinstance(table, list) else f"[{name}]"
            found += [f"{key} = {v!r} in {label} is a string, not a number" for key, v in entry.items()
                      if key in numeric and isinstance(v, str)]  # fmt: skip
    return found


HOST_WATCHDOG_PERIODS = 4
"""Control periods without a ``cycle()`` before the host watchdog turns the torque off (the robot)."""
SIM_WATCHDOG_PERIODS = 10
"""The same for the simulated robot, and its servos' firmware watchdog (Damiao TIMEOUT register)."""
LOCKSTEP_REPLY_WAIT_S = 0.5
"""Lockstep ``--bus sim`` (``--no-realtime``): the longest wall-clock wait for the simulated servos' replies
in one exchange. Their deadlines and late-reply windows run on the simulated clock; this only bounds the
wait, so a busy machine slows a lockstep run down instead of losing replies (a silent servo costs this much
wall time per exchange before the loop stops)."""
STALE_BACKSTOP_PERIODS = 20
"""The stale-feedback backstop (``safety.max_reply_age_s``) is at least this many control periods (1 s at
20 Hz). The bound itself counts exchanges (``safety.max_missed_replies``, 2 in the packaged map: one tick
of this loop's two exchanges, so a silent servo stops the loop within 2 ticks) and is taken from the servo
map as it is; a wall-clock bound near a period failed under load, where this host stalls for 0.2-3 s
(docs/deploy_bench.md, "Stale feedback")."""


class StartUpInterrupt:
    """Ctrl-C before the control loop's safety guard owns SIGINT, remembered as well as raised.

    The default handler only raises KeyboardInterrupt, and a library may catch it: PyOpenGL, mid-call in
    the simulated camera's set-up, turns it into a ``ctypes.ArgumentError`` and retries the call, and the
    run went on as if no key was pressed. This handler also sets :attr:`received`, which
    :func:`build_and_run` checks once the guard has taken over the signal and before anything is enabled.
    Use as a context manager, from the main thread (elsewhere it installs nothing)."""

    def __init__(self) -> None:
        self.received = False
        self._previous = None

    def __enter__(self) -> StartUpInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(self, *exc_info) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

    def _on_sigint(self, signum: int, frame) -> None:
        self.received = True
        raise KeyboardInterrupt


def build_and_run(
    args: DeployArgs, on_tick=None, start_up: StartUpInterrupt | None = None
) -> tuple[dict, int]:
    """Check the input, open everything, pre-flight, run the loop, close everything. Returns (summary,
    exit code). Raises :class:`~snaketrack.deploy.preflight.PreflightError` (and the file and servo errors
    of loading) before any servo is enabled, and KeyboardInterrupt when ``start_up`` received a Ctrl-C
    that something on the way swallowed."""
    from snaketrack.controller import controller_head_speed
    from snaketrack.deploy.camera_source import OpenCVCamera, parse_camera_spec
    from snaketrack.deploy.clocks import RealClock, SteppedClock
    from snaketrack.deploy.loop import DeployLoop, LoopConfig
    from snaketrack.deploy.output_paths import reserve_unique_path
    from snaketrack.deploy.preflight import PreflightError, calibration_camera_warning, check_arguments
    from snaketrack.deploy.recording import Recorder, default_recording_path
    from snaketrack.deploy.search import SearchConfig
    from snaketrack.deploy.status_line import StatusLine
    from snaketrack.deploy.tick_journal import journal_path
    from snaketrack.hardware.head_speed import KinematicHeadSpeed
    from snaketrack.hardware.safety import SafetyGuard
    from snaketrack.hardware.servo_bus import ServoBus
    from snaketrack.interface import PAPER_INTERFACE

    known_tracks = None
    if args.bus == "sim":
        from snaketrack.sim.tracks import TRACKS

        known_tracks = tuple(TRACKS)
    check_arguments(args, known_tracks)
    period = PAPER_INTERFACE.control_period_s if args.rate is None else 1.0 / args.rate
    if abs(period - PAPER_INTERFACE.control_period_s) > 1e-9:
        logging.warning(
            "control period %.4f s differs from the policy's %.4f s",
            period,
            PAPER_INTERFACE.control_period_s,
        )
    if args.camera == "sim" and args.bus != "sim":
        raise PreflightError(
            "--camera sim needs --bus sim (the rendered camera looks into the simulated world)"
        )
    if not args.realtime and args.bus != "sim":
        raise PreflightError("--no-realtime is for the simulated robot (--bus sim) only")
    if args.head_speed == "sim" and args.bus != "sim":
        raise PreflightError("--head-speed sim needs --bus sim")
    if not math.isfinite(args.target_bearing) or abs(args.target_bearing) > math.pi:
        raise PreflightError(f"--target-bearing must be within -pi..pi rad, got {args.target_bearing}")
    if args.target_bearing != 0 and args.bus != "sim":
        raise PreflightError("--target-bearing places the simulated target: it needs --bus sim")
    colour_model, calibration = load_calibration_file(args.calibration)
    controller = resolve_policy(args.policy, colour_model)
    config = load_servo_map(args.servo_config)
    if args.bus == "socketcan":
        config = config.replace_bus(interface="socketcan", channel=args.channel or "can0")
    else:
        # The simulated servos share the CPU with the loop: give their replies more time than a real bus.
        config = config.replace_bus(interface="virtual", channel=args.channel or f"snaketrack-{os.getpid()}",
                                    reply_timeout_s=max(config.bus.reply_timeout_s, 0.02))  # fmt: skip
    simulated = args.bus != "socketcan"
    # The simulated servos and the render share the CPU with the loop: their watchdogs get more slack than
    # a real robot's (a 0.1-0.2 s limit stopped realtime runs under load with COMMS_LOST or the host watchdog).
    slack = SIM_WATCHDOG_PERIODS if simulated else HOST_WATCHDOG_PERIODS
    safety = dict(max_step_rad=args.max_joint_speed * period,
                  max_reply_age_s=max(config.safety.max_reply_age_s, STALE_BACKSTOP_PERIODS * period),
                  host_watchdog_s=max(config.safety.host_watchdog_s, slack * period))  # fmt: skip
    if simulated and hasattr(config.safety, "servo_timeout_s"):
        safety["servo_timeout_s"] = max(config.safety.servo_timeout_s, SIM_WATCHDOG_PERIODS * period)
    config = config.replace_safety(**safety)
    search = SearchConfig(after_s=args.search_after_s, timeout_s=args.search_timeout_s, enabled=args.search)
    loop_cfg = LoopConfig(duration_s=args.duration, period_s=period, ramp_s=args.ramp_s,
                          stop_mode=args.stop_mode, search=search)  # fmt: skip

    closers = []
    sim = None
    summary: dict = {}
    code = 1
    recorder = None
    try:
        if args.bus == "sim":
            # The one path from deploy into the simulation: the robot, its camera and its velocimeter.
            from snaketrack.sim.backend import SimBackend, SimCamera, SimHeadSpeed

            clock = RealClock() if args.realtime else SteppedClock()
            sim = SimBackend(config, args.track, args.track_seed, args.pace, realtime=args.realtime, clock=clock,
                             target_start_bearing=args.target_bearing)  # fmt: skip
            closers.append(sim.close)
        elif args.bus == "virtual":
            from snaketrack.hardware.sim_servos import SimServos

            servos = SimServos(config)
            closers.append(servos.shutdown)
            clock = RealClock()
        else:
            clock = RealClock()
        if args.camera == "sim":
            camera = SimCamera(sim, *args.camera_size)
        else:
            w, h = args.camera_size
            camera = OpenCVCamera(parse_camera_spec(args.camera), width=w, height=h, fps=args.camera_fps)
        closers.append(camera.close)
        use_sim_speed = args.head_speed == "sim" or (
            args.head_speed == "auto"
            and sim is not None
            and controller_head_speed(controller) == "velocimeter"
        )
        head_speed = SimHeadSpeed(sim) if use_sim_speed else KinematicHeadSpeed()
        # Lockstep: the stepped clock stands still while the bus waits, so the wait is bounded in wall-clock
        # seconds, generously (the simulated servos are a thread that a loaded machine may not run for a while).
        lockstep = sim is not None and not args.realtime
        # The CAN log file is created once the pre-flight passed: a refused run leaves no file behind.
        bus = ServoBus(config, log_path=args.can_log, clock=clock.now, defer_log=True,
                       real_wait_s=LOCKSTEP_REPLY_WAIT_S if lockstep else None)  # fmt: skip
        closers.append(bus.shutdown)
        guard = SafetyGuard(
            bus, clock=clock.now, handle_signals=threading.current_thread() is threading.main_thread()
        )
        closers.append(guard.shutdown)
        if start_up is not None and start_up.received:  # from here on a Ctrl-C is the guard's
            raise KeyboardInterrupt
        status = None if args.quiet else StatusLine(period, realtime=args.realtime)
        loop = DeployLoop(controller, camera, guard, head_speed, clock, loop_cfg, sim=sim, on_tick=on_tick,
                          status=status)  # fmt: skip
        loop.preflight()  # raises PreflightError: nothing was enabled, no recording is written
        frame_size = getattr(camera, "frame_size", None) or tuple(args.camera_size)
        info = {
            "controller": controller.name, "policy": str(getattr(controller, "path", args.policy)),
            "bus": args.bus, "channel": config.bus.channel, "camera": camera.name, "camera_size": list(frame_size),
            "head_speed": head_speed.name, "period_s": period, "duration_s": args.duration,
            "realtime": args.realtime, "colour_model": _jsonable(colour_model),
            "calibration": str(args.calibration) if args.calibration else None,
            "joint_names": list(config.joint_names), "obs_names": obs_names(loop.interface), "interface_hash": loop.interface.hash,
            "max_reply_age_s": config.safety.max_reply_age_s,
            "max_missed_replies": config.safety.max_missed_replies, "search": dataclasses.asdict(search),
            "argv": sys.argv, **(sim.describe() if sim is not None else {}),
        }  # fmt: skip
        if calibration is not None:
            warning = calibration_camera_warning(calibration, camera.name, frame_size)
            if warning:
                logging.warning("%s", warning)
                info["calibration_warning"] = warning
        try:
            bus.start_log()
        except OSError as err:
            raise PreflightError(
                f"--can-log {args.can_log} cannot be written: {err}; nothing was enabled"
            ) from err
        if args.record:
            existed = args.recording is not None and Path(args.recording).exists()
            path = args.recording or reserve_unique_path(
                default_recording_path(controller.name, args.bus, args.track if sim else None)
            )
            try:
                recorder = Recorder(path, info, simulated=sim is not None, viewer=args.viewer)
            # rerun raises RuntimeError for a file it cannot create
            except (OSError, RuntimeError, ValueError) as err:
                if not existed:  # made by this run, which is refused: leave no file behind
                    Path(path).unlink(missing_ok=True)
                    journal_path(path).unlink(missing_ok=True)
                raise PreflightError(
                    f"the recording {path} cannot be written: {err}; nothing was enabled"
                ) from err
            info["recording"] = str(recorder.path)
            loop.recorder = recorder
        try:
            stats = loop.run()
            code = 1 if stats.fault else 0
        except SystemExit as exc:
            stats = loop.stats
            code = int(exc.code) if isinstance(exc.code, int) else 1
        finally:
            if status is not None:
                status.close()
        summary = {**info, **stats.summary(), "exit_code": code,
                   "period_warnings": 0 if status is None else status.warnings}  # fmt: skip
        if sim is not None:
            summary["servo_sim_overruns"] = sim.servos.overruns
        return summary, code
    finally:
        if recorder is not None:
            recorder.close(summary or None)
        for close in reversed(closers):
            try:
                close()
            except Exception:  # noqa: BLE001 - close everything we opened
                logging.exception("closing failed")


def obs_names(interface=None) -> list[str]:
    """One name per observation entry, from the fields of `interface` (a PolicyInterface; None: the
    default): joint_pos_1..8, ..., head_speed, ..."""
    from snaketrack.interface import PAPER_INTERFACE

    names = []
    for f in (interface or PAPER_INTERFACE).fields:
        names += [f.name] if f.size == 1 else [f"{f.name}_{i + 1}" for i in range(f.size)]
    return names


def _jsonable(obj):
    try:
        return dataclasses.asdict(obj)
    except TypeError:
        return repr(obj)


def wall_clock_words(s: dict) -> str:
    """How the run's simulated time compares with its wall time, in words that are true for this run."""
    sim_s, wall_s = s.get("sim_s", 0.0), s.get("wall_s", 0.0)
    if s.get("realtime"):
        # wall_s also holds the ramp and the stop: compare the run's own ticks with the wall time they took
        ramp_s = s.get("ramp_ticks", 0) * s.get("period_s", 0.05)
        if sim_s > 0 and wall_s > ramp_s and (wall_s - ramp_s) / sim_s >= 1.1:
            return (f"paced by the wall clock, but {(wall_s - ramp_s) / sim_s:.1f}x slower than real time: the loop "
                    "could not keep its period")  # fmt: skip
        return "paced by the wall clock"
    if not (sim_s > 0 and wall_s > 0):
        return "lockstep"
    ratio = sim_s / wall_s
    if ratio >= 1.05:
        return f"lockstep, {ratio:.1f}x faster than real time"
    if ratio <= 0.95:
        return f"lockstep, {1 / ratio:.1f}x slower than real time"
    return "lockstep, about real time"


def format_summary(s: dict) -> str:
    """The printed end-of-run summary."""
    nan = float("nan")
    late, ticks = s.get("late_ticks", 0), s.get("ticks", 0)
    tolerance_ms = 1000 * s.get("late_tolerance_s", 0.005)
    period_ms = 1000 * s.get("period_s", 0.05)
    late_text = (f"late ticks {late} of {ticks} (started more than {tolerance_ms:.0f} ms after their deadline: the "
                 f"machine was busy or the camera slow, and the command went out that much later), skipped "
                 f"periods {s.get('skipped_periods', 0)} (more than a whole period late), overruns "
                 f"{s.get('overruns', 0)} (work longer than the {period_ms:.0f} ms period)")  # fmt: skip
    if late and not s.get("overruns"):
        late_text += "; the time went elsewhere than the tick's own work (other processes, the camera wait)"
    lines = [
        f"ran        {s.get('controller')} on bus {s.get('bus')} ({s.get('camera')}, head speed {s.get('head_speed')})",
        f"stopped    {s.get('stop_reason')}  ({'fault' if s.get('fault') else 'normal stop'}, exit code "
        f"{s.get('exit_code')}, torque off at tick {s.get('torque_off_tick')})",
        f"ticks      {ticks} run + {s.get('ramp_ticks')} ramp, {s.get('sim_s', 0):.2f} s at "
        f"{1 / s.get('period_s', 0.05):.0f} Hz in {s.get('wall_s', 0):.2f} s wall ({wall_clock_words(s)})",
        f"compute    p50 {s.get('compute_ms_p50', nan):.2f} ms, p99 {s.get('compute_ms_p99', nan):.2f} ms, "
        f"max {s.get('compute_ms_max', nan):.2f} ms (frame to CAN frames out); with the reply wait p99 "
        f"{s.get('tick_ms_p99', nan):.2f} ms",
        f"timing     {late_text}; oldest servo reply p99 {s.get('reply_age_ms_p99', nan):.1f} ms; most "
        f"exchanges in a row a servo missed {s.get('missed_replies_max', 0)} (stale above "
        f"{s.get('max_missed_replies', '?')}, or no reply for {s.get('max_reply_age_s', nan):.1f} s)",
    ]
    if s.get("searches"):
        lines.append(f"search     target lost {s['searches']} times, found again {s['recoveries']} times; "
                     f"{s.get('search_ticks', 0)} ticks of search")  # fmt: skip
    tr = s.get("tracking") or {}
    if tr:
        lines.append(f"tracking   {s.get('track')} (seed {s.get('track_seed')}, pace {s.get('pace')}): ATE {tr['ate']:.4f}, "
                     f"distance {tr['distance_mean']:.2f} +- {tr['distance_std']:.2f} m "
                     f"[{tr['distance_min']:.2f}, {tr['distance_max']:.2f}]")  # fmt: skip
    if s.get("calibration_warning"):
        lines.append(f"warning    {s['calibration_warning']}")
    if s.get("recording"):
        lines.append(f"recording  {s['recording']}  (snaketrack inspect {s['recording']}; "
                     f"view: rerun --web-viewer --bind 127.0.0.1 {s['recording']})")  # fmt: skip
    return "\n".join(lines)


def _interrupted(exc: BaseException | None) -> bool:
    """`exc` is Ctrl-C, or an error raised because of it (an extension module, e.g. MuJoCo, that was
    interrupted while it loaded raises ImportError with the KeyboardInterrupt as its context)."""
    seen = 0
    while exc is not None and seen < 20:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return False


def main(argv: list[str] | None = None) -> int:
    start_up = StartUpInterrupt()
    try:
        with start_up:
            return _main(argv, start_up)
    except BaseException as exc:  # before the loop (Ctrl-C there is a normal stop)
        if not (start_up.received or _interrupted(exc)):
            raise
        print("snaketrack deploy: interrupted (Ctrl-C) outside the control loop; no servo was left enabled",
              file=sys.stderr)  # fmt: skip
        return 2


def _main(argv: list[str] | None, start_up: StartUpInterrupt) -> int:
    import tyro

    args = tyro.cli(DeployArgs, args=argv, prog="snaketrack deploy",
                    description=f"{DeployArgs.__doc__}\n\n{EXAMPLES}")  # fmt: skip
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")  # fmt: skip
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's INFO line on every sim run
    import can

    from snaketrack.calibration_file import CalibrationFileError
    from snaketrack.deploy.camera_source import CameraError
    from snaketrack.hardware.servo_errors import ServoError
    from snaketrack.policy_file import PolicyFileError
    from snaketrack.usage import UsageError

    try:
        summary, code = build_and_run(args, start_up=start_up)
    except (
        UsageError,
        CalibrationFileError,
        PolicyFileError,
        ServoError,
        CameraError,
        can.CanError,
        FileNotFoundError,
    ) as err:
        # found before the robot moved (the loop itself stops safely and reports its own faults)
        print(f"snaketrack deploy: {err}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as err:  # the robot-side install has no MuJoCo for --bus sim
        print(f"snaketrack deploy: needs the package {err.name!r}; for --bus sim install the simulation "
              "extra: pip install 'snaketrack[sim]'", file=sys.stderr)  # fmt: skip
        return 2
    if args.json:
        print(json.dumps(summary, indent=1, default=str))
    elif args.quiet:
        print(f"stopped: {summary.get('stop_reason')} (exit code {code})")
    else:
        print(format_summary(summary))
    if os.environ.get("SNAKETRACK_SUMMARY_JSON"):
        Path(os.environ["SNAKETRACK_SUMMARY_JSON"]).write_text(json.dumps(summary, indent=1, default=str))
    return code


if __name__ == "__main__":
    sys.exit(main())
