"""``snaketrack inspect RECORDING``: summary, CSV and plots of a deploy recording, read with rerun's own API.

Needs rerun's dataframe reader, ``rerun-sdk[catalog]`` (pyarrow, datafusion, pandas; about 370 MB), which
the robot-side install leaves out: ``pip install 'snaketrack[inspect]'``.

Reads with ``rerun.chunk.RrdReader(path).stream().collect()``, which reads a recording without rerun's
footer (its chunk manifest): the recorder writes none, so that memory stays flat in long runs
(:mod:`snaketrack.deploy.recording`), and a killed run's file ends anywhere (``RrdReader.store()`` and
``rerun rrd verify`` refuse both). ``rerun rrd optimize -o fixed.rrd RUN.rrd`` adds the footer (and repairs
a killed run's file). View a recording with ``rerun FILE`` (desktop) or
``rerun --web-viewer --bind 127.0.0.1 FILE`` (browser, served from this machine only).
"""

from __future__ import annotations

import json
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from snaketrack.deploy.loop import LATE_TOLERANCE_S
from snaketrack.deploy.output_paths import check_output_path
from snaketrack.deploy.recording import SCALAR_ENTITIES
from snaketrack.deploy.tick_journal import journal_path, read_journal
from snaketrack.metrics import tracking_summary
from snaketrack.usage import UsageError

EXAMPLES = """examples:
  snaketrack inspect logs/deploy_sim_random_gait_equation_20261216T180000.rrd
  snaketrack inspect RUN.rrd --csv run.csv --plot run.png   # a CSV row per tick, a PNG of the run
  snaketrack inspect RUN.rrd --json                         # the summary as JSON

exit codes:
  0  read
  2  not a readable recording, or an output path that cannot be written or that exists
     (pass --overwrite to replace it)

repair a truncated recording (the disk filled, a copy cut short) for the viewer:
  rerun rrd optimize -o fixed.rrd broken.rrd"""

EVENT_LEVELS = ("INFO", "DEBUG", "TRACE")
"""/faults levels that are events, not faults: a normal stop and its torque-off, a target found again."""
PLOT_SUFFIXES = (".png", ".pdf", ".svg")
"""File types --plot writes (matplotlib picks the format by the suffix)."""
REPAIR_HINT = "try repairing it with: rerun rrd optimize -o fixed.rrd broken.rrd"


class RecordingError(ValueError):
    """The file is not a readable deploy recording; the message says why and what to try."""


@dataclass(frozen=True)
class InspectArgs:
    """Summarize a deploy recording: what ran, timing, faults, tracking; optionally a CSV and a plot."""

    recording: tyro.conf.Positional[Path]
    """The .rrd file written by `snaketrack deploy`."""
    csv: Path | None = None
    """Write one row per tick to this CSV: tick, time_s, then every scalar, named by the policy interface's
    fields (obs_joint_pos_1, ...) and the joint names (joints_measured_j1, ...)."""
    plot: Path | None = None
    """Save a PNG with timing, joints and (simulated) tracking to this path (needs matplotlib)."""
    json: bool = False
    """Print the summary as JSON."""
    overwrite: bool = False
    """Replace an existing --csv or --plot file; without it an existing file is refused (exit 2) and left
    as it was."""


def read_recording(
    path: str | Path,
) -> tuple[dict, dict[str, np.ndarray], list[tuple[int, str, str]], dict | None]:
    """(info, columns, faults, stored summary) of a recording.

    columns: "tick" (N,) and one (N, k) float array per scalar entity (NaN where a tick lacks it);
    faults: (tick, level, text) in order.
    """
    import rerun.chunk as rc

    path = Path(path)
    size = path.stat().st_size
    if size == 0:
        raise RecordingError(
            f"{path} is empty (0 bytes): not a recording (did the run fail before it started?)"
        )
    with open(path, "rb") as f:
        magic = f.read(4)
    if magic != b"RRF2":
        raise RecordingError(f"{path} is not a rerun recording (.rrd): it starts with {magic!r}, not b'RRF2'")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer": none is written (see the module docstring)
            store = rc.RrdReader(str(path)).stream().collect()
    except (RuntimeError, ValueError, OSError) as err:
        raise RecordingError(f"{path} ({size} bytes) is truncated or damaged: {err}. {REPAIR_HINT}") from err

    def static_doc(entity: str) -> dict | None:
        tab = store.reader(index=None, contents=entity).to_arrow_table()
        col = f"{entity}:TextDocument:text"
        if tab.num_rows == 0 or col not in tab.column_names:
            return None
        value = tab.column(col)[0].as_py()
        return json.loads(value[0]) if value else None

    info = static_doc("/run/info") or {}
    summary = static_doc("/run/summary")
    tab = store.reader(index="tick", contents=list(SCALAR_ENTITIES)).to_arrow_table()
    ticks = (
        np.asarray(tab.column("tick").to_numpy(zero_copy_only=False), dtype=np.int64)
        if tab.num_rows
        else np.zeros(0, np.int64)
    )
    order = np.argsort(ticks)
    columns: dict[str, np.ndarray] = {"tick": ticks[order]}
    if "time" in tab.column_names and tab.num_rows:
        # the loop's time (a duration timeline) as seconds; NaN where a row has none
        t = tab.column("time").cast("int64").to_numpy(zero_copy_only=False)
        null = np.asarray(tab.column("time").is_null().to_numpy(zero_copy_only=False), bool)
        secs = np.where(null, np.nan, np.asarray(t, dtype=float) * 1e-9)
        columns["time_s"] = secs[order]
    for entity in SCALAR_ENTITIES:
        name = f"{entity}:Scalars:scalars"
        if name not in tab.column_names:
            continue
        rows = tab.column(name).to_pylist()
        width = max((len(r) for r in rows if r), default=1)
        arr = np.full((len(rows), width), np.nan)
        for i, r in enumerate(rows):
            if r:
                arr[i, : len(r)] = r
        columns[entity] = arr[order]
    faults = []
    try:
        ftab = store.reader(index="fault", contents="/faults").to_arrow_table()
    except ValueError:  # no fault was ever logged (e.g. a killed run): the timeline does not exist
        ftab = None
    if ftab is not None and ftab.num_rows and "/faults:TextLog:text" in ftab.column_names:
        levels = (
            ftab.column("/faults:TextLog:level").to_pylist()
            if "/faults:TextLog:level" in ftab.column_names
            else [None] * ftab.num_rows
        )
        for k, lv, txt in zip(
            ftab.column("tick").to_pylist(),
            levels,
            ftab.column("/faults:TextLog:text").to_pylist(),
            strict=True,
        ):
            for j, t in enumerate(txt or []):
                faults.append((int(k), (lv or ["INFO"])[min(j, len(lv or ["INFO"]) - 1)], t))
    added = _add_journal_ticks(path, columns)
    if added:
        faults.append((int(columns["tick"][-1]), "WARN", f"{added} last ticks read from {journal_path(path).name} "
                       "(the run was killed before the recording had them)"))  # fmt: skip
    return info, columns, faults, summary


def _add_journal_ticks(path: Path, columns: dict[str, np.ndarray]) -> int:
    """Append to ``columns`` the ticks of the recording's write-ahead journal (a killed run's; see
    :mod:`snaketrack.deploy.tick_journal`) that the recording lacks. Returns how many were added."""
    jp = journal_path(path)
    if not jp.is_file():
        return 0
    try:
        records = read_journal(jp)
    except (OSError, ValueError):
        return 0
    last = int(columns["tick"].max()) if columns["tick"].size else -(2**31)
    new = [r for r in records if r[0] > last]
    if not new:
        return 0
    n_old, n_new = columns["tick"].size, len(new)
    columns["tick"] = np.concatenate([columns["tick"], np.array([r[0] for r in new], dtype=np.int64)])
    if "time_s" in columns or n_old == 0:
        old = columns.get("time_s", np.zeros(0))
        columns["time_s"] = np.concatenate([old, np.array([r[1] for r in new])])
    for entity in SCALAR_ENTITIES:
        widths = [r[2][entity].size for r in new if entity in r[2]]
        if entity in columns:
            widths.append(columns[entity].shape[1])
        if not widths:
            continue
        width = max(widths)
        arr = np.full((n_old + n_new, width), np.nan)
        if entity in columns:
            arr[:n_old, : columns[entity].shape[1]] = columns[entity]
        for i, (_, _, values) in enumerate(new):
            if entity in values:
                arr[n_old + i, : values[entity].size] = values[entity]
        columns[entity] = arr
    return n_new


def summarize_recording(
    info: dict, columns: dict[str, np.ndarray], faults: list, stored: dict | None
) -> dict:
    """The numbers ``inspect`` prints, computed from the per-tick data (not copied from the stored summary)."""
    phase = columns.get("/loop/phase")
    real = columns["tick"] >= 0  # tick -1 is the recorder's warm-up log
    run = np.zeros(len(columns["tick"]), bool) if phase is None else (phase[:, 0] == 1) & real
    period = float(info.get("period_s", 0.05))
    out = {"what": info, "ticks": int(run.sum()), "ramp_ticks": int(((phase[:, 0] == 0) & real).sum()) if phase is not None else 0,
           "duration_s": float(run.sum() * period), "rate_hz": 1.0 / period, "complete": stored is not None}  # fmt: skip
    comp = columns.get("/loop/compute_ms")
    if comp is not None and run.any():
        c = comp[run, 0]
        c = c[np.isfinite(c)]
        out.update(latency_ms_p50=float(np.percentile(c, 50)), latency_ms_p99=float(np.percentile(c, 99)),
                   latency_ms_max=float(c.max()))  # fmt: skip
        for part in ("preprocess", "inference", "bus", "log", "reply_wait", "gc"):
            col = columns.get(f"/loop/{part}_ms")
            if col is not None:
                out[f"{part}_ms_p50"] = float(np.nanpercentile(col[run, 0], 50))
    tick = columns.get("/loop/tick_ms")
    if tick is not None and run.any():
        out["tick_ms_p99"] = float(np.nanpercentile(tick[run, 0], 99))
    if "/loop/overrun" in columns:
        out["overruns"] = int(np.nansum(columns["/loop/overrun"][run, 0]))
    if "/loop/late_ms" in columns:
        out["late_ticks"] = int((columns["/loop/late_ms"][run, 0] > 1000 * LATE_TOLERANCE_S).sum())
    temperature = columns.get("/joints/temperature_c")
    if temperature is not None and run.any() and np.isfinite(temperature[run]).any():
        hottest = np.nanmax(temperature[run], axis=0)  # per joint (degC)
        out["temperature_c_max"] = float(np.nanmax(hottest))
        out["temperature_c_max_joint"] = int(np.nanargmax(hottest))
    # faults (ERROR, WARN: a fault stop, a servo, a lost target) apart from events (INFO: a normal stop, the
    # torque going off after it, a target found again)
    out["faults"] = [f"tick {k} {lv}: {t}" for k, lv, t in faults if lv.upper() not in EVENT_LEVELS]
    out["events"] = [f"tick {k}: {t}" for k, lv, t in faults if lv.upper() in EVENT_LEVELS]
    if "/sim/distance" in columns and run.any():
        d = columns["/sim/distance"][run, 0]
        b = np.radians(columns["/sim/bearing_deg"][run, 0])
        out["tracking"] = tracking_summary(d, b)
    return out


ENTITY_UNITS = {
    "/policy/action": "rad", "/joints/commanded": "rad", "/joints/measured": "rad", "/joints/velocity": "rad_s",
    "/joints/temperature_c": "", "/sim/distance": "m", "/sim/bearing_deg": "", "/sim/ate": "",
    "/loop/phase": "", "/loop/mode": "", "/loop/overrun": "", "/loop/log_queue": "items",
}  # fmt: skip
"""The unit each CSV column name ends with (entities ending in _ms, _c or _deg already say theirs; phase,
mode and overrun are codes, the ATE is unitless)."""
OBS_UNITS = {"joint_pos": "rad", "joint_vel": "rad_s", "head_speed": "m_s", "previous_command": "action"}
"""Units of the observation fields (the camera row and the loop integral are unitless, in [0, 1])."""


def _with_unit(name: str, unit: str) -> str:
    return f"{name}_{unit}" if unit else name


def column_names(entity: str, width: int, info: dict) -> list[str]:
    """CSV column names of one scalar entity: the interface's field names for the observation, the joint
    names for joint-sized entities, the entity's path otherwise; each ends with its unit (rad, rad_s, m,
    m_s, ms, c, deg) where it has one."""
    from snaketrack.interface import PAPER_INTERFACE

    base = entity.strip("/").replace("/", "_")
    if entity == "/policy/obs":
        names = info.get("obs_names") or [
            n for f in PAPER_INTERFACE.fields
            for n in ([f.name] if f.size == 1 else [f"{f.name}_{i + 1}" for i in range(f.size)])
        ]  # fmt: skip
        if len(names) == width:
            return [
                _with_unit(f"obs_{n}", next((u for f, u in OBS_UNITS.items() if n.startswith(f)), ""))
                for n in names
            ]
    unit = ENTITY_UNITS.get(entity, "")
    joints = info.get("joint_names") or [f"j{i + 1}" for i in range(PAPER_INTERFACE.num_joints)]
    if width == len(joints) and width > 1:
        return [_with_unit(f"{base}_{j}", unit) for j in joints]
    return [_with_unit(base, unit)] if width == 1 else [_with_unit(f"{base}_{i}", unit) for i in range(width)]


def write_csv(path: Path, columns: dict[str, np.ndarray], info: dict | None = None) -> None:
    """One row per tick: tick, time_s (the loop's time), then every scalar entity (see column_names)."""
    info = info or {}
    n = len(columns["tick"])
    names = ["tick", "time_s"]
    data = [columns["tick"][:, None].astype(float), columns.get("time_s", np.full(n, np.nan))[:, None]]
    for entity, arr in columns.items():
        if entity in ("tick", "time_s"):
            continue
        names += column_names(entity, arr.shape[1], info)
        data.append(arr)
    keep = columns["tick"] >= 0  # recordings made before the warm-up moved off the file have a tick -1 row
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, np.hstack(data)[keep], delimiter=",", header=",".join(names), comments="", fmt="%.6g")


def plot(
    path: Path, columns: dict[str, np.ndarray], title: str, joint_names: list[str] | None = None
) -> None:
    """A PNG (or PDF, SVG) of the run against loop time: compute, the measured and commanded joints (a
    legend names the joints), and for the simulated robot the distance to the target with the 4 m it
    should hold, the bearing error and the running ATE."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from snaketrack.metrics import DESIRED_DISTANCE

    t = columns.get("time_s", columns["tick"] * 0.05)
    panels = [("/loop/compute_ms", "compute (ms)"), ("/joints/measured", "measured joints (rad)"),
              ("/joints/commanded", "commanded joints (rad)"), ("/sim/distance", "distance (m)"),
              ("/sim/bearing_deg", "bearing error (deg)"), ("/sim/ate", "running ATE")]  # fmt: skip
    panels = [(e, lab) for e, lab in panels if e in columns]
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.2 * len(panels)), sharex=True)
    for ax, (entity, label) in zip(np.atleast_1d(axes), panels, strict=True):
        values = columns[entity]
        names = joint_names if joint_names and values.shape[1] == len(joint_names) else None
        for i in range(values.shape[1]):
            ax.plot(t, values[:, i], lw=0.8, label=names[i] if names else None)
        if names:
            ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, frameon=False)
        if entity == "/sim/distance":
            ax.axhline(DESIRED_DISTANCE, color="k", lw=0.8, ls="--", label=f"{DESIRED_DISTANCE:g} m to hold")
            ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, frameon=False)
        if entity == "/sim/bearing_deg":
            ax.axhline(0.0, color="k", lw=0.8, ls="--")
        ax.set_ylabel(label)
    np.atleast_1d(axes)[-1].set_xlabel("loop time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def format_report(s: dict, path: Path) -> str:
    w = s["what"]
    lines = [
        f"recording  {path}{'' if s['complete'] else '  (incomplete: the run was killed; repair for the viewer with rerun rrd optimize)'}",
        f"ran        {w.get('controller')} on bus {w.get('bus')}, camera {w.get('camera')}, track {w.get('track', '-')}"
        f" (pace {w.get('pace', '-')})",
        f"ticks      {s['ticks']} run + {s['ramp_ticks']} ramp = {s['duration_s']:.2f} s at {s['rate_hz']:.0f} Hz",
    ]
    if "latency_ms_p50" in s:
        with_replies = f"; with the reply wait p99 {s['tick_ms_p99']:.2f} ms" if "tick_ms_p99" in s else ""
        lines.append(f"latency    p50 {s['latency_ms_p50']:.2f} ms, p99 {s['latency_ms_p99']:.2f} ms, max {s['latency_ms_max']:.2f} ms"
                     f" (frame to CAN frames out){with_replies}; overruns {s.get('overruns', 0)}, late ticks {s.get('late_ticks', 0)}")  # fmt: skip
    if "temperature_c_max" in s:
        joints = w.get("joint_names") or []
        j = s["temperature_c_max_joint"]
        name = joints[j] if j < len(joints) else f"j{j + 1}"
        lines.append(f"servos     hottest {s['temperature_c_max']:.1f} degC ({name})")
    lines.append("faults     " + ("\n           ".join(s["faults"]) if s["faults"] else "none"))
    if s.get("events"):
        lines.append("events     " + "\n           ".join(s["events"]))
    if "tracking" in s:
        tr = s["tracking"]
        lines.append(f"tracking   ATE {tr['ate']:.4f}, distance {tr['distance_mean']:.2f} +- {tr['distance_std']:.2f} m "
                     f"[{tr['distance_min']:.2f}, {tr['distance_max']:.2f}]")  # fmt: skip
    lines.append(f"view       rerun {path}   or   rerun --web-viewer --bind 127.0.0.1 {path}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(InspectArgs, args=argv, prog="snaketrack inspect",
                    description=f"{InspectArgs.__doc__}\n\n{EXAMPLES}")  # fmt: skip
    if not args.recording.is_file():
        print(f"snaketrack inspect: no such recording {args.recording}", file=sys.stderr)
        return 2
    outputs = (("--csv", args.csv, (".csv",)), ("--plot", args.plot, PLOT_SUFFIXES))
    try:
        for flag, out, suffixes in outputs:
            if out is not None:
                check_output_path(out, flag, overwrite=args.overwrite, suffixes=suffixes)
    except UsageError as err:
        print(f"snaketrack inspect: {err}", file=sys.stderr)
        return 2
    if args.csv is not None and args.plot is not None and args.csv.resolve() == args.plot.resolve():
        print("snaketrack inspect: --csv and --plot name the same file; give each its own", file=sys.stderr)
        return 2
    try:
        import datafusion  # noqa: F401 - rerun's dataframe reader needs it
    except ModuleNotFoundError:
        print("snaketrack inspect: reading recordings needs rerun's dataframe reader (rerun-sdk[catalog]); "
              "install it with: pip install 'snaketrack[inspect]'", file=sys.stderr)  # fmt: skip
        return 2
    try:
        info, columns, faults, stored = read_recording(args.recording)
    except RecordingError as err:
        print(f"snaketrack inspect: {err}", file=sys.stderr)
        return 2
    s = summarize_recording(info, columns, faults, stored)
    print(json.dumps(s, indent=1, default=str) if args.json else format_report(s, args.recording))
    try:
        if args.csv:
            write_csv(args.csv, columns, info)
            print(f"csv        {args.csv}")
        if args.plot:
            plot(
                args.plot,
                columns,
                f"{info.get('controller')} {info.get('track', '')}",
                info.get("joint_names"),
            )
            print(f"plot       {args.plot}")
    except OSError as err:
        print(f"snaketrack inspect: cannot write the output: {err}", file=sys.stderr)
        return 2
    return 0
