"""Share of lost targets the deploy loop's search finds again, on the simulated robot (lockstep).

    .venv/bin/python bench/bench_search.py [--policy baseline] [--seeds 1 2 3] [--timeout-s 30]

For each random track seed and each bearing (left, right, behind), the target is teleported 4 m away out
of view and held there, 2 s into the run for seed 1, 7 s for seed 2, 12 s for seed 3 (so that the snake's
pose and gait phase differ); a case counts as recovered when the loop hands back to the
controller with the target in view and no fault follows within 3 s. Prints one line a case and the share.
"""

from __future__ import annotations

import argparse
import math


def case(policy: str, seed: int, bearing_deg: float, timeout_s: float) -> dict:
    from snaketrack.deploy.deploy_cli import DeployArgs, build_and_run

    seen: dict = {}

    def on_tick(loop, k, phase):
        if phase != 1:
            return
        if loop.stats.ticks == 40 + 100 * (seed - 1):
            loop.sim.place_target_relative(4.0, math.radians(bearing_deg))
        if loop.search.recoveries and "found" not in seen:
            seen["found"] = loop.stats.ticks
        if "found" in seen and loop.stats.ticks >= seen["found"] + 60:
            raise KeyboardInterrupt  # 3 s after the hand-back: stop as an operator would

    args = DeployArgs(bus="sim", realtime=False, camera_size=(320, 200), ramp_s=0.5, policy=policy,
                      track_seed=seed, duration=120.0, record=False, search_timeout_s=timeout_s)  # fmt: skip
    summary, code = build_and_run(args, on_tick=on_tick)
    found = "found" in seen and not summary["fault"]
    return {"found": found, "searched": summary["searches"] > 0, "search_s": summary["search_ticks"] * 0.05,
            "stop": summary["stop_reason"]}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", default="baseline")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--bearings", type=float, nargs="+", default=[90, 130, -90, -130, 180])
    ap.add_argument("--timeout-s", type=float, default=30.0)
    a = ap.parse_args()
    results = []
    for seed in a.seeds:
        for b in a.bearings:
            r = case(a.policy, seed, b, a.timeout_s)
            results.append(r)
            what = (
                "found" if r["found"] else ("NOT found" if r["searched"] else "never out of view (no search)")
            )
            print(f"seed {seed} bearing {b:+5.0f} deg: {what} after {r['search_s']:.1f} s of search; "
                  f"stop: {r['stop'][:70]}", flush=True)  # fmt: skip
    searched = [r for r in results if r["searched"]]
    found = [r for r in searched if r["found"]]
    times = sorted(r["search_s"] for r in found)
    print(f"{len(searched)} of {len(results)} cases lost the target and searched; recovered {len(found)} of "
          f"{len(searched)} ({100 * len(found) / max(1, len(searched)):.0f}%); search time "
          f"median {times[len(times) // 2] if times else float('nan'):.1f} s, max {max(times, default=float('nan')):.1f} s")  # fmt: skip


if __name__ == "__main__":
    main()
