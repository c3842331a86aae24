"""Benchmark of the deploy loop's per-tick compute (camera wait excluded), split into preprocessing,
inference, bus exchange and logging; onnxruntime against torch inference of the same policy; the
achievable rate; the recorder's hand-off to its writer thread. The wall-clock goals live here, not in the
tests (a loaded CI machine): compute p99 2 ms (lockstep), logging hand-off p50 under 0.3 ms in the loop,
and the recorder's hand-off median under 2 ms with its writer far behind. Runs the simulated robot in
lockstep behind the virtual CAN bus with a random-weight policy of the exported shape (2 x 64 tanh MLP,
clipping and scaling inside the graph), rate-limited to 5 rad/s: at the default 10 rad/s its jumps between
the joint limits drive the simulated servos past the safety layer's 20 rad/s (a JointOverspeed stop).

    .venv/bin/python bench/bench_deploy.py [--ticks 400] [--realtime]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from snaketrack.interface import PAPER_INTERFACE as PI
from snaketrack.policy_file import attach_metadata, policy_metadata


def make_policy(path: Path, hidden: int = 64, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    w = [
        rng.normal(0, 0.3, s).astype(np.float32)
        for s in ((PI.obs_size, hidden), (hidden, hidden), (hidden, PI.num_joints))
    ]
    inits = [numpy_helper.from_array(a, f"w{i}") for i, a in enumerate(w)]
    inits += [
        numpy_helper.from_array(np.array(v, np.float32), n)
        for n, v in (("lo", PI.action_low), ("hi", PI.action_high), ("s", PI.action_scale))
    ]
    nodes = [helper.make_node("MatMul", ["obs", "w0"], ["a0"]), helper.make_node("Tanh", ["a0"], ["h0"]),
             helper.make_node("MatMul", ["h0", "w1"], ["a1"]), helper.make_node("Tanh", ["a1"], ["h1"]),
             helper.make_node("MatMul", ["h1", "w2"], ["raw"]), helper.make_node("Clip", ["raw", "lo", "hi"], ["c"]),
             helper.make_node("Mul", ["c", "s"], ["actions"])]  # fmt: skip
    graph = helper.make_graph(nodes, "policy", [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", PI.obs_size])],
                              [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["batch", PI.num_joints])], inits)  # fmt: skip
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    attach_metadata(model, policy_metadata())
    onnx.save(model, str(path))
    return w


def inference_compare(path: Path, weights: list[np.ndarray], n: int = 2000) -> dict[str, np.ndarray]:
    import torch

    from snaketrack.onnx_policy import OnnxPolicyController

    torch.set_num_threads(1)
    sess = OnnxPolicyController(path).session
    net = torch.nn.Sequential(torch.nn.Linear(PI.obs_size, 64, bias=False), torch.nn.Tanh(), torch.nn.Linear(64, 64, bias=False),
                              torch.nn.Tanh(), torch.nn.Linear(64, PI.num_joints, bias=False))  # fmt: skip
    with torch.no_grad():
        for layer, w in zip([net[0], net[2], net[4]], weights, strict=True):
            layer.weight.copy_(torch.from_numpy(w.T))
    obs = np.random.default_rng(1).random((1, PI.obs_size), dtype=np.float32)
    out = {"onnxruntime": [], "torch": []}
    with torch.inference_mode():
        ref = torch.clamp(net(torch.from_numpy(obs)), PI.action_low, PI.action_high) * PI.action_scale
        assert np.allclose(sess.run(["actions"], {"obs": obs})[0], ref.numpy(), atol=1e-5)
        for _ in range(n):
            t = time.perf_counter()
            sess.run(["actions"], {"obs": obs})
            out["onnxruntime"].append(time.perf_counter() - t)
            t = time.perf_counter()
            torch.clamp(net(torch.from_numpy(obs)), PI.action_low, PI.action_high) * PI.action_scale
            out["torch"].append(time.perf_counter() - t)
    return {k: np.array(v) * 1e3 for k, v in out.items()}


def handoff(n: int = 300) -> np.ndarray:
    """Seconds each ``Recorder.log_tick`` call takes while the writer thread is held back (it must not wait
    for the writer): the hand-off the loop pays per tick."""
    import threading

    from snaketrack.deploy.recording import Recorder

    with tempfile.TemporaryDirectory() as tmp:
        rec = Recorder(Path(tmp) / "handoff.rrd", {"what": "bench"}, simulated=False, drain_timeout_s=60)
        release = threading.Event()
        write_tick = rec._write_tick
        rec._write_tick = lambda *a: (release.wait(60), write_tick(*a))
        frame = np.full((400, 640, 3), 40, np.uint8)
        out = []
        for k in range(n):
            t = time.perf_counter()
            rec.log_tick(
                k, 0.05 * k, {"/policy/action": np.zeros(8), "/loop/phase": 1.0}, frame, np.zeros(32)
            )
            out.append(time.perf_counter() - t)
        release.set()
        rec.close({})
    return np.array(out)


PARTS = ("preprocess", "inference", "bus", "log", "compute", "reply_wait", "tick", "gc")


def parts(cols: dict[str, np.ndarray]) -> dict[str, tuple[float, float]]:
    """(p50, p99) (ms) of each part of the run-phase ticks of a recording's columns."""
    run = (cols["/loop/phase"][:, 0] == 1) & (cols["tick"] >= 0)
    return {p: tuple(np.percentile(cols[f"/loop/{p}_ms"][run, 0], [50, 99])) for p in PARTS}


def run_loop(policy: Path, ticks: int, realtime: bool, record: Path | None) -> dict:
    """One deploy run on the simulated robot; its summary (compute_ms_*: frame to CAN frames out)."""
    from snaketrack.deploy.deploy_cli import DeployArgs, build_and_run

    args = DeployArgs(bus="sim", realtime=realtime, policy=str(policy), duration=ticks * PI.control_period_s,
                      recording=record, record=record is not None, max_joint_speed=5.0)  # fmt: skip
    summary, code = build_and_run(args)
    assert code == 0, summary.get("stop_reason")
    return summary


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=400)
    ap.add_argument("--realtime", action="store_true",
                    help="also run paced by the wall clock at 20 Hz, as on the robot (ticks x 0.05 s more)")  # fmt: skip
    a = ap.parse_args()
    from snaketrack.deploy.inspect_cli import read_recording

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.onnx"
        weights = make_policy(path)
        inf = inference_compare(path, weights)
        rec = Path(tmp) / "bench.rrd"
        summary = run_loop(path, a.ticks, realtime=False, record=rec)
        unlogged = run_loop(path, a.ticks, realtime=False, record=None)
        paced = run_loop(path, a.ticks, realtime=True, record=Path(tmp) / "paced.rrd") if a.realtime else None
        tables = {"lockstep": parts(read_recording(rec)[1])}
        if paced is not None:
            tables["paced 20 Hz"] = parts(read_recording(Path(tmp) / "paced.rrd")[1])
    print(f"per-tick compute, {a.ticks} ticks, camera 640x400 sim render excluded (ms);")
    print("compute = frame to CAN frames out (bus = feedback exchange + command send, log = hand-off to the")
    print("rerun writer thread); tick = compute + the wait for the servos' replies:")
    print(f"  {'part':<12}" + "".join(f" {name + ' p50':>18} {name + ' p99':>18}" for name in tables))
    for part in PARTS:
        print(f"  {part:<12}" + "".join(f" {t[part][0]:18.3f} {t[part][1]:18.3f}" for t in tables.values()))
    on, off = summary["compute_ms_p99"], unlogged["compute_ms_p99"]
    print(f"compute p99 with logging {on:.3f} ms, without {off:.3f} ms: logging on / off x{on / off:.2f}")
    if paced is not None:
        print(f"paced at 20 Hz: late ticks {paced['late_ticks']}, overruns {paced['overruns']}")
    p50, p99 = tables["lockstep"]["compute"]
    print(f"achievable rate (1 / p99 compute): {1e3 / p99:.0f} Hz; at p50: {1e3 / p50:.0f} Hz")
    print(
        f"lockstep sim run: {summary['ticks']} ticks in {summary['wall_s']:.2f} s wall ({summary['ticks'] / summary['wall_s']:.0f} ticks/s incl. physics and render)"
    )
    h = handoff() * 1e3
    log_p50 = tables["lockstep"]["log"][0]
    print(f"recorder hand-off with the writer held back (ms): p50 {np.percentile(h, 50):.3f}, p99 "
          f"{np.percentile(h, 99):.3f} (goal p50 < 2 ms: {'met' if np.median(h) < 2 else 'NOT met'}); "
          f"in the loop p50 {log_p50:.3f} (goal < 0.3 ms: {'met' if log_p50 < 0.3 else 'NOT met'})")  # fmt: skip
    print(f"lockstep compute p99 {p99:.2f} ms (goal 2 ms: {'met' if p99 <= 2.0 else 'NOT met'})")
    o, t = inf["onnxruntime"], inf["torch"]
    print(f"inference, same policy (ms): onnxruntime p50 {np.percentile(o, 50):.4f} p99 {np.percentile(o, 99):.4f} | "
          f"torch p50 {np.percentile(t, 50):.4f} p99 {np.percentile(t, 99):.4f} | torch/onnxruntime p50 x{np.percentile(t, 50) / np.percentile(o, 50):.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
