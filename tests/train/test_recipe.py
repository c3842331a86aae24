"""The one-command pipeline (``snaketrack recipe``): stages, manifest, skipping, refusals, Ray.

The ``smoke`` recipe runs every stage of the default one on a few thousand env steps (seconds); its
policy does not track, so these tests check the pipeline, not the policy (docs/policy.md holds the
default recipe's measured figures)."""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from snaketrack.train import recipe_cli, recipe_select, run_folder
from snaketrack.train.pace_table import pace_bar, pace_figures
from snaketrack.train.recipe import run_recipe
from snaketrack.train.recipe_config import RECIPES
from snaketrack.train.recipe_evaluate import bar_on_test_tracks
from snaketrack.train.recipe_select import ranking
from snaketrack.usage import UsageError

STAGES = ["clone", "anchored", "self_demos", "refined", "select", "evaluate"]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("recipe") / "seed_3"
    logs: list[str] = []
    data = run_recipe(RECIPES["smoke"], run_dir, seed=3, say=logs.append)
    return run_dir, data, logs


@pytest.mark.slow
def test_smoke_recipe_runs_every_stage_and_records_it(smoke_run):
    run_dir, data, logs = smoke_run
    smoke = RECIPES["smoke"]
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert list(manifest["stages"]) == STAGES
    assert manifest["seed"] == 3 and manifest["recipe"]["name"] == "smoke"
    # the budget counts demonstrations and PPO, every stage
    assert manifest["env_steps"] == manifest["budget_env_steps"] == smoke.env_steps == 600 + 512 + 300 + 512
    assert [manifest["stages"][s]["env_steps"] for s in STAGES[:4]] == [600, 512, 300, 512]
    assert manifest["scoring_steps"] > 0 and manifest["wall_s"] > 0
    assert (run_dir / "policy.onnx").is_file()
    chosen = manifest["stages"]["select"]["result"]["chosen"]
    selection = json.loads((run_dir / "selection.json").read_text())
    assert (
        selection["chosen"] == chosen
        and len(selection["scores"]) == manifest["stages"]["select"]["result"]["candidates"]
    )
    # the clone is a candidate too, beside every checkpoint of both PPO stages
    scored = [s["policy"] for s in selection["scores"]]
    assert scored[0] == str(run_dir / "clone" / "model.onnx")
    assert sum("/anchored/" in p for p in scored) >= 2 and sum("/refined/" in p for p in scored) >= 2
    summary = manifest["stages"]["evaluate"]["result"]
    assert [(r["seed"], r["pace"]) for r in summary["pace_table"]] == [(1, 0.0), (1, 0.3)]
    assert [(r["track"], r["seed"]) for r in summary["test_tracks"]["runs"]] == [("line", 1)]
    in_view = summary["validation_in_view"]
    assert [r["seed"] for r in in_view["runs"]] == [2001, 2002]
    assert in_view["all_in_view"] == all(r["kept"] and r["time_in_view"] == 1.0 for r in in_view["runs"])
    assert [ln for ln in logs if ln.endswith("starting")] == [f"[{s}] starting" for s in STAGES]


@pytest.mark.slow
def test_the_policy_trains_on_the_robots_head_speed_and_a_changing_pace(smoke_run):
    from snaketrack.onnx_policy import OnnxPolicyController

    run_dir, _, _ = smoke_run
    policy = OnnxPolicyController(run_dir / "policy.onnx")
    assert policy.head_speed_source == "kinematic"
    train = json.loads(policy.metadata["train_config"])
    assert train["pace_segment_s"] == [4.0, 12.0] and train["target_speed"] == [0.0, 0.45]
    assert train["stop_share"] == 0.2
    assert train["freeze_obs_norm"] is True  # a started policy keeps the statistics it was fitted to


@pytest.mark.slow
def test_a_second_run_skips_what_is_done_and_redoes_what_follows_a_missing_output(smoke_run):
    run_dir, first, _ = smoke_run
    logs: list[str] = []
    run_recipe(RECIPES["smoke"], run_dir, seed=3, say=logs.append)
    assert logs == [f"[{s}] done before ({first['stages'][s]['wall_s']:.0f} s), skipped" for s in STAGES]
    (run_dir / "policy.onnx").unlink()
    logs.clear()
    run_recipe(RECIPES["smoke"], run_dir, seed=3, say=logs.append)
    assert [ln for ln in logs if ln.endswith("starting")] == ["[select] starting", "[evaluate] starting"]


@pytest.mark.slow
def test_a_changed_stage_config_reruns_that_stage_and_those_after_it(smoke_run):
    run_dir, _, _ = smoke_run
    smoke = RECIPES["smoke"]
    changed = replace(smoke, select=replace(smoke.select, bar_steps=61))
    logs: list[str] = []
    run_recipe(changed, run_dir, seed=3, say=logs.append)
    assert [ln for ln in logs if "starting" in ln] == [
        "[select] starting (its config changed)",
        "[evaluate] starting",
    ]
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["stages"]["select"]["config"]["select"]["bar_steps"] == 61
    assert manifest["recipe"]["select"]["bar_steps"] == 61
    # back to the recipe: select and evaluate run again, the earlier stages stay
    logs.clear()
    run_recipe(smoke, run_dir, seed=3, say=logs.append)
    assert [ln for ln in logs if "starting" in ln] == [
        "[select] starting (its config changed)",
        "[evaluate] starting",
    ]
    # a manifest from before stages recorded their config: its stages count as made by its recipe
    manifest = json.loads((run_dir / "manifest.json").read_text())
    for rec in manifest["stages"].values():
        del rec["config"]
    (run_dir / "manifest.json").write_text(json.dumps(manifest))
    logs.clear()
    run_recipe(smoke, run_dir, seed=3, say=logs.append)
    assert not [ln for ln in logs if "starting" in ln]


@pytest.mark.slow
def test_a_folder_of_another_seed_or_recipe_is_refused(smoke_run):
    run_dir, _, _ = smoke_run
    with pytest.raises(UsageError, match="another recipe or seed"):
        run_recipe(RECIPES["smoke"], run_dir, seed=4)
    with pytest.raises(UsageError, match="another recipe or seed"):
        run_recipe(RECIPES["default"], run_dir, seed=3)


def test_an_interrupted_ppo_stage_resumes_from_its_last_checkpoint(tmp_path):
    (tmp_path / "checkpoints").mkdir()
    for steps in (256, 1024, 512):
        (tmp_path / "checkpoints" / f"ppo_{steps}_steps.zip").write_bytes(b"")
    (tmp_path / "checkpoints" / "ppo_vecnormalize_1024_steps.pkl").write_bytes(b"")
    assert run_folder.latest_checkpoint(tmp_path) == (tmp_path / "checkpoints" / "ppo_1024_steps.zip", 1024)
    assert run_folder.latest_checkpoint(tmp_path / "none") is None


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["smoke", "--seeds", "1", "1"], "--seeds has repeats: (1, 1)"),
        (["smoke", "--cpus-per-trial", "0"], "--cpus-per-trial must be >= 1, got 0"),
    ],
)
def test_bad_recipe_arguments_exit_2(argv, message, capsys):
    assert recipe_cli.main(argv) == 2
    assert f"snaketrack recipe: error: {message}" in capsys.readouterr().err


def test_an_unknown_recipe_exits_2_naming_the_recipes(capsys):
    assert recipe_cli.main(["fast"]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert "invalid choice 'fast'" in err
    assert all(f"'{name}'" in err for name in ("default", "learned", "smoke", "learned-smoke"))


@pytest.mark.slow
def test_the_default_recipes_settings_reach_every_stage_and_the_exported_file(tmp_path):
    """The ``default`` recipe's task and teacher on the smoke recipe's sizes: the paced teacher's clean labels
    in the demonstrations, the mean action fed back in both PPO stages, a 58-input speed-loop file."""
    from snaketrack.interface import SPEED_LOOP_INTERFACE
    from snaketrack.onnx_policy import OnnxPolicyController

    smoke, default = RECIPES["smoke"], RECIPES["default"]
    task = replace(smoke.task, interface=default.task.interface, command_memory=default.task.command_memory)
    run_dir = tmp_path / "seed_3"
    clone = replace(smoke.clone, teacher_gait=default.clone.teacher_gait,
                    teacher_spatial_freq=default.clone.teacher_spatial_freq)  # fmt: skip
    run_recipe(replace(smoke, task=task, clone=clone), run_dir, seed=3, say=lambda _: None)
    assert default.clone.teacher_gait == "paced" and default.task.command_memory == "mean"
    config = json.loads((run_dir / "clone" / "config.json").read_text())["pretrain"]
    assert config["teacher_spatial_freq"] == default.clone.teacher_spatial_freq
    for stage in ("anchored", "refined"):
        train = json.loads((run_dir / stage / "config.json").read_text())["train"]
        assert train["interface"] == "speed-loop" and train["command_memory"] == "mean"
    with np.load(run_dir / "clone" / "demonstrations.npz") as d:
        obs, labels = d["obs"], d["actions"]
    assert obs.shape[1] == SPEED_LOOP_INTERFACE.obs_size == 58
    memory_slots = SPEED_LOOP_INTERFACE.obs_slice("previous_command")
    # within the first 100-step episode every sample's memory is the previous clean label
    np.testing.assert_allclose(obs[1:100, memory_slots], np.clip(labels[:99], -1.5, 1.5), atol=1e-6)
    policy = OnnxPolicyController(run_dir / "policy.onnx")
    assert policy.interface == SPEED_LOOP_INTERFACE
    assert json.loads(policy.metadata["train_config"])["command_memory"] == "mean"


def test_the_default_recipe_fits_the_3m_step_budget():
    assert sorted(RECIPES) == ["default", "learned", "learned-smoke", "smoke"]
    assert RECIPES["default"].env_steps == 150_000 + 1_000_000 + 100_000 + 500_000 <= 3_000_000
    assert RECIPES["default"].task.head_speed == "kinematic"
    from snaketrack.interface import INTERFACES, SPEED_LOOP_INTERFACE

    d = RECIPES["default"]
    assert INTERFACES[d.task.interface] is SPEED_LOOP_INTERFACE and d.clone.teacher_spatial_freq == 0.55
    assert len(d.select.standing_seeds) == 16
    from snaketrack.train.select_policy import REPORT_SEEDS

    in_view = RECIPES["default"].evaluate.in_view_seeds
    assert len(set(in_view)) == 20 and not set(in_view) & REPORT_SEEDS
    # the selection sees validation tracks only, in the protocols of the reports it is judged by
    select, evaluate = RECIPES["default"].select, RECIPES["default"].evaluate
    validation = set(select.seeds) | set(select.bar_seeds) | set(select.standing_seeds)
    assert not validation & (REPORT_SEEDS | set(evaluate.test_seeds))
    assert select.bar_tracks == evaluate.tracks and select.bar_steps == evaluate.steps
    assert select.steps == evaluate.steps and select.paces == evaluate.paces
    assert RECIPES["default"].task.target_speed == (0.0, 0.45) and RECIPES["default"].task.stop_share > 0


def test_pace_figures_leave_out_the_start_and_the_bars_count_runs():
    distance = np.concatenate([np.full(300, 6.0), np.full(700, 4.1)])
    fig = pace_figures(distance, np.zeros(1000), np.ones(1000, bool), steps=1000)
    assert fig["mean_after_settle_m"] == pytest.approx(4.1) and fig["std_after_settle_m"] == pytest.approx(
        0.0
    )
    assert fig["kept"] and fig["time_in_view"] == 1.0 and fig["ate"] == pytest.approx(0.0)
    lost = pace_figures(distance[:500], np.zeros(500), np.ones(500, bool), steps=1000)
    assert not lost["kept"]
    far = {**fig, "mean_after_settle_m": 4.25}
    assert pace_bar([fig, far]) == {"met": False, "runs_met": 1, "runs": 2}
    assert ranking([fig, far, lost]) == {
        "kept": 2,
        "within_bar": 1,
        "mean_ate_ratio": 0.0,
        "mean_ate": pytest.approx(np.mean([fig["ate"], far["ate"], lost["ate"]])),
    }
    # the bar runs count beside the pace runs; their mean ATE ratio breaks a tie before the pace runs' ATE
    bar = [{"kept": True, "met": True, "ate_ratio": 0.3}, {"kept": True, "met": False, "ate_ratio": 0.5}]
    assert ranking([fig, far], bar) == {
        "kept": 4,
        "within_bar": 2,
        "mean_ate_ratio": pytest.approx(0.4),
        "mean_ate": pytest.approx(np.mean([fig["ate"], far["ate"]])),
    }


def test_candidates_rank_by_runs_kept_then_within_their_bar_then_the_ate_ratio():
    def score(kept, within, ratio, ate):
        return {"kept": kept, "within_bar": within, "mean_ate_ratio": ratio, "mean_ate": ate}

    scores = [score(56, 50, 0.30, 0.004), score(55, 56, 0.20, 0.003), score(56, 52, 0.35, 0.005),
              score(56, 52, 0.33, 0.006)]  # fmt: skip
    assert sorted(range(4), key=lambda i: recipe_select.ranking_key(scores[i])) == [3, 2, 0, 1]


@pytest.mark.parametrize(
    ("run", "met"),
    [
        ((True, 1.0, 4.0, 0.2, 0.39), True),
        ((True, 1.0, 4.14, 0.25, 0.4), True),
        ((False, 1.0, 4.0, 0.2, 0.3), False),
        ((True, 0.99, 4.0, 0.2, 0.3), False),
        ((True, 1.0, 3.84, 0.2, 0.3), False),
        ((True, 1.0, 4.0, 0.26, 0.3), False),
        ((True, 1.0, 4.0, 0.2, 0.41), False),
        ((True, 1.0, 4.0, 0.2, math.nan), False),
    ],
)
def test_issue_15s_bar_on_one_run(run, met):
    assert recipe_select.meets_test_bar(*run) is met


def test_test_track_bar_compares_each_run_with_the_baseline_on_the_same_track_and_seed():
    def run(controller, track, ate, mean=4.0, std=0.2):
        return {"controller": controller, "track": track, "seed": 1, "ate": ate, "target_lost": False,
                "time_in_view": 1.0, "distance": {"mean": mean, "std": std}}  # fmt: skip

    report = {"runs": [run("gait_equation", "line", 0.01), run("onnx:p", "line", 0.004),
                       run("gait_equation", "wave", 0.01), run("onnx:p", "wave", 0.0041)]}  # fmt: skip
    bar = bar_on_test_tracks(report)
    assert [r["met"] for r in bar["runs"]] == [True, False] and not bar["met"]
    assert bar["runs"][1]["ate_ratio"] == pytest.approx(0.41)
    assert math.isnan(bar_on_test_tracks({"runs": [run("onnx:p", "line", 0.004)]})["runs"][0]["ate_ratio"])


@pytest.mark.slow
def test_two_trials_run_locally_through_ray(tmp_path, capsys, monkeypatch):
    pytest.importorskip("ray")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    argv = ["smoke", "--run-dir", str(tmp_path), "--seeds", "1", "2", "--cpus-per-trial", "1"]
    assert recipe_cli.main(argv) == 0
    out = capsys.readouterr().out
    for seed in (1, 2):
        manifest = json.loads((tmp_path / f"seed_{seed}" / "manifest.json").read_text())
        assert manifest["seed"] == seed and list(manifest["stages"]) == STAGES
        assert f"seed {seed}: 1,924 env steps (budget 1,924)" in out
    # each trial resumes from its folder: a second run skips every stage
    assert recipe_cli.main(argv) == 0


def test_candidates_scored_over_two_processes_score_as_in_one(tmp_path):
    """The selection's scoring spread over worker processes gives each file the figures it gets in this
    process, in the candidates' order."""
    from testkit import make_policy_file

    from snaketrack.train.recipe_config import SelectStage
    from snaketrack.train.recipe_select import score_candidates

    files = [make_policy_file(tmp_path / f"p{i}.onnx", seed=i) for i in range(3)]
    cfg = SelectStage(seeds=(2001,), paces=(0.0, 0.3), steps=40, bar_tracks=("line", "zigzag"),
                      bar_seeds=(2001,), bar_steps=40)  # fmt: skip
    baseline = {("line", 2001): 0.01, ("zigzag", 2001): 0.02}
    serial = score_candidates(files, cfg, jobs=1, baseline_ates=baseline)
    spread = score_candidates(files, cfg, jobs=2, baseline_ates=baseline)
    assert [s["policy"] for s in spread] == [str(f) for f in files]
    assert spread == serial
    assert len({s["mean_ate"] for s in serial}) == 3  # three different policies, three different figures
    for s in serial:
        assert [(r["track"], r["seed"]) for r in s["bar_runs"]] == [("line", 2001), ("zigzag", 2001)]
        line, zigzag = s["bar_runs"]
        assert line["ate_ratio"] == pytest.approx(line["ate"] / 0.01)
        assert zigzag["ate_ratio"] == pytest.approx(zigzag["ate"] / 0.02)
        assert s["kept"] == sum(r["kept"] for r in s["runs"] + s["bar_runs"])


def test_the_baselines_ate_on_a_bar_run_is_the_eval_reports(tmp_path):
    """The selection's ratios divide by the baseline's ATE as ``snaketrack eval`` computes it."""
    from snaketrack.metrics import ate
    from snaketrack.train.eval_cli import EvalConfig, make_controller
    from snaketrack.train.evaluation import run_episode
    from snaketrack.train.recipe_config import SelectStage
    from snaketrack.train.recipe_select import baseline_bar_ates

    cfg = SelectStage(bar_tracks=("wave",), bar_seeds=(2001, 2002), bar_steps=50)
    cache = tmp_path / "baseline.json"
    ates = baseline_bar_ates(cfg, jobs=1, cache=cache)
    assert list(ates) == [("wave", 2001), ("wave", 2002)]
    tr = run_episode(make_controller("baseline", None, EvalConfig()), "wave", 2002, "authors", steps=50)
    assert ates[("wave", 2002)] == pytest.approx(ate(tr.distance, tr.bearing), rel=1e-12)
    assert ates[("wave", 2001)] != ates[("wave", 2002)]
    # a second seed reads the cache: a value written there is what it gets back, and a new run is added
    data = json.loads(cache.read_text())
    data["runs"][0]["ate"] = 0.5
    cache.write_text(json.dumps(data))
    more = baseline_bar_ates(replace(cfg, bar_seeds=(2001, 2003)), jobs=1, cache=cache)
    assert more[("wave", 2001)] == 0.5 and ("wave", 2003) in more
    assert len(json.loads(cache.read_text())["runs"]) == 3
    # made with other gains, other steps, or an unreadable file: made again
    data = json.loads(cache.read_text())
    data["made_by"]["params"]["steer_kp"] += 0.1
    cache.write_text(json.dumps(data))
    assert baseline_bar_ates(cfg, jobs=1, cache=cache) == ates
    data["runs"][0]["ate"] = 0.5
    cache.write_text(json.dumps(data))
    assert baseline_bar_ates(replace(cfg, bar_steps=40), jobs=1, cache=cache)[("wave", 2001)] != 0.5
    cache.write_text("{not json")
    assert baseline_bar_ates(cfg, jobs=1, cache=cache) == ates


def test_the_standing_runs_join_the_pace_runs_and_their_bar(tmp_path):
    """``SelectStage.standing_seeds`` adds one run per track with the target standing 4 m ahead, scored as
    the pace table scores it and counted in the candidate's runs within their bar."""
    from testkit import make_policy_file

    from snaketrack.train.pace_table import pace_counts, policy_pace_runs
    from snaketrack.train.recipe_config import SelectStage
    from snaketrack.train.recipe_select import score_candidate

    policy = make_policy_file(tmp_path / "p.onnx", seed=1)
    cfg = SelectStage(seeds=(2001,), paces=(0.3,), steps=40, bar_tracks=("line",), bar_seeds=(2001,),
                      bar_steps=40, standing_seeds=(2005, 2006))  # fmt: skip
    scored = score_candidate(policy, cfg, baseline_ates={("line", 2001): 0.01})
    assert [(r["seed"], r["pace"]) for r in scored["runs"]] == [(2001, 0.3), (2005, 0.0), (2006, 0.0)]
    assert scored["runs"][1:] == policy_pace_runs(policy, (2005, 2006), (0.0,), 40)
    kept, within = pace_counts(scored["runs"])
    assert scored["kept"] == kept + scored["bar_runs"][0]["kept"]
    assert scored["within_bar"] == within + scored["bar_runs"][0]["met"]
    without = score_candidate(policy, replace(cfg, standing_seeds=()), baseline_ates={("line", 2001): 0.01})
    assert without["runs"] == scored["runs"][:1]


def test_the_default_recipe_scores_twenty_standing_tracks():
    """The ``default`` recipe's selection holds a standing target on 20 validation tracks (2001-2020):
    four in the pace runs, sixteen more; the smoke recipe's has none."""
    from snaketrack.train.select_policy import REPORT_SEEDS

    for name, standing in (("default", set(range(2001, 2021))), ("smoke", {2001})):
        cfg = RECIPES[name].select
        assert 0.0 in cfg.paces
        assert set(cfg.seeds) | set(cfg.standing_seeds) == standing
        assert not set(cfg.seeds) & set(cfg.standing_seeds)
        assert not set(cfg.standing_seeds) & (REPORT_SEEDS | set(RECIPES[name].evaluate.test_seeds))


def test_ray_starts_an_instance_of_its_own_unless_told_where(monkeypatch):
    from snaketrack.train.recipe_ray import ray_init_arguments

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    local = ray_init_arguments(None, 2)
    assert local["address"] == "local" and local["num_cpus"] >= 2
    # joining a cluster takes no resource arguments (Ray refuses num_cpus there)
    assert ray_init_arguments("ray://head:10001", 2) == {"address": "ray://head:10001"}
    monkeypatch.setenv("RAY_ADDRESS", "ray-head:6379")
    assert ray_init_arguments(None, 2) == {"address": "ray-head:6379"}


@pytest.mark.slow
def test_the_learned_recipe_trains_from_scratch_through_the_gait_and_records_it(tmp_path):
    """``learned-smoke``: one PPO stage from scratch (no demonstrations, no clone, no start file), its
    checkpoints selected on validation runs, the chosen file evaluated; the file speaks the gait interface
    with the level's integral part."""
    from snaketrack.interface import GAIT_INTERFACE
    from snaketrack.policy_file import load_policy_metadata

    recipe = RECIPES["learned-smoke"]
    run_dir = tmp_path / "seed_1"
    logs: list[str] = []
    run_recipe(recipe, run_dir, seed=1, say=logs.append)
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert list(manifest["stages"]) == ["learned", "select", "evaluate"]
    assert manifest["env_steps"] == manifest["budget_env_steps"] == recipe.env_steps == 512
    config = json.loads((run_dir / "learned" / "config.json").read_text())["train"]
    assert config["interface"] == "gait" and config["bc_demonstrations"] is None
    assert config["missed_share"] == [0.0, 0.3]
    assert config["perception_noise"] is False and config["pace_segment_s"] == [30.0, 60.0]  # the clean row
    assert config["init_policy"] is None and config["init_onnx"] is None and config["resume"] is None
    assert (config["gamma"], config["gae_lambda"], config["freeze_log_std"]) == (0.99, 0.95, True)  # smoke's
    scored = [s["policy"] for s in json.loads((run_dir / "selection.json").read_text())["scores"]]
    assert scored and all("/learned/" in p for p in scored)
    assert load_policy_metadata(run_dir / "policy.onnx")["interface_hash"] == GAIT_INTERFACE.hash
    assert (run_dir / "evaluate" / "report.md").is_file()
    # the full recipe's settings: from scratch, long horizon, learned std
    full = RECIPES["learned"]
    assert full.learned.bc_steps == 0 and full.task.interface == "gait" and full.env_steps == 3_000_000
    assert (full.learned.gamma, full.learned.gae_lambda, full.learned.freeze_log_std) == (0.999, 0.98, False)


def test_a_recipes_missed_share_reaches_the_training_envs_perception_randomization():
    from snaketrack.train.recipe_learn import train_config
    from snaketrack.train.train_config import TrainConfig, env_config

    noisy_task = replace(RECIPES["learned"].task, perception_noise=True, missed_share=(0.0, 0.1))
    recipe = replace(RECIPES["learned"], task=noisy_task)
    narrow = env_config(train_config(recipe, recipe.learned, Path("unused"), seed=1))
    default = env_config(TrainConfig(randomize=True))
    assert narrow.randomization.perception.missed_share == (0.0, 0.1)
    assert default.randomization.perception.missed_share == (0.0, 0.3)
    assert narrow.randomization.perception.blur == default.randomization.perception.blur  # only that term


def test_the_learned_recipe_trains_on_a_clean_row_with_the_physics_randomized():
    from snaketrack.train.perception_noise import NO_PERCEPTION_NOISE
    from snaketrack.train.recipe_learn import train_config
    from snaketrack.train.train_config import TrainConfig, env_config

    recipe = RECIPES["learned"]
    learned = env_config(train_config(recipe, recipe.learned, Path("unused"), seed=1))
    full = env_config(TrainConfig(randomize=True))
    assert learned.randomization.perception == NO_PERCEPTION_NOISE
    assert learned.randomization.perception != full.randomization.perception
    assert learned.randomization.pace_segment_s == (30.0, 60.0)
    pace = {"target_speed": (0.0, 0.45), "pace_segment_s": None, "stop_share": 0.2}
    same_physics = replace(learned.randomization, perception=full.randomization.perception, **pace)
    assert same_physics == replace(full.randomization, **pace)  # masses, friction, servos, sensors: drawn
