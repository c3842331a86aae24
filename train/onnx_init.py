"""Start a PPO run from an exported policy file: the ONNX graph's weights back into stable-baselines3.

``snaketrack export`` writes normalize -> MLP -> mean action -> clip -> scale into one graph (see
:func:`snaketrack.train.export.policy_module`). :func:`policy_weights` reads that graph's initializers
back, and :func:`load_into` writes them into a fresh PPO model (actor network and action head) and its
VecNormalize statistics (observation mean and variance). The critic is not in the file: it starts fresh,
so a run started this way should warm its critic up first (``--critic-warmup-steps``).

The file's interface is checked like any policy file's, except that a file of a retired interface (see
:data:`snaketrack.interface.RETIRED_INTERFACES`) with the same observation and action sizes is accepted
here, with a warning: its weights are a starting point for fine-tuning on the new meaning, never a
policy to deploy.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from snaketrack.interface import PAPER_INTERFACE, RETIRED_INTERFACES, PolicyInterface
from snaketrack.policy_file import PolicyFileError, check_policy_interface, load_policy_metadata

log = logging.getLogger(__name__)

ACTOR_LAYERS = ("features.0", "features.2")
"""Initializer name prefixes of the exported actor's hidden layers (torch Sequential indices)."""


def policy_weights(path: str | Path, interface: PolicyInterface = PAPER_INTERFACE) -> dict[str, np.ndarray]:
    """The exported graph's arrays: ``mean``, ``inv_std`` (obs_size,), each hidden layer's ``.weight``
    (out, in) and ``.bias``, and ``action_net.weight`` / ``.bias``, for a run on `interface`. Raises
    PolicyFileError / PolicyInterfaceMismatch (a file of another interface than the run's)."""
    import onnx
    from onnx import numpy_helper

    path = Path(path)
    meta = load_policy_metadata(path)
    retired = RETIRED_INTERFACES.get(meta.get("interface_hash", ""))
    if retired is None:
        check_policy_interface(meta, interface)
    else:
        log.warning(
            "%s was made for the retired interface %s (%s); its weights only start this run",
            path,
            meta["interface_hash"],
            retired.split(";")[0],
        )
    graph = onnx.load(str(path)).graph
    init = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    # the layers by the graph's Gemm nodes, in order (the exporter may share one name between equal arrays)
    gemms = [n for n in graph.node if n.op_type == "Gemm"]
    layer_names = [*ACTOR_LAYERS, "action_net"]
    if "mean" not in init or "inv_std" not in init or len(gemms) != len(layer_names):
        raise PolicyFileError(
            f"{path} is not a graph written by `snaketrack export` (normalisation and {len(layer_names)} dense "
            "layers); start from a checkpoint .zip with --init-policy instead"
        )
    alias = {n.output[0]: n.input[0] for n in graph.node if n.op_type == "Identity"}
    arrays = {"mean": init["mean"], "inv_std": init["inv_std"]}
    for name, node in zip(layer_names, gemms, strict=True):
        trans_b = next((a.i for a in node.attribute if a.name == "transB"), 0)
        weight = init[alias.get(node.input[1], node.input[1])]
        arrays[f"{name}.weight"] = weight if trans_b else weight.T
        arrays[f"{name}.bias"] = init[alias.get(node.input[2], node.input[2])]
    if arrays["mean"].shape != (interface.obs_size,):
        raise PolicyFileError(f"{path} takes {arrays['mean'].shape} observations, not {interface.obs_size}")
    return arrays


def load_into(model, vecnormalize, arrays: dict[str, np.ndarray]) -> None:
    """Copy :func:`policy_weights` into a PPO model's actor and a VecNormalize's observation statistics.

    Raises ValueError when the model's actor has other layer sizes than the file's.
    """
    import torch

    policy = model.policy
    linears = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    targets = [*zip(ACTOR_LAYERS, linears, strict=False), ("action_net", policy.action_net)]
    if len(linears) != len(ACTOR_LAYERS):
        raise ValueError(f"the model's actor has {len(linears)} hidden layers, the file {len(ACTOR_LAYERS)}")
    with torch.no_grad():
        for prefix, layer in targets:
            weight, bias = arrays[f"{prefix}.weight"], arrays[f"{prefix}.bias"]
            if tuple(layer.weight.shape) != weight.shape:
                raise ValueError(
                    f"layer {prefix}: the model has {tuple(layer.weight.shape)}, the file {weight.shape}; "
                    "set --hidden-sizes to the file's"
                )
            layer.weight.copy_(torch.as_tensor(np.array(weight)))
            layer.bias.copy_(torch.as_tensor(np.array(bias)))
    rms = vecnormalize.obs_rms
    rms.mean = arrays["mean"].astype(np.float64).copy()
    rms.var = np.maximum(1.0 / arrays["inv_std"].astype(np.float64) ** 2 - vecnormalize.epsilon, 1e-12)
    rms.count = 1e4  # the file's statistics count as many samples: running updates move them gently
