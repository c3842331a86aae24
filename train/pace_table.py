"""The pace table: a controller on random tracks with the target at constant paces, and the pace bar.

A policy tuned at one target pace can keep 4 m at that pace only: a memoryless policy's speed is a function
of what it sees, so a slower target is held nearer and a faster one farther. The pace table measures it:
random tracks, the target at each of :data:`PACE_TABLE_SPEEDS` (m/s, 0: it stands still 4 m ahead from
the start), the mean and std of the distance after the first :attr:`TaskSpec.settle_steps` steps (the start
from rest), time in view and ATE. The pace bar (:func:`within_pace_bar`): the target kept to the end, the
mean within 4.0 +- 0.2 m and the std at most 0.3 m, on every run.

Used by ``snaketrack eval --pace-table``, the recipe's selection and evaluation
(:mod:`snaketrack.train.recipe`) and ``select_policy --paces``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from snaketrack.task import TASK

PACE_TABLE_SPEEDS = (0.0, 0.15, 0.3, 0.45)
"""Constant target paces (m/s) of the pace table (and of the recipe's validation runs)."""
PACE_BAR_MEAN_TOLERANCE_M = 0.2
"""The pace bar: mean distance after the start within 4 m +- this (m) ..."""
PACE_BAR_MAX_STD_M = 0.3
"""... and its std (m) at most this."""


def pace_figures(distance: np.ndarray, bearing: np.ndarray, visible: np.ndarray, steps: int) -> dict:
    """One run's figures: kept to the end, time in view, ATE, and the mean and std of the distance after
    the first :attr:`TaskSpec.settle_steps` steps (the start from rest).

    Args:
        distance: head-to-target distance per step (m), shape (n,), n <= steps (fewer: the target was lost).
        bearing: bearing error per step (rad), shape (n,).
        visible: target in view per step, shape (n,).
        steps: the run's step limit.
    """
    from snaketrack.metrics import ate

    settle = min(TASK.settle_steps, max(len(distance) // 2, 0))
    after = np.asarray(distance[settle:], float)
    return {"kept": bool(len(distance) == steps and bool(np.all(visible))),
            "time_in_view": float(np.mean(visible)) if len(visible) else 0.0,
            "ate": float(ate(distance, bearing)) if len(distance) else math.inf,
            "mean_after_settle_m": float(after.mean()) if after.size else math.nan,
            "std_after_settle_m": float(after.std()) if after.size else math.nan}  # fmt: skip


def within_pace_bar(row: dict) -> bool:
    """The pace bar for one run (:func:`pace_figures`): kept, mean after the start 4.0 +- 0.2 m, std <= 0.3 m."""
    return bool(row["kept"] and abs(row["mean_after_settle_m"] - TASK.desired_distance_m) <= PACE_BAR_MEAN_TOLERANCE_M
                and row["std_after_settle_m"] <= PACE_BAR_MAX_STD_M)  # fmt: skip


def pace_counts(rows: list[dict]) -> tuple[int, int]:
    """(runs that kept the target to the end, runs :func:`within_pace_bar`) of :func:`pace_figures` rows."""
    return int(sum(r["kept"] for r in rows)), int(sum(within_pace_bar(r) for r in rows))


def pace_bar(rows: list[dict]) -> dict:
    """The pace table's bar: every run :func:`within_pace_bar`."""
    _, met = pace_counts(rows)
    return {"met": met == len(rows), "runs_met": met, "runs": len(rows)}


def pace_runs(
    make_controller: Callable[[], object], seeds: tuple[int, ...], paces: tuple[float, ...], steps: int
) -> list[dict]:
    """The controller `make_controller()` builds (a fresh one per run) on random tracks `seeds`, the target
    at each constant pace in `paces` (m/s), `steps` steps each: one :func:`pace_figures` row per run, with
    its ``seed`` and ``pace``."""
    from snaketrack.sim.tracks import PaceRule
    from snaketrack.train.evaluation import run_episode

    rows = []
    for seed in seeds:
        for speed in paces:
            tr = run_episode(
                make_controller(), "random", seed, PaceRule("constant", speed=speed), steps=steps
            )
            rows.append(
                {"seed": seed, "pace": speed, **pace_figures(tr.distance, tr.bearing, tr.visible, steps)}
            )
    return rows


def policy_pace_runs(policy, seeds: tuple[int, ...], paces: tuple[float, ...], steps: int) -> list[dict]:
    """:func:`pace_runs` of an ONNX policy file."""
    from snaketrack.onnx_policy import OnnxPolicyController

    return pace_runs(lambda: OnnxPolicyController(policy), seeds, paces, steps)


def pace_table_markdown(tables: dict[str, list[dict]], steps: int) -> str:
    """The pace table of each controller (name -> :func:`pace_runs` rows) as markdown: one row per
    controller and seed, one column per pace, "mean / std (m)" after the start, and the bar's count."""
    lines = ["## Pace table", "",
             f"Random tracks, the target at constant pace (m/s; 0: it stands 4 m ahead from the start), {steps} "
             f"steps; mean / std of the distance (m) after step {TASK.settle_steps}. The pace bar: kept to the "
             f"end, mean 4.0 +- {PACE_BAR_MEAN_TOLERANCE_M:g} m, std <= {PACE_BAR_MAX_STD_M:g} m "
             "(\\* marks a run that meets it; lost: the target was lost).", ""]  # fmt: skip
    paces = sorted({r["pace"] for rows in tables.values() for r in rows})
    lines += ["| controller | seed | " + " | ".join(f"{p:g} m/s" for p in paces) + " | within the bar |",
              "|---|---|" + "---|" * len(paces) + "---|"]  # fmt: skip
    for name, rows in tables.items():
        for seed in sorted({r["seed"] for r in rows}):
            cells, met = [], 0
            for p in paces:
                r = next(r for r in rows if r["seed"] == seed and r["pace"] == p)
                star = "\\*" if within_pace_bar(r) else ""
                met += within_pace_bar(r)
                lost = "" if r["kept"] else " (lost)"
                cells.append(f"{r['mean_after_settle_m']:.2f} / {r['std_after_settle_m']:.2f}{star}{lost}")
            lines.append(f"| {name} | {seed} | " + " | ".join(cells) + f" | {met}/{len(paces)} |")
    return "\n".join(lines) + "\n"
