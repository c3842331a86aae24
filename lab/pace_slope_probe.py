"""Where does the learned policy's distance-against-pace slope come from: the controller, or the world?

Runs hand-made speed loops and ONNX policy files on validation random tracks at constant paces (the pace
diagnostic's seeds 2001 and 2002, 1500 steps) in four worlds: clean, the training's full domain
randomization, its physics and sensor part only, and its perception part only (nominal physics). It prints
the mean and std of the distance after step 300 (m), "L" where the target was lost.

The loops are :class:`snaketrack.controller.PacedGaitController`'s: the shipped gains ("paced": PI plus a
rate term) and proportional-only variants ("P kp=...", rad of amplitude per metre of distance error; the
paced loop's own kp is 0.478, about 2 of the gait interface's level units per metre).

Usage::

    python lab/pace_slope_probe.py --policies reports/learned/learned.onnx --worlds clean full
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import tyro

from snaketrack.controller import PacedGaitController, PacedSpeedLoop
from snaketrack.sim.tracks import PaceRule
from snaketrack.train.perception_noise import NO_PERCEPTION_NOISE, PerceptionRandomization
from snaketrack.train.perception_terms import nominal_world
from snaketrack.train.randomization import DomainRandomization

PACES = (0.0, 0.15, 0.3, 0.45)


def world(name: str, pace: float) -> DomainRandomization | None:
    """The randomization of world `name` ("clean", "full", "physics", "perception") at a constant `pace`."""
    if name == "clean":
        return None
    if name == "full":
        return DomainRandomization(target_speed=(pace, pace))
    if name == "physics":
        return DomainRandomization(target_speed=(pace, pace), perception=NO_PERCEPTION_NOISE)
    if name == "perception":
        return nominal_world(PerceptionRandomization(), pace)
    raise ValueError(f"unknown world {name!r}; choose clean, full, physics or perception")


def controllers(gains: tuple[float, ...], policies: tuple[str, ...]) -> dict[str, Callable[[], object]]:
    """Builders of every controller to run, by label."""
    from snaketrack.onnx_policy import OnnxPolicyController

    loop = PacedSpeedLoop()
    makers: dict[str, Callable[[], object]] = {"paced": PacedGaitController}
    for kp in gains:
        p_only = replace(loop, amplitude_kp=kp, amplitude_ki=0.0, amplitude_kd=0.0)
        makers[f"P kp={kp}"] = lambda p_only=p_only: PacedGaitController(loop=p_only)
    for path in policies:
        makers[path] = lambda path=path: OnnxPolicyController(path)
    return makers


def settled(distance: np.ndarray, steps: int, settle: int = 300) -> str:
    """ "mean/std" of the distance after `settle` steps, with "L" if the run ended before `steps`."""
    d = np.asarray(distance)[settle:]
    return f"{d.mean():.2f}/{d.std():.2f}{'' if len(distance) >= steps else 'L'}"


@dataclass(frozen=True)
class Args:
    policies: tuple[str, ...] = ()
    """ONNX policy files to run beside the hand-made loops."""
    gains: tuple[float, ...] = (0.478, 1.0)
    """kp of the proportional-only loops (rad per m)."""
    worlds: tuple[str, ...] = ("clean", "full", "physics", "perception")
    seeds: tuple[int, ...] = (2001, 2002)
    steps: int = 1500


def main(args: Args) -> None:
    from snaketrack.train.evaluation import run_episode

    print(
        f"mean/std of the distance (m) after step 300 at {', '.join(map(str, PACES))} m/s; seeds {args.seeds}"
    )
    for world_name in args.worlds:
        for label, make in controllers(args.gains, args.policies).items():
            cells = []
            for pace in PACES:
                runs = [
                    run_episode(make(), "random", seed, PaceRule("constant", speed=pace), steps=args.steps,
                                randomization=world(world_name, pace), head_speed="kinematic")
                    for seed in args.seeds
                ]  # fmt: skip
                cells.append(" ".join(settled(r.distance, args.steps) for r in runs))
            print(f"{world_name:<10} {label:<32} " + " | ".join(cells), flush=True)


if __name__ == "__main__":
    main(tyro.cli(Args))
