"""The recipe's ``select`` stage: every candidate policy on validation runs only, the best one kept.

The runs: random tracks with the target at each constant pace (the pace bar), a standing target on more
random tracks, and the test tracks' kinds on validation seeds in the test report's protocol, each judged by
the per-run bar (:func:`meets_test_bar`) against the tuned baseline on the same run. The baseline's runs are
the same for every seed of a recipe and are cached beside the seeds' folders (:data:`BASELINE_CACHE`).
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import asdict
from functools import partial
from pathlib import Path

import numpy as np

from snaketrack.train.pace_table import pace_counts, policy_pace_runs
from snaketrack.train.recipe_config import Recipe, SelectStage
from snaketrack.train.recipe_manifest import POLICY_FILE

BASELINE_CACHE = "baseline_bar_ates.json"
"""The baseline's ATE on each bar run, in the recipe's run folder (beside the seeds' folders)."""


def score_candidate(policy: Path, cfg: SelectStage, baseline_ates: dict[tuple[str, int], float]) -> dict:
    """A policy file on the selection's validation runs (the pace runs, the standing runs and the bar runs),
    ranked by :func:`ranking`; `baseline_ates` from :func:`baseline_bar_ates`."""
    runs = policy_pace_runs(policy, cfg.seeds, cfg.paces, cfg.steps)
    runs += policy_pace_runs(policy, cfg.standing_seeds, (0.0,), cfg.steps)
    bar = bar_runs(policy, cfg, baseline_ates)
    return {"policy": str(policy), "runs": runs, "bar_runs": bar, **ranking(runs, bar)}


def bar_runs(policy: Path, cfg: SelectStage, baseline_ates: dict[tuple[str, int], float]) -> list[dict]:
    """The ONNX `policy` on the selection's bar runs, each with its ATE ratio to the baseline's and whether
    it meets the per-run bar."""
    from snaketrack.train.select_policy import score_policy_bar

    rows = []
    for track in cfg.bar_tracks:
        scored = score_policy_bar(policy, cfg.bar_steps, cfg.bar_seeds, track, "authors")
        for r in scored["per_run"]:
            base = baseline_ates[(track, r["seed"])]
            ratio = r["ate"] / base if base > 0 else math.nan
            rows.append({"track": track, **r, "ate_ratio": ratio,
                         "met": meets_test_bar(r["kept"], r["time_in_view"], r["mean_m"], r["std_m"], ratio)})  # fmt: skip
    return rows


def baseline_bar_ates(cfg: SelectStage, jobs: int, cache: Path | None = None) -> dict[tuple[str, int], float]:
    """The tuned baseline's ATE on each bar run (track, seed), as ``snaketrack eval`` runs it (the paper's
    128 x 80 frame: about 10-20 ms a step here, so 40 runs of 3000 steps take minutes). The runs are the
    same for every seed of a recipe, so they are kept in `cache` (JSON) and read back from it when its
    protocol, steps, camera and gains match (:func:`baseline_description`); runs missing from it are made
    and added."""
    from snaketrack.train.parallel import ordered_map

    runs = [(track, seed) for track in cfg.bar_tracks for seed in cfg.bar_seeds]
    made_by = baseline_description(cfg.bar_steps)
    known: dict[tuple[str, int], float] = {}
    if cache is not None and cache.is_file():
        try:
            data = json.loads(cache.read_text())
            if data.get("made_by") == made_by:
                known = {(r["track"], r["seed"]): float(r["ate"]) for r in data["runs"]}
        except (OSError, ValueError, KeyError, TypeError):
            known = {}  # unreadable: made again and written over
    missing = [run for run in runs if run not in known]
    known.update(
        zip(missing, ordered_map(partial(baseline_ate, steps=cfg.bar_steps), missing, jobs), strict=True)
    )
    if cache is not None and missing:
        rows = [{"track": t, "seed": s, "ate": a} for (t, s), a in sorted(known.items())]
        tmp = cache.with_suffix(".tmp")
        tmp.write_text(json.dumps({"made_by": made_by, "runs": rows}, indent=1))
        tmp.replace(cache)
    return {run: known[run] for run in runs}


def baseline_description(steps: int) -> dict:
    """What a cached baseline ATE depends on: the protocol, the steps, the baseline's camera and gains."""
    from snaketrack.controller import GaitParams
    from snaketrack.train.eval_cli import EvalConfig

    return json.loads(json.dumps({"controller": "gait_equation", "protocol": "authors", "steps": steps,
                                  "camera": EvalConfig().baseline_camera, "params": asdict(GaitParams())}))  # fmt: skip


def baseline_ate(run: tuple[str, int], steps: int) -> float:
    from snaketrack.metrics import ate
    from snaketrack.train.eval_cli import EvalConfig, make_controller
    from snaketrack.train.evaluation import run_episode

    track, seed = run
    tr = run_episode(make_controller("baseline", None, EvalConfig()), track, seed, "authors", steps=steps)
    return ate(tr.distance, tr.bearing)


def score_candidates(
    candidates: list[Path], cfg: SelectStage, jobs: int, baseline_ates: dict[tuple[str, int], float]
) -> list[dict]:
    """:func:`score_candidate` for each file, in order, over `jobs` processes (1: in this one)."""
    from snaketrack.train.parallel import ordered_map

    return list(ordered_map(partial(score_candidate, cfg=cfg, baseline_ates=baseline_ates), candidates, jobs))


def ranking(runs: list[dict], bar: list[dict] = ()) -> dict:
    """Sort key of a candidate from its pace runs and its `bar` runs: every run kept first, then the number
    of runs within their bar (the pace bar, :func:`snaketrack.train.pace_table.within_pace_bar`, and the
    per-run bar, :func:`meets_test_bar`), then the mean ATE ratio to the baseline on the bar runs, then
    the mean ATE of the pace runs (lower is better)."""
    kept, within = pace_counts(runs)
    return {
        "kept": kept + sum(r["kept"] for r in bar),
        "within_bar": within + sum(r["met"] for r in bar),
        "mean_ate_ratio": float(np.mean([r["ate_ratio"] for r in bar])) if bar else 0.0,
        "mean_ate": float(np.mean([r["ate"] for r in runs])),
    }


def ranking_key(score: dict) -> tuple:
    """Sort key of a :func:`ranking` (best first)."""
    return (-score["kept"], -score["within_bar"], score["mean_ate_ratio"], score["mean_ate"])


def select(recipe: Recipe, run_dir: Path, stages: list[Path], clone: Path | None = None) -> dict:
    """Score every checkpoint of the PPO `stages` (and the `clone` model .zip, if given: a PPO stage that
    only made it worse must not cost the warm start) on the validation runs; the best becomes the policy."""
    from snaketrack.train.export import export_onnx

    cfg = recipe.select
    zips = [] if clone is None else [clone]
    for stage_dir in stages:
        zips += sorted(stage_dir.glob("checkpoints/ppo_*_steps.zip")) + [stage_dir / "best" / "model.zip"]
    candidates = []
    for z in zips:
        onnx = z.with_suffix(".onnx")
        if not onnx.is_file():
            export_onnx(z, onnx)
        candidates.append(onnx)
    baseline_ates = baseline_bar_ates(cfg, recipe.task.workers, run_dir.parent / BASELINE_CACHE)
    scores = score_candidates(candidates, cfg, recipe.task.workers, baseline_ates)
    order = sorted(range(len(scores)), key=lambda i: ranking_key(scores[i]))
    chosen = candidates[order[0]]
    shutil.copyfile(chosen, run_dir / POLICY_FILE)
    (run_dir / "selection.json").write_text(json.dumps({"chosen": str(chosen), "scores": scores}, indent=1))
    pace_steps = (len(cfg.seeds) * len(cfg.paces) + len(cfg.standing_seeds)) * cfg.steps
    bar_steps = len(cfg.bar_tracks) * len(cfg.bar_seeds) * cfg.bar_steps
    keys = ("kept", "within_bar", "mean_ate_ratio", "mean_ate")
    return {"outputs": [run_dir / POLICY_FILE, run_dir / "selection.json"],
            "scoring_steps": (pace_steps + bar_steps) * len(candidates) + bar_steps,
            "result": {"chosen": str(chosen), **{k: scores[order[0]][k] for k in keys},
                       "runs": len(scores[order[0]]["runs"]) + len(scores[order[0]]["bar_runs"]),
                       "candidates": len(candidates)}}  # fmt: skip


def meets_test_bar(kept: bool, time_in_view: float, mean_m: float, std_m: float, ate_ratio: float) -> bool:
    """The per-run bar: the target kept and in view at every step, the mean distance 4.0 +- 0.15 m
    and its std <= 0.25 m over the run, the ATE <= 0.4x the baseline's on the same track and seed (a NaN
    ratio, no baseline, fails)."""
    from snaketrack.metrics import DESIRED_DISTANCE
    from snaketrack.train.select_policy import (
        BAR_MEAN_TOLERANCE_M,
        TEST_BAR_MAX_ATE_RATIO,
        TEST_BAR_MAX_STD_M,
    )

    return bool(kept and time_in_view == 1.0 and abs(mean_m - DESIRED_DISTANCE) <= BAR_MEAN_TOLERANCE_M
                and std_m <= TEST_BAR_MAX_STD_M and ate_ratio <= TEST_BAR_MAX_ATE_RATIO)  # fmt: skip
