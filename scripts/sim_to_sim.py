"""Sim-to-sim, measured on many tracks: the shipped policy in the training env against the deploy loop.

    python scripts/sim_to_sim.py --seeds 1-12 --starts 8 --jobs 2 --out reports/policy/sim_to_sim

Per random track (authors' pace, `--steps` control steps) it runs the policy
- in the training env as trained: the ray-cast coverage row, from `--starts` initial joint-angle draws
  (the env's reset seed; the track stays the same), to see how much one track's ATE moves with the start;
- in the training env with the deploy path's camera: the 640 x 400 render through the colour classifier;
- through the deploy loop on the simulated robot (``--bus sim``, lockstep): the render, the CAN bus, the
  simulated servos, the safety layer and the start-up ramp, with the robot's kinematic head speed.

It writes ``OUT.json`` (every run's figures) and ``OUT.md`` (the table and the pooled comparison). It sits
outside the package because it drives both ``snaketrack.train`` and ``snaketrack.deploy``, which never
import each other.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

RENDER_SIZE = (640, 400)
"""The deploy path's simulated camera (``snaketrack.sim.backend.SimCamera``'s default)."""


def _figures(distance: np.ndarray, bearing: np.ndarray) -> dict:
    from snaketrack.metrics import ate

    return {
        "ate": ate(distance, bearing),
        "distance_mean": float(np.mean(distance)),
        "distance_std": float(np.std(distance)),
    }


def run_env(policy: str, track_seed: int, start_seed: int, steps: int, camera: str) -> dict:
    """One training-env run: its figures, the run's kind, seeds and end."""
    from snaketrack.onnx_policy import OnnxPolicyController
    from snaketrack.train.evaluation import run_episode

    tr = run_episode(OnnxPolicyController(Path(policy)), "random", track_seed, pace="authors", steps=steps,
                     camera=camera, render_size=RENDER_SIZE if camera == "render" else None,
                     start_seed=start_seed)  # fmt: skip
    kind = "env_raycast" if camera == "raycast" else "env_render"
    return {"kind": kind, "track_seed": track_seed, "start_seed": start_seed, "end": tr.end_reason,
            **_figures(tr.distance, tr.bearing)}  # fmt: skip


def run_deploy(policy: str, track_seed: int, steps: int) -> dict:
    """One deploy-loop run on the simulated robot (lockstep, no recording)."""
    from snaketrack.deploy.deploy_cli import DeployArgs, build_and_run
    from snaketrack.interface import POLICY_INTERFACE

    summary, code = build_and_run(
        DeployArgs(bus="sim", realtime=False, policy=policy, track="random", track_seed=track_seed,
                   pace="authors", duration=steps * POLICY_INTERFACE.control_period_s, record=False)
    )  # fmt: skip
    t = summary["tracking"]
    return {"kind": "deploy", "track_seed": track_seed, "exit_code": code, "ticks": summary["ticks"],
            "stop_reason": summary["stop_reason"], "ate": t["ate"], "distance_mean": t["distance_mean"],
            "distance_std": t.get("distance_std", float("nan"))}  # fmt: skip


def _call(task: tuple) -> dict:
    fn, args = task
    return fn(*args)


def summarise(runs: list[dict], seeds: list[int]) -> dict:
    """Pooled ATEs (sums over the tracks, as the sim-to-sim test pools them) and the env's spread."""
    by = {(r["kind"], r["track_seed"], r.get("start_seed")): r for r in runs}
    starts = sorted({r["start_seed"] - r["track_seed"] for r in runs if r["kind"] == "env_raycast"})
    pooled_starts = [sum(by["env_raycast", s, s + j]["ate"] for s in seeds) for j in starts]
    env_mean = float(np.mean(pooled_starts))
    deploy = sum(by["deploy", s, None]["ate"] for s in seeds)
    render = sum(by["env_render", s, s]["ate"] for s in seeds)
    same_start = pooled_starts[starts.index(0)]
    return {
        "tracks": len(seeds),
        "env_raycast_pooled_same_start": same_start,
        "env_raycast_pooled_over_starts": {"mean": env_mean, "min": float(np.min(pooled_starts)),
                                           "max": float(np.max(pooled_starts)),
                                           "std": float(np.std(pooled_starts)), "each": pooled_starts},
        "env_render_pooled": render,
        "deploy_pooled": deploy,
        "deploy_vs_env_same_start": deploy / same_start - 1,
        "deploy_vs_env_mean_over_starts": deploy / env_mean - 1,
        "deploy_vs_env_render": deploy / render - 1,
        "env_render_vs_env_raycast_mean": render / env_mean - 1,
    }  # fmt: skip


def markdown(runs: list[dict], seeds: list[int], s: dict, args) -> str:
    by = {(r["kind"], r["track_seed"], r.get("start_seed")): r for r in runs}
    lines = [
        "# Sim-to-sim on many tracks: training env against the deploy loop",
        "",
        f"`python scripts/sim_to_sim.py --seeds {args.seeds} --starts {args.starts} --steps {args.steps}` with "
        f"`{args.policy}`: random tracks, authors' pace, {args.steps} steps, kinematic head speed on both paths.",
        "",
        "| track | env ray-cast, same start | env ray-cast over starts (mean, min-max) | env 640x400 render | deploy loop |",
        "|---|---|---|---|---|",
    ]
    from snaketrack.train.evaluation import start_seeds

    for seed in seeds:
        ray = [by["env_raycast", seed, st]["ate"] for st in start_seeds(seed, args.starts)]
        lines.append(
            f"| {seed} | {ray[0]:.5f} | {np.mean(ray):.5f} ({min(ray):.5f}-{max(ray):.5f}) | "
            f"{by['env_render', seed, seed]['ate']:.5f} | {by['deploy', seed, None]['ate']:.5f} |"
        )
    o = s["env_raycast_pooled_over_starts"]
    lines += [
        "",
        f"Pooled ATE (sum over the {len(seeds)} tracks): env ray-cast same start "
        f"{s['env_raycast_pooled_same_start']:.5f}; over {args.starts} starts mean {o['mean']:.5f} "
        f"(min {o['min']:.5f}, max {o['max']:.5f}, std {o['std'] / o['mean']:.1%} of the mean); env render "
        f"{s['env_render_pooled']:.5f}; deploy loop {s['deploy_pooled']:.5f}.",
        "",
        f"- deploy vs env ray-cast, mean over starts: {s['deploy_vs_env_mean_over_starts']:+.1%}",
        f"- deploy vs env ray-cast, same start only: {s['deploy_vs_env_same_start']:+.1%}",
        f"- deploy vs env with the deploy path's render: {s['deploy_vs_env_render']:+.1%}",
        f"- env render vs env ray-cast (mean over starts): {s['env_render_vs_env_raycast_mean']:+.1%}",
        "",
    ]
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
    p.add_argument("--steps", type=int, default=1200)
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

    # the slow runs first, so that the pool's two workers finish together
    tasks = [(run_deploy, (args.policy, s, args.steps)) for s in seeds]
    tasks += [(run_env, (args.policy, s, s, args.steps, "render")) for s in seeds]
    tasks += [
        (run_env, (args.policy, s, st, args.steps, "raycast"))
        for s in seeds
        for st in start_seeds(s, args.starts)
    ]
    runs = []
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=get_context("spawn")) as pool:
        for r in pool.map(_call, tasks):
            runs.append(r)
            print(json.dumps(r), flush=True)
    bad = [r for r in runs if r.get("end", "steps") != "steps" or r.get("exit_code", 0) != 0]
    if bad:
        print(f"sim_to_sim: {len(bad)} runs did not complete: {bad}", file=sys.stderr)
    summary = summarise(runs, seeds)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    Path(f"{args.out}.json").write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()},
                                                    "summary": summary, "runs": runs}, indent=1))  # fmt: skip
    Path(f"{args.out}.md").write_text(markdown(runs, seeds, summary, args))
    print(json.dumps(summary, indent=1))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
