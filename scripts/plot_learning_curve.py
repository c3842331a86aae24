"""Learning curves of a learned-recipe run in tracking terms, against env steps: docs/learned_policy_curve.png.

Two sources, both on validation tracks only (never the test tracks):

- the selection's scoring of every checkpoint (RUN/selection.json): the bar runs (the test tracks' kinds on
  validation seeds, the authors' pace, 3000 steps) and the pace runs (random tracks at a constant 0-0.45
  m/s); per checkpoint, the mean over runs of the distance, its std, the time in view and, on the bar runs,
  the ATE over the tuned baseline's on the same run;
- the training run's own deterministic evaluation (RUN/learned/progress.csv, every --eval-every steps: one
  validation track, constant pace, 600 steps), the thin line.

    python scripts/plot_learning_curve.py runs/learned/seed_1 --out docs/learned_policy_curve.png
"""

from __future__ import annotations

import argparse
import csv
import json
import re
from pathlib import Path

import numpy as np


def checkpoint_steps(policy: str) -> int | None:
    """The env steps of a checkpoint file name (``ppo_<steps>_steps.onnx``); None for other candidates."""
    m = re.search(r"ppo_(\d+)_steps", policy)
    return int(m.group(1)) if m else None


def selection_curve(selection: dict) -> list[dict]:
    """Per checkpoint, in step order: steps and the means over its validation runs."""
    rows = []
    for s in selection["scores"]:
        steps = checkpoint_steps(s["policy"])
        if steps is None:
            continue
        bar, pace = s["bar_runs"], s["runs"]
        rows.append({
            "steps": steps,
            "bar_mean_m": float(np.mean([r["mean_m"] for r in bar])),
            "bar_std_m": float(np.mean([r["std_m"] for r in bar])),
            "pace_mean_m": float(np.mean([r["mean_after_settle_m"] for r in pace])),
            "pace_std_m": float(np.mean([r["std_after_settle_m"] for r in pace])),
            "in_view": float(np.mean([r["time_in_view"] for r in bar + pace])),
            "ate_ratio": float(np.mean([r["ate_ratio"] for r in bar])),
            "bar_met": sum(r["met"] for r in bar),
            "bar_runs": len(bar),
        })  # fmt: skip
    return sorted(rows, key=lambda r: r["steps"])


def training_curve(progress_csv: Path) -> list[dict]:
    """The training run's deterministic evaluations: steps, mean distance, std, time in view."""
    rows = []
    with open(progress_csv) as f:
        for r in csv.DictReader(f):
            if r.get("eval_deterministic/mean_distance_m"):
                rows.append({"steps": int(r["time/total_timesteps"]),
                             "mean_m": float(r["eval_deterministic/mean_distance_m"]),
                             "std_m": float(r["eval_deterministic/distance_std_m"]),
                             "in_view": float(r["eval_deterministic/time_in_view"])})  # fmt: skip
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="a learned recipe's seed folder (RUN_DIR/seed_<n>)")
    p.add_argument("--out", type=Path, default=Path("docs/learned_policy_curve.png"))
    args = p.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel = selection_curve(json.loads((args.run / "selection.json").read_text()))
    train = training_curve(args.run / "learned" / "progress.csv")
    m = np.array([r["steps"] for r in sel]) / 1e6
    t = np.array([r["steps"] for r in train]) / 1e6
    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    a = ax[0, 0]
    a.axhspan(3.85, 4.15, color="g", alpha=0.15, label="bar: 4.0 +- 0.15 m")
    a.plot(m, [r["bar_mean_m"] for r in sel], "o-", label="bar runs (authors' pace)")
    a.plot(m, [r["pace_mean_m"] for r in sel], "s-", label="pace runs (0-0.45 m/s)")
    a.plot(t, [r["mean_m"] for r in train], "-", lw=0.8, color="grey", label="training's own eval")
    a.set_ylabel("mean distance (m)")
    a.legend(fontsize=7)
    a = ax[0, 1]
    a.axhline(0.25, color="g", ls="--", label="bar: 0.25 m")
    a.plot(m, [r["bar_std_m"] for r in sel], "o-", label="bar runs")
    a.plot(m, [r["pace_std_m"] for r in sel], "s-", label="pace runs")
    a.plot(t, [r["std_m"] for r in train], "-", lw=0.8, color="grey", label="training's own eval")
    a.set_ylabel("distance std (m)")
    a.legend(fontsize=7)
    a = ax[1, 0]
    a.plot(m, [r["in_view"] for r in sel], "o-", label="bar and pace runs")
    a.plot(t, [r["in_view"] for r in train], "-", lw=0.8, color="grey", label="training's own eval")
    a.set_ylabel("time in view")
    a.set_xlabel("env steps (millions)")
    a.legend(fontsize=7)
    a = ax[1, 1]
    a.axhline(0.4, color="g", ls="--", label="bar: 0.4x")
    a.plot(m, [r["ate_ratio"] for r in sel], "o-", label="bar runs, mean")
    a.set_ylabel("ATE / tuned baseline's")
    a.set_xlabel("env steps (millions)")
    a.set_yscale("log")
    a.legend(fontsize=7)
    fig.suptitle("learned recipe: the deterministic policy on validation tracks, against env steps")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    for r in sel:
        print(f"{r['steps']:>9,}  bar {r['bar_mean_m']:.2f} +- {r['bar_std_m']:.2f} m  pace {r['pace_mean_m']:.2f} "
              f"+- {r['pace_std_m']:.2f} m  in view {r['in_view']:.1%}  ATE/baseline {r['ate_ratio']:.3f}  "
              f"bar met {r['bar_met']}/{r['bar_runs']}")  # fmt: skip
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
