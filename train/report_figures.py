"""Figures 7-9 of the evaluation report, drawn with matplotlib (Agg, no display needed).

- :func:`figure7`: head and target paths, body and target every 1000 steps;
- :func:`figure8`: d(n) over time with the pace band and the desired distance, and a histogram;
- :func:`figure9`: the running ATE of every controller.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np

from snaketrack import metrics
from snaketrack.task import TASK
from snaketrack.train.evaluation import Trajectory

matplotlib.use("Agg")


def _grid(n: int):
    import matplotlib.pyplot as plt

    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 4.5 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, axes.flat


def _colours(controllers: list[str]) -> dict[str, str]:
    palette = ["tab:red", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive"]
    return {c: palette[i % len(palette)] for i, c in enumerate(controllers)}


def figure7(trajs: list[Trajectory], path: Path) -> None:
    """Head (solid) and target (blue dashed) paths; body (green) and target (dot) every 1000 steps."""
    import matplotlib.pyplot as plt

    tracks = list(dict.fromkeys(t.track for t in trajs))
    colours = _colours(list(dict.fromkeys(t.controller for t in trajs)))
    fig, axes = _grid(len(tracks))
    for ax, track in zip(axes, tracks, strict=False):
        runs = [t for t in trajs if t.track == track]
        longest = max(runs, key=lambda t: t.steps)
        ax.plot(*longest.target_xy.T, "--", color="tab:blue", lw=1.2, label="target")
        ax.plot(*longest.snapshot_target_xy[0], "ko", ms=5, label="target start")
        for t in runs:
            ax.plot(*t.head_xy.T, "-", color=colours[t.controller], lw=0.8, label=f"head: {t.controller}")
            for i, (body, target) in enumerate(zip(t.body_xy, t.snapshot_target_xy, strict=True)):
                label = f"body, target at steps {', '.join(map(str, t.snapshot_steps))}" if i == 0 else None
                ax.plot(*body.T, "-o", color="tab:green", lw=2.0, ms=2.5, label=label)
                ax.plot(*target, "o", color="tab:green", ms=7, mfc="none")
        ax.set_title(f"{track} ({longest.pace} pace)")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle("Figure 7: trajectories; body and target every 1000 steps (green)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure8(trajs: list[Trajectory], path: Path) -> None:
    """d(n) over time per track, with the 2, 4, 6 m lines, and a histogram of d on the right."""
    import matplotlib.pyplot as plt

    tracks = list(dict.fromkeys(t.track for t in trajs))
    colours = _colours(list(dict.fromkeys(t.controller for t in trajs)))
    fig, axes = plt.subplots(
        len(tracks), 2, figsize=(10, 2.6 * len(tracks)), squeeze=False, gridspec_kw={"width_ratios": [4, 1]}
    )
    for (ax, hx), track in zip(axes, tracks, strict=True):
        for t in (t for t in trajs if t.track == track):
            ax.plot(t.time, t.distance, color=colours[t.controller], lw=0.8, label=t.controller)
            hx.hist(
                t.distance,
                bins=np.arange(0.0, 10.05, 0.1),
                orientation="horizontal",
                color=colours[t.controller],
                alpha=0.5,
            )
        for y, style in (
            (TASK.pace_band_m[0], ":"),
            (TASK.desired_distance_m, "--"),
            (TASK.pace_band_m[1], ":"),
        ):
            ax.axhline(y, color="k", ls=style, lw=0.8)
            hx.axhline(y, color="k", ls=style, lw=0.8)
        ax.set_ylim(0, 10)
        hx.set_ylim(0, 10)
        ax.set_title(track, fontsize=9)
        ax.set_ylabel("distance (m)")
        hx.set_xlabel("steps")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1][0].set_xlabel("time (s)")
    fig.suptitle(f"Figure 8: head-to-target distance ({trajs[0].pace} pace); target 4 m, limits 2 and 6 m")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure9(trajs: list[Trajectory], path: Path) -> None:
    """Running ATE (equation 2 over steps 0..n) of each controller, one panel per track."""
    import matplotlib.pyplot as plt

    tracks = list(dict.fromkeys(t.track for t in trajs))
    colours = _colours(list(dict.fromkeys(t.controller for t in trajs)))
    fig, axes = _grid(len(tracks))
    for ax, track in zip(axes, tracks, strict=False):
        for t in (t for t in trajs if t.track == track):
            steps = np.arange(1, t.steps + 1)
            ax.plot(
                steps, metrics.ate_curve(t.distance, t.phi), color=colours[t.controller], label=t.controller
            )
        ax.set_title(track)
        ax.set_xlabel("time step")
        ax.set_ylabel("ATE")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Figure 9: tracking metric over time ({trajs[0].pace} pace)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
