"""The shipped policy's recipe as one pipeline: ``snaketrack train --recipe default``.

Stages, each a function of a frozen config whose result is recorded in RUN_DIR/manifest.json:

1. ``clone``: DART demonstrations of a gait-equation teacher (for ``default`` the paced gait,
   :class:`snaketrack.controller.PacedGaitController`) and a behaviour clone of them, the warm start
   (:mod:`snaketrack.train.pretrain`);
2. ``anchored``: PPO from the clone, anchored to those demonstrations (DAPG-like);
3. ``self_demos``: demonstrations of the anchored stage's best policy (chosen on its validation track);
4. ``refined``: PPO resumed from that policy, now anchored to its own demonstrations;
5. ``select``: the clone and every checkpoint of the PPO stages scored on validation tracks only: random
   tracks 2001-2004 with the target at constant pace 0, 0.15, 0.3 and 0.45 m/s (the pace bar, 3000 steps
   as in the pace table), and the test tracks' four kinds with seeds 2001-2010 in the test report's
   protocol (issue 15's per-run bar, against the baseline on the same track), and for ``default`` a target
   standing 4 m ahead on 16 more random tracks (2005-2020); the one with the most runs within their bar,
   then the lowest ATE ratio, becomes RUN_DIR/policy.onnx;
6. ``evaluate``: the chosen policy on the four test tracks against the baseline
   (``snaketrack eval``'s report), on random tracks at each constant pace (the pace table), and in view on
   20 validation tracks.

The environment steps of every stage that simulates for learning (demonstrations and PPO) count against
the recipe's budget (:attr:`Recipe.env_steps`: at most 3M; 1.75M for ``default``); the scoring runs of ``select`` and
``evaluate`` are counted apart (``scoring_steps`` in the manifest). The target changes pace within every
training episode (0 to 0.45 m/s, with stops), and the head speed the policy sees is the kinematic
estimate the robot's deploy loop computes.

A stage is skipped when the manifest records it done and its outputs exist, so a failure or a Ctrl-C in
a later stage does not redo the earlier ones: run the same command again to go on. An interrupted PPO
stage resumes from its last checkpoint. A stage whose config has changed since it ran runs again, with
every stage after it. The manifest refuses a run folder made by another recipe or seed (pass
``--overwrite`` to start again).

Several seeds go through Ray (:mod:`snaketrack.train.recipe_ray`): one trial per seed, each in its own
folder RUN_DIR/seed_<n>, locally by default or on a cluster with ``--address`` (or ``RAY_ADDRESS``).
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from snaketrack.usage import UsageError, plain_help
from snaketrack.interface import WAVE_DEADBAND_RAD
from snaketrack.train.pace_table import PACE_TABLE_SPEEDS, pace_bar, pace_counts, policy_pace_runs

MANIFEST = "manifest.json"
POLICY_FILE = "policy.onnx"
BASELINE_CACHE = "baseline_bar_ates.json"
"""The baseline's ATE on the selection's bar runs, in the folder above the seeds' (every seed reads it)."""


class RecipeInterrupted(Exception):
    """Ctrl-C during a PPO stage: its checkpoint is saved; running the recipe again resumes it."""


@dataclass(frozen=True)
class TaskSettings:
    """The training world every stage shares."""

    target_speed: tuple[float, float] = (0.0, 0.45)
    """Target pace range (m/s)."""
    pace_segment_s: tuple[float, float] = (4.0, 12.0)
    """The target takes a new pace every U(lo, hi) s."""
    stop_share: float = 0.2
    """Share of those segments in which it stands still."""
    head_speed: str = "kinematic"
    """The head-speed observation: the robot's own estimate from joint motion."""
    previous_command: bool = False
    """True: the policy observes its previous command as well (57 inputs). Behaviour clones of the paced
    teacher reached a validation MSE of 0.0022 raw units^2 with it against 0.0176 without. Attempt 8 (True,
    with the paced teacher) took 46.8 min, and its deterministic policy never stalled (0.38-0.69 m on the
    fixed track at every evaluation), but its file hangs back: test-track means 4.33-4.44 m, ATE 0.86-1.27x
    the baseline's, 1 of 8 pace runs within the bar, against attempt 4's 4.09-4.22 m, 0.40-0.91x and 3 of 8
    (reports/policy/TRAINING.md). The field's default is False (the ``tuned`` recipe); the ``default``
    recipe sets it, with ``command_memory`` "mean" and ``loop_integral``."""
    command_memory: str = "executed"
    """With ``previous_command``: what that input holds in the demonstrations and PPO's rollouts,
    "executed" (the noisy action the env was stepped with) or "mean" (the clean label, and the policy's
    mean action: what the deployed policy is told; ``train --command-memory``)."""
    loop_integral: bool = False
    """With ``previous_command``: the policy also observes the paced gait's speed-loop memory, run on the
    row (58 inputs; ``train --loop-integral``; paced loop 2's integral plus rate term since attempt 12,
    loop 1's integral in attempt 11). Behaviour clones of the paced teacher with it held 7 of 8 validation
    pace runs within the bar, against 3 without (reports/policy/TRAINING.md, "Why the clone lags")."""
    wave_deadband_rad: float = 0.0
    """With ``loop_integral``: joint targets whose shape (std across the joints) is below this (rad) are sent
    as their mean (:data:`snaketrack.interface.WAVE_DEADBAND_RAD`; ``train --wave-deadband-rad``). Clones
    of the 0.55-rad teacher crept in on a standing target where the teacher stood still (seeds 2 and 3: 13
    and 14 of 16 validation pace runs within the bar, means down to 3.36 m), with a residual shape of about
    0.01 rad where the teacher was halted; with the deadband the same files met 16 of 16, the standing
    target held at 3.91-3.99 m (reports/policy/TRAINING.md, attempt 13)."""
    pace: str = "constant"
    """Pace rule: the target keeps its pace whatever the robot does, so falling behind loses it and ends
    the episode. (With the authors' rule, which waits for a robot beyond 6 m, the first attempt's
    deterministic policy learned to hang back: fixed-track mean |d - 4| 0.5 m at 50k steps, 4.3 m at 400k,
    while the training return rose; reports/policy/TRAINING.md.)"""
    max_episode_steps: int = 600
    keep_weight: float = 0.02
    """The per-step distance term. The paper's distance-change term is a difference of |d - d_t| from step
    to step, so over an episode it sums to the change from the first step to the last: the only term that
    says where to stay is this one. Attempt 5 weighted it 0.1 (and the bearing term 0.05), with fewer PPO
    steps: its file was worse on the test tracks (ATE 0.72-1.61x the baseline's, against attempt 4's
    0.40-0.91x) and on the pace table (1 of 8 runs within the bar, against 3)."""
    bearing_weight: float = 0.02
    """The per-step bearing term."""
    n_envs: int = 16
    """Envs per PPO stage; each stage's ``n_steps`` is per env, so a rollout is ``n_envs x n_steps``."""
    workers: int = 2
    """Processes the envs are spread over. 16 envs over 2 collect 2.8x faster on this 2-core machine than
    2 envs over 2 (the first three attempts' layout): the policy's forward pass is paid once per vector
    step (``bench/bench_ppo.py``)."""


@dataclass(frozen=True)
class CloneStage:
    samples: int = 150_000
    epochs: int = 10
    batch_size: int = 1024
    action_noise: float = 0.15
    teacher_cos_power: float = 1.0
    """1: the baseline with the perspective-corrected distance estimate (its clones scored better)."""
    teacher_gait: str = "tuned"
    """"tuned": the paper's baseline, whose frequency loop holds 4 m at one pace only (attempts 1-6).
    "paced": the gait equation with its speed loop on the amplitude (:class:`PacedGaitController`), which
    holds 12 of 16 validation pace runs within the pace bar against 3 of 16
    (``reports/baseline/paced_teacher.md``), but which the 49-input policy copies poorly: attempt 7's file
    (paced, 3.0M env steps) kept 4.81-4.99 m on the test tracks, 0 of 8 pace runs within the bar."""
    teacher_spatial_freq: float | None = None
    """The paced teacher's wave (rad between neighbouring joints); None: that of
    :data:`snaketrack.controller.PACED_GAIT_PARAMS` (0.4708), the teacher of attempt 12, which meets 39 of
    the selection's 40 bar runs with a worst ATE ratio of 0.403; 0.55 meets 40 with a worst of 0.363
    (reports/policy/TRAINING.md)."""


@dataclass(frozen=True)
class PPOStage:
    steps: int
    learning_rate: float = 3e-5
    log_std_init: float = -2.5
    """Exploration std exp(-2.5) = 0.08 raw action units, frozen. Attempt 6 tried exp(-3) = 0.05, so that the
    noise could not be the gait while the deterministic mean stood still: the mean still stood still on
    validation tracks where the noisy policy moved, and the selected file fell back to 5.96 m on half the
    test runs, where the authors' target waits (reports/policy/TRAINING.md)."""
    target_kl: float = 0.01
    n_epochs: int = 5
    n_steps: int = 128
    """Steps per env per update: 2,048 per rollout with the task's 16 envs (attempts 1-3: 1,024 x 2)."""
    batch_size: int = 256
    critic_warmup_steps: int = 60_000
    bc_steps: int = 20
    checkpoint_every: int = 250_000
    eval_every: int = 50_000
    freeze_obs_norm: bool = True
    """Keep the observation statistics the stage starts with (the clone's, or the previous stage's): running
    updates change a started policy's behaviour with no gradient step (``train --freeze-obs-norm``)."""


@dataclass(frozen=True)
class DemoStage:
    samples: int = 100_000
    action_noise: float = 0.15


@dataclass(frozen=True)
class SelectStage:
    seeds: tuple[int, ...] = (2001, 2002, 2003, 2004)
    """Random tracks of the pace runs: the target at each constant pace in `paces` (m/s), `steps` steps."""
    paces: tuple[float, ...] = PACE_TABLE_SPEEDS
    steps: int = 3000
    """The pace table's length. At 1500 steps (attempt 12) the selection missed a slow creep towards a
    standing target: seed 2's file chosen on the bar runs kept 3.75 m after 3000 steps on validation track
    2002, and 3.79 m on test track 1, outside 4.0 +- 0.2 m."""
    bar_tracks: tuple[str, ...] = ("line", "wave", "zigzag", "random")
    """Track kinds of the bar runs: the test tracks' kinds, on validation seeds `bar_seeds`, in the test
    report's protocol (the authors' pace, `bar_steps` steps), each judged by issue 15's per-run bar against
    the baseline on the same track (:func:`meets_test_bar`). Attempt 12 ranked on the pace runs alone and
    chose, for seeds 2 and 3, PPO checkpoints 17-18% better there than their clones; on these 40 runs they
    were within the bar on 37 and 39 (ATE up to 0.53x the baseline's), and each missed one test run."""
    bar_seeds: tuple[int, ...] = tuple(range(2001, 2011))
    bar_steps: int = 3000
    standing_seeds: tuple[int, ...] = ()
    """More random tracks on which the target stands 4 m ahead (pace 0, `steps` steps), judged by the pace
    bar with the pace runs. Four standing runs cannot tell a file that holds a standing target from one that
    rolls in: attempt 13's 27 candidates, on 20 standing validation tracks, held 0-7 of them outside
    4.0 +- 0.2 m each, and seed 1's chosen file, 4 of 4 on the pace runs (2 of the 20 outside), held 3.59 m
    on test track 2 (reports/policy/TRAINING.md, attempt 14). Empty: the pace runs only (the ``attempt12``
    recipe)."""


@dataclass(frozen=True)
class EvaluateStage:
    test_seeds: tuple[int, ...] = (1, 2)
    """Seeds of the four test tracks (``snaketrack eval --seeds``)."""
    pace_seeds: tuple[int, ...] = (1, 2)
    """Random-track seeds of the pace table."""
    paces: tuple[float, ...] = PACE_TABLE_SPEEDS
    steps: int = 3000
    tracks: tuple[str, ...] = ("line", "wave", "zigzag", "random")
    in_view_seeds: tuple[int, ...] = tuple(range(2001, 2021))
    """Validation "mixed" tracks on which the chosen file must keep the target in view (issue 15: 20)."""


@dataclass(frozen=True)
class Recipe:
    """Every stage's config; :data:`RECIPES` holds the named ones."""

    name: str
    task: TaskSettings = field(default_factory=TaskSettings)
    clone: CloneStage = field(default_factory=CloneStage)
    anchored: PPOStage = field(default_factory=lambda: PPOStage(steps=1_500_000))
    """Attempts 5 and 6 ran 1.1M here and 1.0M refined (2.35M env steps, 44-58 min), and both gave worse
    files than attempt 4's 1.5M + 1.25M (3.0M env steps, 74.9 min on a slower day)."""
    self_demos: DemoStage = field(default_factory=DemoStage)
    refined: PPOStage = field(default_factory=lambda: PPOStage(steps=1_250_000, critic_warmup_steps=0))
    select: SelectStage = field(default_factory=SelectStage)
    evaluate: EvaluateStage = field(default_factory=EvaluateStage)

    @property
    def env_steps(self) -> int:
        """Environment steps that learning simulates: demonstrations and PPO, every stage."""
        return self.clone.samples + self.anchored.steps + self.self_demos.samples + self.refined.steps


RECIPES = {
    "default": Recipe(
        "default",
        task=TaskSettings(
            previous_command=True,
            command_memory="mean",
            loop_integral=True,
            wave_deadband_rad=WAVE_DEADBAND_RAD,
        ),
        clone=CloneStage(teacher_gait="paced", epochs=30, teacher_spatial_freq=0.55),
        anchored=PPOStage(steps=1_000_000),
        refined=PPOStage(steps=500_000, critic_warmup_steps=0),
        select=SelectStage(standing_seeds=tuple(range(2005, 2021))),
    ),
    "attempt12": Recipe(
        "attempt12",
        task=TaskSettings(previous_command=True, command_memory="mean", loop_integral=True),
        clone=CloneStage(teacher_gait="paced", epochs=30),
        anchored=PPOStage(steps=1_000_000),
        refined=PPOStage(steps=500_000, critic_warmup_steps=0),
    ),
    "memory": Recipe(
        "memory",
        task=TaskSettings(previous_command=True, command_memory="mean"),
        clone=CloneStage(teacher_gait="paced"),
    ),
    "tuned": Recipe("tuned"),
    "smoke": Recipe(
        "smoke",
        task=TaskSettings(max_episode_steps=100, n_envs=1, workers=1),
        clone=CloneStage(samples=600, epochs=1, batch_size=128),
        anchored=PPOStage(
            steps=512,
            n_steps=256,
            batch_size=64,
            n_epochs=1,
            critic_warmup_steps=256,
            bc_steps=1,
            checkpoint_every=256,
            eval_every=256,
        ),  # fmt: skip
        self_demos=DemoStage(samples=300),
        refined=PPOStage(
            steps=512,
            n_steps=256,
            batch_size=64,
            n_epochs=1,
            critic_warmup_steps=0,
            bc_steps=1,
            checkpoint_every=256,
            eval_every=256,
        ),  # fmt: skip
        select=SelectStage(
            seeds=(2001,), paces=(0.0, 0.3), steps=60, bar_tracks=("line",), bar_seeds=(2001,), bar_steps=60
        ),
        evaluate=EvaluateStage(
            test_seeds=(1,),
            pace_seeds=(1,),
            paces=(0.0, 0.3),
            steps=60,
            tracks=("line",),
            in_view_seeds=(2001, 2002),
        ),
    ),
}
"""Every recipe has the same stages; ``default`` and ``attempt12`` run 1.75M env steps, the others 3M
(reports/policy/TRAINING.md, attempts 4-14).
``default`` (attempt 14, the shipped file's): the paced teacher (loop 2) with its wave at 0.55 rad; the
policy observes its previous command (the rollouts feeding back its mean action) and the paced loop's
memory, 58 inputs, and its joint targets pass a 0.04-rad deadband; 1.0M + 0.5M PPO steps; the selection
holds a standing target on 20 validation tracks. Seeds 1, 2 and 3 each meet issue 15's whole bar.
``attempt12``: the shipped file's recipe before it: the teacher's wave at 0.4708 rad, no deadband, four
standing runs in the selection (seed 1 met the whole bar, seeds 2 and 3 each missed one run of 16;
attempt 11 was the same with loop 1 and 3.0M steps). Attempt 13 was ``default`` with ``attempt12``'s
selection (seeds 2 and 3 met the whole bar, seed 1 all but one pace-table run). ``memory``: ``attempt12``
without the integral, 57 inputs (attempt 9). ``tuned``: the tuned baseline as the teacher, 49 inputs
(attempt 4, the default until attempt 11). ``smoke``: the same pipeline on a few thousand steps, to check
that it runs end to end (tests, a new machine); its policy does not track."""


# -- the manifest ----------------------------------------------------------------------------------------
class Manifest:
    """RUN_DIR/manifest.json: the recipe, the seed, and per stage its config, outputs, steps, wall time and
    result.

    A folder made by another recipe (by name) or seed is refused. Within the same recipe a stage whose
    config (or the task's) has changed since it ran is run again, and so is every stage after it: a change
    to the selection reruns ``select`` and ``evaluate`` only."""

    def __init__(self, run_dir: Path, recipe: Recipe, seed: int):
        self.path = run_dir / MANIFEST
        self.recipe = json.loads(json.dumps(asdict(recipe)))  # as it reads back: tuples are lists
        self.data = {"recipe": self.recipe, "seed": seed, "budget_env_steps": recipe.env_steps, "stages": {}}
        if self.path.is_file():
            try:
                old = json.loads(self.path.read_text())
            except (OSError, json.JSONDecodeError) as err:
                raise UsageError(
                    f"{self.path} is not a readable manifest ({err}); give --overwrite to start again"
                ) from err
            old_recipe = old.get("recipe", {})
            if old_recipe.get("name") != recipe.name or old.get("seed") != seed:
                raise UsageError(
                    f"{run_dir} holds a run of another recipe or seed (recipe {old_recipe.get('name')!r}, "
                    f"seed {old.get('seed')}); give another --run-dir, or --overwrite to replace it"
                )
            self.data["stages"] = old.get("stages", {})
            for name, rec in self.data["stages"].items():
                # manifests written before stages recorded their config: every stage ran with the old recipe
                rec.setdefault("config", self.stage_config(name, old_recipe))
        self.ran_a_stage = False

    @staticmethod
    def stage_config(name: str, recipe: dict) -> dict:
        """What stage `name` depends on in `recipe` (as JSON): the task's settings and its own config."""
        return {"task": recipe.get("task"), name: recipe.get(name)}

    def changed(self, name: str) -> bool:
        """Whether stage `name` is recorded with another config than the recipe's."""
        rec = self.data["stages"].get(name)
        return rec is not None and rec["config"] != self.stage_config(name, self.recipe)

    def done(self, name: str) -> dict | None:
        """The stage's record when it finished with the recipe's config and its outputs are still there,
        else None. Once a stage has run again, every later one runs again too (its inputs changed)."""
        if self.ran_a_stage or self.changed(name):
            return None
        rec = self.data["stages"].get(name)
        if rec is None or not all(Path(p).exists() for p in rec["outputs"]):
            return None
        return rec

    def record(self, name: str, rec: dict) -> None:
        self.ran_a_stage = True
        self.data["stages"][name] = {"config": self.stage_config(name, self.recipe), **rec}
        stages = self.data["stages"].values()
        self.data["env_steps"] = sum(r.get("env_steps", 0) for r in stages)
        self.data["scoring_steps"] = sum(r.get("scoring_steps", 0) for r in stages)
        self.data["wall_s"] = round(sum(r.get("wall_s", 0.0) for r in stages), 1)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=1))
        tmp.replace(self.path)


def run_stage(manifest: Manifest, name: str, say, work: Callable[[], dict]) -> dict:
    """Run `work` (which returns the stage's record: ``outputs`` and the rest) unless the manifest has it."""
    rec = manifest.done(name)
    if rec is not None:
        say(f"[{name}] done before ({rec['wall_s']:.0f} s), skipped")
        return rec
    say(f"[{name}] starting" + (" (its config changed)" if manifest.changed(name) else ""))
    t0 = time.monotonic()
    rec = work()
    rec["wall_s"] = round(time.monotonic() - t0, 1)
    rec["outputs"] = [str(p) for p in rec["outputs"]]
    manifest.record(name, rec)
    say(f"[{name}] done in {rec['wall_s']:.0f} s")
    return rec


# -- the stages -------------------------------------------------------------------------------------------
def train_config(recipe: Recipe, stage: PPOStage, run_dir: Path, seed: int, **extra):
    from snaketrack.train.train_cli import TrainConfig

    t = recipe.task
    return TrainConfig(
        run_dir=str(run_dir), total_steps=stage.steps, seed=seed, n_envs=t.n_envs, workers=t.workers,
        n_steps=stage.n_steps,
        batch_size=stage.batch_size, n_epochs=stage.n_epochs, learning_rate=stage.learning_rate,
        critic_warmup_steps=stage.critic_warmup_steps, bc_steps=stage.bc_steps, freeze_log_std=True,
        target_kl=stage.target_kl, log_std_init=stage.log_std_init, max_episode_steps=t.max_episode_steps,
        keep_weight=t.keep_weight, bearing_weight=t.bearing_weight, pace=t.pace, target_speed=t.target_speed,
        pace_segment_s=t.pace_segment_s, stop_share=t.stop_share, head_speed=t.head_speed,
        previous_command=t.previous_command, command_memory=t.command_memory, loop_integral=t.loop_integral,
        wave_deadband_rad=t.wave_deadband_rad,
        eval_every=stage.eval_every, checkpoint_every=stage.checkpoint_every, final_eval_seeds=(),
        freeze_obs_norm=stage.freeze_obs_norm,
        progress_bar=False, **extra,
    )  # fmt: skip


def demonstrations(recipe: Recipe, out: Path, seed: int, samples: int, noise: float, **teacher) -> dict:
    from snaketrack.train.pretrain import PretrainConfig, pretrain

    fit_clone = "teacher_policy" not in teacher
    cfg = PretrainConfig(
        run_dir=str(out), samples=samples, action_noise=noise, seed=seed,
        epochs=recipe.clone.epochs, batch_size=recipe.clone.batch_size,
        train=train_config(recipe, recipe.anchored, out, seed), **teacher,
    )  # fmt: skip
    record = pretrain(cfg, fit_clone=fit_clone)
    outputs = [out / "demonstrations.npz"] + ([out / "model.zip"] if fit_clone else [])
    return {"outputs": outputs, "env_steps": samples, "result": {"collect": record["collect"],
            "validation_mse": record["validation_mse"]}}  # fmt: skip


def latest_checkpoint(run_dir: Path) -> tuple[Path, int] | None:
    """The checkpoint with the most steps in RUN_DIR/checkpoints (an interrupted stage resumes there)."""
    best = None
    for p in (run_dir / "checkpoints").glob("ppo_*_steps.zip"):
        try:
            steps = int(p.stem.split("_")[1])
        except (IndexError, ValueError):
            continue
        if best is None or steps > best[1]:
            best = (p, steps)
    return best


def ppo(recipe: Recipe, stage: PPOStage, out: Path, seed: int, start_steps: int = 0, **start) -> dict:
    """A PPO stage into `out`; `start` is ``init_policy=`` or ``resume=`` (at `start_steps`) plus
    ``bc_demonstrations=``. An interrupted earlier attempt is resumed from its last checkpoint."""
    from snaketrack.train.train_cli import train

    end = start_steps + stage.steps
    last = latest_checkpoint(out)
    if last is not None and last[1] > start_steps:
        start = {"resume": str(last[0]), "bc_demonstrations": start["bc_demonstrations"]}
        cfg = train_config(recipe, replace(stage, steps=end - last[1]), out, seed, **start)
    else:  # a first attempt; one that failed before its first checkpoint is started again
        cfg = train_config(recipe, stage, out, seed, overwrite="resume" not in start, **start)
    if cfg.total_steps > 0:
        result = train(cfg)
        if result.interrupted:
            raise RecipeInterrupted(f"stopped at {result.steps:,} steps, saved {result.checkpoint}")
    best = json.loads((out / "best" / "best.json").read_text())
    return {"outputs": [out / "model.zip", out / "best" / "model.zip"], "env_steps": stage.steps,
            "result": {"best_steps": best["steps"], "best_figures": best["figures"], "end_steps": end}}  # fmt: skip


def score_candidate(policy: Path, cfg: SelectStage, baseline_ates: dict[tuple[str, int], float]) -> dict:
    """A policy file on the selection's validation runs (the pace runs, the standing runs and the bar runs),
    ranked by :func:`ranking`; `baseline_ates` from :func:`baseline_bar_ates`."""
    runs = policy_pace_runs(policy, cfg.seeds, cfg.paces, cfg.steps)
    runs += policy_pace_runs(policy, cfg.standing_seeds, (0.0,), cfg.steps)
    bar = bar_runs(policy, cfg, baseline_ates)
    return {"policy": str(policy), "runs": runs, "bar_runs": bar, **ranking(runs, bar)}


def bar_runs(policy: Path, cfg: SelectStage, baseline_ates: dict[tuple[str, int], float]) -> list[dict]:
    """The ONNX `policy` on the selection's bar runs, each with its ATE ratio to the baseline's and whether
    it meets issue 15's per-run bar."""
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
    of runs within their bar (the pace bar, :func:`snaketrack.train.pace_table.within_pace_bar`, and issue
    15's per-run bar, :func:`meets_test_bar`), then the mean ATE ratio to the baseline on the bar runs, then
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


def meets_test_bar(kept: bool, time_in_view: float, mean_m: float, std_m: float, ate_ratio: float) -> bool:
    """Issue 15's bar on one run: the target kept and in view at every step, the mean distance 4.0 +- 0.15 m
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


def bar_on_test_tracks(report: dict) -> dict:
    """Per test-track run, the bar of issue 15 (:func:`meets_test_bar`)."""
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


# -- the pipeline -----------------------------------------------------------------------------------------
def run_recipe(recipe: Recipe, run_dir: Path, seed: int, overwrite: bool = False, say=print) -> dict:
    """Run (or go on with) every stage of `recipe` for `seed` in `run_dir`; returns the manifest's data."""
    run_dir = Path(run_dir)
    if overwrite and run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    manifest = Manifest(run_dir, recipe, seed)
    clone_dir, anchored_dir = run_dir / "clone", run_dir / "anchored"
    self_dir, refined_dir = run_dir / "self_demos", run_dir / "refined"
    c = recipe.clone
    run_stage(manifest, "clone", say, lambda: demonstrations(recipe, clone_dir, seed, c.samples, c.action_noise,
                                                              teacher_cos_power=c.teacher_cos_power,
                                                              teacher_gait=c.teacher_gait,
                                                              teacher_spatial_freq=c.teacher_spatial_freq))  # fmt: skip
    run_stage(manifest, "anchored", say, lambda: ppo(
        recipe, recipe.anchored, anchored_dir, seed + 100, init_policy=str(clone_dir / "model.zip"),
        bc_demonstrations=str(clone_dir / "demonstrations.npz")))  # fmt: skip

    def self_demos() -> dict:
        from snaketrack.train.export import export_onnx

        best = anchored_dir / "best" / "model.zip"
        teacher = export_onnx(best, best.with_suffix(".onnx"))  # the name select() looks for: exported once
        return demonstrations(recipe, self_dir, seed + 200, recipe.self_demos.samples,
                              recipe.self_demos.action_noise, teacher_policy=str(teacher))  # fmt: skip

    run_stage(manifest, "self_demos", say, self_demos)
    best_steps = manifest.data["stages"]["anchored"]["result"]["best_steps"]
    run_stage(manifest, "refined", say, lambda: ppo(
        recipe, recipe.refined, refined_dir, seed + 300, start_steps=best_steps,
        resume=str(anchored_dir / "best" / "model.zip"), bc_demonstrations=str(self_dir / "demonstrations.npz")))  # fmt: skip
    run_stage(manifest, "select", say, lambda: select(recipe, run_dir, [anchored_dir, refined_dir],
                                                      clone=clone_dir / "model.zip"))  # fmt: skip
    run_stage(manifest, "evaluate", say, lambda: evaluate(recipe, run_dir))
    return manifest.data


# -- the command ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RecipeArgs:
    """``snaketrack train --recipe NAME``: the whole pipeline, one folder per seed (RUN_DIR/seed_<n>)."""

    recipe: str = "default"
    """Which recipe: "default" (1.75M env steps; the paced teacher, the previous command and the paced speed
    loop's memory as inputs, 58 observations, the deadband on the joint targets; the shipped file's),
    "attempt12" (1.75M; the same with the narrower teacher wave, no deadband and four standing runs in the
    selection), "memory" (3M; attempt 12's without the loop's memory, 57),
    "tuned" (3M; the tuned baseline as the teacher, 49) or "smoke" (a few thousand steps: does the pipeline
    run here?)."""
    run_dir: str = "runs/recipe"
    """Parent folder; seed n runs in RUN_DIR/seed_<n>, and running the same command again goes on there."""
    seeds: tuple[int, ...] = (1,)
    """One trial per seed. One seed runs in this process; several go through Ray."""
    address: str | None = None
    """A Ray cluster to run the trials on (default: RAY_ADDRESS if set, else a local Ray with this machine's
    cores). On a cluster every node needs snaketrack installed and RUN_DIR on storage they share."""
    ray: bool = False
    """Use Ray even for one seed."""
    cpus_per_trial: int = 2
    """Cores Ray reserves per trial (the PPO stages run 2 env processes)."""
    overwrite: bool = False
    """Remove each seed's folder and start it again."""


def check_args(args: RecipeArgs) -> None:
    if args.recipe not in RECIPES:
        raise UsageError(f"unknown --recipe {args.recipe!r}; choose one of {', '.join(RECIPES)}")
    if not args.seeds:
        raise UsageError("give at least one --seeds value")
    if len(set(args.seeds)) != len(args.seeds):
        raise UsageError(f"--seeds has repeats: {args.seeds}")
    if args.cpus_per_trial < 1:
        raise UsageError(f"--cpus-per-trial must be >= 1, got {args.cpus_per_trial}")
    run_dir = Path(args.run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise UsageError(f"--run-dir {args.run_dir!r} is a file, not a folder")


def seed_dir(run_dir: str | Path, seed: int) -> Path:
    return Path(run_dir) / f"seed_{seed}"


def summary_line(seed: int, data: dict) -> str:
    """One line per seed: budget used, wall time, and whether the bars were met."""
    stages = data.get("stages", {})
    ev = stages.get("evaluate", {}).get("result", {})
    tests, pace = ev.get("test_tracks", {}), ev.get("pace_bar", {})
    met = sum(r["met"] for r in tests.get("runs", []))
    return (f"seed {seed}: {data.get('env_steps', 0):,} env steps (budget {data.get('budget_env_steps', 0):,}), "
            f"{data.get('wall_s', 0) / 60:.1f} min; test-track bar met on {met}/{len(tests.get('runs', []))} runs, "
            f"pace bar on {pace.get('runs_met', 0)}/{pace.get('runs', 0)}")  # fmt: skip


def main(argv: list[str]) -> int:
    """Entry point of ``snaketrack train --recipe``: 0 done, 1 a trial failed, 2 bad arguments, 130 Ctrl-C."""
    import os
    import sys

    import tyro

    from snaketrack.train.train_cli import INTERRUPTED_EXIT

    try:
        args = tyro.cli(
            RecipeArgs, args=argv, description=plain_help(__doc__), prog="snaketrack train --recipe"
        )
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        check_args(args)
        recipe = RECIPES[args.recipe]
        use_ray = args.ray or len(args.seeds) > 1 or args.address or os.environ.get("RAY_ADDRESS")
        if use_ray:
            from snaketrack.train.recipe_ray import run_trials

            outcomes = run_trials(
                args.recipe, args.run_dir, args.seeds, args.address, args.cpus_per_trial, args.overwrite
            )
        else:
            seed = args.seeds[0]
            outcomes = {seed: run_recipe(recipe, seed_dir(args.run_dir, seed), seed, args.overwrite)}
    except UsageError as err:
        print(f"snaketrack train: error: {err}", file=sys.stderr)
        return 2
    except (RecipeInterrupted, KeyboardInterrupt) as err:
        print(f"snaketrack train: interrupted ({err}); run the same command again to go on", file=sys.stderr)
        return INTERRUPTED_EXIT
    failed = False
    for seed, outcome in outcomes.items():
        if isinstance(outcome, BaseException):
            failed = True
            print(f"seed {seed}: failed: {outcome}", file=sys.stderr)
        else:
            print(summary_line(seed, outcome))
    return 1 if failed else 0
