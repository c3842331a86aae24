"""The exported ONNX policy as a :class:`~snaketrack.controller.Controller`.

:class:`OnnxPolicyController` takes the file's interface from its metadata, one of the interfaces this code
speaks (:func:`snaketrack.policy_file.supported_interface`), runs it with onnxruntime (CPU, one thread) and
builds the observation with that interface's
:meth:`~snaketrack.interface.PolicyInterface.pack_observation` from a :class:`~snaketrack.controller.Sensed`
bundle: joint angles and velocities from servo feedback, the head speed, the previous command when the
interface has it, and the target row ``coverage_row(sensed.mask(colour_model))`` (the camera frame through the
calibrated classifier), the row's average when the interface observes it, and for a gait-interface file the
gait's phase, level and bias
(:class:`~snaketrack.interface.GaitRunner`, fed back from the graph's ``gait_command`` output). The graph's
output is already in joint radians (normalisation, clipping and scaling, or the gait generator, are inside
the graph), so it is returned as is. The evaluation (``snaketrack eval --policy``)
passes the ray-cast row's coverage as ``target_mask``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from snaketrack.calibration_file import default_colour_model
from snaketrack.colour_model import ColourModel, coverage_row, extract_target_row
from snaketrack.controller import PacedLoopIntegral, Sensed
from snaketrack.interface import PAPER_INTERFACE, RETIRED_INTERFACES, GaitRunner, PolicyInterface, RowAverages
from snaketrack.policy_file import (
    GAIT_OUTPUT_NAME,
    INPUT_NAME,
    OUTPUT_NAME,
    PolicyFileError,
    check_policy_interface,
    load_policy_metadata,
    supported_interface,
    trained_head_speed,
)


class OnnxPolicyController:
    """An exported policy file behind the Controller protocol.

    Args:
        path: the .onnx file written by ``snaketrack export``.
        colour_model: the per-pixel target classifier (from the calibration file).
        interface: the interface the file must speak; None: whichever of
            :data:`snaketrack.interface.SUPPORTED_INTERFACES` its metadata names (a file of any other is
            refused). With the previous command among its inputs the runner feeds back its own last output
            (or what :meth:`commanded` was told) and forgets it at :meth:`reset`.
        allow_retired_interface: run a file of a retired interface (same sizes, other meaning) anyway: only
            for a demonstrator in training whose actions start a fine-tune, never on a robot.
    Raises:
        PolicyInterfaceMismatch: the file was exported for another observation/action interface.
        PolicyFileError: missing, corrupt, not made by the exporter, or with the wrong input/output shape.

    Attributes:
        last_obs: the last observation, float32 (obs_size,).
        last_timing: (preprocessing s, inference s) of the last ``act``.
    """

    def __init__(
        self,
        path: str | Path,
        colour_model: ColourModel | None = None,
        interface: PolicyInterface | None = None,
        allow_retired_interface: bool = False,
    ):
        import onnxruntime as ort

        self.path = Path(path)
        self.colour_model = colour_model if colour_model is not None else default_colour_model()
        self.metadata = load_policy_metadata(self.path)
        if allow_retired_interface and self.metadata.get("interface_hash") in RETIRED_INTERFACES:
            interface = PAPER_INTERFACE if interface is None else interface
        elif interface is None:
            interface = supported_interface(self.metadata)
        else:
            check_policy_interface(self.metadata, interface)
        self.interface = interface
        self.name = f"onnx:{self.path.stem}"
        self.head_speed_source = trained_head_speed(self.metadata)
        """The head-speed source the policy was trained on (:func:`snaketrack.policy_file.trained_head_speed`)."""
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(
                str(self.path), sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as err:  # onnxruntime raises its own Fail/InvalidGraph/... types
            raise PolicyFileError(
                f"{self.path}: onnxruntime cannot load the graph ({err}); re-export it"
            ) from err
        self._check_signature()
        self.last_obs = np.zeros(interface.obs_size, dtype=np.float32)
        self.last_timing = (0.0, 0.0)
        self._previous_command = np.zeros(interface.num_joints, dtype=np.float32)
        self._loop_integral = PacedLoopIntegral(interface) if interface.loop_integral else None
        self.gait = GaitRunner(interface) if interface.gait is not None else None
        """The gait generator's runner state (phase, level, bias) of a gait-interface file, else None."""
        self.row_averages = RowAverages(interface)
        """The runner state of the row averages the file observes (none for most interfaces)."""

    def _check_signature(self) -> None:
        n_obs, n_act = self.interface.obs_size, self.interface.num_joints
        inputs = {i.name: i for i in self.session.get_inputs()}
        outputs = {o.name: o for o in self.session.get_outputs()}
        gait_output = self.interface.gait is not None
        if gait_output and GAIT_OUTPUT_NAME not in outputs:
            raise PolicyFileError(
                f"{self.path}: graph has outputs {list(outputs)}; a gait-interface policy also outputs "
                f"{GAIT_OUTPUT_NAME!r} (the gait's level and bias); re-export it with `snaketrack export`"
            )
        if list(inputs) != [INPUT_NAME] or OUTPUT_NAME not in outputs:
            raise PolicyFileError(
                f"{self.path}: graph has inputs {list(inputs)} and outputs {list(outputs)}; the policy file "
                f"contract is one input {INPUT_NAME!r} and an output {OUTPUT_NAME!r}"
            )

        def last_dim(arg) -> object:
            return arg.shape[-1] if arg.shape else None

        i, o = inputs[INPUT_NAME], outputs[OUTPUT_NAME]
        if (
            last_dim(i) != n_obs
            or last_dim(o) != n_act
            or i.type != "tensor(float)"
            or o.type != "tensor(float)"
        ):
            raise PolicyFileError(
                f"{self.path}: {INPUT_NAME} is {i.type} {i.shape} and {OUTPUT_NAME} is {o.type} {o.shape}; "
                f"expected float32 (batch, {n_obs}) -> (batch, {n_act})"
            )
        probe = self.session.run([OUTPUT_NAME], {INPUT_NAME: np.zeros((1, n_obs), np.float32)})[0]
        if probe.shape != (1, n_act):
            raise PolicyFileError(
                f"{self.path}: a (1, {n_obs}) observation gave actions of shape {probe.shape}"
            )

    def reset(self) -> None:
        """Forget the previous command, the loop integral, the row average and the gait's state (the exported MLP itself has
        no state)."""
        self._previous_command[:] = 0.0
        if self._loop_integral is not None:
            self._loop_integral.reset()
        if self.gait is not None:
            self.gait.reset()
        self.row_averages.reset()

    @property
    def loop_integral(self) -> float:
        """The paced speed loop's integral (rad) after the latest observed row (0 unless the interface
        observes it)."""
        return 0.0 if self._loop_integral is None else self._loop_integral.value

    def commanded(self, joint_targets_rad: np.ndarray) -> None:
        """Record the joint targets (rad, (num_joints,)) actually sent this tick, when they are not the
        policy's own (the deploy loop's target search): a policy that observes its previous command is given
        what the servos were last told. :meth:`act` records its own targets."""
        self._previous_command[:] = self.interface.joint_targets_to_action(joint_targets_rad)

    def observation(self, sensed: Sensed) -> np.ndarray:
        """The policy's observation from `sensed`, float32 (obs_size,). With the loop integral observed, each
        call is a tick: it advances the integral on this row."""
        row = (
            coverage_row(sensed.target_mask, self.interface.camera)
            if sensed.target_mask is not None
            else extract_target_row(sensed.frame_bgr, self.colour_model, self.interface.camera)
        )
        parts = {
            "joint_pos": sensed.joint_pos,
            "joint_vel": sensed.joint_vel,
            "head_speed": sensed.head_speed,
            "target_row": row,
        }
        if self.interface.previous_command:
            parts["previous_command"] = self._previous_command
        if self._loop_integral is not None:
            parts["loop_integral"] = self._loop_integral.update(row)
        parts.update(self.row_averages.update(row))
        if self.gait is not None:
            parts.update(self.gait.observation_parts())
        return self.interface.pack_observation(parts)

    def act(self, sensed: Sensed) -> np.ndarray:
        """Joint targets (rad), float64 (num_joints,)."""
        t0 = time.perf_counter()
        obs = self.observation(sensed)
        t1 = time.perf_counter()
        targets = self.act_on_observation(obs)
        t2 = time.perf_counter()
        self.commanded(targets)
        self.last_obs = obs
        self.last_timing = (t1 - t0, t2 - t1)
        return targets

    def act_on_observation(self, obs: np.ndarray) -> np.ndarray:
        """Joint targets (rad), float64 (num_joints,), for an already packed observation (obs_size,). A
        gait-interface file's level and bias go to :attr:`gait`, whose phase then moves on a tick."""
        feed = {INPUT_NAME: np.asarray(obs, np.float32)[None, :]}
        if self.gait is None:
            out = self.session.run([OUTPUT_NAME], feed)[0]
            return np.asarray(out[0], dtype=np.float64)
        out, command = self.session.run([OUTPUT_NAME, GAIT_OUTPUT_NAME], feed)
        self.gait.commanded(*command[0])
        self.gait.advance()
        return np.asarray(out[0], dtype=np.float64)
