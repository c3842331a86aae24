"""Tune the gait-equation baseline's parameters the way the paper did: many attempts, keep the best.

The paper (section 4) says only that "many attempts" were made to find "the best control parameters".
Here that is a documented, seeded random search, on random tracks only, with seeds that are not the
evaluation seeds (the evaluation uses seed 1 on the four test tracks):

1. stage "random": `samples` candidates drawn uniformly (log-uniformly for gains) from :data:`SPACE`,
   plus the current defaults;
2. stage "local": `refine` candidates perturbed around the best so far (Gaussian, 15% of each range);
3. stage "confirm": the `confirm` best, re-scored with the paper's 128 x 80 rendered frame.

Each candidate runs on every search seed under both target paces (the authors' 2-to-6 m rule and the
strict constant pace) for `steps` steps with the ray-cast row (about 15x cheaper than rendering; the
controller's perception is normalised so the gains carry over). Its score is

    score = mean over episodes of [ ATE + lost_penalty * (1 - steps_run / steps) ]

so losing the target early costs far more than any ATE (ATE is of the order of 0.05).

Run: ``python -m snaketrack.train.baseline_search --out reports/baseline_search.json``; it writes the
table as JSON and Markdown. Paste the winner into :class:`snaketrack.controller.GaitParams`.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from snaketrack import metrics
from snaketrack.controller import GaitEquationController, GaitParams
from snaketrack.train.evaluation import run_episode

SPACE: dict[str, tuple[float, float, bool]] = {
    "amplitude": (0.25, 0.8, False),
    "spatial_freq": (0.3, 1.2, False),
    "omega_nominal": (2 * math.pi * 0.3, 2 * math.pi * 1.0, False),
    "omega_max_ratio": (1.2, 3.0, False),
    "shape_x": (-0.5, 1.0, False),
    "steer_kp": (0.05, 1.0, True),
    "steer_ki": (0.005, 0.5, True),
    "steer_limit": (0.15, 0.7, False),
    "speed_kp": (0.2, 3.0, True),
    "speed_filter_s": (0.0, 3.0, False),
}
"""Searched parameter: (low, high, log-uniform). omega_max = omega_nominal * omega_max_ratio."""


@dataclass(frozen=True)
class SearchConfig:
    """The search's budget and protocol."""

    out: Path = Path("reports/baseline_search.json")
    """Result table (JSON); a Markdown summary is written beside it."""
    seed: int = 0
    """Seed of the candidate sampler."""
    track_seeds: tuple[int, ...] = (11, 12, 13)
    """Random-track seeds scored (never the evaluation seeds 1 and 2)."""
    paces: tuple[str, ...] = ("authors", "constant")
    """Target paces every candidate is scored under."""
    steps: int = 1500
    """Steps per search episode (75 s)."""
    samples: int = 48
    """Candidates of the uniform stage."""
    refine: int = 24
    """Candidates of the local stage."""
    confirm: int = 3
    """Best candidates re-scored on the rendered 128 x 80 frame."""
    lost_penalty: float = 1.0
    """Score added for losing the target at the first step (scaled by the share of steps not run)."""


def _to_params(x: dict[str, float]) -> GaitParams:
    kw = {k: v for k, v in x.items() if k != "omega_max_ratio"}
    kw["omega_max"] = x["omega_nominal"] * x["omega_max_ratio"]
    return replace(GaitParams(), **kw)


def _from_params(p: GaitParams) -> dict[str, float]:
    d = {k: getattr(p, k) for k in SPACE if k != "omega_max_ratio"}
    d["omega_max_ratio"] = p.omega_max / p.omega_nominal
    return d


def _sample(rng: np.random.Generator) -> dict[str, float]:
    x = {}
    for k, (lo, hi, log) in SPACE.items():
        x[k] = float(math.exp(rng.uniform(math.log(lo), math.log(hi)))) if log else float(rng.uniform(lo, hi))
    return x


def _perturb(rng: np.random.Generator, centre: dict[str, float], scale: float = 0.15) -> dict[str, float]:
    x = {}
    for k, (lo, hi, log) in SPACE.items():
        if log:
            span = math.log(hi) - math.log(lo)
            v = math.exp(math.log(centre[k]) + rng.normal(0, scale * span))
        else:
            v = centre[k] + rng.normal(0, scale * (hi - lo))
        x[k] = float(np.clip(v, lo, hi))
    return x


def score(params: GaitParams, cfg: SearchConfig, camera: str = "raycast") -> dict:
    """Run `params` on every (track seed, pace); return the score and per-episode results."""
    episodes = []
    for seed in cfg.track_seeds:
        for pace in cfg.paces:
            tr = run_episode(GaitEquationController(params, camera=camera), "random", seed, pace, cfg.steps)
            a = metrics.ate(tr.distance, tr.phi)
            shortfall = 1.0 - tr.steps / cfg.steps
            episodes.append(
                {
                    "seed": seed,
                    "pace": pace,
                    "steps": tr.steps,
                    "ate": a,
                    "distance_std": float(tr.distance.std()),
                    "score": a + cfg.lost_penalty * shortfall,
                }
            )
    return {
        "score": float(np.mean([e["score"] for e in episodes])),
        "mean_ate": float(np.mean([e["ate"] for e in episodes])),
        "lost": int(sum(e["steps"] < cfg.steps for e in episodes)),
        "episodes": episodes,
    }


def _markdown(result: dict) -> str:
    cfg = result["config"]
    rows = sorted(result["candidates"], key=lambda c: c["score"])
    names = list(SPACE)
    lines = [
        "# Gait-equation baseline: parameter search",
        "",
        f"Command: `{result['command']}`",
        "",
        f"Seeded random search (sampler seed {cfg['seed']}) on **random tracks only**, seeds "
        f"{cfg['track_seeds']} (the evaluation uses seed 1 on the test tracks), paces {cfg['paces']}, "
        f"{cfg['steps']} steps per episode, ray-cast row camera. Score = mean over episodes of "
        f"ATE + {cfg['lost_penalty']} x (share of steps lost). Stages: {cfg['samples']} uniform samples "
        f"plus the old defaults, {cfg['refine']} local perturbations of the best, then the best "
        f"{cfg['confirm']} re-scored on the 128 x 80 render. Wall time {result['wall_s']:.0f} s.",
        "",
        "## Chosen (now the `GaitParams` defaults)",
        "",
        "```json",
        json.dumps(result["chosen"], indent=2),
        "```",
        "",
        "## Confirmation on the 128 x 80 render",
        "",
        "| rank | id | score (row) | score (render) | mean ATE (render) | lost (render) |",
        "|---|---|---|---|---|---|",
    ]
    for i, c in enumerate(result["confirmed"]):
        lines.append(
            f"| {i + 1} | {c['id']} | {c['score']:.4f} | {c['render']['score']:.4f} | "
            f"{c['render']['mean_ate']:.4f} | {c['render']['lost']} |"
        )
    lines += [
        "",
        "## Best 15 candidates (ray-cast row)",
        "",
        "| id | stage | score | mean ATE | lost | " + " | ".join(names) + " |",
        "|" + "---|" * (5 + len(names)),
    ]
    for c in rows[:15]:
        vals = " | ".join(f"{c['x'][k]:.3g}" for k in names)
        lines.append(
            f"| {c['id']} | {c['stage']} | {c['score']:.4f} | {c['mean_ate']:.4f} | {c['lost']} | {vals} |"
        )
    lost_all = sum(c["lost"] > 0 for c in result["candidates"])
    lines += ["", f"{len(rows)} candidates in all; {lost_all} lost the target in at least one episode.", ""]
    return "\n".join(lines)


def search(cfg: SearchConfig, command: str = "") -> dict:
    """Run the three stages; write the JSON and Markdown after every candidate. Returns the result."""
    rng = np.random.default_rng(cfg.seed)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    result = {"command": command, "config": {**asdict(cfg), "out": str(cfg.out)}, "space": SPACE}
    cands: list[dict] = []

    def run(x: dict[str, float], stage: str) -> None:
        s = score(_to_params(x), cfg)
        cands.append(
            {"id": len(cands), "stage": stage, "x": x, **{k: s[k] for k in ("score", "mean_ate", "lost")}}
        )
        cands[-1]["episodes"] = s["episodes"]
        print(
            f"[{stage} {len(cands):3d}] score {s['score']:.4f} ATE {s['mean_ate']:.4f} lost {s['lost']}",
            flush=True,
        )

    run(_from_params(GaitParams()), "defaults")
    for _ in range(cfg.samples):
        run(_sample(rng), "random")
    for _ in range(cfg.refine):
        best = min(cands, key=lambda c: c["score"])
        run(_perturb(rng, best["x"]), "local")
    top = sorted(cands, key=lambda c: c["score"])[: cfg.confirm]
    confirmed = []
    for c in top:
        r = score(_to_params(c["x"]), cfg, camera="render")
        confirmed.append({**c, "render": {k: r[k] for k in ("score", "mean_ate", "lost", "episodes")}})
        print(f"[confirm {c['id']}] render score {r['score']:.4f} lost {r['lost']}", flush=True)
    winner = min(confirmed, key=lambda c: c["render"]["score"])
    p = _to_params(winner["x"])
    result.update(
        candidates=cands,
        confirmed=confirmed,
        chosen_id=winner["id"],
        chosen={f.name: getattr(p, f.name) for f in fields(GaitParams)},
        wall_s=time.time() - t0,
    )
    cfg.out.write_text(json.dumps(result, indent=1))
    cfg.out.with_suffix(".md").write_text(_markdown(result))
    return result


def main(argv: list[str] | None = None) -> int:
    import sys

    import tyro

    argv = sys.argv[1:] if argv is None else list(argv)
    cfg = tyro.cli(SearchConfig, args=argv)
    result = search(cfg, command=" ".join(["python -m snaketrack.train.baseline_search", *argv]))
    print(json.dumps(result["chosen"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
