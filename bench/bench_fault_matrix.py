"""The fault matrix: each fault injected into a lockstep run of the simulated robot, and how many ticks the
loop took to stop and to turn the torque off.

    .venv/bin/python bench/bench_fault_matrix.py [--at 40] [--out docs/robot_bench_faults.md]

Every row is one ``build_and_run`` (``--bus sim --no-realtime``, the baseline, a 320 x 200 render) with the
fault injected at the start of run tick ``--at`` through the loop's ``on_tick`` hook. Columns: ticks from
the injection to the stop (``stop_tick`` - injection tick; 0: the tick the fault came in), ticks from the
stop to the torque-off, the exit code, whether every joint got a disable frame (the CAN log), and the stop
reason. Prints a Markdown table (and writes it to ``--out`` when given).
"""

from __future__ import annotations

import argparse
import signal
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

RAMP_S = 0.5
PERIOD_S = 0.05


def _faults() -> dict[str, Callable]:
    from snaketrack.hardware import damiao_registers as regs
    from snaketrack.hardware import mit_protocol as mit

    def nan_output(loop):
        loop.controller.act = lambda sensed: np.full(8, np.nan)

    def pmax(loop):
        servos = loop.sim.servos
        servos.set_register(5, regs.Register.PMAX, 2 * servos.register(5, regs.Register.PMAX))

    return {
        "servo j3 silent": lambda loop: loop.sim.servos.silence(3),
        "servo j3 fault (over-current)": lambda loop: loop.sim.servos.inject_fault(3, mit.ServoStatus.OVER_CURRENT),
        "servo j3 over-temperature (80 degC)": lambda loop: loop.sim.servos.set_temperature(3, t_rotor=80.0),
        "servo j3 malformed replies": lambda loop: loop.sim.servos.send_malformed(3, "short", count=1000),
        "servo j3 replies 0.2 s late": lambda loop: loop.sim.servos.delay_replies(3, 0.2, count=1000),
        "servo j3 replies on a wrong id": lambda loop: loop.sim.servos.reply_on(3, 0x30),
        "one lost reply (j3)": lambda loop: loop.sim.servos.drop_replies(3, count=1),
        "register drift: PMAX of j5 doubled": pmax,
        "controller output NaN": nan_output,
        "camera lost": lambda loop: loop.camera.close(),
        "SIGTERM (a normal stop)": lambda loop: signal.raise_signal(signal.SIGTERM),
    }  # fmt: skip


def run_fault(name: str, inject: Callable, at: int, folder: Path) -> dict:
    from snaketrack.deploy.deploy_cli import DeployArgs, build_and_run
    from snaketrack.hardware import mit_protocol as mit

    can_log = folder / f"{abs(hash(name))}.log"
    args = DeployArgs(bus="sim", realtime=False, camera_size=(320, 200), ramp_s=RAMP_S, policy="baseline",
                      duration=at * PERIOD_S + 5.0, record=False, can_log=can_log, quiet=True,
                      search_timeout_s=float("inf"))  # fmt: skip
    ramp = round(RAMP_S / PERIOD_S)
    injected = {}

    def on_tick(loop, k, phase):
        if phase == 1 and k == ramp + at and not injected:
            injected["k"] = k
            inject(loop)

    summary, code = build_and_run(args, on_tick=on_tick)
    disabled = set()
    for line in can_log.read_text().splitlines():
        cid, data = line.split()[2].split("#")
        if bytes.fromhex(data) == mit.DISABLE_FRAME:
            disabled.add(int(cid, 16))
    k = injected.get("k", -1)
    return {
        "fault": name,
        "to_stop": summary["stop_tick"] - k if k >= 0 else None,
        "to_torque_off": summary["torque_off_tick"] - summary["stop_tick"],
        "exit": code,
        "all_disabled": disabled >= set(range(1, 9)),
        "reason": summary["stop_reason"],
    }


def table(rows: list[dict], at: int) -> str:
    lines = [
        f"| fault (injected at run tick {at}) | ticks to stop | ticks stop to torque off | exit code | "
        "every joint disabled | stop reason |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["exit"] == 0 and r["reason"] == "duration reached":
            r = {**r, "to_stop": "no stop: tolerated, the run went to its end"}
        reason = r["reason"] if len(r["reason"]) <= 110 else r["reason"][:107] + "..."
        lines.append(f"| {r['fault']} | {r['to_stop'] if r['to_stop'] is not None else 'no stop'} | "
                     f"{r['to_torque_off']} | {r['exit']} | {'yes' if r['all_disabled'] else 'NO'} | "
                     f"{reason.replace('|', '/')} |")  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--at", type=int, default=40, help="run tick the fault is injected at")
    ap.add_argument("--out", type=Path, default=None, help="also write the table to this Markdown file")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, inject in _faults().items():
            rows.append(run_fault(name, inject, a.at, Path(tmp)))
            print(f"{name}: {rows[-1]['to_stop']} ticks to stop, exit {rows[-1]['exit']}", flush=True)
    text = table(rows, a.at)
    print(text)
    if a.out is not None:
        a.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
