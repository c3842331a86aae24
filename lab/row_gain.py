"""Carry a policy over to a new camera row by a gain on its row input, chosen on validation tracks.

A policy keeps its distance where the row it sees looks the way it did at 4 m in training. When the row's
meaning changes slightly (here: the target-coverage row reads a few per cent more than the red-intensity
row the previous policy was trained on, so that policy halts about 0.13 m short), the policy can be
carried over exactly by reading the row times a gain g: the graph's normalisation ``(x - mean) * inv_std``
becomes ``(x - mean / g) * (inv_std * g)`` for the row's entries, which is the old graph applied to
``g * x``. :func:`choose_gain` runs the policy on validation tracks (constant pace, never the reports'
tracks) for each candidate gain and keeps the one whose mean distance after the start is nearest 4 m::

    python -m snaketrack.train.row_gain runs/red_intensity_policy.onnx --out runs/teacher.onnx

The result is a starting point and a demonstrator for fine-tuning (``pretrain --teacher-policy``,
``train --init-onnx``); it keeps the source file's metadata, so a retired interface stays retired.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from snaketrack.interface import PAPER_INTERFACE
from snaketrack.task import TASK

SETTLE_STEPS = TASK.settle_steps
"""Steps left out of the mean distance: the start from rest."""
ROW_GAIN_KEY = "row_gain"
"""Metadata key of the gain a file reads its row with (absent: 1)."""


def write_with_row_gain(source: Path, out: Path, gain: float) -> Path:
    """Copy `source` (an exported policy) to `out` with its row input read times `gain`."""
    import onnx
    from onnx import numpy_helper

    if not gain > 0:
        raise ValueError(f"the row gain must be > 0, got {gain}")
    model = onnx.load(str(source))
    row = PAPER_INTERFACE.obs_slice("target_row")
    found = set()
    for init in model.graph.initializer:
        if init.name in ("mean", "inv_std"):
            a = numpy_helper.to_array(init).astype(np.float64).copy()
            a[row] = a[row] / gain if init.name == "mean" else a[row] * gain
            init.CopyFrom(numpy_helper.from_array(a.astype(np.float32), init.name))
            found.add(init.name)
    if found != {"mean", "inv_std"}:
        raise ValueError(f"{source} has no normalisation (mean, inv_std): not a graph of `snaketrack export`")
    # record it in the metadata, times any gain the source already had, so the file says what it reads
    props = {p.key: p for p in model.metadata_props}
    if ROW_GAIN_KEY in props:
        props[ROW_GAIN_KEY].value = repr(float(props[ROW_GAIN_KEY].value) * gain)
    else:
        model.metadata_props.add(key=ROW_GAIN_KEY, value=repr(gain))
    out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(out))
    return out


def distance_bias(path: Path, seeds: tuple[int, ...], steps: int) -> dict:
    """Mean distance after the start minus 4 m (m) over random `seeds` at constant pace, and the ATE."""
    from snaketrack import metrics
    from snaketrack.onnx_policy import OnnxPolicyController
    from snaketrack.train.evaluation import run_episode

    means, ates, kept = [], [], 0
    for seed in seeds:
        tr = run_episode(
            OnnxPolicyController(path, allow_retired_interface=True), "random", seed, "constant", steps
        )
        kept += tr.steps == steps
        means.append(float(tr.distance[SETTLE_STEPS:].mean()))
        ates.append(metrics.ate(tr.distance, tr.phi))
    return {
        "bias_m": float(np.mean(means)) - TASK.desired_distance_m,
        "ate": float(np.mean(ates)),
        "kept": kept,
    }


@dataclass(frozen=True)
class RowGainArgs:
    """Choose the row gain that zeroes a policy's distance bias on validation tracks and write the file."""

    source: tyro.conf.Positional[Path]
    """An exported policy (.onnx)."""
    out: Path = Path("runs/teacher.onnx")
    gains: tuple[float, ...] = (1.0, 1.02, 1.04, 1.06, 1.08)
    seeds: tuple[int, ...] = (2001, 2002, 2003, 2004)
    """Validation tracks (never the reports' 1, 2 and 1001-1020)."""
    steps: int = 1500


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(RowGainArgs, args=argv, description=__doc__)
    if not args.source.is_file():
        print(f"row_gain: {args.source} does not exist", file=sys.stderr)
        return 2
    scan = []
    for g in args.gains:
        figures = distance_bias(write_with_row_gain(args.source, args.out, g), args.seeds, args.steps)
        scan.append({"gain": g, **figures})
        print(
            f"gain {g:.3f}: bias {figures['bias_m']:+.3f} m, ATE {figures['ate']:.4f}, kept {figures['kept']}"
        )
    best = min(
        (s for s in scan if s["kept"] == len(args.seeds)), key=lambda s: abs(s["bias_m"]), default=None
    )
    if best is None:
        print("row_gain: no gain kept the target on every validation track", file=sys.stderr)
        return 1
    write_with_row_gain(args.source, args.out, best["gain"])
    args.out.with_suffix(".json").write_text(json.dumps({"chosen": best, "scan": scan}, indent=2))
    print(f"chose gain {best['gain']:.3f}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
