"""Memory soak of the deploy loop: a long lockstep run of the simulated robot with recording on, RSS sampled
every simulated minute; the goal is RSS within 10% of its minute-5 value at the end (flat memory).

    .venv/bin/python bench/soak_deploy.py [--minutes 30] [--no-record] [--out bench/soak] [--camera-size 640 400]

Writes <out>.csv (minute, tick, rss_mib, wall_s: one row every --sample-s simulated seconds and one at the
last run tick, all taken inside the loop), <out>.png (RSS against simulated minutes) and <out>.rrd (the
recording), prints the table, and runs ``rerun rrd verify`` on the closed recording. 30 simulated
minutes are 36,000 ticks: about 20-30 minutes of wall time here.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

import psutil


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=30.0, help="simulated minutes of run phase")
    ap.add_argument("--no-record", action="store_true", help="run without a rerun recording")
    ap.add_argument("--out", type=Path, default=Path("bench/soak"), help="output stem (.csv, .png)")
    ap.add_argument("--camera-size", type=int, nargs=2, default=(640, 400))
    ap.add_argument("--policy", default="baseline")
    ap.add_argument("--sample-s", type=float, default=60.0, help="simulated seconds between RSS samples")
    ap.add_argument(
        "--servo-config", type=Path, default=None, help="joint map TOML (default: the packaged one)"
    )
    a = ap.parse_args()

    from snaketrack.deploy.deploy_cli import DeployArgs, build_and_run
    from snaketrack.interface import PAPER_INTERFACE

    proc = psutil.Process()
    period = PAPER_INTERFACE.control_period_s
    every = round(a.sample_s / period)
    last = round(a.minutes * 60 / period) - 1  # the last run tick: sampled too, before anything is closed
    rows: list[tuple[float, int, float, float]] = []
    wall0 = time.perf_counter()

    def on_tick(loop, k, phase):
        if phase == 1 and (loop.stats.ticks % every == 0 or loop.stats.ticks == last):
            rss = proc.memory_info().rss / 2**20
            rows.append((loop.stats.ticks * period / 60, loop.stats.ticks, rss, time.perf_counter() - wall0))
            print(f"minute {rows[-1][0]:6.1f}  tick {loop.stats.ticks:6d}  RSS {rss:7.1f} MiB  "
                  f"wall {rows[-1][3]:7.1f} s", flush=True)  # fmt: skip

    a.out.parent.mkdir(parents=True, exist_ok=True)
    args = DeployArgs(bus="sim", realtime=False, policy=a.policy, track="random", duration=a.minutes * 60,
                      camera_size=tuple(a.camera_size), record=not a.no_record,
                      recording=a.out.with_suffix(".rrd"), search_timeout_s=float("inf"),
                      servo_config=a.servo_config)  # fmt: skip
    summary, code = build_and_run(args, on_tick=on_tick)
    rss = proc.memory_info().rss / 2**20
    print(
        f"end: {summary['stop_reason']} (exit {code}), {summary['ticks']} ticks; RSS after everything was "
        f"closed (camera, servos, recording): {rss:.1f} MiB (not a sample of the run)"
    )
    with open(a.out.with_suffix(".csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["minute", "tick", "rss_mib", "wall_s"])
        w.writerows([(f"{m:.2f}", k, f"{r:.1f}", f"{s:.1f}") for m, k, r, s in rows])
    ref = [r for m, _, r, _ in rows if m >= 5.0]
    if ref:
        print(f"RSS at minute 5: {ref[0]:.1f} MiB, at the end: {rows[-1][2]:.1f} MiB "
              f"({100 * (rows[-1][2] / ref[0] - 1):+.1f}%; goal within 10%)")  # fmt: skip
    if not a.no_record:  # rerun's own check of the closed recording: its footer was added at close
        rec = a.out.with_suffix(".rrd")
        done = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(rec)], capture_output=True,
                              text=True, timeout=600)  # fmt: skip
        result = (done.stdout + done.stderr).strip().splitlines()
        print(f"rerun rrd verify {rec}: exit {done.returncode}, {result[-1] if result else ''}")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ModuleNotFoundError:
        return
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot([m for m, *_ in rows], [r for _, _, r, _ in rows], marker="o", ms=3)
    if ref:
        ax.axhspan(ref[0] * 0.9, ref[0] * 1.1, color="g", alpha=0.1, label="minute-5 RSS +-10%")
        ax.legend(loc="lower right")
    ax.set_xlabel("simulated minutes (20 Hz ticks)")
    ax.set_ylabel("RSS (MiB)")
    ax.set_title(f"deploy soak, recording {'off' if a.no_record else 'on'}")
    fig.tight_layout()
    fig.savefig(a.out.with_suffix(".png"), dpi=100)


if __name__ == "__main__":
    main()
