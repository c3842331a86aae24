"""Benchmark of the deploy loop's per-tick compute (camera wait excluded), split into preprocessing,
inference, bus exchange and logging; onnxruntime against torch inference of the same policy; the
achievable rate. Runs the simulated robot in lockstep behind the virtual CAN bus with a random-weight
policy of the exported shape (2 x 64 tanh MLP, clipping and scaling inside the graph).

    .venv/bin/python bench/bench_deploy.py [--ticks 400]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from snaketrack.interface import POLICY_INTERFACE as PI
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

    from snaketrack.deploy.policy_runner import OnnxPolicyController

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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=400)
    a = ap.parse_args()
    from snaketrack.deploy.deploy_cli import DeployArgs, build_and_run
    from snaketrack.deploy.inspect_cli import read_recording

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.onnx"
        weights = make_policy(path)
        inf = inference_compare(path, weights)
        rec = Path(tmp) / "bench.rrd"
        summary, _ = build_and_run(
            DeployArgs(
                bus="sim",
                realtime=False,
                policy=str(path),
                duration=a.ticks * PI.control_period_s,
                record=rec,
            )
        )
        _, cols, _, _ = read_recording(rec)
    run = (cols["/loop/phase"][:, 0] == 1) & (cols["tick"] >= 0)
    print(f"per-tick compute, {run.sum()} ticks, camera 640x400 sim render excluded (ms):")
    print(f"  {'part':<12} {'p50':>7} {'p99':>7}")
    for part in ("preprocess", "inference", "bus", "log", "compute", "reply_wait", "tick"):
        c = cols[f"/loop/{part}_ms"][run, 0]
        print(f"  {part:<12} {np.percentile(c, 50):7.3f} {np.percentile(c, 99):7.3f}")
    c = cols["/loop/compute_ms"][run, 0]
    print(
        f"achievable rate (1 / p99 compute): {1e3 / np.percentile(c, 99):.0f} Hz; at p50: {1e3 / np.percentile(c, 50):.0f} Hz"
    )
    print(
        f"lockstep sim run: {summary['ticks']} ticks in {summary['wall_s']:.2f} s wall ({summary['ticks'] / summary['wall_s']:.0f} ticks/s incl. physics and render)"
    )
    o, t = inf["onnxruntime"], inf["torch"]
    print(f"inference, same policy (ms): onnxruntime p50 {np.percentile(o, 50):.4f} p99 {np.percentile(o, 99):.4f} | "
          f"torch p50 {np.percentile(t, 50):.4f} p99 {np.percentile(t, 99):.4f} | torch/onnxruntime p50 x{np.percentile(t, 50) / np.percentile(o, 50):.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
