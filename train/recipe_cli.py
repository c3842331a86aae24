"""``snaketrack recipe``: run a recipe, the whole pipeline that makes a policy file, one folder per seed.

A recipe is the learning stages, a selection of the best candidate on validation tracks only, and its
evaluation on the test tracks, the pace table and validation tracks (docs/training.md). The default one
learns by demonstrations of a gait-equation teacher, a behaviour clone of them and two anchored PPO stages;
the learned one by PPO alone, from scratch, through the gait generator. Seed n runs in RUN_DIR/seed_<n> and ends with
RUN_DIR/seed_<n>/policy.onnx and its reports in RUN_DIR/seed_<n>/evaluate/. Running the same command again
goes on where a run stopped, stage by stage. Several seeds run as Ray trials, locally or on a cluster.

Recipes: "default" makes the shipped policy (1.75M env steps); "learned" learns one from scratch (3M env
steps, no demonstrations); "smoke" and "learned-smoke" run their stages on a few thousand steps to check
that the pipeline works here (their policies do not track).

Usage::

    snaketrack recipe default --seeds 1            # the shipped policy's run, RUN_DIR/seed_1
    snaketrack recipe default --seeds 1 2 3        # one Ray trial per seed on this machine
    snaketrack recipe default --seeds 1 2 3 --address ray://head:10001    # a Ray cluster
    snaketrack recipe learned --seeds 1 2 3        # PPO from scratch, one trial per seed
    snaketrack recipe smoke --run-dir /tmp/smoke   # does the pipeline run here?

Exit codes: 0 every seed done; 1 a trial failed (the others go on); 2 bad arguments; 130 Ctrl-C (the
running PPO stage saved a checkpoint; run the same command again to go on).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import tyro

from snaketrack.train.ppo import INTERRUPTED_EXIT
from snaketrack.train.recipe import run_recipe, seed_dir, summary_line
from snaketrack.train.recipe_config import RECIPES
from snaketrack.train.recipe_manifest import RecipeInterrupted
from snaketrack.usage import UsageError, wrapped_help


@dataclass(frozen=True)
class RecipeArgs:
    """The recipe, its seeds and where they run."""

    recipe: tyro.conf.Positional[Literal["default", "learned", "smoke", "learned-smoke"]] = "default"
    """Which recipe (snaketrack.train.recipe_config's RECIPES)."""
    run_dir: str = "runs/recipe"
    """Parent folder; seed n runs in RUN_DIR/seed_<n>, and running the same command again goes on there."""
    seeds: tuple[int, ...] = (1,)
    """One trial per seed. One seed runs in this process; several go through Ray."""
    address: str | None = None
    """A Ray cluster to run the trials on (default: RAY_ADDRESS if set, else a local Ray with this machine's
    cores). On a cluster every node needs snaketrack installed and RUN_DIR on storage they share."""
    ray: bool = False
    """Use Ray even for one seed."""
    cpus_per_trial: int = 2
    """Cores Ray reserves per trial (the PPO stages run 2 env processes)."""
    overwrite: bool = False
    """Remove each seed's folder and start it again."""


def check_args(args: RecipeArgs) -> None:
    """Raise UsageError, saying what to do, for arguments that cannot run."""
    if args.recipe not in RECIPES:
        raise UsageError(f"unknown recipe {args.recipe!r}; choose one of {', '.join(RECIPES)}")
    if not args.seeds:
        raise UsageError("give at least one --seeds value")
    if len(set(args.seeds)) != len(args.seeds):
        raise UsageError(f"--seeds has repeats: {args.seeds}")
    if args.cpus_per_trial < 1:
        raise UsageError(f"--cpus-per-trial must be >= 1, got {args.cpus_per_trial}")
    run_dir = Path(args.run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise UsageError(f"--run-dir {args.run_dir!r} is a file, not a folder")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``snaketrack recipe``: 0 done, 1 a trial failed, 2 bad arguments, 130 Ctrl-C."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = tyro.cli(RecipeArgs, args=argv, description=wrapped_help(__doc__), prog="snaketrack recipe")
    except SystemExit as exc:  # tyro exits 2 on a parse error and 0 on --help
        return int(exc.code or 0)
    try:
        check_args(args)
        use_ray = args.ray or len(args.seeds) > 1 or args.address or os.environ.get("RAY_ADDRESS")
        if use_ray:
            from snaketrack.train.recipe_ray import run_trials

            outcomes = run_trials(
                args.recipe, args.run_dir, args.seeds, args.address, args.cpus_per_trial, args.overwrite
            )
        else:
            seed = args.seeds[0]
            outcomes = {
                seed: run_recipe(RECIPES[args.recipe], seed_dir(args.run_dir, seed), seed, args.overwrite)
            }
    except UsageError as err:
        print(f"snaketrack recipe: error: {err}", file=sys.stderr)
        return 2
    except (RecipeInterrupted, KeyboardInterrupt) as err:
        print(f"snaketrack recipe: interrupted ({err}); run the same command again to go on", file=sys.stderr)
        return INTERRUPTED_EXIT
    failed = False
    for seed, outcome in outcomes.items():
        if isinstance(outcome, BaseException):
            failed = True
            print(f"seed {seed}: failed: {outcome}", file=sys.stderr)
        else:
            print(summary_line(seed, outcome))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
