"""The simulated world, shared by training and by ``--bus sim``: everything that needs MuJoCo.

- :mod:`~snaketrack.sim.scene`: the MJCF scene (floor, lights, the red ball) around the robot's body;
- :mod:`~snaketrack.sim.robot`: the MuJoCo snake with named accessors (joints, head, target);
- :mod:`~snaketrack.sim.tracks`: the target's tracks and how it paces along them;
- :mod:`~snaketrack.sim.cameras`: the head camera, rendered or ray-cast along the sampled row;
- :mod:`~snaketrack.sim.servo_dynamics`: the simulated CAN servos' physics is the MuJoCo snake;
- :mod:`~snaketrack.sim.backend`: the robot, camera and velocimeter behind the mock bus (``--bus sim``);
- :mod:`~snaketrack.sim.calibration_frames`: rendered frames with true target masks, for calibration.

Importing this package picks MuJoCo's OpenGL platform (headless EGL unless the user chose one); it must
happen before MuJoCo is first imported, so this is the one place that sets it.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
