"""The exported policy file: an ONNX graph plus the metadata that says what interface it speaks.

The exporter (``snaketrack export``) writes, as ONNX ``metadata_props`` (string key -> string value):

===================  ======================================================================
key                  value
===================  ======================================================================
snaketrack.format    "1"
interface            the policy interface as canonical JSON (``PolicyInterface.to_json()``)
interface_hash       its hash (``PolicyInterface.hash``)
env_id               "SnakeTracking-v0"
control_period_s     the control period, e.g. "0.05"
action_mapping       JSON: {"low", "high", "scale_rad_per_unit", "output": "radians"}
train_config         JSON of the training config
steps_trained        environment steps trained
code_version         snaketrack version (and git commit when known)
exported_at          ISO 8601 UTC time of export
===================  ======================================================================

Graph contract: one input ``obs`` (float32, batch x obs_size: 49; 58 for the speed-loop interface; 85 for the
gait interface), one output ``actions`` (float32, batch x 8, joint targets in radians), with normalization,
deterministic mean, clipping and scaling (or the gait generator) inside; a gait-interface graph also has the
output ``gait_command`` (float32, batch x 2: the gait's level and bias, fed back as runner state).

The deploy loop calls :func:`load_policy_metadata` and :func:`supported_interface` and refuses a file whose
interface is not one of :data:`snaketrack.interface.SUPPORTED_INTERFACES`.
"""

from __future__ import annotations

import json
from pathlib import Path

from snaketrack.interface import PAPER_INTERFACE, RETIRED_INTERFACES, SUPPORTED_INTERFACES, PolicyInterface

FORMAT_VERSION = "1"
INPUT_NAME = "obs"
OUTPUT_NAME = "actions"
GAIT_OUTPUT_NAME = "gait_command"
"""A gait-interface graph's second output: the gait's level and bias this tick (batch x 2), runner state."""
SHIPPED_POLICY = Path(__file__).resolve().parent / "policies" / "default.onnx"
"""The policy this package ships (``make policy`` makes it)."""

REQUIRED_KEYS = ("snaketrack.format", "interface", "interface_hash", "env_id", "control_period_s")


class PolicyFileError(ValueError):
    """The policy file cannot be used: missing, unreadable, not ONNX, or without snaketrack metadata."""


class PolicyInterfaceMismatch(PolicyFileError):
    """The policy was exported for a different observation/action interface than this code speaks."""


def load_policy_metadata(path: str | Path) -> dict[str, str]:
    """The snaketrack metadata of an ONNX policy file, without loading the weights into a runtime.

    Raises PolicyFileError naming the problem and what to do.
    """
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f"policy file {path} does not exist; export one with `snaketrack export`")
    import onnx

    try:
        model = onnx.load(str(path), load_external_data=False)
    except Exception as err:  # onnx raises DecodeError, ValueError, ... depending on the corruption
        raise PolicyFileError(
            f"{path} is not a readable ONNX file ({type(err).__name__}: {err}); re-export it"
        ) from err
    meta = {p.key: p.value for p in model.metadata_props}
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise PolicyFileError(
            f"{path} lacks snaketrack metadata ({', '.join(missing)}): it was not made by `snaketrack export`"
        )
    if meta["snaketrack.format"] != FORMAT_VERSION:
        raise PolicyFileError(
            f"{path} has policy file format {meta['snaketrack.format']!r}; this code reads {FORMAT_VERSION!r}"
        )
    return meta


def check_policy_interface(meta: dict[str, str], interface: PolicyInterface = PAPER_INTERFACE) -> None:
    """Raise PolicyInterfaceMismatch unless the file's interface is exactly this code's."""
    if meta.get("interface_hash") == interface.hash and meta.get("interface") == interface.to_json():
        return
    try:
        theirs = json.loads(meta.get("interface", "{}"))
    except json.JSONDecodeError:
        theirs = {}
    ours = interface.to_dict()
    retired = RETIRED_INTERFACES.get(meta.get("interface_hash", ""))
    if retired is not None:
        raise PolicyInterfaceMismatch(
            f"policy made for the retired interface {meta.get('interface_hash')} (this code speaks "
            f"{interface.hash}): {retired}"
        )
    diffs = [f"{k}: file {theirs.get(k)!r} vs code {ours[k]!r}" for k in ours if theirs.get(k) != ours[k]]
    raise PolicyInterfaceMismatch(
        f"policy interface mismatch (file hash {meta.get('interface_hash')}, code hash {interface.hash}): "
        + ("; ".join(diffs) if diffs else "interface JSON differs")
        + ". Retrain or re-export the policy with this version of snaketrack."
    )


def supported_interface(meta: dict[str, str]) -> PolicyInterface:
    """The interface of :data:`snaketrack.interface.SUPPORTED_INTERFACES` that the file's metadata names;
    otherwise raises PolicyInterfaceMismatch as :func:`check_policy_interface` does (its differences from the
    default interface, or why a retired one cannot run)."""
    interface = SUPPORTED_INTERFACES.get(meta.get("interface_hash", ""))
    check_policy_interface(meta, PAPER_INTERFACE if interface is None else interface)
    return interface


HEAD_SPEED_SOURCE_DEFAULT = "velocimeter"
"""The head-speed source of a policy whose training config does not name one (every file made before the
option existed trained on the simulator's velocimeter)."""


def trained_head_speed(meta: dict[str, str]) -> str:
    """The head-speed source a policy was trained on ("kinematic" or "velocimeter"), from its train_config;
    the deploy loop on the simulated robot and the evaluation give it the same source by default."""
    try:
        config = json.loads(meta.get("train_config") or "{}")
    except json.JSONDecodeError:
        return HEAD_SPEED_SOURCE_DEFAULT
    return (
        str(config.get("head_speed", HEAD_SPEED_SOURCE_DEFAULT))
        if isinstance(config, dict)
        else HEAD_SPEED_SOURCE_DEFAULT
    )


ORIGIN_LEARNED = "learned"
"""A policy that PPO trained from random weights: no demonstrations, no behaviour-cloning anchor."""
ORIGIN_CLONE = "clone"
"""A policy that began as a behaviour clone of demonstrations, or was anchored to them."""
ORIGIN_WARM_START = "warm start"
"""A policy whose training started from another policy's weights (what made those is not recorded)."""


def policy_origin(meta: dict[str, str]) -> str:
    """How the policy of a file was made, from its train_config: :data:`ORIGIN_CLONE` (demonstrations, a
    clone, an anchor), :data:`ORIGIN_WARM_START` (started from other weights) or :data:`ORIGIN_LEARNED`."""
    try:
        config = json.loads(meta.get("train_config") or "{}")
    except json.JSONDecodeError:
        config = {}
    if not isinstance(config, dict):
        config = {}
    if "pretrain" in config or config.get("bc_demonstrations"):
        return ORIGIN_CLONE
    if config.get("init_policy") or config.get("init_onnx"):  # a resumed run goes on with its own weights
        return ORIGIN_WARM_START
    return ORIGIN_LEARNED


def policy_metadata(
    interface: PolicyInterface = PAPER_INTERFACE, train_config: dict | None = None, steps_trained: int = 0
) -> dict[str, str]:
    """The metadata the exporter writes for `interface` (see the table in the module docstring)."""
    import datetime
    import subprocess

    from snaketrack import __version__

    version = __version__
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()  # fmt: skip
        if commit:
            version += f"+g{commit}"
    except (OSError, subprocess.SubprocessError):
        pass
    return {
        "snaketrack.format": FORMAT_VERSION,
        "interface": interface.to_json(),
        "interface_hash": interface.hash,
        "env_id": interface.env_id,
        "control_period_s": repr(interface.control_period_s),
        "action_mapping": json.dumps(
            {
                "low": interface.action_low,
                "high": interface.action_high,
                "scale_rad_per_unit": interface.action_scale,
                "output": "radians",
            }
        ),  # fmt: skip
        "train_config": json.dumps(train_config or {}, sort_keys=True),
        "steps_trained": str(int(steps_trained)),
        "code_version": version,
        "exported_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def attach_metadata(onnx_model, meta: dict[str, str]) -> None:
    """Write `meta` into an ``onnx.ModelProto``'s metadata_props, replacing keys already there."""
    keep = [p for p in onnx_model.metadata_props if p.key not in meta]
    del onnx_model.metadata_props[:]
    onnx_model.metadata_props.extend(keep)
    for k, v in meta.items():
        entry = onnx_model.metadata_props.add()
        entry.key, entry.value = k, v
