"""snaketrack train as a person uses it: Ctrl-C saves, an existing run is refused, bad arguments exit 2,
progress and evaluation figures reach the terminal, the best checkpoint is kept and evaluated."""

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from testkit import default_sigint, make_foreign_onnx

from snaketrack.interface import PAPER_INTERFACE
from snaketrack.train import ppo, train_cli
from snaketrack.train.callbacks import TerminalProgress, figures_score, format_figures, tracking_figures
from snaketrack.train.run_folder import clear_run, holds_run

TINY = ["--n-envs", "1", "--n-steps", "64", "--batch-size", "32", "--n-epochs", "1", "--hidden-sizes", "16", "16",
        "--max-episode-steps", "30", "--eval-every", "128", "--checkpoint-every", "100000",
        "--final-eval-seeds", "2001", "--no-progress-bar"]  # fmt: skip
"""A training small enough for a test: 64-step updates, 30-step episodes, one final validation track."""


def _bad(argv, tmp_path, capsys) -> str:
    """Run `snaketrack train argv` in-process; assert exit 2 without a traceback; return stderr."""
    code = train_cli.main([*argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    return err


@pytest.fixture
def fake_checkpoint(tmp_path):
    """A zip shaped like an SB3 checkpoint with a VecNormalize-like pickle beside it (no training)."""
    import pickle
    from types import SimpleNamespace

    from stable_baselines3.common.running_mean_std import RunningMeanStd

    folder = tmp_path / "ck"
    folder.mkdir()
    with zipfile.ZipFile(folder / "model.zip", "w") as z:
        z.writestr("data", "{}")
        z.writestr("policy.pth", b"")
    with open(folder / "vecnormalize.pkl", "wb") as f:
        pickle.dump(SimpleNamespace(obs_rms=RunningMeanStd(shape=(PAPER_INTERFACE.obs_size,))), f)
    return folder / "model.zip"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--track", "moon"],
            "unknown --track 'moon'; known tracks: circle, line, mixed, random, sharp, tight_wave, wave, zigzag",
        ),
        (["--n-envs", "0"], "--n-envs must be >= 1, got 0"),
        (["--total-steps", "-5"], "--total-steps must be >= 1, got -5"),
        (["--total-steps", "0"], "--total-steps must be >= 1, got 0"),
        (["--pace", "fast"], "unknown --pace 'fast'"),
        (["--resume", "no/such/model.zip"], "--resume 'no/such/model.zip': no such file"),
        (["--init-policy", "no/such/model.zip"], "--init-policy 'no/such/model.zip': no such file"),
        (["--init-onnx", "no/such/policy.onnx"], "--init-onnx 'no/such/policy.onnx': no such file"),
        (["--bc-demonstrations", "no/such.npz"], "--bc-demonstrations 'no/such.npz': no such file"),
        (
            ["--target-speed", "0.4", "0.1"],
            "--target-speed LOW HIGH must satisfy 0 <= LOW <= HIGH (m/s), got 0.4 0.1",
        ),
        (
            ["--pace-segment-s", "0", "5"],
            "--pace-segment-s LOW HIGH must satisfy 0 < LOW <= HIGH (s), got 0.0 5.0",
        ),
        (["--stop-share", "1.5"], "--stop-share must be in [0, 1], got 1.5"),
        (
            ["--no-randomize", "--no-perception-noise"],
            "--no-perception-noise applies only with --randomize (without it the row is clean)",
        ),
        (
            ["--no-perception-noise", "--missed-share", "0", "0.1"],
            "--missed-share is a perception noise; it cannot be set with --no-perception-noise",
        ),
        (
            ["--sde-sample-freq", "-1"],
            "--sde-sample-freq must be >= 0 ticks (0: noise drawn every tick), got -1",
        ),
        (
            ["--missed-share", "0.2", "0.1"],
            "--missed-share LOW HIGH must satisfy 0 <= LOW <= HIGH < 1, got 0.2 0.1",
        ),
        (["--workers", "0"], "--workers must be >= 1, got 0"),
        (
            ["--command-memory", "mean"],
            "--command-memory applies only to an --interface that observes the previous command",
        ),
    ],
)
def test_bad_arguments_exit_2_with_a_message_and_write_nothing(argv, message, tmp_path, capsys):
    run_dir = tmp_path / "run"
    err = _bad([*argv, "--run-dir", str(run_dir)], tmp_path, capsys)
    assert f"snaketrack train: error: {message}" in err
    assert not run_dir.exists()


def test_unknown_option_exits_2(capsys):
    assert train_cli.main(["--frobnicate"]) == 2


def test_corrupt_resume_and_init_policy_files_exit_2(tmp_path, capsys, fake_checkpoint):
    garbage = tmp_path / "garbage.zip"
    garbage.write_bytes(b"PK\x03\x04 this is not a zip archive" * 5)
    run = ["--run-dir", str(tmp_path / "run")]
    for option in ("--resume", "--init-policy"):
        err = _bad([option, str(garbage), *run], tmp_path, capsys)
        assert f"{option} '{garbage}' is not a stable-baselines3 checkpoint (not a zip file)" in err
    not_sb3 = tmp_path / "other.zip"
    with zipfile.ZipFile(not_sb3, "w") as z:
        z.writestr("readme.txt", "hello")
    assert "is not a stable-baselines3 checkpoint (no data, policy.pth)" in _bad(
        ["--resume", str(not_sb3), *run], tmp_path, capsys
    )
    # a checkpoint without its normalization beside it, then with a corrupt one
    lonely = tmp_path / "lonely" / "model.zip"
    lonely.parent.mkdir()
    lonely.write_bytes(fake_checkpoint.read_bytes())
    assert "no observation normalization found beside" in _bad(
        ["--resume", str(lonely), *run], tmp_path, capsys
    )
    (lonely.parent / "vecnormalize.pkl").write_bytes(b"\x80\x04 truncated")
    assert "vecnormalize.pkl is not a readable VecNormalize file" in _bad(
        ["--init-policy", str(lonely), *run], tmp_path, capsys
    )
    assert not (tmp_path / "run").exists()


def test_a_checkpoint_that_passes_the_checks_but_does_not_load_exits_2(tmp_path, capsys, fake_checkpoint):
    err = _bad(
        ["--resume", str(fake_checkpoint), "--run-dir", str(tmp_path / "run"), *TINY], tmp_path, capsys
    )
    assert f"--resume '{fake_checkpoint}' cannot start this run" in err
    assert not holds_run(tmp_path / "run")  # no config.json: the folder can be used again as it is


def test_corrupt_or_foreign_onnx_and_demonstrations_exit_2(tmp_path, capsys):

    run = ["--run-dir", str(tmp_path / "run")]
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"\x08\x07garbage that is not a protobuf" * 10)
    assert "--init-onnx: " in _bad(["--init-onnx", str(corrupt), *run], tmp_path, capsys)
    foreign = make_foreign_onnx(tmp_path / "foreign.onnx")
    assert "lacks snaketrack metadata" in _bad(["--init-onnx", str(foreign), *run], tmp_path, capsys)

    bad_npz = tmp_path / "demos.npz"
    bad_npz.write_bytes(b"not a zip")
    assert f"--bc-demonstrations '{bad_npz}' is not a readable .npz" in _bad(
        ["--bc-demonstrations", str(bad_npz), *run], tmp_path, capsys
    )
    np.savez(tmp_path / "no_actions.npz", obs=np.zeros((5, 49), np.float32))
    assert "lacks the array(s) actions; it needs obs and actions" in _bad(
        ["--bc-demonstrations", str(tmp_path / "no_actions.npz"), *run], tmp_path, capsys
    )
    np.savez(tmp_path / "shape.npz", obs=np.zeros((5, 48), np.float32), actions=np.zeros((5, 8), np.float32))
    assert "expected (N, 49) and (N, 8)" in _bad(
        ["--bc-demonstrations", str(tmp_path / "shape.npz"), *run], tmp_path, capsys
    )
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("option", ["--interface", "--head-speed", "--command-memory"])
def test_a_choice_outside_the_named_ones_exits_2_naming_them(option, tmp_path, capsys):
    run_dir = tmp_path / "run"
    assert train_cli.main([option, "nonsense", "--run-dir", str(run_dir)]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert "invalid choice 'nonsense'" in err and "Expected one of" in err
    assert not run_dir.exists()


def test_plain_train_observes_what_the_robot_measures():
    from snaketrack.train.train_config import TrainConfig, policy_interface

    cfg = TrainConfig()
    assert cfg.head_speed == "kinematic" and cfg.interface == "paper"
    assert policy_interface(cfg).obs_size == 49


def test_files_of_the_other_interface_are_refused_with_the_flag_to_check(tmp_path, capsys, policy_file):
    from testkit import make_policy_file

    from snaketrack.interface import SPEED_LOOP_INTERFACE

    run = ["--run-dir", str(tmp_path / "run")]
    np.savez(tmp_path / "d49.npz", obs=np.zeros((5, 49), np.float32), actions=np.zeros((5, 8), np.float32))
    err = _bad(
        ["--interface", "speed-loop", "--bc-demonstrations", str(tmp_path / "d49.npz"), *run],
        tmp_path,
        capsys,
    )
    assert "expected (N, 58) and (N, 8); is it a run of --interface paper (49 inputs)?" in err
    np.savez(tmp_path / "d58.npz", obs=np.zeros((5, 58), np.float32), actions=np.zeros((5, 8), np.float32))
    err = _bad(["--bc-demonstrations", str(tmp_path / "d58.npz"), *run], tmp_path, capsys)
    assert "expected (N, 49) and (N, 8); is it a run of --interface speed-loop (58 inputs)?" in err
    shipped_kind = make_policy_file(tmp_path / "speed_loop.onnx", SPEED_LOOP_INTERFACE)
    assert "--init-onnx: policy interface mismatch" in _bad(
        ["--init-onnx", str(shipped_kind), *run], tmp_path, capsys
    )
    assert "--init-onnx: policy interface mismatch" in _bad(
        ["--interface", "speed-loop", "--init-onnx", str(policy_file), *run], tmp_path, capsys
    )
    assert not (tmp_path / "run").exists()


def test_two_starting_points_at_once_are_refused(tmp_path, capsys, fake_checkpoint):
    err = _bad(["--resume", str(fake_checkpoint), "--init-policy", str(fake_checkpoint),
                "--run-dir", str(tmp_path / "run")], tmp_path, capsys)  # fmt: skip
    assert "give at most one of --resume, --init-policy" in err


def test_an_existing_run_folder_is_refused_unless_resume_or_overwrite(tmp_path, capsys, fake_checkpoint):
    run_dir = tmp_path / "run"
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "config.json").write_text("{}")
    err = _bad(["--run-dir", str(run_dir)], tmp_path, capsys)
    assert (
        f"{run_dir} already holds a run (config.json); pass --resume CHECKPOINT.zip to continue it, " in err
    )
    assert "--overwrite to replace it" in err
    assert (run_dir / "config.json").read_text() == "{}"
    assert "not both" in _bad(["--run-dir", str(run_dir), "--overwrite", "--resume", str(fake_checkpoint)],
                              tmp_path, capsys)  # fmt: skip
    inside = run_dir / "checkpoints" / "model.zip"
    inside.write_bytes(fake_checkpoint.read_bytes())
    assert "lies in --run-dir, which --overwrite would clear" in _bad(
        ["--run-dir", str(run_dir), "--overwrite", "--init-policy", str(inside)], tmp_path, capsys
    )
    # an empty folder (or one without config.json) is no run: it is used as it is
    assert not holds_run(tmp_path)


def test_clear_run_removes_the_runs_files_and_keeps_the_rest(tmp_path):
    for name in ("config.json", "progress.csv", "log.txt", "model.zip", "vecnormalize.pkl", "train.log",
                 "events.out.tfevents.1.host", "notes.md"):  # fmt: skip
        (tmp_path / name).write_text("x")
    for folder in ("checkpoints", "best"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "model.zip").write_text("x")
    removed = clear_run(tmp_path)
    assert removed == ["config.json", "progress.csv", "log.txt", "model.zip", "vecnormalize.pkl", "train.log",
                       "checkpoints/", "best/", "events.out.tfevents.1.host"]  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.md"]


def test_help_lists_every_option_and_the_exit_codes(capsys):
    assert train_cli.main(["--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    for option in ("--interface", "--head-speed", "--command-memory", "--resume", "--overwrite"):
        assert option in out
    assert "paper" in out and "speed-loop" in out
    assert "Exit codes: 0 trained; 2 bad arguments" in out and "130 stopped by Ctrl-C" in out


def test_tracking_figures_equal_hand_computed_values():
    d = np.array([3.0, 4.0, 5.0, 6.0])
    bearing = np.radians([30.0, -60.0, 0.0, 15.0])
    fig = tracking_figures(d, bearing, np.array([True, True, False, True]))
    assert fig["steps_kept"] == 4
    assert fig["mean_distance_error_m"] == pytest.approx((1 + 0 + 1 + 2) / 4)
    assert fig["time_in_view"] == pytest.approx(0.75)
    # equation 2: mean of |d - 4| / 4 * phi / 60 deg = (0.25 * 0.5 + 0 + 0 + 0.5 * 0.25) / 4
    assert fig["ate"] == pytest.approx(0.0625)
    assert fig["distance_std_m"] == pytest.approx(np.std([3, 4, 5, 6]))
    assert fig["mean_distance_m"] == pytest.approx(4.5)
    assert format_figures(fig, "kept 4/4 steps") == (
        "distance 4.50 +- 1.12 m, |d - 4 m| 1.00 m, in view 75%, ATE 0.0625, kept 4/4 steps"
    )


def test_the_best_evaluation_is_the_one_that_keeps_the_target_nearest_4m_not_the_lowest_ate():
    facing_from_6m = tracking_figures(np.full(100, 6.0), np.zeros(100), np.ones(100, bool))
    following = tracking_figures(np.full(100, 4.3), np.full(100, 0.2), np.ones(100, bool))
    lost_early = tracking_figures(np.full(20, 4.0), np.zeros(20), np.ones(20, bool))
    assert facing_from_6m["ate"] == 0.0 < following["ate"]
    ranked = sorted([facing_from_6m, lost_early, following], key=figures_score, reverse=True)
    assert ranked == [following, facing_from_6m, lost_early]


def test_plain_progress_lines_come_after_the_first_update_and_every_n_steps():
    import io

    out = io.StringIO()
    progress = TerminalProgress(start=0, end=1000, live=False, every=300, stream=out)
    for steps in range(100, 1001, 100):
        progress.update(steps - 50)  # mid-rollout: no line
        progress.update(steps, rollout_end=True)
    progress.line("eval at step 500: ...")
    lines = out.getvalue().splitlines()
    assert [ln.split(", ")[0] for ln in lines] == [
        "steps 100/1,000 (10.0%)", "steps 400/1,000 (40.0%)", "steps 700/1,000 (70.0%)",
        "steps 1,000/1,000 (100.0%)", "eval at step 500: ...",
    ]  # fmt: skip
    assert all(" steps/s, ETA " in ln for ln in lines[:4])


def _train_subprocess(run_dir: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    argv = [sys.executable, "-m", "snaketrack.cli", "train", "--run-dir", str(run_dir), "--total-steps",
            "1000000", *TINY, *extra]  # fmt: skip
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=default_sigint)  # fmt: skip


def _wait_for_line(proc: subprocess.Popen, prefix: str, timeout_s: float) -> list[str]:
    """The stdout lines up to the first that starts with `prefix` (fails after `timeout_s`)."""
    seen: list[str] = []
    found = threading.Event()

    def read():
        for line in proc.stdout:
            seen.append(line.rstrip("\n"))
            if line.startswith(prefix):
                found.set()
                return

    threading.Thread(target=read, daemon=True).start()
    if not found.wait(timeout_s):
        proc.kill()
        pytest.fail(f"no line starting {prefix!r} within {timeout_s} s; stdout so far: {seen}; "
                    f"stderr: {proc.stderr.read()}")  # fmt: skip
    return seen


def _interrupt_after_an_update(proc: subprocess.Popen, at_signal=lambda: None) -> tuple[list[str], object]:
    """Send SIGINT once `proc` has stepped through one update; assert it exits 130 without a traceback.
    Returns its stdout lines and what `at_signal()` gave just before the signal."""
    try:
        before = _wait_for_line(proc, "steps ", timeout_s=300)
        seen = at_signal()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == ppo.INTERRUPTED_EXIT, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    return before + out.splitlines(), seen


@pytest.mark.slow
def test_ctrl_c_saves_a_checkpoint_and_exits_130_then_the_run_resumes(tmp_path, capsys):
    run_dir = tmp_path / "run"
    lines, _ = _interrupt_after_an_update(_train_subprocess(run_dir))
    assert any(ln.startswith("TensorBoard: ") for ln in lines)
    assert any(ln.startswith("eval at step ") and "|d - 4 m|" in ln and "in view" in ln and "ATE" in ln
               for ln in lines)  # fmt: skip
    stopped = [ln for ln in lines if ln.startswith("interrupted at ")]
    assert len(stopped) == 1 and "Go on with: snaketrack train --resume" in stopped[0]
    steps = int(stopped[0].split()[2].replace(",", ""))
    assert steps >= 64
    model_zip = run_dir / "checkpoints" / f"ppo_{steps}_steps.zip"
    assert model_zip.is_file() and (run_dir / "checkpoints" / f"ppo_vecnormalize_{steps}_steps.pkl").is_file()
    config = json.loads((run_dir / "config.json").read_text())
    assert config["train"]["total_steps"] == 1_000_000 and config["interface_hash"] == PAPER_INTERFACE.hash
    assert not (run_dir / "model.zip").exists()  # no final model: the run did not finish
    assert json.loads((run_dir / "train.log").read_text().splitlines()[-1])["interrupted"] is True
    best = json.loads((run_dir / "best" / "best.json").read_text())
    assert best["track_seed"] == 10_001 and best["figures"]["steps_kept"] >= 1

    # the saved checkpoint continues the run in the same folder (refused without --resume, above), and
    # appends to its logs
    first_rows = (run_dir / "progress.csv").read_text().splitlines()
    first_log = (run_dir / "log.txt").read_text()
    assert len(first_rows) >= 2
    assert f"Go on with: snaketrack train --resume {run_dir}" in stopped[0]
    code = train_cli.main(["--resume", str(run_dir), "--total-steps", "128"])  # the run's saved settings
    out = capsys.readouterr().out
    assert code == 0, out
    assert f"training {run_dir}: steps {steps:,} to {steps + 128:,}" in out
    assert f"trained {steps + 128:,} steps" in out
    final = json.loads((run_dir / "best" / "final_eval.json").read_text())
    assert final["seeds"] == [2001] and final["max_steps"] == 30
    assert 0 <= final["mean"]["time_in_view"] <= 1 and math.isfinite(final["mean"]["ate"])
    assert "best checkpoint (" in out and "on validation tracks 2001:" in out
    rows = (run_dir / "progress.csv").read_text().splitlines()
    assert len(rows) > len(first_rows) and rows[1 : len(first_rows)] == [
        r + "," * (rows[0].count(",") - first_rows[0].count(",")) for r in first_rows[1:]
    ]
    assert (run_dir / "log.txt").read_text().startswith(first_log)
    assert not list(run_dir.glob("*.before_resume"))
    assert json.loads((run_dir / "config.json").read_text())["end_steps"] == steps + 128
    # the run is where it aimed: going on needs more steps; other options are refused
    assert train_cli.main(["--resume", str(run_dir)]) == 2
    assert f"the run is done at {steps + 128:,} steps; give --total-steps N" in capsys.readouterr().err
    assert train_cli.main(["--resume", str(run_dir), "--total-steps", "64", "--n-envs", "3"]) == 2
    assert "goes on with the run's saved settings; drop --n-envs" in capsys.readouterr().err
    assert train_cli.main(["--resume", str(tmp_path)]) == 2
    assert "no run there (no config.json)" in capsys.readouterr().err


@pytest.mark.slow
def test_ctrl_c_with_several_envs_per_worker_saves_and_leaves_no_worker_behind(tmp_path):
    """4 envs over 2 worker processes: the workers ignore the Ctrl-C the whole process group gets, the main
    process saves and closes them."""
    run_dir = tmp_path / "run"
    proc = _train_subprocess(run_dir, "--n-envs", "4", "--workers", "2", "--n-steps", "16")
    lines, workers = _interrupt_after_an_update(proc, at_signal=lambda: _descendants(proc.pid))
    assert any("with 4 envs in 2 processes (64 steps per update)" in ln for ln in lines), lines
    stopped = [ln for ln in lines if ln.startswith("interrupted at ")]
    steps = int(stopped[0].split()[2].replace(",", ""))
    assert (run_dir / "checkpoints" / f"ppo_{steps}_steps.zip").is_file()
    assert len(workers) >= 3  # the forkserver and the two workers it started
    deadline = time.monotonic() + 30  # generous: only the orphans' reaping is waited for
    while (alive := [p for p in workers if _running(p)]) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert alive == [], f"processes left running after the trainer exited: {alive}"


def _descendants(pid: int) -> list[int]:
    """Every process below `pid` (children, their children, ...)."""
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    children = [int(c) for c in out]
    return children + [d for c in children for d in _descendants(c)]


def _running(pid: int) -> bool:
    """`pid` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
def test_overwrite_replaces_the_previous_run(tmp_path, capsys):
    run_dir = tmp_path / "run"
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "config.json").write_text("{}")
    (run_dir / "checkpoints" / "ppo_999_steps.zip").write_text("old")
    (run_dir / "notes.md").write_text("mine")
    code = train_cli.main(["--run-dir", str(run_dir), "--overwrite", "--total-steps", "64", *TINY])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "--overwrite: removed the previous run's config.json, checkpoints/" in out
    assert not (run_dir / "checkpoints" / "ppo_999_steps.zip").exists()
    assert (run_dir / "notes.md").read_text() == "mine"
    assert json.loads((run_dir / "config.json").read_text())["train"]["overwrite"] is True
    for name in (
        "model.zip",
        "vecnormalize.pkl",
        "best/model.zip",
        "best/vecnormalize.pkl",
        "best/final_eval.json",
    ):
        assert (run_dir / name).is_file(), name


def test_tensorboard_is_on_when_installed_and_says_so_when_not(tmp_path, monkeypatch):
    import types

    lines = []
    monkeypatch.setitem(sys.modules, "tensorboard", None)  # import fails as if not installed
    assert ppo._logger_formats(tmp_path, lines.append) == ["csv", "log"]
    monkeypatch.setitem(sys.modules, "tensorboard", types.ModuleType("tensorboard"))
    assert ppo._logger_formats(tmp_path, lines.append) == ["csv", "log", "tensorboard"]
    assert lines == [
        "TensorBoard: off (the tensorboard package is not installed; `pip install tensorboard` turns it on)",
        f"TensorBoard: on (`tensorboard --logdir {tmp_path}`)",
    ]


def test_a_resumed_run_appends_to_the_logs_it_finds(tmp_path):
    from snaketrack.train.run_folder import append_held_logs, hold_logs_for_resume

    (tmp_path / "progress.csv").write_text("time/total_timesteps,train/loss\n64,0.5\n128,0.4\n")
    (tmp_path / "log.txt").write_text("first session\n")
    held = hold_logs_for_resume(tmp_path)
    assert sorted(p.name for p in held) == ["log.txt.before_resume", "progress.csv.before_resume"]
    assert not (tmp_path / "progress.csv").exists()
    # the resumed session's logger writes its own files, with a column the first lacked
    (tmp_path / "progress.csv").write_text("time/total_timesteps,train/loss,train/kl\n192,0.3,0.01\n")
    (tmp_path / "log.txt").write_text("second session\n")
    append_held_logs(tmp_path)
    assert (tmp_path / "log.txt").read_text() == "first session\nsecond session\n"
    assert (tmp_path / "progress.csv").read_text().splitlines() == [
        "time/total_timesteps,train/loss,train/kl", "64,0.5,", "128,0.4,", "192,0.3,0.01",
    ]  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.txt", "progress.csv"]
