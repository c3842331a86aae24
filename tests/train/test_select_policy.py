"""select_policy ranks ONNX policies on the validation tracks and copies the best."""

import importlib.util
import json
from pathlib import Path

from snaketrack.deploy.deploy_cli import DEFAULT_POLICY
from snaketrack.train import select_policy

_spec = importlib.util.spec_from_file_location(
    "deploy_fixtures", Path(__file__).parents[1] / "deploy" / "conftest.py"
)
_fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_fixtures)


def test_the_shipped_policy_ranks_above_random_weights_and_is_copied(tmp_path, capsys):
    random_weights = _fixtures.make_policy_file(tmp_path / "random.onnx", seed=3)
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
            [str(DEFAULT_POLICY), "--steps", "100", "--seeds", "2005", "--report", str(report)]
        )
        == 0
    )
    data = json.loads(report.read_text())
    assert data["validation_seeds"] == [2005] and data["ranking"][0]["runs"] == 2
    assert select_policy.main([str(DEFAULT_POLICY), "--seeds", "2005", "1003"]) == 2
    assert "seeds [1003] are the evaluation report's" in capsys.readouterr().out
