"""One evaluation episode: a controller on a track, recorded step by step for the paper's metrics.

:func:`run_episode` drives any :class:`snaketrack.controller.Controller` in ``SnakeTracking-v0`` (no
domain randomization unless asked) and returns a :class:`Trajectory`. Each step the controller gets a
:class:`snaketrack.controller.Sensed` built from the env's observation (joint angles and velocities, head
speed, as laid out in :data:`snaketrack.interface.PAPER_INTERFACE`) and the env's current camera frame.

Which camera: the controller's ``camera`` attribute if it has one ("render" for the gait-equation
baseline: the paper's 128 x 80 frame), else "raycast" (the (1, 32, 3) row the policy was trained on),
unless ``run_episode(camera=...)`` overrides it.

Runs are reproducible: the seed sets the track (random tracks) and the env's generator (initial joint
noise), and the controllers here are deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snaketrack.controller import Controller, Sensed, controller_head_speed
from snaketrack.interface import PAPER_INTERFACE
from snaketrack.sim.scene import SceneSpec
from snaketrack.sim.tracks import PaceRule
from snaketrack.train.randomization import DomainRandomization

SNAPSHOT_EVERY = 1000
"""Steps between body snapshots (Figure 7 draws the body every 1000 steps)."""

END_STEPS = "steps"
"""End reason: the step limit was reached."""
END_LOST = "target_lost"
"""End reason: the env terminated because the target was out of view for ``lost_after_s``."""


@dataclass(frozen=True)
class Trajectory:
    """One recorded episode. N = steps run, K = body snapshots, J = modules (9). Units: m, rad, s.

    Attributes:
        controller: the controller's name.
        track, seed, pace, camera: what was run (pace is "authors" or "constant").
        steps_requested: the step limit asked for.
        time: (N,) time (s) at the end of each step.
        head_xy: (N, 2) head module centre (m).
        target_xy: (N, 2) target centre (m).
        heading: (N,) head heading (rad, 0 along +x, counter-clockwise positive).
        distance: (N,) d(n), head to target (m).
        bearing: (N,) signed bearing error (rad): direction to the target minus the heading.
        visible: (N,) bool, the target showed in the sampled camera row.
        snapshot_steps: (K,) step counts at which the body was captured (0, 1000, 2000, ...).
        body_xy: (K, J, 2) module centres (m) at those steps, head first.
        snapshot_target_xy: (K, 2) target position (m) at those steps.
        end_reason: ``END_STEPS`` or ``END_LOST``.
    """

    controller: str
    track: str
    seed: int
    pace: str
    camera: str
    steps_requested: int
    time: np.ndarray
    head_xy: np.ndarray
    target_xy: np.ndarray
    heading: np.ndarray
    distance: np.ndarray
    bearing: np.ndarray
    visible: np.ndarray
    snapshot_steps: np.ndarray
    body_xy: np.ndarray
    snapshot_target_xy: np.ndarray
    end_reason: str

    @property
    def steps(self) -> int:
        """Steps actually run (N)."""
        return int(self.time.size)

    @property
    def phi(self) -> np.ndarray:
        """(N,) phi(n) = |bearing error| (rad)."""
        return np.abs(self.bearing)


def controller_camera(controller: Controller) -> str:
    """The env camera source a controller wants: its ``camera`` attribute, else "raycast"."""
    return getattr(controller, "camera", "raycast")


def _pace_rule(pace: str | PaceRule) -> PaceRule:
    return pace if isinstance(pace, PaceRule) else PaceRule(mode=pace)


def start_seeds(track_seed: int, starts: int) -> list[int]:
    """`starts` env reset seeds for one track (``run_episode(..., start_seed=...)``): the track's own seed
    first (what a plain run uses), then ``100000 * j + track_seed``. Each draws other initial joint angles
    on the same track: the paths a policy takes there part within a few ticks (contact makes the snake's
    motion chaotic), so one track's ATE varies with the start (up to 4.7x on one random track with
    an earlier policy), and a comparison of one run against another needs several."""
    if starts < 1:
        raise ValueError(f"starts must be at least 1, got {starts}")
    return [track_seed] + [100_000 * j + track_seed for j in range(1, starts)]


def run_episode(
    controller: Controller,
    track: str,
    seed: int,
    pace: str | PaceRule = "authors",
    steps: int = 3000,
    camera: str | None = None,
    randomization: DomainRandomization | None = None,
    scene: SceneSpec | None = None,
    render_size: tuple[int, int] | None = None,
    head_speed: str | None = None,
    start_seed: int | None = None,
    initial_joint_noise: float | None = None,
    settle_s: float = 0.0,
    target_start_bearing: float = 0.0,
) -> Trajectory:
    """Run `controller` for up to `steps` control steps (0.05 s each) on `track` and record it.

    Args:
        controller: anything with ``reset()`` and ``act(Sensed) -> joint targets (rad), shape (8,)``.
        track: a name in ``snaketrack.sim.tracks.TRACKS``.
        seed: track seed and env reset seed.
        pace: "authors" (the paper's protocol), "constant" (strict) or a PaceRule.
        steps: step limit (3000 in the paper's evaluation: 150 s).
        camera: "raycast" or "render"; None asks the controller (see :func:`controller_camera`).
        randomization: domain randomization, None (off) for evaluation.
        scene: the world's colours and lights (None: the nominal SceneSpec()).
        render_size: (width, height) of the rendered camera's frame (None: the env's default, 128 x 80).
        head_speed: "kinematic" or "velocimeter"; None asks the controller (:func:`snaketrack.controller.controller_head_speed`).
        start_seed: the env's reset seed, which draws the initial joint angles (None: `seed`); the track
            stays `seed`'s, so runs that differ only here show how much one track's figures vary with the start.
        initial_joint_noise: half-width (rad) of the initial joint angles' noise (None: the env's default).
        settle_s: seconds the robot holds still before the first step (``EnvConfig.settle_s``; the deploy
            loop's start is ``initial_joint_noise=0`` and its ramp's length).
        target_start_bearing: the target starts this far (rad, + left) off the straight robot's heading
            (``EnvConfig.target_start_bearing``; the deploy loop's ``--target-bearing``).
    Returns:
        The :class:`Trajectory`; it ends early (``end_reason == END_LOST``) when the env terminates.
    """
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    camera = controller_camera(controller) if camera is None else camera
    rule = _pace_rule(pace)
    env = SnakeTrackingEnv(
        EnvConfig(
            track=track,
            track_seed=seed,
            pace=rule,
            max_steps=steps,
            camera=camera,
            randomization=randomization,
            head_speed=controller_head_speed(controller) if head_speed is None else head_speed,
            settle_s=settle_s,
            target_start_bearing=target_start_bearing,
            **({} if initial_joint_noise is None else {"initial_joint_noise": initial_joint_noise}),
            **({} if scene is None else {"scene": scene}),
            **({} if render_size is None else {"render_size": render_size}),
        )
    )
    iface = env.interface
    sl_q, sl_qd, sl_v = (iface.obs_slice(n) for n in ("joint_pos", "joint_vel", "head_speed"))
    rec = {k: [] for k in ("time", "head_xy", "target_xy", "heading", "distance", "bearing", "visible")}
    snaps, bodies, snap_targets = [0], [env.robot.module_xy().copy()], []
    end = END_STEPS
    try:
        obs, info = env.reset(seed=seed if start_seed is None else start_seed)
        bodies = [env.robot.module_xy().copy()]
        snap_targets = [np.asarray(info["target_xy"], float).copy()]
        controller.reset()
        for k in range(steps):
            sensed = Sensed(
                time_s=k * iface.control_period_s,
                joint_pos=obs[sl_q].astype(np.float64),
                joint_vel=obs[sl_qd].astype(np.float64),
                head_speed=float(obs[sl_v][0]),
                frame_bgr=env.last_frame,
                target_mask=env.last_mask,
            )
            targets = np.asarray(controller.act(sensed), dtype=np.float64)
            obs, _, terminated, truncated, info = env.step(targets / PAPER_INTERFACE.action_scale)
            rec["time"].append(info["time"])
            rec["head_xy"].append(np.asarray(info["head_xy"], float).copy())
            rec["target_xy"].append(np.asarray(info["target_xy"], float).copy())
            rec["heading"].append(info["head_heading"])
            rec["distance"].append(info["distance"])
            rec["bearing"].append(info["bearing_error"])
            rec["visible"].append(info["target_visible"])
            if (k + 1) % SNAPSHOT_EVERY == 0:
                snaps.append(k + 1)
                bodies.append(env.robot.module_xy().copy())
                snap_targets.append(rec["target_xy"][-1])
            if terminated:
                end = END_LOST
                break
            if truncated:
                break
    finally:
        env.close()
    return Trajectory(
        controller=getattr(controller, "name", type(controller).__name__),
        track=track,
        seed=seed,
        pace=rule.mode,
        camera=camera,
        steps_requested=steps,
        time=np.asarray(rec["time"], float),
        head_xy=np.asarray(rec["head_xy"], float).reshape(-1, 2),
        target_xy=np.asarray(rec["target_xy"], float).reshape(-1, 2),
        heading=np.asarray(rec["heading"], float),
        distance=np.asarray(rec["distance"], float),
        bearing=np.asarray(rec["bearing"], float),
        visible=np.asarray(rec["visible"], bool),
        snapshot_steps=np.asarray(snaps, int),
        body_xy=np.asarray(bodies, float),
        snapshot_target_xy=np.asarray(snap_targets, float).reshape(-1, 2),
        end_reason=end,
    )
