"""The evaluation report: the paper's Table 2 and an ATE table beside the paper's numbers (this module),
and Figures 7-9 (drawn by :mod:`snaketrack.train.report_figures`).

:func:`write_report` takes recorded :class:`snaketrack.train.evaluation.Trajectory` runs and writes, into
one folder:

- ``report.txt`` (the terminal tables), ``report.md`` and ``report.json`` (every number, per run);
- ``fig7_trajectories_<pace>.png``: head and target paths, body and target every 1000 steps;
- ``fig8_distance_<pace>.png``: d(n) over time with the 2, 4 and 6 m lines and a histogram;
- ``fig9_ate_<pace>.png``: the running ATE of every controller.

One set of figures per protocol: "authors" (the paper's: the target paced by the authors' 2-to-6 m rule,
as their evaluation code did) and "constant" (strict: the target moves at 0.3 m/s whatever the robot does).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from snaketrack import metrics
from snaketrack.controller import GaitEquationController
from snaketrack.task import TASK
from snaketrack.train.evaluation import END_LOST, Trajectory

PAPER_TABLE2: dict[str, dict[str, float]] = {
    "line": {"mean": 3.99, "std": 0.18, "min": 3.60, "max": 4.49},
    "random": {"mean": 3.96, "std": 0.24, "min": 3.48, "max": 4.43},
    "wave": {"mean": 3.99, "std": 0.24, "min": 3.46, "max": 4.85},
    "zigzag": {"mean": 3.88, "std": 0.22, "min": 3.40, "max": 4.46},
}
"""The paper's Table 2: head-to-target distance (m) of its RL controller, 3000-step runs."""

PAPER_ATE_REDUCTION: dict[str, float] = {"line": 0.5, "wave": 0.5, "zigzag": 0.7, "random": 0.7}
"""How much lower the paper's RL ATE is than its gait-equation baseline's (section 6.2, "around 50%" and
"70%"). The paper prints no ATE values, only Figure 9's curves."""

PROTOCOLS: dict[str, str] = {
    "authors": "the paper's protocol: the target advances at 0.3 m/s only while the head is 2 to 6 m away, "
    "waits while the robot is farther than 6 m and is pushed to stay 2 m ahead when it is closer "
    "(the authors' evaluation code)",
    "constant": "strict protocol: the target moves at 0.3 m/s whatever the robot does",
}
"""What each target pace means, as the report states it."""

LOST_AFTER_STEPS = TASK.lost_after_steps
"""Steps out of view after which the target counts as lost: the env's ``lost_after_s`` (1 s) at 20 Hz."""

PACE_BAND_M = TASK.pace_band_m
"""The authors' pace rule acts only when the distance leaves this band (m)."""

BASELINE_CONTROLLER = GaitEquationController.name
"""Controller name of the gait-equation baseline in recorded runs."""


def summarize_run(tr: Trajectory) -> dict:
    """Every number the report prints for one run (distances in m, angles in deg, ATE dimensionless)."""
    lost = metrics.first_lost_step(tr.visible, lost_after_steps=LOST_AFTER_STEPS)
    stats = metrics.distance_stats(tr.distance) if tr.steps else None
    return {
        "controller": tr.controller,
        "track": tr.track,
        "seed": tr.seed,
        "pace": tr.pace,
        "camera": tr.camera,
        "steps_requested": tr.steps_requested,
        "steps": tr.steps,
        "end_reason": tr.end_reason,
        "target_lost": tr.end_reason == END_LOST,
        "lost_at_step": None if lost is None else lost + 1,
        "time_in_view": metrics.time_in_view(tr.visible),
        "ate": metrics.ate(tr.distance, tr.phi),
        "mean_phi_deg": float(np.degrees(tr.phi.mean())) if tr.steps else math.nan,
        "steps_outside_2_6m": int(
            np.count_nonzero((tr.distance < PACE_BAND_M[0]) | (tr.distance > PACE_BAND_M[1]))
        ),
        "distance": stats.to_dict() if stats else None,
    }


def _fmt(x: float | None, nd: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def _table2_rows(summaries: list[dict]) -> tuple[list[str], list[list[str]]]:
    head = [
        "protocol",
        "controller",
        "track",
        "seed",
        "steps",
        "mean",
        "std",
        "min",
        "max",
        "paper RL (mean/std/min/max)",
    ]
    rows = []
    for s in summaries:
        d = s["distance"] or {}
        p = PAPER_TABLE2.get(s["track"])
        paper = "/".join(f"{p[k]:.2f}" for k in ("mean", "std", "min", "max")) if p else "-"
        steps = f"{s['steps']}" + (" (lost)" if s["target_lost"] else "")
        rows.append(
            [s["pace"], s["controller"], s["track"], str(s["seed"]), steps]
            + [_fmt(d.get(k)) for k in ("mean", "std", "min", "max")]
            + [paper]
        )
    return head, rows


def _ate_rows(summaries: list[dict]) -> tuple[list[str], list[list[str]]]:
    controllers = list(dict.fromkeys(s["controller"] for s in summaries))
    others = [c for c in controllers if c != BASELINE_CONTROLLER]
    head = ["protocol", "track", "seed"] + [f"ATE {c}" for c in controllers]
    if BASELINE_CONTROLLER in controllers:
        head += [f"reduction {c} vs baseline" for c in others]
    head += ["paper: RL vs baseline"]
    by_key: dict[tuple, dict[str, dict]] = {}
    for s in summaries:
        by_key.setdefault((s["pace"], s["track"], s["seed"]), {})[s["controller"]] = s
    rows = []
    for (pace, track, seed), runs in by_key.items():
        row = [pace, track, str(seed)]
        for c in controllers:
            r = runs.get(c)
            row.append("-" if r is None else _fmt(r["ate"], 4) + (" (lost)" if r["target_lost"] else ""))
        if BASELINE_CONTROLLER in controllers:
            base = runs.get(BASELINE_CONTROLLER)
            for c in others:
                r = runs.get(c)
                ok = r is not None and base is not None and base["ate"] > 0
                row.append(f"{1 - r['ate'] / base['ate']:+.0%}" if ok else "-")
        red = PAPER_ATE_REDUCTION.get(track)
        row.append(f"RL ~{red:.0%} lower" if red is not None else "-")
        rows.append(row)
    return head, rows


def _text_table(head: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))
    out = [line, "-" * len(line)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(out)


def _md_table(head: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def protocol_text(paces: Sequence[str], steps: int) -> list[str]:
    """The protocol paragraph, one line per item."""
    lines = [
        f"- {steps}-step runs ({steps * 0.05:.0f} s at 20 Hz), deterministic controllers, no domain randomization.",
        "- d(n): head centre to target centre (m); phi(n): |angle between head heading and direction to target|.",
        "- ATE (equation 2) = mean of |d - 4 m| / 4 m x phi / 60 deg. Distance std is the population std.",
        "- Baseline camera: the rendered 128 x 80 head frame (paper section 4); ONNX policies: the 32-pixel row.",
    ]
    lines += [f"- pace `{p}`: {PROTOCOLS.get(p, p)}." for p in paces]
    return lines


def terminal_report(summaries: list[dict]) -> str:
    """Table 2 and the ATE table as plain text."""
    return "\n\n".join(
        [
            "Table 2 layout: head-to-target distance (m)",
            _text_table(*_table2_rows(summaries)),
            "Averaged tracking error (ATE, equation 2; lower is better)",
            _text_table(*_ate_rows(summaries)),
        ]
    )


def markdown_report(summaries: list[dict], command: str, figures: list[str]) -> str:
    paces = list(dict.fromkeys(s["pace"] for s in summaries))
    steps = max((s["steps_requested"] for s in summaries), default=0)
    lost = [s for s in summaries if s["target_lost"]]
    lines = [
        "# Tracking evaluation",
        "",
        f"Made by: `{command}`" if command else "",
        "",
        "## Protocol",
        "",
        *protocol_text(paces, steps),
        "",
        "## Distance statistics (Table 2 layout, m)",
        "",
        "The paper's columns are its RL controller's (Table 2); it prints none for its baseline.",
        "",
        _md_table(*_table2_rows(summaries)),
        "",
        "## Averaged tracking error",
        "",
        "The paper prints no ATE values: only that its RL controller's ATE is about 50% (line, wave) and "
        "70% (zigzag, random) below its gait-equation baseline's (section 6.2, Figure 9).",
        "",
        _md_table(*_ate_rows(summaries)),
        "",
        "In a run whose distance never leaves 2-6 m the authors' pace rule never acts, and both protocols "
        "give the same run (column `steps outside 2-6 m` of the JSON: "
        + ", ".join(
            f"{s['controller']}/{s['track']}/{s['pace']}: {s['steps_outside_2_6m']}" for s in summaries
        )
        + ").",
        "",
        "## Target lost",
        "",
        "None of the runs lost the target."
        if not lost
        else "\n".join(
            f"- {s['controller']} on {s['track']} (seed {s['seed']}, pace {s['pace']}): lost at step {s['lost_at_step']}"
            for s in lost
        ),
        "",
        "## Figures",
        "",
        *[f"![{f}]({f})" for f in figures],
        "",
    ]
    return "\n".join(lines)


def write_report(trajs: Sequence[Trajectory], out_dir: Path, command: str = "") -> dict:
    """Write the tables (txt, md, json) and Figures 7-9 per protocol into `out_dir`; return the JSON dict.

    Figures use the first seed of each (controller, track, pace).
    """
    from snaketrack.train.report_figures import figure7, figure8, figure9

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    trajs = list(trajs)
    summaries = [summarize_run(t) for t in trajs]
    figures = []
    for pace in dict.fromkeys(t.pace for t in trajs):
        first_seed: dict[tuple, Trajectory] = {}
        for t in trajs:
            if t.pace == pace:
                first_seed.setdefault((t.controller, t.track), t)
        runs = list(first_seed.values())
        for name, draw in (("fig7_trajectories", figure7), ("fig8_distance", figure8), ("fig9_ate", figure9)):
            fname = f"{name}_{pace}.png"
            draw(runs, out_dir / fname)
            figures.append(fname)
    text = terminal_report(summaries)
    (out_dir / "report.txt").write_text(text + "\n")
    (out_dir / "report.md").write_text(markdown_report(summaries, command, figures))
    doc = {
        "command": command,
        "protocols": {p: PROTOCOLS.get(p, p) for p in dict.fromkeys(t.pace for t in trajs)},
        "metric": {"d_t_m": metrics.DESIRED_DISTANCE, "phi_max_deg": math.degrees(metrics.PHI_MAX)},
        "paper": {"table2_rl": PAPER_TABLE2, "ate_reduction_rl_vs_baseline": PAPER_ATE_REDUCTION},
        "runs": summaries,
        "figures": figures,
    }
    doc = _clean(doc)
    (out_dir / "report.json").write_text(json.dumps(doc, indent=1, allow_nan=False))
    return doc


def _clean(x):
    """JSON-safe copy: NaN becomes None, numpy scalars become Python numbers."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and math.isnan(x):
        return None
    return x
