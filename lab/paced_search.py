"""Search the paced teacher's loop and steering gains on validation tracks only.

Paced loop 2 (:class:`snaketrack.controller.PacedSpeedLoop`) and :data:`snaketrack.controller.PACED_GAIT_PARAMS`
came from this search. It starts from loop 1 with a rate term of kd 1.0 rad per m/s (filters 1 s), and
draws candidates around that centre (:func:`sample_setting`). Every candidate runs as the teacher would:

- the test report's protocol on validation "mixed" tracks (every kind the test tracks are, other shapes and
  seeds): constant pace 0.3 m/s, 3000 steps, counted within the policy bar when the mean distance is 4 m
  +- 0.15 m and the std at most 0.25 m over the whole run;
- the pace table's protocol on validation random tracks: the target at 0, 0.15, 0.3 and 0.45 m/s, 1500
  steps, counted by the pace bar (:func:`snaketrack.train.pace_table.within_pace_bar`).

Ranking (:func:`rank`): the most runs within their bar (both counted together), then the lowest mean ATE
on the mixed tracks. Seeds 2001-2004 are never used by the test report (seeds 1 and 2, 1001-1020).

    python -m snaketrack.train.paced_search --samples 17 --out reports/baseline/paced_search.json
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from snaketrack.controller import GaitParams, PacedGaitController, PacedSpeedLoop
from snaketrack.task import TASK
from snaketrack.train.select_policy import BAR_MEAN_TOLERANCE_M, TEST_BAR_MAX_STD_M

PACED_LOOP_1 = PacedSpeedLoop(
    omega=4.268, amplitude_at_desired=0.121, amplitude_kp=0.429, amplitude_ki=0.013, amplitude_max=0.641,
    amplitude_stop=0.186, amplitude_start=0.3, amplitude_kd=0.0,
)
"""The paced loop before its rate term (loop 1): where the search of loop 2 started."""

CENTRE = {
    "amplitude_kd": 1.0,
    "rate_filter_s": 1.0,
    "amplitude_kp": PACED_LOOP_1.amplitude_kp,
    "amplitude_ki": PACED_LOOP_1.amplitude_ki,
    "amplitude_at_desired": PACED_LOOP_1.amplitude_at_desired,
    "steer_kp": GaitParams().steer_kp,
    "steer_ki": GaitParams().steer_ki,
}
"""Candidate 0: loop 1 and the tuned baseline's steering, with a rate term added by hand."""


@dataclass(frozen=True)
class PacedSearchConfig:
    """The search's budget and protocol."""

    out: Path = Path("reports/baseline/paced_search.json")
    """Result table (JSON), rewritten after every candidate."""
    seed: int = 1
    """Seed of the candidate sampler."""
    samples: int = 40
    """Candidates drawn after the centre."""
    mixed_seeds: tuple[int, ...] = (2001, 2002, 2003, 2004)
    """Validation "mixed" tracks, the test report's protocol."""
    pace_seeds: tuple[int, ...] = (2001, 2002)
    """Validation random tracks of the pace runs."""
    paces: tuple[float, ...] = (0.0, 0.15, 0.3, 0.45)
    """Constant target paces (m/s) of the pace runs."""
    mixed_steps: int = 3000
    pace_steps: int = 1500
    workers: int = 2
    """Processes scoring candidates side by side."""


def sample_setting(rng: np.random.Generator) -> dict[str, float]:
    """One candidate around :data:`CENTRE`: kd uniform in 0.7-1.6, the filter log-uniform in 0.6-1.6 s, the
    other gains the centre's times a log-uniform factor (kp 0.85-1.15, ki 0.7-1.4, A0 0.9-1.1, steering kp
    0.7-1.4, steering ki 0.5-2). The draws are made in this order."""

    def factor(low: float, high: float) -> float:
        return float(np.exp(rng.uniform(np.log(low), np.log(high))))

    c = CENTRE
    return {
        "amplitude_kd": float(rng.uniform(0.7, 1.6)),
        "rate_filter_s": factor(0.6, 1.6),
        "amplitude_kp": c["amplitude_kp"] * factor(0.85, 1.15),
        "amplitude_ki": c["amplitude_ki"] * factor(0.7, 1.4),
        "amplitude_at_desired": c["amplitude_at_desired"] * factor(0.9, 1.1),
        "steer_kp": c["steer_kp"] * factor(0.7, 1.4),
        "steer_ki": c["steer_ki"] * factor(0.5, 2.0),
    }


def teacher_of(setting: dict[str, float]) -> PacedGaitController:
    """The paced gait with `setting`'s gains (the rest loop 1's and the tuned baseline's)."""
    loop_keys = {"amplitude_kd", "rate_filter_s", "amplitude_kp", "amplitude_ki", "amplitude_at_desired"}
    loop = replace(PACED_LOOP_1, **{k: v for k, v in setting.items() if k in loop_keys})
    params = GaitParams(coverage_cos_power=1.0, **{k: v for k, v in setting.items() if k not in loop_keys})
    return PacedGaitController(loop, params)


def score_setting(setting: dict[str, float], cfg: PacedSearchConfig) -> dict:
    """`setting`'s runs and counts (see the module docstring)."""
    from snaketrack.train.pace_table import pace_counts, pace_runs
    from snaketrack.train.select_policy import score_controller_bar

    scored = score_controller_bar(lambda: teacher_of(setting), "paced gait", cfg.mixed_steps, cfg.mixed_seeds)
    mixed = [
        {
            **r,
            "within_bar": bool(
                r["kept"]
                and abs(r["mean_m"] - TASK.desired_distance_m) <= BAR_MEAN_TOLERANCE_M
                and r["std_m"] <= TEST_BAR_MAX_STD_M
            ),
        }  # fmt: skip
        for r in scored["per_run"]
    ]
    paced = pace_runs(lambda: teacher_of(setting), cfg.pace_seeds, cfg.paces, cfg.pace_steps)
    return {
        "setting": setting,
        "within_bar": int(sum(r["within_bar"] for r in mixed)),
        "pace_within": pace_counts(paced)[1],
        "runs": len(mixed) + len(paced),
        "mean_ate": scored["ate"],
        "mixed": mixed,
        "pace": paced,
    }


def rank(rows: list[dict]) -> list[dict]:
    """Best first: the most runs within their bar, then the lowest mean ATE on the mixed tracks."""
    return sorted(rows, key=lambda r: (-(r["within_bar"] + r["pace_within"]), r["mean_ate"]))


def _score_indexed(job: tuple[int, dict, PacedSearchConfig]) -> dict:
    index, setting, cfg = job
    return {"id": index, **score_setting(setting, cfg)}


def search(cfg: PacedSearchConfig, command: str = "") -> dict:
    """Score the centre and `cfg.samples` candidates; write ``cfg.out`` after each. Returns the result."""
    from multiprocessing import get_context

    rng = np.random.default_rng(cfg.seed)
    settings = [CENTRE] + [sample_setting(rng) for _ in range(cfg.samples)]
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    result = {"command": command, "config": {**asdict(cfg), "out": str(cfg.out)}, "candidates": []}
    jobs = [(i, s, cfg) for i, s in enumerate(settings)]
    with get_context("spawn").Pool(max(1, cfg.workers)) as pool:
        for row in pool.imap_unordered(_score_indexed, jobs):
            result["candidates"].append(row)
            best = rank(result["candidates"])[0]
            result.update(best_id=best["id"], best=best["setting"], wall_s=time.time() - t0)
            cfg.out.write_text(json.dumps(result, indent=1))
            print(f"[{len(result['candidates']):3d}/{len(jobs)}] candidate {row['id']}: "
                  f"{row['within_bar']}/{len(cfg.mixed_seeds)} mixed, {row['pace_within']}/{len(row['pace'])} pace, "
                  f"ATE {row['mean_ate']:.4f}", flush=True)  # fmt: skip
    return result


def main(argv: list[str] | None = None) -> int:
    import sys

    import tyro

    argv = sys.argv[1:] if argv is None else list(argv)
    cfg = tyro.cli(PacedSearchConfig, args=argv)
    result = search(cfg, command=" ".join(["python -m snaketrack.train.paced_search", *argv]))
    print(json.dumps({"best_id": result["best_id"], **result["best"]}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
