"""select_policy ranks ONNX policies on the validation tracks and copies the best."""

import json

from testkit import make_policy_file

from snaketrack.deploy.deploy_cli import DEFAULT_POLICY
from snaketrack.train import select_policy


def test_the_shipped_policy_ranks_above_random_weights_and_is_copied(tmp_path, capsys):
    random_weights = make_policy_file(tmp_path / "random.onnx", seed=3)
    out, report = tmp_path / "best.onnx", tmp_path / "selection.json"
    argv = [
        str(random_weights),
        str(DEFAULT_POLICY),
        "--steps",
        "300",
        "--copy-to",
        str(out),
        "--report",
        str(report),
    ]
    assert select_policy.main(argv) == 0
    ranking = json.loads(report.read_text())["ranking"]
    assert ranking[0]["policy"] == str(DEFAULT_POLICY) and ranking[0]["kept"] == 8
    assert ranking[0]["ate"] < ranking[1]["ate"] or ranking[1]["kept"] < 8
    assert out.read_bytes() == DEFAULT_POLICY.read_bytes()


def test_a_missing_policy_file_exits_2(tmp_path):
    assert select_policy.main([str(tmp_path / "nope.onnx")]) == 2


def test_the_baseline_is_scored_for_reference_and_never_chosen(tmp_path):
    report = tmp_path / "selection.json"
    assert (
        select_policy.main(
            [str(DEFAULT_POLICY), "--steps", "200", "--with-baseline", "--report", str(report)]
        )
        == 0
    )
    data = json.loads(report.read_text())
    assert [r["policy"] for r in data["ranking"]] == [str(DEFAULT_POLICY)]
    (baseline,) = data["reference"]
    assert baseline["policy"] == "baseline" and baseline["runs"] == 8 and baseline["kept"] == 8
    assert 0 < baseline["ate"] < 0.2


def test_validation_seeds_are_settable_and_the_reports_are_refused(tmp_path, capsys):
    report = tmp_path / "selection.json"
    assert (
        select_policy.main(
            [str(DEFAULT_POLICY), "--steps", "400", "--seeds", "2005", "--report", str(report)]
        )
        == 0
    )
    data = json.loads(report.read_text())
    (row,) = data["ranking"]
    assert data["validation_seeds"] == [2005] and row["runs"] == 2
    # The distance bias: 100 settled steps of the run without randomization (3.5-4.5 m for this policy).
    assert data["max_distance_bias_m"] == select_policy.MAX_DISTANCE_BIAS_M
    assert abs(row["distance_bias_m"]) < 0.5
    assert select_policy.main([str(DEFAULT_POLICY), "--seeds", "2005", "1003"]) == 2
    assert "seeds [1003] are the evaluation report's" in capsys.readouterr().out


def _row(name: str, ate: float, bias: float, kept: int = 8) -> dict:
    return {"policy": name, "ate": ate, "kept": kept, "runs": 8, "distance_bias_m": bias}


def test_rank_puts_lost_runs_last_and_a_distance_bias_after_every_unbiased_policy():
    rows = [
        _row("biased_best_ate", 0.0102, +0.110),
        _row("lost", 0.0050, 0.0, kept=7),
        _row("unbiased", 0.0106, +0.030),
        _row("unbiased_worse", 0.0121, -0.020),
        _row("biased_back", 0.0110, -0.080),
    ]
    order = [r["policy"] for r in select_policy.rank(rows)]
    assert order == ["unbiased", "unbiased_worse", "biased_best_ate", "biased_back", "lost"]
    # A wider bound ranks on the ATE alone (lost runs still last).
    order = [r["policy"] for r in select_policy.rank(rows, max_distance_bias_m=0.2)]
    assert order == ["biased_best_ate", "unbiased", "biased_back", "unbiased_worse", "lost"]


def test_bar_rule_counts_runs_within_the_bar_on_mixed_tracks(tmp_path):
    random_weights = make_policy_file(tmp_path / "random.onnx", seed=3)
    report = tmp_path / "bar.json"
    argv = [str(random_weights), str(DEFAULT_POLICY), "--rule", "bar", "--track", "mixed",
            "--steps", "400", "--seeds", "2001", "2002", "--report", str(report)]  # fmt: skip
    assert select_policy.main(argv) == 0
    data = json.loads(report.read_text())
    assert data["rule"] == "bar" and data["track"] == "mixed"
    best = data["ranking"][0]
    assert best["policy"] == str(DEFAULT_POLICY) and best["kept"] == 2
    for row in data["ranking"]:
        runs = row["per_run"]
        assert [r["seed"] for r in runs] == [2001, 2002]
        within = sum(
            r["kept"]
            and abs(r["mean_m"] - 4.0) <= select_policy.BAR_MEAN_TOLERANCE_M
            and r["std_m"] <= select_policy.BAR_MAX_STD_M
            for r in runs
        )
        assert row["within_bar"] == within
        assert row["worst_std_m"] == max(r["std_m"] for r in runs)


def test_rank_by_bar_puts_lost_runs_last_then_most_within_then_ate():
    def row(name, within, ate, kept=4):
        return {"policy": name, "within_bar": within, "ate": ate, "kept": kept, "runs": 4}

    rows = [
        row("lost", 4, 0.001, kept=3),
        row("two", 2, 0.002),
        row("four_worse", 4, 0.009),
        row("four", 4, 0.005),
    ]
    assert [r["policy"] for r in select_policy.rank_by_bar(rows)] == ["four", "four_worse", "two", "lost"]


def test_bar_rule_with_paces_adds_the_pace_runs_and_counts_them_in_the_ranking(tmp_path):
    from snaketrack.train.pace_table import within_pace_bar

    random_weights = make_policy_file(tmp_path / "random.onnx", seed=3)
    report = tmp_path / "bar.json"
    argv = [str(random_weights), str(DEFAULT_POLICY), "--rule", "bar", "--track", "mixed", "--steps", "300",
            "--seeds", "2001", "--paces", "0", "0.3", "--pace-seeds", "2002", "--pace-steps", "400",
            "--report", str(report)]  # fmt: skip
    assert select_policy.main(argv) == 0
    data = json.loads(report.read_text())
    assert data["paces"] == [0.0, 0.3] and data["pace_seeds"] == [2002] and data["pace_steps"] == 400
    best = data["ranking"][0]
    assert best["policy"] == str(DEFAULT_POLICY) and best["pace_kept"] == 2
    for row in data["ranking"]:
        runs = row["per_pace_run"]
        assert [(r["seed"], r["pace"]) for r in runs] == [(2002, 0.0), (2002, 0.3)]
        assert row["pace_runs"] == 2 and row["pace_within"] == sum(within_pace_bar(r) for r in runs)


def test_pace_seeds_of_the_reports_are_refused(tmp_path, capsys):
    argv = [str(DEFAULT_POLICY), "--rule", "bar", "--paces", "0.3", "--pace-seeds", "1", "2001"]
    assert select_policy.main(argv) == 2
    assert "--pace-seeds [1]" in capsys.readouterr().out


def test_rank_by_bar_counts_pace_runs_within_their_bar_and_puts_a_lost_pace_run_last():
    def row(name, within, pace_within, ate, pace_kept=2):
        return {"policy": name, "within_bar": within, "ate": ate, "kept": 2, "runs": 2,
                "pace_within": pace_within, "pace_kept": pace_kept, "pace_runs": 2}  # fmt: skip

    rows = [
        row("lost_pace", 2, 2, 0.001, pace_kept=1),
        row("bar_only", 2, 0, 0.001),
        row("both", 1, 2, 0.004),
    ]
    assert [r["policy"] for r in select_policy.rank_by_bar(rows)] == ["both", "bar_only", "lost_pace"]
