"""``snaketrack eval``: run controllers on the test tracks and write the paper's tables and figures.

Each (controller, track, seed, protocol) is one run; see :mod:`snaketrack.train.report` for the files and
for when a run counts as "not tracking" (then no ATE reduction is claimed for it). As in ``snaketrack
deploy``, "default" names the shipped policy and "baseline" the gait equation, in --controllers and
--policy alike. The baseline sees the rendered 128 x 80 frame, an ONNX policy the ray-cast 32-pixel row it
was trained on (:func:`snaketrack.train.evaluation.controller_camera`). Runs are spread over --jobs
processes (default: one per core); each is deterministic, so the report is the same for any number.

Usage::

    snaketrack eval --controllers baseline --out reports/baseline
    snaketrack eval --policy default                      # the shipped policy beside the baseline
    snaketrack eval --controllers baseline --policy policies/ppo.onnx --tracks line wave
    snaketrack eval --controllers --policy a.onnx b.onnx --protocols authors
    snaketrack eval --controllers --policy default --tracks --pace-table 0 0.15 0.3 0.45

Exit codes: 0 the report is written; 2 bad arguments, or a missing, corrupt or mismatched policy file, or
an unwritable --out (before any run).
"""

from __future__ import annotations

import math
import shlex
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

from snaketrack.policy_file import SHIPPED_POLICY
from snaketrack.sim.tracks import PACES, TEST_TRACKS, TRACKS
from snaketrack.usage import UsageError, wrapped_help

BASELINE_CHOICE = "baseline"
"""Name of the gait-equation baseline on the command line."""
MAX_PACE_M_S = 1.0
"""Fastest target pace --pace-table accepts (m/s; the snake's gait reaches about half of it)."""
PACED_CHOICE = "paced"
RANDOM_CHOICE = "random"
HAND_MADE = (BASELINE_CHOICE, PACED_CHOICE, RANDOM_CHOICE)
"""The controllers that are not policy files, by their command-line names."""
PACED_SPATIAL_FREQ = 0.55
"""The paced controller's wave (rad between neighbouring joints): that of the shipped policy's teacher
(the default recipe's ``CloneStage.teacher_spatial_freq``)."""
DEFAULT_CHOICE = "default"
"""Name of the shipped policy (:data:`snaketrack.policy_file.SHIPPED_POLICY`) on the command line."""


@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate and where to write the report."""

    controllers: tuple[str, ...] = (BASELINE_CHOICE,)
    """Controllers to run: "baseline" (the tuned gait-equation controller), "paced" (the best hand-made
    controller: the gait equation with a speed loop on its amplitude, the shipped policy's teacher),
    "random" (uniformly random actions), "default" (the shipped policy) and/or paths to ONNX policies.
    Pass `--controllers` with no value to run only the --policy files."""
    policy: tuple[str, ...] = ()
    """ONNX policy files to run as well (each one a controller); "default" is the shipped policy,
    "baseline" the gait equation."""
    tracks: tuple[str, ...] = TEST_TRACKS
    """Track names (default: the paper's four test tracks)."""
    steps: int = 3000
    """Steps per run (0.05 s each; the paper's evaluation: 3000 = 150 s)."""
    seeds: tuple[int, ...] = (1,)
    """Seeds: the random track's seed and the env's (initial joint noise). The authors used 1 and 2."""
    protocols: tuple[Literal["authors", "constant"], ...] = ("authors", "constant")
    """Target paces: "authors" (the paper's 2-to-6 m rule) and/or "constant" (strict)."""
    out: Path = Path("reports/eval")
    """Output folder for report.{txt,md,json} and the figures."""
    baseline_camera: Literal["render", "raycast"] = "render"
    """Camera of the baseline: "render" (the paper's 128 x 80 frame) or "raycast" (the 32-pixel row, faster)."""
    progress: bool = True
    """Show a progress bar."""
    jobs: int | None = None
    """Worker processes for the runs (None: one per core). Each run is deterministic, so the report is the
    same for any number; the baseline's rendered runs are the slow ones."""
    randomized_tracks: int = 0
    """Also run each controller on this many random tracks (seeds 1001, 1002, ...) with domain randomization
    on and the authors' pace, and report the share of runs that keep the target to the end."""
    pace_table: tuple[float, ...] = ()
    """Also run each controller on random tracks --seeds with the target at each of these constant paces
    (m/s; 0: it stands 4 m ahead), --steps each, and write the pace table (pace_table.md and .json): the
    mean and std of the distance after the start and the pace bar (4.0 +- 0.2 m, std <= 0.3 m). The
    recipe's paces: 0 0.15 0.3 0.45."""


def check_config(cfg: EvalConfig) -> list[tuple[str, Path | None]]:
    """Check the config; return (label, policy path or None for the baseline) per controller.

    Raises UsageError with what to do.
    """
    unknown = [t for t in cfg.tracks if t not in TRACKS]
    if unknown:
        raise UsageError(
            f"unknown track(s) {', '.join(map(repr, unknown))}; known tracks: {', '.join(sorted(TRACKS))}"
        )
    bad_pace = [p for p in cfg.protocols if p not in PACES]
    if bad_pace:
        raise UsageError(f"unknown protocol(s) {bad_pace}; choose from {PACES}")
    if cfg.steps < 1:
        raise UsageError(f"--steps must be >= 1, got {cfg.steps}")
    if cfg.jobs is not None and cfg.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {cfg.jobs}")
    bad_speed = [v for v in cfg.pace_table if not (math.isfinite(v) and 0.0 <= v <= MAX_PACE_M_S)]
    if bad_speed:
        raise UsageError(f"--pace-table speeds must be within 0-{MAX_PACE_M_S:g} m/s, got {bad_speed}")
    if not cfg.seeds or not cfg.protocols or not (cfg.tracks or cfg.pace_table):
        raise UsageError("give at least one seed, protocol and track (or --pace-table speeds)")
    entries: list[tuple[str, Path | None]] = []
    paths = []
    for c in (*cfg.controllers, *cfg.policy):
        if c in HAND_MADE:
            if (c, None) not in entries:
                entries.append((c, None))
        elif c == DEFAULT_CHOICE:
            paths.append(SHIPPED_POLICY)
        elif c.endswith(".onnx"):
            paths.append(Path(c))
        else:
            raise UsageError(
                f"unknown controller {c!r}; use {', '.join(map(repr, HAND_MADE))}, 'default' (the shipped "
                "policy) or the path of an .onnx policy file"
            )
    for path in paths:
        if not path.is_file():
            hint = (
                "`make policy` makes it" if path == SHIPPED_POLICY else "export one with `snaketrack export`"
            )
            raise UsageError(f"policy file {str(path)!r} not found; {hint} or fix the path")
        entries.append((f"policy:{path.stem}", path))
    if not entries:
        raise UsageError("no controller to run; pass --controllers baseline and/or --policy PATH.onnx")
    labels = [label for label, _ in entries]
    if len(set(labels)) != len(labels):
        raise UsageError(f"two controllers share a label {labels}; give policy files distinct names")
    return entries


def check_policies(entries: list[tuple[str, Path | None]]) -> None:
    """Load each policy file once (metadata, interface, graph); raise UsageError naming the bad one."""
    from snaketrack.onnx_policy import OnnxPolicyController
    from snaketrack.policy_file import PolicyFileError

    for label, path in entries:
        if path is None:
            continue
        try:
            OnnxPolicyController(path)
        except PolicyFileError as err:  # PolicyInterfaceMismatch too
            raise UsageError(f"cannot run {label} ({path}): {err}") from err


def check_out(out: Path) -> None:
    """Make the --out folder and write a probe file in it; raise UsageError when that fails."""
    import tempfile

    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write_check_"):
            pass
    except OSError as err:
        raise UsageError(f"cannot write the report to --out {str(out)!r} ({err.strerror or err}); "
                         "choose a folder you can write") from err  # fmt: skip


def make_controller(label: str, path: Path | None, cfg: EvalConfig, seed: int = 0):
    """The controller for one entry of :func:`check_config` (`seed` seeds the random policy); the ONNX
    runner is imported only when needed."""
    from snaketrack import controller as c

    if label == BASELINE_CHOICE:
        return c.GaitEquationController(camera=cfg.baseline_camera)
    if label == PACED_CHOICE:
        return c.PacedGaitController(params=replace(c.PACED_GAIT_PARAMS, spatial_freq=PACED_SPATIAL_FREQ))
    if label == RANDOM_CHOICE:
        return c.RandomController(seed)
    from snaketrack.onnx_policy import OnnxPolicyController

    return OnnxPolicyController(path)


def run_one(job: tuple, cfg: EvalConfig):
    """One report run, `job` = ((label, path), track, seed, pace): its Trajectory, named by controller (a
    hand-made one by its class's name, a policy by its label)."""
    from snaketrack.sim.tracks import TRACKS
    from snaketrack.train.evaluation import run_episode

    (label, path), track, seed, pace = job
    controller = make_controller(label, path, cfg, seed=1000 * seed + sorted(TRACKS).index(track))
    tr = run_episode(controller, track, seed, pace, steps=cfg.steps)
    return replace(tr, controller=controller.name if path is None else label)


def job_count(cfg: EvalConfig) -> int:
    """The worker processes for `cfg`'s runs: --jobs, else one per core."""
    import os

    return cfg.jobs if cfg.jobs is not None else max(1, os.cpu_count() or 1)


def run_all(jobs: list[tuple], cfg: EvalConfig) -> list:
    """:func:`run_one` for each job, in order, over ``cfg.jobs`` processes, with a progress bar (it names
    the run being waited for)."""
    from functools import partial

    from tqdm import tqdm

    from snaketrack.train.parallel import ordered_map

    results = ordered_map(partial(run_one, cfg=cfg), jobs, job_count(cfg))
    out = []
    with tqdm(total=len(jobs), desc="eval", unit="run", disable=not cfg.progress, file=sys.stderr) as bar:
        for (label, _), track, seed, pace in jobs:
            bar.set_postfix_str(f"{label} {track} seed {seed} {pace}")
            out.append(next(results))
            bar.update()
    return out


def policy_origins(entries: list[tuple[str, Path | None]]) -> dict[str, str]:
    """How each policy file of `entries` was made (:func:`snaketrack.policy_file.policy_origin`), by label."""
    from snaketrack.policy_file import load_policy_metadata, policy_origin

    return {label: policy_origin(load_policy_metadata(path)) for label, path in entries if path is not None}


def run(cfg: EvalConfig, command: str = "") -> dict:
    """Run every (controller, track, seed, protocol) and write the report; return its JSON dict."""
    from snaketrack.train.report import terminal_report, write_report

    entries = check_config(cfg)
    jobs = [(e, t, s, p) for p in cfg.protocols for e in entries for t in cfg.tracks for s in cfg.seeds]
    trajs = run_all(jobs, cfg)
    doc = {"runs": [], "figures": []}
    if trajs:
        doc = write_report(trajs, cfg.out, command=command, origins=policy_origins(entries))
        print(terminal_report(doc["runs"]))
    if cfg.randomized_tracks:
        robustness = run_randomized(cfg, entries)
        doc["robustness"] = robustness
        print(robustness_markdown(robustness, command))
    if cfg.pace_table:
        doc["pace_table"] = run_pace_table(cfg, entries, command)
    written = [f"report.md, report.json, report.txt, {len(doc['figures'])} figures"] if trajs else []
    written += ["robustness.md, robustness.json"] if cfg.randomized_tracks else []
    written += ["pace_table.md, pace_table.json"] if cfg.pace_table else []
    print(f"\nwritten to {cfg.out}/: {'; '.join(written)}")
    return doc


def run_randomized(cfg: EvalConfig, entries) -> dict:
    """Each controller on `cfg.randomized_tracks` random tracks under domain randomization (authors' pace);
    writes robustness.json and robustness.md into `cfg.out` and returns the JSON dict."""
    import json

    import numpy as np
    from tqdm import tqdm

    from snaketrack.metrics import ate
    from snaketrack.train.evaluation import run_episode
    from snaketrack.train.randomization import DomainRandomization
    from snaketrack.train.report import tracking_measures

    seeds = [1001 + i for i in range(cfg.randomized_tracks)]
    result = {"protocol": "random tracks, DomainRandomization() defaults, pace authors", "steps": cfg.steps,
              "seeds": seeds, "controllers": {}}  # fmt: skip
    for label, path in entries:
        kept, ates, means, measures = [], [], [], []
        for seed in tqdm(seeds, desc=f"randomized {label}", disable=not cfg.progress, file=sys.stderr):
            tr = run_episode(make_controller(label, path, cfg), "random", seed, "authors", steps=cfg.steps,
                             randomization=DomainRandomization())  # fmt: skip
            kept.append(tr.end_reason == "steps")
            ates.append(ate(tr.distance, tr.bearing))
            means.append(float(tr.distance.mean()))
            measures.append(tracking_measures(tr.distance, tr.visible))
        name = "gait_equation" if path is None else label
        result["controllers"][name] = {
            "share_kept_to_end": float(np.mean(kept)), "runs": len(seeds), "kept": int(np.sum(kept)),
            "ate_mean": float(np.mean(ates)), "distance_mean_of_means": float(np.mean(means)),
            **{f"{k}_mean": float(np.mean([m[k] for m in measures]))
               for k in ("mean_abs_distance_error_m", "share_near_d_t", "time_in_view")},
            "not_tracking": int(sum(not m["tracking"] for m in measures)),
        }  # fmt: skip
    cfg.out.mkdir(parents=True, exist_ok=True)
    (cfg.out / "robustness.json").write_text(json.dumps(result, indent=2))
    (cfg.out / "robustness.md").write_text(robustness_markdown(result, ""))
    return result


def run_pace_table(cfg: EvalConfig, entries, command: str) -> dict:
    """Each controller's pace table (:mod:`snaketrack.train.pace_table`); writes pace_table.json and
    pace_table.md into `cfg.out`, prints the markdown and returns the JSON dict."""
    import functools
    import json

    from snaketrack.train.pace_table import pace_bar, pace_runs, pace_table_markdown

    tables = {}
    for label, path in entries:
        name = "gait_equation" if path is None else label
        build = functools.partial(make_controller, label, path, cfg)
        tables[name] = pace_runs(build, cfg.seeds, cfg.pace_table, cfg.steps)
    result = {"paces": cfg.pace_table, "seeds": cfg.seeds, "steps": cfg.steps, "runs": tables,
              "bar": {name: pace_bar(rows) for name, rows in tables.items()}}  # fmt: skip
    md = pace_table_markdown(tables, cfg.steps) + (f"\nCommand: `{command}`\n" if command else "")
    cfg.out.mkdir(parents=True, exist_ok=True)
    (cfg.out / "pace_table.json").write_text(json.dumps(result, indent=2))
    (cfg.out / "pace_table.md").write_text(md)
    print(md)
    return result


def robustness_markdown(result: dict, command: str) -> str:
    from snaketrack.train.report import NEAR_BAND_M, tracking_rule_text

    lo, hi = NEAR_BAND_M
    lines = [
        "## Under domain randomization",
        "",
        f"{len(result['seeds'])} random tracks (seeds {result['seeds'][0]}..{result['seeds'][-1]}), "
        f"{result['steps']} steps, {result['protocol']}. Means over the runs; " + tracking_rule_text(),
        "",
        f"| controller | kept to the end | mean ATE | mean distance (m) | mean \\|d - 4 m\\| (m) | within {lo:g}-{hi:g} m "
        "| in view | runs not tracking |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in result["controllers"].items():
        lines.append(f"| {name} | {r['kept']}/{r['runs']} ({r['share_kept_to_end']:.0%}) | {r['ate_mean']:.4f} | "
                     f"{r['distance_mean_of_means']:.2f} | {r['mean_abs_distance_error_m_mean']:.2f} | "
                     f"{r['share_near_d_t_mean']:.0%} | {r['time_in_view_mean']:.0%} | "
                     f"{r['not_tracking']}/{r['runs']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``snaketrack eval``; returns the exit code (2 for bad arguments)."""
    import tyro

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        cfg = tyro.cli(EvalConfig, args=argv, prog="snaketrack eval", description=wrapped_help(__doc__))
    except SystemExit as exc:  # tyro exits 2 on a parse error and 0 on --help
        return int(exc.code or 0)
    try:
        check_policies(check_config(cfg))
        check_out(cfg.out)
    except UsageError as err:
        print(f"snaketrack eval: error: {err}", file=sys.stderr)
        return 2
    run(cfg, command=shlex.join(["snaketrack", "eval", *argv]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
