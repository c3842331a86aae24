"""The evaluation report: the paper's Table 2 and an ATE table beside the paper's numbers, and beside the
ATE the figures it cannot hide (this module), and Figures 7-9 (drawn by
:mod:`snaketrack.train.report_figures`).

The ATE multiplies the distance error by the bearing error, so a controller that faces the target from
6 m scores well. Every table therefore also shows mean |d - d_t|, the share of steps within 3.5-4.5 m and
the time in view, and marks a run with more than 20% of its steps outside the 2-6 m pace band as "not
tracking", for which no ATE reduction against the baseline is claimed (:func:`tracking_measures`,
:func:`ate_reduction`).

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
from snaketrack.policy_file import ORIGIN_LEARNED
from snaketrack.task import TASK
from snaketrack.train.evaluation import END_LOST, Trajectory
from snaketrack.train.select_policy import TEST_BAR_MAX_ATE_RATIO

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

NEAR_HALF_WIDTH_M = 0.5
"""Half width (m) of the band around d_t that counts as keeping the distance: 3.5-4.5 m for d_t = 4 m."""
NEAR_BAND_M = (TASK.desired_distance_m - NEAR_HALF_WIDTH_M, TASK.desired_distance_m + NEAR_HALF_WIDTH_M)
"""The distances (m) that count as keeping d_t (both ends inside)."""
MAX_SHARE_OUTSIDE_PACE_BAND = 0.2
"""A run with more than this share of its steps outside the pace band (2-6 m) is marked "not tracking",
and no ATE reduction is claimed for it: the ATE multiplies the distance error by the bearing error, so a
controller that faces the target from 6 m (where the authors' pace rule parks it) scores a low ATE."""
NOT_TRACKING = "not tracking"


def tracking_measures(distance: np.ndarray, visible: np.ndarray) -> dict:
    """The figures beside the ATE, from d(n) (m) and target in view (bool), shapes (N,):

    ``mean_abs_distance_error_m`` (mean |d - d_t|, m), ``share_near_d_t`` (share of steps with d in
    :data:`NEAR_BAND_M`), ``time_in_view``, ``share_outside_pace_band`` (d outside 2-6 m) and
    ``tracking`` (False when that share exceeds :data:`MAX_SHARE_OUTSIDE_PACE_BAND`, or for an empty run).
    Shares in [0, 1]; NaN for an empty run.
    """
    d = np.asarray(distance, float)
    if not d.size:
        return {"mean_abs_distance_error_m": math.nan, "share_near_d_t": math.nan, "time_in_view": math.nan,
                "share_outside_pace_band": math.nan, "tracking": False}  # fmt: skip
    outside = float(np.mean((d < PACE_BAND_M[0]) | (d > PACE_BAND_M[1])))
    return {
        "mean_abs_distance_error_m": float(np.abs(d - TASK.desired_distance_m).mean()),
        "share_near_d_t": float(np.mean((d >= NEAR_BAND_M[0]) & (d <= NEAR_BAND_M[1]))),
        "time_in_view": metrics.time_in_view(visible),
        "share_outside_pace_band": outside,
        "tracking": outside <= MAX_SHARE_OUTSIDE_PACE_BAND,
    }


def ate_reduction(run: dict | None, baseline: dict | None) -> str:
    """The ATE table's cell for `run` against `baseline` (run summaries): the change of the ATE, '-46%'
    style (ATE / ATE of the baseline - 1, negative when lower), or why no reduction is claimed: the run is
    not tracking, lost the target, or the baseline is not tracking."""
    if run is None or baseline is None:
        return "-"
    if not run["tracking"]:
        return NOT_TRACKING
    if run["target_lost"]:
        return "lost"
    if not baseline["tracking"]:
        return "baseline not tracking"
    if not baseline["ate"] or not math.isfinite(baseline["ate"]):
        return "-"
    return f"{run['ate'] / baseline['ate'] - 1:+.0%}"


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
        "ate": metrics.ate(tr.distance, tr.phi),
        **tracking_measures(tr.distance, tr.visible),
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
        "tracking",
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
            + [paper, _tracking_cell(s)]
        )
    return head, rows


def _tracking_cell(s: dict) -> str:
    """'yes', or 'NOT TRACKING (78% outside 2-6 m)'."""
    if s["tracking"]:
        return "yes"
    outside = s["share_outside_pace_band"]
    lo, hi = PACE_BAND_M
    return "NOT TRACKING" + ("" if math.isnan(outside) else f" ({outside:.0%} outside {lo:g}-{hi:g} m)")


def _tracking_rows(summaries: list[dict]) -> tuple[list[str], list[list[str]]]:
    lo, hi = NEAR_BAND_M
    head = ["protocol", "controller", "track", "seed", "steps", f"mean |d - {TASK.desired_distance_m:g} m|",
            f"within {lo:g}-{hi:g} m", "in view", f"outside {PACE_BAND_M[0]:g}-{PACE_BAND_M[1]:g} m", "ATE",
            "tracking"]  # fmt: skip
    rows = []
    for s in summaries:
        steps = f"{s['steps']}" + (" (lost)" if s["target_lost"] else "")
        rows.append([s["pace"], s["controller"], s["track"], str(s["seed"]), steps,
                     _fmt(s["mean_abs_distance_error_m"]) + " m", _pct(s["share_near_d_t"]), _pct(s["time_in_view"]),
                     _pct(s["share_outside_pace_band"]), _fmt(s["ate"], 4), _tracking_cell(s)])  # fmt: skip
    return head, rows


def _pct(x: float | None) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.0%}"


def runs_by_key(summaries: list[dict]) -> dict[tuple, dict[str, dict]]:
    """The run summaries by (protocol, track, seed), then by controller: the runs to compare side by side."""
    by_key: dict[tuple, dict[str, dict]] = {}
    for r in summaries:
        by_key.setdefault((r["pace"], r["track"], r["seed"]), {})[r["controller"]] = r
    return by_key


def _ate_rows(summaries: list[dict]) -> tuple[list[str], list[list[str]]]:
    controllers = list(dict.fromkeys(s["controller"] for s in summaries))
    others = [c for c in controllers if c != BASELINE_CONTROLLER]
    head = ["protocol", "track", "seed"] + [f"ATE {c}" for c in controllers]
    if BASELINE_CONTROLLER in controllers:
        head += [f"ATE change {c} vs baseline" for c in others]
    head += ["paper: RL vs baseline"]
    by_key = runs_by_key(summaries)
    rows = []
    for (pace, track, seed), runs in by_key.items():
        row = [pace, track, str(seed)]
        for c in controllers:
            r = runs.get(c)
            row.append("-" if r is None else _fmt(r["ate"], 4) + _ate_note(r))
        if BASELINE_CONTROLLER in controllers:
            base = runs.get(BASELINE_CONTROLLER)
            for c in others:
                row.append(ate_reduction(runs.get(c), base))
        red = PAPER_ATE_REDUCTION.get(track)
        row.append(f"RL ~{red:.0%} lower" if red is not None else "-")
        rows.append(row)
    return head, rows


PACED_CONTROLLER = "paced_gait"
RANDOM_CONTROLLER = "random"
CONTROLLERS_MADE_BY = {
    BASELINE_CONTROLLER: "hand-made",
    PACED_CONTROLLER: "hand-made",
    RANDOM_CONTROLLER: "random actions",
}
"""How each controller that is not a policy file was made (a policy's ``made_by`` comes from its file)."""


def controller_comparison(summaries: list[dict]) -> list[dict]:
    """Per controller other than the baseline, its ATE against the tuned baseline's on the same runs
    (protocol, track, seed): the ratios' mean, min and max, and how many runs are at most 0.4x; ``made_by``,
    how it was made (:data:`CONTROLLERS_MADE_BY`, or a policy's :func:`snaketrack.policy_file.policy_origin`,
    from its runs' ``made_by``). For each policy, with the paced hand-made controller among the runs,
    ``beyond_paced``: the share of the policy's improvement over the baseline (1 - its mean ratio) that the
    paced controller does not already get, (paced ratio - policy ratio) / (1 - policy ratio), 0 or below when
    it does no better than the best hand-made controller; and ``learning_share``, the share of its
    improvement that learning brings: all of it (1) for a policy learned from scratch, ``beyond_paced`` for
    a clone of the paced controller and the rest. Empty without the baseline."""
    by_key = runs_by_key(summaries)
    controllers = [c for c in dict.fromkeys(r["controller"] for r in summaries) if c != BASELINE_CONTROLLER]
    out = []
    for c in controllers:
        ratios = [runs[c]["ate"] / runs[BASELINE_CONTROLLER]["ate"] for runs in by_key.values()
                  if c in runs and BASELINE_CONTROLLER in runs and runs[BASELINE_CONTROLLER]["ate"] > 0]  # fmt: skip
        if not ratios:
            continue
        made_by = CONTROLLERS_MADE_BY.get(c) or next(
            (r.get("made_by") for r in summaries if r["controller"] == c), None
        )
        out.append({"controller": c, "made_by": made_by or "?",
                    "runs": len(ratios), "mean_ratio": float(np.mean(ratios)),
                    "min_ratio": float(np.min(ratios)), "max_ratio": float(np.max(ratios)),
                    "runs_at_most_0.4x": int(sum(x <= TEST_BAR_MAX_ATE_RATIO for x in ratios))})  # fmt: skip
    paced = next((row for row in out if row["controller"] == PACED_CONTROLLER), None)
    for row in out:
        if paced is not None and row["controller"] not in CONTROLLERS_MADE_BY and row["mean_ratio"] < 1:
            row["beyond_paced"] = (paced["mean_ratio"] - row["mean_ratio"]) / (1 - row["mean_ratio"])
            row["learning_share"] = 1.0 if row["made_by"] == ORIGIN_LEARNED else row["beyond_paced"]
    return out


def _comparison_rows(comparison: list[dict]) -> tuple[list[str], list[list[str]]]:
    """The table of a :func:`controller_comparison`."""
    head = [
        "controller",
        "made by",
        "runs",
        "ATE / baseline's, mean",
        "min-max",
        "runs <= 0.4x",
        "share of the gain learned",
        "gain beyond the paced controller",
    ]
    rows = []
    for r in comparison:
        share, beyond = r.get("learning_share"), r.get("beyond_paced")
        rows.append([r["controller"], r.get("made_by", "?"), str(r["runs"]), f"{r['mean_ratio']:.3f}",
                     f"{r['min_ratio']:.2f}-{r['max_ratio']:.2f}", f"{r['runs_at_most_0.4x']}/{r['runs']}",
                     "-" if share is None else f"{share:.0%}", "-" if beyond is None else f"{beyond:.0%}"])  # fmt: skip
    return head, rows


def _summary_rows(summaries: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Per controller and track, over seeds and protocols: mean distance, its std, the ATE, and the ATE's
    change against the baseline's on the same track ("-78%": 78% lower; none is claimed when a run of the
    group is not tracking or lost the target)."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in summaries:
        groups.setdefault((r["controller"], r["track"]), []).append(r)
    base = {t: np.mean([r["ate"] for r in rs]) for (c, t), rs in groups.items() if c == BASELINE_CONTROLLER}
    head = ["controller", "track", "runs", "distance (m)", "std (m)", "ATE", "ATE vs baseline", "lost"]
    rows = []
    for (c, t), rs in groups.items():
        ate_mean = float(np.mean([r["ate"] for r in rs]))
        d = [r["distance"] for r in rs if r["distance"]]
        mean = f"{np.mean([x['mean'] for x in d]):.2f}" if d else "-"
        std = f"{np.mean([x['std'] for x in d]):.2f}" if d else "-"
        bad = sum(not r["tracking"] or r["target_lost"] for r in rs)
        if c == BASELINE_CONTROLLER or not base.get(t):
            change = "-"
        elif bad:  # as in the ATE table: no reduction is claimed for a run that is not tracking or lost
            change = f"none claimed ({bad} of {len(rs)} not tracking or lost)"
        else:
            change = f"{ate_mean / base[t] - 1:+.0%}"
        lost = sum(r["target_lost"] for r in rs)
        rows.append([c, t, str(len(rs)), mean, std, f"{ate_mean:.4f}", change, f"{lost}/{len(rs)}"])
    return head, rows


COMPARISON_TEXT = (
    "Every controller against the tuned baseline on the same runs. Made by: hand-made, random actions, or"
    " how a policy was trained (learned: PPO from random weights, no demonstrations; clone: from "
    "demonstrations of a hand-made controller). The gain beyond the paced controller: of a policy's "
    "improvement over the baseline, the part the paced hand-made controller does not already get (0% or "
    "below: no better than the best controller made by hand). The share of the gain learned: all of it "
    "for a learned policy, that part for a clone."
)


def _ate_note(s: dict) -> str:
    notes = [n for n, on in (("lost", s["target_lost"]), (NOT_TRACKING, not s["tracking"])) if on]
    return f" ({', '.join(notes)})" if notes else ""


def _text_table(head: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))
    out = [line, "-" * len(line)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(out)


def _md_table(head: list[str], rows: list[list[str]]) -> str:
    def cells(r: list[str]) -> str:  # a "|" inside a cell (mean |d - 4 m|) would end it
        return "| " + " | ".join(c.replace("|", "\\|") for c in r) + " |"

    out = [cells(head), "|" + "---|" * len(head)]
    out += [cells(r) for r in rows]
    return "\n".join(out)


def protocol_text(paces: Sequence[str], steps: int) -> list[str]:
    """The protocol paragraph, one line per item."""
    lines = [
        f"- {steps}-step runs ({steps * 0.05:.0f} s at 20 Hz), deterministic controllers, no domain randomization.",
        "- d(n): head centre to target centre (m); phi(n): |angle between head heading and direction to target|.",
        "- ATE (equation 2) = mean of |d - 4 m| / 4 m x phi / 60 deg. Distance std is the population std.",
        f"- Beside it: mean |d - 4 m|, the share of steps within {NEAR_BAND_M[0]:g}-{NEAR_BAND_M[1]:g} m and "
        "the time in view; " + tracking_rule_text(),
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
            "Beside the ATE: " + tracking_rule_text(),
            _text_table(*_tracking_rows(summaries)),
            *(
                ["Controller comparison: " + COMPARISON_TEXT, _text_table(*_comparison_rows(comparison))]
                if (comparison := controller_comparison(summaries))
                else []
            ),
            "In short, per track (means over seeds and protocols):",
            _text_table(*_summary_rows(summaries)),
        ]
    )


def tracking_rule_text() -> str:
    """The sentence that says what "not tracking" means and why."""
    lo, hi = PACE_BAND_M
    return (
        f"a run with more than {MAX_SHARE_OUTSIDE_PACE_BAND:.0%} of its steps outside {lo:g}-{hi:g} m is "
        f"not tracking, and no ATE reduction is claimed for it (the ATE multiplies the distance error by the "
        f"bearing error, so facing the target from {hi:g} m scores well)."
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
        "## Tracking figures beside the ATE",
        "",
        f"Mean |d - {TASK.desired_distance_m:g} m|, the share of steps within {NEAR_BAND_M[0]:g}-"
        f"{NEAR_BAND_M[1]:g} m, the share with the target in view, and the share outside the pace band. "
        + tracking_rule_text()[0].upper()
        + tracking_rule_text()[1:],
        "",
        _md_table(*_tracking_rows(summaries)),
        "",
        _not_tracking_text(summaries),
        "",
        "In a run whose distance never leaves 2-6 m the authors' pace rule never acts, and both protocols "
        "give the same run (column `steps outside 2-6 m` of the JSON: "
        + ", ".join(
            f"{s['controller']}/{s['track']}/{s['pace']}: {s['steps_outside_2_6m']}" for s in summaries
        )
        + ").",
        "",
        *(
            [
                "## Controller comparison",
                "",
                COMPARISON_TEXT,
                "",
                _md_table(*_comparison_rows(comparison)),
                "",
            ]
            if (comparison := controller_comparison(summaries))
            else []
        ),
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


def _not_tracking_text(summaries: list[dict]) -> str:
    bad = [s for s in summaries if not s["tracking"]]
    if not bad:
        return "Every run tracked the target."
    return (
        "Not tracking: "
        + "; ".join(
            f"{s['controller']} on {s['track']} (seed {s['seed']}, pace {s['pace']}): "
            f"{_pct(s['share_outside_pace_band'])} of its steps outside {PACE_BAND_M[0]:g}-{PACE_BAND_M[1]:g} m"
            for s in bad
        )
        + "."
    )


def write_report(
    trajs: Sequence[Trajectory], out_dir: Path, command: str = "", origins: dict[str, str] | None = None
) -> dict:
    """Write the tables (txt, md, json) and Figures 7-9 per protocol into `out_dir`; return the JSON dict.

    Figures use the first seed of each (controller, track, pace). `origins`: how each policy controller was
    made (:func:`snaketrack.policy_file.policy_origin`), by controller name, kept in its runs as ``made_by``.
    """
    from snaketrack.train.report_figures import figure7, figure8, figure9

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    trajs = list(trajs)
    summaries = [summarize_run(t) for t in trajs]
    for s in summaries:
        if origins and s["controller"] in origins:
            s["made_by"] = origins[s["controller"]]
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
        "metric": {
            "d_t_m": metrics.DESIRED_DISTANCE,
            "phi_max_deg": math.degrees(metrics.PHI_MAX),
            "near_band_m": list(NEAR_BAND_M),
            "pace_band_m": list(PACE_BAND_M),
            "max_share_outside_pace_band": MAX_SHARE_OUTSIDE_PACE_BAND,
            "tracking_rule": tracking_rule_text(),
        },  # fmt: skip
        "paper": {"table2_rl": PAPER_TABLE2, "ate_reduction_rl_vs_baseline": PAPER_ATE_REDUCTION},
        "runs": summaries,
        "comparison": controller_comparison(summaries),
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
