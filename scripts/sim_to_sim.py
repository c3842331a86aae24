"""Sim-to-sim, measured on many tracks: the shipped policy in the training env against the deploy loop.

    python scripts/sim_to_sim.py --seeds 1-12 --starts 8 --ramps 1 0.6 0.8 1.2 1.4 --jobs 2 --out reports/policy/sim_to_sim

Per random track (authors' pace, `--steps` control steps) it runs the policy
- in the training env as trained: the ray-cast coverage row, from `--starts` initial joint-angle draws
  (the env's reset seed; the track stays the same), to see how much one track's ATE moves with the start;
- in the training env with the deploy path's camera: the 640 x 400 render through the colour classifier;
- through the deploy loop on the simulated robot (``--bus sim``, lockstep): the render, the CAN bus, the
  simulated servos, the safety layer and the start-up ramp, with the robot's kinematic head speed; once
  per `--ramps` length (the robot holds still that long, then starts straight: each length is another
  start, as each reset seed is in the env);
- in the training env from the deploy loop's start: straight joints, held still as long as each ramp
  (``EnvConfig.settle_s``), which separates what the start does from what the loop does;
- with `--bearings`, both the loop (first ramp) and the env from the loop's start once more per bearing,
  the target starting that far off the robot's heading (``deploy --target-bearing``,
  ``EnvConfig.target_start_bearing``): genuinely different starts, the same on both paths. (The ramps
  are not: every loop run starts straight and held, so they stay close to one draw.)

It writes ``OUT.json`` (every run's figures) and ``OUT.md`` (the table and the pooled comparison). It sits
outside the package because it drives both ``snaketrack.train`` and ``snaketrack.deploy``, which never
import each other.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

RENDER_SIZE = (640, 400)
"""The deploy path's simulated camera (``snaketrack.sim.backend.SimCamera``'s default)."""


def run_env(
    policy: str,
    track_seed: int,
    start_seed: int,
    steps: int,
    camera: str,
    settle_s: float | None = None,
    bearing: float = 0.0,
) -> dict:
    """One training-env run: its figures, the run's kind, seeds and end. `settle_s` given: the deploy loop's
    start instead of the env's (straight joints, held still `settle_s` seconds, as the loop's ramp).
    `bearing`: the target starts this far (rad) off the robot's heading."""
    from snaketrack.metrics import tracking_summary
    from snaketrack.onnx_policy import OnnxPolicyController
    from snaketrack.train.evaluation import run_episode

    start = {} if settle_s is None else {"initial_joint_noise": 0.0, "settle_s": settle_s}
    tr = run_episode(OnnxPolicyController(Path(policy)), "random", track_seed, pace="authors", steps=steps,
                     camera=camera, render_size=RENDER_SIZE if camera == "render" else None,
                     start_seed=start_seed, target_start_bearing=bearing, **start)  # fmt: skip
    if settle_s is not None:
        run = {"kind": "env_straight", "track_seed": track_seed, "settle_s": settle_s}
    else:
        kind = "env_raycast" if camera == "raycast" else "env_render"
        run = {"kind": kind, "track_seed": track_seed, "start_seed": start_seed}
    if bearing:
        run["target_bearing"] = bearing
    # the figures the deploy loop's summary gives its runs (one function, so the two sides cannot disagree)
    return {**run, "end": tr.end_reason, **tracking_summary(tr.distance, tr.bearing)}


def run_deploy(policy: str, track_seed: int, steps: int, ramp_s: float, bearing: float = 0.0) -> dict:
    """One deploy-loop run on the simulated robot (lockstep, no recording), after a start-up ramp of
    `ramp_s` seconds (the robot is held meanwhile, and creeps under the MIT torque feed-forward's
    quantisation: its length only changes the state the run starts from, which is enough for another path)."""
    from snaketrack.deploy.deploy_cli import DeployArgs, build_and_run
    from snaketrack.interface import PAPER_INTERFACE

    summary, code = build_and_run(
        DeployArgs(bus="sim", realtime=False, policy=policy, track="random", track_seed=track_seed,
                   pace="authors", duration=steps * PAPER_INTERFACE.control_period_s, record=False,
                   ramp_s=ramp_s, target_bearing=bearing)
    )  # fmt: skip
    return {"kind": "deploy", "track_seed": track_seed, "ramp_s": ramp_s, **({"target_bearing": bearing} if bearing else {}),
            "exit_code": code, "ticks": summary["ticks"], "stop_reason": summary["stop_reason"],
            **summary["tracking"]}  # fmt: skip


def _call(task: tuple) -> dict:
    _, fn, args = task
    return fn(*args)


def run_key(r: dict) -> tuple:
    """What identifies a run: its kind, track and start (the env's reset seed, or the loop's ramp, and the
    target's start bearing)."""
    start = r.get("start_seed", r.get("ramp_s", r.get("settle_s")))
    return r["kind"], r["track_seed"], start, r.get("target_bearing", 0.0)


def over_bearings(runs: list[dict], seeds: list[int], ramp: float, bearings: list[float]) -> dict:
    """The loop (ramp `ramp`) against the env from the loop's start (held `ramp`), both from each target
    start bearing: pooled ATE per bearing on each path, their means, and the loop's relative difference."""
    by = {run_key(r): r for r in runs}
    angles = [0.0, *bearings]
    loop = [sum(by["deploy", s, ramp, b]["ate"] for s in seeds) for b in angles]
    env = [sum(by["env_straight", s, ramp, b]["ate"] for s in seeds) for b in angles]
    return {"ramp_s": ramp, "bearings_rad": angles, "deploy_pooled": loop, "env_pooled": env,
            "deploy_mean": float(np.mean(loop)), "env_mean": float(np.mean(env)),
            "env_std": float(np.std(env)), "deploy_std": float(np.std(loop)),
            "deploy_vs_env": float(np.mean(loop) / np.mean(env) - 1)}  # fmt: skip


def summarise(runs: list[dict], seeds: list[int], ramps: list[float], bearings: list[float] = ()) -> dict:
    """Pooled ATEs (sums over the tracks, as the sim-to-sim test pools them) and the env's spread."""
    by = {run_key(r): r for r in runs}
    starts = sorted({r["start_seed"] - r["track_seed"] for r in runs if r["kind"] == "env_raycast"})
    pooled_starts = [sum(by["env_raycast", s, s + j, 0.0]["ate"] for s in seeds) for j in starts]
    env_mean = float(np.mean(pooled_starts))
    pooled_ramps = [sum(by["deploy", s, ramp, 0.0]["ate"] for s in seeds) for ramp in ramps]
    deploy = pooled_ramps[0]
    deploy_mean = float(np.mean(pooled_ramps))
    pooled_straight = [sum(by["env_straight", s, ramp, 0.0]["ate"] for s in seeds) for ramp in ramps]
    straight_mean = float(np.mean(pooled_straight))
    render = sum(by["env_render", s, s, 0.0]["ate"] for s in seeds)
    same_start = pooled_starts[starts.index(0)]
    return {
        "tracks": len(seeds),
        "env_raycast_pooled_same_start": same_start,
        "env_raycast_pooled_over_starts": {"mean": env_mean, "min": float(np.min(pooled_starts)),
                                           "max": float(np.max(pooled_starts)),
                                           "std": float(np.std(pooled_starts)), "each": pooled_starts},
        "env_render_pooled": render,
        "deploy_pooled": deploy,
        "deploy_pooled_over_ramps": {"ramps_s": ramps, "mean": deploy_mean, "min": float(np.min(pooled_ramps)),
                                     "max": float(np.max(pooled_ramps)), "std": float(np.std(pooled_ramps)),
                                     "each": pooled_ramps},
        "deploy_mean_over_ramps_vs_env_mean_over_starts": deploy_mean / env_mean - 1,
        "env_straight_pooled_over_settles": {"settles_s": ramps, "mean": straight_mean,
                                             "min": float(np.min(pooled_straight)),
                                             "max": float(np.max(pooled_straight)), "each": pooled_straight},
        "deploy_vs_env_same_starts": deploy_mean / straight_mean - 1,
        "env_straight_vs_env_mean_over_starts": straight_mean / env_mean - 1,
        "deploy_vs_env_same_start": deploy / same_start - 1,
        "deploy_vs_env_mean_over_starts": deploy / env_mean - 1,
        "deploy_vs_env_render": deploy / render - 1,
        "env_render_vs_env_raycast_mean": render / env_mean - 1,
        **({"same_starts_over_bearings": over_bearings(runs, seeds, ramps[0], list(bearings))} if bearings else {}),
    }  # fmt: skip


def markdown(runs: list[dict], seeds: list[int], s: dict, args) -> str:
    by = {run_key(r): r for r in runs}
    ramps = s["deploy_pooled_over_ramps"]["ramps_s"]
    lines = [
        "# Sim-to-sim on many tracks: training env against the deploy loop",
        "",
        f"`python scripts/sim_to_sim.py --seeds {args.seeds} --starts {args.starts} --ramps {' '.join(map(str, ramps))} "
        + (f"--bearings {' '.join(map(str, args.bearings))} " if args.bearings else "")
        + f"--steps {args.steps}` with "
        f"`{args.policy}`: random tracks, authors' pace, {args.steps} steps, kinematic head speed on both paths.",
        "",
        "| track | env ray-cast, same start | env ray-cast over starts (mean, min-max) | env 640x400 render | "
        f"deploy loop, ramp {ramps[0]:g} s | deploy loop over ramps (mean, min-max) | env from the loop's "
        "start over the same holds (mean, min-max) |",
        "|---|---|---|---|---|---|---|",
    ]
    from snaketrack.train.evaluation import start_seeds

    for seed in seeds:
        ray = [by["env_raycast", seed, st, 0.0]["ate"] for st in start_seeds(seed, args.starts)]
        dep = [by["deploy", seed, ramp, 0.0]["ate"] for ramp in ramps]
        st = [by["env_straight", seed, ramp, 0.0]["ate"] for ramp in ramps]
        lines.append(
            f"| {seed} | {ray[0]:.5f} | {np.mean(ray):.5f} ({min(ray):.5f}-{max(ray):.5f}) | "
            f"{by['env_render', seed, seed, 0.0]['ate']:.5f} | {dep[0]:.5f} | {np.mean(dep):.5f} "
            f"({min(dep):.5f}-{max(dep):.5f}) | {np.mean(st):.5f} ({min(st):.5f}-{max(st):.5f}) |"
        )
    o, d = s["env_raycast_pooled_over_starts"], s["deploy_pooled_over_ramps"]
    lines += [
        "",
        f"Pooled ATE (sum over the {len(seeds)} tracks): env ray-cast same start "
        f"{s['env_raycast_pooled_same_start']:.5f}; over {args.starts} starts mean {o['mean']:.5f} "
        f"(min {o['min']:.5f}, max {o['max']:.5f}, std {o['std'] / o['mean']:.1%} of the mean); env render "
        f"{s['env_render_pooled']:.5f}; deploy loop {s['deploy_pooled']:.5f} (ramp {ramps[0]:g} s), over "
        f"{len(ramps)} ramps mean {d['mean']:.5f} (min {d['min']:.5f}, max {d['max']:.5f}).",
        "",
        f"- **deploy vs env from the same starts (straight, held {', '.join(f'{r:g}' for r in ramps)} s; each "
        f"the mean over them): {s['deploy_vs_env_same_starts']:+.1%}**",
        f"- deploy vs env, each its mean over its own starts: "
        f"{s['deploy_mean_over_ramps_vs_env_mean_over_starts']:+.1%}",
        f"- env from the loop's starts vs env from its own: {s['env_straight_vs_env_mean_over_starts']:+.1%}",
        f"- deploy (ramp {ramps[0]:g} s) vs env ray-cast, mean over starts: {s['deploy_vs_env_mean_over_starts']:+.1%}",
        f"- deploy vs env ray-cast, same start only: {s['deploy_vs_env_same_start']:+.1%}",
        f"- deploy vs env with the deploy path's render: {s['deploy_vs_env_render']:+.1%}",
        f"- env render vs env ray-cast (mean over starts): {s['env_render_vs_env_raycast_mean']:+.1%}",
        "",
    ]
    if "same_starts_over_bearings" in s:
        b = s["same_starts_over_bearings"]
        lines += [
            f"## The loop and the env from the same {len(b['bearings_rad'])} starts: the target's start bearing",
            "",
            f"Both straight and held {b['ramp_s']:g} s, the target starting 4 m away at each bearing (rad) off the "
            "robot's heading. Pooled ATE over the tracks:",
            "",
            "| bearing (rad) | deploy loop | env from the same start | loop vs env |",
            "|---|---|---|---|",
            *(f"| {a:+.2f} | {lp:.5f} | {ev:.5f} | {lp / ev - 1:+.1%} |"
              for a, lp, ev in zip(b["bearings_rad"], b["deploy_pooled"], b["env_pooled"], strict=True)),
            "",
            f"- **mean over the starts: loop {b['deploy_mean']:.5f}, env {b['env_mean']:.5f}: "
            f"{b['deploy_vs_env']:+.1%}** (std over the starts: loop {b['deploy_std'] / b['deploy_mean']:.1%}, "
            f"env {b['env_std'] / b['env_mean']:.1%} of the mean)",
            "",
        ]  # fmt: skip
    return "\n".join(lines)


def parse_seeds(text: str) -> list[int]:
    """Seeds from "1-12" or "1,2,5"."""
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--policy", default=None, help="ONNX policy (default: the shipped file)")
    p.add_argument("--seeds", default="1-12", help='random-track seeds, "1-12" or "1,2,3"')
    p.add_argument("--starts", type=int, default=8, help="initial joint-angle draws per track in the env")
    p.add_argument(
        "--ramps",
        type=float,
        nargs="+",
        default=[1.0],
        help="start-up ramps (s) of the deploy runs, one run per track each; the first is the reference",
    )
    p.add_argument(
        "--bearings",
        type=float,
        nargs="*",
        default=[],
        help="target start bearings (rad, besides 0): one more loop run (first ramp) and env run from the "
        "loop's start per track each",
    )
    p.add_argument("--steps", type=int, default=1200)
    p.add_argument(
        "--reuse", action="store_true", help="keep the runs OUT.json already holds and do only the rest"
    )
    p.add_argument("--jobs", type=int, default=2, help="worker processes")
    p.add_argument("--out", type=Path, default=Path("reports/policy/sim_to_sim"))
    args = p.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.policy is None:
        from snaketrack.deploy.deploy_cli import DEFAULT_POLICY

        args.policy = str(DEFAULT_POLICY)
    if Path(args.policy).resolve().is_relative_to(Path.cwd()):
        args.policy = os.path.relpath(args.policy)
    seeds = parse_seeds(args.seeds)
    if args.starts < 1 or not seeds:
        p.error("need at least one seed and one start")
    from snaketrack.train.evaluation import start_seeds
    from snaketrack.train.parallel import ordered_map

    # (the run's key, what makes it): the slow runs first, so that the pool's two workers finish together
    pol, n = args.policy, args.steps
    # the loop's starts (ramp, target bearing): every ramp straight ahead, then the first ramp per bearing
    loop_starts = [(ramp, 0.0) for ramp in args.ramps] + [(args.ramps[0], b) for b in args.bearings]
    tasks = [
        (("deploy", s, ramp, b), run_deploy, (pol, s, n, ramp, b)) for ramp, b in loop_starts for s in seeds
    ]
    tasks += [(("env_render", s, s, 0.0), run_env, (pol, s, s, n, "render")) for s in seeds]
    tasks += [
        (("env_straight", s, ramp, b), run_env, (pol, s, s, n, "raycast", ramp, b))
        for ramp, b in loop_starts
        for s in seeds
    ]
    tasks += [
        (("env_raycast", s, st, 0.0), run_env, (pol, s, st, n, "raycast"))
        for s in seeds
        for st in start_seeds(s, args.starts)
    ]
    out_json = Path(f"{args.out}.json")
    runs = json.loads(out_json.read_text())["runs"] if args.reuse and out_json.is_file() else []
    done = {run_key(r) for r in runs}
    tasks = [t for t in tasks if t[0] not in done]
    print(f"sim_to_sim: {len(tasks)} runs to do, {len(runs)} reused", flush=True)
    for r in ordered_map(_call, tasks, args.jobs, start_method="spawn"):
        runs.append(r)
        print(json.dumps(r), flush=True)
    bad = [r for r in runs if r.get("end", "steps") != "steps" or r.get("exit_code", 0) != 0]
    if bad:
        print(f"sim_to_sim: {len(bad)} runs did not complete: {bad}", file=sys.stderr)
    summary = summarise(runs, seeds, args.ramps, args.bearings)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    out_json.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()},
                                                    "summary": summary, "runs": runs}, indent=1))  # fmt: skip
    Path(f"{args.out}.md").write_text(markdown(runs, seeds, summary, args))
    print(json.dumps(summary, indent=1))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
