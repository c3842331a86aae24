"""snaketrack eval: the report files exist and parse; bad arguments exit 2 with a clear message."""

import json
import sys

import numpy as np
import pytest

from snaketrack.train import eval_cli


def test_short_run_writes_a_report_that_parses(tmp_path, capsys):
    out = tmp_path / "rep"
    argv = [
        "--tracks",
        "line",
        "--steps",
        "200",
        "--out",
        str(out),
        "--baseline-camera",
        "raycast",
        "--no-progress",
    ]
    assert eval_cli.main(argv) == 0
    doc = json.loads((out / "report.json").read_text())
    assert [(r["track"], r["pace"], r["steps"]) for r in doc["runs"]] == [
        ("line", "authors", 200),
        ("line", "constant", 200),
    ]
    for r in doc["runs"]:
        assert r["controller"] == "gait_equation" and not r["target_lost"]
        assert 0.0 <= r["ate"] < 1.0 and set(r["distance"]) == {"mean", "std", "min", "max"}
    assert set(doc["protocols"]) == {"authors", "constant"}
    assert doc["paper"]["table2_rl"]["line"]["mean"] == 3.99
    for fig in doc["figures"]:
        assert (out / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(doc["figures"]) == 6
    md = (out / "report.md").read_text()
    assert "snaketrack eval --tracks line" in md and "| line |" in md and "3.99/0.18/3.60/4.49" in md
    assert "Table 2 layout" in (out / "report.txt").read_text()
    assert "ATE gait_equation" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--tracks", "moon"],
            "unknown track(s) 'moon'; known tracks: circle, line, mixed, random, sharp, tight_wave, wave, zigzag",
        ),
        (["--policy", "no/such/policy.onnx"], "policy file 'no/such/policy.onnx' not found"),
        (["--controllers", "no/such.onnx"], "policy file 'no/such.onnx' not found"),
        (["--controllers", "ppo"], "unknown controller 'ppo'"),
        (["--controllers"], "no controller to run"),
        (["--steps", "0"], "--steps must be >= 1"),
        (["--jobs", "0"], "--jobs must be >= 1, got 0"),
        (["--pace-table", "0.3", "-0.1"], "--pace-table speeds must be within 0-1 m/s, got [-0.1]"),
        (["--pace-table", "nan"], "--pace-table speeds must be within 0-1 m/s, got [nan]"),
        (["--tracks"], "give at least one seed, protocol and track (or --pace-table speeds)"),
    ],
)
def test_bad_arguments_exit_2_with_a_clear_error(argv, message, tmp_path, capsys):
    sys.modules.pop("snaketrack.onnx_policy", None)
    assert eval_cli.main([*argv, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err
    assert "snaketrack.onnx_policy" not in sys.modules
    assert not any(tmp_path.iterdir())


def test_unknown_option_or_protocol_exits_2(capsys):
    assert eval_cli.main(["--protocols", "fast"]) == 2
    assert eval_cli.main(["--frobnicate"]) == 2


def _zero_policy(path):
    """A valid exported-policy file whose actions are all 0 rad: obs (batch, 49) @ zeros (49, 8)."""
    import numpy as np
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    from snaketrack.interface import PAPER_INTERFACE as I
    from snaketrack.policy_file import attach_metadata, policy_metadata

    w = numpy_helper.from_array(np.zeros((I.obs_size, I.num_joints), np.float32), "w")
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["obs", "w"], ["actions"])],
        "policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", I.obs_size])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["batch", I.num_joints])],
        [w],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    attach_metadata(model, policy_metadata(I))
    onnx.save(model, str(path))
    return path


def test_an_onnx_policy_runs_beside_the_baseline_on_the_row_camera(tmp_path):
    policy = _zero_policy(tmp_path / "still.onnx")
    out = tmp_path / "rep"
    argv = ["--policy", str(policy), "--tracks", "line", "--steps", "60", "--protocols", "authors"]
    argv += ["--baseline-camera", "raycast", "--out", str(out), "--no-progress"]
    assert eval_cli.main(argv) == 0
    runs = json.loads((out / "report.json").read_text())["runs"]
    assert [(r["controller"], r["camera"], r["steps"]) for r in runs] == [
        ("gait_equation", "raycast", 60),
        ("policy:still", "raycast", 60),
    ]
    assert "ATE policy:still" in (out / "report.md").read_text()


def test_runs_spread_over_two_processes_give_the_same_report(tmp_path, policy_file):
    """--jobs 2: the same runs in the same order with the same figures as one process (each run is
    deterministic); the baseline's rendered camera works in a worker process."""
    argv = ["--controllers", "baseline", "--policy", str(policy_file), "--tracks", "line", "wave", "--steps", "40",
            "--protocols", "authors", "--no-progress"]  # fmt: skip
    reports = {}
    for jobs in ("1", "2"):
        assert eval_cli.main([*argv, "--jobs", jobs, "--out", str(tmp_path / jobs)]) == 0
        reports[jobs] = json.loads((tmp_path / jobs / "report.json").read_text())["runs"]
    assert [(r["controller"], r["track"], r["camera"]) for r in reports["2"]] == [
        ("gait_equation", "line", "render"), ("gait_equation", "wave", "render"),
        ("policy:policy", "line", "raycast"), ("policy:policy", "wave", "raycast"),
    ]  # fmt: skip
    assert reports["2"] == reports["1"]


def test_randomized_tracks_report_the_share_kept_to_the_end(tmp_path, capsys):
    import json

    argv = ["--controllers", "baseline", "--baseline-camera", "raycast", "--tracks", "line", "--steps", "60",
            "--protocols", "authors", "--randomized-tracks", "2", "--no-progress", "--out", str(tmp_path)]  # fmt: skip
    assert eval_cli.main(argv) == 0
    result = json.loads((tmp_path / "robustness.json").read_text())
    assert result["seeds"] == [1001, 1002] and result["steps"] == 60
    baseline = result["controllers"]["gait_equation"]
    assert baseline["runs"] == 2 and 0.0 <= baseline["share_kept_to_end"] <= 1.0
    assert baseline["share_kept_to_end"] == baseline["kept"] / 2
    assert 0.0 <= baseline["share_near_d_t_mean"] <= 1.0 and 0.0 <= baseline["time_in_view_mean"] <= 1.0
    assert baseline["mean_abs_distance_error_m_mean"] >= 0.0 and 0 <= baseline["not_tracking"] <= 2
    md = (tmp_path / "robustness.md").read_text()
    assert (
        "kept to the end" in md
        and "| mean \\|d - 4 m\\| (m) | within 3.5-4.5 m | in view | runs not tracking |" in md
    )


def _with_metadata(path, **changes):
    """Rewrite some of an ONNX file's snaketrack metadata in place."""
    import onnx

    from snaketrack.policy_file import attach_metadata

    model = onnx.load(str(path))
    attach_metadata(model, changes)
    onnx.save(model, str(path))
    return path


def test_policy_default_is_the_shipped_policy_and_baseline_is_named_once(tmp_path, monkeypatch):
    shipped = _zero_policy(tmp_path / "default.onnx")
    monkeypatch.setattr(eval_cli, "SHIPPED_POLICY", shipped)
    out = tmp_path / "rep"
    argv = ["--policy", "default", "baseline", "--tracks", "line", "--steps", "60", "--protocols", "authors",
            "--baseline-camera", "raycast", "--out", str(out), "--no-progress"]  # fmt: skip
    assert eval_cli.main(argv) == 0
    runs = json.loads((out / "report.json").read_text())["runs"]
    assert [r["controller"] for r in runs] == ["gait_equation", "policy:default"]
    cfg = eval_cli.EvalConfig(controllers=("default",), policy=())
    assert eval_cli.check_config(cfg) == [("policy:default", shipped)]


def test_a_missing_shipped_policy_says_how_to_make_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(eval_cli, "SHIPPED_POLICY", tmp_path / "policies" / "default.onnx")
    assert eval_cli.main(["--policy", "default", "--out", str(tmp_path / "rep")]) == 2
    assert "not found; `make policy` makes it" in capsys.readouterr().err
    assert not (tmp_path / "rep").exists()


def test_corrupt_or_mismatched_onnx_and_an_unwritable_out_exit_2_before_any_run(tmp_path, capsys):
    from testkit import make_policy_file

    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"\x08\x07garbage that is not a protobuf" * 10)
    other = _with_metadata(_zero_policy(tmp_path / "other.onnx"), interface_hash="0000000000000000")
    narrow = make_policy_file(tmp_path / "narrow.onnx", n_obs=48)  # metadata says 49 observations, graph 48
    cases = [
        (corrupt, "cannot run policy:corrupt"),
        (corrupt, "is not a readable ONNX file"),
        (other, "policy interface mismatch (file hash 0000000000000000"),
        (narrow, "cannot run policy:narrow"),
    ]
    for path, message in cases:
        out = tmp_path / "rep"
        assert (
            eval_cli.main(["--controllers", "--policy", str(path), "--out", str(out), "--no-progress"]) == 2
        )
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
        assert not out.exists()
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    assert eval_cli.main(["--out", str(a_file / "rep"), "--no-progress"]) == 2
    assert f"cannot write the report to --out '{a_file / 'rep'}'" in capsys.readouterr().err


def test_pace_table_alone_runs_each_controller_at_each_pace_and_writes_its_bar(tmp_path, capsys):
    from snaketrack.train.pace_table import within_pace_bar

    out = tmp_path / "rep"
    argv = ["--controllers", "baseline", "--tracks", "--seeds", "2001", "2002", "--steps", "400",
            "--pace-table", "0", "0.3", "--baseline-camera", "raycast", "--out", str(out), "--no-progress"]  # fmt: skip
    assert eval_cli.main(argv) == 0
    doc = json.loads((out / "pace_table.json").read_text())
    rows = doc["runs"]["gait_equation"]
    assert [(r["seed"], r["pace"]) for r in rows] == [(2001, 0.0), (2001, 0.3), (2002, 0.0), (2002, 0.3)]
    assert all(r["kept"] and 2.0 < r["mean_after_settle_m"] < 6.0 for r in rows)
    assert doc["bar"]["gait_equation"]["runs_met"] == sum(within_pace_bar(r) for r in rows)
    assert not (out / "report.json").exists()  # no test-track runs asked for
    md = (out / "pace_table.md").read_text()
    assert "| controller | seed | 0 m/s | 0.3 m/s | within the bar |" in md
    first = rows[0]
    assert (
        f"| gait_equation | 2001 | {first['mean_after_settle_m']:.2f} / {first['std_after_settle_m']:.2f}"
        in md
    )
    assert "pace_table.md, pace_table.json" in capsys.readouterr().out


def test_the_comparison_gives_each_controller_its_ratio_and_a_policy_the_share_it_learned():
    from snaketrack.train.report import controller_comparison

    def run(controller, track, ate, made_by=None):
        return {"controller": controller, "track": track, "seed": 1, "pace": "authors", "ate": ate,
                **({"made_by": made_by} if made_by else {})}  # fmt: skip

    summaries = [
        run("gait_equation", "line", 0.010), run("gait_equation", "wave", 0.020),
        run("paced_gait", "line", 0.003), run("paced_gait", "wave", 0.006),
        run("policy:a", "line", 0.002, "clone"), run("policy:a", "wave", 0.004, "clone"),
        run("policy:b", "line", 0.004, "clone"), run("policy:b", "wave", 0.010, "clone"),
        run("policy:c", "line", 0.005, "learned"), run("policy:c", "wave", 0.010, "learned"),
        run("random", "line", 0.100), run("random", "wave", 0.300),
    ]  # fmt: skip
    rows = {r["controller"]: r for r in controller_comparison(summaries)}
    assert set(rows) == {"paced_gait", "policy:a", "policy:b", "policy:c", "random"}
    made_by = [rows[c]["made_by"] for c in sorted(rows)]
    assert made_by == ["hand-made", "clone", "clone", "learned", "random actions"]
    assert rows["random"]["mean_ratio"] == pytest.approx(12.5) and "learning_share" not in rows["random"]
    # c, learned from scratch: all of its gain (ratio 0.5) is learned, though the paced controller does better
    assert rows["policy:c"]["learning_share"] == 1.0
    assert rows["policy:c"]["beyond_paced"] == pytest.approx((0.3 - 0.5) / 0.5)
    assert (
        rows["paced_gait"]["mean_ratio"] == pytest.approx(0.3) and "learning_share" not in rows["paced_gait"]
    )
    # a: ratio 0.2; of its 0.8 gain over the baseline, 0.1 is beyond the paced controller's 0.3
    assert rows["policy:a"]["mean_ratio"] == pytest.approx(0.2)
    assert rows["policy:a"]["learning_share"] == pytest.approx(0.1 / 0.8)
    assert rows["policy:a"]["runs_at_most_0.4x"] == 2
    # b: ratios 0.4 and 0.5, worse than the paced controller: learning brings nothing
    assert rows["policy:b"]["learning_share"] == pytest.approx((0.3 - 0.45) / 0.55)
    assert rows["policy:b"]["runs_at_most_0.4x"] == 1
    assert rows["policy:b"]["beyond_paced"] == rows["policy:b"]["learning_share"]
    assert controller_comparison([r for r in summaries if r["controller"] != "gait_equation"]) == []


def test_a_policy_file_says_how_it_was_made():
    import json

    from snaketrack.policy_file import SHIPPED_POLICY, load_policy_metadata, policy_origin

    def meta(**train):
        return {"train_config": json.dumps(train)}

    assert policy_origin(load_policy_metadata(SHIPPED_POLICY)) == "clone"  # the behaviour clone
    assert policy_origin(meta(bc_demonstrations="d.npz")) == "clone"
    assert policy_origin(meta(init_onnx="a.onnx")) == policy_origin(meta(init_policy="m.zip")) == "warm start"
    assert policy_origin(meta(resume="runs/x/checkpoints/ppo_1_steps.zip")) == "learned"  # its own weights
    assert policy_origin(meta()) == policy_origin({"train_config": "not json"}) == "learned"


def test_the_random_policy_is_seeded_and_spans_the_action_range():
    from snaketrack.controller import RandomController
    from snaketrack.interface import PAPER_INTERFACE

    a, b = RandomController(seed=3), RandomController(seed=3)
    first = np.stack([a.act(None) for _ in range(200)])
    np.testing.assert_array_equal(first, np.stack([b.act(None) for _ in range(200)]))
    a.reset()
    np.testing.assert_array_equal(a.act(None), first[0])
    assert np.abs(first).max() <= PAPER_INTERFACE.joint_limit_rad + 1e-12
    assert np.abs(first).max() > 0.9 * PAPER_INTERFACE.joint_limit_rad
    assert not np.allclose(first, np.stack([RandomController(seed=4).act(None) for _ in range(200)]))
