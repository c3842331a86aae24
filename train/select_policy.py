"""Choose among trained policies on validation tracks that the test report never uses.

Behaviour clones of the same teacher differ from seed to seed, so ``make policy`` trains several and
keeps the best here: random tracks with seeds 2001-2004 (the test reports use the four test tracks with
seeds 1 and 2, the randomized part seeds 1001-1020), the target at constant pace (the strict protocol), 1500
steps, each track once without and once with domain randomization; the score is the mean ATE. A policy
that loses the target on any validation run is ranked last, and one that keeps the wrong distance (its
mean distance after the start, on the runs without randomization, more than ``max_distance_bias_m`` from
4 m) after every policy that keeps the right one: the ATE alone let a policy through that sat 0.11 m back
on these tracks and 0.12-0.18 m back on the test tracks, outside the bar's 4.0 +- 0.15 m on wave.

    python -m snaketrack.train.select_policy runs/seed1/policy.onnx runs/seed2/policy.onnx --copy-to best.onnx
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import tyro

from snaketrack.task import TASK

VALIDATION_SEEDS = (2001, 2002, 2003, 2004)
SETTLE_STEPS = TASK.settle_steps
"""Steps of the start from rest left out of the distance bias (the snake needs about 15 s to catch up)."""
MAX_DISTANCE_BIAS_M = 0.075
"""Default bound (m) on |mean distance - 4 m| after the start: half the bar's 0.15 m."""
REPORT_SEEDS = frozenset({1, 2, *range(1001, 1021)})
"""Random-track seeds the evaluation report uses: never validated on, so that selection cannot see them."""


def score_policy(path: Path, steps: int = 1500, seeds: tuple[int, ...] = VALIDATION_SEEDS) -> dict:
    """Validation measures of one ONNX policy."""
    from snaketrack.onnx_policy import OnnxPolicyController

    return score_controller(lambda: OnnxPolicyController(path), str(path), steps, seeds)


def score_controller(
    make_controller, name: str, steps: int = 1500, seeds: tuple[int, ...] = VALIDATION_SEEDS
) -> dict:
    """Validation measures of the controller `make_controller()` builds (a fresh one per run) on random
    tracks `seeds`, each without and with domain randomization."""
    from snaketrack.metrics import DESIRED_DISTANCE, ate
    from snaketrack.train.evaluation import run_episode
    from snaketrack.train.randomization import DomainRandomization

    ates, kept, errors, settled = [], [], [], []
    for seed in seeds:
        for randomization in (None, DomainRandomization()):
            tr = run_episode(make_controller(), "random", seed, "constant", steps=steps,
                             randomization=randomization)  # fmt: skip
            ates.append(ate(tr.distance, tr.bearing))
            kept.append(tr.end_reason == "steps")
            errors.append(float(np.abs(tr.distance - DESIRED_DISTANCE).mean()))
            if randomization is None:
                settled.append(float(tr.distance[SETTLE_STEPS if tr.steps > SETTLE_STEPS else 0 :].mean()))
    return {
        "policy": name,
        "ate": float(np.mean(ates)),
        "kept": int(np.sum(kept)),
        "runs": len(ates),
        "mean_distance_error_m": float(np.mean(errors)),
        "distance_bias_m": float(np.mean(settled)) - DESIRED_DISTANCE,
    }


BAR_MEAN_TOLERANCE_M = 0.15
"""The policy bar on each test track: mean distance within 4 m +- this (m) ..."""
BAR_MAX_STD_M = 0.30
"""... and its std (m) at most this, over the whole 3000-step run, as the report computes them."""
TEST_BAR_MAX_STD_M = 0.25
"""The stricter per-run bar on each test track: the same mean, the std at most this (m) ..."""
TEST_BAR_MAX_ATE_RATIO = 0.4
"""... and the ATE at most this times the baseline's on the same track and seed."""


def score_policy_bar(
    path: Path,
    steps: int = 3000,
    seeds: tuple[int, ...] = VALIDATION_SEEDS,
    track: str = "mixed",
    pace: str = "constant",
) -> dict:
    """The policy bar's measures of one ONNX policy on validation tracks `track` with `seeds`, in the test
    report's protocol (no randomization, the target at `pace`, `steps` steps): :func:`score_controller_bar`."""
    from snaketrack.onnx_policy import OnnxPolicyController

    return score_controller_bar(lambda: OnnxPolicyController(path), str(path), steps, seeds, track, pace)


def score_controller_bar(
    make_controller,
    name: str,
    steps: int = 3000,
    seeds: tuple[int, ...] = VALIDATION_SEEDS,
    track: str = "mixed",
    pace: str = "constant",
) -> dict:
    """The policy bar's measures of the controller `make_controller()` builds (a fresh one per run) on
    validation tracks `track` with `seeds`, no randomization, the target at `pace`, `steps` steps: per run
    the mean and std of the distance over the whole run, the ATE and the share of steps with the target in
    view; ``within_bar`` counts the runs that keep the target with the mean within 4 m +-
    BAR_MEAN_TOLERANCE_M and the std at most BAR_MAX_STD_M. ``mixed`` tracks are of every kind the test
    tracks are (polylines, sines, zigzags, lines) with other shapes and seeds."""
    from snaketrack.metrics import DESIRED_DISTANCE, ate
    from snaketrack.train.evaluation import run_episode

    runs = []
    for seed in seeds:
        tr = run_episode(make_controller(), track, seed, pace, steps=steps)
        d = tr.distance
        runs.append({"seed": seed, "kept": tr.end_reason == "steps", "mean_m": float(d.mean()),
                     "std_m": float(d.std()), "ate": ate(d, tr.bearing),
                     "time_in_view": float(np.mean(tr.visible))})  # fmt: skip
    within = [
        r["kept"]
        and abs(r["mean_m"] - DESIRED_DISTANCE) <= BAR_MEAN_TOLERANCE_M
        and r["std_m"] <= BAR_MAX_STD_M
        for r in runs
    ]
    return {
        "policy": name,
        "track": track,
        "kept": int(sum(r["kept"] for r in runs)),
        "runs": len(runs),
        "within_bar": int(sum(within)),
        "ate": float(np.mean([r["ate"] for r in runs])),
        "worst_std_m": float(max(r["std_m"] for r in runs)),
        "worst_mean_error_m": float(max(abs(r["mean_m"] - DESIRED_DISTANCE) for r in runs)),
        "per_run": runs,
    }


def add_pace_runs(row: dict, paces: tuple[float, ...], seeds: tuple[int, ...], steps: int) -> dict:
    """`row` (from :func:`score_policy_bar`) with the policy's pace runs: random tracks `seeds`, the target
    at each constant pace in `paces` (m/s), `steps` steps, each run judged by the pace bar (kept, mean after
    the start 4 +- 0.2 m, std <= 0.3 m; :func:`snaketrack.train.pace_table.within_pace_bar`)."""
    from snaketrack.train.pace_table import pace_counts, policy_pace_runs

    runs = policy_pace_runs(Path(row["policy"]), seeds, paces, steps)
    kept, within = pace_counts(runs)
    return {**row, "pace_runs": len(runs), "pace_kept": kept, "pace_within": within, "per_pace_run": runs}


def rank_by_bar(rows: list[dict]) -> list[dict]:
    """`rows` (from :func:`score_policy_bar`, perhaps with :func:`add_pace_runs`) best first: every run kept,
    then the most runs within their bar (the policy bar's and the pace bar's counted together), then the
    lowest mean ATE of the bar's runs."""
    return sorted(
        rows,
        key=lambda r: (
            r["kept"] < r["runs"] or r.get("pace_kept", 0) < r.get("pace_runs", 0),
            -(r["within_bar"] + r.get("pace_within", 0)),
            r["ate"],
        ),
    )


def rank(rows: list[dict], max_distance_bias_m: float = MAX_DISTANCE_BIAS_M) -> list[dict]:
    """`rows` (from :func:`score_policy`) best first: every run kept, then |distance_bias_m| within bound,
    then the lowest mean ATE."""
    return sorted(
        rows,
        key=lambda r: (r["kept"] < r["runs"], abs(r["distance_bias_m"]) > max_distance_bias_m, r["ate"]),
    )


@dataclass(frozen=True)
class SelectArgs:
    """Rank ONNX policies on the validation tracks."""

    policies: tyro.conf.Positional[tuple[Path, ...]]
    steps: int = 1500
    seeds: tuple[int, ...] = VALIDATION_SEEDS
    """Random-track seeds to validate on (more seeds: a less noisy ranking); the reports' (1, 2 and
    1001-1020) are refused."""
    copy_to: Path | None = None
    """Copy the best policy here (e.g. snaketrack/policies/default.onnx)."""
    report: Path | None = None
    """Write the ranking as JSON here."""
    best_to: Path | None = None
    """Write the best policy's path (one line) here, for scripts."""
    max_distance_bias_m: float = MAX_DISTANCE_BIAS_M
    """Rank a policy whose mean distance after the start (runs without randomization) is off 4 m by more
    than this (m) after every policy within it."""
    with_baseline: bool = False
    """Also score the tuned gait-equation baseline (on the same 32-pixel row), for reference; never chosen
    (rule "ate" only)."""
    rule: Literal["ate", "bar"] = "ate"
    """"ate": the mean ATE on random tracks with and without randomization, distance bias bounded (the rule
    the shipped file was chosen by). "bar": the most validation runs within the policy bar (mean 4 +- 0.15 m,
    std <= 0.3 m over the run), then the ATE, on `track` in the test protocol (`steps` 3000 is its length)."""
    track: str = "random"
    """Track kind of the validation runs for rule "bar" ("mixed": every kind the test tracks are)."""
    paces: tuple[float, ...] = ()
    """Rule "bar": also run each policy on random tracks `pace_seeds` with the target at each of these
    constant paces (m/s), judged by the pace bar (mean after the start 4 +- 0.2 m, std <= 0.3 m); the runs
    within it count beside the policy bar's."""
    pace_seeds: tuple[int, ...] = VALIDATION_SEEDS
    pace_steps: int = 1500


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(SelectArgs, args=argv, description=__doc__)
    missing = [p for p in args.policies if not p.is_file()]
    if missing:
        print(f"select_policy: not found: {', '.join(map(str, missing))}")
        return 2
    leaked = sorted(REPORT_SEEDS.intersection(args.seeds))
    if leaked:
        print(
            f"select_policy: seeds {leaked} are the evaluation report's; choose validation seeds outside them"
        )
        return 2
    if args.rule == "bar":
        leaked = sorted(REPORT_SEEDS.intersection(args.pace_seeds)) if args.paces else []
        if leaked:
            print(f"select_policy: --pace-seeds {leaked} are the evaluation report's; choose others")
            return 2
        rows = [score_policy_bar(p, args.steps, args.seeds, args.track) for p in args.policies]
        if args.paces:
            rows = [add_pace_runs(r, args.paces, args.pace_seeds, args.pace_steps) for r in rows]
        rows = rank_by_bar(rows)
        for r in rows:
            pace = f"  pace bar {r['pace_within']}/{r['pace_runs']}" if "pace_runs" in r else ""
            print(f"{r['policy']:<40} within bar {r['within_bar']}/{r['runs']}{pace}  kept {r['kept']}/{r['runs']}  "
                  f"ATE {r['ate']:.4f}  worst std {r['worst_std_m']:.3f} m  worst |mean - 4| "
                  f"{r['worst_mean_error_m']:.3f} m")  # fmt: skip
        return _finish(args, rows, [])
    rows = rank([score_policy(p, args.steps, args.seeds) for p in args.policies], args.max_distance_bias_m)
    reference = []
    if args.with_baseline:
        from snaketrack.controller import GaitEquationController

        reference.append(
            score_controller(
                lambda: GaitEquationController(camera="raycast"), "baseline", args.steps, args.seeds
            )
        )
    for r in rows + reference:
        print(
            f"{r['policy']:<40} ATE {r['ate']:.4f}  kept {r['kept']}/{r['runs']}  "
            f"|d-4| {r['mean_distance_error_m']:.3f} m  bias {r['distance_bias_m']:+.3f} m"
        )
    return _finish(args, rows, reference)


def _finish(args: SelectArgs, rows: list[dict], reference: list[dict]) -> int:
    """Print the best, write the report and the copies the arguments ask for."""
    best = Path(rows[0]["policy"])
    print(f"best: {best}")
    if args.report is not None:
        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(
            json.dumps(
                {
                    "rule": args.rule,
                    "track": args.track if args.rule == "bar" else "random",
                    "validation_seeds": args.seeds,
                    "steps": args.steps,
                    **(
                        {"paces": args.paces, "pace_seeds": args.pace_seeds, "pace_steps": args.pace_steps}
                        if args.paces
                        else {}
                    ),  # fmt: skip
                    "max_distance_bias_m": args.max_distance_bias_m,
                    "ranking": rows,
                    "reference": reference,
                },
                indent=2,
            )  # fmt: skip
        )
    if args.best_to is not None:
        args.best_to.parent.mkdir(parents=True, exist_ok=True)
        args.best_to.write_text(f"{best}\n")
    if args.copy_to is not None:
        args.copy_to.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(best, args.copy_to)
        print(f"copied to {args.copy_to}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
