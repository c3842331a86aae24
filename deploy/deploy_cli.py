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
import os
import sys
import threading
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

DEFAULT_POLICY = Path(str(resources.files("snaketrack") / "policies" / "default.onnx"))
"""The shipped policy; the baseline runs when it does not exist."""


@dataclass(frozen=True)
class DeployArgs:
    """Run the deploy loop."""

    bus: Literal["sim", "virtual", "socketcan"] = "sim"
    """sim: the MuJoCo snake behind simulated CAN servos; virtual: simulated servos without MuJoCo (a
    camera device or file is needed); socketcan: the real robot."""
    channel: str | None = None
    """CAN channel (default: can0 for socketcan, a per-process name for sim/virtual)."""
    servo_config: Path | None = None
    """Joint map TOML (default: the packaged hardware/servos.toml)."""
    camera: str = "sim"
    """sim (the rendered head camera; --bus sim only), a device index (0), a video file or a stream URL."""
    camera_size: tuple[int, int] = (640, 400)
    """Camera resolution (width, height) in px; keep 16:10 for the 32 x 20 grid."""
    camera_fps: float | None = None
    """Frame rate to request from a real camera (Hz)."""
    policy: str = "default"
    """Path to an exported .onnx policy, 'baseline' (gait equation), or 'default' (the shipped
    snaketrack/policies/default.onnx if it exists, else the baseline)."""
    calibration: Path | None = None
    """Colour calibration TOML from `snaketrack calibrate` (default: the packaged default model)."""
    track: str = "random"
    """Target track of the simulated robot: random, line, wave, zigzag."""
    track_seed: int = 1
    """Seed of the random track."""
    pace: Literal["authors", "constant"] = "authors"
    """Target pace: authors (moves only while 2-6 m away) or constant (always 0.3 m/s)."""
    duration: float = 60.0
    """Run time (s) after the start-up ramp; inf runs until Ctrl-C."""
    rate: float | None = None
    """Control rate (Hz); default and strongly recommended: the policy's 1 / control_period_s = 20 Hz."""
    realtime: bool = True
    """Pace the loop by the wall clock. --no-realtime (sim only) runs as fast as the CPU allows."""
    record: Path | None = None
    """Recording path (.rrd); default logs/deploy_<bus>_<track>_<controller>_<UTC time>.rrd."""
    no_record: bool = False
    """Do not write a rerun recording."""
    can_log: Path | None = None
    """Also log every CAN frame to this file (candump .log, .asc, .blf)."""
    ramp_s: float = 1.0
    """Seconds to move slowly to the straight pose before running."""
    stop_mode: Literal["hold", "limp"] = "hold"
    """On stop: hold the measured pose one tick, then torque off; or torque off at once."""
    max_joint_speed: float = 10.0
    """Rate limit on joint targets (rad/s), enforced by the safety guard."""
    head_speed: Literal["auto", "sim", "kinematic"] = "auto"
    """Head speed source: the sim's velocimeter (auto with --bus sim) or the kinematic estimate."""


def resolve_policy(spec: str, colour_model):
    """A Controller for --policy `spec` (see DeployArgs.policy)."""
    from snaketrack.controller import GaitEquationController

    if spec == "default":
        spec = str(DEFAULT_POLICY) if DEFAULT_POLICY.is_file() else "baseline"
    if spec == "baseline":
        return GaitEquationController(colour_model=colour_model)
    from snaketrack.onnx_policy import OnnxPolicyController

    return OnnxPolicyController(spec, colour_model=colour_model)


def load_colour_model(path: Path | None):
    """The colour model from a calibration file, or the packaged default for the simulated camera."""
    from snaketrack.calibration_file import default_colour_model, load_calibration

    return default_colour_model() if path is None else load_calibration(path).colour_model


def build_and_run(args: DeployArgs, on_tick=None) -> tuple[dict, int]:
    """Open everything, run the loop, close everything. Returns (summary, exit code)."""
    from snaketrack.deploy.camera_source import OpenCVCamera, parse_camera_spec
    from snaketrack.deploy.clocks import RealClock, SteppedClock
    from snaketrack.deploy.head_speed import KinematicHeadSpeed
    from snaketrack.deploy.loop import DeployLoop, LoopConfig
    from snaketrack.deploy.recording import Recorder, default_recording_path
    from snaketrack.hardware.safety import SafetyGuard
    from snaketrack.hardware.servo_bus import ServoBus
    from snaketrack.hardware.servo_config import load_servo_config
    from snaketrack.interface import POLICY_INTERFACE

    period = POLICY_INTERFACE.control_period_s if args.rate is None else 1.0 / args.rate
    if abs(period - POLICY_INTERFACE.control_period_s) > 1e-9:
        logging.warning(
            "control period %.4f s differs from the policy's %.4f s",
            period,
            POLICY_INTERFACE.control_period_s,
        )
    if args.camera == "sim" and args.bus != "sim":
        raise SystemExit("--camera sim needs --bus sim (the rendered camera looks into the simulated world)")
    if not args.realtime and args.bus == "socketcan":
        raise SystemExit("--no-realtime is for the simulated robot only")
    colour_model = load_colour_model(args.calibration)
    controller = resolve_policy(args.policy, colour_model)
    config = load_servo_config(args.servo_config)
    if args.bus == "socketcan":
        config = config.replace_bus(interface="socketcan", channel=args.channel or "can0")
    else:
        # The simulated servos share the CPU with the loop: give their replies more time than a real bus.
        config = config.replace_bus(interface="virtual", channel=args.channel or f"snaketrack-{os.getpid()}",
                                    reply_timeout_s=max(config.bus.reply_timeout_s, 0.02))  # fmt: skip
    # Limits sized for this loop's rate: a reply older than 1.5 periods means a servo missed a tick.
    config = config.replace_safety(max_step_rad=args.max_joint_speed * period, max_reply_age_s=1.5 * period,
                                   host_watchdog_s=max(config.safety.host_watchdog_s, 4 * period))  # fmt: skip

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
            sim = SimBackend(
                config, args.track, args.track_seed, args.pace, realtime=args.realtime, clock=clock
            )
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
        use_sim_speed = args.head_speed == "sim" or (args.head_speed == "auto" and sim is not None)
        if use_sim_speed and sim is None:
            raise SystemExit("--head-speed sim needs --bus sim")
        head_speed = SimHeadSpeed(sim) if use_sim_speed else KinematicHeadSpeed()
        info = {
            "controller": controller.name, "policy": str(getattr(controller, "path", args.policy)),
            "bus": args.bus, "channel": config.bus.channel, "camera": camera.name, "head_speed": head_speed.name,
            "period_s": period, "duration_s": args.duration, "realtime": args.realtime,
            "colour_model": dataclasses.asdict(colour_model), "interface_hash": POLICY_INTERFACE.hash,
            "argv": sys.argv, **(sim.describe() if sim is not None else {}),
        }  # fmt: skip
        if not args.no_record:
            path = args.record or default_recording_path(
                controller.name, args.bus, args.track if sim else None
            )
            recorder = Recorder(path, info, simulated=sim is not None)
            info["recording"] = str(recorder.path)
        bus = ServoBus(config, log_path=args.can_log, clock=clock.now)
        closers.append(bus.shutdown)
        guard = SafetyGuard(
            bus, clock=clock.now, handle_signals=threading.current_thread() is threading.main_thread()
        )
        closers.append(guard.shutdown)
        loop_cfg = LoopConfig(
            duration_s=args.duration, period_s=period, ramp_s=args.ramp_s, stop_mode=args.stop_mode
        )
        loop = DeployLoop(
            controller,
            camera,
            guard,
            head_speed,
            clock,
            loop_cfg,
            recorder=recorder,
            sim=sim,
            on_tick=on_tick,
        )
        try:
            stats = loop.run()
            code = 1 if stats.fault else 0
        except SystemExit as exc:
            stats = loop.stats
            code = int(exc.code) if isinstance(exc.code, int) else 1
        summary = {**info, **stats.summary(), "exit_code": code}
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


def format_summary(s: dict) -> str:
    """The printed end-of-run summary."""
    lines = [
        f"ran        {s.get('controller')} on bus {s.get('bus')} ({s.get('camera')}, head speed {s.get('head_speed')})",
        f"stopped    {s.get('stop_reason')}  (fault: {s.get('fault')}, torque off at tick {s.get('torque_off_tick')})",
        f"ticks      {s.get('ticks')} run + {s.get('ramp_ticks')} ramp, {s.get('sim_s', 0):.2f} s at "
        f"{1 / s.get('period_s', 0.05):.0f} Hz in {s.get('wall_s', 0):.2f} s wall "
        f"({'realtime' if s.get('realtime') else 'faster than real time'})",
        f"compute    p50 {s.get('compute_ms_p50', float('nan')):.2f} ms, p99 {s.get('compute_ms_p99', float('nan')):.2f} ms, "
        f"max {s.get('compute_ms_max', float('nan')):.2f} ms (frame to CAN frames out); with the reply wait p99 "
        f"{s.get('tick_ms_p99', float('nan')):.2f} ms; late ticks {s.get('late_ticks')}, overruns {s.get('overruns')}",
    ]
    tr = s.get("tracking") or {}
    if tr:
        lines.append(f"tracking   {s.get('track')} (seed {s.get('track_seed')}, pace {s.get('pace')}): ATE {tr['ate']:.4f}, "
                     f"distance {tr['distance_mean']:.2f} +- {tr['distance_std']:.2f} m "
                     f"[{tr['distance_min']:.2f}, {tr['distance_max']:.2f}]")  # fmt: skip
    if s.get("recording"):
        lines.append(f"recording  {s['recording']}  (snaketrack inspect {s['recording']}; "
                     f"view: rerun --web-viewer --bind 127.0.0.1 {s['recording']})")  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    import tyro

    args = tyro.cli(DeployArgs, args=argv, prog="snaketrack deploy")
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    import can

    from snaketrack.calibration_file import CalibrationFileError
    from snaketrack.deploy.camera_source import CameraError
    from snaketrack.hardware.servo_errors import ServoError
    from snaketrack.policy_file import PolicyFileError

    try:
        summary, code = build_and_run(args)
    except (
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
    print(format_summary(summary))
    if os.environ.get("SNAKETRACK_SUMMARY_JSON"):
        Path(os.environ["SNAKETRACK_SUMMARY_JSON"]).write_text(json.dumps(summary, indent=1, default=str))
    return code


if __name__ == "__main__":
    sys.exit(main())
