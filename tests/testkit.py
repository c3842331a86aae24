"""Helpers shared by tests in more than one folder (``tests/`` is on sys.path through its conftest).

- :func:`make_policy_file`: a random-weight ONNX policy file with the exporter's metadata.
- :func:`make_gait_policy_file`: the same for the gait interface, its gait generator inside the graph.
- :func:`make_foreign_onnx`: a valid ONNX file that snaketrack did not write (no metadata).
- :func:`default_sigint`: ``preexec_fn`` for a child process that must take Ctrl-C as a terminal gives it.
"""

from __future__ import annotations

import signal

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from snaketrack.interface import PAPER_INTERFACE, PolicyInterface
from snaketrack.policy_file import attach_metadata, policy_metadata


def make_policy_file(
    path, interface: PolicyInterface = PAPER_INTERFACE, seed: int = 0, n_obs: int | None = None
):
    """A 2x16 tanh MLP obs (batch, 49) -> actions (batch, 8) rad, clipped and scaled inside, random weights."""
    rng = np.random.default_rng(seed)
    n_obs = interface.obs_size if n_obs is None else n_obs
    n_act, h = interface.num_joints, 16
    inits = [
        numpy_helper.from_array(rng.normal(0, 0.3, (n_obs, h)).astype(np.float32), "w1"),
        numpy_helper.from_array(np.zeros(h, np.float32), "b1"),
        numpy_helper.from_array(rng.normal(0, 0.3, (h, n_act)).astype(np.float32), "w2"),
        numpy_helper.from_array(np.zeros(n_act, np.float32), "b2"),
        numpy_helper.from_array(np.array(interface.action_low, np.float32), "lo"),
        numpy_helper.from_array(np.array(interface.action_high, np.float32), "hi"),
        numpy_helper.from_array(np.array(interface.action_scale, np.float32), "scale"),
    ]
    nodes = [
        helper.make_node("MatMul", ["obs", "w1"], ["m1"]), helper.make_node("Add", ["m1", "b1"], ["a1"]),
        helper.make_node("Tanh", ["a1"], ["h1"]), helper.make_node("MatMul", ["h1", "w2"], ["m2"]),
        helper.make_node("Add", ["m2", "b2"], ["raw"]), helper.make_node("Clip", ["raw", "lo", "hi"], ["clipped"]),
        helper.make_node("Mul", ["clipped", "scale"], ["actions"]),
    ]  # fmt: skip
    graph = helper.make_graph(
        nodes, "policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", n_obs])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["batch", n_act])],
        inits,
    )  # fmt: skip
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    attach_metadata(model, policy_metadata(interface))
    onnx.save(model, str(path))
    return path


def make_gait_policy_file(path, seed: int = 0, rate: float = 0.8):
    """A random-weight 2x16 tanh MLP obs (batch, 85) -> 2 actions (the level's rate offset by `rate`, so
    that the gait starts), through the exporter's gait generator: outputs ``actions`` (batch, 8) rad and
    ``gait_command`` (batch, 2), with the exporter's metadata."""
    import torch

    from snaketrack.interface import GAIT_INTERFACE
    from snaketrack.policy_file import GAIT_OUTPUT_NAME, INPUT_NAME, OUTPUT_NAME
    from snaketrack.train.export import gait_module

    torch.manual_seed(seed)

    class Policy(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.net = torch.nn.Sequential(torch.nn.Linear(GAIT_INTERFACE.obs_size, 16), torch.nn.Tanh(),
                                           torch.nn.Linear(16, 2))  # fmt: skip
            with torch.no_grad():
                self.net[2].bias[0] += rate
            self.gait = gait_module(GAIT_INTERFACE)

        def forward(self, obs):
            return self.gait(obs, self.net(obs))

    names = [INPUT_NAME, OUTPUT_NAME, GAIT_OUTPUT_NAME]
    torch.onnx.export(Policy().eval(), (torch.zeros(1, GAIT_INTERFACE.obs_size),), str(path),
                      input_names=names[:1], output_names=names[1:], opset_version=17, dynamo=False,
                      dynamic_axes={n: {0: "batch"} for n in names})  # fmt: skip
    model = onnx.load(str(path))
    attach_metadata(model, policy_metadata(GAIT_INTERFACE))
    onnx.save(model, str(path))
    return path


def make_foreign_onnx(path):
    """A valid ONNX graph (obs (b, 49) -> actions (b, 49), Identity) without snaketrack's metadata."""
    graph = helper.make_graph(
        [helper.make_node("Identity", ["obs"], ["actions"])], "g",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["b", 49])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["b", 49])],
    )  # fmt: skip
    onnx.save(helper.make_model(graph), str(path))
    return path


def default_sigint() -> None:
    """Give a child process SIGINT's default disposition (``subprocess.Popen(preexec_fn=default_sigint)``).

    A shell starts background jobs (``make test &``, some CI runners) with SIGINT ignored, children inherit
    that, and Python then installs no KeyboardInterrupt handler: a test that sends Ctrl-C to a child would
    measure how the suite was launched, not the code."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
