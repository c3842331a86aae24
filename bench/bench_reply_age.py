"""Stale feedback in realtime ``--bus sim`` runs, idle and with a CPU hog on one core: how many exchanges in
a row a servo went without a valid reply (the bound, ``safety.max_missed_replies``), how old the oldest reply
was (the wall-clock bound this replaced, and the backstop ``safety.max_reply_age_s``), whether a run holds
with the bound in force, and how fast a silent servo stops the loop.

    .venv/bin/python bench/bench_reply_age.py [--seconds 30] [--hogs 1] [--full]

For each condition (idle, then with ``--hogs`` busy-looping processes):

1. *distribution*: the loop paced at 20 Hz with every stale bound and the watchdogs lifted (nothing stops
   it); per tick, the most exchanges in a row any joint had missed and the oldest reply the guard checked;
   how many ticks each bound would have stopped: the count (more than ``max_missed_replies``), the old
   wall-clock bound (2.5 periods, 125 ms) and the backstop;
2. *bound in force*: the same run with the stale bound and backstop as deployed (watchdogs still lifted, so
   that only the stale check can stop it): its stop reason;
3. with ``--full``, also the run exactly as deployed (watchdogs too): its stop reason;
4. *silent servo*: as deployed, j3 silenced at run tick 100: how many ticks later the loop stopped.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys

import numpy as np

OLD_STALE_PERIODS = 2.5
"""The wall-clock bound the count replaced: a reply older than 2.5 control periods was stale."""


def run(seconds: float, *, lift_stale: bool, lift_watchdogs: bool, silence_at: int | None = None):
    """One realtime sim run. Returns (summary, per-tick most missed exchanges, per-tick oldest reply age
    (ms), per-tick lateness (ms), tick at which j3 went silent or -1)."""
    from snaketrack.deploy import deploy_cli

    seen = {"loop": None, "silenced": -1}

    def on_tick(loop, k, phase):
        seen["loop"] = loop
        if silence_at is not None and phase == 1 and loop.stats.ticks == silence_at:
            loop.sim.servos.silence(3)
            seen["silenced"] = k

    saved = deploy_cli.load_servo_map, deploy_cli.SIM_WATCHDOG_PERIODS
    real_load = deploy_cli.load_servo_map
    if lift_stale:
        deploy_cli.load_servo_map = lambda path: real_load(path).replace_safety(
            max_missed_replies=1000, max_reply_age_s=math.inf
        )
    if lift_watchdogs:
        deploy_cli.SIM_WATCHDOG_PERIODS = 1000
    try:
        args = deploy_cli.DeployArgs(bus="sim", realtime=True, policy="baseline", duration=seconds,
                                     record=False, search_timeout_s=float("inf"))  # fmt: skip
        try:
            summary, _ = deploy_cli.build_and_run(args, on_tick=on_tick)
        except Exception as exc:  # noqa: BLE001 - e.g. the start-up handshake timed out on a loaded machine
            summary = {
                "stop_reason": f"did not start: {type(exc).__name__}: {exc}",
                "ticks": 0,
                "stop_tick": -1,
            }
    finally:
        deploy_cli.load_servo_map, deploy_cli.SIM_WATCHDOG_PERIODS = saved
    if seen["loop"] is None:
        return summary, np.zeros(0, int), np.zeros(0), np.zeros(0), -1
    st = seen["loop"].stats
    return (summary, np.asarray(st.missed_replies, dtype=int), np.asarray(st.reply_age_s) * 1e3,
            np.asarray(st.late_s) * 1e3, seen["silenced"])  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--hogs", type=int, default=1, help="busy-looping processes in the loaded condition")
    ap.add_argument("--full", action="store_true", help="also run exactly as deployed (watchdogs in force)")
    ap.add_argument("--only-loaded", action="store_true", help="skip the idle condition")
    a = ap.parse_args()
    from snaketrack.deploy.deploy_cli import STALE_BACKSTOP_PERIODS, load_servo_map
    from snaketrack.interface import PAPER_INTERFACE

    period_ms = PAPER_INTERFACE.control_period_s * 1e3
    bound = load_servo_map(None).safety.max_missed_replies
    backstop_ms = max(load_servo_map(None).safety.max_reply_age_s * 1e3, STALE_BACKSTOP_PERIODS * period_ms)
    conditions = (
        [(f"{a.hogs} CPU hog(s)", a.hogs)]
        if a.only_loaded
        else [("idle", 0), (f"{a.hogs} CPU hog(s)", a.hogs)]
    )
    for label, hogs in conditions:
        procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(hogs)]
        try:
            dist, missed, age, late, _ = run(a.seconds, lift_stale=True, lift_watchdogs=True)
            held, *_ = run(a.seconds, lift_stale=False, lift_watchdogs=True)
            full = run(a.seconds, lift_stale=False, lift_watchdogs=False)[0] if a.full else None
            stop, _, _, _, silenced = run(10.0, lift_stale=False, lift_watchdogs=False, silence_at=100)
        finally:
            for p in procs:
                p.kill()
                p.wait(timeout=10)
        print(f"{label}: {missed.size} ticks (distribution run: {dist['stop_reason']})")
        if missed.size == 0:
            continue
        counts = {n: int((missed == n).sum()) for n in range(3)}
        print(f"  most exchanges in a row a servo missed, per tick: 0 in {counts[0]} ticks, 1 in {counts[1]}, "
              f"2 in {counts[2]}, 3 or more in {int((missed >= 3).sum())}; max {missed.max()}")  # fmt: skip
        pct = np.percentile(age, [50, 90, 99, 99.9])
        print(f"  oldest reply per tick (ms): p50 {pct[0]:.1f}, p90 {pct[1]:.1f}, p99 {pct[2]:.1f}, "
              f"p99.9 {pct[3]:.1f}, max {age.max():.1f}")  # fmt: skip
        lp = np.percentile(late, [50, 99])
        print(f"  lateness (ms): p50 {lp[0]:.1f}, p99 {lp[1]:.1f}, max {late.max():.1f}; ticks over 1 period "
              f"late {int((late > period_ms).sum())}")  # fmt: skip
        would = ", ".join(f"> {n}: {int((missed > n).sum())}" for n in range(1, 6))
        print(f"  ticks whose count exceeded n (a bound max_missed_replies = n stops at the first): {would}")
        print(f"  ticks that would have stopped the run: count > {bound}: {int((missed > bound).sum())}; "
              f"age > {OLD_STALE_PERIODS} periods ({OLD_STALE_PERIODS * period_ms:.0f} ms, the old bound): "
              f"{int((age > OLD_STALE_PERIODS * period_ms).sum())}; age > the {backstop_ms:.0f} ms backstop: "
              f"{int((age > backstop_ms).sum())}")  # fmt: skip
        print(f"  bound in force (watchdogs lifted): {held['ticks']} ticks, {held['stop_reason']}")
        if full is not None:
            print(f"  as deployed (watchdogs too): {full['ticks']} ticks, {full['stop_reason']}")
        print(f"  j3 silenced at tick {silenced}: stopped at tick {stop['stop_tick']} "
              f"({stop['stop_tick'] - silenced} ticks later): {stop['stop_reason']}")  # fmt: skip


if __name__ == "__main__":
    main()
