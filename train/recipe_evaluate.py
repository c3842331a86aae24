"""The recipe's ``evaluate`` stage: the chosen policy on the four test tracks against the tuned baseline
(``snaketrack eval``'s report), on random tracks at each constant pace (the pace table), and in view on
validation tracks."""

from __future__ import annotations

import json
import math
from pathlib import Path

from snaketrack.train.pace_table import pace_bar, policy_pace_runs
from snaketrack.train.recipe_config import Recipe
from snaketrack.train.recipe_manifest import POLICY_FILE
from snaketrack.train.recipe_select import meets_test_bar


def evaluate(recipe: Recipe, run_dir: Path) -> dict:
    from snaketrack.train.eval_cli import main as eval_main

    cfg = recipe.evaluate
    policy = run_dir / POLICY_FILE
    out = run_dir / "evaluate"
    argv = ["--controllers", "baseline", "--policy", str(policy), "--seeds", *map(str, cfg.test_seeds),
            "--protocols", "authors", "--tracks", *cfg.tracks, "--steps", str(cfg.steps), "--out", str(out),
            "--no-progress", "--jobs", str(recipe.task.workers)]  # fmt: skip
    if eval_main(argv) != 0:
        raise RuntimeError(f"snaketrack eval {' '.join(argv)} failed")
    report = json.loads((out / "report.json").read_text())
    pace_rows = policy_pace_runs(policy, cfg.pace_seeds, cfg.paces, cfg.steps)
    in_view = validation_in_view(policy, cfg.in_view_seeds, cfg.steps)
    summary = {
        "test_tracks": bar_on_test_tracks(report),
        "pace_table": pace_rows,
        "pace_bar": pace_bar(pace_rows),
        "validation_in_view": in_view,
    }
    (out / "recipe_summary.json").write_text(json.dumps(summary, indent=1))
    scoring = (2 * len(cfg.test_seeds) * len(cfg.tracks) + len(pace_rows) + len(in_view["runs"])) * cfg.steps
    return {
        "outputs": [out / "report.json", out / "recipe_summary.json"],
        "scoring_steps": scoring,
        "result": summary,
    }


def validation_in_view(policy: Path, seeds: tuple[int, ...], steps: int) -> dict:
    """The ONNX `policy` on validation "mixed" tracks `seeds` (every kind the test tracks are, other shapes
    and seeds), the test report's protocol (the authors' pace, `steps` steps): per run the share of steps
    with the target in view, whether the run kept it to the end, and the mean and std of the distance (m);
    ``all_in_view``: every run kept the target in view throughout."""
    from snaketrack.train.select_policy import score_policy_bar

    scored = score_policy_bar(policy, steps, seeds, "mixed", "authors")
    runs = [{k: r[k] for k in ("seed", "kept", "time_in_view", "mean_m", "std_m")} for r in scored["per_run"]]
    return {"runs": runs, "all_in_view": all(r["kept"] and r["time_in_view"] == 1.0 for r in runs)}


def bar_on_test_tracks(report: dict) -> dict:
    """Per test-track run, the per-run bar (:func:`meets_test_bar`)."""
    base = {(r["track"], r["seed"]): r for r in report["runs"] if r["controller"] == "gait_equation"}
    rows = []
    for r in report["runs"]:
        if r["controller"] == "gait_equation":
            continue
        b = base.get((r["track"], r["seed"]))
        ratio = r["ate"] / b["ate"] if b and b["ate"] > 0 else math.nan
        d = r["distance"]
        met = meets_test_bar(not r["target_lost"], r["time_in_view"], d["mean"], d["std"], ratio)
        rows.append({"track": r["track"], "seed": r["seed"], "mean_m": d["mean"], "std_m": d["std"],
                     "time_in_view": r["time_in_view"], "ate": r["ate"], "baseline_ate": b["ate"] if b else None,
                     "ate_ratio": ratio, "met": bool(met)})  # fmt: skip
    return {"runs": rows, "met": all(r["met"] for r in rows)}
