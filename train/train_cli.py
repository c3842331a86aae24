"""``snaketrack train``: train a PPO policy (stable-baselines3) in the simulated env, SnakeTracking-v0.

One PPO run as configured by the options below, into one run folder. The whole pipeline that makes the
shipped policy (demonstrations, PPO stages, selection on validation tracks, evaluation) is
``snaketrack recipe``.

Usage::

    snaketrack train --run-dir runs/ppo --total-steps 3000000 --seed 1
    snaketrack train --run-dir runs/ppo --interface speed-loop --command-memory mean
    snaketrack train --resume runs/ppo                    # go on with a run, its saved settings
    snaketrack train --resume runs/ppo --total-steps 500000   # ... 500k steps more

On the terminal: steps, steps/s and ETA, and every --eval-every steps the deterministic policy (what
export ships) on a validation track: mean |d - 4 m|, time in view, ATE. Logs go to RUN_DIR (progress.csv,
log.txt, and TensorBoard when it is installed). The best evaluation's checkpoint is kept in RUN_DIR/best/
and evaluated at the end on other validation tracks. Export a run with ``snaketrack export RUN_DIR/model.zip``.

``--resume RUN_DIR`` goes on with a run from where it stands (its final model, else its latest
checkpoint), with the settings saved in RUN_DIR/config.json, and appends to its logs; ``--resume
CHECKPOINT.zip`` starts from that checkpoint with the options given.

Exit codes: 0 trained; 2 bad arguments (nothing is written); 130 stopped by Ctrl-C, which saves a
checkpoint (model and normalization) in RUN_DIR/checkpoints/ so that a script or make stops instead of
exporting an unfinished run. A folder that holds a run is refused unless --resume or --overwrite is given.
"""

from __future__ import annotations

import sys
from pathlib import Path

import tyro

from snaketrack.train.ppo import INTERRUPTED_EXIT, train
from snaketrack.train.train_config import TrainConfig, resumed_config
from snaketrack.usage import UsageError, wrapped_help


def _resume_total_steps(argv: list[str], cfg: TrainConfig) -> int | None:
    """With ``--resume RUN_DIR``: the --total-steps given, or None (to the run's planned end). Any other
    option is refused: the run goes on with its saved settings."""
    given = {a.split("=")[0] for a in argv if a.startswith("--")} - {"--resume", "--total-steps"}
    if given:
        raise UsageError(f"--resume RUN_DIR goes on with the run's saved settings; drop {', '.join(sorted(given))} "
                         "(or resume a checkpoint .zip with options of your own)")  # fmt: skip
    return cfg.total_steps if any(a.split("=")[0] == "--total-steps" for a in argv) else None


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``snaketrack train``: 0 when trained, 2 for bad arguments, 130 after Ctrl-C."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        cfg = tyro.cli(TrainConfig, args=argv, description=wrapped_help(__doc__), prog="snaketrack train")
    except SystemExit as exc:  # tyro exits 2 on a parse error and 0 on --help
        return int(exc.code or 0)
    try:
        if cfg.resume and Path(cfg.resume).is_dir():
            cfg = resumed_config(Path(cfg.resume), _resume_total_steps(argv, cfg))
        result = train(cfg)
    except UsageError as err:
        print(f"snaketrack train: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("snaketrack train: interrupted (Ctrl-C twice, or during the final evaluation); the checkpoints "
              f"saved so far are in {cfg.run_dir}/checkpoints/", file=sys.stderr)  # fmt: skip
        return INTERRUPTED_EXIT
    if result.interrupted:
        return INTERRUPTED_EXIT
    print(f"trained {result.steps:,} steps; run folder: {result.run_dir} (final policy: {result.checkpoint})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
