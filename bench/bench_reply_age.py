"""Servo reply ages in realtime ``--bus sim`` runs, idle and with a CPU hog on one core, and how fast a
silent servo stops the loop: the figures behind ``deploy_cli.STALE_PERIODS`` (the stale-feedback bound).

    .venv/bin/python bench/bench_reply_age.py [--seconds 30] [--hogs 1]

For each condition (idle, with ``--hogs`` busy-looping processes) it runs the loop paced at 20 Hz with the
stale bound lifted (so nothing stops it) and prints the distribution of the oldest joint reply the safety
guard checked each tick (ms), and how many ticks would have stopped at 1.5 and 2.5 periods; then, with the
bound in force, it silences servo j3 and prints how many ticks later the loop stopped.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

import numpy as np


def run(seconds: float, stale_periods: float, silence_at: int | None = None, lift_watchdogs: bool = False):
    """One realtime sim run; (summary, per-tick oldest reply ages (ms), per-tick lateness (ms), tick at
    which j3 went silent). `lift_watchdogs`: the host and servo watchdogs too (to see the distribution)."""
    from snaketrack.deploy import deploy_cli

    seen = {"loop": None, "silenced": -1}

    def on_tick(loop, k, phase):
        seen["loop"] = loop
        if silence_at is not None and phase == 1 and loop.stats.ticks == silence_at:
            loop.sim.servos.silence(3)
            seen["silenced"] = k

    saved = deploy_cli.STALE_PERIODS, deploy_cli.SIM_WATCHDOG_PERIODS
    deploy_cli.STALE_PERIODS = stale_periods
    if lift_watchdogs:
        deploy_cli.SIM_WATCHDOG_PERIODS = 1000
    try:
        args = deploy_cli.DeployArgs(bus="sim", realtime=True, policy="baseline", duration=seconds,
                                     record=False, search_timeout_s=float("inf"))  # fmt: skip
        summary, _ = deploy_cli.build_and_run(args, on_tick=on_tick)
    finally:
        deploy_cli.STALE_PERIODS, deploy_cli.SIM_WATCHDOG_PERIODS = saved
    st = seen["loop"].stats
    return summary, np.asarray(st.reply_age_s) * 1e3, np.asarray(st.late_s) * 1e3, seen["silenced"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--hogs", type=int, default=1, help="busy-looping processes in the loaded condition")
    a = ap.parse_args()
    from snaketrack.deploy.deploy_cli import STALE_PERIODS
    from snaketrack.interface import POLICY_INTERFACE

    period_ms = POLICY_INTERFACE.control_period_s * 1e3
    for label, hogs in (("idle", 0), (f"{a.hogs} CPU hog(s)", a.hogs)):
        procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(hogs)]
        try:
            summary, age, late, _ = run(a.seconds, stale_periods=1000.0, lift_watchdogs=True)
            stop, _, _, silenced = run(10.0, STALE_PERIODS, silence_at=100)
        finally:
            for p in procs:
                p.kill()
                p.wait(timeout=10)
        pct = np.percentile(age, [50, 90, 99, 99.9])
        print(f"{label}: {age.size} ticks, oldest reply per tick (ms): p50 {pct[0]:.1f}, p90 {pct[1]:.1f}, "
              f"p99 {pct[2]:.1f}, p99.9 {pct[3]:.1f}, max {age.max():.1f}; stop: {summary['stop_reason']}")  # fmt: skip
        lp = np.percentile(late, [50, 99])
        print(f"  lateness (ms): p50 {lp[0]:.1f}, p99 {lp[1]:.1f}, max {late.max():.1f}; late ticks "
              f"{summary['late_ticks']}, ticks over 1 period late {int((late > period_ms).sum())}")  # fmt: skip
        for periods in (1.5, 2.5):
            print(f"  ticks over {periods} periods ({periods * period_ms:.0f} ms), which would stop the run: "
                  f"{int((age > periods * period_ms).sum())}")  # fmt: skip
        print(f"  j3 silenced at tick {silenced}: stopped at tick {stop['stop_tick']} "
              f"({stop['stop_tick'] - silenced} ticks later; bound {STALE_PERIODS} periods): {stop['stop_reason']}")  # fmt: skip


if __name__ == "__main__":
    main()
