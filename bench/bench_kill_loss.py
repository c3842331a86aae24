"""Ticks a SIGKILLed deploy run loses from its recording, against its CAN log.

    .venv/bin/python bench/bench_kill_loss.py [--kills 5] [--out bench/kill_loss]

Each try starts ``snaketrack deploy --bus sim --no-realtime --duration inf`` (the baseline, a 320 x 200
render, a recording and a candump CAN log), waits until the run phase is under way plus a random extra
0-3 s, and sends SIGKILL. The CAN log is the reference: it is flushed at every exchange, and every run tick
sends joint j1 two commands (the fresh-feedback read and the tick's command; the ramp one). The run ticks
it shows are ``(j1 commands - ramp ticks) // 2``; the recording's are the run-phase rows that
``snaketrack inspect``'s reader gets from the recording and its write-ahead journal. Loss = CAN-log ticks -
recorded ticks; prints one row per kill and the largest.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RAMP_S = 0.5
PERIOD_S = 0.05


def can_log_run_ticks(path: Path) -> int:
    """Run ticks whose command went out, from a candump log (see the module docstring)."""
    from snaketrack.hardware import mit_protocol as mit

    commands = 0
    for line in path.read_text(errors="replace").splitlines():
        parts = line.split()
        if len(parts) < 3 or "#" not in parts[2]:
            continue  # a line the kill cut short
        cid, data = parts[2].split("#", 1)
        try:
            payload = bytes.fromhex(data)
        except ValueError:
            continue
        if int(cid, 16) == 1 and len(payload) == 8 and mit.classify_frame(payload) is mit.FrameKind.COMMAND:
            commands += 1
    return max(0, (commands - round(RAMP_S / PERIOD_S)) // 2)


def recorded_run_ticks(path: Path) -> tuple[int, int]:
    """(run ticks in the recording and its journal, of which from the journal)."""
    from snaketrack.deploy.inspect_cli import read_recording

    _, cols, faults, _ = read_recording(path)
    phase = cols.get("/loop/phase")
    run = 0 if phase is None else int((phase[:, 0] == 1).sum())
    journal = sum(int(t.split()[0]) for _, lv, t in faults if "read from" in t and "journal" in t)
    return run, journal


def one_kill(out: Path, i: int, rng: random.Random) -> dict:
    rec, can_log = out / f"kill{i}.rrd", out / f"kill{i}.log"
    for p in (rec, can_log, rec.with_name(rec.name + ".journal")):
        p.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "snaketrack.cli", "deploy", "--bus", "sim", "--no-realtime", "--policy", "baseline",
           "--duration", "inf", "--camera-size", "320", "200", "--ramp-s", str(RAMP_S), "--quiet",
           "--recording", str(rec), "--can-log", str(can_log)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if can_log.exists() and can_log.stat().st_size > 60_000:
            break
        time.sleep(0.1)
    time.sleep(rng.uniform(0, 3))
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    can_ticks = can_log_run_ticks(can_log)
    recorded, from_journal = recorded_run_ticks(rec)
    return {"kill": i, "can_log_ticks": can_ticks, "recorded_ticks": recorded, "from_journal": from_journal,
            "lost": can_ticks - recorded}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kills", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("bench/kill_loss"), help="folder for the runs' files")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    rng = random.Random(a.seed)
    rows = [one_kill(a.out, i + 1, rng) for i in range(a.kills)]
    print(
        "| kill | run ticks in the CAN log | in the recording + journal | of which from the journal | lost |"
    )
    print("|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['kill']} | {r['can_log_ticks']} | {r['recorded_ticks']} | {r['from_journal']} | {r['lost']} |"
        )
    print(f"largest loss: {max(r['lost'] for r in rows)} ticks over {len(rows)} kills")


if __name__ == "__main__":
    main()
